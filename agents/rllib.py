"""Ray RLlib pieces (needs the ``rllib`` extra to train, nothing to import): the env creator an env runner
calls, and the paper's network as RLlib's default CNN encoder.

``register_env("NerfCity-v0", make_env)``, then ``PPOConfig().environment("NerfCity-v0", env_config={...})
.env_runners(gym_env_vectorize_mode="vector_entry_point").rl_module(model_config=DefaultModelConfig(**PAPER_CNN))``
(see examples/rllib_ppo.py).
"""

from __future__ import annotations

import numpy as np
from gymnasium.spaces import Box

# five 3x3 stride-2 convolutions of 8 filters, then 64 and 64 units (RLlib's encoder has no BatchNorm)
PAPER_CNN = {"conv_filters": [[8, [3, 3], 2]] * 5, "conv_activation": "relu", "head_fcnet_hiddens": [64, 64]}


def _scale(obs: np.ndarray) -> np.ndarray:
    return obs.astype(np.float32) * np.float32(1 / 255)


def make_env(config: dict):
    """NerfCity-v0 for an RLlib env runner, its images as float32 in [0, 1] (RLlib's CNN takes floats).

    ``config``: NerfCity-v0's options; with ``num_envs`` (RLlib's ``vector_entry_point`` mode) the natively
    batched env, every car rendered in one call.
    """
    import gymnasium as gym

    import nerfgym  # noqa: F401  (registers NerfCity-v0 in the env runner's process)

    options = dict(config)
    if "num_envs" not in options:
        env = gym.make("NerfCity-v0", **options)
        space = Box(0.0, 1.0, env.observation_space.shape, np.float32)
        return gym.wrappers.TransformObservation(env, _scale, space)
    from gymnasium.wrappers.vector import TransformObservation

    vec = gym.make_vec("NerfCity-v0", vectorization_mode="vector_entry_point", **options)
    single = Box(0.0, 1.0, vec.single_observation_space.shape, np.float32)
    return TransformObservation(vec, _scale, gym.vector.utils.batch_space(single, vec.num_envs), single)
