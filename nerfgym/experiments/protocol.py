"""The protocol of ``nerfgym reproduce``: the sizes and seeds of every stage, as typed dataclasses.

``Protocol.full()`` is the paper's protocol at our scale, ``Protocol.quick()`` a smaller one (about 15
minutes on 2 cores with its 2 seeds), ``Protocol.tiny()`` a toy one for tests. The protocol holds two seeds,
``Protocol.world_seed`` (the towns and the fits) and ``Protocol.seed`` (the experiments run in that world, once
per seed of ``Protocol.experiment_seeds()``); every stage's own seed derives from one of them in
:mod:`nerfgym.experiments.seeds`, so no stage config below holds a seed.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, replace

from nerfgym.agents.augment import AugmentConfig
from nerfgym.agents.bc_config import BCConfig, Photometric
from nerfgym.agents.expert import ExpertConfig
from nerfgym.capture import CaptureConfig
from nerfgym.envs.config import BAKES, RENDERER_ALIASES
from nerfgym.envs.realcar import RealCar
from nerfgym.errors import ConfigError
from nerfgym.field.config import FieldConfig
from nerfgym.scale import follows_scale
from nerfgym.town.config import TownConfig

TINY_ROUTE = "0,0 1,0 1,1"  # two streets and a left turn: 4.9 m, a third of the loop


@dataclass(frozen=True)
class DaggerProtocol:
    """Table II's DAgger rows (Ours+DAgger, Ours+GV+DAgger): on-policy drives in the aerial field on the real car,
    labelled by the expert, in the place of the expert's field demos after the first (without demo noise they are
    the first one's frames again: the expert's drive from the route's start is deterministic), so every row has
    the same perturbation views and as many driven frames."""

    iterations: int = 4
    """DAgger iterations after the first training; 0: no DAgger rows."""
    episodes: int = 2
    """Drives per iteration, each from a random point of the route."""
    beta: float = 0.5
    """The expert drives a step with probability ``beta ** iteration``, the policy otherwise."""
    warm: bool = False
    """Each iteration fine-tunes the last policy on the aggregate instead of training a new one from scratch."""

    def __post_init__(self) -> None:
        if self.iterations < 0 or self.episodes < 1 or not 0 <= self.beta <= 1:
            raise ConfigError(f"DaggerProtocol: iterations >= 0, episodes >= 1 and 0 <= beta <= 1 expected, got {self}")

    def steps(self, frames: int) -> int:
        """Frames of one drive when the drives take the place of ``frames`` demo frames."""
        return max(1, frames // (self.iterations * self.episodes))


@dataclass(frozen=True)
class DrivingProtocol:
    """Table II: the driving methods' data, training and deployment, per route."""

    routes: tuple[str, ...] = ("loop", "outer", "zigzag")
    """Table II's trajectories 1-3, in order: named routes, or intersections separated by spaces."""
    demos: int = 3
    """Expert episodes per route (in the reference town for Imit, in the field for Ours)."""
    wander: float = follows_scale(0.05)
    """The reference town's demos are driven as a person drives: a slow lateral drift of this standard deviation
    [m; 0.05 at scale 1, the scene's scale times it when None] (3 s time constant) that the driver corrects
    (``collect_demos(wander=...)``); the field's demos are the expert's own drive, and the perturbation views are
    Ours' recovery data."""
    noise: float = 0.0
    """Steering noise injected at every step of every demo, as DART (the label stays the expert's); the
    protocol before the human-like demos used 0.1 and no wander."""
    augment: AugmentConfig = AugmentConfig(views=2000)
    """Perturbation views per route and field."""
    epochs: int = 100
    """Training epochs of every steering network."""
    car: RealCar | None = None
    """The deployed car's imperfections (latency, steering and speed errors, camera noise, exposure, motion blur),
    in the reference town only; None: those of the scene's car (``RealCar.for_car``); ``RealCar.ideal()``
    (``--ideal-car``): the simulator's perfect car."""
    renderer: str = "surface"
    """Which bake of a field the field-trained methods learn from: "surface" ("field" is an alias) or "volumetric"."""
    photometric: Photometric = Photometric(brightness=0.2)
    """Photometric augmentation of every method's training images alike (the real car's auto-exposure changes
    the town's brightness from frame to frame). Chosen by measurement: benchmarks/RESULTS.md, "Photometric
    augmentation of Table II's methods"."""
    lookahead: float | None = None
    """The pure-pursuit expert's lookahead [m] in every env of the experiment: its demos, its labels of the
    perturbation views and its own deployed row (``EnvConfig.lookahead``); None: the env's default."""
    expert: ExpertConfig = ExpertConfig()
    """The expert that drives the demos, labels DAgger's drives and drives its own deployed row (the perturbation
    views' labels are pure pursuit at the env's lookahead); ``ExpertConfig.anticipating()`` steers for where the
    real car will be."""
    dagger: DaggerProtocol = DaggerProtocol()
    """Table II's DAgger rows."""

    def env_options(self) -> dict:
        """Options of every env the experiment makes (``gym.make`` and ``deploy``)."""
        return {} if self.lookahead is None else {"lookahead": self.lookahead}

    def training(self, seed: int) -> BCConfig:
        """Every steering network's training config (all methods alike), seeded with ``seed``."""
        return BCConfig(epochs=self.epochs, photometric=self.photometric, seed=seed)

    def __post_init__(self) -> None:
        if RENDERER_ALIASES.get(self.renderer, self.renderer) not in BAKES:
            raise ConfigError(f"DrivingProtocol: renderer={self.renderer!r}, expected one of {BAKES}")
        if self.dagger.iterations and self.demos < 2:
            raise ConfigError(f"DrivingProtocol: demos >= 2 expected with DAgger rows (their drives take the place "
                              f"of the demos after the first), got demos={self.demos}; or dagger.iterations=0")
        if (not self.routes or self.demos < 1 or self.epochs < 1 or self.noise < 0 or (self.wander or 0.0) < 0
                or (self.lookahead is not None and self.lookahead <= 0)):
            raise ConfigError(f"DrivingProtocol: routes, demos >= 1, epochs >= 1, noise >= 0, wander >= 0 and "
                              f"lookahead > 0 or None expected, got {self}")


