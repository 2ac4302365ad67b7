"""The paper's results beside a run's: the table from metrics, the Fig. 2 and 3 plots."""

import json
import types

import numpy as np
import pytest
from pydrake.math import RigidTransform, RollPitchYaw

from uuv_drake import paper, plots
from uuv_drake.geometry import TriangleSurface
from uuv_drake.outputs import MARKER


def _metrics(**changes) -> dict:
    metrics = {
        "scenario": "barrel_cleaning",
        "sim": {"sim_s": 150.0, "wall_s": 600.0, "realtime_factor": 0.25},
        "run": {"seed": 7, "command": "uuv-drake run barrel_cleaning", "commit": "abc123def456"},
        "identification": {"accepted": True, "position_error_mm": 2.345, "rotation_error_deg": 0.0456,
                           "range_m": 0.8, "Q_mm": 1.678, "time_ms": 432.0, "found": True,
                           "reason": "verified"},
        "paths": [
            {"name": "longitudinal",
             "segments": [
                 {"setpoint_N": 60.0, "mean_normal_N": 60.12, "rms_error_N": 0.4321,
                  "max_abs_error_N": 1.987, "settle_s": 0.11, "rms_error_percent_from_2s": 0.5432,
                  "mean_tangential_N": 18.3, "vehicle_max_position_deviation_mm": 3.21,
                  "vehicle_max_attitude_deviation_deg": 0.2345},
                 {"setpoint_N": 90.0, "mean_normal_N": 89.9, "rms_error_N": 0.55,
                  "max_abs_error_N": 2.2, "settle_s": 0.2, "mean_tangential_N": 27.0}],
             "max_path_deviation_mm": 1.876, "rms_path_deviation_mm": 0.765,
             "contact_fraction": 1.0, "force_estimate_rms_error_N": 1.02,
             "force_estimate_rms_error_percent": 1.43, "length_m": 0.3456, "completed": True},
            {"name": "transverse", "segments": [], "max_path_deviation_mm": None,
             "rms_path_deviation_mm": None, "contact_fraction": 0.0,
             "force_estimate_rms_error_N": None},
        ],
        "vehicle": {"max_position_deviation_mm": 6.54, "max_attitude_deviation_deg": 0.812},
        "vehicle_while_pressing": {"max_position_deviation_mm": 4.32,
                                   "max_attitude_deviation_deg": 0.345, "samples": 10},
        "safety_events": [],
    }
    metrics.update(changes)
    return metrics


def _row(rows, start: str) -> paper.Row:
    (row,) = [r for r in rows if r.what.startswith(start)]
    return row


def test_the_run_s_numbers_flow_into_the_table():
    rows = paper.comparison_rows(_metrics())
    identification = _row(rows, "object position error")
    assert "2.35 mm at 0.80 m" in identification.ours
    assert "0.29 % of range" in identification.ours  # 2.345 mm / 800 mm
    assert "5 mm at 1 m" in identification.paper and "1 %" in identification.paper
    assert identification.verdict == "within"
    assert "1.68 mm, accepted" in _row(rows, "verification").ours
    deviation = _row(rows, "longitudinal: tool deviation")
    assert deviation.ours == "1.88 / 0.77 mm"
    assert deviation.paper == "< 3 mm" and deviation.figure == "Fig. 5a–b"
    assert deviation.verdict == "within"
    assert _row(rows, "longitudinal: the path").ours == "0.346 m long"
    force = _row(rows, "longitudinal, segment 1 (60 N): normal force")
    assert "mean 60.1 N" in force.ours and "0.43 N (0.54 % from 2 s)" in force.ours
    assert force.figure == "Fig. 5b"
    assert "from 2 s" not in _row(rows, "longitudinal, segment 2 (90 N): normal force").ours
    assert "ratio to normal 0.30" in _row(rows, "longitudinal, segment 2 (90 N): tangential").ours
    assert "(1.43 %)" in _row(rows, "longitudinal: sensorless").ours
    assert "3.21 mm, 0.234 deg" in _row(rows, "vehicle while pressing: longitudinal, segment 1").ours
    assert _row(rows, "vehicle deviation from station").ours == "6.54 mm, 0.812 deg"
    assert _row(rows, "safety events").ours == "none"


