"""The protocol's two seeds, and every seed derived from them, in one place.

``world_seed`` makes the world: it is the towns' seed (their layouts, and through the town the captures' pose
noise and street poses), and the fits' seed derives from it. ``seed`` is one run of the experiments: the demos,
the perturbation views, the networks' training poses and training, the expert's drives, the simulated IMU, the
map-based localizer and the deployment. A run's seeds are ``seed, seed + 1, ...`` (``Protocol.seeds`` of them).

Every stage's seed is ``derive(root, stream)``: numpy's ``SeedSequence`` of the root seed and the stream's name,
so that two streams never share a generator (before, seed 0's ground-view perturbations and seed 1's aerial
perturbations were both seeded with 1).
"""

from __future__ import annotations

import numpy as np

from nerfgym.errors import ConfigError

WORLD_STREAMS = ("fit",)
"""What ``world_seed`` seeds besides the towns themselves."""
EXPERIMENT_STREAMS = ("demos", "field_views", "gv_views", "training", "deploy", "random_policy",
                      "poses", "val_poses", "drive", "imu", "mcl", "dagger", "self_drives")
"""What an experiment seed seeds. Every method of one run is deployed with the same ``deploy`` seed, so that the
methods' runs are paired."""


def derive(root: int, stream: str) -> int:
    """The seed of ``stream`` (a name of ``WORLD_STREAMS`` or ``EXPERIMENT_STREAMS``) under seed ``root`` >= 0:
    a 31-bit integer, independent of every other stream's."""
    if stream not in WORLD_STREAMS + EXPERIMENT_STREAMS:
        raise ConfigError(f"seeds.derive: unknown stream {stream!r}, expected one of "
                          f"{WORLD_STREAMS + EXPERIMENT_STREAMS}")
    if root < 0:
        raise ConfigError(f"seeds.derive: seed {root} < 0")
    state = np.random.SeedSequence([root, *stream.encode()]).generate_state(1)[0]
    return int(state >> 1)


def experiment_seeds(seed: int) -> dict[str, int]:
    """Every stream's seed of the experiment run ``seed``."""
    return {s: derive(seed, s) for s in EXPERIMENT_STREAMS}
