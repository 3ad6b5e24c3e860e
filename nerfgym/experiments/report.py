"""The report of ``nerfgym reproduce``: ``report.md`` (the paper's tables with its numbers beside ours),
the figures (driven paths, street views) and a GIF of the best drive."""

from __future__ import annotations

import json
import platform
import sys
from pathlib import Path

import numpy as np

from nerfgym.experiments.driving import PAPER_METHODS as METHODS
from nerfgym.experiments.driving import route_arg
from nerfgym.experiments.localization import MAP_ROW, ODOMETRY_ROW
from nerfgym.io import atomic_write_bytes

# the paper's Tables I and II (Murali et al.): (position RMSE [m], yaw RMSE [deg][, interventions])
PAPER_TABLE_I = {1: {"Baseline": (0.13, 5.31), "Ours": (0.17, 7.82), "Ours+IMU": (0.11, 2.26)},
                 2: {"Baseline": (0.15, 7.89), "Ours": (0.21, 8.61), "Ours+IMU": (0.12, 1.59)},
                 3: {"Baseline": (0.12, 3.45), "Ours": (0.18, 7.44), "Ours+IMU": (0.09, 1.12)}}
PAPER_TABLE_II = {1: {"Imit": (0.39, 6.71, 10), "Imit+GV": (0.23, 3.89, 3), "Ours": (0.36, 7.39, 5),
                      "Ours+GV": (0.11, 2.21, 1)},
                  2: {"Imit": (0.27, 13.8, 5), "Imit+GV": (0.14, 7.29, 1), "Ours": (0.20, 7.47, 2),
                      "Ours+GV": (0.09, 3.73, 0)},
                  3: {"Imit": (0.34, 14.16, 8), "Imit+GV": (0.24, 10.60, 2), "Ours": (0.16, 10.75, 3),
                      "Ours+GV": (0.12, 3.57, 1)}}



def versions() -> dict:
    """The versions of nerfgym, Python and the libraries the numbers depend on, and the machine."""
    import gymnasium
    import numba
    import torch

    import nerfgym

    return {"nerfgym": getattr(nerfgym, "__version__", "0.1.0"), "python": sys.version.split()[0],
            "numpy": np.__version__, "torch": torch.__version__, "gymnasium": gymnasium.__version__,
            "numba": numba.__version__, "machine": f"{platform.machine()}, {platform.processor() or platform.system()}"}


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


def trajectories_figure(target: Path, scene: Path, driving: dict, routes: tuple[str, ...]) -> None:
    """Every method's driven path per route (``driving``: route -> the driving experiment's result) on the map."""
    from nerfgym.envs.scene import load_scene
    from nerfgym.plots import draw_roads, pyplot, save_figure

    s = load_scene(str(scene))
    n = len(routes)
    fig, axes = pyplot().subplots(1, n, figsize=(4 * n, 4), dpi=110, squeeze=False)
    for ax, (t, route) in zip(axes[0], enumerate(routes, 1), strict=True):
        draw_roads(ax, s)
        for i, (name, path) in enumerate(driving[route]["paths"].items()):
            xy = np.asarray(path)[:, :2]
            ax.plot(xy[:, 0], xy[:, 1], lw=2 if name == "expert" else 1, color="k" if name == "expert" else f"C{i}",
                    label=name)
        ax.set_title(f"trajectory {t} ({route})")
    axes[0][0].legend(fontsize=7)
    save_figure(fig, target)


def best_drive(table_ii: dict) -> tuple[str, str, str]:
    """(trajectory, route, method) of the best drive: fewest interventions, then the lowest position RMSE."""
    cells = [(r[m]["interventions"], r[m]["position_rmse_m"], t, r["route"], m)
             for t, r in table_ii.items() for m in METHODS if m in r]
    return min(cells)[2:]


