"""benchmarks/robustness.py's summary of sweep rows (no simulation)."""

import sys
from pathlib import Path

import numpy as np
import pandas as pd

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
import robustness


def _sweep_frame() -> pd.DataFrame:
    common = {"status": "ok", "thrusters.failed_thruster": "thruster_3",
              "paths.longitudinal.contact_fraction": 1.0,
              "paths.longitudinal.peak_normal_ratio": 1.02}
    return pd.DataFrame([
        {**common, "seed": 10, "safety_events": np.nan,
         "safety_events.0.kind": "thruster_failure", "safety_events.0.time_s": 24.9,
         "paths.longitudinal.segments.0.rms_error_percent_from_2s": 0.8,
         "paths.longitudinal.segments.1.rms_error_percent_from_2s": 1.4},
        {**common, "seed": 11, "safety_events": "[]", "safety_events.0.kind": np.nan,
         "safety_events.0.time_s": np.nan,
         "paths.longitudinal.segments.0.rms_error_percent_from_2s": 0.6,
         "paths.longitudinal.segments.1.rms_error_percent_from_2s": 0.5},
    ])


def test_events_counted_from_the_flattened_kinds():
    keys = ["thrusters.failed_thruster"]
    rows = robustness.summarise(_sweep_frame(), keys)
    assert [r["safety_events"] for r in rows] == ["thruster_failure", ""]
    assert [r["force_error_pct"] for r in rows] == [1.4, 0.6]  # the worst segment
    (line,) = robustness._table("thruster_failure", rows, keys)
    cells = [c.strip() for c in line.strip("|").split("|")]
    assert cells[1] == "failed_thruster=thruster_3"
    assert cells[3] == "1.00 / 1.40"
    assert cells[-2:] == ["1", "0"]  # one run with events, none failed


def test_summarise_option_rebuilds_the_table_from_csv(tmp_path):
    keys = ["thrusters.failed_thruster"]
    rows = robustness.summarise(_sweep_frame(), keys)
    csv = tmp_path / "a.csv"
    pd.DataFrame([{"cell": "thruster_failure", "variant": robustness.variant_label(r, keys),
                   **r} for r in rows]).to_csv(csv, index=False)
    assert robustness.main(["--summarise", str(csv), "--out", str(tmp_path / "out")]) == 0
    text = (tmp_path / "out" / "robustness.md").read_text()
    assert "| thruster_failure | failed_thruster=thruster_3 | 2 | 1.00 / 1.40 |" in text
    assert (tmp_path / "out" / "robustness.png").stat().st_size > 0
