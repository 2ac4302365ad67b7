"""Real-time factors of hover and barrel_cleaning, the plant's floor, and each system's share.

    python benchmarks/realtime.py [--scenarios hover barrel_cleaning] [--profile-s 20]
                                  [--quick] [--set key=value ...]

For each scenario, in one run of this script (so the figures compare on one machine on
one day; these machines vary 2-3x from day to day):

1. the whole command, ``uuv-drake run SCENARIO`` as a user runs it (a subprocess; build,
   simulation and every output): its wall time, and the simulation's own real-time
   factor from metrics.json ``sim``;
2. the plant alone (MultibodyPlant + SceneGraph, no Python system, the state and the
   inputs copied from the whole diagram at that moment) in free motion and, for
   barrel_cleaning, with the tool pressing the barrel: the floor under the diagram;
3. each system's share of a profiled stretch of the simulation (from ``PROFILE_FROM_S``:
   barrel_cleaning after its planning; cProfile self time,
   grouped by uuv_drake module; pydrake and numpy calls made from Python; and the C++
   side of ``Simulator.AdvanceTo``: plant step, contact, C++ systems, dispatch).

``--quick`` shortens everything (a smoke test of the script, not figures to report).
"""

import argparse
import cProfile
import json
import pstats
import subprocess
import sys
import tempfile
import time
from pathlib import Path

FREE_AT_S = {"hover": 5.0, "barrel_cleaning": 3.0}
"""When the plant is in free motion (barrel_cleaning: the arm is still stowed)."""
CONTACT_AT_S = {"barrel_cleaning": 30.0}
"""When the tool presses the barrel (the longitudinal path's first segment)."""
PROFILE_FROM_S = {"hover": 5.0, "barrel_cleaning": 25.0}
"""Where the profiled stretch starts (barrel_cleaning: after the identification, the
planning and the rehearsal, as the arm approaches and presses the barrel)."""


def _release_renderer(diagram, scenario, context) -> None:
    """As ``uuv_drake.run.simulate`` does once the camera has taken its last capture."""
    from uuv_drake.perception.camera import release_renderer

    if "camera" in scenario.stages and context.get_time() > scenario.camera.stop_after_s:
        release_renderer(diagram.scene, context)


def whole_command(name: str, overrides: list[str]) -> dict:
    """Wall time of ``uuv-drake run NAME`` and its metrics' ``sim`` block."""
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "out"
        command = [sys.executable, "-m", "uuv_drake.cli", "run", name, "--out", str(out),
                   "--quiet", *[a for o in overrides for a in ("--set", o)]]
        start = time.perf_counter()
        subprocess.run(command, check=True, stdout=subprocess.DEVNULL)
        wall_s = time.perf_counter() - start
        sim = json.loads((out / "metrics.json").read_text())["sim"]
    return {"command_wall_s": wall_s, "command_realtime_factor": sim["sim_s"] / wall_s, **sim}


def plant_alone(name: str, overrides: list[str], at_s: float, steps: int) -> dict:
    """Per-step cost of the whole diagram and of the plant alone at ``at_s``."""
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.framework import DiagramBuilder

    from uuv_drake.diagram import make_diagram
    from uuv_drake.plant.scene import add_scene
    from uuv_drake.run import start_simulator
    from uuv_drake.scenarios import load_scenario

    scenario = load_scenario(name, ["output.recording=false", *overrides])
    with tempfile.TemporaryDirectory() as mesh_dir:
        diagram = make_diagram(scenario, meshcat=None, mesh_dir=Path(mesh_dir) / "a")
        simulator = start_simulator(diagram, scenario)
        context = simulator.get_mutable_context()
        plant = diagram.scene.plant
        plant_context = plant.GetMyMutableContextFromRoot(context)
        simulator.AdvanceTo(at_s)
        _release_renderer(diagram, scenario, context)
        h = plant.time_step()
        span = steps * h
        start = time.perf_counter()
        simulator.AdvanceTo(at_s + span)
        whole_s = time.perf_counter() - start
        state = plant.GetPositionsAndVelocities(plant_context).copy()
        inputs = {}
        for i in range(plant.num_input_ports()):
            port = plant.get_input_port(i)
            if port.get_name() == "geometry_query" or not port.HasValue(plant_context):
                continue
            inputs[i] = port.EvalAbstract(plant_context).Clone()
        contacts = plant.get_contact_results_output_port().Eval(plant_context)
        in_contact = contacts.num_hydroelastic_contacts() + contacts.num_point_pair_contacts()

        builder = DiagramBuilder()
        scene = add_scene(builder, scenario, mesh_dir=Path(mesh_dir) / "b",
                          **({"arm_drives": scenario.drives}
                             if "arm_control" in scenario.stages else {}))
        alone = Simulator(builder.Build())
        alone_context = alone.get_mutable_context()
        alone_plant_context = scene.plant.GetMyMutableContextFromRoot(alone_context)
        scene.plant.SetPositionsAndVelocities(alone_plant_context, state)
        for i, value in inputs.items():
            scene.plant.get_input_port(i).FixValue(alone_plant_context, value)
        alone_context.SetTime(at_s + span)
        alone.Initialize()
        start = time.perf_counter()
        alone.AdvanceTo(at_s + 2 * span)
        plant_s = time.perf_counter() - start
    return {"at_s": at_s, "contacts": in_contact, "time_step_s": h,
            "plant_ms_per_step": 1e3 * plant_s / steps,
            "plant_realtime_factor": span / plant_s,
            "diagram_ms_per_step": 1e3 * whole_s / steps,
            "diagram_realtime_factor": span / whole_s}


