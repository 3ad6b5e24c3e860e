"""Captures of a town: the drone's aerial dataset and the car camera's ground dataset."""

from nerfgym.capture.plans import CaptureConfig, aerial_poses, ground_poses, perturb_poses
from nerfgym.capture.run import capture_town

__all__ = ["CaptureConfig", "aerial_poses", "capture_town", "ground_poses", "perturb_poses"]
