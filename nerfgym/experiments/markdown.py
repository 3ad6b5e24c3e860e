"""``report.md``: the paper's Tables I and II with its numbers beside ours (mean ± spread over the seeds), the
paper's claims with their verdicts over paired runs, what each driving method
learnt from, the fields' street views and the protocol.

Reads ``results.json``'s content (a dict, :func:`report_markdown`); returns the markdown text, writes no file.
"""

from __future__ import annotations

import json

import numpy as np

from nerfgym.cars import car_profile
from nerfgym.envs.realcar import RealCar
from nerfgym.experiments.driving import DATA, DATA_TEXT
from nerfgym.experiments.driving import TABLE_II_METHODS as METHODS
from nerfgym.experiments.localization import (
    MAP_FROM_NET_ROW,
    MAP_ROW,
    ODOMETRY_ROW,
    ORACLE_ROW,
    ORACLE_WIDE_ROW,
    OURS_WIDE_ROW,
    SELF_ROW,
    WIDE,
)
from nerfgym.experiments.protocol import DrivingProtocol
from nerfgym.experiments.tables import (
    PAPER_TABLE_I,
    PAPER_TABLE_II,
    TABLE_II_METRICS,
    claims,
    versus,
)
from nerfgym.scale import scale_defaults, scaled


def _cell(v: float | None, digits: int = 2) -> str:
    return f"{v:.{digits}f}" if v is not None and np.isfinite(v) else "n/a"


def _mean_sd(x: np.ndarray) -> str:
    """Runs' values as "mean ± sample std" (the mean alone for one run)."""
    return f"{x.mean():.2f}" + (f" ± {x.std(ddof=1):.2f}" if len(x) > 1 else "")


def _spread(cell: dict, metric: str, digits: int = 2) -> str:
    """A cell's mean, with its spread over the seeds when there are several: "0.12 ± 0.03"."""
    runs = cell.get("runs", {}).get(metric, [])
    sd = cell.get("std", {}).get(metric)
    text = _cell(cell.get(metric), digits)
    return text + (f" ± {sd:.{digits}f}" if len(runs) > 1 and sd is not None else "")


def report_markdown(results: dict) -> str:
    """``report.md`` from ``results.json``'s content."""
    lines = header_lines(results) + table_i_lines(results["table_i"]) + table_ii_lines(results) + claims_lines(results)
    lines += data_table(results)
    lines += street_table(results.get("fields", {}))
    if results["street_views"]:
        lines += ["Street views along trajectory 1: the aerial field with the road prior | without it | the reference.",
                  "", "![street views](street_views.png)", ""]
    lines += ["## The protocol", "", "Every parameter of this run (`Protocol`, nerfgym.experiments.protocol):", "",
              "```json", json.dumps(results["protocol"], indent=1), "```", ""]
    return "\n".join(lines)


def header_lines(results: dict) -> list[str]:
    """The report's title and what the run was: command, seeds, versions, times, where it was deployed."""
    seeds = results["seeds"]
    return ["# nerfgym reproduce: report", "", f"Command: `{results['command']}`  ",
            f"Seeds: world {results['world_seed']}, experiments {', '.join(map(str, seeds))} ({len(seeds)} runs of "
            "every experiment on the same towns and fields)  ",
            "Versions: " + ", ".join(f"{k} {v}" for k, v in results["versions"].items()), "",
            f"Wall time: {results['wall_seconds'] / 60:.1f} min this run; the stages took "
            f"{sum(results['stage_seconds'].values()) / 60:.1f} min when they ran ("
            + ", ".join(f"{k} {v:.0f} s" for k, v in results["stage_seconds"].items()) + ")", "",
            "Deployed in: " + ("the reference town." if results["deployed_in"] == "reference"
                               else "the field (no reference town beside the capture)."), "",
            *scale_lines(results["protocol"].get("scale", 1.0)),
            "Cells: ours, the mean over the seeds ± the standard deviation, then the paper's figure; (better) or "
            "(worse) when every seed's figure is under or over the paper's, no mark when the seeds fall on both "
            "sides.", ""]


def scale_lines(scale: float) -> list[str]:
    """What the lengths of a run at another scale than the paper's mean (none at scale 1)."""
    if scale == 1.0:
        return []
    return [f"Scale: {scale:g} (the towns are {scale:g} times the paper's 1/10-scale town, `--scale`): lengths are "
            f"metres of these towns, {scale:g} times those of the paper's figures beside them.", ""]


