"""`nerfgym reproduce --tiny`: the whole protocol end to end on toy budgets, with sanity checks that can fail."""

import json

import numpy as np
import pytest

from nerfgym.cli import main
from nerfgym.experiments.driving import TABLE_II_METHODS


@pytest.fixture(scope="module")
def tiny_report(tmp_path_factory):
    """One ``nerfgym reproduce --tiny --seeds 2`` run: (its folder, results.json)."""
    out = tmp_path_factory.mktemp("tiny") / "report"
    assert main(["reproduce", "--tiny", "--seeds", "2", "--out", str(out), "--quiet"]) == 0
    return out, json.loads((out / "results.json").read_text())


def test_tiny_protocol_end_to_end_and_cached(tiny_report):
    out, results = tiny_report
    for route, sanity in results["sanity"].items():
        assert sanity["expert"]["interventions"] == 0, route
        assert sanity["random"]["interventions"] >= 2, route  # a random policy needs the safety driver, even here
    row = results["table_ii"]["1"]
    views = results["protocol"]["driving"]["augment"]["views"]
    # each method saw the data it should: Imit the reference demos, the GV methods the ground field's views, ...
    assert row["Imit+GV"]["samples"] == row["Imit"]["samples"] + views
    assert row["Ours"]["samples"] > views
    assert row["Ours+GV"]["samples"] == row["Imit+GV"]["samples"] + row["Ours"]["samples"]
    for method in ("Imit", "Imit+GV", "Ours", "Ours+GV"):  # ... and drove the whole route with the safety driver
        cell = row[method]
        assert 0.0 < cell["position_rmse_m"] < 0.2 and 0.0 < cell["course_rmse_deg"] < 45, method
        assert cell["steps"] > 80, method  # 4.9 m at 0.05 m a step: about 100 steps
    # the DAgger rows: the same budget as the row each starts from, the drives in place of the second field demo
    dagger, demos = results["protocol"]["driving"]["dagger"], results["protocol"]["driving"]["demos"]
    assert demos == 2
    cut = (row["Ours"]["samples"] - views) // demos  # the second demo's frames (the expert's drive is deterministic)
    for method, base in (("Ours+DAgger", "Ours"), ("Ours+GV+DAgger", "Ours+GV")):
        assert row[method]["steps"] > 80, method
        assert row[base]["samples"] - cut < row[method]["samples"] <= row[base]["samples"], method
        for run in results["runs"].values():
            curve = run["dagger"]["0,0 1,0 1,1"][method]
            assert [r["iteration"] for r in curve] == list(range(dagger["iterations"] + 1))
            assert curve[-1]["samples"] == run["table_ii"]["1"][method]["samples"]
            assert curve[-1]["interventions"] == run["table_ii"]["1"][method]["interventions"]
    assert (out / "dagger.png").stat().st_size > 1000 and "DAgger improves Ours+GV" in (out / "report.md").read_text()
    for method in ("Baseline", "Ours", "Ours+IMU", "Oracle", "Oracle+IMU", "Ours+self", "Ours+self+IMU",
                   "Ours+IMU (map)", "Ours+IMU (map, from Ours)", "Oracle (wide)", "Ours (wide)"):
        cell = results["table_i"]["1"][method]
        assert np.isfinite([cell["position_rmse_m"], cell["yaw_rmse_deg"]]).all()
    # the tiny field's localizer may never settle (its labels' quality: tests/test_mcl.py)
    assert 0 <= results["table_i"]["1"]["Ours+self"]["self_labels"] <= results["protocol"]["localization"]["self_views"]
    fused, alone = results["table_i"]["1"]["Ours+IMU"], results["table_i"]["1"]["IMU alone"]
    assert fused["position_rmse_m"] <= alone["position_rmse_m"] + 0.02  # the camera never makes it worse
    report = (out / "report.md").read_text()
    assert "Table I" in report and "Table II" in report and "Ours+GV" in report and "nan" not in report
    assert "Where Ours' position error comes from" in report and "scenario 1: Ours " in report
    assert "scenario 1: Ours (wide) " in report and "larger encoder" in report
    fields = results["fields"]  # the aerial fields' street views, per class and by retrieval
    assert set(fields) == {"aerial1", "aerial1_noprior"}
    assert {"sky", "road", "house"} <= set(fields["aerial1"]["classes"])
    assert fields["aerial1"]["retrieval"]["queries"] == 12 and "retrieval median" in report
    for name in ("trajectories.png", "street_views.png", "best_method.gif"):
        assert (out / name).stat().st_size > 1000
    # two seeds: each run's tables are kept, the tables are their means with the spread, the report shows it
    assert results["seeds"] == [0, 1] and set(results["runs"]) == {"0", "1"}
    runs = [results["runs"][k]["table_ii"]["1"]["Ours+GV"]["position_rmse_m"] for k in ("0", "1")]
    cell = results["table_ii"]["1"]["Ours+GV"]
    assert runs[0] != runs[1] and cell["runs"]["position_rmse_m"] == runs
    assert cell["position_rmse_m"] == pytest.approx(np.mean(runs)) and cell["std"]["position_rmse_m"] > 0
    assert " ± " in report and "## The paper's claims" in report and '"wander"' in report
    # a rerun finds every stage cached and gives the same tables
    assert main(["reproduce", "--tiny", "--seeds", "2", "--out", str(out), "--quiet"]) == 0
    again = json.loads((out / "results.json").read_text())
    assert again["table_i"] == results["table_i"] and again["table_ii"] == results["table_ii"]
    assert "cached" in (out / "reproduce.log").read_text()


