"""The training options of the paper's network (:func:`nerfgym.agents.bc.fit_network`), steering and pose alike.

Plain configs, apart from :mod:`nerfgym.agents.bc` so that a protocol can hold and check one without importing
torch.
"""

from __future__ import annotations

from dataclasses import dataclass

from nerfgym.errors import ConfigError


@dataclass(frozen=True)
class Photometric:
    """Photometric augmentation of training images, drawn per image every time one is drawn, as the real car's
    camera varies (``RealCar``'s auto-exposure and noise). Every std 0: none."""

    brightness: float = 0.0
    """Each image's brightness is scaled by exp(N(0, brightness)), as a camera's auto-exposure does
    (``CityConfig.exposure``)."""
    contrast: float = 0.0
    """Each image's contrast about its mean is scaled by exp(N(0, contrast))."""
    colour: float = 0.0
    """Each image's channels are scaled by exp(N(0, colour)) each (colour balance)."""
    noise: float = 0.0
    """Gaussian pixel noise of this standard deviation [grey levels of 255]."""

    def __post_init__(self) -> None:
        if min(self.brightness, self.contrast, self.colour, self.noise) < 0:
            raise ConfigError(f"Photometric: brightness, contrast, colour, noise >= 0 expected, got {self}")

    @property
    def on(self) -> bool:
        return bool(self.brightness or self.contrast or self.colour or self.noise)


@dataclass(frozen=True)
class BCConfig:
    epochs: int = 100
    """Passes over the training split."""
    lr: float = 1e-2
    """Adam learning rate."""
    batch: int = 64
    """Images per step."""
    lr_final: float | None = None
    """Learning rate at the last epoch, reached by cosine decay; None: constant ``lr``."""
    holdout: float = 0.1
    """Share of the data kept out of training to report the validation loss."""
    photometric: Photometric = Photometric()
    """Photometric augmentation of every drawn training image."""
    standardize: bool = False
    """The network standardises each image's channels before its trunk (:class:`~nerfgym.agents.models.DriveNet`)."""
    downsample: int = 1
    """The network area-averages its input by this factor first (1: the full image)."""
    filters: int = 8
    """Filters of each of the network's conv layers (8: the paper's; more: a larger encoder)."""
    seed: int = 0

    def __post_init__(self) -> None:
        if (min(self.epochs, self.batch, self.downsample, self.filters) < 1 or not 0 <= self.holdout < 1
                or not self.lr > 0 or (self.lr_final is not None and not 0 <= self.lr_final <= self.lr)):
            raise ConfigError(f"BCConfig: epochs, batch >= 1, lr > 0, lr_final in [0, lr], holdout in [0, 1), "
                              f"downsample >= 1 and filters >= 1 expected, got {self}")
        if not isinstance(self.photometric, Photometric):
            raise ConfigError(f"BCConfig.photometric: a Photometric expected, got {self.photometric!r}")
