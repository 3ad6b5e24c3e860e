"""Demos as Minari datasets: collect writes one, minari.load_dataset reads it, and BC learns from it what it
learns from the .npz of the same seed."""

from __future__ import annotations

import numpy as np
import pytest
import torch

minari = pytest.importorskip("minari")

COLLECT = ["collect", "--renderer", "flat", "--episodes", "2", "--perturbations", "24", "--noise", "0.1",
           "--seed", "3", "--quiet"]


@pytest.fixture
def minari_root(tmp_path, monkeypatch):
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path / "minari"))
    return tmp_path / "minari"


def test_minari_round_trip_trains_the_same_policy_as_npz(tmp_path, minari_root):
    from nerfgym.agents.bc import BCConfig, train_bc
    from nerfgym.agents.demos import load_dataset
    from nerfgym.cli import main

    assert main([*COLLECT, "--out", str(tmp_path / "demos.npz")]) == 0
    assert main([*COLLECT, "--format", "minari", "--dataset-id", "nerfcity/loop-expert-v0"]) == 0
    assert sorted(minari.list_local_datasets()) == ["nerfcity/loop-expert-perturbations-v0", "nerfcity/loop-expert-v0"]

    ds = minari.load_dataset("nerfcity/loop-expert-v0")
    assert ds.total_episodes == 2
    ep = next(ds.iterate_episodes())
    steps = len(ep.actions)
    assert ep.observations.shape == (steps + 1, 64, 64, 3) and ep.rewards.shape == (steps,)
    assert ep.terminations[-1] or ep.truncations[-1]
    assert ep.infos["label"].shape == (steps + 1, 1) and np.isnan(ep.infos["label"][-1]).all()
    assert not np.allclose(ep.actions, ep.infos["label"][:-1])  # noise executed, the clean label kept
    assert ep.infos["pose"].shape == (steps + 1, 3) and ep.infos["off_road"].dtype == bool
    views = minari.load_dataset("nerfcity/loop-expert-perturbations-v0")
    assert views.total_episodes == 24 and views.total_steps == 24

    npz, _ = load_dataset(tmp_path / "demos.npz")
    data, header = load_dataset("nerfcity/loop-expert-v0")
    assert header["config"]["augment"]["views"] == 24 and header["config"]["seed"] == 3
    for k in npz:
        assert data[k].dtype == npz[k].dtype and np.array_equal(data[k], npz[k]), k
    config = BCConfig(epochs=2, seed=1)
    a, _ = train_bc(npz["images"], npz["actions"], config, progress=False)
    b, _ = train_bc(data["images"], data["actions"], config, progress=False)
    sa, sb = a.net.state_dict(), b.net.state_dict()
    assert all(torch.equal(sa[k], sb[k]) for k in sa)


def test_minari_errors_name_the_dataset(minari_root):
    from nerfgym.agents.demos import load_dataset
    from nerfgym.cli import main
    from nerfgym.errors import ArtifactError

    few = ["collect", "--renderer", "flat", "--episodes", "1", "--quiet", "--format", "minari"]
    assert main([*few, "--dataset-id", "nerfcity/few-v0"]) == 0
    assert main([*few, "--dataset-id", "nerfcity/few-v0"]) == 2  # exists: refused, kept
    assert main([*few, "--dataset-id", "no version"]) == 2
    assert main([*few]) == 2  # no id
    assert minari.load_dataset("nerfcity/few-v0").total_episodes == 1
    with pytest.raises(ArtifactError, match="nerfcity/none-v0.*neither a dataset file nor a local Minari dataset"):
        load_dataset("nerfcity/none-v0")
    with pytest.raises(ArtifactError, match="runs/demos: dataset not found"):  # not an id: a mistyped path
        load_dataset("runs/demos")


def test_a_failed_write_leaves_no_dataset(minari_root, monkeypatch):
    import gymnasium as gym

    from nerfgym.agents.augment import AugmentConfig
    from nerfgym.agents.demos import collect_rollouts, load_dataset
    from nerfgym.agents.minari_io import perturbation_rollouts, save_minari

    env = gym.make("NerfCity-v0", renderer="flat")
    drives, views = collect_rollouts(env, 1, max_steps=20), perturbation_rollouts(env, AugmentConfig(views=3))
    real, calls = minari.create_dataset_from_buffers, []

    def second_fails(*args, **kwargs):
        calls.append(args[0])
        if len(calls) == 2:
            raise OSError("disk full")
        return real(*args, **kwargs)

    monkeypatch.setattr(minari, "create_dataset_from_buffers", second_fails)
    with pytest.raises(OSError, match="disk full"):
        save_minari("nerfcity/half-v0", env, drives, {}, views)
    assert minari.list_local_datasets() == {} and not list(minari_root.glob(".nerfgym-*"))
    monkeypatch.setattr(minari, "create_dataset_from_buffers", real)
    assert save_minari("nerfcity/half-v0", env, drives, {}, views) == ["nerfcity/half-v0",
                                                                     "nerfcity/half-perturbations-v0"]
    alone, header = load_dataset("nerfcity/half-perturbations-v0")  # the views alone, once each
    assert len(alone["images"]) == 3 and (alone["episodes"] == -1).all() and header["views_of"] == "nerfcity/half-v0"
    assert len(load_dataset("nerfcity/half-v0")[0]["images"]) == 20 + 3


def test_demos_with_traffic_go_through_minari(minari_root):
    from nerfgym.agents.demos import load_dataset
    from nerfgym.cli import main

    args = ["collect", "--renderer", "flat", "--episodes", "1", "--quiet", "--format", "minari", "--traffic", "3"]
    assert main([*args, "--dataset-id", "nerfcity/traffic-v0"]) == 0
    ds = minari.load_dataset("nerfcity/traffic-v0")
    episode = next(ds.iterate_episodes())
    assert ds.storage.metadata["nerfgym"]["config"]["env"]["traffic"] == 3
    assert not episode.infos["crashed"].any() and episode.infos["gap"].shape == (len(episode.actions) + 1,)
    data, _ = load_dataset("nerfcity/traffic-v0")
    assert len(data["images"]) == len(episode.actions) and data["actions"].shape[1] == 1
