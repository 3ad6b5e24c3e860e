"""The paper's tables and our arithmetic over seeds: the paper's figures (Tables I and II), the mean and spread
of runs' tables (``aggregate``), the comparison of a cell with the paper's figure (``versus``), the paper's claims
and their verdicts over paired runs (``CLAIMS``, ``claims``) and the best drive.

Pure functions of the experiments' tables (dicts as ``results.json`` holds them); reads and writes no file.
Table II's metrics: ``position_rmse_m`` [m], ``course_rmse_deg`` [deg] (the direction of travel against the
route's tangent) and ``interventions``; Table I's: ``position_rmse_m`` [m] and ``yaw_rmse_deg`` [deg] (the body's
yaw against the truth).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from nerfgym.experiments.driving import TABLE_II_METHODS as METHODS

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
COURSE = TABLE_II_METRICS[1]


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


def best_drive(table_ii: dict) -> tuple[str, str, str]:
    """(trajectory, route, method) of the best drive: fewest interventions, then the lowest position RMSE."""
    cells = [(r[m]["interventions"], r[m]["position_rmse_m"], t, r["route"], m)
             for t, r in table_ii.items() for m in METHODS if m in r]
    return min(cells)[2:]


def paired_verdict(better: list[bool], alpha: float = 0.05) -> str:
    """A claim's verdict from paired runs (same seed, same scenario or trajectory), each True where the claim held:
    "holds" or "fails" when a one-sided sign test rejects chance at ``alpha``, else "undecided at N runs", with the
    runs that would decide it if it kept holding as often (:func:`runs_to_decide`)."""
    from scipy.stats import binomtest

    n, k = len(better), sum(better)
    if n and binomtest(k, n, 0.5, alternative="greater").pvalue < alpha:
        return f"holds ({k} of {n} runs)"
    if n and binomtest(k, n, 0.5, alternative="less").pvalue < alpha:
        return f"fails ({k} of {n} runs)"
    need = runs_to_decide(k, n, alpha) if n and 2 * k != n else None
    rate = "" if not n or 2 * k == n else (f"; at that rate about {need} runs would decide it" if need else
                                           "; at that rate more than 200 runs would")
    return f"undecided at {n} runs ({k} held{rate})"


def runs_to_decide(k: int, n: int, alpha: float = 0.05, most: int = 200) -> int | None:
    """The fewest runs at which the sign test decides a claim that holds in the same share k / n of them as now;
    None when it never does within ``most`` runs (a share of one half never does)."""
    from scipy.stats import binomtest

    rate = k / n
    if rate == 0.5:
        return None
    side = "greater" if rate > 0.5 else "less"
    return next((m for m in range(n + 1, most + 1)
                 if binomtest(round(rate * m), m, 0.5, alternative=side).pvalue < alpha), None)


def better_drive(a: dict, b: dict, by: str = "position_rmse_m") -> bool:
    """Drive ``a`` beats drive ``b`` (Table II cells): fewer interventions, or as many and a lower ``by`` (the
    position RMSE, or the course RMSE), so that two drives with no intervention are still told apart."""
    return (a["interventions"], a[by]) < (b["interventions"], b[by])


def _table_i_pairs(results: dict, a: str, b: str, factor: float = 1.0) -> list[bool]:
    """Per scenario and seed: ``a``'s position RMSE below ``factor`` times ``b``'s."""
    return [rows[a]["position_rmse_m"] < factor * rows[b]["position_rmse_m"]
            for run in results["runs"].values() for rows in run["table_i"].values() if a in rows and b in rows]


def _table_ii_pairs(results: dict, a: str, others: tuple[str, ...], by: str) -> list[bool]:
    """Per trajectory and seed: ``a``'s drive beats each of ``others``' (:func:`better_drive` by ``by``)."""
    return [all(better_drive(rows[a], rows[b], by) for b in others)
            for run in results["runs"].values() for rows in run["table_ii"].values()
            if a in rows and all(b in rows for b in others)]


def _street_pairs(results: dict) -> list[bool]:
    """Per ground-capture view: the aerial field with the road prior has a higher street PSNR than without it."""
    fields = results.get("fields", {})
    pairs = [(f, fields.get(f"{f}_noprior")) for f in fields if not f.endswith("_noprior")]
    return [a > b for f, nf in pairs if nf and "view_psnr" in fields[f] and "view_psnr" in nf
            for a, b in zip(fields[f]["view_psnr"], nf["view_psnr"], strict=True)]


@dataclass(frozen=True)
class Claim:
    """A claim of the paper (or of a stated deviation): ``method`` beats every one of ``others`` in the runs of
    ``table`` ("table_i": position RMSE below ``factor`` times the other's; "table_ii": :func:`better_drive` by
    ``by``; "fields": street PSNR per view)."""

    text: str
    table: str
    method: str = ""
    others: tuple[str, ...] = ()
    factor: float = 1.0
    by: str = "position_rmse_m"

    def pairs(self, results: dict) -> list[bool]:
        if self.table == "table_i":
            return _table_i_pairs(results, self.method, self.others[0], self.factor)
        if self.table == "table_ii":
            return _table_ii_pairs(results, self.method, self.others, self.by)
        return _street_pairs(results)

    def figures(self, results: dict | None) -> str:
        """The compared figures per scenario or trajectory, "/"-separated: Table I's position RMSE [m], Table II's
        interventions, the fields' street PSNR [dB]; the paper's when ``results`` is None."""
        if self.table == "fields":
            return ("shown, not measured (the paper's figure of street views)" if results is None else
                    ", ".join(f"{f} {v['psnr']:.1f} dB" for f, v in results.get("fields", {}).items()
                              if "psnr" in v and (f.endswith("_noprior") or f"{f}_noprior" in results["fields"])))
        index, digits = (0, 2) if self.table == "table_i" else (1, 2) if self.by == COURSE else (2, 1)
        metric = ("position_rmse_m", "yaw_rmse_deg") if self.table == "table_i" else TABLE_II_METRICS
        paper: dict = PAPER_TABLE_I if self.table == "table_i" else PAPER_TABLE_II

        def one(m: str) -> str:
            values = ([r[m][index] if m in r else None for r in paper.values()] if results is None else
                      [(r.get(m) or {}).get(metric[index]) for r in results[self.table].values()])
            return f"{m} " + "/".join("n/a" if v is None else f"{v:g}" if results is None else f"{v:.{digits}f}"
                                      for v in values)
        unit = " m" if self.table == "table_i" else " deg course RMSE" if self.by == COURSE else " interventions"
        return ", ".join(map(one, (self.method, *self.others))) + unit


# The paper's claims, from its text and tables, each decided over paired runs (same seed, same scenario or
# trajectory) by paired_verdict, never by a difference of means.
CLAIMS = (
    Claim("Ours needs fewer interventions than Imit", "table_ii", "Ours", ("Imit",)),
    Claim("Ground-view augmentation helps Imit (Imit+GV beats Imit)", "table_ii", "Imit+GV", ("Imit",)),
    Claim("Ours+GV beats Imit+GV", "table_ii", "Ours+GV", ("Imit+GV",)),
    Claim("Ours+GV is the best method", "table_ii", "Ours+GV", ("Imit", "Imit+GV", "Ours")),
    Claim("DAgger improves Ours+GV (a stated deviation: fewer interventions, or as many and a lower course RMSE)",
          "table_ii", "Ours+GV+DAgger", ("Ours+GV",), by="course_rmse_deg"),
    Claim("Ours is comparable to Baseline (position RMSE within 1.5x Baseline's)", "table_i", "Ours", ("Baseline",),
          1.5),
    Claim("IMU fusion improves Ours (Ours+IMU's position RMSE below Ours')", "table_i", "Ours+IMU", ("Ours",)),
    Claim("Ours+IMU beats Baseline (position RMSE below Baseline's)", "table_i", "Ours+IMU", ("Baseline",)),
    Claim("Self-training on unlabeled drives makes the network localize: Ours+self+IMU beats Baseline (a stated "
          "deviation)", "table_i", "Ours+self+IMU", ("Baseline",)),
    Claim("The road prior improves the street views (street PSNR above the field's without it)", "fields"),
)


def claims(results: dict) -> list[dict]:
    """Each of ``CLAIMS`` on ``results.json``'s content: ``claim``, ``paper`` and ``ours`` (the compared figures)
    and ``verdict`` (:func:`paired_verdict` over the paired runs; over the ground views for the road prior)."""
    return [{"claim": c.text, "paper": c.figures(None), "ours": c.figures(results),
             "verdict": paired_verdict(c.pairs(results))} for c in CLAIMS]
