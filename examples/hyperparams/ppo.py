"""rl-zoo3 hyperparameters for PPO on NerfCity-v0 (the values examples/train_ppo.py uses too).

    python -m rl_zoo3.train --algo ppo --env NerfCity-v0 --gym-packages nerfgym \
        --conf-file examples/hyperparams/ppo.py --seed 0

rl-zoo3 steps its own DummyVecEnv of ``n_envs`` single envs; examples/train_ppo.py steps the natively
batched env instead (all cars rendered in one call).
"""

from nerfgym.agents.sb3 import PaperCNN

hyperparams = {
    "NerfCity-v0": dict(
        policy="CnnPolicy",
        n_envs=8,
        n_timesteps=2e5,
        n_steps=128,
        batch_size=256,
        n_epochs=4,
        learning_rate=3e-4,
        gamma=0.98,
        gae_lambda=0.95,
        clip_range=0.2,
        ent_coef=0.0,
        vf_coef=0.5,
        max_grad_norm=0.5,
        policy_kwargs=dict(features_extractor_class=PaperCNN),
    )
}
