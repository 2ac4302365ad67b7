# %% [markdown]
# # 07 — The force loop, linearised: margins, bandwidth, stable region, the step
#
# `uuv-drake analyze barrel_cleaning` linearises the force loop at the pressing point
# (the tool pressing the barrel at rest with the set force) from the real diagram's own
# systems: the plant step (vehicle + arm + tool, hydrodynamics, the joint drives), the
# contact as a spring-damper measured from the hydroelastic contact, the torque observer,
# the force estimator, the force PID, the arm controller (double correction, IK, servo),
# the stabiliser and thrusters under it, and the navigation as the diagram connects it
# (uuv_drake/analysis/force_loop.py; docs/analysis.md). This notebook
#
# 1. builds the loop on the short contact rig at 60 N and reports its margins, bandwidth
#    and step response, with the Bode plot;
# 2. shows the slow mode that the controllers' friction belief makes at rest;
# 3. sweeps the contact stiffness and the navigation delay (full horizon only);
# 4. puts the nonlinear run's 60 -> 90 N step beside the linear prediction (full horizon
#    only: the rig run takes minutes).

# %%
import os

SHORT = os.environ.get("UUV_DRAKE_NOTEBOOK_SHORT") == "1"  # CI runs a short horizon
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

from uuv_drake import load_scenario
from uuv_drake.analysis import force_loop, force_loop_report

RIG = [("paths=[{name: longitudinal, kind: barrel_longitudinal, "
       "segment_forces_N: [60.0, 90.0], line_length_m: 0.10}]"),
       "trajectory.approach_standoff_m=0.02",
       "arm.initial_q_rad=[0.34, -0.689, 0.524, 0.0, 0.165, 2.80]",
       "trajectory.start_stop_ramp_s=1.0"]

# %% [markdown]
# ## 1. The loop at 60 N
# The loop is broken at the force PID's output k (the extra tool displacement along the
# approach direction); L(z) = −k_out/k_in with every other loop closed.

# %%
scenario = load_scenario("barrel_cleaning", RIG)
model = force_loop.build_force_loop_model(scenario, 60.0)
report = force_loop_report.force_loop_report(model)
print(force_loop_report.format_force_report(report))

# %%
f = report.omega / (2 * np.pi)
fig, (ax_mag, ax_phase) = plt.subplots(2, 1, sharex=True, figsize=(7, 5))
ax_mag.semilogx(f, 20 * np.log10(np.abs(report.L)))
ax_mag.axhline(0, color="k", lw=0.6)
ax_mag.axvline(report.crossover_hz, ls=":", color="C1")
ax_mag.set_ylabel("|L| [dB]")
ax_phase.semilogx(f, np.degrees(np.unwrap(np.angle(report.L))))
ax_phase.axhline(-180, color="k", lw=0.6)
ax_phase.set_ylabel("phase [deg]")
ax_phase.set_xlabel("frequency [Hz]")
ax_mag.set_title(f"PM {report.phase_margin_deg:.1f} deg, GM {report.gain_margin_dB:.1f} dB, "
                 f"bandwidth {report.bandwidth_hz:.1f} Hz")
for ax in (ax_mag, ax_phase):
    ax.grid(True, which="both", lw=0.3)

# %% [markdown]
# The response of the true contact force to a 1 N step of the set force: the arm's
# force feed-forward (J_Pᵀ F*) pushes at once, so a *step* rings on the contact mode;
# the trajectory ramps the set force instead (section 4).

# %%
s = report.step
fig, ax = plt.subplots(figsize=(7, 3))
ax.plot(s["t"], s["force"])
ax.axhline(1.0, color="k", lw=0.6)
ax.set_xlabel("time [s]")
ax.set_ylabel("true force / step")
ax.grid(alpha=0.3)

# %% [markdown]
# ## 2. The slow mode at rest
# With barrel_cleaning's controller model (seed 4) the controllers believe joint 1's
# Coulomb friction 16 % above the truth. At rest the drives' smoothed friction
# τ_c tanh(v/v_s) is linearised at its steepest slope τ_c/v_s (494 N m s/rad on joint 1):
# the arm controller's over-compensation and the torque observer's over-modelled friction
# are a negative damping, and the force estimate books the observer's share as a
# tangential contact force that the feed-forward puts on the hull. The closed loop's
# largest eigenvalue:

# %%
print(f"believed friction as drawn: max |z| = {report.spectral_radius:.5f}, "
      f"{report.dominant_mode[0]:.3f} Hz, growth {report.dominant_mode[1]:+.3f} 1/s")
if not SHORT:
    exact = force_loop.build_force_loop_model(
        load_scenario("barrel_cleaning", [*RIG, "controller_model.joint_coulomb_friction=0.0"]),
        60.0)
    radius, hz, growth = force_loop_report.dominant_mode(exact)
    print(f"friction belief exact:      max |z| = {radius:.5f}, {hz:.3f} Hz, "
          f"growth {growth:+.3f} 1/s")

# %% [markdown]
# ## 3. The stable region: contact stiffness x navigation delay
# The contact stiffness from soft fouling (0.1 x the bare barrel's) to bare steel (10 x),
# the raw navigation's delay 0.1-0.5 s (the stabiliser and the double correction along
# the tool axis read the INS, whose delay the IMU bridges: the raw navigation's reaches
# the loop through the double correction across the axis).

# %%
if not SHORT:
    from uuv_drake.analysis.force_plots import stability_figure

    for name, m in (("as believed", model), ("friction belief exact", exact)):
        analysis = force_loop_report.ForceLoopAnalysis([force_loop_report.force_loop_report(m)],
                                                force_loop_report.stability_grid(m))
        stability_figure(analysis).axes[0].set_title(f"max |z| at 60 N, {name}")

# %% [markdown]
# ## 4. The nonlinear step beside the linear prediction
# The rig run (26.5 s simulated; minutes of wall time): the true normal force from the
# plant's contact, and the linear loop at 60 N driven by the same logged set-force ramp
# (tests/test_force_loop_analysis.py checks the two agree).

# %%
if not SHORT:
    from uuv_drake.run import run_scenario

    rig = load_scenario("barrel_cleaning", [*RIG, "duration_s=26.5", "output.recording=false",
                                            "output.plots=false", "output.diagram_svg=false"])
    logs = run_scenario(rig, Path("rig_run"), progress=False).logs
    t, setpoint = logs["force_setpoint_N"][0], logs["force_setpoint_N"][1][0]
    t_contact, contact = logs["tool_contact_W"]
    normal = -np.einsum("ik,ik->k", contact[:3], contact[7:10])
    t0 = t[np.flatnonzero((setpoint[1:] > 60.01) & (setpoint[:-1] <= 60.01))[-1]]
    linear = force_loop_report.response_to_logged_setpoint(model, t, setpoint, t0, 3.0)
    fig, ax = plt.subplots(figsize=(7, 3.5))
    ax.plot(t_contact - t0, normal, label="nonlinear run: true normal force")
    ax.plot(linear["t"], linear["force"], label="linear prediction")
    ax.plot(linear["t"], linear["setpoint"], "k--", lw=0.8, label="set force")
    ax.set_xlim(-0.5, 3.0)
    ax.set_xlabel("time from the ramp's start [s]")
    ax.set_ylabel("force [N]")
    ax.legend()
    ax.grid(alpha=0.3)
