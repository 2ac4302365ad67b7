# %% [markdown]
# # 05 — The reference experiment: cleaning a barrel with a set force, no force sensor
#
# The paper's basin experiment (Fig. 5): the vehicle hovers over a 200 L barrel in a
# 0.1 m/s current with 100 ms navigation delay; the stereo camera scans it, the
# identifier finds and verifies it, the paths are carried onto it and projected onto
# the scanned surface (the real barrel has a dent and a fouling patch), the arm
# approaches along the normal, reaches the force and cleans at 2 cm/s. The force is
# estimated from the drives' load torques; everything measured below is against the
# plant's ground truth.
#
# With `UUV_DRAKE_NOTEBOOK_SHORT=1` (CI) one short 60 N segment is run and the
# comparisons are skipped; the full run is `uuv-drake run barrel_cleaning`.

# %%
import os

SHORT = os.environ.get("UUV_DRAKE_NOTEBOOK_SHORT") == "1"
import json
import tempfile
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
from IPython.display import Image, display

from uuv_drake.run import run_scenario
from uuv_drake.scenarios import load_scenario

out_root = Path(tempfile.mkdtemp(prefix="uuv_drake_nb05_"))
if SHORT:
    overrides = [
        "paths=[{name: longitudinal, kind: barrel_longitudinal, segment_forces_N: [60.0],"
        " line_length_m: 0.06}]",
        "trajectory.approach_standoff_m=0.02", "trajectory.start_stop_ramp_s=1.0",
        "duration_s=30.0",
    ]
else:
    overrides = []
scenario = load_scenario("barrel_cleaning", overrides)
result = run_scenario(scenario, out_root / "main", progress=not SHORT)
print(result.summary())

# %% [markdown]
# ## The run in Meshcat
# `recording.html` is a self-contained replay (open it in a browser, offline).

# %%
recording = out_root / "main" / "recording.html"
print(f"replay: {recording} ({recording.stat().st_size / 1e6:.1f} MB)")

# %% [markdown]
# ## Identification and the metrics
# Errors against the true barrel pose and the true contact force.

# %%
m = result.metrics
print(json.dumps(m["identification"], indent=1))
for path in m["paths"]:
    print(path["name"], {k: v for k, v in path.items() if k != "segments"})
    for segment in path["segments"]:
        print("   ", segment)
print("vehicle while pressing:", m.get("vehicle_while_pressing"))

# %% [markdown]
# ## Forces as in the paper's Fig. 5
# Normal force (red) follows the setpoint (dashed); the tangential force (blue) is the
# friction opposing the motion; orange is the sensorless estimate.

# %%
for name in sorted((out_root / "main" / "plots").glob("forces_*.png")):
    display(Image(filename=str(name)))

# %% [markdown]
# ## Tool deviation from the path, vehicle displacement, thrusters

# %%
for name in ("path_deviation.png", "vehicle_displacement.png", "thruster_commands.png",
             "paths.png"):
    path = out_root / "main" / "plots" / name
    if path.exists():
        display(Image(filename=str(path)))

# %% [markdown]
# ## Comparisons: feed-forward off, double correction off, raw navigation, the paper's force measure
# Stage 3 (the arm's wrench fed forward to the thrusters) and the double correction
# (tool setpoint corrected for the vehicle's measured drift) switched off one at a time;
# the vehicle's inertial navigation (the IMU-aided filter that carries the pose
# through the navigation's 100 ms delay, for the stabiliser and the correction along
# the tool axis) replaced by the raw, delayed, noisy samples; and the force loop
# regulating the estimated force along the planned tool axis a_j, as the paper does,
# instead of the friction-cone measure (|F| / sqrt(1 + μ̂²) while sliding), which does
# not let the friction leak in where the real surface turns away from a_j.

# %%
if SHORT:
    print("comparisons skipped in the short CI run; run this notebook without "
          "UUV_DRAKE_NOTEBOOK_SHORT for them")
else:
    rows = {"baseline": m}
    for name, extra in [("no feed-forward", ["stabiliser.feedforward=false"]),
                        ("no double correction", ["arm_controller.double_correction=false"]),
                        ("raw navigation", ["navigation_filter.enabled=false",
                                            "force_estimator.vehicle_acceleration_source=none",
                                            # the hull's disturbance observer needs the INS
                                            "stabiliser.disturbance_observer_bandwidth_radps="
                                            "[0, 0, 0, 0, 0, 0]"]),
                        ("force along a_j", ["force_pid.friction_cone=false"])]:
        variant = load_scenario("barrel_cleaning", overrides + extra + ["output.recording=false"])
        rows[name] = run_scenario(variant, out_root / name.replace(" ", "_"),
                                  progress=True).metrics
    fig, ax = plt.subplots(1, 3, figsize=(14, 3.8))
    names = list(rows)
    seg_rms = [np.mean([s["rms_error_percent"] for p in r["paths"] for s in p["segments"]] or
                       [np.nan]) for r in rows.values()]
    dev = [np.nanmean([p["rms_path_deviation_mm"] or np.nan for p in r["paths"]]) for r in
           rows.values()]
    veh = [(r.get("vehicle_while_pressing") or {}).get("max_position_deviation_mm") or np.nan
           for r in rows.values()]
    ax[0].bar(names, seg_rms); ax[0].set_ylabel("force RMS error [% of setpoint]")
    ax[1].bar(names, dev); ax[1].set_ylabel("tool deviation RMS [mm]")
    ax[2].bar(names, veh); ax[2].set_ylabel("vehicle max |Δp| while pressing [mm]")
    for a in ax:
        a.tick_params(axis="x", rotation=20)
    fig.tight_layout()
