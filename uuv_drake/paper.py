"""The paper's reported results beside a run's (``paper_comparison.md``).

Konoplin et al. (IPMT FEB RAS) report, for the identification, a position error of at
most 5 mm at 1 m from the stereo camera, "up to 1 % of the distance" (Fig. 2b, the
starfish; Fig. 3, the barrel), and for the cleaning, a tool deviation from the desired
paths under 3 mm, with the normal force (red) at its set value along the whole path once
the transients are over and a tangential friction force (blue) against the motion (Fig. 5b,
the straight path at 60/90/60 N; Fig. 5d, the semicircle at 60/90 N; 2 cm/s). Those are
the paper's only figures; everything else in the table is ours, with the paper's words
where it says something without a number.

Every number of this run comes from its ``metrics.json``: :func:`comparison_rows` reads
nothing else. ``run.py`` writes ``paper_comparison.md`` with every run that identifies;
``python -m uuv_drake.paper RUN_DIR`` writes it again from the folder's metrics, and with
``--docs`` also refreshes ``docs/paper_comparison.md`` and the README's section "The paper
side by side" (between their ``paper-comparison`` markers) and copies the run's figures
into ``docs/`` (docs/paper_comparison.md).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import re
import sys
from pathlib import Path

PAPER_IDENTIFICATION_ERROR_MM = 5.0
"""The paper's identification position error: at most 5 mm …"""
PAPER_IDENTIFICATION_RANGE_M = 1.0
"""… at 1 m from the stereo camera."""
PAPER_IDENTIFICATION_ERROR_PERCENT_OF_RANGE = 1.0
"""The paper's conclusion: "up to 1 % of the distance from the camera to the object"."""
PAPER_TOOL_DEVIATION_MM = 3.0
"""The paper's tool deviation from the desired paths: under 3 mm (both paths)."""
PAPER_PATH_SHAPE = {"longitudinal": "straight, along the barrel's axis",
                    "transverse": "a semicircle across the barrel"}
"""The paper's paths (its Fig. 5a and 5c)."""
PAPER_FIGURE_OF_PATH = {"longitudinal": "Fig. 5a–b", "transverse": "Fig. 5c–d"}
"""The paper's figures of each path: the arm on it (a, c) and its force components (b, d)."""

FIGURES = (
    (("Fig. 2b: the scene's cloud, the identified object and the circular check path "
     "projected on it"), "identification.png"),
    ("Fig. 3: the object's point cloud (a) and the tool paths superimposed on it (b)",
     "paths_on_scan.png"),
)
"""(the paper's figure, our plot in ``plots/``), besides one force plot per path."""

STARFISH_CAPTION = ("Fig. 2b with the paper's own object: the starfish among rocks and a box "
                    "on the seabed")
BEGIN_MARKER = "<!-- paper-comparison:begin (python -m uuv_drake.paper RUN_DIR --docs) -->"
END_MARKER = "<!-- paper-comparison:end -->"
README_SECTION = "The paper side by side"
DOCS_FIGURE_PREFIX = "paper_"
"""Our figures are copied into docs/ as ``paper_<plot name>.png``."""
DOCS_FIGURE_COLORS = 256
"""The copies in docs/ are palette PNGs of this many colours (a third of the size)."""


@dataclasses.dataclass
class Row:
    """One line of the table: what, the paper's result, this run's, and where the paper
    shows it; against the paper's number, where it gives one."""

    what: str
    paper: str
    ours: str
    figure: str = ""
    verdict: str = ""
    """Where the paper gives a number: "within" or "over" it."""


def _number(value, digits: int = 2, unit: str = "") -> str:
    """``value`` with ``digits`` decimals and its unit, or "—" when null."""
    if value is None:
        return "—"
    return f"{value:.{digits}f}{' ' + unit if unit else ''}"


