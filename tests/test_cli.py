import json
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from nerfgym.cli import main

FULL = str(Path(__file__).parents[1] / "docs" / "reports" / "full")  # the committed nerfgym reproduce, with stages/
QUICK = str(Path(__file__).parents[1] / "docs" / "reports" / "quick")  # the committed nerfgym reproduce --quick
TINY = ["--lawnmower", "1", "--orbit", "2", "--aerial-width", "16", "--aerial-height", "12",
        "--ground-images", "2", "--ground-width", "8", "--ground-height", "8", "--quiet"]


def test_town_command(tmp_path, capsys):
    assert main(["town", "--scenario", "2", "--out", str(tmp_path), *TINY]) == 0
    assert "wrote" in capsys.readouterr().out
    meta = json.loads((tmp_path / "aerial" / "transforms.json").read_text())
    assert len(meta["frames"]) == 3 and meta["nerfgym"]["config"]["town"]["scenario"] == 2
    assert (tmp_path / "town.ply").stat().st_size > 1000


def test_bad_argument_is_a_clear_error(tmp_path, capsys):
    """A value the config refuses is a usage error naming the flag, before anything is written."""
    with pytest.raises(SystemExit) as e:
        main(["town", "--scenario", "7", "--out", str(tmp_path / "town"), *TINY])
    assert e.value.code == 2 and not (tmp_path / "town").exists()
    err = capsys.readouterr().err.splitlines()[-1]
    assert err.startswith("nerfgym town: error: argument --scenario: ") and "must be one of (1, 2, 3)" in err


def test_help_lists_the_options(capsys):
    with pytest.raises(SystemExit) as e:
        main(["town", "--help"])
    assert e.value.code == 0
    out = capsys.readouterr().out
    assert "--scenario" in out and "--pose-noise-m" in out and "Drone altitude" in out


def test_compare_a_run_with_itself(capsys):
    assert main(["compare", QUICK, QUICK]) == 0
    assert " 0 differ" in capsys.readouterr().out


def test_compare_refuses_what_is_not_a_run(tmp_path, capsys):
    assert main(["compare", QUICK, str(tmp_path)]) == 2
    assert capsys.readouterr().err.startswith("nerfgym compare: error: ")


def test_table_over_seeds(capsys):
    assert main(["table", FULL]) == 0
    out = capsys.readouterr().out
    assert all(f"({route}) | Ours+GV |" in out for route in ("loop", "outer", "zigzag"))
    assert "seeds [0, 1, 2]" in out


def test_table_i_from_the_localization_stages_alone(tmp_path, capsys):
    (tmp_path / "stages").mkdir()  # a nerfgym reproduce --only localization folder: no report, no driving stages
    for record in Path(FULL, "stages").glob("localization*_seed*.json"):
        shutil.copy(record, tmp_path / "stages")
    assert main(["table", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert all(f"| {k} | Ours+IMU |" in out for k in (1, 2, 3)) and "| trajectory |" not in out
    assert "seeds [0, 1, 2]" in out and "- Ours+IMU beats Baseline (position RMSE below Baseline's): " in out


def test_table_yaw_split(capsys):
    assert main(["table", FULL, "--yaw-split"]) == 0
    out = capsys.readouterr().out.split("in lane")[1]
    assert "| expert |" in out and "| Ours+GV |" in out


def test_table_refuses_a_folder_without_stage_records(capsys):
    assert main(["table", QUICK]) == 2  # the committed quick report keeps no stages/
    assert "no driving stage records" in capsys.readouterr().err


@pytest.mark.slow
def test_default_town_command(tmp_path):
    """The README's command at its defaults: 100 aerial images at 256x192 and 200 ground images."""
    subprocess.run([sys.executable, "-m", "nerfgym", "town", "--scenario", "1", "--out", str(tmp_path), "--quiet"],
                   check=True)
    aerial = json.loads((tmp_path / "aerial" / "transforms.json").read_text())
    ground = json.loads((tmp_path / "ground" / "transforms.json").read_text())
    assert len(aerial["frames"]) == 100 and (aerial["w"], aerial["h"]) == (256, 192)
    assert len(ground["frames"]) == 200
    assert len(list((tmp_path / "aerial" / "images").glob("*.png"))) == 100


def test_reproduce_flags_reach_the_protocol():
    from nerfgym.agents.expert import ExpertConfig
    from nerfgym.cli import build_parser
    from nerfgym.cli.experiments import reproduce_protocol
    from nerfgym.envs.realcar import RealCar
    from nerfgym.experiments import Protocol

    parse = build_parser().parse_args
    plain = reproduce_protocol(parse(["reproduce", "--quick", "--out", "o"]))
    assert plain.driving == Protocol.quick().driving and plain.driving.dagger.iterations == 3
    asked = reproduce_protocol(parse(["reproduce", "--quick", "--out", "o", "--dagger-iterations", "0", "--expert",
                                      "anticipating", "--ideal-car", "--seeds", "4"]))
    assert asked.driving.dagger.iterations == 0 and asked.driving.expert == ExpertConfig.anticipating()
    assert asked.driving.car == RealCar.ideal() and asked.seeds == 4
