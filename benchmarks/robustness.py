"""The robustness campaign: barrel_cleaning where the method is pushed, one factor at a time.

    python benchmarks/robustness.py [--seeds 8] [--first-seed 10] [--workers N]
                                    [--scheduler ADDRESS] [--rig] [--duration S]
                                    [--cells nominal current ...] [--out out/robustness]

Each cell changes one thing from the default experiment (``CELLS``): the current (0 to
0.5 m/s, constant and with Gauss–Markov gusts), the navigation delay (0.1 to 0.3 s), the
controllers' model error (x0 / x1 / x2 of barrel_cleaning's ``controller_model``) and one
thruster failing in the middle of the longitudinal path; every cell runs on ``--seeds``
seeds (from ``--first-seed``: 10 on, seeds the defaults were never tuned on) through
``uuv_drake.sweep`` on Dask, so ``--scheduler`` spreads it over machines.

Per cell it prints, and writes to ``OUT/robustness.md`` / ``robustness.csv`` (one row per
run) and ``robustness.png``: the force error (the worst segment's RMS from 2 s, % of the
setpoint), the estimate's error (%), the path deviation (RMS and max, mm), the vehicle's
deviation while pressing (mm), the contact fraction, the peak force (x the path's largest
setpoint), the safety events and how many runs failed. ``--rig`` runs the short contact rig
instead (the arm starts over the barrel; one 10 cm line at 60 / 90 N, 32 s): a cheap
campaign, not the experiment.
"""

import argparse
import sys
from pathlib import Path

import numpy as np

THRUSTER_FAILURE_AT_S = {"full": 45.0, "rig": 24.0}
"""The middle of the longitudinal path (the default run and the rig)."""

CELLS = {
    "nominal": [],
    "current": [("current.velocity_W_mps", [[0.0, 0.0, 0.0], [0.25, 0.0, 0.0],
                                            [0.5, 0.0, 0.0]])],
    "gusts": [("current.velocity_W_mps", [[0.25, 0.0, 0.0], [0.5, 0.0, 0.0]]),
              ("current.gauss_markov_std_mps", [[0.05, 0.05, 0.02]])],
    "navigation_delay": [("navigation.delay_s", [0.1, 0.2, 0.3])],
    "model_error": [("controller_model.scale", [0.0, 1.0, 2.0])],
    "thruster_failure": [("thrusters.failed_thruster", ["thruster_3"])],
}
"""Each cell: the keys it varies (the product of their values) from the default run."""

RIG = [("paths=[{name: longitudinal, kind: barrel_longitudinal, segment_forces_N: [60.0, 90.0], "
        "line_length_m: 0.10}]"), "trajectory.approach_standoff_m=0.02",
       "arm.initial_q_rad=[0.34, -0.689, 0.524, 0.0, 0.165, 2.80]",
       "trajectory.start_stop_ramp_s=1.0", "duration_s=32.0"]


def _paths_values(row, suffix: str) -> list[float]:
    """The finite values of every ``paths.*<suffix>`` column of one run."""
    return [v for k, v in row.items() if k.startswith("paths.") and k.endswith(suffix)
            and isinstance(v, int | float) and np.isfinite(v)]


def _worst(row, suffix: str) -> float:
    values = _paths_values(row, suffix)
    return max(values) if values else float("nan")


def _least(row, suffix: str) -> float:
    values = _paths_values(row, suffix)
    return min(values) if values else float("nan")


def summarise(frame, keys: list[str]):
    """Per-run figures (the worst path and segment of each run)."""
    rows = []
    for _, run in frame.iterrows():
        run = run.to_dict()
        ok = run["status"] == "ok"
        # The sweep flattens a run's events to safety_events.<i>.kind (its safety_events
        # column is NaN when there were any); "" when none.
        events = ";".join(str(run[k]) for k in sorted(run)
                          if k.startswith("safety_events.") and k.endswith(".kind")
                          and isinstance(run[k], str))
        rows.append({
            **{k: run[k] for k in keys}, "seed": run["seed"], "status": run["status"],
            "force_error_pct": _worst(run, ".rms_error_percent_from_2s") if ok else np.nan,
            "estimate_error_pct": _worst(run, ".force_estimate_rms_error_percent")
            if ok else np.nan,
            "path_rms_mm": _worst(run, ".rms_path_deviation_mm") if ok else np.nan,
            "path_max_mm": _worst(run, ".max_path_deviation_mm") if ok else np.nan,
            "vehicle_pressing_mm": _worst(run, ".vehicle_max_position_deviation_mm")
            if ok else np.nan,
            "contact_fraction": _least(run, ".contact_fraction") if ok else np.nan,
            "peak_force_ratio": _worst(run, ".peak_normal_ratio") if ok else np.nan,
            "safety_events": events,
        })
    return rows


def variant_label(run: dict, keys: list[str]) -> str:
    """``scale=2.0, …``: the varied keys' last names and this run's values."""
    return ", ".join(f"{k.split('.')[-1]}={run[k]}" for k in keys) or "default"