@dataclass(frozen=True)
class LocalizationProtocol:
    """Table I as the paper ran it: the pose networks, the EKF and the test drive, per scenario.

    Ours learns from field views over every lane of the town; Baseline from human-like drives of the route in the
    reference town, seen through the real car's camera (the paper's manually driven data); both are tested on
    the expert's drive of the route in the reference town, through that camera. Both get the same views budget
    and the same input and augmentation options below.
    """

    route: str = "outer"
    """The route the expert drives in the reference town; every frame of it is localized."""
    views: int = 4000
    """Training views of each pose network (Ours: field renders; Baseline: frames of its drives)."""
    sampling: str = "lanes"
    """Where Ours' poses are drawn: "lanes", over every lane of the town ("all feasible locations of the ground
    robot", the paper's protocol); "route", along the route that is then localized (an easier ablation)."""
    renderer: str = "surface"
    """Which bake of the field Ours' views are rendered from: "surface" ("field" is an alias) or "volumetric"."""
    wander: float = follows_scale(0.05)
    """Baseline's drives are driven as a person drives: a slow lateral drift of this standard deviation [m; 0.05 at
    scale 1] that
    the driver corrects, as Table II's reference demos (``collect_demos(wander=...)``)."""
    car: RealCar | None = None
    """The real car of the test drive and of Baseline's drives (its camera noise, exposure and motion blur are
    what the networks see in the town); None: the scene's car's (``RealCar.for_car``); ``RealCar.ideal()``: clean
    renders."""
    epochs: int = 100
    """Training epochs of each pose network."""
    lr_final: float | None = 1e-4
    """The learning rate decays (cosine) from 1e-2 to this; None: constant."""
    standardize: bool = True
    """Each input image's channels standardised by its own mean and std (``BCConfig.standardize``). Measured
    (``ablations/pose_levers.py``, benchmarks/RESULTS.md 2026-12-18): Ours 3.57 -> 3.25 m and Baseline 0.10 ->
    0.08 m at the full budget, Ours 3.49 -> 2.75 m at the quick one."""
    downsample: int = 1
    """Inputs area-averaged by this factor before the network (``BCConfig.downsample``)."""
    filters: int = 8
    """Filters of each conv layer of every pose network (``BCConfig.filters``; 8: the paper's)."""
    wide_filters: int = 32
    """Filters of each conv layer of the larger encoder's rows, Oracle (wide) and Ours (wide), not the paper's (0: no
    such rows). Measured at ``--quick`` (``ablations/pose_levers.py --method Oracle``, scenario 1, benchmarks/
    RESULTS.md 2026-12-25): Oracle 1.96 / 1.17 / 0.91 / 0.88 m with 8 / 16 / 32 / 64 filters."""
    camera_jitter: tuple[float, float, float] = (0.0, 0.0, 0.0)
    """Standard deviations of Ours' field cameras' height [m], pitch and roll [deg] about the car's camera, drawn per
    view as a car's suspension moves it (:func:`~nerfgym.cameras.offset_c2w`); zeros: none."""
    photometric: Photometric = Photometric()
    """Photometric augmentation of both networks' training images, the twin of ``DrivingProtocol.photometric``.
    Measured (``ablations/pose_levers.py``): it does not help Ours once the inputs are standardised."""
    particles: int = 3000
    """Particles of the map-based localizer while lost (``MCLConfig.particles``; 0: no map-based row)."""
    self_views: int = 8000
    """Frames of unlabeled drives (human-like drives of the route in the reference town, not the test drive) that
    the map-based localizer labels for Ours+self, trained on them and ``views`` field views drawn by
    ``self_sampling`` (a stated deviation, as DFNet's and MapNet+'s self-training on unlabeled images); 0, or
    ``particles`` 0: no Ours+self row. Twice the full protocol's ``views``: measured (``ablations/pose_levers.py
    --full --method Ours+self``, benchmarks/RESULTS.md 2026-12-25, session 23), Ours+self is 0.063-0.069 m with
    8000 against 0.083-0.090 m with 4000, below Baseline's 0.068-0.082 m on 6 of 6 runs (0 of 6 with 4000), at
    about an eighth more of a stage's time."""
    self_sampling: str = "route"
    """Where Ours+self's field views are drawn ("route" or "lanes", as ``sampling``): along the route its drives
    drive. Measured (``ablations/pose_levers.py --method Ours+self``, benchmarks/RESULTS.md 2026-12-25): at
    ``--quick`` over every lane 0.56 m, along the route 0.31 m, both with as many drives' frames as views."""

    def __post_init__(self) -> None:
        if min(self.particles, self.self_views, self.wide_filters) < 0 or self.filters < 1:
            raise ConfigError(f"LocalizationProtocol: particles, self_views, wide_filters >= 0 and filters >= 1 "
                              f"expected, got particles={self.particles}, self_views={self.self_views}, "
                              f"wide_filters={self.wide_filters}, filters={self.filters}")
        for name in ("sampling", "self_sampling"):
            if getattr(self, name) not in ("route", "lanes"):
                raise ConfigError(f"LocalizationProtocol.{name}: 'route' or 'lanes' expected, got "
                                  f"{getattr(self, name)!r}")
        if RENDERER_ALIASES.get(self.renderer, self.renderer) not in BAKES:
            raise ConfigError(f"LocalizationProtocol.renderer: one of {BAKES} or an alias {tuple(RENDERER_ALIASES)} "
                              f"expected, got {self.renderer!r}")
        if self.views < 1 or self.epochs < 1 or (self.wander or 0.0) < 0 or len(self.camera_jitter) != 3 or min(
                self.camera_jitter) < 0:
            raise ConfigError(f"LocalizationProtocol: views >= 1, epochs >= 1, wander >= 0 and camera_jitter three "
                              f"standard deviations >= 0 expected, got {self}")
        self.training(0)  # the network options' own checks

    def training(self, seed: int) -> BCConfig:
        """The pose networks' training config (both methods alike), seeded with ``seed``."""
        return BCConfig(epochs=self.epochs, lr_final=self.lr_final, standardize=self.standardize,
                        downsample=self.downsample, filters=self.filters, photometric=self.photometric, seed=seed)


