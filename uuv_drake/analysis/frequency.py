"""Frequency responses of discrete state-space parts and the stability margins of a loop."""

import math

import numpy as np

__all__ = ["closed_loop_bandwidth_hz", "frequency_response", "plant_with_lag",
           "stability_margins"]


def plant_with_lag(A_s, B_s, C_meas, lag: float, n_t: int):
    """The lifted plant with the thrusters' first-order lag in front (if any)."""
    if not n_t:
        return A_s, B_s, C_meas
    n_p = A_s.shape[0]
    A = np.block([[A_s, B_s], [np.zeros((n_t, n_p)), lag * np.eye(n_t)]])
    B = np.vstack([np.zeros((n_p, n_t)), (1 - lag) * np.eye(n_t)])
    C = np.hstack([C_meas, np.zeros((C_meas.shape[0], n_t))])
    return A, B, C


def frequency_response(A, B, C, z: np.ndarray) -> np.ndarray:
    """C (zI − A)⁻¹ B at each z, (len(z), outputs, inputs).

    Through the complex Schur form A = Q T Qᴴ (one O(n³) step): each frequency is then
    a triangular solve, O(n²) per input, and robust where A's eigenvectors are nearly
    parallel (the lifted plant's fast hydro-memory modes all sit near z = 0).
    """
    from scipy.linalg import schur, solve_triangular

    T, Q = schur(np.asarray(A, dtype=complex), output="complex")
    CQ = np.asarray(C) @ Q
    QB = Q.conj().T @ np.asarray(B)
    eye = np.eye(T.shape[0])
    out = np.empty((z.size, CQ.shape[0], QB.shape[1]), dtype=complex)
    for k, zk in enumerate(z):
        out[k] = CQ @ solve_triangular(zk * eye - T, QB, check_finite=False)
    return out


def stability_margins(omega: np.ndarray, L: np.ndarray) -> tuple[float, float, float]:
    """(phase margin [deg], gain margin [dB], crossover [rad/s]) of an open-loop response."""
    magnitude = np.abs(L)
    phase = np.unwrap(np.angle(L))
    pm, wc = np.inf, np.nan
    crossings = np.flatnonzero((magnitude[:-1] >= 1.0) & (magnitude[1:] < 1.0))
    for k in crossings:
        t = (0.0 - np.log(magnitude[k])) / (np.log(magnitude[k + 1]) - np.log(magnitude[k]))
        ph = phase[k] + t * (phase[k + 1] - phase[k])
        margin = (math.degrees(ph) + 180.0) % 360.0
        margin = margin if margin <= 180.0 else margin - 360.0
        if margin < pm:
            pm, wc = margin, float(omega[k] + t * (omega[k + 1] - omega[k]))
    # Upper gain margin: phase crossings of −180° (mod 360°) above the gain crossover.
    gm = np.inf
    wrapped = (phase + math.pi) % (2 * math.pi)
    above = omega[:-1] > (wc if np.isfinite(wc) else 0.0)
    for k in np.flatnonzero((np.abs(np.diff(wrapped)) > math.pi) & above):
        magnitude_at = math.sqrt(magnitude[k] * magnitude[k + 1])
        gm = min(gm, -20.0 * math.log10(max(magnitude_at, np.finfo(float).tiny)))
    return pm, gm, wc


def closed_loop_bandwidth_hz(omega: np.ndarray, L: np.ndarray) -> float:
    """The −3 dB bandwidth of the closed loop T = L/(1 + L) [Hz]: the highest frequency
    of the grid where |T| falls through 1/√2 (a dip of |T| at low frequency, where a
    restoring moment meets the integral action, does not end the band); nan if never."""
    level = 1.0 / math.sqrt(2.0)
    T = np.abs(L / (1.0 + L))
    falls = np.flatnonzero((T[:-1] >= level) & (T[1:] < level))
    if not falls.size:
        return math.nan
    k = falls[-1]
    t = (T[k] - level) / (T[k] - T[k + 1])
    return float((omega[k] + t * (omega[k + 1] - omega[k])) / (2 * math.pi))


def finite_or_none(value: float):
    """A float for strict JSON: None where it is infinite or nan (no crossing)."""
    value = float(value)
    return value if math.isfinite(value) else None
