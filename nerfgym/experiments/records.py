"""A ``nerfgym reproduce`` folder's records as the readers (``nerfgym compare``, ``nerfgym table``) see them.

Reads ``OUT/results.json`` and the stage records ``OUT/stages/NAME.json``; writes nothing. Records made before
Table II's yaw metric had its own name carry it as ``yaw_rmse_deg`` in a driving row: :func:`driving_row`
renames it to ``course_rmse_deg`` here, the one place that knows the old key (Table I's ``yaw_rmse_deg``, the
body's yaw, keeps its name). Also ``versions``, what a run records about the software and machine it ran on.
"""

from __future__ import annotations

import json
import platform
import sys
from pathlib import Path

import numpy as np

from nerfgym.errors import ArtifactError
from nerfgym.experiments.stages import driving_records, stage_records

OLD_COURSE, COURSE = "yaw_rmse_deg", "course_rmse_deg"  # Table II's direction of travel [deg], before and now


def versions() -> dict:
    """The versions of nerfgym, Python and the libraries the numbers depend on, and the machine."""
    import gymnasium
    import numba
    import torch

    import nerfgym

    return {"nerfgym": nerfgym.__version__, "python": sys.version.split()[0],
            "numpy": np.__version__, "torch": torch.__version__, "gymnasium": gymnasium.__version__,
            "numba": numba.__version__, "machine": f"{platform.machine()}, {platform.processor() or platform.system()}"}


def _renamed(metrics: dict) -> dict:
    return {COURSE if k == OLD_COURSE and COURSE not in metrics else k: v for k, v in metrics.items()}


def driving_row(row: dict) -> dict:
    """One method's Table II cell (a seed's, or a mean with ``std`` and ``runs``) with the old key of the
    direction of travel renamed to ``course_rmse_deg``; a copy, the rest as it was."""
    out = _renamed(row)
    return {k: _renamed(v) if k in ("std", "runs") and isinstance(v, dict) else v for k, v in out.items()}


def driving_table(table: dict) -> dict:
    """A Table II row of methods (method -> cell, and entries such as ``route`` that are not cells), each cell
    through :func:`driving_row`."""
    return {k: driving_row(v) if isinstance(v, dict) else v for k, v in table.items()}


def load_results(path: Path) -> dict:
    """``results.json`` (``path``: the file, or the folder holding it) with every Table II cell (the means'
    and each seed's) through :func:`driving_row`."""
    path = Path(path)
    path = path / "results.json" if path.is_dir() else path
    if not path.exists():
        raise ArtifactError(f"{path}: no such file (expected a nerfgym reproduce folder holding results.json)")
    results = json.loads(path.read_text())
    if "table_ii" in results:
        results["table_ii"] = {t: driving_table(row) for t, row in results["table_ii"].items()}
    for run in results.get("runs", {}).values():
        run["table_ii"] = {t: driving_table(row) for t, row in run.get("table_ii", {}).items()}
    return results


def stage_results(out: Path) -> dict[str, dict]:
    """Stage name -> its result, of every stage record in ``out/stages/``, a driving stage's table through
    :func:`driving_table`."""
    results = {name: record["result"] for name, record in stage_records(out).items()}
    return {name: {**r, "table": driving_table(r["table"])} if name.startswith("driving_") and "table" in r else r
            for name, r in results.items()}


def driving_tables(out: Path) -> dict[str, dict[int, dict]]:
    """Route tag -> seed -> that seed's Table II row (method -> cell, through :func:`driving_row`), of every
    driving stage record in ``out/stages/``."""
    return {tag: {seed: driving_table(r["result"]["table"]) for seed, r in seeds.items()}
            for tag, seeds in driving_records(out).items()}
