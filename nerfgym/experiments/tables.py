"""The paper's tables and our arithmetic over seeds: the paper's figures (Tables I and II), the mean and spread
of runs' tables (``aggregate``), the comparison of a cell with the paper's figure (``versus``), the paper's order
of methods (``rank_check``) and the best drive.

Pure functions of the experiments' tables (dicts as ``results.json`` holds them); reads and writes no file.
Table II's metrics: ``position_rmse_m`` [m], ``course_rmse_deg`` [deg] (the direction of travel against the
route's tangent) and ``interventions``; Table I's: ``position_rmse_m`` [m] and ``yaw_rmse_deg`` [deg] (the body's
yaw against the truth).
"""

from __future__ import annotations

import numpy as np

from nerfgym.experiments.driving import PAPER_METHODS as METHODS

# the paper's Tables I and II (Murali et al.): (position RMSE [m], yaw RMSE [deg][, interventions]); Table I's yaw
# is the body's, Table II's the direction of travel
PAPER_TABLE_I = {1: {"Baseline": (0.13, 5.31), "Ours": (0.17, 7.82), "Ours+IMU": (0.11, 2.26)},
                 2: {"Baseline": (0.15, 7.89), "Ours": (0.21, 8.61), "Ours+IMU": (0.12, 1.59)},
                 3: {"Baseline": (0.12, 3.45), "Ours": (0.18, 7.44), "Ours+IMU": (0.09, 1.12)}}
PAPER_TABLE_II = {1: {"Imit": (0.39, 6.71, 10), "Imit+GV": (0.23, 3.89, 3), "Ours": (0.36, 7.39, 5),
                      "Ours+GV": (0.11, 2.21, 1)},
                  2: {"Imit": (0.27, 13.8, 5), "Imit+GV": (0.14, 7.29, 1), "Ours": (0.20, 7.47, 2),
                      "Ours+GV": (0.09, 3.73, 0)},
                  3: {"Imit": (0.34, 14.16, 8), "Imit+GV": (0.24, 10.60, 2), "Ours": (0.16, 10.75, 3),
                      "Ours+GV": (0.12, 3.57, 1)}}
TABLE_II_METRICS = ("position_rmse_m", "course_rmse_deg", "interventions")  # the order of PAPER_TABLE_II's figures


def aggregate(tables: list[dict]) -> dict:
    """One table from runs' tables of the same layout (row -> method -> metric): each metric the mean over the
    runs that have it (None where any run has None), with ``std`` (sample standard deviation, 0 for one run)
    and ``runs`` (every run's value) per metric beside it; non-numeric entries (a route's name) are the first's."""
    first = tables[0]
    if not isinstance(first, dict):
        return first
    if not any(isinstance(v, dict) for v in first.values()):  # a cell: metric -> value
        out: dict = {}
        std: dict = {}
        runs: dict = {}
        for k, v in first.items():
            values = [t.get(k) for t in tables]
            if isinstance(v, (int, float)) and not isinstance(v, bool) or v is None:
                runs[k] = values
                done = None in values
                x = np.array([np.nan if v is None else v for v in values], float)
                out[k] = None if done else float(x.mean())
                std[k] = None if done else (float(x.std(ddof=1)) if len(x) > 1 else 0.0)
            else:
                out[k] = v
        return {**out, "std": std, "runs": runs}
    return {k: aggregate([t[k] for t in tables]) if isinstance(v, dict) else v for k, v in first.items()}


def versus(cell: dict, metric: str, paper: float) -> str:
    """" (better)" when every run's ``metric`` is under the paper's figure, " (worse)" when every run's is over it,
    "" when the runs fall on both sides (the spread does not tell them apart)."""
    values = cell.get("runs", {}).get(metric, [cell.get(metric)])
    if any(v is None for v in values):
        return ""
    if all(v < paper for v in values):
        return " (better)"
    if all(v > paper for v in values):
        return " (worse)"
    return ""


RANK = (("Ours+GV",), ("Imit+GV", "Ours"), ("Imit",))  # the paper's order on every trajectory, best first


def rank_check(row: dict) -> tuple[bool, list[str]]:
    """Whether the paper's order of methods (``RANK``) holds on a Table II row (means), by interventions, then
    position RMSE; and the methods from best to worst."""
    key = {m: (row[m]["interventions"], row[m]["position_rmse_m"]) for m in METHODS if m in row}
    order = sorted(key, key=lambda m: key[m])
    if set(key) != set(METHODS):
        return False, order
    holds = all(max(key[m] for m in better) < min(key[m] for m in worse)
                for i, better in enumerate(RANK) for worse in RANK[i + 1:])
    return holds, order


def best_drive(table_ii: dict) -> tuple[str, str, str]:
    """(trajectory, route, method) of the best drive: fewest interventions, then the lowest position RMSE."""
    cells = [(r[m]["interventions"], r[m]["position_rmse_m"], t, r["route"], m)
             for t, r in table_ii.items() for m in METHODS if m in r]
    return min(cells)[2:]


def paired_verdict(better: list[bool], alpha: float = 0.05) -> str:
    """A claim's verdict from paired runs (same seed, same scenario or trajectory), each True where the claim held:
    "holds" or "fails" when a one-sided sign test rejects chance at ``alpha``, else "undecided at N runs"."""
    from scipy.stats import binomtest

    n, k = len(better), sum(better)
    if n and binomtest(k, n, 0.5, alternative="greater").pvalue < alpha:
        return f"holds ({k} of {n} runs)"
    if n and binomtest(k, n, 0.5, alternative="less").pvalue < alpha:
        return f"fails ({k} of {n} runs)"
    return f"undecided at {n} runs ({k} held)"


# Table I's claims (the paper's text): the pairs compared in each run, and how
TABLE_I_CLAIMS = (
    ("Ours is comparable to Baseline (position RMSE within 1.5x Baseline's)", "Ours", "Baseline", 1.5),
    ("IMU fusion improves Ours (Ours+IMU's position RMSE below Ours')", "Ours+IMU", "Ours", 1.0),
    ("Ours+IMU beats Baseline (position RMSE below Baseline's)", "Ours+IMU", "Baseline", 1.0),
)


def table_i_claims(runs: dict) -> list[tuple[str, str]]:
    """(claim, verdict) of each of ``TABLE_I_CLAIMS`` over every run (``results.json``'s ``runs``: seed ->
    ``table_i``: scenario -> method -> cell), each scenario and seed a pair."""
    out = []
    for claim, a, b, factor in TABLE_I_CLAIMS:
        better = [rows[a]["position_rmse_m"] < factor * rows[b]["position_rmse_m"]
                  for run in runs.values() for rows in run["table_i"].values() if a in rows and b in rows]
        out.append((claim, paired_verdict(better)))
    return out
