# %% [markdown]
# # 02 — Station keeping: current, the arm's push, feed-forward, stability margins
#
# Stage 3 of the paper's position–force method: the vehicle holds its pose from delayed
# (100 ms), noisy, 10 Hz navigation while the arm pushes on an object, and the wrench the
# arm puts on the vehicle is cancelled open-loop through the thrusters.
#
# 1. `hover`: station keeping in a 0.2 m/s current.
# 2. `hover_disturbed`: a 90 N push at the arm mount, with and without the feed-forward
#    (and with the feed-forward but without its rotor-lag lead).
# 3. The linearised closed loop of the real vehicle + arm: eigenvalues and per-DOF margins.

# %%
import os

SHORT = os.environ.get("UUV_DRAKE_NOTEBOOK_SHORT") == "1"  # CI runs a short horizon
import matplotlib.pyplot as plt
import numpy as np
from pydrake.math import RollPitchYaw

from uuv_drake import make_diagram
from uuv_drake.analysis.linearize import DOF_NAMES, format_report, linearize_hover
from uuv_drake.metrics import collect_logs, vehicle_deviation, vehicle_poses
from uuv_drake.run import simulate
from uuv_drake.scenarios import load_scenario


def run(name, overrides=()):
    """Build and simulate a scenario; returns (diagram, scenario, logs, wall_s)."""
    scenario = load_scenario(name, ["output.recording=false", *overrides])
    diagram = make_diagram(scenario)
    simulator, wall_s = simulate(diagram, scenario, progress=False)
    return diagram, scenario, collect_logs(diagram, simulator.get_context()), wall_s


def displacement(diagram, scenario, logs):
    """t, Δp of the hull from its station in W [mm] (3, K), roll/pitch/yaw deviation [deg]."""
    t, poses = vehicle_poses(diagram, logs)
    X_WS = scenario.vehicle.X_WV_station()
    dp = np.array([X.translation() - X_WS.translation() for X in poses]).T * 1e3
    rpy = np.array([RollPitchYaw(X_WS.rotation().inverse() @ X.rotation()).vector()
                    for X in poses]).T
    return t, dp, np.degrees(rpy)


def window_maxima(diagram, scenario, logs, start_s, end_s=np.inf):
    """max |Δp| [mm] and max attitude deviation [deg] over start_s ≤ t ≤ end_s."""
    t, dp, dtheta = vehicle_deviation(diagram, scenario, logs)
    sel = (t >= start_s) & (t <= end_s)
    return 1e3 * dp[sel].max(), np.degrees(dtheta[sel].max())


# %% [markdown]
# ## 1. Hover in a 0.2 m/s current
# The current starts at full speed at t = 0, so the first seconds are the transient of
# the integral action taking over the drag (≈ 60 N in surge); the target is for the
# station keeping after it: |Δp| ≤ 10 mm and attitude ≤ 0.5°. What is left then is the
# navigation noise (σ = 2 mm, 0.1°) seen through the loop.

# %%
hover_s = 12.0 if SHORT else 60.0
diagram, scenario, logs, wall_s = run("hover", [f"duration_s={hover_s}"])
transient_s = min(scenario.output.transient_s, hover_s / 2)
t, dp, rpy = displacement(diagram, scenario, logs)
p_max, a_max = window_maxima(diagram, scenario, logs, transient_s)
print(f"{hover_s:.0f} s simulated in {wall_s:.1f} s"
      + (" (short run: the current's transient is not over yet)" if SHORT else ""))
print(f"after t = {transient_s:.0f} s: max |Δp| = {p_max:.2f} mm (target ≤ 10), "
      f"max attitude = {a_max:.3f}° (target ≤ 0.5)")

t_thrust, thrust = logs["thrust_N"]
fig, axes = plt.subplots(3, 1, figsize=(9, 8), sharex=True)
for k, name in enumerate("xyz"):
    axes[0].plot(t, dp[k], label=f"Δ{name}")
