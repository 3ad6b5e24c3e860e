"""Named stages, each run once: a stage's result is kept in ``OUT/stages/NAME.json`` beside the key it was
computed for (the protocol fields it reads, what it was built on, and the nerfgym version), so a rerun, or
a resume after a kill, skips every stage whose key is unchanged."""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from pathlib import Path

from nerfgym.io import atomic_write_bytes

# 3: scenes carry the surface bake (surface.npz), so stages cached before it are recomputed
STAGE_FORMAT, STAGE_VERSION = "nerfgym.reproduce_stage", 3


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
        import nerfgym

        path = self.out / "stages" / f"{name}.json"
        key = json.loads(json.dumps({**key, "nerfgym": nerfgym.__version__}))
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
        self.log(f"{name}: running")
        t0 = time.perf_counter()
        result = fn()
        self.seconds[name] = time.perf_counter() - t0
        self.ran[name] = result
        record = {"format": STAGE_FORMAT, "format_version": STAGE_VERSION, "config": key, "result": result,
                  "seconds": self.seconds[name]}
        atomic_write_bytes(path, json.dumps(record, indent=1).encode())
        self.log(f"{name}: done in {self.seconds[name]:.0f} s")
        return result
