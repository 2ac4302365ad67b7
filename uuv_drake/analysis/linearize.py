"""Linearised hover loop: closed-loop eigenvalues and per-DOF stability margins.

The full diagram is multi-rate (plant and hydrodynamics at the plant step h,
stabiliser at 100 Hz, navigation at 10 Hz with a ring-buffer delay) and holds
Python systems without AutoDiff, so Drake's ``Linearize`` cannot take it whole.
The loop is therefore assembled from linearised parts (a documented reduced
model), all at the stabiliser period T_s:

1. **Plant side** (MultibodyPlant + hydrodynamics + a vector wrench input on the
   hull, about the CB in V): its discrete step x⁺ = f(x, w) is linearised about
   station keeping (no current, trim wrench) with Drake's ``Linearize`` when
   every system in it supports AutoDiff, otherwise by central finite
   differences of ``EvalUniquePeriodicDiscreteUpdate`` (what ``Linearize``
   computes, by another route). The quaternion's scalar part is dropped (a
   decoupled unit-norm direction). The step is lifted to T_s with the wrench
   held: A_s = A^N, B_s = Σ A^j B, N = T_s/h.
2. **Thrusters**: a first-order lag ``actuator_time_constant_s`` on the wrench;
   allocation and the thrust curve are identity in the linear region (the loop
   is broken at the wrench command, upstream of them).
3. **Navigation**: the pose/velocity measurement of the Navigation system,
   differentiated w.r.t. the plant state, then a pure delay of
   D = round((delay_s + T_nav/2)/T_s) stabiliser periods: the 10 Hz
   sample-and-hold is replaced by its mean age T_nav/2 (an LTI approximation of
   a periodically time-varying element). Where the scenario's INS feeds the
   stabiliser, the measurement is the INS's: the true pose at the IMU's rate, no
   delay (:func:`stabiliser_measurement`).
4. **Stabiliser**: its own discrete update (integral and latched wrench),
   differentiated w.r.t. its state and inputs, so the analysed arithmetic is the
   simulated arithmetic.

Margins of DOF i: the loop is broken at wrench command i (other DOFs closed);
L_i(z) = −(stabiliser output i)/(injected command i), evaluated on a log grid
up to Nyquist from the parts' frequency responses C (zI − A)⁻¹ B, the delay
z⁻ᴰ and the MIMO loop algebra (scipy.signal's SISO ``dfreqresp`` converts a
~200-state loop to a transfer function, which is ill-conditioned and gave
meaningless margins). The gain margin is the upper one (phase crossings above
the gain crossover); the integral action makes the translational loops
conditionally stable at very low frequency, which a lower margin would show.

The plant side of ``uuv-drake analyze`` is the real scene
(:func:`~uuv_drake.analysis.plant_side.build_scene_plant_side`): vehicle + PUMA arm +
tool from ``add_scene``, ``HydrodynamicForces`` on every hydro body (its velocity memory
for the lagged residual added mass is part of the linearised state), the arm held by the
plant's joint PD, the gains from ``effective_vehicle_inertia_V`` and the trim from
``restoring_wrench_V`` exactly as ``make_diagram`` builds them. A minimal rigid vehicle
(:func:`~uuv_drake.analysis.plant_side.build_minimal_plant_side`) remains for fast unit
tests of the controller arithmetic; the report says which was used.

Modules: the plant sides in :mod:`~uuv_drake.analysis.plant_side`, the linearised parts
in :mod:`~uuv_drake.analysis.linear_parts`, frequency responses and margins in
:mod:`~uuv_drake.analysis.frequency`; this one assembles the loop and reports.
"""

import dataclasses
import math

import numpy as np

from uuv_drake.analysis.frequency import (
    closed_loop_bandwidth_hz,
    finite_or_none,
    frequency_response,
    plant_with_lag,
    stability_margins,
)
from uuv_drake.analysis.linear_parts import (
    MEASUREMENT_SIZE,
    linearize_plant_side,
    linearize_stabiliser,
)
from uuv_drake.analysis.plant_side import PlantSide, build_scene_plant_side
from uuv_drake.control.allocation import WRENCH_SIZE, ThrustAllocator
from uuv_drake.control.navigation import NavigationConfig
from uuv_drake.control.stabiliser import StabiliserConfig, VehicleStabiliser