def table_i_lines(table_i: dict) -> list[str]:
    """Table I (scenario -> method -> mean cell) beside the paper's, and what its rows are. Its yaw is the body's
    (``yaw_rmse_deg``)."""
    lines = ["## Table I: localization (ours | paper)", "",
             "| scenario | method | position RMSE [m] | yaw RMSE [deg] |", "|---|---|---|---|"]
    for k, rows in table_i.items():
        for method, r in rows.items():
            pi = PAPER_TABLE_I.get(int(k), {}).get(method)
            ref = [f" \\| {pi[j]:.2f}{versus(r, m, pi[j])}" if pi else ""
                   for j, m in enumerate(("position_rmse_m", "yaw_rmse_deg"))]
            lines.append(f"| {k} | {method} | {_spread(r, 'position_rmse_m')}{ref[0]} | "
                         f"{_spread(r, 'yaw_rmse_deg')}{ref[1]} |")

    def converged(row: str) -> str:  # when the map-based row converged, per scenario and seed
        return "; ".join(f"scenario {k}: " + ", ".join("never" if v is None else f"{v:.1f} s"
                                                       for v in rows[row]["runs"]["converged_after_s"])
                         for k, rows in table_i.items() if row in rows)

    return lines + ["", "Baseline, Ours and Ours+IMU are the paper's methods (Ours+IMU starts from the known start "
                    f"pose). {ODOMETRY_ROW} is Ours+IMU's odometry from the same start, without the camera. Ours+IMU "
                    "measures the network's error in x and y against that odometry over the first 10 s (fusing it "
                    "meanwhile) and uses an estimate only while the network is informative and agrees with the "
                    "motion: one that fails in the town "
                    f"leaves it at {ODOMETRY_ROW}. Baseline+IMU, not in the paper, is the same filter on Baseline's "
                    f"estimates. {ORACLE_ROW}, not in the paper, is Ours' network trained at Ours' poses on the "
                    "reference town's own renders instead of the field's: what the task allows with perfect views. "
                    f"{SELF_ROW}, not in the paper, learns from frames of unlabeled human-like drives of the route in "
                    "the reference town (not the test drive) labelled by the map-based localizer on the aerial field "
                    "(self-training: no true pose reaches its training), and from field views along the route."
                    + (f" The rows ending in{WIDE}, not in the paper, are the same with a larger encoder (more filters "
                       "per conv layer than the paper's 8, `LocalizationProtocol.wide_filters`)."
                       if any(OURS_WIDE_ROW in rows for rows in table_i.values()) else "")
                    + (f" {MAP_ROW} is nerfgym's map-based localizer, not in the paper: a particle filter on the "
                       "aerial field, started with no pose; its RMSE is after it converged (per seed: "
                       f"{converged(MAP_ROW)})." if converged(MAP_ROW) else "")
                    + (f" {MAP_FROM_NET_ROW} is the same filter started around Ours' estimate of the first frame "
                       f"(its held-out error as the spread): converged after {converged(MAP_FROM_NET_ROW)}."
                       if converged(MAP_FROM_NET_ROW) else ""), ""]


def claims_lines(results: dict) -> list[str]:
    """The paper's claims (:data:`~nerfgym.experiments.tables.CLAIMS`): the paper's figures, ours, and a verdict
    over the paired runs (a one-sided sign test, :func:`~nerfgym.experiments.tables.paired_verdict`)."""
    return (["## The paper's claims", "",
             "Each claim is decided over paired runs, never by means: the same seed on the same scenario (Table I) or "
             "trajectory (Table II), or the same ground view (the road prior). A Table II drive beats another with "
             "fewer interventions, or as many and a lower position RMSE. Figures are per scenario or trajectory.", "",
             "| claim | paper | ours (mean over seeds) | verdict (one-sided sign test, 5%) |", "|---|---|---|---|"]
            + [f"| {c['claim']} | {c['paper']} | {c['ours']} | {c['verdict']} |" for c in claims(results)] + [""]
            + decomposition_lines(results["table_i"]))


def decomposition_lines(table_i: dict) -> list[str]:
    """Where Ours' position error comes from, per scenario: the task's part (Oracle's error, the same network and
    poses on the reference town's renders) and the field's (Ours - Oracle, per run), mean ± std over the runs; the
    same for the larger encoder's rows."""
    parts = []
    for k, rows in table_i.items():
        for row, oracle_row in (("Ours", ORACLE_ROW), (OURS_WIDE_ROW, ORACLE_WIDE_ROW)):
            if oracle_row not in rows or row not in rows:
                continue
            ours, oracle = (np.array(rows[m]["runs"]["position_rmse_m"], float) for m in (row, oracle_row))
            parts.append(f"scenario {k}: {row} {_mean_sd(ours)} m = the task {_mean_sd(oracle)} m "
                         f"({oracle.mean() / ours.mean():.0%}) + the field {_mean_sd(ours - oracle)} m")
    if not parts:
        return []
    return ["Where Ours' position error comes from (the task: Oracle's error, the same network trained at the same "
            "poses on the reference town's own renders; the field: the rest, per run): " + "; ".join(parts) + ".",
            ""]


