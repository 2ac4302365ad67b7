"""uuv-drake sweep / uuv_drake.sweep: variants checked before any run, runs on Dask, the same
numbers on 1 or 2 workers, a failed run kept as a row, the outputs of the CLI."""

import json

import pandas as pd
import pytest

from uuv_drake import sweeps
from uuv_drake.cli import main
from uuv_drake.errors import OutputFolderError, ScenarioError, ScenarioWarning

CURRENTS = [[0.1, 0.0, 0.0], [0.3, 0.0, 0.0], [1.0e6, 0.0, 0.0]]
"""Hover currents; the last passes validation (a warning) and drives the run non-finite
within a tenth of a second: a run that fails for a legitimate value."""
KEY = "current.velocity_W_mps"


@pytest.fixture(scope="module")
def scheduler():
    """An existing Dask scheduler with two worker processes, as another machine's would be."""
    from distributed import LocalCluster

    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                      dashboard_address=":0") as cluster:
        yield cluster.scheduler_address


def _reproducible(frame: pd.DataFrame) -> pd.DataFrame:
    timing = sweeps._matching(frame.columns, sweeps.TIMING_METRICS)
    return frame.drop(columns=timing)


def test_flatten_metrics_names_nested_keys_and_list_items():
    metrics = {"scenario": "x", "vehicle": {"max_position_deviation_mm": 1.5},
               "paths": [{"name": "a", "segments": [{"rms_error_N": 0.2}]},
                         {"name": "b", "segments": []}],
               "overrides": ["a=1", "b=2"]}
    flat = sweeps.flatten_metrics(metrics)
    assert flat == {"scenario": "x", "vehicle.max_position_deviation_mm": 1.5,
                    "paths.0.name": "a", "paths.0.segments.0.rms_error_N": 0.2,
                    "paths.1.name": "b", "paths.1.segments": "[]",
                    "overrides": "[a=1, b=2]"}


@pytest.mark.parametrize("value", [0.1, 7, True, "a: b", [0.1, 0, 1e6], {"k": [1, 2]},
                                   float("inf"), "yes"])
def test_yaml_text_reads_back_as_the_value(value):
    import yaml

    text = sweeps.yaml_text(value)
    assert "\n" not in text
    assert yaml.safe_load(text) == value


def test_vary_must_be_a_yaml_list():
    assert sweeps.parse_vary("a.b=[1, 2]") == ("a.b", [1, 2])
    for bad in ["a.b=1", "a.b=[]", "a.b", "=[1]", "a.b=[1,"]:
        with pytest.raises(ScenarioError, match="--vary"):
            sweeps.parse_vary(bad)


def test_seeds_are_a_count_or_a_list():
    assert sweeps._seed_list(None, 5) == [5]
    assert sweeps._seed_list(3, 5) == [0, 1, 2]
    assert sweeps._seed_list([4, 9], 5) == [4, 9]
    for bad in [0, [], [1, 1], [1.5], True, "3"]:
        with pytest.raises(ScenarioError, match="--seeds"):
            sweeps._seed_list(bad, 5)


def test_every_invalid_variant_is_reported_before_any_run(monkeypatch, tmp_path):
    def no_runs(*args, **kwargs):
        raise AssertionError("a run started before the variants were checked")

    monkeypatch.setattr(sweeps, "execute", no_runs)
    with pytest.raises(ScenarioError) as caught:
        sweeps.sweep("hover", {"navigation.update_rate_hz": [10.0, 0.0, -1.0],
                               "stabiliser.feedforward": [True, False]},
                     seeds=2, duration_s=1.0, out=tmp_path / "out")
    message = str(caught.value)
    assert "4 of 6 variants are invalid" in message
    assert "navigation.update_rate_hz=0.0" in message
    assert "navigation.update_rate_hz=-1.0" in message
    assert "navigation.update_rate_hz=10.0" not in message
    assert not (tmp_path / "out").exists()
    (tmp_path / "file").write_text("not a folder")
    with pytest.raises(OutputFolderError):
        sweeps.sweep("hover", {KEY: CURRENTS[:1]}, duration_s=1.0, out=tmp_path / "file")
    with pytest.raises(ScenarioError, match="unknown key"):
        sweeps.sweep("hover", {"current.no_such_key": [1, 2]}, duration_s=1.0)
    with pytest.raises(ScenarioError, match="both give"):
        sweeps.sweep("hover", {KEY: CURRENTS[:1]}, overrides=[f"{KEY}=[0, 0, 0]"])
    with pytest.raises(ScenarioError, match="--seeds"):
        sweeps.sweep("hover", {"seed": [1, 2]})


