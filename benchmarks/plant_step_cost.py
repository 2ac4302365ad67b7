"""What one plant step costs on its own, with the tool pressing on the barrel.

    python benchmarks/plant_step_cost.py [--at 30] [--steps 300]

Runs the default barrel_cleaning scenario to ``--at`` seconds (the tool in contact on
the longitudinal path), then copies the plant's state and every input the diagram gave
it (arm actuation, the hydrodynamic and thruster forces) into a diagram holding only
the MultibodyPlant and SceneGraph, and times its steps. That is the floor under the
whole diagram's cost: the C++ plant (SAP, hydroelastic tool-on-barrel contact), no
Python system at all. It prints the whole diagram's cost over the same stretch for
comparison.
"""

import argparse
import tempfile
import time
from pathlib import Path


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--at", type=float, default=30.0, help="simulated time to measure at [s]")
    parser.add_argument("--steps", type=int, default=300, help="plant steps to time")
    args = parser.parse_args()
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.framework import DiagramBuilder

    from uuv_drake.diagram import make_diagram
    from uuv_drake.perception.camera import release_renderer
    from uuv_drake.plant.scene import add_scene, set_initial_velocity
    from uuv_drake.scenarios import load_scenario

    scenario = load_scenario("barrel_cleaning", ["output.recording=false"])
    with tempfile.TemporaryDirectory() as mesh_dir:
        diagram = make_diagram(scenario, meshcat=None, mesh_dir=Path(mesh_dir) / "a")
        simulator = Simulator(diagram)
        context = simulator.get_mutable_context()
        plant = diagram.scene.plant
        plant_context = plant.GetMyMutableContextFromRoot(context)
        set_initial_velocity(plant, plant_context, diagram.scene, scenario)
        simulator.Initialize()
        simulator.AdvanceTo(0.3)
        release_renderer(diagram.scene, context)
        simulator.AdvanceTo(args.at)
        h = plant.time_step()
        span = args.steps * h
        start = time.perf_counter()
        simulator.AdvanceTo(args.at + span)
        whole_s = time.perf_counter() - start
        state = plant.GetPositionsAndVelocities(plant_context).copy()
        inputs = {}
        for i in range(plant.num_input_ports()):
            port = plant.get_input_port(i)
            if port.get_name() == "geometry_query" or not port.HasValue(plant_context):
                continue
            inputs[i] = port.EvalAbstract(plant_context).Clone()
        contacts = plant.get_contact_results_output_port().Eval(plant_context)
        in_contact = contacts.num_hydroelastic_contacts()

        builder = DiagramBuilder()
        scene = add_scene(builder, scenario, mesh_dir=Path(mesh_dir) / "b",
                          arm_drives=scenario.drives)
        alone = Simulator(builder.Build())
        alone_context = alone.get_mutable_context()
        alone_plant_context = scene.plant.GetMyMutableContextFromRoot(alone_context)
        scene.plant.SetPositionsAndVelocities(alone_plant_context, state)
        for i, value in inputs.items():
            scene.plant.get_input_port(i).FixValue(alone_plant_context, value)
        alone_context.SetTime(args.at + span)
        alone.Initialize()
        start = time.perf_counter()
        alone.AdvanceTo(args.at + 2 * span)
        plant_s = time.perf_counter() - start
    print(f"at t = {args.at:.1f} s ({in_contact} hydroelastic contact(s)), {args.steps} steps of "
          f"{1e3 * h:.1f} ms:")
    print(f"  plant + SceneGraph alone: {1e3 * plant_s / args.steps:.3f} ms per step "
          f"(real-time factor {span / plant_s:.2f})")
    print(f"  whole diagram:            {1e3 * whole_s / args.steps:.3f} ms per step "
          f"(real-time factor {span / whole_s:.2f})")


if __name__ == "__main__":
    main()
