"""The map-based localizer finding the car: particles and estimate against the truth on the map, over time.

The expert drives ``--route`` in the reference town; ``MapLocalizer`` starts with no pose and localizes
every frame on the field's surface bake. Writes a figure (the cloud at a few moments) and a GIF (every
``--every``-th frame of the first ``--frames``).

Run: python examples/localize_map.py --out docs/images/mcl.png --gif docs/images/mcl.gif
"""

from __future__ import annotations

import argparse
import io

import gymnasium as gym
import imageio.v3 as iio
import numpy as np

import nerfgym  # noqa: F401  (registers NerfCity-v0)
from nerfgym.agents.expert import rollout
from nerfgym.agents.imu import ImuConfig, simulate_imu
from nerfgym.agents.mcl import MapLocalizer, MCLConfig
from nerfgym.envs.city import NerfCityEnv
from nerfgym.io import atomic_write_bytes
from nerfgym.plots import draw_roads, pyplot, save_figure


def draw(ax, city, truth, k, particles, estimate, dt) -> None:
    draw_roads(ax, city.scene)
    ax.plot(truth[:, 0], truth[:, 1], color="0.6", lw=0.8)
    ax.scatter(particles[:, 0], particles[:, 1], s=1, color="tab:blue", alpha=0.4, label="particles")
    ax.plot(*truth[k, :2], "o", color="tab:green", ms=6, label="truth")
    ax.plot(*estimate[:2], "x", color="tab:red", ms=7, mew=2, label="estimate")
    err = np.linalg.norm(estimate[:2] - truth[k, :2])
    ax.set_title(f"t = {k * dt:.1f} s, {len(particles)} particles, error {err:.2f} m", fontsize=8)
    ax.set_xticks([])
    ax.set_yticks([])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--route", default="outer")
    parser.add_argument("--out", default="runs/mcl.png")
    parser.add_argument("--gif", default="runs/mcl.gif")
    parser.add_argument("--frames", type=int, default=60)
    parser.add_argument("--every", type=int, default=2)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()

    city = NerfCityEnv()
    drive = rollout(gym.make("NerfCity-v0", route=args.route, renderer="reference", start=0.0), seed=args.seed,
                    max_steps=args.frames)
    frames, truth, dt = np.stack(drive.observations), drive.poses(), city.config.dt
    rate, speed = simulate_imu(truth, dt, ImuConfig(seed=args.seed))
    loc = MapLocalizer(city, MCLConfig(seed=args.seed))
    snaps = []
    for k in range(len(frames)):
        before = loc.particles.copy()  # the cloud the frame weighs
        est = loc.update(frames[0]) if k == 0 else loc.step(frames[k], rate[k - 1], speed[k - 1], dt)
        snaps.append((k, before if k == 0 else loc.particles.copy(), est))
    plt = pyplot()
    moments = [0, 1, 3, len(snaps) - 1]
    fig, axes = plt.subplots(1, len(moments), figsize=(3.2 * len(moments), 3.4))
    for ax, m in zip(axes, moments, strict=True):
        draw(ax, city, truth, *snaps[m], dt)
    axes[0].legend(loc="lower left", fontsize=6)
    save_figure(fig, args.out)
    images = []
    for k, particles, est in snaps[::args.every]:
        fig, ax = plt.subplots(figsize=(3.6, 3.6), dpi=80)
        draw(ax, city, truth, k, particles, est, dt)
        buf = io.BytesIO()
        fig.tight_layout()
        fig.savefig(buf, format="png")
        plt.close(fig)
        images.append(iio.imread(buf.getvalue())[..., :3])
    atomic_write_bytes(args.gif, iio.imwrite("<bytes>", np.stack(images), extension=".gif", duration=150, loop=0))
    print(f"wrote {args.out} and {args.gif} ({len(images)} frames)")


if __name__ == "__main__":
    main()
