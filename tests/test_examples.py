"""Every script in examples/ runs as a user runs it (a subprocess from the repository root) at a tiny size, and
what it wrote or printed is checked: pictures of the right shape that look like the town, numbers in a sane
range. The fitted run and ground capture some examples read are conftest's tiny ones."""

from __future__ import annotations

import json
import math
import os
import re
import subprocess
import sys
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

from nerfgym.io import read_png

ROOT = Path(__file__).resolve().parents[1]
SLOW = pytest.mark.slow


@dataclass(frozen=True)
class Example:
    """One example's tiny run and what it must have done."""

    script: str
    """File name in examples/."""
    args: tuple[str, ...]
    """Its arguments: "{out}" is the test's output folder, "{run}" a tiny fitted run folder, "{ground}" a tiny
    ground capture with semantic masks."""
    check: Callable[[Path, str], None]
    """Asserts on what it wrote under the output folder and printed (its stdout)."""
    needs: tuple[str, ...] = ()
    """Modules of optional extras: the test skips without them."""
    env: tuple[tuple[str, str], ...] = ()
    """Environment variables for its process."""


def _png(path: Path) -> np.ndarray:
    image = read_png(path)
    assert image is not None, f"{path}: no picture"
    return image.astype(np.float64)


def _looks_like(view: np.ndarray, reference: np.ndarray, tolerance: float = 30.0) -> None:
    """``view`` is a picture (not blank) within ``tolerance`` grey levels (mean absolute) of ``reference``."""
    assert view.std() > 20 and reference.std() > 20
    assert np.abs(view - reference).mean() < tolerance


def check_bake_views(out: Path, stdout: str) -> None:
    picture = _png(out / "bakes.png")
    assert picture.shape == (192, 3 * 256 + 3 * 192, 3)  # one pose: three views at 256x192, three at 64x64 x 3
    reference, volumetric, surface = (picture[:, 256 * k:256 * (k + 1)] for k in range(3))
    _looks_like(volumetric, reference)
    _looks_like(surface, reference)


def check_behaviour_cloning(out: Path, stdout: str) -> None:
    rows = {m[0]: m[1:] for m in re.findall(r"(Ours-demos|Ours) +(\d+) images -> reference town: +(\d+) "
                                            r"interventions, path RMSE ([\d.]+) m ([\d.]+) deg", stdout)}
    assert sorted(rows) == ["Ours", "Ours-demos"], stdout
    assert int(rows["Ours"][0]) == int(rows["Ours-demos"][0]) + 32  # the demos plus --views perturbation views
    for samples, interventions, rmse_m, course_deg in rows.values():
        assert int(samples) > 0 and int(interventions) >= 0
        assert float(rmse_m) < 0.5 and float(course_deg) < 45  # the safety driver keeps the car near the route


def check_build_town(out: Path, stdout: str) -> None:
    from nerfgym.data import load_transforms

    aerial, ground = load_transforms(out / "aerial"), load_transforms(out / "ground")
    assert len(aerial) == 4 * 4 + 8 and aerial.images.shape[1:] == (192, 256, 3)  # lawnmower 4x4, orbit 8
    assert len(ground) == 16
    views = _png(out / "example_views.png")
    assert views.shape == (2 + 192 + 2, 2 + 2 * (256 + 2), 3)  # the drone's and the car's view, 2 px gutters
    assert views[2:194, 2:258].std() > 20 and views[2:194, 260:516].std() > 20
    assert _png(out / "preview" / "map.png").std() > 10
    sky = float(re.search(r"sky in (\d+)% of pixels", stdout)[1])
    assert 5 < sky < 95, stdout


def check_dagger(out: Path, stdout: str) -> None:
    from nerfgym.io import read_artifact

    saved = read_artifact(out / "dagger.json", "nerfgym.dagger_curve", 1)
    table = [json.loads(line) for line in stdout.splitlines() if line.startswith('{"seed"')]
    assert table == saved["rows"] and [(r["seed"], r["iteration"]) for r in table] == [(0, 0), (0, 1), (1, 0), (1, 1)]
    for first, second in (table[:2], table[2:]):
        assert second["samples"] > first["samples"] > 0  # the policy's drive was aggregated
        assert 0 <= second["policy_share"] <= 1
    for row in table:
        assert row["interventions"] >= 0 and math.isfinite(row["position_rmse_m"])
        assert math.isfinite(row["course_rmse_deg"])
    assert saved["expert_floor"]["interventions"] == 0
    assert _png(out / "dagger.png").shape[2] == 3


def check_expert_floor(out: Path, stdout: str) -> None:
    from nerfgym.io import read_artifact

    rows = read_artifact(out / "floor.json", "nerfgym.expert_floor", 1)["rows"]
    assert [row["expert"] for row in rows] == ["old", "anticipating"]
    assert rows == [json.loads(line) for line in stdout.splitlines() if line.startswith("{")]
    for row in rows:
        assert row["interventions"] == 0 and 0 < row["course_rmse_deg"] < 5 and row["position_rmse_m"] < 0.05
    assert rows[1]["position_rmse_m"] < rows[0]["position_rmse_m"]  # it cuts the corner less


