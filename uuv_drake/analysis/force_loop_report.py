"""The force loop's figures from its linear model (:mod:`uuv_drake.analysis.force_loop`):
open-loop response, margins and bandwidth, step responses, the stable region over contact
stiffness and navigation delay, the text and JSON report of ``uuv-drake analyze``."""

import dataclasses
import math

import numpy as np

from uuv_drake.analysis.force_loop import ForceLoopModel, build_force_loop_model
from uuv_drake.analysis.frequency import (
    closed_loop_bandwidth_hz,
    finite_or_none,
    frequency_response,
    stability_margins,
)
from uuv_drake.analysis.press_side import build_press_side

__all__ = [
    "ForceLoopAnalysis",
    "ForceLoopReport",
    "analyze_force_loops",
    "force_loop_entries",
    "force_loop_report",
    "format_force_report",
    "response_to_logged_setpoint",
    "stability_grid",
]


@dataclasses.dataclass
class ForceLoopReport:
    """Margins, bandwidth and closed-loop figures of the force loop at one point."""

    force_N: float
    phase_margin_deg: float
    gain_margin_dB: float
    crossover_hz: float
    bandwidth_hz: float
    spectral_radius: float
    stiffness_N_per_m: float
    damping_Ns_per_m: float
    delay_cycles: int
    period_s: float
    omega: np.ndarray
    L: np.ndarray
    step: dict
    """t [s], force [N] (the true force's change for a unit-normalised setpoint step)."""
    dominant_mode: tuple = (math.nan, math.nan)
    """The closed loop's eigenvalue of largest |z| as (frequency [Hz], growth rate
    Re ln(z)/T [1/s]; > 0 grows)."""

    @property
    def stable(self) -> bool:
        return self.spectral_radius < 1.0


def open_loop_response(model: ForceLoopModel, omega: np.ndarray, stiffness_scale=1.0,
                       delay_s=None) -> np.ndarray:
    """L(e^{jωT}) = −k_out/k_in, the loop broken at k."""
    M, _, Bk, out = model.assemble(stiffness_scale, delay_s, closed=False)
    z = np.exp(1j * omega * model.period_s)
    G = frequency_response(M, Bk, out["k"][None, :], z)[:, 0, 0]
    return -z * G


def spectral_radius(model: ForceLoopModel, stiffness_scale=1.0, delay_s=None) -> float:
    M, _, _, _ = model.assemble(stiffness_scale, delay_s, closed=True)
    return float(np.abs(np.linalg.eigvals(M)).max())


def dominant_mode(model: ForceLoopModel, stiffness_scale=1.0, delay_s=None
                  ) -> tuple[float, float, float]:
    """(max |z|, frequency [Hz], growth rate [1/s]) of the closed loop's eigenvalue of
    largest magnitude."""
    M, _, _, _ = model.assemble(stiffness_scale, delay_s, closed=True)
    z = np.linalg.eigvals(M)
    zk = complex(z[np.argmax(np.abs(z))])
    s = np.log(zk) / model.period_s
    return abs(zk), abs(s.imag) / (2 * math.pi), s.real


def step_response(model: ForceLoopModel, setpoint: np.ndarray, stiffness_scale=1.0,
                  delay_s=None) -> dict:
    """The closed loop's response to the set force's change ``setpoint`` (one value a
    cycle) [N]: the true contact force's and the estimate's change [N]."""
    M, N, _, out = model.assemble(stiffness_scale, delay_s, closed=True)
    x = np.zeros(M.shape[0])
    force, estimate = [], []
    for r in setpoint:
        x = M @ x + N[:, 0] * r
        force.append(out["force"] @ x)
        estimate.append(out["estimate"] @ x)
    t = model.period_s * np.arange(1, len(setpoint) + 1)
    return {"t": t, "setpoint": np.asarray(setpoint), "force": np.array(force),
            "estimate": np.array(estimate)}