DOF_NAMES = ("roll", "pitch", "yaw", "x", "y", "z")
"""The six DOFs in Drake order (rotations first)."""

__all__ = [
    "DOF_NAMES",
    "HoverLinearization",
    "analyze_main",
    "format_report",
    "linearize_hover",
    "linearize_loop",
]


@dataclasses.dataclass
class HoverLinearization:
    """Result of :func:`linearize_loop`."""

    period_s: float
    eigenvalues_z: np.ndarray
    """Closed-loop eigenvalues of the discrete loop at period_s."""
    phase_margin_deg: np.ndarray
    """Per DOF (Drake order); inf where |L| never crosses 1."""
    gain_margin_dB: np.ndarray
    """Per DOF; inf where the phase never crosses −180°."""
    crossover_radps: np.ndarray
    """Gain crossover frequency per DOF [rad/s] (nan where none)."""
    delay_samples: int
    plant_description: str
    method: str
    bandwidth_hz: np.ndarray = dataclasses.field(default_factory=lambda: np.full(6, np.nan))
    """Per DOF: the −3 dB frequency of L/(1 + L), the loop broken at that DOF [Hz]."""

    @property
    def spectral_radius(self) -> float:
        return float(np.abs(self.eigenvalues_z).max())

    @property
    def stable(self) -> bool:
        return self.spectral_radius < 1.0

    def continuous_eigenvalues(self) -> np.ndarray:
        """s = ln(z)/T_s of the nonzero eigenvalues (the delay line's z = 0 has none)."""
        z = self.eigenvalues_z[np.abs(self.eigenvalues_z) > 1e-12]
        return np.log(z.astype(complex)) / self.period_s