def street_views(target: Path, scene: Path, noprior: Path, route: str, n: int = 4) -> None:
    """Street views along ``route``: the field with the road prior | without it | the reference town."""
    import cv2

    from nerfgym.envs.city import NerfCityEnv
    from nerfgym.envs.scene import load_scene
    from nerfgym.io import write_png

    city = NerfCityEnv(scene=str(scene), route=route_arg(route))
    s = city.route.length * (np.arange(n) + 0.5) / n
    xy, h = city.route.at(s)
    c2w = city.camera_poses(np.concatenate([xy, h[:, None]], 1))
    cam = city.config.car_camera.intrinsics(192, 144)
    columns = [load_scene(str(scene)).renderer("field").render(c2w, cam)[0],
               load_scene(str(noprior)).renderer("field").render(c2w, cam)[0],
               load_scene(str(scene)).renderer("reference").render(c2w, cam)[0]]
    grid = np.concatenate([np.concatenate(list(row), 1) for row in zip(*columns, strict=True)], 0)
    for j, label in enumerate(("field, road prior", "field, no prior", "reference")):
        cv2.putText(grid, label, (j * 192 + 4, 14), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (255, 255, 255), 1, cv2.LINE_AA)
    write_png(target, np.ascontiguousarray(grid))


def drive_gif(target: Path, scene: Path, path: list, route: str, renderer: str, every: int = 2) -> None:
    """An animated GIF of a driven path (T, 3): the map with the car and its camera's view (``renderer``) inset."""
    import io

    from PIL import Image

    from nerfgym.envs.city import NerfCityEnv

    env = NerfCityEnv(render_mode="rgb_array", scene=str(scene), route=route_arg(route), renderer=renderer)
    frames = []
    for pose in np.asarray(path)[::every]:
        env.reset(options={"pose": pose})
        frames.append(Image.fromarray(env.render()).resize((256, 256)))
    buf = io.BytesIO()
    frames[0].save(buf, format="GIF", save_all=True, append_images=frames[1:], duration=100 * every, loop=0)
    atomic_write_bytes(target, buf.getvalue())


def _cell(v: float | None, digits: int = 2) -> str:
    return f"{v:.{digits}f}" if v is not None and np.isfinite(v) else "n/a"


def _spread(cell: dict, metric: str, digits: int = 2) -> str:
    """A cell's mean, with its spread over the seeds when there are several: "0.12 ± 0.03"."""
    runs = cell.get("runs", {}).get(metric, [])
    sd = cell.get("std", {}).get(metric)
    text = _cell(cell.get(metric), digits)
    return text + (f" ± {sd:.{digits}f}" if len(runs) > 1 and sd is not None else "")


