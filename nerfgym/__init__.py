"""nerfgym: learn to drive from aerial imagery, in a Gymnasium env rendered from a radiance field."""

__version__ = "0.1.0"
