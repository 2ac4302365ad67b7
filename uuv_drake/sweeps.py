"""``uuv-drake sweep`` and ``uuv_drake.sweep``: the variants of a scenario as runs on Dask.

A sweep is the Cartesian product of the ``--vary`` lists (the last key varies fastest),
each variant once per seed: seeds ``0 .. N-1`` with ``--seeds N`` (or the seeds of a
YAML list, ``--seeds [4,5,6]``), the scenario's own seed without. Every run's scenario
is built first, on this machine, through the package's own override machinery
(:func:`uuv_drake.scenarios.with_overrides`): all invalid variants are one
``ScenarioError`` listing each, before anything runs. The runs then go to Dask: a
``distributed.LocalCluster`` of ``workers`` processes, one thread each (a run is CPU
bound Python and Drake), or the workers of an existing scheduler (``tcp://host:8786``)
on other machines, where uuv_drake must be installed too.

A worker gets the run's scenario as YAML text and calls :func:`uuv_drake.run.run_scenario`
into a temporary folder on its own machine, with no progress bar, no Meshcat and, unless
``run_outputs``, no plots, recording or diagram; it returns the metrics (and, with
``run_outputs``, the files) to this process, which writes them. A run that goes wrong
(``UuvDrakeError``: a non-finite state, a failed solver, a failed preflight check) is a
row with status ``failed`` and its message; an unexpected exception, status ``error``
with its traceback in ``runs/<i>/error.txt``; the sweep goes on. Runs are seeded from
their scenario alone, so the numbers do not depend on the number of workers.

Outputs in ``out`` (written as ``uuv-drake run`` writes, through a staging folder,
:mod:`uuv_drake.outputs`): ``sweep.csv`` (a row per run: ``run``, each varied key, ``seed``,
``status``, ``error``, then the metrics flattened, :func:`flatten_metrics`), ``sweep.json``
(the sweep's setup and every run with its nested metrics), ``runs/<i>/metrics.json``
and ``sweep.png`` (:func:`plot_sweep`). docs/sweeps.md has the details.
"""

from __future__ import annotations

import argparse
import contextlib
import fnmatch
import itertools
import json
import os
import shlex
import sys
import tempfile
import time
import traceback
import typing
import uuid
import warnings
from pathlib import Path

from uuv_drake.errors import ScenarioError, ScenarioWarning, UuvDrakeError

if typing.TYPE_CHECKING:
    import pandas as pd

    from uuv_drake.scenarios import Scenario

OK, FAILED, ERROR = "ok", "failed", "error"
"""A run's status: done; went wrong (a UuvDrakeError, e.g. non-finite); a bug."""

_EXIT_RUN_FAILED, _EXIT_INTERNAL_ERROR = 3, 4
"""uuv_drake.cli's exit codes: some run failed / some run hit a bug (outputs written)."""

TIMING_METRICS = ("sim.wall_s", "sim.realtime_factor", "identification.time_ms",
                  "*.sim.wall_s", "*.sim.realtime_factor")
"""Metrics that measure the machine rather than the run: they differ between identical
runs (and between 1 and N workers); every other metric is reproducible."""

DEFAULT_PLOT_METRICS = (
    ("paths.", ("paths.*.rms_path_deviation_mm", "paths.*.force_estimate_rms_error_percent",
                "vehicle_while_pressing.max_position_deviation_mm")),
    ("identification.", ("identification.position_error_mm",
                         "identification.rotation_error_deg")),
    ("vehicle.", ("vehicle.max_position_deviation_mm", "vehicle.max_attitude_deviation_deg")),
)
"""The plot's metrics when none are asked for: those of the first block the runs have
(arm work, else identification, else station keeping)."""

_FIXED_COLUMNS = ("run", "seed", "status", "error")
_RUN_OUTPUT_OFF = {"plots": False, "recording": False, "diagram_svg": False}


class _Parser(argparse.ArgumentParser):
    """argparse whose errors are one-line UuvDrakeErrors (exit 2, as uuv_drake.cli's)."""

    def error(self, message: str):
        raise UuvDrakeError(f"{self.prog}: {message} (see {self.prog} --help)")


def yaml_text(value: typing.Any) -> str:
    """``value`` as one line of YAML that reads back as ``value`` (an override's text)."""
    import yaml

    text = yaml.safe_dump(value, default_flow_style=True, width=10**9).strip()
    return text.removesuffix("\n...").strip()


