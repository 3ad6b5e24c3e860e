"""`nerfgym reproduce --tiny`: the whole protocol end to end on toy budgets, with sanity checks that can fail."""

import json

import numpy as np

from nerfgym.cli import main


def test_tiny_protocol_end_to_end_and_cached(tmp_path):
    out = tmp_path / "report"
    assert main(["reproduce", "--tiny", "--out", str(out), "--quiet"]) == 0
    results = json.loads((out / "results.json").read_text())
    for route, sanity in results["sanity"].items():
        assert sanity["expert"]["interventions"] == 0, route
        assert sanity["random"]["interventions"] >= 5, route  # a random policy needs the safety driver a lot
    table_ii = results["table_ii"]["1"]
    for method in ("Imit", "Imit+GV", "Ours", "Ours+GV"):
        cell = table_ii[method]
        assert np.isfinite([cell["position_rmse_m"], cell["yaw_rmse_deg"]]).all() and cell["interventions"] >= 0
    for method in ("Baseline", "Ours", "Ours+IMU"):
        cell = results["table_i"]["1"][method]
        assert np.isfinite([cell["position_rmse_m"], cell["yaw_rmse_deg"]]).all()
    report = (out / "report.md").read_text()
    assert "Table I" in report and "Table II" in report and "Ours+GV" in report and "nan" not in report
    for name in ("trajectories.png", "street_views.png", "best_method.gif"):
        assert (out / name).stat().st_size > 1000
    # a rerun finds every stage cached and gives the same tables
    assert main(["reproduce", "--tiny", "--out", str(out), "--quiet"]) == 0
    again = json.loads((out / "results.json").read_text())
    assert again["table_i"] == results["table_i"] and again["table_ii"] == results["table_ii"]
    assert "cached" in (out / "reproduce.log").read_text()
    # the same seed from scratch, elsewhere: the same numbers (fits stop at a step count, not a time)
    fresh = tmp_path / "again"
    assert main(["reproduce", "--tiny", "--out", str(fresh), "--quiet"]) == 0
    other = json.loads((fresh / "results.json").read_text())
    assert other["table_i"] == results["table_i"] and other["table_ii"] == results["table_ii"]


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
    assert results["deployed_in"] == "field"
    assert set(results["table_ii"]["1"]) == {"route", "Ours"} and set(results["table_i"]["1"]) == {"Ours", "Ours+IMU"}
    assert results["sanity"]["0,0 1,0 1,1"]["expert"]["interventions"] == 0
    assert "no reference town" in (out / "report.md").read_text()