axes[0].set_ylabel("position [mm]")
for k, name in enumerate(("roll", "pitch", "yaw")):
    axes[1].plot(t, rpy[k], label=name)
axes[1].set_ylabel("attitude [deg]")
for k in range(thrust.shape[0]):
    axes[2].plot(t_thrust, thrust[k], label=f"T{k + 1}")
axes[2].set_ylabel("thrust [N]")
axes[2].set_xlabel("t [s]")
for ax in axes:
    ax.axvline(transient_s, color="k", ls=":", lw=1)
    ax.grid(alpha=0.3)
    ax.legend(loc="upper right", ncol=3, fontsize=8)
fig.suptitle("hover in a 0.2 m/s current (dotted: end of the transient window)")
fig.tight_layout()

# %% [markdown]
# ## 2. A 90 N push at the arm mount, with and without feed-forward
# The disturbance stands in for the arm pressing on an object: 90 N upward on the vehicle
# at the arm mount (0.4 m forward of and 0.42 m below the centre of buoyancy, so also
# −36 N·m in pitch), cosine-ramped in 0.5 s, held, released. Three runs:
#
# * **feed-forward** — the stabiliser subtracts the known wrench, with a lead that
#   cancels the rotors' 0.1 s lag (``stabiliser.feedforward_rotor_lead``);
# * **feed-forward, no lead** — the same without the lead: the thrust follows the push
#   0.1 s late, and the vehicle feels the difference while the push ramps;
# * **no feed-forward** — the pose loop alone has to find the 90 N through its
#   integral action.
#
# The targets (issue 3): with feed-forward ≤ 5 mm and ≤ 0.3° while the push acts,
# without it at least 5× worse. The short (CI) version pushes for 3 s in still water
# (the current's start-up transient would take longer than the whole short run).

# %%
if SHORT:
    push = ["duration_s=10", "disturbance.start_s=4", "disturbance.duration_s=3",
            "current.velocity_W_mps=[0,0,0]"]
else:
    push = []
variants = {
    "feed-forward": [],
    "feed-forward, no lead": ["stabiliser.feedforward_rotor_lead=false"],
    "no feed-forward": ["stabiliser.feedforward=false"],
}
runs = {}
for label, overrides in variants.items():
    runs[label] = run("hover_disturbed", push + overrides)
d, sc, _, _ = runs["feed-forward"]
c = sc.disturbance
push_window = (c.start_s, c.start_s + c.duration_s + c.ramp_s)
before_window = (max(c.start_s - 5.0, 0.0), c.start_s)
print(f"push on {push_window[0]:.1f}–{push_window[1]:.1f} s; force {c.force_V_N} N at {c.frame_name}")
print(f"{'run':<24} {'max |Δp| [mm]':>14} {'max att [deg]':>14}   (5 s before the push)")
results = {}
for label, (d, sc, lg, wall) in runs.items():
    results[label] = window_maxima(d, sc, lg, *push_window)
    before = window_maxima(d, sc, lg, *before_window)
    print(f"{label:<24} {results[label][0]:>14.2f} {results[label][1]:>14.3f}   "
          f"({before[0]:.2f} mm, {before[1]:.3f}°)")
ff, off = results["feed-forward"], results["no feed-forward"]
print(f"without / with feed-forward: position {off[0] / ff[0]:.0f}x, attitude {off[1] / ff[1]:.0f}x "
      "(target ≥ 5x)")

# %%
fig, axes = plt.subplots(4, 1, figsize=(9, 11), sharex=True)
for label, (d, sc, lg, _) in runs.items():
    t, dp, rpy = displacement(d, sc, lg)
    axes[0].plot(t, dp[2], label=label)
    axes[1].plot(t, rpy[1], label=label)
    t_w, w = lg["wrench_command_V"]
    axes[2].plot(t_w, w[5], label=label)
    t_T, T = lg["thrust_N"]
    axes[3].plot(t_T, T[3:].sum(axis=0), label=label)