def parse_vary(assignment: str) -> tuple[str, list]:
    """``KEY=YAML_LIST`` -> (key, values); ScenarioError unless a non-empty list."""
    import yaml

    key, sep, text = assignment.partition("=")
    key = key.strip()
    if not sep or not key:
        raise ScenarioError(f"--vary expects KEY=YAML_LIST, got '{assignment}'")
    try:
        values = yaml.safe_load(text)
    except yaml.YAMLError as e:
        first = str(e).strip().splitlines()[0]
        raise ScenarioError(f"--vary {key}: '{text}' is not valid YAML: {first}")
    if not isinstance(values, list) or not values:
        raise ScenarioError(f"--vary {key}: expects a non-empty YAML list of values, "
                            f"e.g. {key}=[0.1, 0.2], got '{text}'")
    return key, values


def _seed_list(seeds: int | typing.Sequence[int] | None, default: int) -> list[int]:
    """Seeds 0..N-1 for an int N, the listed seeds for a list, [default] for None."""
    if seeds is None:
        return [default]
    if isinstance(seeds, bool) or not isinstance(seeds, int | list | tuple):
        raise ScenarioError(f"--seeds expects a count N or a list of seeds, got {seeds!r}")
    if isinstance(seeds, int):
        if seeds < 1:
            raise ScenarioError(f"--seeds {seeds}: must be >= 1 (runs seeded 0 .. N-1)")
        return list(range(seeds))
    if not seeds or not all(isinstance(s, int) and not isinstance(s, bool) for s in seeds):
        raise ScenarioError(f"--seeds {list(seeds)}: must be a non-empty list of integers")
    if len(set(seeds)) != len(seeds):
        raise ScenarioError(f"--seeds {list(seeds)}: a seed is listed twice")
    return list(seeds)


class PlannedRun(typing.NamedTuple):
    """One run of a sweep: its index, varied values, seed and checked scenario (YAML)."""

    index: int
    values: dict
    seed: int
    scenario_yaml: str


def plan_runs(base: Scenario, vary: dict[str, list], seeds: list[int],
              run_outputs: bool = False) -> list[PlannedRun]:
    """Every run's scenario, built and checked before any runs.

    Raises ScenarioError listing every invalid variant (one message each) when any is.
    ScenarioWarnings the overrides cause are given once each."""
    from pydrake.common.yaml import yaml_dump_typed

    from uuv_drake.scenarios import with_overrides

    keys = list(vary)
    runs, invalid, cautions = [], {}, []
    combos = list(itertools.product(*(vary[k] for k in keys)))
    for combo in combos:
        values = dict(zip(keys, combo, strict=True))
        assignments = [f"{k}={yaml_text(v)}" for k, v in values.items()]
        for seed in seeds:
            try:
                with warnings.catch_warnings(record=True) as caught:
                    warnings.simplefilter("always", ScenarioWarning)
                    scenario = with_overrides(base, [*assignments, f"seed={seed}"])
            except ScenarioError as e:
                label = " ".join(assignments) or "the scenario"
                invalid.setdefault((label, " ".join(str(e).split())), []).append(seed)
                continue
            for w in caught:
                if not issubclass(w.category, ScenarioWarning):
                    warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)
                elif str(w.message) not in cautions:
                    cautions.append(str(w.message))
            if not run_outputs:
                for name, value in _RUN_OUTPUT_OFF.items():
                    setattr(scenario.output, name, value)
            runs.append(PlannedRun(len(runs), values, seed, yaml_dump_typed(scenario)))
    if invalid:
        bad_variants = len({label for label, _ in invalid})
        lines = [f"{label}{'' if len(s) == len(seeds) else f' (seeds {s})'}: {message}"
                 for (label, message), s in invalid.items()]
        raise ScenarioError(f"{bad_variants} of {len(combos)} variants are invalid, nothing "
                            "was run: " + "; ".join(lines))
    for message in cautions:
        warnings.warn(message, ScenarioWarning, stacklevel=3)
    return runs