def linearize_loop(
    side: PlantSide,
    navigation: NavigationConfig,
    stabiliser: StabiliserConfig,
    actuator_time_constant_s: float = 0.0,
    frequency_points: int = 4000,
) -> HoverLinearization:
    """Assemble and analyse the reduced linear hover loop (see the module docstring)."""
    A, B, C_meas, h, method = linearize_plant_side(side)
    T_s = 1.0 / stabiliser.update_rate_hz
    steps = round(T_s / h)
    A_s = np.linalg.matrix_power(A, steps)
    B_s = sum(np.linalg.matrix_power(A, j) for j in range(steps)) @ B
    n_p = A_s.shape[0]

    allocator = ThrustAllocator(np.eye(WRENCH_SIZE), -np.inf, np.inf, stabiliser.allocation)
    ctrl = VehicleStabiliser(stabiliser, allocator, side.inertia_V)
    Ac, Bc, Cc = linearize_stabiliser(ctrl)
    n_c = Ac.shape[0]
    delay = round((navigation.delay_s + 0.5 / navigation.update_rate_hz) / T_s)
    n_t = WRENCH_SIZE if actuator_time_constant_s > 0.0 else 0
    lag = math.exp(-T_s / actuator_time_constant_s) if n_t else 0.0
    n_d = MEASUREMENT_SIZE * delay
    n = n_p + n_t + n_d + n_c
    ip, it, idl, ic = 0, n_p, n_p + n_t, n_p + n_t + n_d

    def loop(selection: np.ndarray):
        """A, B_inj, C_out with u_cmd = diag(selection) · u_ctrl + injected."""
        M = np.zeros((n, n))
        M[ip:it, ip:it] = A_s
        S = np.diag(selection)
        # Command into the plant (through the thruster lag when there is one).
        if n_t:
            M[ip:it, it:idl] = B_s
            M[it:idl, it:idl] = lag * np.eye(WRENCH_SIZE)
            M[it:idl, ic:] = (1 - lag) * S @ Cc
            inj_rows = slice(it, idl)
            inj_gain = 1 - lag
        else:
            M[ip:it, ic:] = B_s @ S @ Cc
            inj_rows = slice(ip, it)
            inj_gain = None
        # Measurement through the delay line.
        if delay:
            M[idl:idl + MEASUREMENT_SIZE, ip:it] = C_meas
            for k in range(1, delay):
                rows = slice(idl + k * MEASUREMENT_SIZE, idl + (k + 1) * MEASUREMENT_SIZE)
                cols = slice(idl + (k - 1) * MEASUREMENT_SIZE, idl + k * MEASUREMENT_SIZE)
                M[rows, cols] = np.eye(MEASUREMENT_SIZE)
            M[ic:, idl + (delay - 1) * MEASUREMENT_SIZE:idl + n_d] = Bc
        else:
            M[ic:, ip:it] = Bc @ C_meas
        M[ic:, ic:] = Ac
        B_inj = np.zeros((n, WRENCH_SIZE))
        B_inj[inj_rows] = inj_gain * np.eye(WRENCH_SIZE) if n_t else B_s
        C_out = np.zeros((WRENCH_SIZE, n))
        C_out[:, ic:] = Cc
        return M, B_inj, C_out

    A_cl, _, _ = loop(np.ones(WRENCH_SIZE))
    eigenvalues = np.linalg.eigvals(A_cl)

    # Frequency responses of the parts: plant (+ lag) u -> m, delay z^-D, controller m -> u.
    A_pt, B_pt, C_pt = plant_with_lag(A_s, B_s, C_meas, lag, n_t)
    nyquist = math.pi / T_s
    omega = np.logspace(-3, math.log10(nyquist * 0.999), frequency_points)
    z = np.exp(1j * omega * T_s)
    P = frequency_response(A_pt, B_pt, C_pt, z)          # (F, 12, 6)
    K = frequency_response(Ac, Bc, Cc, z)                # (F, 6, 12)
    G = K @ (z[:, None, None] ** -delay * P)              # u_ctrl = G u_cmd, (F, 6, 6)
    pm = np.full(WRENCH_SIZE, np.inf)
    gm = np.full(WRENCH_SIZE, np.inf)
    wc = np.full(WRENCH_SIZE, np.nan)
    bandwidth = np.full(WRENCH_SIZE, np.nan)
    identity = np.eye(WRENCH_SIZE)
    for i in range(WRENCH_SIZE):
        # Loop i broken: u_cmd = S u_ctrl + e_i d  =>  u_ctrl = (I − G S)⁻¹ G e_i d.
        S = identity.copy()
        S[i, i] = 0.0
        closed = np.linalg.solve(identity - G @ S, G[:, :, i:i + 1])
        pm[i], gm[i], wc[i] = stability_margins(omega, -closed[:, i, 0])
        bandwidth[i] = closed_loop_bandwidth_hz(omega, -closed[:, i, 0])
    return HoverLinearization(T_s, eigenvalues, pm, gm, wc, delay, side.description, method,
                              bandwidth)


# ----------------------------------------------------------------------------------------
# Scenario entry points.


def linearize_hover(scenario, plant_side: PlantSide | None = None) -> HoverLinearization:
    """Linearise the closed hover loop of ``scenario`` (no current) about station keeping,
    on the real scene (:func:`~uuv_drake.analysis.plant_side.build_scene_plant_side`)
    unless ``plant_side`` is given."""
    side = plant_side if plant_side is not None else build_scene_plant_side(scenario)
    return linearize_loop(side, stabiliser_measurement(scenario), scenario.stabiliser,
                          float(scenario.thrusters.time_constant_s))


def stabiliser_measurement(scenario) -> NavigationConfig:
    """What the stabiliser's pose and velocity come from, as the loop's measurement: the
    raw navigation (sampled, delayed), or, where the scenario's INS feeds the stabiliser
    (``navigation_filter.enabled`` and ``feed_stabiliser``), the INS: the IMU carries its
    estimate through the navigation's delay to the present, and its error (the IMU's noise
    and bias, corrected by each sample) is not driven by the loop's signals, so in the
    loop it is the true pose at the IMU's rate, no delay (the force loop models it so too).
    """
    nav_filter = scenario.navigation_filter
    if nav_filter.enabled and nav_filter.feed_stabiliser and nav_filter.imu:
        return dataclasses.replace(scenario.navigation, delay_s=0.0,
                                   update_rate_hz=1.0 / nav_filter.imu_period_s)
    return scenario.navigation


