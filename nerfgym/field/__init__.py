"""Radiance fields fitted to aerial images: a fast CPU voxel grid (numba) and a hash grid (torch)."""
