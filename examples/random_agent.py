"""A random agent in NerfCity-v0, recorded as a video of the map view (car, route, camera inset).

Run: python examples/random_agent.py --out runs/random_agent
(needs moviepy for gymnasium's RecordVideo: `pip install nerfgym[video]`)
"""

from __future__ import annotations

import argparse

import gymnasium as gym
import numpy as np
from gymnasium.wrappers import RecordVideo

import nerfgym  # noqa: F401  (registers NerfCity-v0)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--out", default="runs/random_agent")
    parser.add_argument("--episodes", type=int, default=2)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()

    env = RecordVideo(gym.make("NerfCity-v0", render_mode="rgb_array"), args.out, episode_trigger=lambda e: True,
                      name_prefix="random")
    env.action_space.seed(args.seed)
    for episode in range(args.episodes):
        obs, info = env.reset(seed=args.seed + episode)
        total, steps, done = 0.0, 0, False
        action = np.zeros(env.action_space.shape, np.float32)
        while not done:
            # random steering as a random walk, so that the car wanders instead of shaking
            action = np.clip(0.9 * action + 0.3 * env.action_space.sample(), -1, 1).astype(np.float32)
            obs, reward, terminated, truncated, info = env.step(action)
            total, steps, done = total + reward, steps + 1, terminated or truncated
        why = next((k for k in ("is_success", "off_road", "off_route", "collision") if info[k]), "time limit")
        print(f"episode {episode}: {steps} steps, return {total:.1f}, ended by {why}")
    env.close()
    print(f"videos in {args.out}")


if __name__ == "__main__":
    main()