def identification_rows(identification: dict) -> list[Row]:
    """The identification's rows, from metrics.json's ``identification`` block."""
    paper_error = (f"≤ {PAPER_IDENTIFICATION_ERROR_MM:g} mm at {PAPER_IDENTIFICATION_RANGE_M:g} m "
                   f"(≤ {PAPER_IDENTIFICATION_ERROR_PERCENT_OF_RANGE:g} % of range)")
    error_mm = identification.get("position_error_mm")
    range_m = identification.get("range_m")
    verdict = ""
    if error_mm is None:
        ours = f"not identified ({identification.get('reason', '')})"
    else:
        percent = 0.1 * error_mm / range_m if range_m else None
        ours = (f"{error_mm:.2f} mm at {range_m:.2f} m ({_number(percent, 2)} % of range)"
                if range_m else f"{error_mm:.2f} mm")
        within = (error_mm <= PAPER_IDENTIFICATION_ERROR_MM and percent is not None
                  and percent <= PAPER_IDENTIFICATION_ERROR_PERCENT_OF_RANGE)
        verdict = _verdict(within)
    accepted = identification.get("accepted")
    return [
        Row("object position error (identification)", paper_error, ours, "Fig. 2b, Fig. 3",
            verdict),
        Row("object orientation error", "not reported",
            _number(identification.get("rotation_error_deg"), 3, "deg")),
        Row("verification criterion Q (eq. 2)",
            "the check path's intersections with the scan and the model; a threshold "
            "found by experiment", f"{_number(identification.get('Q_mm'), 2, 'mm')}, "
            f"{'accepted' if accepted else 'not accepted'}", "Fig. 1b, Fig. 2b"),
        Row("identification time", "not reported",
            _number(identification.get("time_ms"), 0, "ms")),
    ]


def path_rows(path: dict) -> list[Row]:
    """One path's rows, from an element of metrics.json's ``paths``."""
    name = path["name"]
    figure = PAPER_FIGURE_OF_PATH.get(name, "Fig. 5")
    force_figure = figure.replace("a–b", "b").replace("c–d", "d")
    if not path.get("segments") or path.get("rms_path_deviation_mm") is None:
        return [Row(f"{name} path", "cleaned", "not reached in this run", figure)]
    rows = []
    if path.get("length_m") is not None:
        rows.append(Row(f"{name}: the path", PAPER_PATH_SHAPE.get(name, "—"),
                        f"{path['length_m']:.3f} m long"
                        f"{'' if path.get('completed', True) else ', not completed'}", figure))
    rows.append(Row(f"{name}: tool deviation from the path, max / RMS",
                    f"< {PAPER_TOOL_DEVIATION_MM:g} mm",
                    f"{_number(path['max_path_deviation_mm'])} / "
                    f"{_number(path['rms_path_deviation_mm'])} mm", figure,
                    _verdict(path["max_path_deviation_mm"] < PAPER_TOOL_DEVIATION_MM)))
    for k, segment in enumerate(path["segments"], start=1):
        setpoint = segment["setpoint_N"]
        label = f"{name}, segment {k} ({setpoint:g} N)"
        from_2s = segment.get("rms_error_percent_from_2s")
        ours = (f"mean {_number(segment.get('mean_normal_N'), 1)} N; RMS error "
                f"{_number(segment.get('rms_error_N'))} N"
                f"{f' ({from_2s:.2f} % from 2 s)' if from_2s is not None else ''}, max "
                f"{_number(segment.get('max_abs_error_N'))} N; in the 2 % band after "
                f"{_number(segment.get('settle_s'))} s")
        rows.append(Row(f"{label}: normal force (red)",
                        "the set force along the whole path after the transients", ours,
                        force_figure))
        tangential = segment.get("mean_tangential_N")
        normal = segment.get("mean_normal_N")
        ratio = tangential / normal if tangential is not None and normal else None
        rows.append(Row(f"{label}: tangential (friction) force (blue)",
                        "friction, against the motion",
                        f"mean {_number(tangential, 1)} N (ratio to normal {_number(ratio)})",
                        force_figure))
    estimate = path.get("force_estimate_rms_error_percent")
    rows.append(Row(f"{name}: sensorless force estimate vs true, RMS",
                    "no force sensor (torques only); no figure",
                    f"{_number(path.get('force_estimate_rms_error_N'))} N"
                    f"{f' ({estimate:.2f} %)' if estimate is not None else ''}"))
    rows.append(Row(f"{name}: contact kept (fraction of the path)", "continuous contact",
                    _number(path.get("contact_fraction"), 3)))
    return rows


