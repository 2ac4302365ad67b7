"""``run_scenario``: simulate one scenario and write its outputs.

Outputs in ``out`` (written to a staging folder first and moved into place at the
end, so a failed run leaves nothing half-written; ``out`` itself is checked before
anything is built, and only a folder an earlier run wrote is ever replaced, see
:mod:`uuv_drake.outputs`): ``metrics.json``, ``plots/*.png``, ``recording.html``,
``diagram.svg``, and where the scenario identifies, ``paper_comparison.md``
(:mod:`uuv_drake.paper`).

A run that goes wrong (a state or logged signal turns non-finite, Drake's solver or
the thrust allocation fails) raises :class:`SimulationError` naming the first
non-finite signal and its time, and writes nothing.
"""

from __future__ import annotations

import dataclasses
import json
import logging
import math
import shutil
import subprocess
import time
from pathlib import Path

import numpy as np
from pydrake.geometry import Meshcat, MeshcatParams
from pydrake.systems.analysis import Simulator

from uuv_drake.diagram import make_diagram
from uuv_drake.errors import SimulationError
from uuv_drake.outputs import staged_out_folder, write_recording
from uuv_drake.preflight import preflight
from uuv_drake.scenarios import with_overrides


@dataclasses.dataclass
class RunResult:
    """What a run produced: the metrics dict and where the files are."""

    metrics: dict
    out: Path
    logs: dict

    def summary(self) -> str:
        m = self.metrics
        lines = [(f"scenario {m['scenario']}: {m['sim']['sim_s']:.1f} s simulated in "
                  f"{m['sim']['wall_s']:.1f} s ({m['sim']['realtime_factor']:.1f}x real time)")]
        if "vehicle" in m:
            v = m["vehicle"]
            lines.append(f"  vehicle: max |Δp| {v['max_position_deviation_mm']:.2f} mm, "
                         f"max attitude {v['max_attitude_deviation_deg']:.3f} deg")
        if "identification" in m:
            i = m["identification"]
            if i["position_error_mm"] is None:
                lines.append(f"  identification: not found ({i.get('reason', '')})")
            else:
                lines.append(f"  identification: accepted={i['accepted']} "
                             f"Δp {i['position_error_mm']:.2f} mm, "
                             f"ΔR {i['rotation_error_deg']:.3f} deg, "
                             f"Q {i['Q_mm']:.2f} mm, {i['time_ms']:.0f} ms")
        for p in m.get("paths", []):
            if not p["segments"] or p["rms_path_deviation_mm"] is None:
                lines.append(f"  path {p['name']}: not reached in this run")
                continue
            segs = ", ".join(f"{s['setpoint_N']:.0f} N: rms {s['rms_error_N']:.2f} N"
                             for s in p["segments"])
            lines.append(f"  path {p['name']}: {segs}; deviation rms "
                         f"{p['rms_path_deviation_mm']:.2f} mm, max {p['max_path_deviation_mm']:.2f} mm")
        for name, c in m.get("comparisons", {}).items():
            v = c["vehicle"]
            lines.append(f"  comparison {name}: vehicle max |Δp| "
                         f"{v['max_position_deviation_mm']:.2f} mm, max attitude "
                         f"{v['max_attitude_deviation_deg']:.3f} deg")
        lines.append(f"  outputs in {self.out}/")
        return "\n".join(lines)


def _progress(total_s: float, enabled: bool):
    from tqdm import tqdm

    return tqdm(total=round(total_s, 3), unit="sim s", disable=not enabled,
                bar_format="{l_bar}{bar}| {n:.1f}/{total:.1f} sim s [{elapsed}<{remaining}]")


def start_simulator(diagram, scenario) -> Simulator:
    """A fresh, initialised simulator of ``diagram`` at the scenario's initial state, the
    vehicle already holding station (:mod:`uuv_drake.station`)."""
    from uuv_drake.plant.scene import set_initial_velocity
    from uuv_drake.station import start_on_station

    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    plant = diagram.scene.plant
    set_initial_velocity(plant, plant.GetMyMutableContextFromRoot(context), diagram.scene,
                         scenario)
    simulator.Initialize()
    start_on_station(diagram, scenario, context)
    return simulator


