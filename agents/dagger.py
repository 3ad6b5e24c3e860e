"""DAgger (Ross et al. 2011): roll out the current policy mixed with the expert, label every visited
state with the expert's action, aggregate, retrain; repeat."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from nerfgym.agents.bc import BCConfig, BCPolicy, train_bc
from nerfgym.agents.expert import PurePursuitExpert


def dagger(env, images: np.ndarray, actions: np.ndarray, iterations: int = 4, episodes: int = 2,
           beta: float = 0.5, bc: BCConfig | None = None, seed: int = 0, max_steps: int = 1000,
           evaluate: Callable[[BCPolicy], dict] | None = None) -> tuple[BCPolicy, list[dict]]:
    """Start from a policy trained on (images, actions); each iteration drives ``episodes`` episodes of
    ``env`` executing the expert with probability ``beta ** (iteration + 1)`` per step and the policy
    otherwise, labels every visited frame with the expert, aggregates and retrains from scratch.

    Returns the last policy and one row per iteration (0 = the initial policy): samples, the share
    of steps driven by the policy, and ``evaluate(policy)`` if given.
    """
    bc = bc or BCConfig()
    expert = PurePursuitExpert(env)
    rng = np.random.default_rng(seed)
    policy, _ = train_bc(images, actions, bc, progress=False)
    table = [{"iteration": 0, "samples": len(images), **(evaluate(policy) if evaluate else {})}]
    for it in range(1, iterations + 1):
        new_images, new_actions, by_policy, steps = [], [], 0, 0
        for k in range(episodes):
            obs, _ = env.reset(seed=seed + 1000 * it + k)
            start = True
            for _ in range(max_steps):
                label, _ = expert.predict(obs, episode_start=np.array([start]))
                new_images.append(obs)
                new_actions.append(label)
                use_policy = rng.random() >= beta**it
                action = policy.predict(obs)[0] if use_policy else label
                by_policy, steps, start = by_policy + use_policy, steps + 1, False
                obs, _, terminated, truncated, _ = env.step(action)
                if terminated or truncated:
                    break
        images = np.concatenate([images, np.stack(new_images)])
        actions = np.concatenate([actions, np.stack(new_actions)])
        policy, _ = train_bc(images, actions, bc, progress=False)
        table.append({"iteration": it, "samples": len(images), "policy_share": round(by_policy / steps, 3),
                      **(evaluate(policy) if evaluate else {})})
    return policy, table