def response_to_logged_setpoint(model: ForceLoopModel, t_s: np.ndarray,
                                 setpoint_N: np.ndarray, t0_s: float,
                                 duration_s: float) -> dict:
    """The linear prediction of a run's force: the closed loop driven by a logged set
    force (sampled at the control cycle from ``t0_s`` on, as its change from the
    model's F₀), the true force back in newtons."""
    t = np.arange(0.0, duration_s, model.period_s)
    change = np.interp(t0_s + t, t_s, setpoint_N) - model.force_N
    response = step_response(model, change)
    return {"t": response["t"], "setpoint": model.force_N + change,
            "force": model.force_N + response["force"]}


def step_metrics(t: np.ndarray, y: np.ndarray, step: float, t0: float = 0.0) -> dict:
    """Rise time (10–90 %), overshoot [%] and 2 % settling time of a response y(t) to a
    step of ``step`` at t0."""
    after = t >= t0
    t, y = t[after] - t0, y[after]
    rise_10 = t[np.argmax(y >= 0.1 * step)]
    rise_90 = t[np.argmax(y >= 0.9 * step)]
    outside = np.flatnonzero(np.abs(y - step) > 0.02 * abs(step))
    settle = t[outside[-1] + 1] if outside.size and outside[-1] + 1 < t.size else (
        t[0] if not outside.size else np.nan)
    return {"rise_time_s": float(rise_90 - rise_10),
            "overshoot_percent": float(max(0.0, (y.max() - step) / step * 100.0)),
            "settling_time_s": float(settle)}


def force_loop_report(model: ForceLoopModel, frequency_points: int = 600,
                      step_s: float = 1.0) -> ForceLoopReport:
    nyquist = math.pi / model.period_s
    omega = np.logspace(-2, math.log10(0.999 * nyquist), frequency_points)
    L = open_loop_response(model, omega)
    pm, gm, wc = stability_margins(omega, L)
    steps = round(step_s / model.period_s)
    response = step_response(model, np.ones(steps))
    response.update(step_metrics(response["t"], response["force"], 1.0))
    radius, mode_hz, growth = dominant_mode(model)
    return ForceLoopReport(
        model.force_N, pm, gm, wc / (2 * math.pi), closed_loop_bandwidth_hz(omega, L),
        radius, model.press.stiffness_N_per_m, model.press.damping_Ns_per_m,
        model.delay_cycles(), model.period_s, omega, L, response, (mode_hz, growth))


STIFFNESS_SCALES = (0.1, 0.3, 1.0, 3.0, 10.0)
"""The sweep's contact stiffness, times the measured one: soft fouling to bare steel."""
DELAYS_S = (0.1, 0.3, 0.5)
"""The sweep's navigation delays [s]."""


def stability_grid(model: ForceLoopModel, stiffness_scales=STIFFNESS_SCALES,
                   delays_s=DELAYS_S) -> np.ndarray:
    """Closed-loop spectral radius over (stiffness scale, navigation delay):
    (len(stiffness_scales), len(delays_s)); < 1 is stable."""
    return np.array([[spectral_radius(model, k, d) for d in delays_s]
                     for k in stiffness_scales])


def _rise_text(rise_s: float, period_s: float) -> str:
    """The rise time, or that it is within one cycle (a step the feed-forward passes)."""
    return (f"within one cycle ({period_s * 1e3:.0f} ms)" if rise_s < period_s
            else f"{rise_s * 1e3:.0f} ms")


def format_force_report(report: ForceLoopReport) -> str:
    s = report.step
    return "\n".join([
        (f"force loop at {report.force_N:.0f} N: contact stiffness "
         f"{report.stiffness_N_per_m / 1e3:.1f} N/mm, damping {report.damping_Ns_per_m:.0f} "
         f"N s/m; cycle {report.period_s * 1e3:.0f} ms, navigation delay "
         f"{report.delay_cycles} cycles"),
        (f"  closed loop max |z| = {report.spectral_radius:.5f} -> "
         f"{'STABLE' if report.stable else 'UNSTABLE'} (its mode: "
         f"{report.dominant_mode[0]:.3f} Hz, growth {report.dominant_mode[1]:+.3f} 1/s)"),
        (f"  phase margin {report.phase_margin_deg:.1f} deg, gain margin "
         f"{report.gain_margin_dB:.1f} dB, crossover {report.crossover_hz:.2f} Hz, "
         f"bandwidth (-3 dB) {report.bandwidth_hz:.2f} Hz"),
        (f"  set-force step: rise (10-90 %) {_rise_text(s['rise_time_s'], report.period_s)}, "
         "overshoot "
         f"{s['overshoot_percent']:.1f} %, 2 % settling {s['settling_time_s'] * 1e3:.0f} ms"),
    ])


