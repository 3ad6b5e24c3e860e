"""Table I, localization, as the paper ran it: Baseline (a pose network trained on frames of human-like drives of
the route in the reference town, through the real car's camera), Ours (the same network trained on aerial-field
views over every lane) and Ours+IMU (Ours fused with a simulated gyro and wheel odometry in an EKF), judged
along the expert's drive of the route in the reference town, through the real car's camera. ``Oracle`` (not the
paper's) is the same network trained on the reference town's own renders at Ours' poses: the task's floor with
perfect training views, so that Ours' error splits into the task's (Oracle's) and the field's (Ours - Oracle).
``Ours+self`` (not the paper's) learns from frames of unlabeled drives in the reference town, labelled by the
map-based localizer on the field (self-training), and field views along the route: aerial data plus unlabeled
drives, no true pose. ``Oracle (wide)`` and ``Ours (wide)`` (not the paper's) are Oracle and Ours with a larger
encoder (``LocalizationProtocol.wide_filters`` filters per conv layer instead of the paper's 8)."""

from __future__ import annotations

from dataclasses import replace
from functools import cache
from pathlib import Path

import numpy as np

from nerfgym.envs.city import NerfCityEnv
from nerfgym.envs.realcar import RealCar
from nerfgym.experiments.driving import route_arg
from nerfgym.experiments.protocol import LocalizationProtocol
from nerfgym.experiments.seeds import experiment_seeds
from nerfgym.scale import at_scale
from nerfgym.town.routes import Route

PAPER_METHODS = ("Baseline", "Ours")  # Ours+IMU comes with Ours
ORACLE_ROW = "Oracle"  # Ours' network and poses, the reference town's renders: the task without the field's errors
SELF_ROW = "Ours+self"  # Ours' field views and unlabeled drives labelled by the map-based localizer
WIDE = " (wide)"  # a row's method with the larger encoder (LocalizationProtocol.wide_filters)
ORACLE_WIDE_ROW, OURS_WIDE_ROW = ORACLE_ROW + WIDE, "Ours" + WIDE
TABLE_I_METHODS = (*PAPER_METHODS, ORACLE_ROW, SELF_ROW, ORACLE_WIDE_ROW, OURS_WIDE_ROW)
MAP_ROW = "Ours+IMU (map)"  # nerfgym's map-based localizer, not the paper's method
MAP_FROM_NET_ROW = "Ours+IMU (map, from Ours)"  # the same, started around Ours' first estimate
ODOMETRY_ROW = "IMU alone"  # the peer of Ours+IMU: the same odometry from the same start, no camera


