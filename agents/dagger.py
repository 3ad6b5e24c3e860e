"""DAgger (Ross et al. 2011): roll out the current policy mixed with the expert, label every visited
state with the expert's action, aggregate, retrain; repeat."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from nerfgym.agents.bc import BCConfig, BCPolicy, train_bc
from nerfgym.agents.expert import Act, rollout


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
    rng = np.random.default_rng(seed)
    policy, _ = train_bc(images, actions, bc, progress=False)
    table = [{"iteration": 0, "samples": len(images), **(evaluate(policy) if evaluate else {})}]
    for it in range(1, iterations + 1):
        new_images, new_actions = [], []
        by_policy: list[bool] = []
        mix = _mixture(policy, beta**it, rng, by_policy)
        for k in range(episodes):
            r = rollout(env, mix, seed=seed + 1000 * it + k, max_steps=max_steps)
            new_images += r.observations[:-1]
            new_actions += r.labels
        steps = len(by_policy)
        images = np.concatenate([images, np.stack(new_images)])
        actions = np.concatenate([actions, np.stack(new_actions)])
        policy, _ = train_bc(images, actions, bc, progress=False)
        table.append({"iteration": it, "samples": len(images), "policy_share": round(sum(by_policy) / steps, 3),
                      **(evaluate(policy) if evaluate else {})})
    return policy, table


def _mixture(policy: BCPolicy, p_expert: float, rng: np.random.Generator, by_policy: list[bool]) -> Act:
    """Execute the expert's label with probability ``p_expert`` per step, else the policy; note in ``by_policy``
    which one drove each step."""
    def act(obs, label: np.ndarray, start: bool) -> np.ndarray:
        by_policy.append(bool(rng.random() >= p_expert))
        return policy.predict(obs)[0] if by_policy[-1] else label

    return act
