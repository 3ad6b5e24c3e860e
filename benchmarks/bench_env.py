"""NerfCity-v0 steps/s against highway-env's ``highway-fast-v0`` with image observations, same run.

1. NerfCity-v0, 64x64 RGB from the field's surface bake (``renderer="surface"``, the default), one env
   (``gym.make``), random steering.
2. The same, 8 envs in one natively batched vector env (``gym.make_vec``): env steps/s in total.
3. The single env and the 8 batched on the volumetric bake (``renderer="volumetric"``).
4. The single env with the trivial flat renderer: what the env costs without the field.
5. highway-fast-v0 with a 64x64 grayscale image observation (its pygame renderer), random actions.

With ``--rss-steps N`` it also drives N steps and reports the process's resident memory along the
way (it must stay flat). Needs ``pip install pygame`` for the highway-env peer.

Run: python benchmarks/bench_env.py [--seconds 10] [--rss-steps 100000]
"""

from __future__ import annotations

import argparse
import os
import platform
import time

import gymnasium as gym
import numpy as np

import nerfgym  # noqa: F401  (registers NerfCity-v0)

COMMAND = "python benchmarks/bench_env.py"


def steps_per_second(env, seconds: float, vector: bool = False) -> float:
    """Env steps per second of random actions over ``seconds`` (after a warm-up), resets included."""
    env.reset(seed=0)
    env.action_space.seed(0)
    for _ in range(5):
        env.step(env.action_space.sample())
    n, t0 = 0, time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        _, _, term, trunc, _ = env.step(env.action_space.sample())
        if vector:
            n += env.num_envs
        else:
            n += 1
            if term or trunc:
                env.reset()
    return n / (time.perf_counter() - t0)


def rss_mb() -> float:
    import psutil

    return psutil.Process().memory_info().rss / 2**20


def long_rollout(steps: int) -> list[tuple[int, float]]:
    env = gym.make("NerfCity-v0")
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    marks, out = {1000, steps // 10, steps // 2, steps}, []
    for k in range(1, steps + 1):
        _, _, term, trunc, _ = env.step(rng.uniform(-0.3, 0.3, 1).astype(np.float32))
        if term or trunc:
            env.reset()
        if k in marks:
            out.append((k, rss_mb()))
            print(f"  after {k} steps: RSS {out[-1][1]:.0f} MB", flush=True)
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=10.0, help="timing per configuration [s]")
    parser.add_argument("--rss-steps", type=int, default=0, help="also drive this many steps, reporting RSS")
    args = parser.parse_args()

    single = steps_per_second(gym.make("NerfCity-v0"), args.seconds)
    batched = steps_per_second(gym.make_vec("NerfCity-v0", num_envs=8), args.seconds, vector=True)
    vol = steps_per_second(gym.make("NerfCity-v0", renderer="volumetric"), args.seconds)
    vol_batched = steps_per_second(gym.make_vec("NerfCity-v0", num_envs=8, renderer="volumetric"), args.seconds,
                                   vector=True)
    flat = steps_per_second(gym.make("NerfCity-v0", renderer="flat"), args.seconds)
    os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
    import highway_env  # noqa: F401

    obs_cfg = {"type": "GrayscaleObservation", "observation_shape": (64, 64), "stack_size": 1,
               "weights": [0.2989, 0.5870, 0.1140]}
    peer = steps_per_second(gym.make("highway-fast-v0", config={"observation": obs_cfg}), args.seconds)

    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, Python "
          f"{platform.python_version()}")
    print(f"NerfCity-v0, 64x64 RGB, surface bake, 1 env:       {single:8.1f} steps/s  ({single / peer:.1f}x the peer, "
          f"{single / vol:.1f}x volumetric)")
    print(f"NerfCity-v0, 64x64 RGB, surface bake, 8 batched:   {batched:8.1f} steps/s  ({batched / peer:.1f}x, "
          f"{batched / vol_batched:.1f}x volumetric)")
    print(f"NerfCity-v0, 64x64 RGB, volumetric bake, 1 env:    {vol:8.1f} steps/s  ({vol / peer:.1f}x)")
    print(f"NerfCity-v0, 64x64 RGB, volumetric bake, 8 batched:{vol_batched:8.1f} steps/s  ({vol_batched / peer:.1f}x)")
    print(f"NerfCity-v0, 64x64 RGB, flat renderer, 1 env:      {flat:8.1f} steps/s  (env without the field)")
    print(f"highway-fast-v0, 64x64 grayscale image (peer):    {peer:8.1f} steps/s")
    if args.rss_steps:
        marks = long_rollout(args.rss_steps)
        print(f"RSS after {marks[0][0]} steps {marks[0][1]:.0f} MB, after {marks[-1][0]} steps {marks[-1][1]:.0f} MB")
    print(f"reproduce: {COMMAND} --seconds {args.seconds:g}" + (f" --rss-steps {args.rss_steps}" if args.rss_steps
                                                                 else ""))


if __name__ == "__main__":
    main()