def format_report(report: HoverLinearization) -> str:
    """The eigenvalue summary and the per-DOF margin table, as text."""
    s = report.continuous_eigenvalues()
    slow = s[np.argsort(-s.real)][:6]
    lines = [
        f"hover loop: {report.plant_description}; plant linearised by {report.method}",
        (f"stabiliser period {report.period_s * 1e3:.1f} ms, navigation delay modelled as "
         f"{report.delay_samples} periods"),
        (f"closed loop: {report.eigenvalues_z.size} eigenvalues, max |z| = "
         f"{report.spectral_radius:.5f} -> {'STABLE' if report.stable else 'UNSTABLE'}"),
        "slowest continuous equivalents s = ln(z)/T [1/s]: "
        + ", ".join(f"{v.real:.3f}{v.imag:+.3f}j" for v in slow),
        "",
        f"{'DOF':<6} {'phase margin [deg]':>19} {'gain margin [dB]':>17} {'crossover [rad/s]':>18}",
    ]
    for i, name in enumerate(DOF_NAMES):
        lines.append(f"{name:<6} {report.phase_margin_deg[i]:>19.1f} "
                     f"{report.gain_margin_dB[i]:>17.1f} {report.crossover_radps[i]:>18.3f}")
    return "\n".join(lines)


def loop_entries(report: HoverLinearization) -> list[dict]:
    """The hover loops as ``analyze --json`` lists them: one entry per DOF."""
    return [{"name": f"vehicle_{name}",
             "phase_margin_deg": finite_or_none(report.phase_margin_deg[i]),
             "gain_margin_db": finite_or_none(report.gain_margin_dB[i]),
             "bandwidth_hz": finite_or_none(report.bandwidth_hz[i]),
             "crossover_hz": finite_or_none(report.crossover_radps[i] / (2 * math.pi))}
            for i, name in enumerate(DOF_NAMES)]


def analyze_main(scenario_name: str, overrides, as_json: bool = False,
                 plots_dir=None, sweep: bool = False) -> int:
    """Body of ``uuv-drake analyze SCENARIO``: print the report (or one JSON document);
    0 if every loop is stable, 1 if not. A scenario with the arm's force control
    (stage ``arm_control``) gets the force loop at each of its paths' set forces too
    (:mod:`uuv_drake.analysis.force_loop`): with ``sweep`` its stability over contact
    stiffness x navigation delay; its Bode and step plots (and the stable region) go
    into ``plots_dir`` (default ``out/<scenario>-analysis/``)."""
    import json
    from pathlib import Path

    from uuv_drake.scenarios import load_scenario

    scenario = load_scenario(scenario_name, list(overrides))
    report = linearize_hover(scenario)
    loops, texts, stable = [], [], report.stable
    written = []
    if "arm_control" in scenario.stages:
        from uuv_drake.analysis.force_loop_report import analyze_force_loops
        from uuv_drake.analysis.force_plots import write_force_plots

        force = analyze_force_loops(scenario, sweep=sweep)
        loops += force.entries()
        texts += force.texts()
        stable = stable and force.stable
        directory = Path(plots_dir) if plots_dir is not None else (
            Path("out") / f"{scenario.name}-analysis")
        written = write_force_plots(force, directory)
    loops += loop_entries(report)
    if as_json:
        document = {"scenario": scenario.name, "stable": bool(stable), "loops": loops}
        if written:
            document["plots"] = [str(path) for path in written]
        print(json.dumps(document, allow_nan=False))
        return 0 if stable else 1
    for text in texts:
        print(text)
        print()
    print(format_report(report))
    for path in written:
        print(f"wrote {path}")
    nav_filter = scenario.navigation_filter
    if nav_filter.enabled and nav_filter.feed_stabiliser and nav_filter.imu:
        print("note: the hover loops above read the scenario's INS (navigation_filter), "
              "modelled as the true pose at the IMU's rate, as the force loop models it; "
              "the raw navigation's delay does not enter them")
    return 0 if stable else 1