def _table(cell: str, rows: list[dict], keys: list[str]) -> list[str]:
    import pandas as pd

    frame = pd.DataFrame(rows)
    lines = []
    groups = (frame.groupby(keys, sort=False, dropna=False) if keys
              else [((), frame)])
    for values, group in groups:
        values = values if isinstance(values, tuple) else (values,)
        label = variant_label(dict(zip(keys, values, strict=True)), keys)
        failed = int((group["status"] != "ok").sum())
        events = int((group["safety_events"].fillna("").astype(str) != "").sum())

        def cell_of(column, fmt="{:.2f}", group=group):
            v = group[column].to_numpy(dtype=float)
            v = v[np.isfinite(v)]
            return "–" if not len(v) else f"{fmt.format(v.mean())} / {fmt.format(v.max())}"

        lines.append(
            f"| {cell} | {label} | {len(group)} | "
            f"{cell_of('force_error_pct')} | {cell_of('estimate_error_pct')} | "
            f"{cell_of('path_rms_mm')} | {cell_of('path_max_mm')} | "
            f"{cell_of('vehicle_pressing_mm')} | {cell_of('contact_fraction', '{:.3f}')} | "
            f"{cell_of('peak_force_ratio')} | {events} | {failed} |")
    return lines


HEADER = ("| cell | variant | runs | force err % (mean / worst) | estimate err % | "
          "path rms mm | path max mm | vehicle pressing mm | contact fraction | "
          "peak force / setpoint | runs with safety events | failed runs |\n"
          "|---|---|---|---|---|---|---|---|---|---|---|---|")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=8)
    parser.add_argument("--first-seed", type=int, default=10,
                        help="seeds first-seed .. first-seed+seeds-1 (defaults tuned on 4)")
    parser.add_argument("--cells", nargs="+", default=list(CELLS), choices=list(CELLS))
    parser.add_argument("--workers", type=int)
    parser.add_argument("--scheduler")
    parser.add_argument("--rig", action="store_true", help="the short contact rig")
    parser.add_argument("--duration", type=float, help="simulated time of every run [s]")
    parser.add_argument("--out", default="out/robustness")
    parser.add_argument("--summarise", nargs="+", metavar="CSV",
                        help="no runs: the table and plot of earlier campaigns' "
                             "robustness.csv files together (cells run in batches)")
    args = parser.parse_args(argv)

    import pandas as pd

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    if args.summarise:
        frame = pd.concat([pd.read_csv(path) for path in args.summarise], ignore_index=True)
        lines = []
        for cell in dict.fromkeys(frame["cell"]):
            rows = frame[frame["cell"] == cell].to_dict("records")
            lines += _table(cell, rows, list(dict(CELLS[cell])))
        seeds = sorted({int(s) for s in frame["seed"]})
        return _write(out, lines, frame, seeds, "the runs of " + ", ".join(args.summarise))

    from uuv_drake import sweep

    seeds = list(range(args.first_seed, args.first_seed + args.seeds))
    base = ["output.recording=false", "output.plots=false", "output.diagram_svg=false"]
    base += RIG if args.rig else []
    failure_at = THRUSTER_FAILURE_AT_S["rig" if args.rig else "full"]
    lines, all_rows = [], []
    for cell in args.cells:
        vary = dict(CELLS[cell])
        overrides = list(base)
        if cell == "thruster_failure":
            overrides.append(f"thrusters.failure_time_s={failure_at}")
        print(f"cell {cell}: {vary or 'default'} x {len(seeds)} seeds", flush=True)
        frame = sweep("barrel_cleaning", vary, seeds=seeds, overrides=overrides,
                      duration_s=args.duration, workers=args.workers,
                      scheduler=args.scheduler, out=out / cell, progress=True)
        keys = list(vary)
        rows = summarise(frame, keys)
        lines += _table(cell, rows, keys)
        all_rows += [{"cell": cell, "variant": variant_label(r, keys),
                      **{k: str(v) for k, v in r.items()}} for r in rows]
    kind = "the contact rig" if args.rig else "barrel_cleaning"
    return _write(out, lines, pd.DataFrame(all_rows), seeds, kind)


def _write(out: Path, lines: list[str], frame, seeds: list[int], kind: str) -> int:
    text = "\n".join([HEADER, *lines])
    print(text)
    (out / "robustness.md").write_text(
        f"Robustness campaign on {kind}, seeds {seeds[0]}-{seeds[-1]}:\n\n{text}\n")
    frame.to_csv(out / "robustness.csv", index=False)
    _plot(frame, out / "robustness.png")
    print(f"written: {out}/robustness.md, robustness.csv, robustness.png")
    return 0


def _plot(frame, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    columns = [("force_error_pct", "force error [% RMS]"),
               ("estimate_error_pct", "estimate error [%]"),
               ("path_max_mm", "path deviation, max [mm]"),
               ("peak_force_ratio", "peak force / setpoint")]
    names = (frame["cell"].astype(str) + ": " + frame["variant"].astype(str)
             if "variant" in frame else frame["cell"].astype(str))
    groups = list(dict.fromkeys(names))
    colours = {cell: f"C{i}" for i, cell in enumerate(dict.fromkeys(frame["cell"]))}
    fig, axes = plt.subplots(1, len(columns), figsize=(4.4 * len(columns), 4.6))
    for ax, (column, label) in zip(axes, columns, strict=True):
        for i, name in enumerate(groups):
            chosen = names == name
            values = pd_numeric(frame.loc[chosen, column])
            ax.scatter(np.full(len(values), i) + np.linspace(-0.2, 0.2, len(values)), values,
                       s=10, color=colours[frame.loc[chosen, "cell"].iloc[0]])
        ax.set_xticks(range(len(groups)), groups, rotation=60, ha="right", fontsize=7)
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def pd_numeric(series) -> np.ndarray:
    values = np.array([float(v) if v not in ("", "nan", "None") else np.nan for v in series])
    return values[np.isfinite(values)]


if __name__ == "__main__":
    sys.exit(main())
