"""Command line: ``uuv-drake run | identify | sweep | analyze | list``.

Every user error (bad scenario, bad value, bad file, unreachable path, an ``--out``
that may not be written, ...) is a ``UuvDrakeError``: one line on stderr,
``uuv-drake: error: ...``, exit code 2, before anything is simulated. A run that goes
wrong (``SimulationError``: non-finite state, failed solver) exits with 3; a bug (any
other exception) prints its traceback and exits with 4. Scenario
warnings (absurd but valid values) are one line each, ``uuv-drake: warning: ...``.
"""

from __future__ import annotations

import argparse
import math
import shlex
import sys
import traceback
import warnings
from pathlib import Path

from uuv_drake.errors import SimulationError, UuvDrakeError

EXIT_BAD_INPUT = 2
EXIT_RUN_FAILED = 3
EXIT_INTERNAL_ERROR = 4


class _Parser(argparse.ArgumentParser):
    """argparse whose errors are one-line UuvDrakeErrors (exit 2, no usage block)."""

    def error(self, message: str):
        raise UuvDrakeError(f"{self.prog}: {message} (see {self.prog} --help)")


def _yaml_number(value: float) -> str:
    """A float as YAML reads it back (YAML spells NaN and infinity .nan, .inf)."""
    if math.isnan(value):
        return ".nan"
    if math.isinf(value):
        return ".inf" if value > 0 else "-.inf"
    return repr(value)


def _version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        ours = version("uuv_drake")
    except PackageNotFoundError:
        ours = "unknown"
    try:
        drake = version("drake")
    except PackageNotFoundError:
        drake = "unknown"
    python = ".".join(str(v) for v in sys.version_info[:3])
    return f"uuv-drake {ours} (drake {drake}, Python {python})"


_python_show_warning = warnings.showwarning


def _show_warning(message, category, filename, lineno, file=None, line=None) -> None:
    """A ScenarioWarning as one line; any other warning as Python shows it."""
    from uuv_drake.errors import ScenarioWarning

    if issubclass(category, ScenarioWarning):
        print(f"uuv-drake: warning: {message}", file=sys.stderr)
    else:
        _python_show_warning(message, category, filename, lineno, file, line)


def _run(args: argparse.Namespace) -> int:
    from uuv_drake.run import run_scenario
    from uuv_drake.scenarios import load_scenario

    overrides = list(args.set or [])
    if args.seed is not None:
        overrides.append(f"seed={args.seed}")
    if args.duration is not None:
        overrides.append(f"duration_s={_yaml_number(args.duration)}")
    scenario = load_scenario(args.scenario, overrides)
    out = Path(args.out) if args.out else Path("out") / scenario.name
    command = shlex.join(["uuv-drake", *args.argv])
    result = run_scenario(scenario, out, meshcat=args.meshcat, progress=not args.quiet,
                          command=command)
    print(result.summary())
    return 0


def _identify(argv: list[str]) -> int:
    from uuv_drake.perception.api import identify_main

    return identify_main(argv)


def _sweep(argv: list[str]) -> int:
    from uuv_drake.sweeps import sweep_main

    return sweep_main(argv)


def _analyze(args: argparse.Namespace) -> int:
    from uuv_drake.analysis.linearize import analyze_main

    return analyze_main(args.scenario, list(args.set or []), as_json=args.json,
                        plots_dir=args.plots, sweep=args.sweep)


def _list(_: argparse.Namespace) -> int:
    from uuv_drake.scenarios import list_scenarios

    print("\n".join(list_scenarios()))
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="uuv-drake",
        description="UUV + PUMA arm: identification, tool paths and sensorless force control in Drake.",
    )
    parser.add_argument("--version", action="version", version=_version())
    sub = parser.add_subparsers(dest="command", required=True)

    run = sub.add_parser("run", help="simulate a scenario and write outputs to --out")
    run.add_argument("scenario", nargs="?", default="barrel_cleaning",
                     help="scenario name in diagrams/ or a path to a YAML file")
    run.add_argument("--out", help="output folder (default out/<scenario>/); an existing one "
                     "is replaced only if an earlier uuv-drake run wrote it")
    run.add_argument("--meshcat", action="store_true", help="serve a live Meshcat view")
    run.add_argument("--duration", type=float, help="simulated time [s] (overrides duration_s)")
    run.add_argument("--seed", type=int, help="random seed (overrides seed)")
    run.add_argument("--set", action="append", metavar="KEY=VALUE",
                     help="override a scenario field, e.g. --set current.velocity_W_mps=[0.2,0,0]")
    run.add_argument("--quiet", action="store_true", help="no progress bar")
    run.set_defaults(func=_run)

    ident = sub.add_parser("identify", help="identify a known object in a point cloud file",
                           add_help=False)
    ident.set_defaults(func=None)

    sweep = sub.add_parser("sweep", help="a scenario's variants (x seeds) as runs on Dask; "
                           "sweep.csv and a plot", add_help=False)
    sweep.set_defaults(func=None)

    analyze = sub.add_parser("analyze", help="linearise a scenario's closed loop; stability report")
    analyze.add_argument("scenario", nargs="?", default="hover")
    analyze.add_argument("--set", action="append", metavar="KEY=VALUE")
    analyze.add_argument("--json", action="store_true",
                         help="print one JSON document: {\"loops\": [{\"name\", "
                         "\"phase_margin_deg\", \"gain_margin_db\", \"bandwidth_hz\"}, ...]}")
    analyze.add_argument("--plots", metavar="DIR",
                         help="where the force loop's Bode and step plots go (default "
                         "out/<scenario>-analysis/)")
    analyze.add_argument("--sweep", action="store_true",
                         help="the force loop's stability over contact stiffness (0.1-10x) x "
                         "navigation delay (0.1-0.5 s), and its plot")
    analyze.set_defaults(func=_analyze)

    lst = sub.add_parser("list", help="list the shipped scenarios")
    lst.set_defaults(func=_list)
    return parser


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    with warnings.catch_warnings():
        warnings.showwarning = _show_warning
        try:
            if argv and argv[0] == "identify":
                return _identify(argv[1:])
            if argv and argv[0] == "sweep":
                return _sweep(argv[1:])
            args = build_parser().parse_args(argv)
            args.argv = argv
            return args.func(args)
        except SimulationError as e:
            print(f"uuv-drake: run failed: {e}", file=sys.stderr)
            return EXIT_RUN_FAILED
        except UuvDrakeError as e:
            print(f"uuv-drake: error: {_one_line(str(e))}", file=sys.stderr)
            return EXIT_BAD_INPUT
        except KeyboardInterrupt:
            print("uuv-drake: interrupted", file=sys.stderr)
            return 130
        except Exception as e:  # noqa: BLE001 (a bug, not the user's input: keep the traceback)
            traceback.print_exc()
            print(f"uuv-drake: internal error (please report it with the command): "
                  f"{type(e).__name__}: {_one_line(str(e))}", file=sys.stderr)
            return EXIT_INTERNAL_ERROR


def _one_line(message: str) -> str:
    return " ".join(message.split()) or "unknown error"


if __name__ == "__main__":
    sys.exit(main())