@pytest.mark.slow
def test_one_stage_with_another_seed(tiny_report, capsys):
    """``--only driving --route loop --seed 1`` reruns that stage alone on the cached fields."""
    out, results = tiny_report
    log = out / "reproduce.log"
    before = log.read_text()
    assert main(["reproduce", "--tiny", "--out", str(out), "--quiet", "--only", "driving", "--route", "loop",
                 "--seed", "1"]) == 0
    ran = log.read_text()[len(before):]
    assert "field1: cached" in ran and "gv1: cached" in ran and "driving_loop_seed1: running" in ran
    assert "localization" not in ran and "noprior" not in ran and "report" not in ran
    loop = json.loads((out / "stages" / "driving_loop_seed1.json").read_text())["result"]["table"]
    assert set(loop) == set(TABLE_II_METHODS) and "Ours+GV+DAgger" in capsys.readouterr().out
    # the tiny route with seed 1: other demos and views than seed 0's; read from the cache, then forced twice
    tiny = results["runs"]["0"]["table_ii"]["1"]
    name = f"driving_{tiny['route'].replace(' ', '_').replace(',', '-')}_seed1"
    for rerun in ([], ["--rerun"], ["--rerun"]):
        assert main(["reproduce", "--tiny", "--out", str(out), "--quiet", "--only", "driving", "--seed", "1",
                     *rerun]) == 0
        seed1 = json.loads((out / "stages" / f"{name}.json").read_text())["result"]["table"]
        assert seed1 != {m: r for m, r in tiny.items() if m != "route"}
    assert log.read_text().count(f"{name}: running") == 3  # the fixture's second seed, then forced twice
    assert main(["reproduce", "--tiny", "--out", str(out), "--quiet", "--rerun"]) == 2  # no --only: which stages?
    assert "needs only=" in capsys.readouterr().err


@pytest.mark.slow  # 75-115 s: CI runs it after the default run (.ci/run)
def test_the_same_seed_from_scratch_gives_the_same_tables(tiny_report, tmp_path):
    """Elsewhere, from nothing, with another number of worker processes: the same numbers (fits stop at a step
    count, not a time; every experiment runs on one thread). Run 0 alone, against the fixture's run 0."""
    out, _ = tiny_report
    again = tmp_path / "again"
    assert main(["reproduce", "--tiny", "--seeds", "1", "--workers", "1", "--out", str(again), "--quiet"]) == 0
    stages = sorted(f.name for f in (again / "stages").glob("*_seed0.json"))
    assert {s.split("_")[0] for s in stages} == {"driving", "localization1"}  # Table II's and Table I's

    def table(folder, name):
        return json.loads((folder / "stages" / name).read_text())["result"]["table"]

    for name in stages:
        assert table(again, name) == table(out, name), name


@pytest.mark.slow  # 30 s: the default run stays within about 10 minutes
def test_own_capture_without_a_reference_town(tmp_path):
    """A user's capture: an aerial transforms.json and a road network, no reference town beside it."""
    from nerfgym.capture import capture_town
    from nerfgym.experiments import Protocol
    from nerfgym.town import TownConfig

    capture_town(tmp_path / "mine", TownConfig(), Protocol.tiny().capture, progress=False, export_mesh=False)
    (tmp_path / "mine" / "aerial" / "scene.json").unlink()  # a user's capture has no reference town
    out = tmp_path / "report"
    assert main(["reproduce", "--tiny", "--aerial", str(tmp_path / "mine" / "aerial" / "transforms.json"),
                 "--route", "0,0 1,0 1,1", "--out", str(out), "--quiet"]) == 0
    results = json.loads((out / "results.json").read_text())
    assert results["deployed_in"] == "surface"
    assert set(results["table_ii"]["1"]) == {"route", "Ours", "Ours+DAgger"}  # the field-trained methods
    assert set(results["table_i"]["1"]) == {"Ours", "Ours+IMU", "IMU alone", "Ours+IMU (map)"}
    assert results["sanity"]["0,0 1,0 1,1"]["expert"]["interventions"] == 0
    assert "no reference town" in (out / "report.md").read_text()


def test_seeds_spread_marks_and_claims():
    """The report's arithmetic: means with spread, marks only where every seed agrees, claims decided by pairs."""
    from nerfgym.experiments.tables import CLAIMS, aggregate, versus

    def row(imit, imit_gv, ours, ours_gv):
        return {"route": "loop", **{m: {"interventions": n, "position_rmse_m": 0.1, "converged_after_s": None}
                                    for m, n in zip(("Imit", "Imit+GV", "Ours", "Ours+GV"), (imit, imit_gv, ours,
                                                                                           ours_gv), strict=True)}}

    mean = aggregate([{"1": row(9, 3, 4, 1)}, {"1": row(7, 2, 5, 0)}])["1"]
    assert mean["route"] == "loop" and mean["Imit"]["interventions"] == 8.0
    assert mean["Imit"]["std"]["interventions"] == pytest.approx(np.sqrt(2.0))
    assert mean["Imit"]["runs"]["interventions"] == [9, 7] and mean["Imit"]["converged_after_s"] is None
    assert versus(mean["Imit"], "interventions", 10) == " (better)"  # 9 and 7 are both under 10
    assert versus(mean["Imit"], "interventions", 8) == ""  # one seed either side
    assert versus(mean["Ours+GV"], "interventions", 0.0) == ""  # 1 and 0: not every seed is over 0
    best = [c for c in CLAIMS if c.text == "Ours+GV is the best method"][0]
    runs = {"runs": {s: {"table_ii": {"1": r}} for s, r in enumerate((row(9, 3, 4, 1), row(7, 2, 5, 0),
                                                                      row(1, 3, 4, 2)))}}
    assert best.pairs(runs) == [True, True, False]  # in the third, Imit drove best