def vehicle_rows(metrics: dict) -> list[Row]:
    """The vehicle's rows: the whole run and while pressing (ramps included)."""
    rows = []
    vehicle = metrics.get("vehicle")
    if vehicle:
        rows.append(Row("vehicle deviation from station, whole run (max)",
                        "stabilised hover; not reported",
                        f"{_number(vehicle.get('max_position_deviation_mm'))} mm, "
                        f"{_number(vehicle.get('max_attitude_deviation_deg'), 3)} deg"))
    pressing = metrics.get("vehicle_while_pressing")
    if pressing and pressing.get("max_position_deviation_mm") is not None:
        rows.append(Row("vehicle deviation while the tool is in contact (max)",
                        "not reported",
                        f"{_number(pressing['max_position_deviation_mm'])} mm, "
                        f"{_number(pressing.get('max_attitude_deviation_deg'), 3)} deg"))
    for path in metrics.get("paths", []):
        for k, segment in enumerate(path.get("segments", []), start=1):
            if segment.get("vehicle_max_position_deviation_mm") is None:
                continue
            rows.append(Row(f"vehicle while pressing: {path['name']}, segment {k} "
                            f"({segment['setpoint_N']:g} N), max", "not reported",
                            f"{_number(segment['vehicle_max_position_deviation_mm'])} mm, "
                            f"{_number(segment.get('vehicle_max_attitude_deviation_deg'), 3)}"
                            " deg"))
    events = metrics.get("safety_events")
    if events is not None:
        ours = ("none" if not events else "; ".join(
            f"{e.get('kind')} at {e.get('time_s', 0):.1f} s ({e.get('action')})" for e in events))
        rows.append(Row("safety events (aborts)", "—", ours))
    return rows


def comparison_rows(metrics: dict) -> list[Row]:
    """Every row of the table, from a run's metrics.json (as a dict)."""
    rows = []
    if "identification" in metrics:
        rows += identification_rows(metrics["identification"])
    for path in metrics.get("paths", []):
        rows += path_rows(path)
    return rows + vehicle_rows(metrics)


def _verdict(within: bool) -> str:
    return "within" if within else "**over**"


def _cell(text: str) -> str:
    return str(text).replace("|", "\\|").replace("\n", " ")


def provenance_line(metrics: dict) -> str:
    """Which run the table is of: scenario, seed, simulated time, commit, command."""
    run = metrics.get("run", {})
    sim = metrics.get("sim", {})
    parts = [f"scenario `{metrics.get('scenario', '?')}`",
             f"seed {run.get('seed', '?')}",
             f"{_number(sim.get('sim_s'), 1)} s simulated",
             f"commit `{run.get('commit') or 'unknown'}`"]
    if run.get("command"):
        parts.append(f"command `{run['command']}`")
    return ", ".join(parts)


def figure_names(metrics: dict) -> list[tuple[str, str]]:
    """(the paper's figure, our plot's file name) for this run: Fig. 2b, Fig. 3 and one
    force plot per path that was reached."""
    figures = list(FIGURES)
    for path in metrics.get("paths", []):
        if path.get("segments"):
            figure = PAPER_FIGURE_OF_PATH.get(path["name"], "Fig. 5")
            figure = figure.replace("a–b", "b").replace("c–d", "d")
            figures.append(((f"{figure}: force components along the {path['name']} path "
                            "(normal red, tangential blue)"), f"forces_{path['name']}.png"))
    return figures


TABLE_HEADER = ("| | the paper (Konoplin et al.) | this run | against the paper's number "
                "| the paper's figure |\n|---|---|---|---|---|")


def _table(rows: list[Row]) -> list[str]:
    return [TABLE_HEADER] + [f"| {_cell(row.what)} | {_cell(row.paper)} | {_cell(row.ours)} | "
                             f"{row.verdict} | {_cell(row.figure)} |" for row in rows]


def comparison_markdown(metrics: dict, figure_prefix: str = "plots/",
                        heading: str = "## The paper's results beside this run's",
                        starfish: dict | None = None) -> str:
    """The table and the figures as Markdown; the figures linked as
    ``figure_prefix + name`` (a run's folder: ``plots/``). ``starfish``: the metrics of a
    ``starfish_identification`` run (the paper's Fig. 2 object), its identification rows
    and plot (``figure_prefix + "starfish_identification.png"``) added."""
    lines = [heading, "", f"Run: {provenance_line(metrics)}.", "",
             *_table(comparison_rows(metrics)), "", "Ours against the paper's figures:", ""]
    for caption, name in figure_names(metrics):
        lines += [f"**{caption}**", "", f"![{caption}]({figure_prefix}{name})", ""]
    if starfish is not None and "identification" in starfish:
        caption = STARFISH_CAPTION
        lines += [f"**{caption}**", "", f"Run: {provenance_line(starfish)}.", "",
                  *_table(identification_rows(starfish["identification"])), "",
                  f"![{caption}]({figure_prefix}starfish_identification.png)", ""]
    return "\n".join(lines).rstrip() + "\n"