def run_one(scenario_yaml: str, run_outputs: bool = False) -> dict:
    """One run, as a worker does it: ``{"status", "error", "metrics", "files", "traceback"}``.

    Imports the simulation only here, so that a worker starts light; writes nothing but a
    temporary folder of its own, which it removes."""
    from uuv_drake.outputs import MARKER
    from uuv_drake.run import run_scenario
    from uuv_drake.scenarios import scenario_from_yaml

    result = {"status": OK, "error": "", "metrics": {}, "files": {}, "traceback": ""}
    with warnings.catch_warnings():
        # The client gave these once, when it checked the variants.
        warnings.simplefilter("ignore", ScenarioWarning)
        try:
            scenario = scenario_from_yaml(scenario_yaml, "sweep run")
            with tempfile.TemporaryDirectory(prefix="uuv_drake_sweep_") as tmp:
                out = Path(tmp) / "run"
                run_scenario(scenario, out, progress=False, command="uuv-drake sweep")
                result["metrics"] = json.loads((out / "metrics.json").read_text())
                if run_outputs:
                    result["files"] = {p.relative_to(out).as_posix(): p.read_bytes()
                                       for p in sorted(out.rglob("*"))
                                       if p.is_file() and p.name != MARKER}
        except UuvDrakeError as e:
            result.update(status=FAILED, error=" ".join(str(e).split()))
        except Exception as e:  # noqa: BLE001 (a bug in one run: record it, the sweep goes on)
            result.update(status=ERROR, error=f"{type(e).__name__}: {' '.join(str(e).split())}",
                          traceback=traceback.format_exc())
    return result


@contextlib.contextmanager
def _dask_client(workers: int | None, scheduler: str | None, n_runs: int):
    """A distributed.Client of a new LocalCluster (processes, one thread each) or of the
    scheduler at ``scheduler``; closed (the local cluster's workers ended) on leaving."""
    from distributed import Client, LocalCluster

    if scheduler:
        try:
            client = Client(scheduler, timeout="20s")
        except (OSError, TimeoutError, ValueError) as e:
            raise UuvDrakeError(f"cannot reach the Dask scheduler at {scheduler}: "
                                f"{' '.join(str(e).split())}")
        with client:
            yield client
        return
    n_workers = workers or min(os.cpu_count() or 1, n_runs)
    with LocalCluster(n_workers=n_workers, threads_per_worker=1, processes=True,
                      dashboard_address=":0") as cluster, Client(cluster) as client:
        yield client


def execute(runs: list[PlannedRun], *, workers: int | None = None, scheduler: str | None = None,
            progress: bool = True, run_outputs: bool = False) -> tuple[list[dict], int]:
    """The results of ``runs`` (as :func:`run_one` returns them), in the runs' order, and
    the number of workers that the cluster had at the start."""
    from distributed import as_completed
    from tqdm import tqdm

    from uuv_drake.outputs import _terminate_as_interrupt

    results: list[dict | None] = [None] * len(runs)
    token = uuid.uuid4().hex[:8]
    # SIGTERM as Ctrl-C: leaving the block ends the local cluster's worker processes.
    with _terminate_as_interrupt(), _dask_client(workers, scheduler, len(runs)) as client:
        n_workers = len(client.scheduler_info().get("workers", {}))
        futures = {client.submit(run_one, run.scenario_yaml, run_outputs, pure=False,
                                 key=f"uuv-drake-run-{token}-{run.index}"): run.index
                   for run in runs}
        failed = 0
        with tqdm(total=len(runs), unit="run", disable=not progress) as bar:
            for future in as_completed(futures):
                index = futures[future]
                try:
                    results[index] = future.result()
                except Exception as e:  # noqa: BLE001 (a worker lost, e.g. killed for memory)
                    results[index] = {"status": ERROR, "metrics": {}, "files": {},
                                      "error": f"the run's worker failed: {type(e).__name__}: "
                                               f"{' '.join(str(e).split())}", "traceback": ""}
                failed += results[index]["status"] != OK
                future.release()
                bar.set_postfix(failed=failed, refresh=False)
                bar.update(1)
    return typing.cast(list[dict], results), n_workers


def flatten_metrics(metrics: dict, prefix: str = "") -> dict:
    """Nested metrics as dotted columns: ``vehicle.max_position_deviation_mm``; a list of
    mappings by index, ``paths.0.segments.1.rms_error_N``; any other list as YAML text."""
    flat: dict = {}
    for key, value in metrics.items():
        name = f"{prefix}{key}"
        if isinstance(value, dict):
            flat.update(flatten_metrics(value, f"{name}."))
        elif isinstance(value, list) and value and all(isinstance(v, dict) for v in value):
            for i, item in enumerate(value):
                flat.update(flatten_metrics(item, f"{name}.{i}."))
        elif isinstance(value, list | tuple):
            flat[name] = yaml_text(list(value))
        else:
            flat[name] = value
    return flat


