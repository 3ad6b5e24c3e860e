"""Stable-Baselines3 pieces (needs the ``rl`` extra): the paper's network as a features extractor, the batched
env as an SB3 ``VecEnv``, and behaviour cloning of an SB3 policy (for DAgger, :func:`sb3_trainer`).

``PPO("CnnPolicy", env, policy_kwargs={"features_extractor_class": PaperCNN})``
"""

from __future__ import annotations

import copy
from collections.abc import Callable

import numpy as np
import torch
from stable_baselines3.common.policies import ActorCriticPolicy
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor
from stable_baselines3.common.vec_env import VecEnv
from torch import nn

from nerfgym.agents.models import conv_trunk
from nerfgym.envs.city import NerfCityVectorEnv
from nerfgym.envs.view import sub_env


class PaperCNN(BaseFeaturesExtractor):
    """Five conv layers of 8 filters (BN, ReLU) and two fully connected layers of 64.

    SB3 hands image observations over channel-first and scaled to [0, 1].
    """

    def __init__(self, observation_space, features_dim: int = 64) -> None:
        super().__init__(observation_space, features_dim)
        self.trunk = conv_trunk(observation_space.shape[0])
        with torch.no_grad():
            n = self.trunk(torch.zeros(1, *observation_space.shape)).shape[1]
        self.fc = nn.Sequential(nn.Linear(n, 64), nn.ReLU(), nn.Linear(64, features_dim), nn.ReLU())

    def forward(self, observations: torch.Tensor) -> torch.Tensor:
        return self.fc(self.trunk(observations))


class NerfCityVecEnv(VecEnv):
    """SB3's ``VecEnv`` over one natively batched :class:`~nerfgym.envs.city.NerfCityVectorEnv`.

    Every car is stepped and rendered in one call (SB3's ``DummyVecEnv`` would render them one by
    one). SB3 resets a finished episode in the same step and hands its last observation over as
    ``info["terminal_observation"]``; Gymnasium's vector env resets on the next step, so this adapter
    resets the finished cars at once (``reset_mask``).

    ``NerfCityVecEnv(num_envs=8, seed=0, route="loop")`` takes the env's options as keywords.
    """

    def __init__(self, num_envs: int, seed: int = 0, max_episode_steps: int = 1000, **options) -> None:
        self.venv = NerfCityVectorEnv(num_envs, max_episode_steps=max_episode_steps, **options)
        super().__init__(num_envs, self.venv.single_observation_space, self.venv.single_action_space)
        self._seed, self._actions = seed, np.zeros((num_envs, *self.venv.single_action_space.shape), np.float32)
        self._returns, self._lengths = np.zeros(num_envs), np.zeros(num_envs, np.int64)

    def reset(self):
        seeds = [self._seed + i if s is None else s for i, s in enumerate(self._seeds)]
        self._seed += self.num_envs  # a second reset() starts fresh episodes, as DummyVecEnv's does
        obs, _ = self.venv.reset(seed=seeds)
        self._reset_seeds()
        self._returns[:], self._lengths[:] = 0.0, 0
        return obs

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = actions

    def step_wait(self):
        obs, reward, terminated, truncated, info = self.venv.step(self._actions)
        done = terminated | truncated
        self._returns += reward
        self._lengths += 1
        infos: list[dict] = [{k: v[i] for k, v in info.items() if not k.startswith("_")} for i in range(self.num_envs)]
        if done.any():
            for i in np.flatnonzero(done):
                infos[i]["terminal_observation"] = sub_env(obs, i)
                infos[i]["TimeLimit.truncated"] = bool(truncated[i] and not terminated[i])
                infos[i]["episode"] = {"r": float(self._returns[i]), "l": int(self._lengths[i])}  # as Monitor reports
            obs, _ = self.venv.reset(options={"reset_mask": done})
            self._returns[done], self._lengths[done] = 0.0, 0
        return obs, reward.astype(np.float32), done, infos

    def close(self) -> None:
        self.venv.close()

    def get_attr(self, attr_name: str, indices=None) -> list:
        return [getattr(self.venv, attr_name)] * len(list(self._get_indices(indices)))

    def set_attr(self, attr_name: str, value, indices=None) -> None:
        raise AttributeError(f"NerfCityVecEnv: set_attr({attr_name!r}) is not supported; the cars share one config")

    def env_method(self, method_name: str, *method_args, indices=None, **method_kwargs) -> list:
        return [getattr(self.venv, method_name)(*method_args, **method_kwargs)] * len(list(self._get_indices(indices)))

    def env_is_wrapped(self, wrapper_class, indices=None) -> list[bool]:
        return [False] * len(list(self._get_indices(indices)))


def clone_behaviour(policy: ActorCriticPolicy, images: np.ndarray, actions: np.ndarray, epochs: int = 10,
                    batch_size: int = 64, lr: float = 1e-3, seed: int = 0) -> ActorCriticPolicy:
    """Fine-tune an SB3 actor-critic ``policy`` in place by behaviour cloning on (images (N, H, W, 3) uint8,
    actions (N, A)): the actions' negative log-likelihood under the policy's distribution (SB3's
    ``evaluate_actions``), Adam, ``epochs`` shuffled passes. The same seed gives the same policy."""
    rng = np.random.default_rng(seed)
    optimizer = torch.optim.Adam(policy.parameters(), lr=lr)
    target = torch.as_tensor(np.asarray(actions, np.float32), device=policy.device)
    policy.set_training_mode(True)
    for _ in range(epochs):
        for batch in np.array_split(rng.permutation(len(images)), max(1, len(images) // batch_size)):
            obs, _ = policy.obs_to_tensor(images[batch])  # channel-first and on the policy's device, as SB3 does
            _, log_prob, _ = policy.evaluate_actions(obs, target[batch])
            loss = -log_prob.mean()
            optimizer.zero_grad()
            loss.backward()
            optimizer.step()
    policy.set_training_mode(False)
    return policy


def sb3_trainer(policy: ActorCriticPolicy, warm: bool = False,
                **options) -> Callable[[np.ndarray, np.ndarray], ActorCriticPolicy]:
    """DAgger's ``train`` for an SB3 policy: each call fine-tunes a copy of ``policy`` (as given: fresh, or
    pretrained by PPO), or, ``warm``, of the last call's, on the aggregated data with :func:`clone_behaviour`
    (``options``: its epochs, batch size, learning rate, seed)."""
    last = [policy]

    def train(images: np.ndarray, actions: np.ndarray) -> ActorCriticPolicy:
        out = clone_behaviour(copy.deepcopy(last[-1] if warm else policy), images, actions, **options)
        last[:] = [out]
        return out

    return train