def simulate(diagram, scenario, *, progress: bool = True, meshcat: Meshcat | None = None,
             chunk_s: float = 0.25):
    """Advance a fresh simulator of ``diagram`` to ``scenario.duration_s``; returns (simulator, wall_s)."""
    simulator = start_simulator(diagram, scenario)
    context = simulator.get_mutable_context()
    if meshcat is not None:
        meshcat.StartRecording(frames_per_second=1.0 / scenario.output.publish_period_s)
    bar = _progress(scenario.duration_s, progress)
    # After the camera's last capture its renderer only costs pose updates: drop it.
    renderer_done_s = (scenario.camera.stop_after_s
                       if "camera" in scenario.stages and scenario.camera.render else math.inf)
    start = time.perf_counter()
    t = 0.0
    while t < scenario.duration_s - 1e-9:
        t_before, t = t, min(t + chunk_s, scenario.duration_s)
        try:
            simulator.AdvanceTo(t)
        except SimulationError as e:
            bar.close()
            raise SimulationError(f"{e} at t = {context.get_time():.3f} s") from None
        except RuntimeError as e:
            bar.close()
            raise SimulationError(f"the simulation failed at t = {context.get_time():.3f} s: "
                                  f"{str(e).strip().splitlines()[0]}") from None
        _check_finite(diagram, context, t_before, bar)
        if t > renderer_done_s:
            from uuv_drake.perception.camera import release_renderer

            release_renderer(diagram.scene, context)
            renderer_done_s = math.inf
        bar.update(round(t - bar.n, 3))
    wall_s = time.perf_counter() - start
    bar.close()
    if meshcat is not None:
        meshcat.StopRecording()
        meshcat.PublishRecording()
    return simulator, wall_s


def run_scenario(scenario, out: Path, *, meshcat: bool = False, progress: bool = True,
                 command: str = "") -> RunResult:
    """Build, simulate and write every output of ``scenario`` into ``out``.

    Raises OutputFolderError before anything is built when ``out`` may not be written,
    SimulationError when the run goes wrong. ``command`` is recorded in the folder's
    marker file."""
    from uuv_drake import metrics as metrics_module
    from uuv_drake import plots

    with staged_out_folder(Path(out), command) as staging:
        viewer = None
        if meshcat or scenario.output.recording:
            viewer = _meshcat(live=meshcat)
        diagram = make_diagram(scenario, meshcat=viewer, mesh_dir=staging / "meshes")
        preflight(diagram, scenario)
        simulator, wall_s = simulate(diagram, scenario, progress=progress, meshcat=viewer)
        logs = metrics_module.collect_logs(diagram, simulator.get_context())
        metrics = metrics_module.compute_metrics(diagram, scenario, logs, wall_s)
        extras = _work_outputs(diagram, scenario, simulator.get_context(), logs, metrics, staging)
        comparison_logs = {}
        for comparison in scenario.comparisons:
            variant = with_overrides(scenario, comparison.set)
            variant.comparisons = []
            if progress:
                print(f"comparison '{comparison.name}': {' '.join(comparison.set)}")
            variant_diagram = make_diagram(variant, mesh_dir=staging / "meshes")
            variant_sim, variant_wall = simulate(variant_diagram, variant, progress=progress)
            variant_logs = metrics_module.collect_logs(variant_diagram,
                                                       variant_sim.get_context())
            comparison_logs[comparison.name] = (variant_diagram, variant, variant_logs)
            variant_metrics = metrics_module.compute_metrics(variant_diagram, variant,
                                                             variant_logs, variant_wall)
            variant_metrics["overrides"] = list(comparison.set)
            metrics.setdefault("comparisons", {})[comparison.name] = variant_metrics
        metrics["run"] = run_provenance(scenario, command)
        (staging / "metrics.json").write_text(json.dumps(_finite(metrics), indent=2) + "\n")
        if "identification" in metrics:
            from uuv_drake.paper import write_comparison

            write_comparison(metrics, staging / "paper_comparison.md")
        if scenario.output.plots:
            plots.write_plots(diagram, scenario, logs, staging / "plots", comparison_logs,
                              series=extras.get("series"), planned=extras.get("planned"),
                              identification=extras.get("identification"))
        if scenario.output.recording and viewer is not None:
            write_recording(viewer, staging / "recording.html", diagram, logs,
                            extras.get("planned"))
        if scenario.output.diagram_svg:
            write_diagram_svg(diagram, staging / "diagram.svg")
        shutil.rmtree(staging / "meshes", ignore_errors=True)
    return RunResult(metrics, Path(out), logs)