def localization_experiment(protocol: LocalizationProtocol, scene: Path | None = None, real: str = "reference",
                            methods: tuple[str, ...] = TABLE_I_METHODS, networks: Path | None = None,
                            seed: int = 0) -> dict:
    """Train the pose network of each of ``methods`` (Baseline and Oracle need ``real="reference"``) and localize every
    frame of the expert's drive of ``protocol.route`` in ``real`` of ``scene`` (None: the default town), as the
    experiment run ``seed`` (each part seeded by its stream of :func:`nerfgym.experiments.seeds.experiment_seeds`).

    Each network's estimates are also fused with the IMU from the drive's known start pose (tracking, not global
    localization) by :func:`~nerfgym.agents.ekf.track`: the network's error on held-out views where it
    was trained is the noise's floor, raised in x and y to the estimates' error against the odometry over the
    drive's first 10 s, and the network is used only while it agrees with the motion and is informative. Ours+IMU is
    the paper's row; Baseline+IMU is not, it shows the filter with a network that works in the town; ``IMU
    alone`` is their peer, the same odometry from the same start. With ``protocol.particles``, the row
    ``Ours+IMU (map)`` is the map-based localizer (:mod:`nerfgym.agents.mcl`, not the paper's method), started
    with no pose: its RMSE is over the frames after it converged (``converged_after_s``; the whole drive and
    None if it never did). Networks are saved into ``networks`` when given. Returns ``table`` (a row per
    method: position and yaw RMSE), ``frames``, ``paths`` (the true path and each method's estimates, (T, 3)
    lists), ``ekf`` (per network: its noise and counts), ``seconds`` (the wall time of each part) and ``deployed_in``.
    """
    import gymnasium as gym

    import nerfgym  # noqa: F401  (registers NerfCity-v0)
    from nerfgym.agents.expert import rollout
    from nerfgym.agents.imu import ImuConfig, dead_reckoning, simulate_imu
    from nerfgym.agents.mcl import MapLocalizer, MCLConfig, converged_from, localize_drive
    from nerfgym.agents.posenet import train_pose
    from nerfgym.agents.poses import pose_rmse
    from nerfgym.field.profile import StepProfile

    p, seeds, clock = protocol, experiment_seeds(seed), StepProfile()
    scene_arg = None if scene is None else str(scene)
    city = NerfCityEnv(scene=scene_arg, route=route_arg(p.route))  # the field, the camera and the road graph
    p = at_scale(p, city.scene.scale)  # the lengths left None, at the scene's scale
    car = (p.car or RealCar.for_car(city.config.car)) if real == "reference" else RealCar.ideal()
    # the real car's camera is the real town's
    n_val = max(64, p.views // 8)
    dt = city.config.dt
    imu = ImuConfig(seed=seeds["imu"], scale=city.scene.scale, wheelbase=city.config.wheelbase)
    localizer = MapLocalizer(city, MCLConfig(particles=p.particles, seed=seeds["mcl"])) if p.particles else None
    chosen = [m for m in methods if (real == "reference" or m.removesuffix(WIDE) == "Ours")  # the others need the town
              and (m != SELF_ROW or (localizer is not None and p.self_views))
              and (not m.endswith(WIDE) or p.wide_filters)]

    def reference(**options):
        return gym.make("NerfCity-v0", scene=scene_arg, route=route_arg(p.route), renderer="reference",
                        **car.options(), **options)

    if SELF_ROW in chosen:  # Ours+self's unlabeled drives' frames, labelled by the localizer (truth: to measure them)
        with clock.part("self labels"):
            self_frames, self_labels, self_truth = self_labelled(
                localizer, reference(start=0.0), p.self_views, p.wander, seeds["self_drives"],
                replace(imu, seed=seeds["self_drives"]))

    def training_views(method: str) -> tuple[np.ndarray, ...]:
        """(images, poses) to train on and (images, poses) held out, for ``method``."""
        method = method.removesuffix(WIDE)  # the same views, a larger encoder
        if method == "Baseline":  # the paper's manually driven data: whole drives of the route in the real town
            with clock.part("views"):
                return (*drive_frames(reference(start=0.0), p.views, p.wander, seeds["poses"]),
                        *drive_frames(reference(start=0.0), n_val, p.wander, seeds["val_poses"]))
        renderer = "reference" if method == ORACLE_ROW else p.renderer  # the same poses: the same streams' seeds
        sampling = p.self_sampling if method == SELF_ROW else p.sampling
        images, poses = field_views(p.views, seeds["poses"], renderer, sampling)
        if method == SELF_ROW:  # the field's views and the unlabeled drives' frames, labelled by the localizer
            images, poses = np.concatenate([images, self_frames]), np.concatenate([poses, self_labels])
        return images, poses, *field_views(n_val, seeds["val_poses"], renderer, sampling)

    @cache
    def field_views(n: int, stream_seed: int, renderer: str, sampling: str) -> tuple[np.ndarray, np.ndarray]:
        """Ours' (images, poses): ``n`` renders by ``renderer`` at poses drawn by ``sampling``, the cameras jittered
        by ``camera_jitter``."""
        rng = np.random.default_rng(stream_seed)
        poses = sample_poses(city, p, n, rng, sampling)
        std = np.array(p.camera_jitter) * (1.0, np.pi / 180, np.pi / 180)
        offsets = rng.normal(0.0, 1.0, (n, 3)) * std if std.any() else None
        with clock.part("views"):
            return city.views(poses, renderer, offsets=offsets), poses

    with clock.part("test drive"):
        drive = rollout(gym.make("NerfCity-v0", scene=scene_arg, route=route_arg(p.route), renderer=real, start=0.0,
                                 **car.options()), seed=seeds["drive"])
    frames, truth = np.stack(drive.observations), drive.poses()
    rate, speed = simulate_imu(truth, dt, imu)  # the odometry both Ours+IMU and the map-based row integrate
    table, paths, ekf, ours_start = {}, {"truth": truth.tolist()}, {}, None
    for method in chosen:
        images, poses, val_images, val = training_views(method)
        training = p.training(seeds["training"])
        training = replace(training, filters=p.wide_filters) if method.endswith(WIDE) else training
        with clock.part(f"train {method}"):
            net, _ = train_pose(images, poses, city.scene.bounds, training, progress=False)
        if networks is not None:
            net.save(networks / f"pose_{'default' if scene is None else scene.name}_{method}.pt")
        estimates = net.predict(frames)
        table[method], paths[method] = pose_rmse(estimates, truth), estimates.tolist()
        if method == SELF_ROW:  # how good its labels were (measured against the truth, after training)
            error = np.linalg.norm(self_labels[:, :2] - self_truth[:, :2], axis=1)
            table[method] |= {"self_labels": len(error),
                              "self_label_rmse_m": float(np.sqrt(np.mean(error**2))) if len(error) else None}
        meas_std = net.error_std(val_images, val)
        if method == "Ours":
            ours_start = (estimates[0], meas_std)  # the map-based localizer's start in MAP_FROM_NET_ROW
        fused, stats = fused_track(estimates, meas_std, truth[0], rate, speed, dt, imu)
        table[f"{method}+IMU"] = {**pose_rmse(fused, truth), "estimates_used": stats["used"]}
        paths[f"{method}+IMU"], ekf[method] = fused.tolist(), {"meas_std_floor": meas_std.tolist(), **stats}
    if any(f"{m}+IMU" in table for m in methods):
        alone = dead_reckoning(truth[0], rate, speed, dt, imu.wheelbase)
        table[ODOMETRY_ROW], paths[ODOMETRY_ROW] = pose_rmse(alone, truth), alone.tolist()
    # the map-based localizer: the field as a map, started with no pose, and around Ours' estimate (not the paper's)
    for row, start in ((MAP_ROW, None), (MAP_FROM_NET_ROW, ours_start)):
        if localizer is None or (row == MAP_FROM_NET_ROW and start is None):
            continue
        with clock.part(row):
            found, _ = localize_drive(localizer, frames, rate, speed, dt, *(start or (None, None)))
        k = converged_from(np.linalg.norm(found[:, :2] - truth[:, :2], axis=1), localizer.config.locked)
        after = 0 if k is None else k  # never converged: the whole drive
        table[row] = {**pose_rmse(found[after:], truth[after:]),
                      "converged_after_s": None if k is None else round(k * dt, 2)}
        paths[row] = found.tolist()
    return {"table": table, "frames": len(frames), "paths": paths, "ekf": ekf, "deployed_in": real,
            "seconds": {part: round(t, 1) for part, t in clock.seconds[""].items()}}


def fused_track(estimates: np.ndarray, meas_std: np.ndarray, start: np.ndarray, rate: np.ndarray, speed: np.ndarray,
                dt: float, imu) -> tuple[np.ndarray, dict]:
    """A network's estimates (T, 3) fused with the odometry (T-1,) each from the known ``start`` (3,), as Table I's
    "+IMU" rows are: :func:`~nerfgym.agents.ekf.track` with ``meas_std`` (3,) the held-out floor, ``imu`` the
    sensor's :class:`~nerfgym.agents.imu.ImuConfig` (its scale the filter's), no restarts."""
    from nerfgym.agents.ekf import EKFConfig, PoseEKF, track

    ekf = PoseEKF(meas_std, imu, EKFConfig(reinit_after=None, scale=imu.scale))
    return track(ekf, estimates, rate, speed, dt, start=start)


def sample_poses(city: NerfCityEnv, protocol: LocalizationProtocol, n: int, rng: np.random.Generator,
                 sampling: str) -> np.ndarray:
    """(n, 3) poses for field views: over every lane of ``city``'s town ("lanes"), or along the protocol's route
    ("route")."""
    from nerfgym.agents.poses import drivable_poses, route_poses

    road = city.scene.road
    if sampling == "lanes":
        return drivable_poses(road, n, rng)
    route = Route.build(road, route_arg(protocol.route))
    return route_poses(route, n, rng, float(road.get_lane(route.lanes[0]).width_at(0.0)))


def drive_frames(env, n: int, wander: float, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """``n`` frames (n, H, W, 3) uint8 and their true poses (n, 3), drawn at random from human-like drives of
    ``env``'s route (:func:`~nerfgym.agents.demos.collect_rollouts` with ``wander``; each drive from the route's
    start, so that they cover all of it), driven until there are ``n`` of them."""
    from nerfgym.agents.demos import collect_rollouts, demo_arrays

    images: list[np.ndarray] = []
    poses: list[np.ndarray] = []
    while (have := sum(len(i) for i in images)) < n:
        data = demo_arrays(collect_rollouts(env, 1, seed + len(images), wander=wander))
        images.append(data["images"])
        poses.append(data["poses"])
    pick = np.random.default_rng(seed).permutation(have)[:n]
    return np.concatenate(images)[pick], np.concatenate(poses)[pick]


def self_labelled(localizer, env, n: int, wander: float, seed: int, imu) -> tuple[np.ndarray, ...]:
    """``n`` frames (n, H, W, 3) of human-like drives of ``env``'s route, labelled (n, 3) by the map-based
    ``localizer`` from the frames and the simulated IMU's readings (``imu``) alone, and their true poses (n, 3),
    returned only to measure the labels. Each drive is localized from no pose; the frames kept are those on which
    the cloud is converged (its own spread, not the truth) from one second after it first converged and after its
    last jump (an estimate that moved from the last by more than the localizer's ``locked`` distance beyond what
    the odometry says: a cloud that locked on a look-alike place, then found the right one). The frames before
    that are localized again backwards in time from there (the odometry reversed, the cloud started around that
    frame's estimate, as a smoother's backward pass), and kept where that cloud is converged, but for the frames
    from its first jump to one second after its last: otherwise no drive would label the route's first seconds,
    where every drive starts. Drawn at random from as many drives as it takes (fewer frames when 4 n frames
    driven were not enough)."""
    from nerfgym.agents.demos import collect_rollouts
    from nerfgym.agents.imu import simulate_imu
    from nerfgym.agents.mcl import localize_drive

    dt, c = env.unwrapped.config.dt, localizer.config
    settle = round(1.0 / dt)
    images: list[np.ndarray] = []
    labels: list[np.ndarray] = []
    truths: list[np.ndarray] = []
    driven, k = 0, 0
    while sum(len(i) for i in images) < n and driven < 4 * n:
        drive = collect_rollouts(env, 1, seed + k, wander=wander)[0]
        frames, truth = np.stack(drive.observations), drive.poses()
        rate, speed = simulate_imu(truth, dt, replace(imu, seed=imu.seed + k))  # the sensor, not a label
        found, converged = localize_drive(localizer, frames, rate, speed, dt)
        jumps, first = _jumps(found, speed, dt, c.locked), np.flatnonzero(converged)
        start = max(first[0] if len(first) else len(frames), jumps[-1] if len(jumps) else 0) + settle
        keep = converged & (np.arange(len(frames)) >= start)
        if 0 < start < len(frames):  # the backward pass over the frames before it
            back_speed = -speed[:start][::-1]
            back, held = localize_drive(localizer, frames[start::-1], -rate[:start][::-1], back_speed, dt,
                                        found[start], np.array([c.converged, c.converged, 0.1]))
            back_jumps = _jumps(back, back_speed, dt, c.locked)
            if len(back_jumps):
                held[back_jumps[0]:back_jumps[-1] + settle] = False
            found[:start], keep[:start] = back[:0:-1], held[:0:-1]
        images.append(frames[keep])
        labels.append(found[keep])
        truths.append(truth[keep])
        driven, k = driven + len(frames), k + 1
    pick = np.random.default_rng(seed).permutation(sum(len(i) for i in images))[:n]
    return tuple(np.concatenate(x)[pick] for x in (images, labels, truths))


def _jumps(found: np.ndarray, speed: np.ndarray, dt: float, locked: float) -> np.ndarray:
    """Frames at which estimates (T, 3) moved from the last by more than ``locked`` [m] beyond what the wheel speed
    (T-1,) [m/s] over ``dt`` [s] says."""
    moved = found[:-1, :2] + (speed * dt)[:, None] * np.stack([np.cos(found[:-1, 2]), np.sin(found[:-1, 2])], 1)
    return np.flatnonzero(np.linalg.norm(found[1:, :2] - moved, axis=1) > locked) + 1
