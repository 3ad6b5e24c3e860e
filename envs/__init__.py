"""Gymnasium environments (``nerfgym.envs``): NerfCity-v0 and its natively batched vector env."""

from nerfgym.envs.city import NerfCityEnv, NerfCityVectorEnv
from nerfgym.envs.config import CityConfig

__all__ = ["CityConfig", "NerfCityEnv", "NerfCityVectorEnv"]
