"""Gymnasium environments (``nerfgym.envs``). NerfCity-v0 arrives with issue 4."""
