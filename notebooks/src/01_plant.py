# %% [markdown]
# # 01 — The plant: vehicle + PUMA arm + hydrodynamics + thrusters
#
# Builds the hover diagram, shows it in Meshcat, and checks two responses against
# what the parameters predict: a free roll decay (period from the metacentric
# restoring moment and the roll inertia with added mass) and a surge thrust step
# (initial acceleration F/(m + M_A) and terminal speed from the damping).

# %%
import os

SHORT = os.environ.get("UUV_DRAKE_NOTEBOOK_SHORT") == "1"  # CI runs a short horizon
import matplotlib.pyplot as plt
import numpy as np
from pydrake.geometry import StartMeshcat

from uuv_drake.plant.statics import effective_vehicle_inertia_V, restoring_wrench_V
from uuv_drake.metrics import collect_logs, vehicle_poses
from uuv_drake.run import simulate
from uuv_drake.scenarios import load_scenario
from uuv_drake import make_diagram

meshcat = StartMeshcat()

# %% [markdown]
# ## The diagram in Meshcat
# `hover_open_loop`: constant thruster trim, arm held by the plant's joint PD, 0.2 m/s current.

# %%
scenario = load_scenario("hover_open_loop", ["duration_s=2" if SHORT else "duration_s=10"])
diagram = make_diagram(scenario, meshcat=meshcat)
simulator, wall_s = simulate(diagram, scenario, progress=False, meshcat=meshcat)
print(f"{scenario.duration_s} s simulated in {wall_s:.1f} s; open {meshcat.web_url()}")

# %% [markdown]
# ## Free roll decay from 20°
# Expected small-angle period T = 2π √(I_xx,eff / K_φ) with K_φ the restoring moment per
# radian of the whole vehicle + arm (computed from the same weight/buoyancy model at a
# small roll), I_xx,eff the roll inertia about the CB including added mass. Damping
# stretches the period slightly: T_d = T / √(1 − ζ²).

# %%
duration = 8.0 if SHORT else 30.0
roll0 = np.radians(20.0)
# The thruster trim is the one for the upright station pose, so the vehicle is
# released 20° off its equilibrium.
decay = load_scenario("hover_open_loop", [f"duration_s={duration}", "current.velocity_W_mps=[0,0,0]",
                                          f"vehicle.initial_rpy_W_rad=[{roll0},0,0]",
                                          "vehicle.station_rpy_W_rad=[0,0,0]"])
d = make_diagram(decay)
sim, _ = simulate(d, decay, progress=False)
logs = collect_logs(d, sim.get_context())
t, poses = vehicle_poses(d, logs)
from pydrake.math import RollPitchYaw
roll = np.array([RollPitchYaw(X.rotation()).roll_angle() for X in poses])
roll -= np.mean(roll[len(roll) // 2:])  # about the (slightly offset) equilibrium

from pydrake.math import RigidTransform
dl = make_diagram(load_scenario("hover_open_loop"))
hydro = dl.GetSubsystemByName("hydrodynamics")
dphi = 0.01
K_phi = -(restoring_wrench_V(dl.scene, hydro, RigidTransform(RollPitchYaw(dphi, 0, 0), [0, 0, 0]))[0]
          - restoring_wrench_V(dl.scene, hydro, RigidTransform())[0]) / dphi
I_eff = effective_vehicle_inertia_V(dl.scene)[0]
T_expected = 2 * np.pi * np.sqrt(I_eff / K_phi)
crossings = t[1:][(np.sign(roll[1:]) != np.sign(roll[:-1]))]
T_measured = 2 * np.mean(np.diff(crossings)) if len(crossings) > 2 else float("nan")
print(f"K_phi = {K_phi:.1f} N m/rad, I_xx,eff = {I_eff:.1f} kg m^2")
print(f"expected undamped period {T_expected:.2f} s, measured {T_measured:.2f} s")
plt.figure(figsize=(8, 3))
plt.plot(t, np.degrees(roll), label="simulated (about equilibrium)")
plt.plot(t, 20 * np.cos(2 * np.pi * t / T_expected), "--", label="undamped, expected period")
plt.xlabel("t [s]"); plt.ylabel("roll [deg]"); plt.legend(); plt.grid(alpha=0.3)

# %% [markdown]
# ## Surge thrust step
# Both surge thrusters step to +50 N at t = 0 (on top of the trim). Expected initial
# acceleration a₀ = F / m_eff (m_eff: vehicle + arm + added mass in surge) and terminal
# speed where F = D_l u + D_q u².

# %%
from pydrake.systems.framework import DiagramBuilder  # noqa: F401

step_s = 5.0 if SHORT else 40.0
F = 100.0
step = load_scenario("hover_open_loop", [f"duration_s={step_s}", "current.velocity_W_mps=[0,0,0]"])
ds = make_diagram(step)
from uuv_drake.plant.thrusters import rotor_speed_for_thrust, thrust_from_rotor_speed
trim = ds.GetSubsystemByName("thrust_trim")
n_trim = trim.get_source_value(trim.CreateDefaultContext()).get_value()
T = thrust_from_rotor_speed(n_trim, step.thrusters)
T[:2] += F / 2
trim.get_mutable_source_value(trim.CreateDefaultContext())  # (the source is rebuilt below)
from pydrake.systems.analysis import Simulator
sim = Simulator(ds)
ctx = sim.get_mutable_context()
trim.get_mutable_source_value(trim.GetMyMutableContextFromRoot(ctx)).set_value(
    rotor_speed_for_thrust(T, step.thrusters))
sim.AdvanceTo(step_s)
logs = collect_logs(ds, sim.get_context())
t, poses = vehicle_poses(ds, logs)
x = np.array([X.translation()[0] for X in poses])
u = np.gradient(x, t)
# Independent 1-DOF prediction with the logged thrust (rotor lag included): m u' = F(t) - D_l u - D_q u|u|
t_T, thrust = logs["thrust_N"]
F_t = thrust[0] + thrust[1] - (thrust[0, 0] + thrust[1, 0])
m_eff = effective_vehicle_inertia_V(ds.scene)[3]
hp = ds.scene.hydro_model.bodies[0]
Dl, Dq = hp.linear_damping[0], hp.quadratic_damping[0]
u_terminal = (-Dl + np.sqrt(Dl**2 + 4 * Dq * F)) / (2 * Dq)
from scipy.integrate import solve_ivp
pred = solve_ivp(lambda tt, uu: (np.interp(tt, t_T, F_t) - Dl * uu - Dq * uu * abs(uu)) / m_eff,
                 (0, step_s), [0.0], t_eval=t, max_step=0.01)
print(f"m_eff = {m_eff:.0f} kg (vehicle + arm + added mass in surge)")
print(f"speed at 1 s: simulated {np.interp(1.0, t, u):.4f} m/s, 1-DOF prediction {np.interp(1.0, t, pred.y[0]):.4f} m/s")
print(f"at {step_s:.0f} s: simulated {u[-1]:.3f} m/s, 1-DOF prediction {pred.y[0][-1]:.3f} m/s; terminal {u_terminal:.3f} m/s")
plt.figure(figsize=(8, 3))
plt.plot(t, u, label="surge speed (plant)")
plt.plot(t, pred.y[0], "--", label="1-DOF prediction (vehicle damping, logged thrust)")
plt.axhline(u_terminal, ls="--", color="k", label="terminal (vehicle damping only)")
plt.xlabel("t [s]"); plt.ylabel("u [m/s]"); plt.legend(); plt.grid(alpha=0.3)