def write_comparison(metrics: dict, path: Path) -> Path:
    """Write a run's ``paper_comparison.md`` (its figures in ``plots/`` beside it); a
    finished run's folder lists it in its marker (``outputs.record_file``)."""
    from uuv_drake.outputs import record_file

    text = ("# The paper side by side\n\n"
            "Generated from this folder's metrics.json by `uuv_drake.paper` "
            "(`python -m uuv_drake.paper <this folder>` writes it again).\n\n"
            + comparison_markdown(metrics))
    Path(path).write_text(text)
    record_file(Path(path).parent, Path(path).name)
    return Path(path)


def replace_between_markers(text: str, block: str) -> str:
    """``text`` with what lies between BEGIN_MARKER and END_MARKER replaced by ``block``;
    ValueError when the markers are not there."""
    pattern = re.compile(re.escape(BEGIN_MARKER) + r".*?" + re.escape(END_MARKER), re.DOTALL)
    if not pattern.search(text):
        raise ValueError("the paper-comparison markers are missing")
    return pattern.sub(lambda _: f"{BEGIN_MARKER}\n{block}{END_MARKER}", text, count=1)


def copy_figures(run_dir: Path, metrics: dict, docs: Path, prefix: str = DOCS_FIGURE_PREFIX,
                 names: tuple[str, ...] | None = None) -> list[Path]:
    """Copy the run's plots (``names``, default those of :func:`figure_names`) into
    ``docs`` as palette PNGs named ``prefix + name``; returns the copies (a plot the run
    lacks is skipped)."""
    from PIL import Image

    copies = []
    for name in names or [name for _, name in figure_names(metrics)]:
        source = run_dir / "plots" / name
        if not source.is_file():
            continue
        target = docs / f"{prefix}{name}"
        with Image.open(source) as image:
            image.convert("RGB").quantize(DOCS_FIGURE_COLORS).save(target, optimize=True)
        copies.append(target)
    return copies


def refresh_docs(run_dir: Path, repo: Path, starfish_dir: Path | None = None) -> list[Path]:
    """From the run in ``run_dir``: its paper_comparison.md again, its figures into
    ``repo/docs``, and the table and figures between the markers of
    ``repo/docs/paper_comparison.md`` and ``repo/README.md``; from ``starfish_dir`` (a
    ``starfish_identification`` run, the paper's own Fig. 2 object), its identification
    rows in the tables and its plot as ``docs/paper_starfish_identification.png``. Returns
    the files written."""
    metrics = json.loads((run_dir / "metrics.json").read_text())
    written = [write_comparison(metrics, run_dir / "paper_comparison.md")]
    docs = repo / "docs"
    written += copy_figures(run_dir, metrics, docs)
    starfish = None
    if starfish_dir is not None:
        starfish = json.loads((starfish_dir / "metrics.json").read_text())
        written += copy_figures(starfish_dir, {}, docs, prefix=f"{DOCS_FIGURE_PREFIX}starfish_",
                                names=("identification.png",))
    for target, prefix, heading in (
            (docs / "paper_comparison.md", DOCS_FIGURE_PREFIX, "## The table"),
            (repo / "README.md", f"docs/{DOCS_FIGURE_PREFIX}",
             "### The paper's results beside the default run's")):
        target.write_text(replace_between_markers(
            target.read_text(), comparison_markdown(metrics, prefix, heading, starfish)))
        written.append(target)
    return written


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m uuv_drake.paper",
        description="Write a run's paper_comparison.md from its metrics.json; with --docs, "
                    "also refresh docs/paper_comparison.md, the README's section and the "
                    "figures in docs/.")
    parser.add_argument("run_dir", type=Path, help="a run's output folder (uuv-drake run --out)")
    parser.add_argument("--docs", action="store_true",
                        help="refresh the repository's docs and README from this run")
    parser.add_argument("--starfish", type=Path, metavar="RUN_DIR",
                        help="with --docs: a starfish_identification run whose identification "
                             "plot (the paper's Fig. 2 object) is copied into docs/ too")
    parser.add_argument("--repo", type=Path, default=Path(__file__).resolve().parent.parent,
                        help="the repository whose docs --docs refreshes (default: this one)")
    args = parser.parse_args(argv)
    if not (args.run_dir / "metrics.json").is_file():
        print(f"error: no metrics.json in {args.run_dir}", file=sys.stderr)
        return 2
    if args.docs:
        written = refresh_docs(args.run_dir, args.repo, args.starfish)
    else:
        metrics = json.loads((args.run_dir / "metrics.json").read_text())
        written = [write_comparison(metrics, args.run_dir / "paper_comparison.md")]
    for path in written:
        print(path)
    return 0


if __name__ == "__main__":
    sys.exit(main())