def test_cli_on_one_worker_and_api_on_two_give_the_same_table_and_keep_a_failed_run(
        scheduler, tmp_path, capsys):
    """End to end: the CLI on its own local cluster of 1 worker, the API on an existing
    scheduler's 2 workers; 3 currents (the last fails) x 2 seeds."""
    out = tmp_path / "sweep"
    argv = ["sweep", "hover", "--vary", f"{KEY}={CURRENTS}", "--seeds", "2", "--duration", "1",
            "--workers", "1", "--set", "navigation.delay_s=0.2", "--out", str(out),
            "--plot", "vehicle.*_deg", "--quiet"]
    assert main(argv) == 3  # a run failed; the sweep went on and wrote its outputs
    printed = capsys.readouterr()
    assert "6 runs (4 ok, 2 failed, 0 error) in" in printed.out
    assert "on 1 workers of a local cluster" in printed.out
    assert printed.err.count("uuv-drake: warning: current.velocity_W_mps.0 = 1000000") == 1
    with pytest.warns(ScenarioWarning, match="unusually large"):
        two = sweeps.sweep("hover", {KEY: CURRENTS}, seeds=2, overrides=["navigation.delay_s=0.2"],
                           duration_s=1.0, scheduler=scheduler, progress=False)
    assert two.attrs["workers"] == 2
    two.to_csv(tmp_path / "two.csv", index=False)
    one = pd.read_csv(out / "sweep.csv")
    pd.testing.assert_frame_equal(_reproducible(one),
                                  _reproducible(pd.read_csv(tmp_path / "two.csv")))

    assert list(one.columns[:5]) == ["run", KEY, "seed", "status", "error"]
    assert list(one["run"]) == list(range(6))
    assert list(one[KEY])[::2] == ["[0.1, 0.0, 0.0]", "[0.3, 0.0, 0.0]", "[1000000.0, 0.0, 0.0]"]
    assert list(one["seed"]) == [0, 1] * 3
    assert list(one["status"]) == ["ok"] * 4 + ["failed"] * 2
    assert one["error"][4].startswith("the simulation failed at t = ")
    assert one["error"][4] in (out / "runs" / "4" / "error.txt").read_text()
    assert not (out / "runs" / "4" / "metrics.json").exists()
    deviation = one["vehicle.max_position_deviation_mm"]
    assert deviation.isna().tolist() == [False] * 4 + [True] * 2
    # The overrides reached the runs: a stronger current, more thrust to hold station
    # against its drag (the runs start on station, so not a larger deviation); seeds differ.
    thrust = one["thrusters.mean_abs_thrust_N"]
    assert thrust[2:4].min() > thrust[0:2].max()
    assert deviation[0] != deviation[1]
    assert one["sim.sim_s"][:4].tolist() == [1.0] * 4

    document = json.loads((out / "sweep.json").read_text())
    assert document["vary"] == {KEY: CURRENTS}
    assert document["seeds"] == [0, 1]
    assert document["overrides"] == ["navigation.delay_s=0.2", "duration_s=1.0"]
    for run in range(4):
        metrics = json.loads((out / "runs" / str(run) / "metrics.json").read_text())
        assert document["runs"][run]["metrics"] == metrics
        assert one["vehicle.max_attitude_deviation_deg"][run] == pytest.approx(
            metrics["vehicle"]["max_attitude_deviation_deg"], rel=1e-12)
    assert (out / "sweep.png").stat().st_size > 0
    assert (out / ".uuv-drake").is_file()

    bad = [*argv[:3], f"{KEY}=[[0.1,0,0],[0.1,0]]", *argv[4:]]
    assert main(bad) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "1 of 2 variants are invalid" in err


def test_a_worker_run_returns_its_files_only_when_asked():
    from pydrake.common.yaml import yaml_dump_typed

    from uuv_drake.scenarios import load_scenario

    # The plots cost seconds: the diagram's picture stands for the run's other files.
    scenario = load_scenario("hover", ["duration_s=0.2", "output.recording=false",
                                       "output.plots=false"])
    text = yaml_dump_typed(scenario)
    with_files = sweeps.run_one(text, run_outputs=True)
    assert with_files["status"] == "ok", with_files["error"]
    assert sorted(with_files["files"]) == ["diagram.svg", "metrics.json"]
    assert with_files["files"]["diagram.svg"].lstrip().startswith(b"<")
    assert ".uuv-drake" not in with_files["files"]
    assert json.loads(with_files["files"]["metrics.json"]) == with_files["metrics"]
    bare = sweeps.run_one(text)
    assert bare["files"] == {}
    assert _reproducible(pd.DataFrame([sweeps.flatten_metrics(bare["metrics"])])).equals(
        _reproducible(pd.DataFrame([sweeps.flatten_metrics(with_files["metrics"])])))
