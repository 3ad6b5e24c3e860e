"""The report's readers and writers on the committed reports: ``nerfgym compare``'s function, ``nerfgym table``'s,
the old key of Table II's yaw metric, and ``report.md``'s tables."""

import json
import shutil
from pathlib import Path

import pytest

from nerfgym.errors import ArtifactError
from nerfgym.experiments.compare import compare
from nerfgym.experiments.markdown import report_markdown
from nerfgym.experiments.records import driving_row, load_results
from nerfgym.experiments.table_ii import print_table
from nerfgym.experiments.tables import better_drive, claims, paired_verdict

REPORTS = Path(__file__).resolve().parents[1] / "docs" / "reports"
QUICK, FULL = REPORTS / "quick", REPORTS / "full"  # quick: results.json only; full: stages/ too


def test_a_run_is_the_same_as_itself_and_a_changed_cell_is_named(tmp_path, capsys):
    assert compare(QUICK, QUICK) == 0
    assert " 0 differ" in capsys.readouterr().out
    results = json.loads((QUICK / "results.json").read_text())
    results["runs"]["1"]["table_ii"]["2"]["Ours"]["position_rmse_m"] += 0.25
    (tmp_path / "results.json").write_text(json.dumps(results))
    assert compare(QUICK, tmp_path) == 1
    out = capsys.readouterr().out
    assert " 1 differ" in out and "position_rmse_m: largest difference 0.25 (runs/1/table_ii/2/Ours)" in out
    results["seeds"] = [0]
    (tmp_path / "results.json").write_text(json.dumps(results))
    with pytest.raises(ArtifactError, match="different seeds"):
        compare(QUICK, tmp_path)


def test_the_old_key_of_the_course_error_is_the_same_metric(tmp_path):
    """A run recorded with Table II's ``course_rmse_deg`` under its old name compares equal to one with the new
    name; Table I's ``yaw_rmse_deg`` (the body's) is left alone. The committed full report has the new name."""
    results = json.loads((FULL / "results.json").read_text())
    for run in results["runs"].values():
        for row in run["table_ii"].values():
            for method in [m for m in row if m != "route"]:
                row[method]["yaw_rmse_deg"] = row[method].pop("course_rmse_deg")  # the old name
    (tmp_path / "results.json").write_text(json.dumps(results))
    assert compare(FULL, tmp_path) == 0
    loaded = load_results(tmp_path)
    cell = loaded["table_ii"]["1"]["Ours+GV"]
    assert cell["course_rmse_deg"] == pytest.approx(sum(cell["runs"]["course_rmse_deg"]) / 3)
    assert "course_rmse_deg" in cell["std"] and "yaw_rmse_deg" not in set(cell) | set(cell["std"]) | set(cell["runs"])
    table_i = loaded["table_i"]["1"]["Ours"]
    assert "yaw_rmse_deg" in table_i and "course_rmse_deg" not in table_i
    new = {"course_rmse_deg": 2.0, "yaw_rmse_deg": 9.0}  # a record with both keeps the new one, as it is
    assert driving_row(new) == new and driving_row({"yaw_rmse_deg": 3.0}) == {"course_rmse_deg": 3.0}


def test_stage_records_compare_with_themselves_and_name_a_changed_path(tmp_path, capsys):
    (tmp_path / "stages").mkdir()
    for name in ("driving_loop_seed0", "field1"):
        shutil.copy(FULL / "stages" / f"{name}.json", tmp_path / "stages")
    assert compare(FULL, tmp_path, stages=True) == 0
    assert "the 2 stages both hold: driving_loop_seed0, field1" in capsys.readouterr().out
    record = json.loads((tmp_path / "stages" / "driving_loop_seed0.json").read_text())
    record["result"]["table"]["Imit"]["interventions"] += 1
    record["seconds"] += 100.0  # how long a stage took is not a result
    (tmp_path / "stages" / "driving_loop_seed0.json").write_text(json.dumps(record))
    assert compare(FULL, tmp_path, stages=True) == 1
    assert "interventions: largest difference 1 (driving_loop_seed0/table/Imit)" in capsys.readouterr().out


