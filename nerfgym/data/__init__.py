"""Datasets: `transforms.json` in, one in-memory structure out."""

from nerfgym.data.transforms import Dataset, load_transforms

__all__ = ["Dataset", "load_transforms"]