def check_density_map(out: Path, stdout: str) -> None:
    picture = _png(out / "density.png")
    assert picture.shape == (96, 96, 3)  # (ny, nx): conftest's tiny fit is a 96-cell grid
    assert np.array_equal(picture[..., 0], picture[..., 2])  # grey
    assert 0.01 < (picture > 128).mean() < 0.5  # houses are dense in the band, the streets are not


def check_field_vs_reference(out: Path, stdout: str) -> None:
    picture = _png(out / "field_vs_reference.png")
    assert picture.shape == (192, 192 + 256 + 256 + 192, 3)  # one pose: observation, field, reference, map
    _looks_like(picture[:, 192:448], picture[:, 448:704])


def check_localize(out: Path, stdout: str) -> None:
    result = json.loads((out / "localization.json").read_text())
    assert result["frames"] == len(result["paths"]["truth"]) > 10
    alone, fused = result["table"]["Ours"], result["table"]["Ours+IMU"]
    for row in (alone, fused):
        assert 0 < row["position_rmse_m"] < 8 and 0 < row["yaw_rmse_deg"] <= 180  # the town is 12 m across
    assert fused["position_rmse_m"] < 1.0  # the EKF starts at the known pose and the IMU keeps it near
    assert (out / "pose_default_Ours.pt").stat().st_size > 0 and _png(out / "localization.png").std() > 10


def check_localize_map(out: Path, stdout: str) -> None:
    import imageio.v3 as iio

    gif = iio.imread(out / "mcl.gif")
    assert gif.shape[0] == 3 and gif.shape[3] == 3  # frames 0, 2 and 4 of the reset and 4 steps
    assert "(3 frames)" in stdout and _png(out / "mcl.png").std() > 10


def check_random_agent(out: Path, stdout: str) -> None:
    import cv2

    steps, why = re.search(r"episode 0: (\d+) steps, return [-\d.]+, ended by (.+)", stdout).groups()
    assert why in ("is_success", "off_road", "off_route", "collision", "time limit")
    video = cv2.VideoCapture(str(out / "random-episode-0.mp4"))
    assert video.get(cv2.CAP_PROP_FRAME_COUNT) == int(steps) + 1  # the reset's frame and one per step
    assert (video.get(cv2.CAP_PROP_FRAME_WIDTH), video.get(cv2.CAP_PROP_FRAME_HEIGHT)) == (512, 512)


def check_rllib_ppo(out: Path, stdout: str) -> None:
    (row,) = json.loads((out / "curve.json").read_text())
    assert row["iteration"] == 1 and row["env_steps"] >= 128 * 2  # one fragment of n_steps per car
    assert (out / "checkpoint").is_dir() and any((out / "checkpoint").iterdir())


def check_street_views(out: Path, stdout: str) -> None:
    picture = _png(out / "street_views.png")
    assert picture.shape == (2 * 24 * 2, 3 * 32 * 2, 3)  # 2 poses of 32x24 views, 3 columns, scale 2
    reference, fitted, scene = (picture[:, 64 * k:64 * (k + 1)] for k in range(3))
    assert fitted.std() > 10
    _looks_like(scene, reference, tolerance=20)  # the default town's surface bake


def check_traffic(out: Path, stdout: str) -> None:
    import minari

    report = json.loads((out / "traffic.json").read_text())
    rows = report["results"]["0"]
    assert sorted(rows) == ["Ours, no traffic", "Ours, traffic", "expert"]
    for row in rows.values():
        assert 0 <= row["collisions"] <= row["interventions"] and 0 <= row["position_rmse_m"] < 0.5
    assert rows["expert"]["collisions"] == 0 and rows["expert"]["finished"] == 1.0
    assert "| Ours, traffic |" in (out / "traffic.md").read_text()
    picture = _png(out / "traffic.png")
    assert picture.shape == (512, 1024, 3) and picture.std() > 20  # the map, and the camera at 512x512
    os.environ["MINARI_DATASETS_PATH"] = str(out / "minari")
    try:
        assert list(minari.list_local_datasets()) == ["nerfcity/00_10-traffic2-s0-v0"]
    finally:
        os.environ.pop("MINARI_DATASETS_PATH")


def check_train_ppo(out: Path, stdout: str, actions: int = 1) -> None:
    from stable_baselines3 import PPO

    curve = json.loads((out / "curve.json").read_text())
    assert curve["steps"] == 128 * 2  # one rollout of n_steps per car
    assert [e["steps"] for e in curve["evals"]][-1] == 256 and len(curve["evals"]) == 2
    assert all(math.isfinite(e["eval_return"]) for e in curve["evals"]) and math.isfinite(curve["random_return"])
    model = PPO.load(out / "ppo_nerfcity.zip", device="cpu")
    action, _ = model.predict(np.zeros((64, 64, 3), np.uint8), deterministic=True)
    assert action.shape == (actions,) and (abs(action) <= 1).all()
    assert _png(out / "learning_curve.png").std() > 10


