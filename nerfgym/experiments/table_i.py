"""``nerfgym table RUN``'s Table I: the localization stage records of a run (``RUN/stages/localizationK_seedS.json``;
a ``nerfgym reproduce --only localization`` folder writes no report), every scenario's rows aggregated over the
seeds that have it as the report does, where Ours' error comes from, the paper's claims on Table I with their
verdicts over the paired runs, and the seconds of each part of a stage (mean over the stages). Prints markdown,
writes nothing."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from nerfgym.experiments.localization import SELF_ROW
from nerfgym.experiments.markdown import decomposition_lines, table_i_lines
from nerfgym.experiments.stages import seeded_records
from nerfgym.experiments.tables import CLAIMS, aggregate, paired_verdict


def localization_records(out: Path) -> dict[int, dict[int, dict]]:
    """Scenario -> seed -> record of every Table I stage, ``out/stages/localizationK_seedS.json``."""
    return {int(k): seeds for k, seeds in seeded_records(out, "localization").items() if k.isdigit()}


def print_table_i(run: Path) -> bool:
    """Print Table I from ``run``'s localization stages (above); returns whether it had any."""
    records = localization_records(Path(run))
    if not records:
        return False
    table_i = {str(k): aggregate([seeds[s]["result"]["table"] for s in sorted(seeds)])
               for k, seeds in sorted(records.items())}
    print("\n".join(table_i_lines(table_i) + decomposition_lines(table_i)))
    seeds = sorted({s for r in records.values() for s in r})
    paired = {"runs": {s: {"table_i": {str(k): r[s]["result"]["table"] for k, r in records.items() if s in r}}
                       for s in seeds}}
    print(f"seeds {seeds}; the paper's claims on Table I, over the paired runs (scenario and seed):")
    for claim in [c for c in CLAIMS if c.table == "table_i"]:
        print(f"- {claim.text}: {paired_verdict(claim.pairs(paired))}")
    self_runs = [(k, s, r[s]["result"]["table"]) for k, r in records.items() for s in sorted(r)
                 if SELF_ROW in r[s]["result"]["table"]]
    if self_runs:  # issue 42's goals for the self-trained row, run by run
        print(f"{SELF_ROW} | {SELF_ROW}+IMU (estimates used) | Baseline [m], per scenario/seed: " + "; ".join(
            f"{k}/{s} {t[SELF_ROW]['position_rmse_m']:.3f} | {t[SELF_ROW + '+IMU']['position_rmse_m']:.3f} "
            f"({t[SELF_ROW + '+IMU']['estimates_used']}) | {t['Baseline']['position_rmse_m']:.3f}"
            for k, s, t in self_runs))
    parts: dict[str, list[float]] = {}
    for seeds_records in records.values():
        for record in seeds_records.values():
            for part, seconds in record["result"].get("seconds", {}).items():
                parts.setdefault(part, []).append(seconds)
    if parts:
        stages = [r["seconds"] for s in records.values() for r in s.values()]
        print(f"\na stage's seconds, mean over {len(stages)} (one thread each): {np.mean(stages):.0f} in all; "
              + ", ".join(f"{part} {np.mean(t):.0f}" for part, t in parts.items()))
    return True