def test_a_path_not_reached_and_a_failed_identification_are_said_so():
    over = _metrics()
    over["paths"][0]["max_path_deviation_mm"] = 3.27
    over["identification"].update(position_error_mm=6.0, range_m=1.2)  # 0.5 % but over 5 mm
    rows = paper.comparison_rows(over)
    assert _row(rows, "longitudinal: tool deviation").verdict == "**over**"
    assert _row(rows, "object position error").verdict == "**over**"
    rows = paper.comparison_rows(_metrics(identification={
        "accepted": False, "position_error_mm": None, "rotation_error_deg": None,
        "range_m": 0.8, "Q_mm": None, "time_ms": None, "found": False,
        "reason": "no object segment"}))
    assert _row(rows, "transverse path").ours == "not reached in this run"
    assert not [r for r in rows if r.what.startswith("transverse:")]
    assert _row(rows, "object position error").ours == "not identified (no object segment)"
    assert _row(rows, "verification").ours == "—, not accepted"
    text = paper.comparison_markdown(_metrics(paths=[]))
    assert "forces_" not in text and "identification.png" in text


def test_the_markdown_names_the_run_and_links_the_figures(tmp_path):
    (tmp_path / MARKER).write_text(json.dumps({"command": "x", "files": ["metrics.json"]}))
    path = paper.write_comparison(_metrics(), tmp_path / "paper_comparison.md")
    text = path.read_text()
    assert "seed 7" in text and "commit `abc123def456`" in text and "150.0 s simulated" in text
    assert "](plots/identification.png)" in text and "](plots/paths_on_scan.png)" in text
    assert "](plots/forces_longitudinal.png)" in text
    assert "forces_transverse" not in text  # not reached: no force plot
    table = [line for line in text.splitlines() if line.startswith("| ")]
    assert len(table) == 1 + len(paper.comparison_rows(_metrics()))
    # A later run may still replace the folder: the marker lists the file.
    assert "paper_comparison.md" in json.loads((tmp_path / MARKER).read_text())["files"]


def test_refresh_docs_replaces_only_between_the_markers(tmp_path):
    run = tmp_path / "run"
    (run / "plots").mkdir(parents=True)
    (run / "metrics.json").write_text(json.dumps(_metrics()))
    plots.plot_paths_on_scan(np.random.default_rng(1).random((50, 3)), {}, run / "plots"
                             / "paths_on_scan.png")
    repo = tmp_path / "repo"
    (repo / "docs").mkdir(parents=True)
    stale = f"{paper.BEGIN_MARKER}\nold table\n{paper.END_MARKER}"
    (repo / "README.md").write_text(f"# top\n\n{stale}\n\n## after\n")
    (repo / "docs" / "paper_comparison.md").write_text(f"intro\n{stale}\nouttro\n")
    starfish = tmp_path / "starfish"
    (starfish / "plots").mkdir(parents=True)
    plots.plot_paths_on_scan(np.zeros((3, 3)), {}, starfish / "plots" / "identification.png")
    starfish_metrics = _metrics(scenario="starfish_identification", paths=[])
    starfish_metrics["identification"]["position_error_mm"] = 3.54
    (starfish / "metrics.json").write_text(json.dumps(starfish_metrics))
    assert paper.main([str(run), "--docs", "--repo", str(repo), "--starfish", str(starfish)]) == 0
    assert (repo / "docs" / "paper_starfish_identification.png").is_file()
    readme = (repo / "README.md").read_text()
    assert "scenario `starfish_identification`" in readme and "3.54 mm at 0.80 m" in readme
    assert "](docs/paper_starfish_identification.png)" in readme
    assert readme.startswith("# top\n") and readme.endswith("## after\n")
    assert "old table" not in readme and "1.88 / 0.77 mm" in readme
    assert "](docs/paper_paths_on_scan.png)" in readme
    docs = (repo / "docs" / "paper_comparison.md").read_text()
    assert "](paper_paths_on_scan.png)" in docs and docs.endswith("outtro\n")
    assert (repo / "docs" / "paper_paths_on_scan.png").stat().st_size > 0
    assert not (repo / "docs" / "paper_identification.png").exists()  # the run had none
    with pytest.raises(ValueError, match="markers"):
        paper.replace_between_markers("no markers here", "x")


