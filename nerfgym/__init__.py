"""nerfgym: learn to drive from aerial imagery, in a Gymnasium env rendered from a radiance field.

Importing nerfgym registers ``NerfCity-v0`` (also reachable as ``gym.make("nerfgym:NerfCity-v0")``).
"""

import gymnasium as gym

__version__ = "0.1.0"

if "NerfCity-v0" not in gym.registry:
    gym.register(
        id="NerfCity-v0",
        entry_point="nerfgym.envs.city:NerfCityEnv",
        vector_entry_point="nerfgym.envs.city:NerfCityVectorEnv",
        max_episode_steps=1000,
    )
