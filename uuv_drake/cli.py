"""Command line: ``uuv-drake run | identify | analyze | list``.

Every user error (bad scenario, bad file, unreachable path, ...) is a
``UuvDrakeError``; it is printed as one line and the exit code is 2.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from uuv_drake.errors import UuvDrakeError


def _run(args: argparse.Namespace) -> int:
    from uuv_drake.run import run_scenario
    from uuv_drake.scenarios import load_scenario

    overrides = list(args.set or [])
    if args.seed is not None:
        overrides.append(f"seed={args.seed}")
    if args.duration is not None:
        overrides.append(f"duration_s={args.duration}")
    scenario = load_scenario(args.scenario, overrides)
    out = Path(args.out) if args.out else Path("out") / scenario.name
    result = run_scenario(scenario, out, meshcat=args.meshcat, progress=not args.quiet)
    print(result.summary())
    return 0


def _identify(argv: list[str]) -> int:
    from uuv_drake.perception.api import identify_main

    return identify_main(argv)


def _analyze(args: argparse.Namespace) -> int:
    from uuv_drake.analysis.linearize import analyze_main

    return analyze_main(args.scenario, list(args.set or []))


def _list(_: argparse.Namespace) -> int:
    from uuv_drake.scenarios import list_scenarios

    print("\n".join(list_scenarios()))
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="uuv-drake",
        description="UUV + PUMA arm: identification, tool paths and sensorless force control in Drake.",
    )
    sub = parser.add_subparsers(dest="command", required=True)

    run = sub.add_parser("run", help="simulate a scenario and write outputs to --out")
    run.add_argument("scenario", nargs="?", default="barrel_cleaning",
                     help="scenario name in diagrams/ or a path to a YAML file")
    run.add_argument("--out", help="output folder (default out/<scenario>/)")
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

    analyze = sub.add_parser("analyze", help="linearise a scenario's closed loop; stability report")
    analyze.add_argument("scenario", nargs="?", default="hover")
    analyze.add_argument("--set", action="append", metavar="KEY=VALUE")
    analyze.set_defaults(func=_analyze)

    lst = sub.add_parser("list", help="list the shipped scenarios")
    lst.set_defaults(func=_list)
    return parser


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    try:
        if argv and argv[0] == "identify":
            return _identify(argv[1:])
        args = build_parser().parse_args(argv)
        return args.func(args)
    except UuvDrakeError as e:
        print(f"uuv-drake: error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("uuv-drake: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
