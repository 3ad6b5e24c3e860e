"""The report's figures: every method's driven path on the map (``trajectories.png``), street views of the fields
beside the reference town (``street_views.png``), a GIF of one drive (``best_method.gif``) and DAgger's rows after
each iteration (``dagger.png``).

Reads scene folders (``OUT/scenes/*``) and the driving experiment's paths (each (T, 3) [x [m], y [m], yaw [rad]]);
writes the image files it is given.
"""

from __future__ import annotations

import textwrap
from pathlib import Path

import numpy as np

from nerfgym.experiments.driving import route_arg
from nerfgym.io import atomic_write_bytes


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
    columns = [load_scene(str(scene)).renderer("surface").render(c2w, cam)[0],
               load_scene(str(noprior)).renderer("surface").render(c2w, cam)[0],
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


def dagger_figure(target: Path, curves: dict[str, dict[str, list[list[dict]]]], floors: dict[str, dict],
                  starts: dict[str, dict[str, tuple[str, list[dict]]]] | None = None) -> None:
    """Interventions and course RMSE after each DAgger iteration (iteration 0: the first training), per route
    (``curves``: route -> method -> one curve per seed, each :func:`~nerfgym.agents.dagger.dagger`'s rows with the
    deployed metrics): every seed thin, the mean and standard deviation over seeds bold, the expert's own drive
    on the same car dashed (``floors``: route -> its metrics), and the mean of the row each method starts from
    dotted in its colour (``starts``: route -> method -> (that row's name, its deployed rows per seed))."""
    from nerfgym.plots import pyplot, save_figure

    fig, axes = pyplot().subplots(2, len(curves), figsize=(4.2 * len(curves), 6), dpi=110, squeeze=False)
    for j, (route, methods) in enumerate(curves.items()):
        for k, (ax, key, label) in enumerate(zip(axes[:, j], ("interventions", "course_rmse_deg"),
                                                 ("interventions", "course RMSE [deg]"), strict=True)):
            for i, (method, seeds) in enumerate(methods.items()):
                its = [row["iteration"] for row in seeds[0]]
                values = np.array([[row[key] for row in curve] for curve in seeds], np.float64)
                ax.plot(its, values.T, color=f"C{i}", alpha=0.25, lw=1)
                ax.errorbar(its, values.mean(0), values.std(0), color=f"C{i}", marker="o", capsize=3,
                            label=f"{method} ({len(seeds)} seeds)")
                if starts and method in starts.get(route, {}):
                    name, rows = starts[route][method]
                    ax.axhline(np.mean([r[key] for r in rows]), color=f"C{i}", ls=":", lw=1.5,
                               label=f"{name} (mean), the row it starts from")
                ax.set_xticks(its)
            ax.axhline(floors[route][key], color="k", ls="--", lw=1, label="the expert, same car")
            ax.set_ylabel(label)
            ax.set_xlabel("DAgger iteration (0: the first training)" if k else "")
        axes[0, j].set_title(route)
    axes[0, 0].legend(fontsize=7)
    title = "DAgger in the aerial field, each iteration deployed on the real car in the reference town"
    fig.suptitle(textwrap.fill(title, int(11 * fig.get_figwidth())))  # about 11 characters an inch: one column wraps
    save_figure(fig, target)
