"""Expert demos and perturbation views as local Minari datasets (Farama's standard for offline RL data).

:func:`save_minari` writes the expert's drives as one dataset, ``namespace/name-vN``: per episode the
observations (T + 1), the executed actions, rewards, terminations, truncations and the env's infos (T + 1,
the reset's first), plus ``infos["label"]``, the expert's clean action for the observation beside it: what
behaviour cloning learns (NaN at the last observation, which has no action). Perturbation views (Algorithm 2)
go to a second dataset, ``namespace/name-perturbations-vN``, one real step each: the car reset at the
perturbed pose, the recovery steering executed and labelled. Images are stored raw (no JPEG), so
:func:`nerfgym.agents.demos.load_dataset` gives back the arrays of an ``.npz`` bit for bit. Both datasets carry
nerfgym's header (format, version, config) in their metadata under ``"nerfgym"``.

Needs the optional extra: ``pip install "nerfgym[minari]"``.
"""

from __future__ import annotations

import os
import shutil
import tempfile
import warnings
from contextlib import contextmanager
from pathlib import Path

import numpy as np

from nerfgym.agents.augment import AugmentConfig, perturbed_poses, recovery_steering
from nerfgym.agents.expert import Rollout
from nerfgym.errors import ArtifactError, ConfigError

MINARI_FORMAT, MINARI_VERSION = "nerfgym.minari_demos", 1


def require_minari():
    """The minari module; ConfigError naming the extra to install without it."""
    try:
        import minari
    except ImportError:
        raise ConfigError('Minari datasets need the optional extra: pip install "nerfgym[minari]"') from None
    return minari


def perturbation_id(dataset_id: str) -> str:
    """The id of the perturbation views' dataset beside ``dataset_id``: ns/name-vN -> ns/name-perturbations-vN."""
    from minari.dataset.minari_dataset import gen_dataset_id, parse_dataset_id

    namespace, name, version = parse_dataset_id(dataset_id)
    return gen_dataset_id(namespace, f"{name}-perturbations", version)


def new_dataset_ids(dataset_id: str, perturbations: bool) -> list[str]:
    """The ids :func:`save_minari` will write (``dataset_id``, then the perturbation views'); ConfigError if one is
    malformed or exists already (check before collecting)."""
    require_minari()
    from minari.storage import get_dataset_path

    try:
        views = perturbation_id(dataset_id)  # parses dataset_id
    except ValueError as e:
        raise ConfigError(f"dataset_id={dataset_id!r}: {e}") from None
    ids = [dataset_id, views] if perturbations else [dataset_id]
    for i in ids:
        if get_dataset_path(i).exists():
            raise ConfigError(f"Minari dataset {i!r} exists already in {get_dataset_path()}; delete it "
                              f"(minari delete {i}) or choose another id or version")
    return ids


def perturbation_rollouts(env, cfg: AugmentConfig, seed: int = 0) -> list[Rollout]:
    """One step of ``env`` per perturbation view (:func:`~nerfgym.agents.augment.perturbed_poses`): reset at
    its pose, then its recovery steering, executed and labelled. The observation is the env's own, so the view
    of :func:`~nerfgym.agents.augment.augmentation_views` where the env adds no camera effects."""
    poses, s = perturbed_poses(env, cfg, seed)
    out = []
    for pose, action in zip(poses, recovery_steering(env, poses, s), strict=True):
        obs, info = env.reset(options={"pose": pose})
        nxt, reward, terminated, truncated, info1 = env.step(action)
        out.append(Rollout([obs, nxt], [info, info1], [action], [action], [float(reward)], terminated, truncated))
    return out


def _buffer(r: Rollout, episode: int):
    """Minari's buffer of one rollout: the infos of every observation (the step-only flags False at the reset)
    and its label; the last step terminated as the env said, or truncated."""
    from minari.data_collector.episode_buffer import EpisodeBuffer

    steps = len(r.actions)
    done = np.zeros(steps, bool)
    done[-1] = True
    template = {k: np.zeros_like(np.asarray(v)) for i in r.infos for k, v in i.items()}
    infos = {k: np.stack([np.asarray(i.get(k, z)) for i in r.infos]) for k, z in template.items()}
    labels = np.asarray(r.labels, np.float32)
    infos["label"] = np.concatenate([labels, np.full_like(labels[:1], np.nan)])
    return EpisodeBuffer(id=episode, observations=np.stack(r.observations),
                         actions=np.asarray(r.actions, np.float32), rewards=list(r.rewards),
                         terminations=list(done & r.terminated), truncations=list(done & (not r.terminated)),
                         infos=infos)


