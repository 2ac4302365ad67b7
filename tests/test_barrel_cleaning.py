"""A short barrel_cleaning run (one 60 N segment) end to end, against ground truth.

Scan → identify → plan → approach → press → clean 6 cm → release; the force
statistics come from the plant's true contact force. The full experiment is
`uuv-drake run` (a benchmark); this is the CI-sized version of it.
"""

import json

import pytest

from uuv_drake.run import run_scenario
from uuv_drake.scenarios import load_scenario

SHORT = [
    ("paths=[{name: longitudinal, kind: barrel_longitudinal, segment_forces_N: [60.0],"
     " line_length_m: 0.06}]"),
    "trajectory.approach_standoff_m=0.02",
    # Start with the arm over the barrel (the scenario stows it out of the camera's
    # view, which costs a 20 s transit): the 6 cm line at the path's start is in view.
    "arm.initial_q_rad=[0.34, -0.689, 0.524, 0.0, 0.165, 2.80]",
    "trajectory.start_stop_ramp_s=1.0",
    "duration_s=30.0",
    "output.recording=false",
]


@pytest.fixture(scope="module")
def short_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("barrel_cleaning") / "out"
    scenario = load_scenario("barrel_cleaning", SHORT)
    result = run_scenario(scenario, out, progress=False)
    return result, out


def test_identification_is_accepted_and_accurate(short_run):
    result, _ = short_run
    ident = result.metrics["identification"]
    assert ident["accepted"] is True
    assert ident["position_error_mm"] < 5.0  # seed: 1 % of the 1 m range
    assert ident["rotation_error_deg"] < 1.0


def test_one_segment_is_pressed_and_cleaned(short_run):
    """The issue's CI bound: the force statistics within 5 % (true contact force).
    The ≤ 1 % target of the full run is measured by `uuv-drake run barrel_cleaning`
    (metrics.json), see the README."""
    result, _ = short_run
    (path,) = result.metrics["paths"]
    assert path["completed"], "the tool did not finish the path"
    (segment,) = path["segments"]
    assert segment["setpoint_N"] == pytest.approx(60.0)
    assert abs(segment["mean_normal_N"] - 60.0) <= 0.05 * 60.0
    assert segment["rms_error_N"] <= 0.05 * 60.0
    assert path["contact_fraction"] >= 0.95
    # The sensorless estimate against the true contact force (press-in transient included).
    assert path["force_estimate_rms_error_percent"] < 25.0
    # The vehicle while the segment was pressed: within the whole run's figures.
    whole = result.metrics["vehicle"]
    assert 0.0 < segment["vehicle_max_position_deviation_mm"] \
        <= whole["whole_run_max_position_deviation_mm"]
    assert 0.0 < segment["vehicle_max_attitude_deviation_deg"] \
        <= whole["whole_run_max_attitude_deviation_deg"]


def test_the_controllers_believe_drawn_errors_and_nothing_aborted(short_run):
    """barrel_cleaning's controllers are built from a model with errors (drawn from the
    seed, recorded); the short run met no safety event, and its peak force stayed near
    the setpoint."""
    result, _ = short_run
    block = result.metrics["controller_model"]
    joint_friction = block["errors"]["joint_coulomb_friction"]
    assert len(joint_friction) == 6
    assert all(abs(e) <= 0.2 for e in joint_friction.values())
    assert any(abs(e) > 0.01 for e in joint_friction.values())
    assert block["current_assumed_W_mps"] == [0.0, 0.0, 0.0]
    assert result.metrics["safety_events"] == []
    (path,) = result.metrics["paths"]
    assert 1.0 <= path["peak_normal_ratio"] < 1.5


def test_outputs_are_written(short_run):
    _, out = short_run
    metrics = json.loads((out / "metrics.json").read_text())  # strict JSON (no NaN)
    assert set(metrics) >= {"scenario", "sim", "identification", "paths", "vehicle"}
    assert (out / "paths" / "longitudinal.csv").read_text().splitlines()[0] == (
        "s_m,x,y,z,ax,ay,az,bx,by,bz,force_N,projected")
    for name in ("forces_longitudinal.png", "path_deviation.png", "vehicle_displacement.png",
                 "thruster_commands.png"):
        assert (out / "plots" / name).is_file(), name
