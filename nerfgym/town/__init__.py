"""The reference town: a procedural 1/10-scale mini-city (roads, houses, trees) built from a seed."""

from nerfgym.town.config import SCENARIOS, Label, TownConfig
from nerfgym.town.layout import House, Pole, Town, Tree, build_town

__all__ = ["SCENARIOS", "House", "Label", "Pole", "Town", "TownConfig", "Tree", "build_town"]
