"""Localization in the reference town: the pose network alone, and fused with an IMU in an EKF.

Trains the pose network on field views at poses drawn over every lane of the default town, then
drives the expert along a route in the *reference* town, regresses the pose from each frame, and
filters those estimates with a simulated gyro and wheel-speed sensor, starting from the drive's known
start pose (tracking, not global localization). Prints the position and yaw
RMSE of both and draws the three paths on the map (``--out``/localization.png).

Run: python examples/localize.py --route loop --views 4000 --epochs 40
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import gymnasium as gym
import numpy as np

import nerfgym  # noqa: F401  (registers NerfCity-v0)
from nerfgym.agents.bc import BCConfig
from nerfgym.agents.expert import expert_drive
from nerfgym.agents.localize import ImuConfig, drivable_poses, ekf_track, pose_rmse, simulate_imu, train_pose
from nerfgym.io import atomic_write_bytes
from nerfgym.plots import draw_roads, pyplot, save_figure


def drive(route: str, seed: int) -> tuple[np.ndarray, np.ndarray, float]:
    """The expert's drive along ``route`` in the reference town: frames (T, H, W, 3), true poses (T, 3), dt."""
    env = gym.make("NerfCity-v0", route=route, renderer="reference", start=0.0)
    frames, poses = expert_drive(env, seed)
    return frames, poses, env.unwrapped.config.dt


def plot(fleet, truth, net, fused, path: Path) -> None:
    fig, ax = pyplot().subplots(figsize=(5, 5), dpi=120)
    draw_roads(ax, fleet.scene)
    ax.plot(net[:, 0], net[:, 1], ".", ms=2, color="C3", label="network alone")
    ax.plot(fused[:, 0], fused[:, 1], "-", lw=1.2, color="C0", label="network + IMU (EKF)")
    ax.plot(truth[:, 0], truth[:, 1], "-", lw=1, color="k", label="true path")
    ax.legend(fontsize=7, loc="upper right")
    ax.set_title("Localization in the reference town")
    save_figure(fig, path)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--route", default="loop")
    parser.add_argument("--views", type=int, default=4000, help="field views to train the pose network on")
    parser.add_argument("--epochs", type=int, default=40)
    parser.add_argument("--lr-final", type=float, default=1e-4, help="cosine decay of the learning rate to this")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", default="runs/localize")
    args = parser.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)

    fleet = gym.make("NerfCity-v0").unwrapped.fleet  # the field, the camera and the road graph
    rng = np.random.default_rng(args.seed)
    poses = drivable_poses(fleet.scene.road, args.views, rng)
    print(f"rendering {len(poses)} field views ...", flush=True)
    images = fleet.views(poses)
    config = BCConfig(epochs=args.epochs, lr_final=args.lr_final, seed=args.seed)
    net, history = train_pose(images, poses, fleet.scene.bounds, config)
    net.save(out / "pose_net.pt")

    # the measurement noise the EKF assumes: the network's error on held-out field views
    val = drivable_poses(fleet.scene.road, 500, np.random.default_rng(args.seed + 1))
    meas_std = net.error_std(fleet.views(val), val)

    frames, truth, dt = drive(args.route, args.seed)
    estimates = net.predict(frames)
    imu = ImuConfig(seed=args.seed)
    rate, speed = simulate_imu(truth, dt, imu)
    # tracking: the filter knows where the drive starts (the network alone never does)
    fused, stats = ekf_track(estimates, rate, speed, dt, meas_std, imu, start=truth[0], reinit_after=None)
    alone, with_imu = pose_rmse(estimates, truth), pose_rmse(fused, truth)
    result = {"route": args.route, "views": args.views, "epochs": args.epochs, "seed": args.seed,
              "frames": len(frames), "field_val_std": meas_std.tolist(), "network": alone,
              "network_imu_ekf": with_imu, "ekf": stats}
    atomic_write_bytes(out / "localization.json", json.dumps(result, indent=1).encode())
    plot(fleet, truth, estimates, fused, out / "localization.png")
    print(f"field held-out error (std): position {np.hypot(*meas_std[:2]):.3f} m, "
          f"yaw {np.degrees(meas_std[2]):.1f} deg")
    print(f"reference town, route {args.route!r}, {len(frames)} frames:")
    print(f"  network alone:      position RMSE {alone['position_rmse_m']:.3f} m, "
          f"yaw RMSE {alone['yaw_rmse_deg']:.2f} deg")
    print(f"  network + IMU, EKF: position RMSE {with_imu['position_rmse_m']:.3f} m, "
          f"yaw RMSE {with_imu['yaw_rmse_deg']:.2f} deg ({stats['rejected']} of {len(frames) - 1} estimates gated out)")
    print(f"plot: {out / 'localization.png'}")


if __name__ == "__main__":
    main()