def system_shares(name: str, overrides: list[str], duration_s: float,
                  from_s: float = 0.0) -> dict:
    """Self time per group (uuv_drake module, pydrake, numpy, C++ AdvanceTo) over a
    profiled ``duration_s`` of the scenario from ``from_s``, in µs per simulated
    millisecond."""
    from uuv_drake.diagram import make_diagram
    from uuv_drake.run import start_simulator
    from uuv_drake.scenarios import load_scenario

    scenario = load_scenario(name, ["output.recording=false", *overrides])
    diagram = make_diagram(scenario)
    simulator = start_simulator(diagram, scenario)
    context = simulator.get_mutable_context()
    simulator.AdvanceTo(from_s)
    _release_renderer(diagram, scenario, context)
    profiler = cProfile.Profile()
    start = time.perf_counter()
    profiler.enable()
    simulator.AdvanceTo(from_s + duration_s)
    profiler.disable()
    wall_s = time.perf_counter() - start
    groups: dict[str, float] = {}
    for (filename, _, function), row in pstats.Stats(profiler).stats.items():
        if "uuv_drake" in filename:
            key = "uuv_drake/" + filename.split("uuv_drake/")[-1]
        elif "AdvanceTo" in function:
            key = "C++: Simulator.AdvanceTo (plant step, contact, C++ systems, dispatch)"
        elif "pydrake" in function or "pydrake" in filename:
            key = "pydrake called from Python"
        elif "numpy" in filename or "numpy" in function:
            key = "numpy"
        else:
            key = "other Python"
        groups[key] = groups.get(key, 0.0) + row[2]
    total = sum(groups.values())
    per_ms = 1e3 * duration_s
    return {"profiled_s": duration_s, "from_s": from_s, "wall_s_under_profiler": wall_s,
            "us_per_sim_ms": {k: 1e6 * v / per_ms for k, v in
                              sorted(groups.items(), key=lambda item: -item[1])},
            "share": {k: v / total for k, v in groups.items()}}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenarios", nargs="+", default=["hover", "barrel_cleaning"])
    parser.add_argument("--profile-s", type=float, default=20.0,
                        help="simulated seconds profiled per scenario")
    parser.add_argument("--steps", type=int, default=500, help="plant steps timed alone")
    parser.add_argument("--set", action="append", default=[], help="override for every run")
    parser.add_argument("--quick", action="store_true", help="short smoke run of the script")
    parser.add_argument("--json", help="also write the figures to this file")
    args = parser.parse_args()
    overrides = list(args.set)
    if args.quick:
        overrides.append("duration_s=2")
        args.profile_s, args.steps = 1.0, 50
    results = {}
    for name in args.scenarios:
        row = {"whole": whole_command(name, overrides)}
        w = row["whole"]
        print(f"{name}: uuv-drake run: {w['sim_s']:.0f} s simulated, command {w['command_wall_s']:.1f} s "
              f"(x{w['command_realtime_factor']:.2f}); simulation alone {w['wall_s']:.1f} s "
              f"(x{w['realtime_factor']:.2f})")
        at = {"free": FREE_AT_S.get(name, 1.0)}
        if name in CONTACT_AT_S and not args.quick:
            at["contact"] = CONTACT_AT_S[name]
        for kind, at_s in at.items():
            p = plant_alone(name, overrides, at_s, args.steps)
            row[f"plant_{kind}"] = p
            print(f"  plant alone, {kind} (t = {at_s:.0f} s, {p['contacts']} contacts): "
                  f"{p['plant_ms_per_step']:.3f} ms per {1e3 * p['time_step_s']:.1f} ms step "
                  f"(x{p['plant_realtime_factor']:.2f}); whole diagram there "
                  f"{p['diagram_ms_per_step']:.3f} ms (x{p['diagram_realtime_factor']:.2f})")
        shares = system_shares(name, overrides, args.profile_s,
                               0.0 if args.quick else PROFILE_FROM_S.get(name, 0.0))
        row["shares"] = shares
        print(f"  where a simulated millisecond goes ({shares['profiled_s']:.0f} s profiled "
              f"from t = {shares['from_s']:.0f} s):")
        for key, us in list(shares["us_per_sim_ms"].items())[:14]:
            print(f"    {us:8.1f} µs {100 * shares['share'][key]:5.1f} %  {key}")
        results[name] = row
    if args.json:
        Path(args.json).write_text(json.dumps(results, indent=1) + "\n")


if __name__ == "__main__":
    main()