def report_markdown(results: dict) -> str:
    """``report.md`` from ``results.json``'s content."""
    seeds = results["seeds"]
    lines = ["# nerfgym reproduce: report", "", f"Command: `{results['command']}`  ",
             f"Seeds: world {results['world_seed']}, experiments {', '.join(map(str, seeds))} ({len(seeds)} runs of "
             "every experiment on the same towns and fields)  ",
             "Versions: " + ", ".join(f"{k} {v}" for k, v in results["versions"].items()), "",
             f"Wall time: {results['wall_seconds'] / 60:.1f} min this run; the stages took "
             f"{sum(results['stage_seconds'].values()) / 60:.1f} min when they ran ("
             + ", ".join(f"{k} {v:.0f} s" for k, v in results["stage_seconds"].items()) + ")", "",
             "Deployed in: " + ("the reference town." if results["deployed_in"] == "reference"
                                else "the field (no reference town beside the capture)."), "",
             "Cells: ours, the mean over the seeds ± the standard deviation, then the paper's figure; (better) or "
             "(worse) when every seed's figure is under or over the paper's, no mark when the seeds fall on both "
             "sides.", "",
             "## Table I: localization (ours | paper)", "",
             "| scenario | method | position RMSE [m] | yaw RMSE [deg] |", "|---|---|---|---|"]
    for k, rows in results["table_i"].items():
        for method, r in rows.items():
            pi = PAPER_TABLE_I.get(int(k), {}).get(method)
            ref = [f" \\| {pi[j]:.2f}{versus(r, m, pi[j])}" if pi else ""
                   for j, m in enumerate(("position_rmse_m", "yaw_rmse_deg"))]
            lines.append(f"| {k} | {method} | {_spread(r, 'position_rmse_m')}{ref[0]} | "
                         f"{_spread(r, 'yaw_rmse_deg')}{ref[1]} |")
    converged = [f"scenario {k}: " + ", ".join("never" if v is None else f"{v:.1f} s"
                                                 for v in rows[MAP_ROW]["runs"]["converged_after_s"])
                 for k, rows in results["table_i"].items() if MAP_ROW in rows]
    lines += ["", "Baseline, Ours and Ours+IMU are the paper's methods (Ours+IMU starts from the known start pose). "
              f"{ODOMETRY_ROW} is Ours+IMU's odometry from the same start, without the camera. Ours+IMU measures the "
              "network's error against that odometry over the first 10 s and uses an estimate only while the "
              "network is informative and agrees with the motion: one that fails in the town leaves it at "
              f"{ODOMETRY_ROW}. Baseline+IMU, not in the paper, is the same filter on Baseline's estimates."
              + (f" {MAP_ROW} is nerfgym's map-based localizer, not in the paper: a particle filter on the aerial "
                 f"field, started with no pose; its RMSE is after it converged (per seed: {'; '.join(converged)})."
                 if converged else ""),
              "", "## Table II: end-to-end driving (ours | paper)", "",
              "| trajectory | method | position RMSE [m] | yaw RMSE [deg] | interventions |", "|---|---|---|---|---|"]
    ranks = []
    for t, rows in results["table_ii"].items():
        route = rows["route"]
        for method in [m for m in METHODS if m in rows]:
            r = rows[method]
            pii = PAPER_TABLE_II.get(int(t), {}).get(method)
            pr = [f" \\| {pii[j]:.{d}f}{versus(r, m, pii[j])}" if pii else ""
                  for j, (m, d) in enumerate((("position_rmse_m", 2), ("yaw_rmse_deg", 2), ("interventions", 0)))]
            lines.append(f"| {t} ({route}) | {method} | {_spread(r, 'position_rmse_m')}{pr[0]} | "
                         f"{_spread(r, 'yaw_rmse_deg')}{pr[1]} | {_spread(r, 'interventions', 1)}{pr[2]} |")
        holds, order = rank_check(rows)
        ranks.append(f"- trajectory {t} ({route}): {'holds' if holds else 'does not hold'} ({' < '.join(order)})")
    first = results["runs"][str(seeds[0])]
    lines += ["", "Yaw RMSE in Table II: the car's direction of travel against the route's tangent (the body's yaw "
              "differs by the slip angle in curves; `body_yaw_rmse_deg` in results.json).", "",
              "The paper's order of methods (Ours+GV best, then Imit+GV and Ours, Imit worst), by the mean "
              "interventions, then the mean position RMSE:", *ranks, "",
              "Sanity, per seed: " + "; ".join(
                  f"{route}: expert " + "/".join(str(r["sanity"][route]["expert"]["interventions"])
                                                 for r in results["runs"].values())
                  + " interventions, random " + "/".join(str(r["sanity"][route]["random"]["interventions"])
                                                        for r in results["runs"].values())
                  for route in first["sanity"]),
              f"Best drive (seed {results['best']['seed']}): trajectory {results['best']['trajectory']} "
              f"({results['best']['route']}), {results['best']['method']}: `best_method.gif`.", "",
              "![trajectories](trajectories.png)", ""]
    lines += data_table(results)
    lines += street_table(results.get("fields", {}))
    if results["street_views"]:
        lines += ["Street views along trajectory 1: the aerial field with the road prior | without it | the reference.",
                  "", "![street views](street_views.png)", ""]
    lines += ["## The protocol", "", "Every parameter of this run (`Protocol`, nerfgym.experiments.protocol):", "",
              "```json", json.dumps(results["protocol"], indent=1), "```", ""]
    return "\n".join(lines)


def data_table(results: dict) -> list[str]:
    """The report's lines on what data each method of Table II learnt from, and how much of it."""
    from nerfgym.experiments.driving import DATA, DATA_TEXT

    first = next(iter(results["table_ii"].values()))
    p = results["protocol"]["driving"]
    lines = ["## What each driving method learnt from", "",
             "| method | data | samples (trajectory 1) |", "|---|---|---|"]
    for m in [m for m in METHODS if m in first]:
        lines.append(f"| {m} | {'; '.join(DATA_TEXT[d] for d in DATA[m])} | {_cell(first[m]['samples'], 0)} |")
    car = ", ".join(f"{k} {v}" for k, v in p["car"].items())
    return lines + ["", f"{p['demos']} demos per route and source; the human-like demos wander {p['wander']} m "
                        f"(standard deviation of the lateral drift), injected steering noise {p['noise']}; "
                        f"{p['augment']['views']} perturbation views per field. Deployed on the real car ({car}; "
                        "nerfgym.envs.config.RealCar, zeros with --ideal-car).", ""]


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
