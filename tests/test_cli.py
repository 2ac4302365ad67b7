"""The command line: outputs of a short run, one-line errors with exit code 2."""

import json
import subprocess
import sys

import pytest


def _cli(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "uuv_drake.cli", *args], capture_output=True,
                          text=True, cwd=cwd, timeout=600)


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