def run_provenance(scenario, command: str = "") -> dict:
    """metrics.json's ``run`` block: the scenario's seed, the command and the source's
    commit (``git describe --always --dirty`` of the package's checkout; null outside one)."""
    try:
        commit = subprocess.run(
            ["git", "describe", "--always", "--dirty", "--abbrev=12"],
            cwd=Path(__file__).resolve().parent, capture_output=True, text=True, check=True,
            timeout=10).stdout.strip() or None
    except (OSError, subprocess.SubprocessError):
        commit = None
    return {"seed": int(scenario.seed), "command": command, "commit": commit}


def _meshcat(live: bool) -> Meshcat:
    """A Meshcat for the recording (its 'listening at' log line kept quiet) or, live,
    one whose address is printed."""
    drake_log = logging.getLogger("drake")
    level = drake_log.level
    drake_log.setLevel(logging.WARNING)
    try:
        viewer = Meshcat(MeshcatParams()) if live else Meshcat()
    finally:
        drake_log.setLevel(level)
    if live:
        print(f"Meshcat: {viewer.web_url()}")
    return viewer


def _check_finite(diagram, context, since_s: float, bar) -> None:
    """SimulationError naming the first non-finite logged signal (and its time) after
    ``since_s``, or the first subsystem whose state is non-finite."""
    from uuv_drake import metrics as metrics_module

    bad = _first_nonfinite_state(diagram, context)
    if bad is None:
        return
    first = None
    for name, (t, data) in metrics_module.collect_logs(diagram, context).items():
        if not data.size:
            continue
        column_bad = ~np.all(np.isfinite(data), axis=0) & (t >= since_s - 1e-12)
        if np.any(column_bad):
            k = int(np.argmax(column_bad))
            if first is None or t[k] < first[1]:
                first = (name, float(t[k]))
    bar.close()
    now = context.get_time()
    if first is not None:
        raise SimulationError(f"the simulation went non-finite: signal '{first[0]}' at "
                              f"t = {first[1]:.3f} s (state of '{bad}' at t = {now:.3f} s)")
    raise SimulationError(f"the simulation went non-finite: state of '{bad}' by "
                          f"t = {now:.3f} s")


def _first_nonfinite_state(diagram, context) -> str | None:
    """Name of the first subsystem whose continuous or discrete state is non-finite."""
    state = context.get_continuous_state_vector().CopyToVector()
    discrete = context.get_discrete_state()
    finite = np.all(np.isfinite(state)) and all(
        np.all(np.isfinite(discrete.get_vector(i).value()))
        for i in range(discrete.num_groups()))
    if finite:
        return None
    for system in diagram.GetSystems():
        sub = system.GetMyContextFromRoot(context)
        values = [sub.get_continuous_state_vector().CopyToVector()]
        groups = sub.get_discrete_state()
        values += [groups.get_vector(i).value() for i in range(groups.num_groups())]
        if not all(np.all(np.isfinite(v)) for v in values):
            return system.get_name()
    return "diagram"