@dataclass(frozen=True)
class Protocol:
    """Every stage of ``nerfgym reproduce``."""

    world_seed: int = 0
    """Seed of the world: the towns (their layouts and captures) and the fields' fits."""
    scale: float = 1.0
    """Size of the reference towns built (``TownConfig.scale``: 1 the paper's 1/10-scale town, 10 full size); every
    length of the other stages left None follows the scene's scale."""
    car: str | None = None
    """The towns' car (``TownConfig.car``: the ground capture's, the bakes', every env's and its ``RealCar``); None:
    the default for the scale (the passenger car at full size); "racecar@10" drives the paper's car at scale 10."""
    seed: int = 0
    """Seed of the first run of the experiments (demos, perturbation views, training, deployment)."""
    seeds: int = 3
    """Runs of every experiment (driving and localization), with experiment seeds ``seed``, ``seed + 1``, ...; the
    towns and fields are shared. The report gives their mean and spread."""
    scenarios: tuple[int, ...] = (1, 2, 3)
    """Table I's scenarios (house arrangements on the same roads); Table II drives the first."""
    capture: CaptureConfig = CaptureConfig()
    """The aerial and ground captures of every town."""
    fit: FieldConfig = FieldConfig(backend="voxel", max_steps=3600, max_minutes=30.0, road_prior_street=1.0)
    """Every fit (aerial, no-prior and ground-view fields alike), seeded from ``world_seed``. Fits run on the voxel
    backend (a GPU's hash grid would fit other fields) and stop at a step count, not at a time budget, so a
    seed gives the same fields on any machine (max_minutes is only a safety cap): 3600 steps take about
    9 minutes on 2 cores. The road prior's rays all graze the road (``road_prior_street`` 1.0): at the quick
    budget the vertical prior hazes the air the street looks through (benchmarks/RESULTS.md)."""
    driving: DrivingProtocol = DrivingProtocol()
    localization: LocalizationProtocol = LocalizationProtocol()

    def __post_init__(self) -> None:
        try:
            TownConfig(scale=self.scale, car=self.car)  # the town's checks of both
        except ConfigError as e:
            raise ConfigError(f"Protocol: {e}") from None
        if self.world_seed < 0 or self.seed < 0:
            raise ConfigError(f"Protocol: world_seed={self.world_seed} and seed={self.seed}, expected >= 0")
        if not self.scenarios:
            raise ConfigError("Protocol: no scenarios")
        if self.seeds < 1:
            raise ConfigError(f"Protocol: seeds={self.seeds}, expected >= 1")

    @classmethod
    def full(cls) -> Protocol:
        return cls()

    @classmethod
    def quick(cls) -> Protocol:
        # the full flight (100 aerial views): a fit's cost is its steps, not its images, and the map-based
        # localizer needs the views (on 60 it does not converge, benchmarks/RESULTS.md). max_minutes is a safety
        # cap, three times the 900 steps' time: at 10, a ground-view fit sharing the cores stopped at 896 steps
        return cls(seeds=2, capture=CaptureConfig(ground_images=100),
                   fit=FieldConfig(backend="voxel", max_steps=900, max_minutes=30.0, resolution=256, coarse_stages=1,
                                   upsample_steps=(150,), road_prior_street=1.0),
                   driving=DrivingProtocol(demos=2, augment=AugmentConfig(views=800), epochs=15,
                                           dagger=DaggerProtocol(iterations=3)),
                   localization=LocalizationProtocol(views=2000, epochs=15, self_views=2000))

    @classmethod
    def tiny(cls) -> Protocol:
        return cls(seeds=1, scenarios=(1,),
                   capture=CaptureConfig(aerial_width=48, aerial_height=36, lawnmower=3, orbit=6, ground_images=12,
                                         ground_width=32, ground_height=24),
                   fit=FieldConfig(backend="voxel", max_steps=40, resolution=64, coarse_stages=0, upsample_steps=(),
                                   batch_rays=1024, eval_every=1000),
                   driving=DrivingProtocol(routes=(TINY_ROUTE,), demos=2, augment=AugmentConfig(views=64), epochs=2,
                                           dagger=DaggerProtocol(iterations=1, episodes=1)),
                   localization=LocalizationProtocol(route=TINY_ROUTE, views=128, epochs=2, particles=200,
                                                             self_views=64, wide_filters=16))

    def experiment_seeds(self) -> list[int]:
        """The experiments' seeds, one per run: ``seed``, ``seed + 1``, ..."""
        return [self.seed + k for k in range(self.seeds)]

    def with_routes(self, routes: tuple[str, ...]) -> Protocol:
        """The same protocol on other trajectories: Table II drives ``routes``, Table I localizes along the first."""
        return replace(self, driving=replace(self.driving, routes=tuple(routes)),
                       localization=replace(self.localization, route=routes[0]))

    def to_dict(self) -> dict:
        return json.loads(json.dumps(asdict(self)))

