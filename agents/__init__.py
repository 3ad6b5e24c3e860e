"""Experts, datasets and policies (``nerfgym.agents``). They arrive with issue 5."""
