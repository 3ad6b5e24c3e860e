"""Does a voxel fit's step cost grow with the grid? The same batch of rays on the finest grid of two towns' fits
(``--grids``, default the default town's, ``--grid 3``, and ``--grid 6``'s), in one run.

Both grids have the default cell size (512, 652, 932 or 1492 vertices along the side for ``nerfgym town --grid`` 3,
4, 6 or 10, 52 high) and the same scene: a ground slab with boxes
on it, coloured at random, the occupancy grid on. Each step casts ``--rays`` aerial rays at random points of the
ground, as a fit's batch does, so that both grids see the same rays per step and touch about the same vertices.
After ``--warmup`` steps, ``--blocks`` blocks of ``--steps`` steps are timed per part
(:class:`~nerfgym.field.profile.StepProfile`), the two grids in turn, and each part's fastest block is kept (the
machine's speed varies). The figure is the ratio of the large grid's step to the small one's: 1.0 when a step's cost
follows the rays alone.

Run: python benchmarks/bench_step_area.py [--steps 16] [--blocks 4] [--warmup 32] [--rays 4096] [--grids 3 6]
(``--grids 3 10`` holds about 13 GB)
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from nerfgym.field.config import FieldConfig
from nerfgym.field.profile import StepProfile
from nerfgym.field.voxel import VoxelField
from nerfgym.grid import raw_density

COMMAND = "python benchmarks/bench_step_area.py"
PARTS = ("kernel", "gather", "optimiser", "upkeep")  # the optimiser with the lazy EMA
SIDES = {3: 512, 4: 652, 6: 932, 10: 1492}  # nerfgym town --grid G: its finest grid's vertices along a side
CELL = 0.0215  # [m] the default town's finest cell: its 11 m box over 512 vertices


def scene(field: VoxelField, rng: np.random.Generator) -> None:
    """A ground slab up to z = 0 and boxes (houses) on it, at random colours."""
    grid = field.grid
    nx, ny, nz = grid.shape[:3]
    ground = int(round(-field.box[0, 2] / CELL))
    grid[..., 1:] = rng.normal(0, 1, (nx, ny, nz, 3)).astype(np.float32)
    grid[:, :, :ground + 1, 0] = raw_density(50.0)
    for _ in range(nx * ny // 2000):
        x, y = rng.integers(0, nx - 20), rng.integers(0, ny - 20)
        grid[x:x + rng.integers(8, 20), y:y + rng.integers(8, 20), :ground + rng.integers(5, nz - ground), 0] = (
            raw_density(50.0))
    field.ema = grid.copy()


def rays(field: VoxelField, n: int, rng: np.random.Generator) -> tuple[np.ndarray, ...]:
    """``n`` rays from 3 m up at random ground points, tilted up to 30 deg, with random colour targets."""
    lo, hi = field.box
    target = np.column_stack([rng.uniform(lo[0], hi[0], n), rng.uniform(lo[1], hi[1], n), np.zeros(n)])
    tilt, azimuth = rng.uniform(0, np.radians(30), n), rng.uniform(0, 2 * np.pi, n)
    d = -np.column_stack([np.sin(tilt) * np.cos(azimuth), np.sin(tilt) * np.sin(azimuth), np.cos(tilt)])
    o = target - 3.0 * d
    return (o, d, rng.uniform(0, 1, n), rng.uniform(0, 1, (n, 3)), np.zeros(n), np.ones(n), np.zeros(n))


def make_field(side: int, rng: np.random.Generator) -> VoxelField:
    """The scene on a grid ``side`` vertices along x and y, its occupancy grid up to date."""
    extent = CELL * (side - 1)
    box = np.array([[0.0, 0.0, -0.1], [extent, extent, CELL * 51 - 0.1]])
    config = FieldConfig(resolution=side, coarse_stages=0, upsample_steps=(), occupancy_warmup=16)
    field = VoxelField(config, box, np.full(3, 0.5))
    scene(field, rng)
    field.update_occupancy()
    return field


def block(field: VoxelField, steps: int, rays_per_step: int, rng: np.random.Generator) -> dict[str, float]:
    """Milliseconds per step of each part, and of the whole step, over ``steps`` steps."""
    field.profile = prof = StepProfile()
    t0 = time.perf_counter()
    for _ in range(steps):
        prof.steps[""] += 1
        field.train_step(*rays(field, rays_per_step, rng), 1.0, False)
    return {**{p: prof.ms_per_step("", p) for p in PARTS}, "step": 1e3 * (time.perf_counter() - t0) / steps}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=16, help="steps per timed block")
    parser.add_argument("--blocks", type=int, default=4, help="timed blocks per grid, the two grids in turn")
    parser.add_argument("--warmup", type=int, default=32)
    parser.add_argument("--rays", type=int, default=4096)
    parser.add_argument("--grids", type=int, nargs=2, default=[3, 6], choices=sorted(SIDES),
                        help="the two towns (nerfgym town --grid G) whose finest grids are compared")
    args = parser.parse_args()
    rng = np.random.default_rng(0)
    fields = {f"--grid {g} ({SIDES[g]} x {SIDES[g]} x 52)": make_field(SIDES[g], rng) for g in args.grids}
    for field in fields.values():
        block(field, args.warmup, args.rays, rng)
    times: dict[str, list[dict[str, float]]] = {name: [] for name in fields}
    for _ in range(args.blocks):  # in turn, so that a slower spell of the machine falls on both
        for name, field in fields.items():
            times[name].append(block(field, args.steps, args.rays, rng))
    print("| grid | " + " | ".join(f"{p} [ms]" for p in PARTS) + " | step [ms] |")
    print("|---" * (len(PARTS) + 2) + "|")
    best = {name: {p: min(b[p] for b in blocks) for p in (*PARTS, "step")} for name, blocks in times.items()}
    for name, ms in best.items():
        print(f"| {name} | " + " | ".join(f"{ms[p]:.1f}" for p in PARTS) + f" | {ms['step']:.1f} |")
    small, large = (ms["step"] for ms in best.values())
    (a, b), area = args.grids, (SIDES[args.grids[1]] - 1) ** 2 / (SIDES[args.grids[0]] - 1) ** 2
    print(f"step cost, --grid {b} / --grid {a}: {large / small:.2f}x (area {area:.2f}x); "
          f"each figure the fastest of {args.blocks} blocks of {args.steps} steps")
    print(f"reproduce: {COMMAND} --steps {args.steps} --blocks {args.blocks} --warmup {args.warmup} --rays {args.rays} "
          f"--grids {a} {b}")


if __name__ == "__main__":
    main()
