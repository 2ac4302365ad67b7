# %% [markdown]
# # 06 — Robustness: a controller model that is not the plant, sweeps on Dask, fail-safe
#
# Every controller here is built from what it *believes* (`controller_model`: relative
# errors of masses, buoyancy, added mass, drag, joint friction, rotor inertia, thruster
# gains, drawn from the seed), never from the plant's own parameters. This notebook
#
# 1. shows what barrel_cleaning's controllers believe, drawn for two seeds;
# 2. sweeps the vehicle's station keeping over the current and the thruster-gain error
#    with `uuv_drake.sweep` (a Dask cluster: the same call takes `scheduler=` to spread
#    over machines);
# 3. runs the robustness campaign of `benchmarks/robustness.py` on the short contact rig
#    (skipped in the CI's short horizon: each rig run takes minutes).

# %%
import os
import sys
from pathlib import Path

SHORT = os.environ.get("UUV_DRAKE_NOTEBOOK_SHORT") == "1"  # CI runs a short horizon
import matplotlib.pyplot as plt
import numpy as np

from uuv_drake import load_scenario, make_diagram, sweep

# %% [markdown]
# ## 1. What the controllers believe
# `draw: uniform` gives each element its own error in ±f; `scale` multiplies them all.

# %%
for seed in (4, 10):
    scenario = load_scenario("barrel_cleaning", [f"seed={seed}", "output.recording=false"])
    model = make_diagram(scenario).controller_model
    friction = model.errors["joint_coulomb_friction"]
    gains = model.errors["thruster_gain"]
    print(f"seed {seed}: Coulomb friction errors "
          + ", ".join(f"{100 * e:+.1f} %" for e in friction.values())
          + "; thruster gains " + ", ".join(f"{100 * e:+.1f} %" for e in gains.values()))

# %% [markdown]
# ## 2. A sweep: station keeping against the current and the thruster-gain error

# %%
duration = 2.0 if SHORT else 30.0
frame = sweep("hover", vary={"current.velocity_W_mps": [[0.1, 0, 0], [0.3, 0, 0]],
                             "controller_model.thruster_gain": [0.0, 0.1]},
              seeds=1 if SHORT else 4, duration_s=duration, workers=2, progress=False)
columns = ["current.velocity_W_mps", "controller_model.thruster_gain", "seed", "status",
           "vehicle.max_position_deviation_mm", "vehicle.max_attitude_deviation_deg"]
print(frame[columns].to_string(index=False))

# %%
fig, ax = plt.subplots(figsize=(6, 3.5))
for gain, group in frame.groupby("controller_model.thruster_gain"):
    ax.plot([float(str(c).strip("[]").split(",")[0]) for c in group["current.velocity_W_mps"]],
            group["vehicle.max_position_deviation_mm"], "o", label=f"thruster gain ±{gain:.0%}")
ax.set_xlabel("current [m/s]")
ax.set_ylabel("max |Δp| [mm]")
ax.legend()
ax.grid(alpha=0.3)

# %% [markdown]
# ## 3. The robustness campaign (the contact rig)
# `python benchmarks/robustness.py --rig` runs every cell; here the model-error cell on two
# seeds never used in tuning. Over 8 seeds and every cell it takes hours on two cores:
# give it a Dask scheduler (`--scheduler tcp://host:8786`).

# %%
if not SHORT:
    sys.path.insert(0, str(Path.cwd().parent / "benchmarks"))
    import robustness

    robustness.main(["--rig", "--seeds", "2", "--cells", "model_error", "--workers", "2",
                     "--out", "robustness_rig"])
    print(Path("robustness_rig/robustness.md").read_text())