def _synthetic_identification():
    """A cylinder 'barrel' lying along x under a camera looking down, its scan the top
    half, the check path two rings on it."""
    angle, x = np.meshgrid(np.linspace(0, 2 * np.pi, 24, endpoint=False), np.linspace(-0.4, 0.4, 9))
    vertices_O = np.column_stack([x.ravel(), 0.3 * np.cos(angle).ravel(), 0.3 * np.sin(angle).ravel()])
    triangles = []
    for i in range(8):
        for j in range(24):
            a, b = 24 * i + j, 24 * i + (j + 1) % 24
            triangles += [(a, b, a + 24), (b, b + 24, a + 24)]
    top = vertices_O[vertices_O[:, 2] > 0]
    X_WO = RigidTransform([0.8, 0.0, -1.2])
    X_WC = RigidTransform(RollPitchYaw(np.pi, 0, np.pi / 2), [0.8, 0.0, -0.4])
    ring = np.linspace(0, 2 * np.pi, 16)
    check_W = np.vstack([np.column_stack([0.8 + r * np.cos(ring), r * np.sin(ring),
                                          np.full_like(ring, -0.9 - r)]) for r in (0.05, 0.1)])
    X_CW = X_WC.inverse()
    check_C = (X_CW.rotation().matrix() @ check_W.T).T + X_CW.translation()
    seabed_W = np.column_stack([np.linspace(0.2, 1.4, 40), np.zeros(40), np.full(40, -1.5)])
    cloud_W = np.vstack([top + X_WO.translation(), seabed_W])
    cloud_C = (X_CW.rotation().matrix() @ cloud_W.T).T + X_CW.translation()
    grid_C = np.vstack([cloud_C, np.full((4, 3), np.nan)]).reshape(-1, 1, 3)
    held = types.SimpleNamespace(
        X_WC=X_WC, X_WO=X_WO,
        result=types.SimpleNamespace(found=True, accepted=True, Q_m=0.0012, threshold_m=0.003,
                                     C=check_C, C_prime=check_C + [0, 0, 0.001]),
        scanned_surface_W=TriangleSurface(top + X_WO.translation(), np.zeros((0, 3)), "W"))
    return held, grid_C, vertices_O, np.array(triangles)


def test_the_identification_view_is_in_world_and_the_plots_are_written(tmp_path):
    held, grid_C, vertices_O, triangles = _synthetic_identification()
    view = plots.identification_view(held, grid_C, vertices_O, triangles)
    assert view.scene_W.shape == (len(grid_C) - 4, 3)  # the NaN points left out
    np.testing.assert_allclose(view.model_vertices_W, vertices_O + [0.8, 0.0, -1.2], atol=1e-12)
    assert np.all(view.check_on_scan_W[:, 2] < -0.9 + 1e-9)  # back in W: on the barrel's top
    assert view.Q_mm == pytest.approx(1.2) and view.accepted
    paths = {"longitudinal": np.column_stack([np.linspace(0.6, 1.0, 20), np.zeros(20),
                                              np.full(20, -0.9)])}
    plots.plot_identification(view, tmp_path / "identification.png")
    plots.plot_paths_on_scan(view.object_scan_W, paths, tmp_path / "paths_on_scan.png")
    for name in ("identification.png", "paths_on_scan.png"):
        assert (tmp_path / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_nothing_identified_gives_no_view():
    held, grid_C, vertices_O, triangles = _synthetic_identification()
    held.result.found = False
    assert plots.identification_view(held, grid_C, vertices_O, triangles) is None
    held.result = None
    assert plots.identification_view(held, grid_C, vertices_O, triangles) is None
