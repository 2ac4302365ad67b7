"""The command line: outputs of a short run, one-line errors with exit code 2."""

import json
import subprocess
import sys

import pytest


def _cli(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "uuv_drake.cli", *args], capture_output=True,
                          text=True, cwd=cwd, timeout=600, check=False)


def test_run_hover_writes_the_four_outputs(tmp_path):
    out = tmp_path / "hover"
    result = _cli("run", "hover", "--duration", "2", "--out", str(out), "--quiet")
    assert result.returncode == 0, result.stderr
    for name in ("metrics.json", "recording.html", "diagram.svg"):
        assert (out / name).is_file(), name
    pngs = list((out / "plots").glob("*.png"))
    assert pngs, "no plots written"
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["scenario"] == "hover"
    assert metrics["sim"]["sim_s"] == pytest.approx(2.0)
    assert metrics["sim"]["realtime_factor"] > 0
    assert set(metrics["vehicle"]) >= {"max_position_deviation_mm", "max_attitude_deviation_deg"}
    html = (out / "recording.html").read_text()
    assert "<html" in html.lower() and len(html) > 10_000
    assert (out / "diagram.svg").read_text().lstrip().startswith(("<?xml", "<svg", "<!DOCTYPE"))


@pytest.mark.parametrize("args,needle", [
    (("run", "no_such_scenario"), "unknown scenario 'no_such_scenario'"),
    (("run", "hover", "--set", "current.bogus=1"), "unknown key 'current.bogus'"),
    (("run", "/nonexistent/file.yaml"), "scenario file not found"),
])
def test_bad_input_is_one_line_exit_2(tmp_path, args, needle):
    result = _cli(*args, "--out", str(tmp_path / "o"), cwd=tmp_path)
    assert result.returncode == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1, result.stderr
    assert needle in lines[0]
    assert not (tmp_path / "o").exists(), "nothing may be half-written in --out"


def test_barrel_identification_exports_paths_and_an_identifiable_scene(tmp_path):
    out = tmp_path / "bi"
    result = _cli("run", "barrel_identification", "--out", str(out), "--quiet",
                  "--set", "output.recording=false")
    assert result.returncode == 0, result.stderr
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["identification"]["accepted"] is True
    for name in ("longitudinal", "transverse"):
        lines = (out / "paths" / f"{name}.csv").read_text().splitlines()
        assert lines[0] == "s_m,x,y,z,ax,ay,az,bx,by,bz,force_N,projected"
        assert len(lines) > 20
        az = [float(line.split(",")[6]) for line in lines[1:]]
        assert max(az) < -0.4, "the tool should press down onto the top of the barrel"
    # The exported mesh/scene pair goes through the file API.
    ident = _cli("identify", "--model", str(out / "identification" / "model.obj"),
                 "--scene", str(out / "identification" / "scene.pcd"), "--json")
    assert ident.returncode == 0, ident.stderr
    answer = json.loads(ident.stdout)
    assert list(answer)[:6] == ["pose", "fitness", "inlier_rmse_m", "Q_m", "accepted", "time_ms"]
    assert answer["accepted"] is True


def test_identify_bad_input_is_one_line_exit_2(tmp_path):
    result = _cli("identify", "--model", str(tmp_path / "missing.obj"), "--scene",
                  str(tmp_path / "missing.ply"))
    assert result.returncode == 2
    assert len(result.stderr.strip().splitlines()) == 1


def test_analyze_says_when_the_navigation_filter_is_not_in_its_model():
    plain = _cli("analyze", "hover")
    assert plain.returncode == 0, plain.stderr
    assert "navigation_filter" not in plain.stdout
    filtered = _cli("analyze", "hover", "--set", "navigation_filter.enabled=true",
                    "--set", "navigation_filter.feed_stabiliser=true")
    assert filtered.returncode == 0, filtered.stderr
    assert "navigation_filter" in filtered.stdout.strip().splitlines()[-1]
