"""Figures of the force loop's analysis: Bode plot, step response, stable region.

Written by ``uuv-drake analyze SCENARIO`` (``--plots DIR``) from a
:class:`~uuv_drake.analysis.force_loop.ForceLoopAnalysis`.
"""

import math
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from uuv_drake.analysis.force_loop_report import _rise_text

__all__ = ["BODE_PNG", "STABILITY_PNG", "STEP_PNG", "bode_figure", "stability_figure",
           "step_figure", "write_force_plots"]

BODE_PNG = "force_loop_bode.png"
STEP_PNG = "force_loop_step.png"
STABILITY_PNG = "force_loop_stability.png"


def bode_figure(reports):
    """|L| and its phase of each report's loop, the crossovers marked."""
    fig, (ax_mag, ax_phase) = plt.subplots(2, 1, sharex=True, figsize=(7, 6))
    for report in reports:
        f = report.omega / (2 * math.pi)
        label = f"{report.force_N:g} N: PM {report.phase_margin_deg:.0f} deg, " \
                f"GM {report.gain_margin_dB:.1f} dB"
        line, = ax_mag.semilogx(f, 20 * np.log10(np.abs(report.L)), label=label)
        ax_phase.semilogx(f, np.degrees(np.unwrap(np.angle(report.L))), color=line.get_color())
        if math.isfinite(report.crossover_hz):
            ax_mag.axvline(report.crossover_hz, color=line.get_color(), ls=":", lw=0.8)
    ax_mag.axhline(0.0, color="k", lw=0.6)
    ax_phase.axhline(-180.0, color="k", lw=0.6)
    ax_mag.set_ylabel("|L| [dB]")
    ax_phase.set_ylabel("phase of L [deg]")
    ax_phase.set_xlabel("frequency [Hz]")
    ax_mag.set_title("Force loop, open at the PID's output k (linearised)")
    ax_mag.legend(fontsize=8)
    for ax in (ax_mag, ax_phase):
        ax.grid(True, which="both", lw=0.3)
    fig.tight_layout()
    return fig


def step_figure(reports):
    """Each report's true-force response to a step of the set force."""
    fig, ax = plt.subplots(figsize=(7, 4))
    for report in reports:
        s = report.step
        ax.plot(s["t"], s["force"], label=(
            f"{report.force_N:g} N: rise (10-90 %) "
            f"{_rise_text(s['rise_time_s'], report.period_s)}, overshoot "
            f"{s['overshoot_percent']:.0f} %"))
    ax.axhline(1.0, color="k", lw=0.6)
    ax.set_xlabel("time after the set force's step [s]")
    ax.set_ylabel("true contact force / step [-]")
    ax.set_title("Force loop: response to a step of the set force (linearised)")
    ax.grid(True, lw=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    return fig


def stability_figure(analysis):
    """The grid as cells (one per point swept): coloured by the growth rate
    ln(max |z|)/T of the slowest-decaying mode [1/s] (< 0 stable), annotated with max |z|."""
    grid = np.asarray(analysis.grid)
    period = analysis.reports[0].period_s
    growth = np.log(grid) / period
    limit = max(float(np.abs(growth).max()), 1e-3)
    fig, ax = plt.subplots(figsize=(6.5, 4.5))
    image = ax.imshow(growth, origin="lower", cmap="RdYlGn_r", vmin=-limit, vmax=limit,
                      aspect="auto")
    for i in range(grid.shape[0]):
        for j in range(grid.shape[1]):
            ax.text(j, i, f"{grid[i, j]:.5f}\n{'unstable' if grid[i, j] >= 1 else 'stable'}",
                    ha="center", va="center", fontsize=7)
    ax.set_xticks(range(len(analysis.delays_s)), [f"{d:g}" for d in analysis.delays_s])
    ax.set_yticks(range(len(analysis.stiffness_scales)),
                  [f"{k:g}" for k in analysis.stiffness_scales])
    ax.set_xlabel("navigation delay [s]")
    ax.set_ylabel("contact stiffness / measured [-]")
    ax.set_title(f"Force loop at {analysis.reports[0].force_N:g} N: max |z| of the closed "
                 "loop")
    fig.colorbar(image, ax=ax, label="growth rate ln(max |z|)/T [1/s]")
    fig.tight_layout()
    return fig


def write_force_plots(analysis, directory: Path) -> list[Path]:
    """The Bode and step plots (and the stable region when the analysis has its grid)
    into ``directory`` (created); returns the paths written."""
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    figures = [(BODE_PNG, bode_figure(analysis.reports)),
               (STEP_PNG, step_figure(analysis.reports))]
    if analysis.grid is not None:
        figures.append((STABILITY_PNG, stability_figure(analysis)))
    written = []
    for name, fig in figures:
        written.append(directory / name)
        fig.savefig(written[-1], dpi=120)
        plt.close(fig)
    return written
