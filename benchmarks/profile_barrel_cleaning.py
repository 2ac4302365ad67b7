"""Where a barrel_cleaning step's time goes: per-system share of the simulation's wall time.

    python benchmarks/profile_barrel_cleaning.py [--duration 20]

Runs the default scenario (recording off) under cProfile and prints, for each of the
Python systems' hot functions, its cumulative time per simulated millisecond, and
the rest (the MultibodyPlant step with SAP and hydroelastic contact, the C++
systems, the loggers and the pybind calls), so the next thing to move out of Python
is chosen from figures. Python-side shares are inclusive: the arm controller's time
contains its private plant's inverse dynamics.
"""

import argparse
import cProfile
import pstats
import tempfile
import time
from pathlib import Path

HOT = [
    ("arm controller (IK + servo)", "arm_controller.py", "_compute"),
    ("force estimator", "force_estimator.py", "estimate"),
    ("hydrodynamics", "hydrodynamics.py", "_calc_step"),
    ("torque observer", "torque_observer.py", "_update_observer"),
    ("trajectory outputs", "trajectory.py", "_sample"),
    ("trajectory clock", "trajectory.py", "_advance"),
    ("force PID", "force_pid.py", "_update"),
    ("joint drives", "drives.py", "_actuation"),
    ("tool-contact truth", "contact_truth.py", "_calc"),
]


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
    accounted = 0.0
    for label, filename, function in HOT:
        cumulative = sum(v[3] for k, v in stats.items()
                         if k[0].endswith(filename) and k[2] == function)
        accounted += cumulative
        print(f"  {label:30s} {1e6 * cumulative / steps:7.1f} µs/step "
              f"{100 * cumulative / sim_wall:5.1f} %")
    rest = sim_wall - accounted
    print(f"  {'plant step, C++ systems, rest':30s} {1e6 * rest / steps:7.1f} µs/step "
          f"{100 * rest / sim_wall:5.1f} %")


if __name__ == "__main__":
    main()
