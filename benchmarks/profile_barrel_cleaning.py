"""Where a barrel_cleaning step's time goes: per-system share of the simulation's wall time.

    python benchmarks/profile_barrel_cleaning.py [--duration 20]

Runs the default scenario (recording off) under cProfile and prints the self time
(no double counting) of each uuv_drake module per simulated 1 ms step, the time in
pydrake and numpy functions called from Python, and the rest: the C++ side of
``Simulator.AdvanceTo`` (the MultibodyPlant step with SAP and hydroelastic contact,
the C++ systems, the loggers, the pybind dispatch into Python), so the next thing to
move out of Python is chosen from figures.
"""

import argparse
import cProfile
import pstats
import tempfile
import time
from pathlib import Path


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=20.0, help="simulated seconds")
    args = parser.parse_args()
    from uuv_drake.run import run_scenario
    from uuv_drake.scenarios import load_scenario

    scenario = load_scenario("barrel_cleaning", [f"duration_s={args.duration}",
                                                 "output.recording=false"])
    profiler = cProfile.Profile()
    with tempfile.TemporaryDirectory() as out:
        start = time.perf_counter()
        profiler.enable()
        result = run_scenario(scenario, Path(out), progress=False)
        profiler.disable()
        wall = time.perf_counter() - start
    stats = pstats.Stats(profiler).stats
    sim_wall = result.metrics["sim"]["wall_s"]
    steps = args.duration / 1e-3
    print(f"{args.duration:.0f} s simulated in {sim_wall:.1f} s "
          f"(real-time factor {args.duration / sim_wall:.2f}; {1e6 * sim_wall / steps:.0f} µs "
          f"per 1 ms step under the profiler; whole run incl. outputs {wall:.1f} s)")
    groups: dict[str, float] = {}
    for (filename, _, function), row in stats.items():
        self_s = row[2]
        if "uuv_drake" in filename:
            key = "uuv_drake/" + filename.split("uuv_drake/")[-1]
        elif "AdvanceTo" in function:
            key = "C++: Simulator.AdvanceTo itself (plant step, contact, C++ systems, dispatch)"
        elif "pydrake" in function or "pydrake" in filename:
            key = "pydrake functions called from Python"
        elif "numpy" in filename or "numpy" in function:
            key = "numpy"
        else:
            key = "other Python"
        groups[key] = groups.get(key, 0.0) + self_s
    total = sum(groups.values())
    for key, seconds in sorted(groups.items(), key=lambda item: -item[1])[:16]:
        print(f"  {1e6 * seconds / steps:7.1f} µs/step {100 * seconds / total:5.1f} %  {key}")

if __name__ == "__main__":
    main()
