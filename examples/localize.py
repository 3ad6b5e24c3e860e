"""Localization in the reference town: the pose network alone, and fused with an IMU in an EKF.

Trains the pose network on field views at poses drawn over every lane of the default town, then
drives the expert along a route in the *reference* town on the real car (``RealCar``: its camera's noise,
exposure and blur are what the network sees), regresses the pose from each frame, and
filters those estimates with a simulated gyro and wheel-speed sensor, starting from the drive's known
start pose (tracking, not global localization): the localization experiment of ``nerfgym reproduce``
(:func:`nerfgym.experiments.localization_experiment`) for "Ours". Prints the position and yaw RMSE of
both and draws the three paths on the map (``--out``/localization.png).

Run: python examples/localize.py --route loop --views 4000 --epochs 40
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from nerfgym.envs.scene import load_scene
from nerfgym.experiments import LocalizationProtocol, localization_experiment
from nerfgym.io import atomic_write_bytes
from nerfgym.plots import draw_roads, pyplot, save_figure


def plot(paths: dict, path: Path) -> None:
    truth, net, fused = (np.asarray(paths[k]) for k in ("truth", "Ours", "Ours+IMU"))
    fig, ax = pyplot().subplots(figsize=(5, 5), dpi=120)
    draw_roads(ax, load_scene())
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

    protocol = LocalizationProtocol(route=args.route, views=args.views, epochs=args.epochs, lr_final=args.lr_final)
    print(f"training the pose network on {args.views} field views, then localizing in the reference town ...",
          flush=True)
    result = localization_experiment(protocol, methods=("Ours",), networks=out, seed=args.seed)
    atomic_write_bytes(out / "localization.json", json.dumps({"protocol": vars(args), **result}, indent=1).encode())
    plot(result["paths"], out / "localization.png")
    ekf = result["ekf"]["Ours"]
    for name, std in (("field held-out", ekf["meas_std_floor"]), ("measured by the EKF on the drive", ekf["meas_std"])):
        print(f"network error, {name}: position {np.hypot(*std[:2]):.3f} m, yaw {np.degrees(std[2]):.1f} deg")
    print(f"reference town, route {args.route!r}, {result['frames']} frames:")
    for name, row in (("network alone", result["table"]["Ours"]), ("network + IMU, EKF", result["table"]["Ours+IMU"])):
        print(f"  {name + ':':20s}position RMSE {row['position_rmse_m']:.3f} m, yaw RMSE {row['yaw_rmse_deg']:.2f} deg")
    print(f"  ({ekf['used']} of {result['frames'] - 1} estimates used; plot: {out / 'localization.png'})")


if __name__ == "__main__":
    main()
