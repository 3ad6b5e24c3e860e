"""Where a fit's time goes: wall seconds per part of a training step, per stage of the coarse-to-fine grid.

Off unless a :class:`StepProfile` is handed to the trainer (``Trainer.profile``), which passes it to its field:
a part is then timed where it runs (:func:`timed`), with one clock read on each side. Read by
``benchmarks/bench_field.py --profile``.
"""

from __future__ import annotations

import time
from collections import defaultdict
from contextlib import contextmanager, nullcontext


class StepProfile:
    """Seconds per (stage, part) and steps per stage; ``stage`` is set by whoever knows it (the trainer)."""

    def __init__(self) -> None:
        self.stage = ""
        self.seconds: dict[str, dict[str, float]] = defaultdict(lambda: defaultdict(float))
        self.calls: dict[str, dict[str, int]] = defaultdict(lambda: defaultdict(int))
        self.steps: dict[str, int] = defaultdict(int)

    @contextmanager
    def part(self, name: str):
        t0 = time.perf_counter()
        try:
            yield
        finally:
            self.seconds[self.stage][name] += time.perf_counter() - t0
            self.calls[self.stage][name] += 1

    def ms_per_step(self, stage: str, part: str) -> float:
        return 1e3 * self.seconds[stage][part] / max(1, self.steps[stage])


def timed(profile: StepProfile | None, name: str):
    """``profile.part(name)``, or a context that does nothing when there is no profile."""
    return nullcontext() if profile is None else profile.part(name)
