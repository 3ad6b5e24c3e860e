"""Named stages, each run once: a stage's result is kept in ``OUT/stages/NAME.json`` beside the key it was
computed for (the protocol fields it reads, what it was built on, and the nerfgym version), so a rerun, or
a resume after a kill, skips every stage whose key is unchanged."""

from __future__ import annotations

import json
import os
import re
import time
from collections.abc import Callable
from pathlib import Path

from nerfgym.io import atomic_write_bytes
from nerfgym.workers import process_pool

# 3: scenes carry the surface bake (surface.npz); 4: every stage's seed derives from the protocol's two
# (nerfgym.experiments.seeds). Stages cached by an older version are recomputed.
STAGE_FORMAT, STAGE_VERSION = "nerfgym.reproduce_stage", 4


class Stages:
    """Runs named stages into ``out/stages/``."""

    def __init__(self, out: Path, quiet: bool = False) -> None:
        self.out, self.quiet = Path(out), quiet
        (self.out / "stages").mkdir(parents=True, exist_ok=True)
        self.log_path = self.out / "reproduce.log"
        self.seconds: dict[str, float] = {}
        self.ran: dict[str, dict] = {}  # the results of the stages that ran (not read from the cache)

    def log(self, message: str) -> None:
        line = f"{time.strftime('%H:%M:%S')} {message}"
        with open(self.log_path, "a") as f:
            f.write(line + "\n")
        if not self.quiet:
            print(line, flush=True)

    def run(self, name: str, key: dict, fn: Callable[[], dict], rerun: bool = False) -> dict:
        """``fn()``'s result, from the cache when ``name`` ran before with the same ``key`` (JSON-able) and
        ``rerun`` is false."""
        cached = self._cached(name, key, rerun)
        if cached is not None:
            return cached
        self.log(f"{name}: running")
        t0 = time.perf_counter()
        return self._record(name, key, fn(), time.perf_counter() - t0)

    def run_many(self, jobs: list[tuple[str, dict, Callable[[], dict]]], rerun: bool = False,
                 workers: int | None = None) -> dict[str, dict]:
        """Each job's (name, key, fn) result, as :meth:`run`; those not cached run in ``workers`` processes (default:
        one per core, at most one per job) of :func:`nerfgym.workers.process_pool`: one torch and one numba
        thread each, so that the numbers do not depend on how many run at once, and each ends with this process.
        Returns name -> result."""
        from concurrent.futures import as_completed

        results = {name: self._cached(name, key, rerun) for name, key, _ in jobs}
        todo = [(name, key, fn) for name, key, fn in jobs if results[name] is None]
        if todo:
            n = max(1, min(len(todo), workers or os.cpu_count() or 1))
            with process_pool(n) as pool:
                for name, _, _ in todo:
                    self.log(f"{name}: running ({n} at a time, in the order listed)")
                futures = {pool.submit(_timed, fn): (name, key) for name, key, fn in todo}
                for done in as_completed(futures):  # each is recorded as it finishes
                    name, key = futures[done]
                    results[name] = self._record(name, key, *done.result())
        return {name: r for name, r in results.items() if r is not None}

    def _cached(self, name: str, key: dict, rerun: bool) -> dict | None:
        """The cached result of stage ``name`` if it ran with ``key`` and ``rerun`` is false, else None."""
        path = self.out / "stages" / f"{name}.json"
        key = self._key(key)
        if path.exists() and not rerun:
            try:
                record = json.loads(path.read_text())
                if record.get("format_version") == STAGE_VERSION and record.get("config") == key:
                    self.seconds[name] = record["seconds"]
                    self.log(f"{name}: cached ({record['seconds']:.0f} s when it ran)")
                    return record["result"]
            except (json.JSONDecodeError, KeyError):
                pass
            self.log(f"{name}: cached result is stale or unreadable, running again")
        return None

    @staticmethod
    def _key(key: dict) -> dict:
        import nerfgym

        return json.loads(json.dumps({**key, "nerfgym": nerfgym.__version__}))

    def _record(self, name: str, key: dict, result: dict, seconds: float) -> dict:
        """Keep stage ``name``'s fresh ``result`` (and write its record) and return it."""
        path = self.out / "stages" / f"{name}.json"
        key = self._key(key)
        self.seconds[name] = seconds
        self.ran[name] = result
        record = {"format": STAGE_FORMAT, "format_version": STAGE_VERSION, "config": key, "result": result,
                  "seconds": self.seconds[name]}
        atomic_write_bytes(path, json.dumps(record, indent=1).encode())
        self.log(f"{name}: done in {self.seconds[name]:.0f} s")
        return result


def stage_records(out: Path, prefix: str = "") -> dict[str, dict]:
    """Stage name -> its record (``config``, ``result``, ``seconds``) of every ``out/stages/PREFIX*.json``."""
    return {f.stem: json.loads(f.read_text()) for f in sorted((Path(out) / "stages").glob(f"{prefix}*.json"))}


def seeded_records(out: Path, prefix: str) -> dict[str, dict[int, dict]]:
    """Tag -> seed -> record of every ``out/stages/PREFIXTAG_seedS.json``."""
    runs: dict[str, dict[int, dict]] = {}
    for name, record in stage_records(out, prefix).items():
        match = re.fullmatch(rf"{re.escape(prefix)}(.+)_seed(\d+)", name)
        if match:
            runs.setdefault(match[1], {})[int(match[2])] = record
    return runs


def driving_records(out: Path) -> dict[str, dict[int, dict]]:
    """Route tag -> seed -> record of every Table II stage, ``out/stages/driving_ROUTE_seedS.json``."""
    return seeded_records(out, "driving_")


def _timed(fn: Callable[[], dict]) -> tuple[dict, float]:
    t0 = time.perf_counter()
    return fn(), time.perf_counter() - t0
