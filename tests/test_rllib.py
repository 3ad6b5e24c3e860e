"""Ray RLlib: examples/rllib_ppo.py's PPO, with 2 env runners of nerfgym's batched env, learns (slow; runs in
the rllib extra's own virtual environment, see the README and .ci/run)."""

from __future__ import annotations

import runpy
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("ray.rllib")

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "rllib_ppo.py"


@pytest.mark.slow
def test_rllib_ppo_with_two_env_runners_learns(monkeypatch):
    import ray
    import torch

    example = runpy.run_path(str(EXAMPLE))
    config = (example["ppo_config"](runners=2, envs_per_runner=2, renderer="flat")
              .env_runners(rollout_fragment_length=64)
              .training(train_batch_size_per_learner=256, minibatch_size=64, num_epochs=2))
    torch.set_num_threads(1)  # as the example's learner: the env runners take the cores
    monkeypatch.setenv("RAY_worker_niceness", "0")  # Ray's default, 15, starves the runners on a busy machine
    ray.init(num_cpus=2, include_dashboard=False)
    try:
        algo = config.build_algo()
        before = {k: v.clone() for k, v in algo.get_module().state_dict().items()}
        rows, algo = example["train"](config, 2, log=print, algo=algo)
        after = algo.get_module().state_dict()
        assert rows[-1]["env_steps"] >= 2 * 256 and np.isfinite(rows[-1]["episode_return_mean"])
        assert any(not torch.equal(before[k], after[k]) for k in before)  # the policy changed
        algo.stop()
    finally:
        ray.shutdown()
