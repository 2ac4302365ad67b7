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

__all__ = ["BODE_PNG", "STABILITY_PNG", "STEP_PNG", "write_force_plots"]

BODE_PNG = "force_loop_bode.png"
STEP_PNG = "force_loop_step.png"
STABILITY_PNG = "force_loop_stability.png"


def _bode(reports, path: Path) -> None:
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
    fig.savefig(path, dpi=120)
    plt.close(fig)


def _step(reports, path: Path) -> None:
    fig, ax = plt.subplots(figsize=(7, 4))
    for report in reports:
        s = report.step
        ax.plot(s["t"], s["force"], label=(
            f"{report.force_N:g} N: rise {s['rise_time_s'] * 1e3:.0f} ms, overshoot "
            f"{s['overshoot_percent']:.0f} %"))
    ax.axhline(1.0, color="k", lw=0.6)
    ax.set_xlabel("time after the set force's step [s]")
    ax.set_ylabel("true contact force / step [-]")
    ax.set_title("Force loop: response to a step of the set force (linearised)")
    ax.grid(True, lw=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def _stability(analysis, path: Path) -> None:
    grid = np.asarray(analysis.grid)
    k = np.asarray(analysis.stiffness_scales, dtype=float)
    d = np.asarray(analysis.delays_s, dtype=float)
    fig, ax = plt.subplots(figsize=(6.5, 4.5))
    mesh = ax.pcolormesh(d, k, grid, shading="nearest", cmap="RdYlGn_r",
                         vmin=min(0.99, grid.min()), vmax=max(1.01, grid.max()))
    if grid.min() < 1.0 < grid.max():
        ax.contour(d, k, grid, levels=[1.0], colors="k", linewidths=1.5)
    for i, ki in enumerate(k):
        for j, dj in enumerate(d):
            ax.text(dj, ki, f"{grid[i, j]:.4f}", ha="center", va="center", fontsize=7)
    ax.set_yscale("log")
    ax.set_xlabel("navigation delay [s]")
    ax.set_ylabel("contact stiffness / measured [-]")
    ax.set_title(f"Force loop at {analysis.reports[0].force_N:g} N: max |z| "
                 "(< 1 stable)")
    fig.colorbar(mesh, ax=ax, label="closed-loop spectral radius")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def write_force_plots(analysis, directory: Path) -> list[Path]:
    """The Bode and step plots (and the stable region when the analysis has its grid)
    into ``directory`` (created); returns the paths written."""
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    written = [directory / BODE_PNG, directory / STEP_PNG]
    _bode(analysis.reports, written[0])
    _step(analysis.reports, written[1])
    if analysis.grid is not None:
        written.append(directory / STABILITY_PNG)
        _stability(analysis, written[-1])
    return written