def table_ii_lines(results: dict) -> list[str]:
    """Table II (trajectory -> method -> mean cell) beside the paper's, the sanity
    checks and the best drive. Its "yaw" column is ``course_rmse_deg``: the direction of travel against the route's
    tangent, the paper's measure of a path."""
    lines = ["## Table II: end-to-end driving (ours | paper)", "",
             "| trajectory | method | position RMSE [m] | yaw RMSE [deg] | interventions |", "|---|---|---|---|---|"]
    for t, rows in results["table_ii"].items():
        route = rows["route"]
        for method in [m for m in METHODS if m in rows]:
            r = rows[method]
            pii = PAPER_TABLE_II.get(int(t), {}).get(method)
            pr = [f" \\| {pii[j]:.{d}f}{versus(r, m, pii[j])}" if pii else ""
                  for j, (m, d) in enumerate(zip(TABLE_II_METRICS, (2, 2, 0), strict=True))]
            lines.append(f"| {t} ({route}) | {method} | {_spread(r, 'position_rmse_m')}{pr[0]} | "
                         f"{_spread(r, 'course_rmse_deg')}{pr[1]} | {_spread(r, 'interventions', 1)}{pr[2]} |")
    runs, best = results["runs"], results["best"]
    first = runs[str(results["seeds"][0])]
    return lines + [
        "", "Yaw RMSE in Table II: the car's direction of travel against the route's tangent (`course_rmse_deg` in "
        "results.json; the body's yaw differs by the slip angle in curves: `body_yaw_rmse_deg`).", "",
        "Sanity, per seed: " + "; ".join(
            f"{route}: expert " + "/".join(str(r["sanity"][route]["expert"]["interventions"]) for r in runs.values())
            + " interventions, random " + "/".join(str(r["sanity"][route]["random"]["interventions"])
                                                  for r in runs.values())
            for route in first["sanity"]),
        f"Best drive (seed {best['seed']}): trajectory {best['trajectory']} ({best['route']}), {best['method']}: "
        "`best_method.gif`.", "",
        "![trajectories](trajectories.png)", ""] + dagger_lines(results)


def dagger_lines(results: dict) -> list[str]:
    """The DAgger rows' note and their figure, where the run has them."""
    if not results.get("dagger_figure"):
        return []
    d = results["protocol"]["driving"]["dagger"]
    retrain = "fine-tuned on the aggregate" if d.get("warm") else "retrained from scratch"
    return ["Ours+DAgger and Ours+GV+DAgger are a stated deviation, not the paper's: they start from Ours' and "
            "Ours+GV's data with the aerial field's expert demos after the first left out (without demo noise, "
            f"repeats of the first), and {d['iterations']} DAgger iterations of {d['episodes']} drives each in the "
            "aerial field on the real car (from random points of the route, the expert driving a step with "
            f"probability {d['beta']} ^ iteration) take their place, labelled by the expert: the same perturbation "
            "views and at most as many driven frames. "
            f"After each iteration the policy is {retrain} and deployed as the table's rows are:", "",
            "![DAgger](dagger.png)", ""]


def data_table(results: dict) -> list[str]:
    """The report's lines on what data each method of Table II learnt from, and how much of it."""
    first = next(iter(results["table_ii"].values()))
    p = results["protocol"]["driving"]
    lines = ["## What each driving method learnt from", "",
             "| method | data | samples (trajectory 1) |", "|---|---|---|"]
    for m in [m for m in METHODS if m in first]:
        lines.append(f"| {m} | {'; '.join(DATA_TEXT[d] for d in DATA[m])} | {_cell(first[m]['samples'], 0)} |")
    scale, town_car = results["protocol"].get("scale", 1.0), results["protocol"].get("car")
    real = p["car"] or RealCar.for_car(car_profile(town_car, scale).name).options()  # None: the town car's
    car = ", ".join(f"{k} {v}" for k, v in real.items())
    wander = p["wander"] if p["wander"] is not None else scaled(scale_defaults(DrivingProtocol)["wander"][0], scale)
    return lines + ["", f"{p['demos']} demos per route and source; the human-like demos wander {wander:g} m "
                        f"(standard deviation of the lateral drift), injected steering noise {p['noise']}; "
                        f"{p['augment']['views']} perturbation views per field. Deployed on the real car ({car}; "
                        "nerfgym.envs.realcar.RealCar, zeros with --ideal-car).", ""]


STREET_CLASSES = ("sky", "road", "sidewalk", "vegetation", "house")


def street_table(fields: dict) -> list[str]:
    """The report's lines on the aerial fields' street views: PSNR per class against the ground capture, and the
    cross-domain retrieval error (``fields``: name -> held-out aerial PSNR and the field's street metrics)."""
    if not fields:
        return []
    lines = ["## The fields' street views (against the reference town's ground capture)", "",
             "| field | aerial PSNR | street PSNR | " + " | ".join(STREET_CLASSES) + " | retrieval median [m] |",
             "|---" * (4 + len(STREET_CLASSES)) + "|"]
    for name, f in fields.items():
        classes, retrieval = f.get("classes", {}), f.get("retrieval", {})
        cells = [_cell(classes[c]["psnr"], 1) if c in classes else "n/a" for c in STREET_CLASSES]
        lines.append(f"| {name} | {_cell(f['aerial_psnr'], 1)} | {_cell(f.get('psnr', np.nan), 1)} | "
                     + " | ".join(cells) + f" | {_cell(retrieval.get('median_m', np.nan))} |")
    return lines + ["", "PSNR [dB] per semantic class, pooled over the class's pixels in the ground capture's views; "
                        "retrieval: each reference view's nearest field view on a 0.1 m grid of lane poses, by "
                        "normalised 16x12 pixels, and the distance between the two cameras.", ""]