def test_table_ii_over_seeds_from_the_stage_records(capsys):
    print_table(FULL)
    out = capsys.readouterr().out
    for route in ("1 (loop)", "2 (outer)", "3 (zigzag)"):
        assert sum(line.startswith(f"| {route} |") for line in out.splitlines()) == 4, route
    # seeds 0-2 of the committed full run, its mean ± std beside the paper's figure (benchmarks/RESULTS.md)
    assert "| 1 (loop) | Ours+GV | 0.04 ± 0.01 \\| 0.11 (better) | 3.34 ± 0.04 \\| 2.21 (worse) |" in out
    assert "seeds [0, 1, 2]" in out and "yaw RMSE, all" not in out
    assert "- Ours+GV is the best method: undecided at 9 runs (2 held" in out  # paired, route by route


def test_table_ii_yaw_split(capsys):
    print_table(FULL, yaw_split=True)
    out = capsys.readouterr().out
    assert "in lane (within 0.1 m)" in out and out.rstrip().endswith("nerfgym table " + str(FULL) + " --yaw-split")
    # neither the expert nor Ours+GV leaves its lane on loop; the split's "all" is Table II's course RMSE
    assert "| loop | expert | 2.40 ± 0.02 | 2.40 ± 0.02 | 0.000 ± 0.000 | 0.00 ± 0.00 |" in out
    assert "| loop | Ours+GV | 3.34 ± 0.04 | 3.34 ± 0.04 | 0.000 ± 0.000 | 0.00 ± 0.00 |" in out
    assert "| 1 (loop) | Ours+GV | 0.04 ± 0.01 \\| 0.11 (better) | 3.34 ± 0.04 \\|" in out


def test_report_markdown_gives_the_committed_tables():
    """``report.md``'s Table I and II rows from the committed results.json are the committed report's rows."""
    text = report_markdown(load_results(QUICK))
    committed = (QUICK / "report.md").read_text()
    rows = [line for line in text.splitlines() if line.startswith(("| 1 ", "| 2 ", "| 3 "))]
    assert len(rows) > 12 and all(row in committed for row in rows)
    assert "`course_rmse_deg` in results.json" in text and "nan" not in text


def test_a_verdict_needs_a_sign_test_to_say_holds_or_fails():
    assert paired_verdict([True] * 5).startswith("holds (5 of 5")
    assert paired_verdict([False] * 6).startswith("fails (0 of 6")
    assert paired_verdict([True, True, False, True]) == ("undecided at 4 runs (3 held; at that rate about 13 runs "
                                                         "would decide it)")
    assert paired_verdict([True, False] * 3) == "undecided at 6 runs (3 held)"  # no number of runs decides a coin
    assert paired_verdict([True] * 4).startswith("undecided")  # 4 of 4 is p = 0.0625 one-sided
    assert paired_verdict([]) == "undecided at 0 runs (0 held)"


def test_the_claims_of_the_committed_full_report():
    """The committed full report (3 scenarios x 3 seeds): neither Ours nor Ours+IMU came near Baseline, the road
    prior improved every street view, and no Table II claim is decided at 9 runs."""
    verdicts = {c["claim"].split(" (")[0]: c["verdict"].split(" (")[0].split(" at")[0]
                for c in claims(load_results(FULL))}
    assert verdicts["IMU fusion improves Ours"] == "undecided"  # Ours+IMU is the IMU alone: no estimate fused
    assert verdicts["The road prior improves the street views"] == "holds"
    assert verdicts["Ours is comparable to Baseline"] == verdicts["Ours+IMU beats Baseline"] == "fails"
    assert verdicts["Ours+GV is the best method"] == verdicts["Ours needs fewer interventions than Imit"] == "undecided"


def test_a_drive_with_fewer_interventions_wins_then_the_lower_rmse():
    a, b = {"interventions": 0, "position_rmse_m": 0.3}, {"interventions": 1, "position_rmse_m": 0.1}
    assert better_drive(a, b) and not better_drive(b, a)
    assert better_drive({**a, "position_rmse_m": 0.2}, a) and not better_drive(a, a)


def test_the_road_prior_claim_pairs_the_fields_view_by_view():
    fields = {"aerial1": {"psnr": 21.0, "view_psnr": [21.0] * 10}, "aerial2": {"psnr": 20.0},
              "aerial1_noprior": {"psnr": 19.0, "view_psnr": [19.0] * 9 + [22.0]}}
    prior = [c for c in claims({"runs": {}, "table_i": {}, "table_ii": {}, "fields": fields})
             if c["claim"].startswith("The road prior")][0]
    assert prior["verdict"] == "holds (9 of 10 runs)" and prior["ours"] == "aerial1 21.0 dB, aerial1_noprior 19.0 dB"