def _finite(value):
    """NaN/inf → None, so metrics.json is strict JSON."""
    if isinstance(value, dict):
        return {k: _finite(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_finite(v) for v in value]
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def _work_outputs(diagram, scenario, context, logs, metrics: dict, out: Path) -> dict:
    """Identification metrics and scene export, planned paths (CSV), and the arm's force
    and path metrics, for the stages this scenario has. Fills ``metrics``; returns the
    series and plans the plots need."""
    from pydrake.math import RigidTransform, RollPitchYaw

    from uuv_drake import metrics as metrics_module
    from uuv_drake.planning.paths import save_path_csv

    extras: dict = {}
    systems = diagram.systems
    if systems.identifier is None:
        return extras
    from uuv_drake.perception.identifier import SYMMETRY_OF_KIND
    from uuv_drake.perception.scenario_metrics import export_scene, identification_block
    from uuv_drake.plant.objects import model_mesh

    identifier = systems.identifier
    identifier_context = identifier.GetMyContextFromRoot(context)
    held = identifier.GetOutputPort("identification_result").Eval(identifier_context)
    config = diagram.scene.object_configs[scenario.identification.object_name]
    X_WO_true = RigidTransform(RollPitchYaw(config.rpy_W_rad), config.position_W_m)
    metrics["identification"] = identification_block(held.result, X_WO_true, held.X_WC,
                                                     SYMMETRY_OF_KIND.get(config.kind))
    cloud = _camera_cloud(diagram, context)
    if cloud is not None and cloud.size:
        export_scene(out / "identification", cloud, model_mesh(config))
        from uuv_drake.plots import identification_view

        extras["identification"] = identification_view(held, cloud, *model_mesh(config))

    # The tool paths: planned in the loop (arm control) or, after an identification-only
    # run, from its result.
    planned = None
    if systems.path_planner is not None:
        planner = systems.path_planner
        planned = planner.planned(planner.GetMyContextFromRoot(context))
    elif scenario.paths and held.accepted:
        from uuv_drake.planning.planner import plan_paths

        planned = plan_paths(scenario.paths, scenario.trajectory, held.X_WO,
                             held.scanned_surface_W, held.X_WC.translation(),
                             symmetry=SYMMETRY_OF_KIND.get(config.kind),
                             planner_config=scenario.planner,
                             tip_radius_m=scenario.arm.tool_tip_radius_m())
    if planned:
        (out / "paths").mkdir(parents=True, exist_ok=True)
        for plan in planned:
            s, sampled = plan.smooth.sample(0.005)
            save_path_csv(out / "paths" / f"{plan.name}.csv", sampled, s)
        extras["planned"] = planned
    if systems.path_planner is not None and planned:
        series = metrics_module.contact_series(diagram, logs)
        metrics["paths"] = metrics_module.paths_block(diagram, scenario, logs, context, series)
        metrics["vehicle_while_pressing"] = metrics_module.vehicle_block_where(
            diagram, scenario, logs, series.t[series.in_contact])
        extras["series"] = series
    return extras


def _camera_cloud(diagram, context):
    """The stereo camera's latest organised cloud (H, W, 3) in C, or None."""
    camera = diagram.systems.camera
    if camera is None:
        return None
    return camera.GetOutputPort("point_cloud_C").Eval(camera.GetMyContextFromRoot(context))


def write_diagram_svg(diagram, path: Path, max_depth: int = 1) -> None:
    """The Graphviz picture of the diagram, as SVG (needs Graphviz's ``dot``)."""
    dot = diagram.GetGraphvizString(max_depth=max_depth)
    try:
        svg = subprocess.run(["dot", "-Tsvg"], input=dot.encode(), capture_output=True,
                             check=True, timeout=60).stdout
    except (FileNotFoundError, subprocess.CalledProcessError):
        import pydot

        (graph,) = pydot.graph_from_dot_data(dot)
        svg = graph.create_svg()
    path.write_bytes(svg)

