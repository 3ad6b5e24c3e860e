import json
import subprocess
import sys

import pytest

from nerfgym.cli import main

TINY = ["--lawnmower", "1", "--orbit", "2", "--aerial-width", "16", "--aerial-height", "12",
        "--ground-images", "2", "--ground-width", "8", "--ground-height", "8", "--quiet"]


def test_town_command(tmp_path, capsys):
    assert main(["town", "--scenario", "2", "--out", str(tmp_path), *TINY]) == 0
    assert "wrote" in capsys.readouterr().out
    meta = json.loads((tmp_path / "aerial" / "transforms.json").read_text())
    assert len(meta["frames"]) == 3 and meta["nerfgym"]["config"]["town"]["scenario"] == 2
    assert (tmp_path / "town.ply").stat().st_size > 1000


def test_bad_argument_is_a_clear_error(tmp_path, capsys):
    assert main(["town", "--scenario", "7", "--out", str(tmp_path), *TINY]) == 2
    assert "scenario must be one of (1, 2, 3)" in capsys.readouterr().err


def test_help_lists_the_options(capsys):
    with pytest.raises(SystemExit) as e:
        main(["town", "--help"])
    assert e.value.code == 0
    out = capsys.readouterr().out
    assert "--scenario" in out and "--pose-noise-m" in out and "Drone altitude" in out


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