@contextmanager
def _staging(root: Path):
    """A temporary Minari root beside ``root``: datasets are written there and moved into place when whole."""
    tmp = Path(tempfile.mkdtemp(prefix=".nerfgym-", dir=root))
    old = os.environ.get("MINARI_DATASETS_PATH")
    os.environ["MINARI_DATASETS_PATH"] = str(tmp)
    try:
        yield tmp
    finally:
        if old is None:
            os.environ.pop("MINARI_DATASETS_PATH")
        else:
            os.environ["MINARI_DATASETS_PATH"] = old
        shutil.rmtree(tmp, ignore_errors=True)


def save_minari(dataset_id: str, env, rollouts: list[Rollout], config: dict,
                perturbations: list[Rollout] | None = None) -> list[str]:
    """Write ``rollouts`` (the expert's drives of ``env``) as the local Minari dataset ``dataset_id``, and
    ``perturbations`` (from :func:`perturbation_rollouts`) as :func:`perturbation_id`'s; returns the ids written.

    ``config`` is the config that produced the data, stored with the format version. A dataset is moved into
    Minari's folder only once it is whole; an id that exists already is refused (``minari delete ID``).
    """
    minari = require_minari()
    from minari.namespace import NAMESPACE_METADATA_FILENAME
    from minari.storage import get_dataset_path

    ids = new_dataset_ids(dataset_id, bool(perturbations))
    root, dest = get_dataset_path(), {i: get_dataset_path(i) for i in ids}
    header = {"format": MINARI_FORMAT, "format_version": MINARI_VERSION, "config": config}
    headers = [{**header, "perturbations": ids[1] if perturbations else None}, {**header, "views_of": dataset_id}]
    about = ["Expert drives of NerfCity-v0; infos['label'] is the expert's clean action, what BC learns",
             "Perturbation views (off-route poses), one step each, the recovery steering executed and labelled"]
    with _staging(root) as tmp, warnings.catch_warnings():
        warnings.filterwarnings("ignore", ".*is set to None", UserWarning)  # no e-mail or permalink to give
        for i, eps, head, text in zip(ids, (rollouts, perturbations or []), headers, about, strict=False):
            ds = minari.create_dataset_from_buffers(
                i, [_buffer(r, k) for k, r in enumerate(eps)], env=env, eval_env=env, author="nerfgym",
                algorithm_name="nerfgym pure-pursuit expert", description=text, jpeg_encoding=False)
            ds.storage.update_metadata({"nerfgym": head})
        moved: list[Path] = []
        try:
            for i in reversed(ids):  # the views first: the demos, which point at them, appear last
                meta = (tmp / i).parent / NAMESPACE_METADATA_FILENAME  # a new namespace's metadata file too
                dest[i].parent.mkdir(parents=True, exist_ok=True)
                if meta.exists() and not (dest[i].parent / meta.name).exists():
                    shutil.copy(meta, dest[i].parent / meta.name)
                os.replace(tmp / i, dest[i])
                moved.append(dest[i])
        except OSError:
            for d in moved:
                shutil.rmtree(d, ignore_errors=True)
            raise
    return ids


def _episodes(ds, episode: int | None) -> list[tuple]:
    """(images, labels, poses, episode) of each episode's labelled steps; its id or ``episode`` as the episode."""
    return [(ep.observations[:-1], ep.infos["label"][:-1], ep.infos["pose"][:-1], ep.id if episode is None else episode)
            for ep in ds.iterate_episodes()]


def _open(minari, dataset_id: str):
    """(dataset, nerfgym header) of a local Minari dataset written by :func:`save_minari`; ArtifactError if not."""
    try:
        ds = minari.load_dataset(dataset_id)
    except (FileNotFoundError, ValueError) as e:
        raise ArtifactError(f"{dataset_id}: neither a dataset file nor a local Minari dataset ({e})") from None
    header = ds.storage.metadata.get("nerfgym", {})
    got = (header.get("format"), header.get("format_version"))
    if got != (MINARI_FORMAT, MINARI_VERSION):
        raise ArtifactError(f"Minari dataset {dataset_id!r}: nerfgym format {got}, expected {MINARI_FORMAT!r} "
                            f"version {MINARI_VERSION} (written by nerfgym.agents.minari_io.save_minari)")
    return ds, header


def load_minari(dataset_id: str) -> tuple[list[tuple], dict]:
    """(episodes, header) of a dataset written by :func:`save_minari`: (images, labels, poses, episode) of each
    episode, the perturbation views' appended (episode -1), or the views alone; what
    :func:`nerfgym.agents.demos.load_dataset` stacks. ArtifactError on anything amiss."""
    minari = require_minari()
    ds, header = _open(minari, dataset_id)
    try:
        episodes = _episodes(ds, -1 if header.get("views_of") else None)
        if header.get("perturbations"):
            episodes += _episodes(_open(minari, header["perturbations"])[0], -1)
    except KeyError as e:
        raise ArtifactError(f"Minari dataset {dataset_id!r}: {e} missing") from None
    return episodes, header
