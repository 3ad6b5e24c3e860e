"""Exceptions raised where input enters nerfgym. Each message names the file, field or argument."""

from __future__ import annotations


class NerfgymError(Exception):
    """Base class of every error nerfgym raises on purpose."""


class DatasetError(NerfgymError, ValueError):
    """A `transforms.json` dataset (or a file it points to) is malformed."""


class ArtifactError(NerfgymError, ValueError):
    """A nerfgym artifact (scene, road network, checkpoint...) is missing, corrupt or of another version."""


class ConfigError(NerfgymError, ValueError):
    """A configuration value is out of range or of the wrong type."""
