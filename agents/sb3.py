"""Stable-Baselines3 pieces (needs the ``rl`` extra): the paper's network as a features extractor.

``PPO("CnnPolicy", env, policy_kwargs={"features_extractor_class": PaperCNN})``
"""

from __future__ import annotations

import torch
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor
from torch import nn

from nerfgym.agents.models import conv_trunk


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