t_d, w_d = runs["feed-forward"][2]["disturbance_wrench_C"]
t_w, w = runs["feed-forward"][2]["wrench_command_V"]
trim = w[5, (t_w >= before_window[0]) & (t_w < before_window[1])].mean()
axes[2].plot(t_d, trim - w_d[5], "k--", lw=1, label="command before the push − push")
t_T, T = runs["feed-forward"][2]["thrust_N"]
trim = T[3:, (t_T >= before_window[0]) & (t_T < before_window[1])].sum(axis=0).mean()
axes[3].plot(t_d, trim - w_d[5], "k--", lw=1, label="thrust before the push − push")
axes[0].set_ylabel("Δz [mm]")
axes[1].set_ylabel("pitch [deg]")
axes[2].set_ylabel("commanded heave force [N]")
axes[3].set_ylabel("T4 + T5 + T6 [N]")
axes[3].set_xlabel("t [s]")
for ax in axes:
    for edge in push_window:
        ax.axvline(edge, color="k", ls=":", lw=1)
    ax.grid(alpha=0.3)
    ax.legend(loc="best", fontsize=8)
fig.suptitle("hover_disturbed: heave and pitch under the 90 N push (dotted: push window)")
fig.tight_layout()

# %%
# A close look at the switch-on: the lead makes the vertical thrusters' actual thrust
# follow the push instead of lagging it by the rotor time constant.
fig, ax = plt.subplots(figsize=(9, 3.5))
zoom = (c.start_s - 0.3, c.start_s + c.ramp_s + 0.7)
for label in ("feed-forward", "feed-forward, no lead"):
    t_T, T = runs[label][2]["thrust_N"]
    sel = (t_T >= zoom[0]) & (t_T <= zoom[1])
    ax.plot(t_T[sel], T[3:, sel].sum(axis=0) - T[3:, sel][:, 0].sum(), label=label)
sel = (t_d >= zoom[0]) & (t_d <= zoom[1])
ax.plot(t_d[sel], -w_d[5, sel], "k--", lw=1, label="− push")
ax.set_xlabel("t [s]")
ax.set_ylabel("change of T4 + T5 + T6 [N]")
ax.grid(alpha=0.3)
ax.legend()

# %% [markdown]
# ## 3. The linearised hover loop of the real vehicle + arm
# `linearize_hover` linearises the real scene (vehicle + PUMA arm + tool, hydrodynamics of
# every body, arm held by its joint PD) about station keeping in still water by central
# differences of the plant + hydrodynamics step, lifts it to the 100 Hz stabiliser period,
# and closes the loop through the thrusters' first-order lag, the navigation delay
# (100 ms + half the 10 Hz sample period) and the stabiliser's own linearised update.
# Margins per DOF: the loop broken at that DOF's wrench command, the other five closed.
# This is what `uuv-drake analyze hover` prints.

# %%
report = linearize_hover(load_scenario("hover"))
print(format_report(report))

# %%
s = report.continuous_eigenvalues()
fig, axes = plt.subplots(1, 2, figsize=(10, 4))
axes[0].scatter(s.real, s.imag, s=8)
axes[0].set_xlim(-6, 0.5)
axes[0].set_ylim(-6, 6)
axes[0].axvline(0, color="k", lw=1)
axes[0].set_xlabel("Re s [1/s]")
axes[0].set_ylabel("Im s [rad/s]")
axes[0].set_title("closed-loop poles s = ln(z)/T (slow region)")
axes[0].grid(alpha=0.3)
x = np.arange(len(DOF_NAMES))
axes[1].bar(x - 0.2, report.phase_margin_deg, width=0.4, label="phase margin [deg]")
axes[1].bar(x + 0.2, report.gain_margin_dB, width=0.4, label="gain margin [dB]")
axes[1].axhline(45, color="r", ls="--", lw=1, label="45° target")
axes[1].set_xticks(x, DOF_NAMES)
axes[1].legend(fontsize=8)
axes[1].set_title("per-DOF margins at the default gains")
fig.tight_layout()