EXAMPLES = [
    pytest.param(Example("bake_views.py", ("--out", "{out}/bakes.png", "--starts", "1.0"), check_bake_views),
                 id="bake_views", marks=SLOW),
    pytest.param(Example("behaviour_cloning.py", ("--routes", "0,0 1,0", "--views", "32", "--demos", "1",
                                                  "--epochs", "1"), check_behaviour_cloning),
                 id="behaviour_cloning", marks=SLOW),
    pytest.param(Example("build_town.py", ("--out", "{out}"), check_build_town), id="build_town", marks=SLOW),
    pytest.param(Example("dagger.py", ("--route", "0,0 1,0", "--expert-episodes", "1", "--iterations", "1",
                                       "--episodes", "1", "--epochs", "1", "--seeds", "2", "--plot", "{out}/dagger.png",
                                       "--out", "{out}/dagger.json"), check_dagger), id="dagger", marks=SLOW),
    pytest.param(Example("density_map.py", ("{run}", "--out", "{out}/density.png"), check_density_map),
                 id="density_map"),
    pytest.param(Example("expert_floor.py", ("--routes", "0,0 1,0 1,1", "--seeds", "1", "--out", "{out}/floor.json"),
                         check_expert_floor), id="expert_floor"),
    pytest.param(Example("field_vs_reference.py", ("--out", "{out}/field_vs_reference.png", "--starts", "1.0"),
                         check_field_vs_reference), id="field_vs_reference", marks=SLOW),
    pytest.param(Example("localize.py", ("--route", "0,0 1,0", "--views", "64", "--epochs", "1", "--out", "{out}"),
                         check_localize), id="localize", marks=SLOW),
    pytest.param(Example("localize_map.py", ("--out", "{out}/mcl.png", "--gif", "{out}/mcl.gif", "--frames", "4"),
                         check_localize_map, needs=("imageio",)), id="localize_map", marks=SLOW),
    pytest.param(Example("random_agent.py", ("--out", "{out}", "--episodes", "1"), check_random_agent,
                         needs=("moviepy",)), id="random_agent", marks=SLOW),
    pytest.param(Example("rllib_ppo.py", ("--runners", "1", "--envs-per-runner", "2", "--iterations", "1",
                                          "--out", "{out}"), check_rllib_ppo, needs=("ray.rllib",),
                         env=(("RAY_worker_niceness", "0"),)),  # Ray's default, 15, starves the runner
                 id="rllib_ppo", marks=SLOW),
    pytest.param(Example("street_views.py", ("{ground}", "{run}", "nerfgym/scenes/default", "--poses", "2",
                                             "--out", "{out}/street_views.png"), check_street_views),
                 id="street_views"),
    pytest.param(Example("train_ppo.py", ("--num-envs", "2", "--timesteps", "256", "--eval-every", "100000",
                                          "--eval-starts", "1", "--out", "{out}"), check_train_ppo,
                         needs=("stable_baselines3",)), id="train_ppo", marks=SLOW),
    pytest.param(Example("train_ppo.py", ("--num-envs", "2", "--timesteps", "256", "--eval-every", "100000",
                                          "--eval-starts", "1", "--traffic", "2", "--control", "steer_speed",
                                          "--min-speed", "0", "--out", "{out}"),
                         lambda out, stdout: check_train_ppo(out, stdout, actions=2), needs=("stable_baselines3",)),
                 id="train_ppo_traffic", marks=SLOW),
    pytest.param(Example("traffic.py", ("--out", "{out}", "--cars", "2", "--route", "0,0 1,0", "--seeds", "0",
                                        "--views", "32", "--epochs", "1"), check_traffic, needs=("minari",)),
                 id="traffic", marks=SLOW),
]


def test_every_example_has_a_test():
    tested = sorted({p.values[0].script for p in EXAMPLES})
    assert tested == sorted(p.name for p in (ROOT / "examples").glob("*.py"))


@pytest.mark.parametrize("example", EXAMPLES)
def test_example(example: Example, tmp_path, request):
    for module in example.needs:
        pytest.importorskip(module)
    places = {"out": str(tmp_path)}
    if any("{run}" in a or "{ground}" in a for a in example.args):
        places["run"] = str(request.getfixturevalue("tiny_run")[0])
        places["ground"] = str(request.getfixturevalue("tiny_aerial") / "ground")
    args = [a.format(**places) for a in example.args]
    done = subprocess.run([sys.executable, f"examples/{example.script}", *args], cwd=ROOT, capture_output=True,
                          text=True, timeout=600, env={**os.environ, **dict(example.env)})
    assert done.returncode == 0, done.stderr[-3000:]
    example.check(tmp_path, done.stdout)
