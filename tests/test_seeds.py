"""The protocol's two seeds: every other seed derives from them in one place, and the world's reaches the capture."""

import dataclasses
import json

import pytest

from nerfgym.capture import capture_town
from nerfgym.errors import ConfigError
from nerfgym.experiments.protocol import Protocol
from nerfgym.experiments.seeds import EXPERIMENT_STREAMS, WORLD_STREAMS, derive, experiment_seeds
from nerfgym.town import TownConfig


def _seed_fields(cls, path=()):
    """Every field of a dataclass tree whose name says it is a seed, as dotted paths."""
    for f in dataclasses.fields(cls):
        value = f.default if f.default is not dataclasses.MISSING else None
        if "seed" in f.name and f.name != "seeds":
            yield ".".join((*path, f.name))
        if dataclasses.is_dataclass(value):
            yield from _seed_fields(type(value), (*path, f.name))


def test_the_protocol_holds_exactly_two_seeds():
    """No stage config inside the protocol keeps a copy of a seed (which a validator would have to hold equal)."""
    assert sorted(_seed_fields(Protocol)) == ["seed", "world_seed"]


def test_derived_seeds_are_deterministic_distinct_and_in_range():
    for root in (0, 1, 7):
        assert experiment_seeds(root) == experiment_seeds(root)
    every = [derive(root, s) for root in range(4) for s in WORLD_STREAMS + EXPERIMENT_STREAMS]
    assert len(set(every)) == len(every)  # no two streams, of no two roots, share a seed
    assert all(0 <= s < 2**31 for s in every)
    # seed 0's ground-view perturbations and seed 1's aerial ones no longer share a generator
    assert derive(0, "gv_views") != derive(1, "field_views")


def test_derive_refuses_an_unknown_stream_or_a_negative_seed():
    with pytest.raises(ConfigError, match="unknown stream 'demo'"):
        derive(0, "demo")
    with pytest.raises(ConfigError, match="< 0"):
        derive(-1, "fit")
    with pytest.raises(ConfigError, match="world_seed"):
        Protocol(world_seed=-1)


def test_the_world_seed_reaches_the_capture(tmp_path, tiny_config):
    """The ground capture's poses follow the town's seed (``--world-seed`` in reproduce), not a seed of their own."""
    poses = {}
    for seed in (0, 1, 0):
        out = tmp_path / f"town{seed}_{len(poses)}"
        capture_town(out, TownConfig(seed=seed), tiny_config, progress=False, export_mesh=False)
        frames = json.loads((out / "ground" / "transforms.json").read_text())["frames"]
        poses.setdefault(seed, []).append([f["transform_matrix"] for f in frames])
    assert poses[0][0] == poses[0][1]
    assert poses[0][0] != poses[1][0]


def test_a_stream_seed_overrides_that_stream_alone():
    """``driving_experiment(streams=...)`` (ablations/seed_spread.py): another training seed, the same data and
    deployment."""
    from nerfgym.experiments.driving import driving_experiment
    from nerfgym.experiments.protocol import TINY_ROUTE, DaggerProtocol

    p = dataclasses.replace(Protocol.tiny().driving, dagger=DaggerProtocol(iterations=0))
    with pytest.raises(ConfigError, match=r"streams \['trainin'\] unknown, expected some of .*'training'"):
        driving_experiment(p, TINY_ROUTE, methods=("Ours",), streams={"trainin": 1})
    a = driving_experiment(p, TINY_ROUTE, methods=("Ours",))
    b = driving_experiment(p, TINY_ROUTE, methods=("Ours",), streams={"training": derive(1, "training")})
    assert a["sanity"] == b["sanity"] and a["paths"]["expert"] == b["paths"]["expert"]
    assert a["table"]["Ours"]["samples"] == b["table"]["Ours"]["samples"]
    assert a["paths"]["Ours"] != b["paths"]["Ours"]  # another network drives