def set_forces_N(scenario) -> list[float]:
    """The distinct set forces of the scenario's paths, in order of first use [N]."""
    forces = []
    for path in scenario.paths:
        for force in path.segment_forces_N:
            if float(force) not in forces:
                forces.append(float(force))
    return forces


@dataclasses.dataclass
class ForceLoopAnalysis:
    """``analyze``'s force loops: one report per set force, the sweep if asked for."""

    reports: list
    grid: np.ndarray | None = None
    """Spectral radius over (STIFFNESS_SCALES, DELAYS_S) at the first set force."""
    stiffness_scales: tuple = STIFFNESS_SCALES
    delays_s: tuple = DELAYS_S

    @property
    def stable(self) -> bool:
        return all(r.stable for r in self.reports)

    def entries(self) -> list[dict]:
        """The JSON entries: the first set force's loop is named ``force``, the others
        ``force_<F>N``."""

        out = []
        for i, report in enumerate(self.reports):
            out.append({
                "name": "force" if i == 0 else f"force_{report.force_N:g}N",
                "setpoint_N": report.force_N,
                "phase_margin_deg": finite_or_none(report.phase_margin_deg),
                "gain_margin_db": finite_or_none(report.gain_margin_dB),
                "bandwidth_hz": finite_or_none(report.bandwidth_hz),
                "crossover_hz": finite_or_none(report.crossover_hz),
                "spectral_radius": report.spectral_radius,
                "stable": report.stable,
                "dominant_mode_hz": finite_or_none(report.dominant_mode[0]),
                "dominant_mode_growth_per_s": finite_or_none(report.dominant_mode[1]),
                "contact_stiffness_N_per_mm": report.stiffness_N_per_m / 1e3,
                "step_rise_time_s": finite_or_none(report.step["rise_time_s"]),
                "step_overshoot_percent": finite_or_none(report.step["overshoot_percent"]),
                "step_settling_time_s": finite_or_none(report.step["settling_time_s"])})
        if self.grid is not None and out:
            out[0]["stability_grid"] = {
                "stiffness_scale": list(self.stiffness_scales),
                "delay_s": list(self.delays_s),
                "spectral_radius": self.grid.tolist()}
        return out

    def texts(self) -> list[str]:
        texts = [format_force_report(r) for r in self.reports]
        if self.grid is not None:
            rows = [(f"stability over contact stiffness x navigation delay at "
                    f"{self.reports[0].force_N:g} N (max |z|; * = unstable):"),
                    "  K scale " + "".join(f"{d:>10.2f} s" for d in self.delays_s)]
            for k, row in zip(self.stiffness_scales, self.grid):
                rows.append(f"  {k:>7g} " + "".join(
                    f"{r:>11.5f}{'*' if r >= 1.0 else ' '}" for r in row))
            texts.append("\n".join(rows))
        return texts


def analyze_force_loops(scenario, sweep: bool = False) -> ForceLoopAnalysis:
    """The force loop at each of the scenario's set forces (and the stability grid at
    the first, with ``sweep``)."""
    from uuv_drake.diagram import make_diagram
    from uuv_drake.errors import ScenarioError

    forces = set_forces_N(scenario)
    if not forces:
        raise ScenarioError("analyze: the scenario's paths set no force to press with")
    diagram = make_diagram(scenario)
    side = build_press_side(scenario)
    reports, grid = [], None
    for i, force in enumerate(forces):
        model = build_force_loop_model(scenario, force, diagram, side)
        reports.append(force_loop_report(model))
        if sweep and i == 0:
            grid = stability_grid(model)
    return ForceLoopAnalysis(reports, grid)


def force_loop_entries(scenario) -> tuple[list[dict], list[str], bool]:
    """``analyze``'s force loops: (JSON entries, text reports, all stable)."""
    analysis = analyze_force_loops(scenario)
    return analysis.entries(), analysis.texts(), analysis.stable
