"""The output folder never loses a user's file; a run that goes wrong says so (exit 3)."""

import json
import math
import os
import signal
import stat
import subprocess
import sys
import time

import pytest

from uuv_drake import cli
from uuv_drake.errors import OutputFolderError, SimulationError
from uuv_drake.outputs import MARKER, STAGING_PREFIX, check_out_folder, staged_out_folder
from uuv_drake.run import run_scenario
from uuv_drake.scenarios import load_scenario


def _write_run(staging, name="metrics.json"):
    (staging / name).write_text("{}")
    (staging / "plots").mkdir()
    (staging / "plots" / "a.png").write_bytes(b"png")


def test_a_users_folder_is_refused_and_kept(tmp_path):
    (tmp_path / "thesis.tex").write_text("mine")
    with pytest.raises(OutputFolderError, match="not written by uuv-drake"), \
            staged_out_folder(tmp_path):
        raise AssertionError("must not get here")
    assert (tmp_path / "thesis.tex").read_text() == "mine"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["thesis.tex"]


def test_cli_out_dot_keeps_the_working_folder(tmp_path, monkeypatch, capsys):
    (tmp_path / "notes.txt").write_text("mine")
    monkeypatch.chdir(tmp_path)
    assert cli.main(["run", "hover", "--duration", "0.1", "--out", ".", "--quiet"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("uuv-drake: error: --out .")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["notes.txt"]


@pytest.mark.parametrize("where", ["file", "below_file"])
def test_out_on_a_file_is_refused_at_once(tmp_path, where, capsys):
    target = tmp_path / "data.csv"
    target.write_text("1,2")
    out = target if where == "file" else target / "sub"
    start = time.perf_counter()
    assert cli.main(["run", "hover", "--out", str(out), "--quiet"]) == 2
    assert time.perf_counter() - start < 5.0, "refused before simulating 10 s of hover"
    assert capsys.readouterr().err.count("\n") == 1
    assert target.read_text() == "1,2"


@pytest.mark.skipif(os.geteuid() == 0, reason="root may write anywhere")
def test_unwritable_out_is_refused(tmp_path):
    locked = tmp_path / "locked"
    locked.mkdir()
    locked.chmod(stat.S_IRUSR | stat.S_IXUSR)
    try:
        with pytest.raises(OutputFolderError, match="not writable"):
            check_out_folder(locked / "run")
    finally:
        locked.chmod(stat.S_IRWXU)


def test_a_marked_folder_is_replaced_but_not_one_with_a_user_file(tmp_path):
    out = tmp_path / "run"
    with staged_out_folder(out, "first") as staging:
        _write_run(staging)
    marker = json.loads((out / MARKER).read_text())
    assert marker["command"] == "first"
    assert marker["files"] == ["metrics.json", "plots/a.png"]
    with staged_out_folder(out, "second") as staging:
        (staging / "other.json").write_text("{}")
    assert sorted(p.name for p in out.iterdir()) == [MARKER, "other.json"]
    (out / "my_notes.txt").write_text("mine")
    with pytest.raises(OutputFolderError, match="my_notes.txt"), \
            staged_out_folder(out, "third"):
        raise AssertionError("must not get here")
    assert (out / "my_notes.txt").read_text() == "mine"


def test_an_empty_folder_is_used_and_a_failed_run_leaves_it_as_it_was(tmp_path):
    out = tmp_path / "empty"
    out.mkdir()
    with pytest.raises(RuntimeError, match="boom"), staged_out_folder(out) as staging:
        _write_run(staging)
        raise RuntimeError("boom")
    assert list(out.iterdir()) == []
    assert [p.name for p in tmp_path.iterdir()] == ["empty"], "no staging folder left"
    with staged_out_folder(out) as staging:
        _write_run(staging)
    assert (out / "metrics.json").is_file()


def test_output_folders_get_the_users_permissions(tmp_path):
    old = os.umask(0o022)
    try:
        with staged_out_folder(tmp_path / "run") as staging:
            _write_run(staging)
    finally:
        os.umask(old)
    for folder in (tmp_path / "run", tmp_path / "run" / "plots"):
        assert stat.S_IMODE(folder.stat().st_mode) == 0o755


def test_a_killed_run_leaves_no_staging_folder(tmp_path):
    out = tmp_path / "run"
    script = (
        "import sys, time\n"
        "from uuv_drake.outputs import staged_out_folder\n"
        f"with staged_out_folder({str(out)!r}) as staging:\n"
        "    print(staging, flush=True)\n"
        "    time.sleep(60)\n")
    process = subprocess.Popen([sys.executable, "-c", script], stdout=subprocess.PIPE, text=True)
    staging = process.stdout.readline().strip()
    assert os.path.isdir(staging)
    process.send_signal(signal.SIGTERM)
    process.wait(timeout=30)
    assert not os.path.exists(staging)
    assert list(tmp_path.iterdir()) == []

    # SIGKILL cannot be caught: the next run in the same place removes the leftover.
    process = subprocess.Popen([sys.executable, "-c", script], stdout=subprocess.PIPE, text=True)
    staging = process.stdout.readline().strip()
    process.kill()
    process.wait(timeout=30)
    assert os.path.isdir(staging)
    with staged_out_folder(out) as new_staging:
        _write_run(new_staging)
    assert not os.path.exists(staging)
    assert [p.name for p in tmp_path.iterdir()] == ["run"]


def test_a_run_that_goes_non_finite_stops_with_exit_3_and_writes_nothing(tmp_path, monkeypatch,
                                                                          capsys):
    scenario = load_scenario("hover_open_loop", ["duration_s=2"])
    # Past validation (which refuses it): what a bug in a model would do.
    scenario.current.velocity_W_mps = [math.nan, 0.0, 0.0]
    with pytest.raises(SimulationError, match="NaN|non-finite"):
        run_scenario(scenario, tmp_path / "a", progress=False)
    assert not (tmp_path / "a").exists()

    monkeypatch.setattr("uuv_drake.scenarios.load_scenario", lambda *a, **k: scenario)
    assert cli.main(["run", "hover_open_loop", "--out", str(tmp_path / "b"), "--quiet"]) == 3
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("uuv-drake: run failed:") and "t = " in err[0]
    assert not (tmp_path / "b").exists()
    assert not any(p.name.startswith(STAGING_PREFIX) for p in tmp_path.iterdir())


def test_a_nan_in_a_controller_is_named_with_its_time(tmp_path):
    scenario = load_scenario("hover", ["duration_s=2"])
    scenario.navigation.position_noise_m = math.nan
    with pytest.raises(SimulationError, match=r"allocation.*non-finite.*at t = "):
        run_scenario(scenario, tmp_path / "a", progress=False)
    assert not (tmp_path / "a").exists()


def test_version_names_drake():
    result = subprocess.run([sys.executable, "-m", "uuv_drake.cli", "--version"],
                            capture_output=True, text=True, timeout=60, check=False)
    assert result.returncode == 0
    assert result.stdout.startswith("uuv-drake ") and "drake 1." in result.stdout


def test_a_quiet_run_prints_nothing_on_stderr(tmp_path):
    """No 'INFO:drake:Meshcat listening ...' from the recording's Meshcat."""
    result = subprocess.run(
        [sys.executable, "-m", "uuv_drake.cli", "run", "hover", "--duration", "0.2", "--out",
         str(tmp_path / "o"), "--quiet"],
        capture_output=True, text=True, timeout=120, check=False, cwd=tmp_path)
    assert result.returncode == 0, result.stderr
    assert result.stderr == ""


def test_summary_of_a_run_that_ended_before_the_identification():
    from uuv_drake.run import RunResult

    metrics = {"scenario": "x", "sim": {"sim_s": 0.01, "wall_s": 1.0, "realtime_factor": 0.01},
               "identification": {"accepted": False, "position_error_mm": None,
                                  "rotation_error_deg": None, "Q_mm": None, "time_ms": None,
                                  "reason": "not identified yet"}}
    assert "not found (not identified yet)" in RunResult(metrics, "o", {}).summary()
