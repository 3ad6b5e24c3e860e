"""The field stage's configuration, saved inside every checkpoint and metrics file it produces."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields

from nerfgym.errors import ConfigError
from nerfgym.scale import at_scale, follows_scale, scale_defaults

BACKENDS = ("auto", "voxel", "hashgrid")
VOXEL_ONLY = ("coarse_stages", "upsample_steps", "initial_density", "tv_density", "tv_colour", "haze_threshold",
              "solid_interiors", "roof_min_area", "free_space", "threads", "samples_per_voxel", "ema_every",
              "road_prior_free")
"""Options of the voxel grid alone: the hash grid refuses any value but their default."""


@dataclass(frozen=True)
class FieldConfig:
    """How to fit a radiance field to an aerial `transforms.json` dataset.

    Every option applies to both backends unless its docstring says "voxel only": those the hash
    grid refuses (ConfigError) when set to anything but their default.

    Lengths are in metres, areas in m^2 and densities per metre. Those options left None follow the scene's scale
    (:mod:`nerfgym.scale`; their docstrings give them at scale 1) and are filled by ``at_scale(config, scale)``
    for the scene a fit reads (:func:`nerfgym.field.scene.scene_scale`); a value given is kept. A checkpoint and
    its metrics hold the config so resolved, and the scale.
    """

    backend: str = "auto"
    """"voxel" (fused numba kernels, the CPU default), "hashgrid" (torch, the paper's model and the
    GPU path) or "auto" (hashgrid on CUDA when a GPU is present, voxel otherwise)."""
    max_steps: int = 4000
    """Training steps: the fit's budget, so that two machines fit the same field."""
    max_minutes: float = 30.0
    """A safety limit on one run's wall time [min]. A fit it stops short of max_steps says so
    (``Trainer.stopped_by_clock``, a warning, metrics.json's ``stopped_by_clock``): its field then depends on the
    machine. A resumed fit gets the limit afresh; ``nerfgym reproduce`` refuses such a field and resumes it."""
    batch_rays: int = 4096
    """Image rays per step (road-prior rays come on top)."""
    resolution: int = 512
    """Vertices along the scene box's longest side of the final voxel grid (voxel) or of the grid a bake
    samples the hash grid at (hashgrid)."""
    coarse_stages: int = 2
    """Coarse-to-fine: the grid starts at resolution / 2**coarse_stages and doubles at upsample_steps (voxel
    only)."""
    upsample_steps: tuple[int, ...] = (300, 900)
    """Steps at which the grid doubles its resolution (one per coarse stage; voxel only)."""
    lr: float = 0.0
    """Adam learning rate of the field at step 0; decays exponentially to lr * lr_final. 0: the backend's own
    (voxel 0.1, hashgrid 0.01)."""
    lr_final: float = 0.1
    """Learning-rate ratio reached at max_steps."""
    betas: tuple[float, float] = (0.9, 0.99)
    """Adam betas."""
    ema_decay: float = 0.99
    """Per-step decay of the weights' exponential moving average used to evaluate and bake."""
    ema_every: int = 16
    """Steps between updates of that average, each with weight 1 - ema_decay**ema_every: a dense pass over the grid
    costs like a sparse optimiser step, so it is not done every step. 16 against 8: 0.92x the training time at the
    same held-out PSNR (benchmarks/RESULTS.md, "where a fit's time goes, and the levers one at a time"; voxel
    only)."""
    samples_per_voxel: float = 2.0
    """Samples a ray takes per voxel it crosses (the step along a ray is the voxel size over this), in training,
    evaluation and the bake alike (voxel only)."""
    tv_density: float = 1e-5
    """Total-variation weight on the raw density grid (against floaters; voxel only)."""
    tv_colour: float = 1e-6
    """Total-variation weight on the raw colour grid (voxel only)."""
    sparsity: float = 1e-5
    """Weight of the Cauchy sparsity prior log(1 + 2 sigma^2) per sample in an occupied cell (against fog in
    street views)."""
    occupancy_threshold: float = follows_scale(0.5, -1)
    """Density [1/m] under which an occupancy cell counts as empty and is skipped (and, in a bake, under which a
    vertex counts as unseen); 0.5 at scale 1, divided by the scale."""
    occupancy_every: int = 16
    """Steps between occupancy-grid updates."""
    occupancy_warmup: int = 64
    """Steps before the first occupancy update (until then every cell is sampled)."""
    initial_density: float = -3.0
    """Raw density the voxel grid starts from (-3: 0.06 / m at scale 1, below occupancy_threshold, so space that no
    training ray reaches ends up empty instead of hazy; voxel only). Raw densities are per scene unit (the scale in
    metres: :mod:`nerfgym.field.units`), so this is the same at every scale."""
    road_prior: bool = True
    """Mix rays normal to the known road surface, with the road's colour and depth, into every batch."""
    road_prior_fraction: float = 0.1
    """Road-prior rays per step, as a fraction of batch_rays."""
    road_prior_weight: float = 0.3
    """Weight of the road-prior rays' colour loss."""
    road_prior_depth_weight: float = follows_scale(1.0, -2)
    """Weight of the road-prior rays' depth loss [1/m^2]; 1 at scale 1, divided by the scale squared."""
    road_prior_free: float = 0.0
    """Weight of the prior rays' line of sight: the optical depth sigma * step of every sample more than two voxels in
    front of the road point is penalised, since the road is the first thing on such a ray. The expected-depth term
    alone pulls density in anywhere along a ray that is still clear, which the street sees as haze. 0: off (voxel
    only)."""
    points_prior_fraction: float = 0.1
    """Rays at the dataset's reconstructed points per step, as a fraction of batch_rays (where ``nerfgym poses``
    wrote them, ``points3d.npz``): from a training camera that saw the point, with the point's colour and distance
    as targets (DS-NeRF's depth supervision). Without it a few views of a real place fit as sheets of colour
    hanging over the ground. 0: off."""
    points_prior_weight: float = 0.3
    """Weight of the point rays' colour loss."""
    points_prior_depth_weight: float = follows_scale(1.0, -2)
    """Weight of the point rays' depth loss [1/m^2]; 1 at scale 1, divided by the scale squared."""
    road_prior_street: float = 0.0
    """Share of the road-prior rays that graze the road from a car camera's height (road_prior_street_height)
    instead of coming straight down (:func:`~nerfgym.field.rays.street_prior_rays`); 0: all vertical. A vertical
    ray's depth term hazes the air over the roads while the ray is still clear; a grazing one crosses only the air
    the street camera looks through. At 900 steps: street PSNR 19.6 dB all grazing, 15.5 all vertical, 17.2 with no
    prior; at 4000 steps the surface bake is the same and the aerial PSNR 0.34 dB lower (benchmarks/RESULTS.md,
    "why the road prior hurt at short budgets"). The protocols' fits use 1.0; this default stays 0 until the
    tiny fits of the tests, whose surface bake loses 0.7 dB with it, are measured again."""
    road_prior_street_height: float = follows_scale(0.2)
    """Height [m] the grazing prior rays start from (the car camera's); 0.2 at scale 1."""
    road_prior_warmup: int = 0
    """Steps before the road-prior rays join the batches. A prior cast into a coarse grid builds the road's
    surface from vertices up to a coarse voxel above it, and upsampling keeps them: a slab over every road whose
    edges the street sees as walls (benchmarks/RESULTS.md, 2026-12-18, "the road prior's slab"). The last of
    upsample_steps starts it in the finest grid."""
    haze_threshold: float = follows_scale(0.0, -1)
    """Density [1/m] under which the air above each column's topmost surface (5 /m at scale 1) is emptied, every 64
    steps of the finest stage (0: never; divided by the scale). Aerial views barely see a thin haze, street views
    look through metres of it: on the default town, 2 sharpens the road (road depth error 0.12 -> 0.05 m) and
    renders 1.4x faster baked, but costs 2.3 dB of aerial PSNR (benchmarks/RESULTS.md). Voxel only."""
    solid_interiors: float = follows_scale(0.0)
    """Height [m] above the ground from which a column's topmost surface (5 /m at scale 1) counts as a roof (in a
    raised area of roof_min_area or more): every 64 steps of the finest stage, what lies under it becomes as dense
    as the column's densest vertex, so that walls are opaque from the street (0: never; times the scale). Voxel
    only."""
    roof_min_area: float = follows_scale(0.05, 2)
    """Smallest raised area [m^2] that solid_interiors fills: a floater or a tree's crown is smaller than a house's
    roof (on the built-in tenth-scale towns, roofs are 0.15 m^2 or more and crowns 0.03 or less); 0.05 at scale 1,
    times the scale squared. Voxel only."""
    free_space: int = 0
    """Free-space evidence: every 64 steps of the finest stage, the vertices that this many training rays crossed
    unblocked (transmittance above 0.9 after them, on rays that end opaque) since the last time are emptied
    (0: never). Voxel only."""
    road_height: float = follows_scale(2.5)
    """Distance above the road from which the prior rays start [m] (the drone's height); 2.5 at scale 1."""
    holdout_every: int = 10
    """Every n-th aerial image is held out for evaluation."""
    pose_refine: bool | None = None
    """Optimise a per-image SE(3) correction of the camera poses. None: when the dataset says its poses are noisy
    (``"pose_noise": true`` in its transforms.json's ``nerfgym`` block, as ``nerfgym town --pose-noise-m`` writes)."""
    pose_lr: float = 1e-3
    """Adam learning rate of the pose rotation corrections [rad]."""
    pose_lr_translation: float = follows_scale(2e-4)
    """Adam learning rate of the pose translation corrections [m]; 2e-4 at scale 1."""
    pose_warmup: int = 100
    """Steps before pose refinement starts (the grid takes shape first: coarse before fine)."""
    sky_zenith: tuple[float, float, float] = (0.36, 0.56, 0.86)
    """Background colour straight up; aerial images never see the sky, so it is set, not learned."""
    sky_horizon: tuple[float, float, float] = (0.80, 0.86, 0.93)
    """Background colour at the horizon."""
    ground_band: float = 0.05
    """The background below the horizon (what a ray sees past the box's sides) takes the median colour of the
    aerial pixels showing the ground (z = 0) within this fraction of the box's extent from its sides: the world
    goes on as it ends. 0: the median of all training pixels. A fraction, the same at every scale."""
    eval_every: int = 400
    """Steps between held-out evaluations (the PSNR-against-time curve)."""
    checkpoint_minutes: float = 2.0
    """Wall time between checkpoints [min], or 50 times the last one's writing if longer (a large town's checkpoint
    takes seconds); one is always written at the end."""
    threads: int = 2
    """Chunks of rays the voxel kernels run at once, each on its own vertices into one gradient buffer
    (:func:`~nerfgym.field.voxel_kernels.ray_chunks`): fixed, so results do not depend on the machine's threads
    (voxel only)."""

    def __post_init__(self) -> None:
        if self.backend not in BACKENDS:
            raise ConfigError(f"FieldConfig.backend must be one of {BACKENDS}, got {self.backend!r}")
        if len(self.upsample_steps) != self.coarse_stages:
            raise ConfigError(f"FieldConfig.upsample_steps needs {self.coarse_stages} entries (coarse_stages), "
                              f"got {self.upsample_steps}")
        if self.resolution >> self.coarse_stages < 8:
            raise ConfigError(f"FieldConfig: resolution {self.resolution} is too small for {self.coarse_stages} "
                              "coarse stages")
        for name in scale_defaults(FieldConfig):  # None: left to follow the scene's scale
            value = getattr(self, name)
            if value is not None and not (math.isfinite(value) and value >= 0):
                raise ConfigError(f"FieldConfig.{name} must be a finite number >= 0 (or None: its default at the "
                                  f"scene's scale), got {value!r}")
        if not 0 <= self.road_prior_street <= 1 or self.road_prior_street_height == 0 or self.road_height == 0:
            raise ConfigError(f"FieldConfig: road_prior_street in [0, 1] and road_prior_street_height and road_height "
                              f"> 0 expected, got {self.road_prior_street}, {self.road_prior_street_height} and "
                              f"{self.road_height}")
        for name in ("free_space", "road_prior_warmup", "road_prior_free"):
            if getattr(self, name) < 0:
                raise ConfigError(f"FieldConfig.{name} must be >= 0, got {getattr(self, name)}")
        for name in ("max_steps", "batch_rays", "eval_every", "occupancy_every", "holdout_every", "threads",
                     "ema_every"):
            if getattr(self, name) < 1:
                raise ConfigError(f"FieldConfig.{name} must be >= 1, got {getattr(self, name)}")
        if not 0 <= self.ground_band < 0.5:
            raise ConfigError(f"FieldConfig.ground_band must be in [0, 0.5), got {self.ground_band}")
        if self.samples_per_voxel < 1:
            raise ConfigError(f"FieldConfig.samples_per_voxel must be >= 1, got {self.samples_per_voxel}")
        if self.lr < 0:
            raise ConfigError(f"FieldConfig.lr must be > 0, or 0 for the backend's own, got {self.lr}")

    def refuse_voxel_only(self, backend: str, scale: float = 1.0) -> None:
        """Raise ConfigError if an option of :data:`VOXEL_ONLY` is set away from its default (at the scene's
        ``scale``; None is the default) for ``backend``, a resolved backend name ("voxel" or "hashgrid")."""
        if backend == "voxel":
            return
        defaults = at_scale(FieldConfig(), scale).to_dict()
        for name in VOXEL_ONLY:
            value = getattr(self, name)
            if value is not None and not (value == defaults[name] or isinstance(value, float)
                                          and math.isclose(value, defaults[name], rel_tol=1e-9)):
                raise ConfigError(f"FieldConfig.{name} = {getattr(self, name)!r} applies to the voxel backend only; "
                                  f"the {backend} backend expects the default {defaults[name]!r} (or backend='voxel')")

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> FieldConfig:
        """The config a dict (a checkpoint's) describes; fields it predates take their defaults (``seed``, which
        older checkpoints kept here, is now the trainer's argument)."""
        d = {k: v for k, v in d.items() if k != "seed"}
        names = {f.name for f in fields(cls)}
        if set(d) - names:
            raise ConfigError(f"FieldConfig: unknown field(s) {sorted(set(d) - names)}")
        values: dict = {k: tuple(v) if isinstance(v, list) else v for k, v in d.items()}
        return cls(**values)
