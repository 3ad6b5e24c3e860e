"""Experts, datasets, policies, deployment and localization (``nerfgym.agents``)."""
