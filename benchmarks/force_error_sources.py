"""Where the contact-force error of a barrel_cleaning run comes from.

    python benchmarks/force_error_sources.py [--set KEY=VALUE ...]

Runs the scenario (default barrel_cleaning, with any ``--set`` overrides) and, over
every plateau of the force setpoint while the tool moves along a path (from 2 s after
its start), splits the force error, in % of the setpoint (RMS):

- true − setpoint: the true normal force (along the contact patch's normal, as
  metrics.json scores it) against the setpoint;
- along a − setpoint: the true force along the planned tool axis a instead (the gap to
  the first column is the friction and normal force projected on a tilted a);
- measured − setpoint: what the loop saw (``force_measured_N``: the estimate along a, or
  the friction-cone measure) and drives to zero;
- measured − true: the measurement's own error (the sensorless estimate and the measure).

and gives the correlation, in the 0.2–2 Hz band, between the true force error and the
displacement along a that the vehicle's motion gives a point fixed in V at the tool
(|r| near 1: the vehicle's motion, not the measurement, is what the loop is fighting).
"""

import argparse
import itertools

import numpy as np


def _band_pass(x: np.ndarray, rate_hz: float) -> np.ndarray:
    from scipy.signal import butter, filtfilt

    b, a = butter(2, [0.2, min(2.0, 0.45 * rate_hz)], btype="band", fs=rate_hz)
    return filtfilt(b, a, x)


def _rms_percent(error: np.ndarray, level: float) -> float:
    return 100.0 * float(np.sqrt(np.mean(error ** 2))) / level


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("scenario", nargs="?", default="barrel_cleaning")
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                        help="scenario override, as for uuv-drake run")
    args = parser.parse_args()
    from uuv_drake.diagram import make_diagram
    from uuv_drake.metrics import collect_logs, vehicle_poses
    from uuv_drake.planning.trajectory import Phase
    from uuv_drake.run import simulate
    from uuv_drake.scenarios import load_scenario

    scenario = load_scenario(args.scenario, ["output.recording=false", *args.set])
    diagram = make_diagram(scenario)
    simulator, wall_s = simulate(diagram, scenario)
    logs = collect_logs(diagram, simulator.get_context())
    t, contact = logs["tool_contact_W"]
    setpoint = logs["force_setpoint_N"][1][0]
    measured = logs["force_measured_N"][1][0]
    R = logs["R_WG_desired"][1]
    a = np.stack([R[2], R[5], R[8]])  # z column of the row-major R_WG
    phase, path_index = logs["phase"][1][0], logs["path_index"][1][0]
    p_WG = logs["p_WG_desired"][1]
    rate_hz = 1.0 / float(np.median(np.diff(t)))

    # tool_contact_W: force on the tool (3), ..., the patch's outward normal (7:10).
    true_N = -np.einsum("ik,ik->k", contact[:3], contact[7:10])
    along_a_N = np.abs(np.einsum("ik,ik->k", contact[:3], a))
    # A point fixed in V at the tool, moved by the vehicle's pose: p_WV + (R_WV − I) p_WG.
    _, X_WV = vehicle_poses(diagram, logs)  # at the same log times
    p_WV = np.array([X.translation() for X in X_WV]).T
    R_WV = np.array([X.rotation().matrix() for X in X_WV])
    moved = p_WV + np.einsum("kij,jk->ik", R_WV - np.eye(3), p_WG)
    along_a = np.einsum("ik,ik->k", moved, a)

    print(f"{args.scenario}: {scenario.duration_s:.0f} s simulated in {wall_s:.0f} s")
    print("path  setpoint  window [s]        true-set  along a-set  measured-set  measured-true"
          "   vehicle@tool  corr")
    changes = np.flatnonzero(np.abs(np.diff(setpoint)) > 1e-9) + 1
    bounds = [0, *changes, len(t)]
    for lo, hi in itertools.pairwise(bounds):
        level = setpoint[lo]
        moving = np.arange(lo, hi)[phase[lo:hi] == int(Phase.RUN)]
        if level < 1.0 or len(moving) < 2:
            continue
        window = moving[t[moving] >= t[moving[0]] + 2.0]
        if len(window) < 20:
            continue
        error = true_N[window] - level
        error_band = _band_pass(error, rate_hz)
        motion_band = _band_pass(along_a[window], rate_hz)
        corr = float(np.corrcoef(error_band, motion_band)[0, 1])
        print(f"{int(path_index[lo]):4d}  {level:6.0f} N  {t[window[0]]:6.1f}-{t[window[-1]]:6.1f}"
              f"   {_rms_percent(error, level):6.2f} %"
              f"    {_rms_percent(along_a_N[window] - level, level):6.2f} %"
              f"      {_rms_percent(measured[window] - level, level):6.2f} %"
              f"       {_rms_percent(measured[window] - true_N[window], level):6.2f} %"
              f"   {1e3 * np.std(motion_band):6.2f} mm  {corr:+.2f}")


if __name__ == "__main__":
    main()
