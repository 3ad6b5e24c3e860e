"""Table I, localization: Baseline (a pose network trained on reference-town views), Ours (the same network
trained on aerial-field views at the same poses) and Ours+IMU (Ours fused with a simulated gyro and wheel
odometry in an EKF), judged along the expert's drive of a route in the reference town."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from nerfgym.envs.city import NerfCityEnv
from nerfgym.experiments.driving import route_arg
from nerfgym.experiments.protocol import LocalizationProtocol
from nerfgym.experiments.seeds import experiment_seeds
from nerfgym.town.routes import Route

PAPER_METHODS = ("Baseline", "Ours")  # Ours+IMU comes with Ours
MAP_ROW = "Ours+IMU (map)"  # nerfgym's map-based localizer, not the paper's method
ODOMETRY_ROW = "IMU alone"  # the peer of Ours+IMU: the same odometry from the same start, no camera


def localization_experiment(protocol: LocalizationProtocol, scene: Path | None = None, real: str = "reference",
                            methods: tuple[str, ...] = PAPER_METHODS, networks: Path | None = None,
                            seed: int = 0) -> dict:
    """Train the pose network of each of ``methods`` (Baseline needs ``real="reference"``) and localize every
    frame of the expert's drive of ``protocol.route`` in ``real`` of ``scene`` (None: the default town), as the
    experiment run ``seed`` (each part seeded by its stream of :func:`nerfgym.experiments.seeds.experiment_seeds`).

    Each network's estimates are also fused with the IMU from the drive's known start pose (tracking, not global
    localization) by :func:`~nerfgym.agents.ekf.track`: the network's error on held-out views where it
    was trained is the noise's floor, raised to the estimates' error against the odometry over the drive's
    first 10 s, and the network is used only while it agrees with the motion and is informative. Ours+IMU is
    the paper's row; Baseline+IMU is not, it shows the filter with a network that works in the town; ``IMU
    alone`` is their peer, the same odometry from the same start. With ``protocol.particles``, the row
    ``Ours+IMU (map)`` is the map-based localizer (:mod:`nerfgym.agents.mcl`, not the paper's method), started
    with no pose: its RMSE is over the frames after it converged (``converged_after_s``; the whole drive and
    None if it never did). Networks are saved into ``networks`` when given. Returns ``table`` (a row per
    method: position and yaw RMSE), ``frames``, ``paths`` (the true path and each method's estimates, (T, 3)
    lists), ``ekf`` (per network: its noise and counts) and ``deployed_in``.
    """
    import gymnasium as gym

    import nerfgym  # noqa: F401  (registers NerfCity-v0)
    from nerfgym.agents.bc import BCConfig
    from nerfgym.agents.ekf import EKFConfig, PoseEKF, track
    from nerfgym.agents.expert import rollout
    from nerfgym.agents.imu import ImuConfig, dead_reckoning, simulate_imu
    from nerfgym.agents.posenet import train_pose
    from nerfgym.agents.poses import drivable_poses, pose_rmse, route_poses

    p, seeds = protocol, experiment_seeds(seed)
    scene_arg = None if scene is None else str(scene)
    city = NerfCityEnv(scene=scene_arg)  # the field, the camera and the road graph
    road = city.scene.road
    if p.sampling == "route":  # as the paper: the networks learn from drives of the trajectory
        route = Route.build(road, route_arg(p.route))
        width = float(road.get_lane(route.lanes[0]).width_at(0.0))
        poses = route_poses(route, p.views, np.random.default_rng(seeds["poses"]), width)
        val = route_poses(route, max(64, p.views // 8), np.random.default_rng(seeds["val_poses"]), width)
    else:
        poses = drivable_poses(road, p.views, np.random.default_rng(seeds["poses"]))
        val = drivable_poses(road, max(64, p.views // 8), np.random.default_rng(seeds["val_poses"]))
    drive = rollout(gym.make("NerfCity-v0", scene=scene_arg, route=route_arg(p.route), renderer=real, start=0.0),
                    seed=seeds["drive"])
    frames, truth = np.stack(drive.observations), drive.poses()
    dt = city.config.dt
    imu = ImuConfig(seed=seeds["imu"])
    rate, speed = simulate_imu(truth, dt, imu)  # the odometry both Ours+IMU and the map-based row integrate
    table, paths, ekf = {}, {"truth": truth.tolist()}, {}
    renders = {"Baseline": "reference", "Ours": "surface"}
    for method in [m for m in methods if real == "reference" or renders[m] == "surface"]:
        cfg = BCConfig(epochs=p.epochs, lr_final=p.lr_final, seed=seeds["training"])
        net, _ = train_pose(city.views(poses, renders[method]), poses, city.scene.bounds, cfg, progress=False)
        if networks is not None:
            net.save(networks / f"pose_{'default' if scene is None else scene.name}_{method}.pt")
        estimates = net.predict(frames)
        table[method], paths[method] = pose_rmse(estimates, truth), estimates.tolist()
        meas_std = net.error_std(city.views(val, renders[method]), val)
        ekf_filter = PoseEKF(meas_std, imu, EKFConfig(reinit_after=None))
        fused, stats = track(ekf_filter, estimates, rate, speed, dt, start=truth[0])
        table[f"{method}+IMU"] = {**pose_rmse(fused, truth), "estimates_used": stats["used"]}
        paths[f"{method}+IMU"], ekf[method] = fused.tolist(), {"meas_std_floor": meas_std.tolist(), **stats}
    if any(f"{m}+IMU" in table for m in methods):
        alone = dead_reckoning(truth[0], rate, speed, dt)
        table[ODOMETRY_ROW], paths[ODOMETRY_ROW] = pose_rmse(alone, truth), alone.tolist()
    if p.particles > 0:  # the map-based localizer: the field as a map, started with no pose (not the paper's)
        from nerfgym.agents.mcl import MapLocalizer, MCLConfig, converged_from, localize_drive

        found, _ = localize_drive(MapLocalizer(city, MCLConfig(particles=p.particles, seed=seeds["mcl"])), frames, rate,
                                  speed, dt)
        k = converged_from(np.linalg.norm(found[:, :2] - truth[:, :2], axis=1))
        after = 0 if k is None else k  # never converged: the whole drive
        table[MAP_ROW] = {**pose_rmse(found[after:], truth[after:]),
                          "converged_after_s": None if k is None else round(k * dt, 2)}
        paths[MAP_ROW] = found.tolist()
    return {"table": table, "frames": len(frames), "paths": paths, "ekf": ekf, "deployed_in": real}
