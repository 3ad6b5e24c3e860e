"""The report of ``nerfgym reproduce``: ``report.md`` (the paper's tables with its numbers beside ours),
the figures (driven paths, street views) and a GIF of the best drive."""

from __future__ import annotations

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


def _cell(v: float, digits: int = 2) -> str:
    return f"{v:.{digits}f}" if np.isfinite(v) else "n/a"


def report_markdown(results: dict) -> str:
    """``report.md`` from ``results.json``'s content."""
    lines = ["# nerfgym reproduce: report", "", f"Command: `{results['command']}`  ",
             f"Seeds: world {results['world_seed']}, experiments {results['seed']}  ",
             "Versions: " + ", ".join(f"{k} {v}" for k, v in results["versions"].items()), "",
             f"Wall time: {results['wall_seconds'] / 60:.1f} min this run; the stages took "
             f"{sum(results['stage_seconds'].values()) / 60:.1f} min when they ran ("
             + ", ".join(f"{k} {v:.0f} s" for k, v in results["stage_seconds"].items()) + ")", "",
             "Deployed in: " + ("the reference town." if results["deployed_in"] == "reference"
                                else "the field (no reference town beside the capture)."), "",
             "## Table I: localization (ours | paper)", "",
             "| scenario | method | position RMSE [m] | yaw RMSE [deg] |", "|---|---|---|---|"]
    for k, rows in results["table_i"].items():
        for method, r in rows.items():
            pi = PAPER_TABLE_I.get(int(k), {}).get(method)
            ref, ref_yaw = (f" \\| {pi[0]:.2f}", f" \\| {pi[1]:.2f}") if pi else ("", "")
            lines.append(f"| {k} | {method} | {_cell(r['position_rmse_m'])}{ref} | "
                         f"{_cell(r['yaw_rmse_deg'])}{ref_yaw} |")
    converged = [f"scenario {k}: " + ("never" if rows[MAP_ROW]["converged_after_s"] is None
                                      else f"{rows[MAP_ROW]['converged_after_s']:.1f} s")
                 for k, rows in results["table_i"].items() if MAP_ROW in rows]
    lines += ["", "Baseline, Ours and Ours+IMU are the paper's methods (Ours+IMU starts from the known start pose). "
              f"{ODOMETRY_ROW} is Ours+IMU's odometry from the same start, without the camera. Ours+IMU measures the "
              "network's error against that odometry over the first 10 s and uses an estimate only while the "
              "network is informative and agrees with the motion: one that fails in the town leaves it at "
              f"{ODOMETRY_ROW}. Baseline+IMU, not in the paper, is the same filter on Baseline's estimates."
              + (f" {MAP_ROW} is nerfgym's map-based localizer, not in the paper: a particle filter on the aerial "
                 f"field, started with no pose; its RMSE is after it converged ({', '.join(converged)})."
                 if converged else ""),
              "", "## Table II: end-to-end driving (ours | paper)", "",
              "| trajectory | method | position RMSE [m] | yaw RMSE [deg] | interventions |", "|---|---|---|---|---|"]
    for t, rows in results["table_ii"].items():
        route = rows["route"]
        for method in [m for m in METHODS if m in rows]:
            r = rows[method]
            pii = PAPER_TABLE_II.get(int(t), {}).get(method)
            pr = (f" \\| {pii[0]:.2f}", f" \\| {pii[1]:.2f}", f" \\| {pii[2]}") if pii else ("", "", "")
            lines.append(f"| {t} ({route}) | {method} | {_cell(r['position_rmse_m'])}{pr[0]} | "
                         f"{_cell(r['yaw_rmse_deg'])}{pr[1]} | {r['interventions']}{pr[2]} |")
    lines += ["", "Yaw RMSE in Table II: the car's direction of travel against the route's tangent (the body's yaw "
              "differs by the slip angle in curves; `body_yaw_rmse_deg` in results.json).",
              "Sanity: " + "; ".join(f"{route}: expert {s['expert']['interventions']} interventions, random "
                                         f"{s['random']['interventions']}" for route, s in results["sanity"].items()),
              f"Best drive: trajectory {results['best']['trajectory']} ({results['best']['route']}), "
              f"{results['best']['method']}: `best_method.gif`.", "",
              "![trajectories](trajectories.png)", ""]
    lines += street_table(results.get("fields", {}))
    if results["street_views"]:
        lines += ["Street views along trajectory 1: the aerial field with the road prior | without it | the reference.",
                  "", "![street views](street_views.png)", ""]
    return "\n".join(lines)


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