def _cell(value: typing.Any) -> typing.Any:
    """A varied value as a table cell: a scalar as it is, a list or mapping as YAML text."""
    return yaml_text(value) if isinstance(value, list | dict) else value


def _rows(runs: list[PlannedRun], results: list[dict]) -> list[dict]:
    rows = []
    for run, result in zip(runs, results, strict=True):
        row = {"run": run.index, **{k: _cell(v) for k, v in run.values.items()},
               "seed": run.seed, "status": result["status"], "error": result["error"]}
        rows.append({**row, **flatten_metrics(result["metrics"])})
    return rows


def _matching(columns: typing.Iterable[str], patterns: typing.Iterable[str]) -> list[str]:
    columns = list(columns)
    return [c for p in patterns for c in fnmatch.filter(columns, p)]


def default_plot_metrics(columns: typing.Iterable[str]) -> list[str]:
    """The columns :data:`DEFAULT_PLOT_METRICS` picks for runs with these columns."""
    columns = list(columns)
    for block, patterns in DEFAULT_PLOT_METRICS:
        if any(c.startswith(block) for c in columns):
            return _matching(columns, patterns)
    return []


def plot_sweep(frame: pd.DataFrame, vary_keys: typing.Sequence[str],
               metrics: typing.Sequence[str], path: Path) -> None:
    """One panel per metric against the first varied key: a line of the seeds' mean per
    value of the other varied keys, each seed a dot (only the dots, against the seed, when
    nothing is varied)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np
    import pandas as pd

    x_key = vary_keys[0] if vary_keys else "seed"
    others = list(vary_keys[1:])
    done = frame[frame["status"] == OK]
    x_values = list(dict.fromkeys(frame[x_key]))
    numeric = bool(vary_keys) and pd.api.types.is_numeric_dtype(frame[x_key]) and not \
        pd.api.types.is_bool_dtype(frame[x_key])
    position = {v: (v if numeric else i) for i, v in enumerate(x_values)}
    fig, axes = plt.subplots(len(metrics), 1, figsize=(7, 2.6 * len(metrics)), squeeze=False,
                             sharex=True)
    groups = list(done.groupby(others, sort=False)) if others else [((), done)]
    for ax, metric in zip(axes[:, 0], metrics, strict=True):
        for n, (group_key, group) in enumerate(groups):
            group_key = group_key if isinstance(group_key, tuple) else (group_key,)
            label = ", ".join(f"{k}={v}" for k, v in zip(others, group_key, strict=True))
            color = f"C{n % 10}"
            x = np.array([position[v] for v in group[x_key]], dtype=float)
            y = pd.to_numeric(group[metric], errors="coerce").to_numpy(dtype=float)
            ax.scatter(x, y, s=12, alpha=0.5, color=color,
                       label=None if vary_keys else "each seed")
            means = [(position[v], np.nanmean(y[x == position[v]]))
                     for v in x_values if np.any(x == position[v])]
            if means and vary_keys:
                mx, my = zip(*means, strict=True)
                ax.plot(mx, my, "o-", color=color, label=label or "mean of the seeds")
        ax.set_ylabel(metric, fontsize=8)
        ax.grid(alpha=0.3)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=7)
    n_bad = int((frame["status"] != OK).sum())
    axes[0, 0].set_title(f"{len(frame)} runs" + (f", {n_bad} not ok (not shown)" if n_bad
                                                  else ""), fontsize=9)
    if not numeric:
        axes[-1, 0].set_xticks(range(len(x_values)), [str(v) for v in x_values], fontsize=8)
    axes[-1, 0].set_xlabel(x_key)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _write_outputs(staging: Path, setup: dict, runs: list[PlannedRun], results: list[dict],
                   frame: pd.DataFrame, plot: typing.Sequence[str] | None) -> None:
    frame.to_csv(staging / "sweep.csv", index=False)
    documented = [{"run": run.index, "values": run.values, "seed": run.seed,
                   "status": result["status"], "error": result["error"],
                   "metrics": result["metrics"]} for run, result in zip(runs, results,
                                                                        strict=True)]
    (staging / "sweep.json").write_text(json.dumps({**setup, "runs": documented}, indent=1)
                                        + "\n")
    for run, result in zip(runs, results, strict=True):
        folder = staging / "runs" / str(run.index)
        folder.mkdir(parents=True)
        for name, data in result["files"].items():
            (folder / name).parent.mkdir(parents=True, exist_ok=True)
            (folder / name).write_bytes(data)
        if result["status"] == OK:
            (folder / "metrics.json").write_text(json.dumps(result["metrics"], indent=2) + "\n")
        else:
            (folder / "error.txt").write_text(f"{result['status']}: {result['error']}\n"
                                              f"{result['traceback']}")
    metric_columns = [c for c in frame.columns if c not in _FIXED_COLUMNS
                      and c not in setup["vary"]]
    wanted = list(plot) if plot else default_plot_metrics(metric_columns)
    chosen = []
    for pattern in wanted:
        found = _matching(metric_columns, [pattern])
        if not found and plot:
            print(f"uuv-drake sweep: warning: --plot {pattern}: no such metric in the runs "
                  "(the metric columns of sweep.csv)", file=sys.stderr)
        chosen += [c for c in found if c not in chosen]
    if chosen:
        plot_sweep(frame, list(setup["vary"]), chosen, staging / "sweep.png")


def sweep(scenario: str | Scenario, vary: dict[str, list] | None = None, *,
          seeds: int | typing.Sequence[int] | None = None, overrides: typing.Sequence[str] = (),
          duration_s: float | None = None, workers: int | None = None,
          scheduler: str | None = None, out: str | Path | None = None,
          plot: typing.Sequence[str] | None = None, run_outputs: bool = False,
          progress: bool = True, command: str = "") -> pd.DataFrame:
    """Run the product of ``vary``'s lists (× ``seeds``) of ``scenario`` on Dask.

    Args:
      scenario: a scenario's name, a YAML path, or a loaded Scenario.
      vary: ``{dotted key: [values]}``, keys as ``--set`` names them.
      seeds: N (seeds 0..N-1) or a list of seeds; None: the scenario's seed.
      overrides: ``--set``-style ``key=value`` applied to every run.
      duration_s: simulated time of each run (overrides ``duration_s``).
      workers: processes of the local cluster (default: the CPUs, at most one per run).
      scheduler: address of an existing Dask scheduler instead (``tcp://host:8786``).
      out: folder of sweep.csv, sweep.json, runs/ and sweep.png; None writes nothing.
      plot: metrics (shell-style patterns of sweep.csv's columns) for sweep.png.
      run_outputs: each run also writes its plots etc. as the scenario says, in runs/<i>/.

    Returns a DataFrame, a row per run (columns as sweep.csv's; ``attrs``: ``wall_s`` of
    the runs, the cluster's ``workers``). Raises ScenarioError
    (all invalid variants at once) or OutputFolderError before anything runs."""
    import pandas as pd

    from uuv_drake.outputs import check_out_folder, staged_out_folder
    from uuv_drake.scenarios import load_scenario, with_overrides

    vary = dict(vary or {})
    if workers is not None and scheduler:
        raise UuvDrakeError("sweep: give workers (a local cluster) or scheduler, not both")
    if workers is not None and workers < 1:
        raise UuvDrakeError(f"sweep: workers = {workers}: must be >= 1")
    if "seed" in vary:
        raise ScenarioError("--vary seed: vary the seeds with --seeds (N or a list)")
    overrides = list(overrides)
    set_keys = {a.partition("=")[0].strip() for a in overrides}
    if clash := sorted(set_keys & set(vary)):
        raise ScenarioError(f"--set and --vary both give {', '.join(clash)}; keep one")
    if duration_s is not None:
        overrides.append(f"duration_s={yaml_text(float(duration_s))}")
    if isinstance(scenario, str):
        base = load_scenario(scenario, overrides)
    else:
        base = with_overrides(scenario, overrides)
    seed_list = _seed_list(seeds, base.seed)
    runs = plan_runs(base, vary, seed_list, run_outputs)
    if out is not None:
        check_out_folder(Path(out))
    start = time.perf_counter()
    results, n_workers = execute(runs, workers=workers, scheduler=scheduler,
                                 progress=progress, run_outputs=run_outputs)
    frame = pd.DataFrame(_rows(runs, results))
    frame.attrs.update(wall_s=time.perf_counter() - start, workers=n_workers)
    if out is not None:
        setup = {"scenario": base.name, "command": command, "vary": vary, "seeds": seed_list,
                 "overrides": overrides, "workers": n_workers, "scheduler": scheduler,
                 "wall_s": frame.attrs["wall_s"]}
        with staged_out_folder(Path(out), command) as staging:
            _write_outputs(staging, setup, runs, results, frame, plot)
    return frame


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="uuv-drake sweep",
                     description="Run the product of the --vary lists (x seeds) of a scenario "
                     "on Dask; write sweep.csv, sweep.json, runs/<i>/metrics.json, sweep.png.")
    parser.add_argument("scenario", help="scenario name in diagrams/ or a path to a YAML file")
    parser.add_argument("--vary", action="append", metavar="KEY=YAML_LIST", default=[],
                        help="a scenario field and its values, e.g. "
                        "--vary 'current.velocity_W_mps=[[0.1,0,0],[0.3,0,0]]'; repeat for "
                        "a product (the last varies fastest)")
    parser.add_argument("--seeds", metavar="N|LIST",
                        help="run each variant with seeds 0..N-1, or those of a YAML list "
                        "'[4,5,6]' (default: the scenario's seed)")
    parser.add_argument("--set", action="append", metavar="KEY=VALUE", default=[],
                        help="override a scenario field in every run")
    parser.add_argument("--duration", type=float, metavar="S",
                        help="simulated time of each run [s]")
    where = parser.add_mutually_exclusive_group()
    where.add_argument("--workers", type=int, metavar="N",
                       help="processes of a local Dask cluster (default: the CPUs)")
    where.add_argument("--scheduler", metavar="ADDRESS",
                       help="an existing Dask scheduler, e.g. tcp://host:8786")
    parser.add_argument("--out", metavar="DIR", help="output folder (default out/<scenario>_sweep/)")
    parser.add_argument("--plot", action="extend", nargs="+", metavar="METRIC",
                        help="metrics to plot against the first varied key (columns of "
                        "sweep.csv; shell patterns such as 'paths.*.rms_path_deviation_mm')")
    parser.add_argument("--run-outputs", action="store_true",
                        help="each run also writes its plots, recording and diagram as the "
                        "scenario's output section says (default: metrics.json only)")
    parser.add_argument("--quiet", action="store_true", help="no progress bar")
    return parser


def _parse_seeds(text: str | None) -> int | list | None:
    import yaml

    if text is None:
        return None
    try:
        seeds = yaml.safe_load(text)
    except yaml.YAMLError:
        seeds = text
    return seeds if isinstance(seeds, int | list) else text


def sweep_main(argv: list[str]) -> int:
    """Body of ``uuv-drake sweep``: 0 when every run is ok, 3 when some failed, 4 when some
    hit a bug (the outputs are written in each case); bad input raises UuvDrakeError."""
    args = build_parser().parse_args(argv)
    vary = {}
    for assignment in args.vary:
        key, values = parse_vary(assignment)
        if key in vary:
            raise ScenarioError(f"--vary {key} is given twice")
        vary[key] = values
    name = Path(args.scenario).stem
    out = Path(args.out) if args.out else Path("out") / f"{name}_sweep"
    frame = sweep(args.scenario, vary, seeds=_parse_seeds(args.seeds), overrides=args.set,
                  duration_s=args.duration, workers=args.workers, scheduler=args.scheduler,
                  out=out, plot=args.plot, run_outputs=args.run_outputs,
                  progress=not args.quiet, command=shlex.join(["uuv-drake", "sweep", *argv]))
    counts = frame["status"].value_counts()
    where = (f"{frame.attrs['workers']} workers of "
             + (f"scheduler {args.scheduler}" if args.scheduler else "a local cluster"))
    print(f"sweep of {name}: {len(frame)} runs ({counts.get(OK, 0)} ok, "
          f"{counts.get(FAILED, 0)} failed, {counts.get(ERROR, 0)} error) in "
          f"{frame.attrs['wall_s']:.1f} s on {where}; outputs in {out}/")
    for row in frame[frame["status"] != OK].head(5).itertuples():
        print(f"  run {row.run} ({row.status}): {row.error}")
    if counts.get(ERROR, 0):
        return _EXIT_INTERNAL_ERROR
    return _EXIT_RUN_FAILED if counts.get(FAILED, 0) else 0
