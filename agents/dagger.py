"""DAgger (Ross et al. 2011): roll out the current policy mixed with the expert, label every visited
state with the expert's action, aggregate, retrain; repeat.

Any policy with SB3's ``predict(obs, deterministic=True)`` takes part: ``train`` makes one from the aggregated
data (:func:`bc_trainer`: the paper's network by behaviour cloning; :func:`nerfgym.agents.sb3.sb3_trainer`: an
SB3 actor-critic policy fine-tuned by behaviour cloning).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from nerfgym.agents.bc import BCPolicy, train_bc
from nerfgym.agents.bc_config import BCConfig
from nerfgym.agents.expert import Act, ExpertConfig, Rollout, rollout
from nerfgym.errors import ConfigError

Train = Callable[[np.ndarray, np.ndarray], Any]
"""(images (N, H, W, 3) uint8, actions (N, A)) -> a policy with SB3's ``predict``."""


def bc_trainer(config: BCConfig = BCConfig(), warm: bool = False) -> Train:
    """The paper's steering network trained by behaviour cloning (:func:`train_bc`): from scratch each time, or,
    ``warm``, each training after the first from the last one's weights (fine-tuned on the aggregate)."""
    last: list[BCPolicy] = []

    def train(images: np.ndarray, actions: np.ndarray) -> BCPolicy:
        policy, _ = train_bc(images, actions, config, progress=False, init=last[-1] if warm and last else None)
        last[:] = [policy]
        return policy

    return train


def dagger(env, images: np.ndarray, actions: np.ndarray, train: Train | None = None, iterations: int = 4,
           episodes: int = 2, beta: float = 0.5, seed: int = 0, max_steps: int = 1000,
           evaluate: Callable[[Any], dict] | None = None, expert: ExpertConfig = ExpertConfig(),
           minari_id: str | None = None, config: dict | None = None) -> tuple[Any, list[dict]]:
    """Start from ``train(images, actions)``; each iteration drives ``episodes`` episodes of ``env`` executing
    the expert (``expert``) with probability ``beta ** iteration`` per step and the policy otherwise, labels
    every visited frame with the expert, aggregates and trains again (``train``, default :func:`bc_trainer`) on
    all of it.

    ``minari_id`` ("namespace/name-vN"): after each iteration i, the drives of iterations 1..i, labelled, are
    written as the local Minari dataset "namespace/name-dagger{i}-vN" (:func:`dagger_dataset_id`); its header's
    config is ``config`` (what the start data were) with the iteration, beta and the start's size: the start data
    plus it are iteration i's aggregate.

    Returns the last policy and one row per iteration (0 = the initial policy): samples, the share of steps driven
    by the policy, and ``evaluate(policy)`` if given.
    """
    train = train or bc_trainer()
    if minari_id is not None:
        from nerfgym.agents.minari_io import new_dataset_ids

        for it in range(1, iterations + 1):  # refuse before driving: the ids must be free
            new_dataset_ids(dagger_dataset_id(minari_id, it), perturbations=False)
    rng = np.random.default_rng(seed)
    policy, start_samples = train(images, actions), len(images)
    table = [{"iteration": 0, "samples": len(images), **(evaluate(policy) if evaluate else {})}]
    drives: list[Rollout] = []
    for it in range(1, iterations + 1):
        by_policy: list[bool] = []
        mix = _mixture(policy, beta**it, rng, by_policy)
        new = [rollout(env, mix, seed=seed + 1000 * it + k, max_steps=max_steps, expert=expert)
               for k in range(episodes)]
        drives += new
        images = np.concatenate([images, *(np.stack(r.observations[:-1]) for r in new)])
        actions = np.concatenate([actions, *(np.stack(r.labels) for r in new)])
        if minari_id is not None:
            from nerfgym.agents.minari_io import save_minari

            save_minari(dagger_dataset_id(minari_id, it), env, drives,
                        {**(config or {}), "dagger": {"iteration": it, "beta": beta, "episodes": episodes,
                                                      "seed": seed, "start_samples": start_samples}})
        policy = train(images, actions)
        share = round(sum(by_policy) / len(by_policy), 3)
        table.append({"iteration": it, "samples": len(images), "policy_share": share,
                      **(evaluate(policy) if evaluate else {})})
    return policy, table


def dagger_dataset_id(dataset_id: str, iteration: int) -> str:
    """The Minari id of DAgger's drives through ``iteration``: ns/name-vN -> ns/name-dagger{iteration}-vN."""
    from nerfgym.agents.minari_io import require_minari

    require_minari()  # a clear error without the extra
    from minari.dataset.minari_dataset import gen_dataset_id, parse_dataset_id

    try:
        namespace, name, version = parse_dataset_id(dataset_id)
    except ValueError as e:
        raise ConfigError(f"minari_id={dataset_id!r}: {e}") from None
    return gen_dataset_id(namespace, f"{name}-dagger{iteration}", version)


def _mixture(policy, p_expert: float, rng: np.random.Generator, by_policy: list[bool]) -> Act:
    """Execute the expert's label with probability ``p_expert`` per step, else the policy's deterministic action;
    note in ``by_policy`` which one drove each step."""
    def act(obs, label: np.ndarray, start: bool) -> np.ndarray:
        by_policy.append(bool(rng.random() >= p_expert))
        if not by_policy[-1]:
            return label
        return np.asarray(policy.predict(obs, episode_start=np.array([start]), deterministic=True)[0],
                          np.float32).reshape(label.shape)

    return act
