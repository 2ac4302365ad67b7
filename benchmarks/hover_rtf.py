"""Real-time factor of the `hover` scenario (prints figures; asserts nothing).

    python benchmarks/hover_rtf.py [--duration 60] [--set key=value ...]

Prints the real-time factor of the whole hover diagram and of the bare plant
(vehicle + arm + tool with no Python systems, gravity off so nothing moves),
and the per-step cost of each Python system measured by the profiler.
"""

import argparse
import cProfile
import pstats
import time

import numpy as np
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder

from uuv_drake.diagram import make_diagram
from uuv_drake.plant.scene import add_scene
from uuv_drake.run import simulate
from uuv_drake.scenarios import load_scenario


def bare_plant_us_per_step(scenario, sim_s: float = 2.0) -> float:
    builder = DiagramBuilder()
    scene = add_scene(builder, scenario)
    plant = scene.plant
    builder.ExportInput(plant.get_desired_state_input_port(scene.arm), "xd")
    builder.ExportInput(plant.get_actuation_input_port(scene.arm), "u")
    diagram = builder.Build()
    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    diagram.get_input_port(0).FixValue(context, np.concatenate([scenario.arm.initial_q_rad,
                                                                np.zeros(6)]))
    diagram.get_input_port(1).FixValue(context, np.zeros(6))
    plant.mutable_gravity_field().set_gravity_vector([0, 0, 0])
    simulator.Initialize()
    start = time.perf_counter()
    simulator.AdvanceTo(sim_s)
    return (time.perf_counter() - start) / (sim_s / plant.time_step()) * 1e6


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=60.0)
    parser.add_argument("--set", action="append", default=[])
    parser.add_argument("--profile", action="store_true", help="also print a cProfile table")
    args = parser.parse_args()
    scenario = load_scenario("hover", [f"duration_s={args.duration}", *args.set])
    diagram = make_diagram(scenario)
    _, wall_s = simulate(diagram, scenario, progress=False)
    print(f"hover: {args.duration:.0f} s simulated in {wall_s:.2f} s wall "
          f"-> real-time factor {args.duration / wall_s:.1f}x (one core)")
    us = bare_plant_us_per_step(scenario)
    print(f"bare plant (no Python systems): {us:.0f} us/step -> {1e3 * scenario.plant.multibody.time_step / us * 1e3:.1f}x real time")
    if args.profile:
        short = load_scenario("hover", ["duration_s=5", *args.set])
        diagram = make_diagram(short)
        profiler = cProfile.Profile()
        profiler.enable()
        simulate(diagram, short, progress=False)
        profiler.disable()
        pstats.Stats(profiler).sort_stats("tottime").print_stats(12)


if __name__ == "__main__":
    main()
