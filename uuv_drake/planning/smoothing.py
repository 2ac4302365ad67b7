"""Smoothing and timing: the points T_j as an arc-length-parameterised cubic B-spline
(``SmoothPath``) with the tool's orientation and the force profile F(s) along it, and the
timing law s(t) with smooth start and stop (``SpeedProfile``)."""

import dataclasses
import math

import numpy as np
from pydrake.common.eigen_geometry import Quaternion
from pydrake.math import RigidTransform, RotationMatrix

from uuv_drake.errors import InputDataError, ScenarioError
from uuv_drake.planning.path_kinds import PathConfig
from uuv_drake.planning.tool_path import ToolPath, orthonormalise, tool_frames, unit_vectors

__all__ = ["SmoothPath", "SpeedProfile", "smoothstep5"]


def smoothstep5(x: np.ndarray | float) -> np.ndarray:
    """Quintic smoothstep 10x³ − 15x⁴ + 6x⁵ on [0, 1] (clamped); zero 1st and 2nd
    derivatives at both ends."""
    x = np.clip(x, 0.0, 1.0)
    return x**3 * (10.0 + x * (-15.0 + 6.0 * x))


def _smoothstep5_integral(x: np.ndarray) -> np.ndarray:
    """∫₀ˣ smoothstep5 for x ∈ [0, 1] (= 1/2 at x = 1)."""
    return x**4 * (2.5 + x * (-3.0 + x))


@dataclasses.dataclass(frozen=True)
class SpeedProfile:
    """Timing law s(t) over a length at a set speed with smooth start and stop.

    The speed rises from 0 to ``speed_mps`` as the quintic smoothstep over
    ``ramp_s``, holds, and falls likewise, so acceleration is continuous and zero
    at both ends. A length too short for two full ramps shortens both ramps.
    Total time = length / speed + ramp.
    """

    length_m: float
    speed_mps: float
    ramp_s: float

    def __post_init__(self) -> None:
        if self.speed_mps <= 0:
            raise ScenarioError(f"speed must be positive, got {self.speed_mps} m/s")
        ramp = min(max(self.ramp_s, 0.0), self.length_m / self.speed_mps)
        object.__setattr__(self, "ramp_s", ramp)

    @property
    def duration_s(self) -> float:
        return self.length_m / self.speed_mps + self.ramp_s

    def s_of_t(self, t: np.ndarray | float) -> np.ndarray:
        """Path length covered at time t after the start [m] (clamped to [0, length])."""
        t = np.clip(np.asarray(t, dtype=float), 0.0, self.duration_s)
        v, T, D = self.speed_mps, self.ramp_s, self.duration_s
        if T <= 0:
            return v * t
        ramp_len = 0.5 * v * T
        up = v * T * _smoothstep5_integral(np.clip(t / T, 0.0, 1.0))
        cruise = ramp_len + v * (t - T)
        down = self.length_m - v * T * _smoothstep5_integral(np.clip((D - t) / T, 0.0, 1.0))
        return np.where(t < T, up, np.where(t > D - T, down, cruise))

    def at(self, t: float) -> tuple[float, float]:
        """(s, ṡ) at one time t, scalar arithmetic only (the per-step path of a LeafSystem)."""
        v, T, D = self.speed_mps, self.ramp_s, self.duration_s
        t = min(max(t, 0.0), D)
        if T <= 0:
            return v * t, (v if t < D else 0.0)
        if t < T:
            x = t / T
            return v * T * x**4 * (2.5 + x * (-3.0 + x)), v * x**3 * (10.0 + x * (-15.0 + 6.0 * x))
        if t > D - T:
            x = (D - t) / T
            return (self.length_m - v * T * x**4 * (2.5 + x * (-3.0 + x)),
                    v * x**3 * (10.0 + x * (-15.0 + 6.0 * x)))
        return 0.5 * v * T + v * (t - T), v

    def sdot_of_t(self, t: np.ndarray | float) -> np.ndarray:
        """Speed along the path at time t [m/s]."""
        t = np.asarray(t, dtype=float)
        v, T, D = self.speed_mps, self.ramp_s, self.duration_s
        inside = (t >= 0) & (t <= D)
        if T <= 0:
            return np.where(inside, v, 0.0)
        return np.where(inside, v * np.minimum(smoothstep5(t / T), smoothstep5((D - t) / T)), 0.0)


_MAX_SMOOTHING_HALVINGS = 12

# Columns of SmoothPath's per-step lookup table, one row per table arc length.
_ROW_P = slice(0, 3)            # position p (3) [m]
_ROW_TANGENT = slice(3, 6)      # unit tangent (3)
_ROW_QUAT_XYZW = slice(6, 10)   # tool orientation as a quaternion x, y, z, w (4)
_ROW_OMEGA_S = slice(10, 13)    # angular velocity per unit arc length ω_s (3) [rad/m]
_ROW_FORCE = 13                 # force setpoint (1) [N]


def _approach_spline(a_points: np.ndarray, u_points: np.ndarray, config: PathConfig):
    """u ↦ unit a(u): a cubic B-spline of the unit vectors a_points (N, 3) over the
    parameters u_points, smoothed within ``config``'s orientation RMS / max angle."""
    from scipy.interpolate import make_splprep

    def angles(spline) -> np.ndarray:
        fitted = unit_vectors(spline(u_points).T)
        return np.arccos(np.clip(np.einsum("ij,ij->i", fitted, a_points), -1.0, 1.0))

    smoothing = len(a_points) * config.orientation_smoothing_rms_rad**2
    spline = None
    for _ in range(_MAX_SMOOTHING_HALVINGS if smoothing > 0 else 0):
        spline, _ = make_splprep(a_points.T, u=u_points, k=3, s=smoothing)
        bound = config.orientation_smoothing_max_error_rad
        if bound <= 0 or angles(spline).max() <= bound:
            break
        smoothing *= 0.5
        spline = None
    if spline is None:
        spline, _ = make_splprep(a_points.T, u=u_points, k=3, s=0.0)
    return lambda u: unit_vectors(spline(u).T)


class SmoothPath:
    """A path T_j smoothed by a cubic parametric B-spline and parameterised by arc length.

    Positions come from SciPy ``make_splprep`` (k = 3, s = N · smoothing_rms², reduced until
    no T_j is farther than ``smoothing_max_error_m``) through T_j; the approach a(s) is a
    cubic B-spline of the points' a_j over the same parameter (``orientation_smoothing_*``),
    so the tool's angular velocity is continuous, and b(s) is the spline's unit tangent made
    perpendicular to a(s), so the tool's x axis follows the motion it actually makes. Arc
    length is tabulated densely (every ``table_resolution_m`` [m], a constant of the
    tables, not of the path) and inverted by interpolation.
    ``SpeedProfile`` gives s(t) at ``speed_mps``; the force setpoint F(s) blends between
    segments over ``force_ramp_s`` of motion.
    Everything a LeafSystem needs per step is a table lookup (``np.interp``).
    """

    def __init__(
        self,
        path: ToolPath,
        config: PathConfig,
        speed_mps: float,
        start_stop_ramp_s: float,
        table_resolution_m: float = 0.0005,
    ) -> None:
        from scipy.interpolate import make_splprep
        from scipy.spatial.transform import Rotation

        self.name = path.name
        self.frame = path.frame
        self.source = path
        self.station_offset_W_m = np.array(config.station_offset_W_m, dtype=float)
        """Where the vehicle hovers for this path, from the station, W [m]."""
        P = path.points
        keep = np.concatenate([[True], np.linalg.norm(np.diff(P, axis=0), axis=1) > 1e-9])
        P = P[keep]
        R_points = path.R_frames()[keep]
        if len(P) < 4:
            raise InputDataError(f"path '{path.name}' has {len(P)} distinct points; need 4")
        smoothing = len(P) * config.smoothing_rms_m**2
        for _ in range(_MAX_SMOOTHING_HALVINGS):
            self._spline, u_points = make_splprep(P.T, k=3, s=smoothing)
            residual = np.linalg.norm(self._spline(u_points).T - P, axis=1).max()
            if config.smoothing_max_error_m <= 0 or residual <= config.smoothing_max_error_m:
                break
            smoothing *= 0.5
        else:
            self._spline, u_points = make_splprep(P.T, k=3, s=0.0)

        # Arc length s(u) by trapezoidal integration of |dp/du| on a dense grid.
        chord = float(np.sum(np.linalg.norm(np.diff(P, axis=0), axis=1)))
        n_dense = max(64, math.ceil(4.0 * chord / table_resolution_m))
        u_dense = np.linspace(u_points[0], u_points[-1], n_dense)
        speed_u = np.linalg.norm(self._spline.derivative(1)(u_dense).T, axis=1)
        s_dense = np.concatenate(
            [[0.0], np.cumsum(0.5 * (speed_u[1:] + speed_u[:-1]) * np.diff(u_dense))]
        )
        self.length_m = float(s_dense[-1])
        n_tab = max(8, math.ceil(self.length_m / table_resolution_m) + 1)
        self._s_tab = np.linspace(0.0, self.length_m, n_tab)
        self._u_tab = np.interp(self._s_tab, s_dense, u_dense)
        self._u_range = (float(u_points[0]), float(u_points[-1]))
        self._s_dense, self._u_dense = s_dense, u_dense
        self.s_points = np.interp(u_points, u_dense, s_dense)

        # Orientation: a spline of the point frames' a (its angular velocity is continuous,
        # as the positions'), then x_G re-aligned with the tangent.
        a_tab = _approach_spline(R_points[:, :, 2], u_points, config)(self._u_tab)
        tangent_tab = self.tangent(self._s_tab)
        b_tab = orthonormalise(a_tab, tangent_tab)
        R_tab = tool_frames(a_tab, b_tab)
        quat = Rotation.from_matrix(R_tab).as_quat()  # x, y, z, w
        flips = np.concatenate([[1.0], np.sign(np.sum(quat[1:] * quat[:-1], axis=1))])
        self._quat_tab = quat * np.cumprod(np.where(flips == 0, 1.0, flips))[:, None]
        # Angular velocity per unit arc length, ω_s = dθ/ds in W [rad/m].
        dR = Rotation.from_matrix(R_tab[1:]) * Rotation.from_matrix(R_tab[:-1]).inv()
        w = dR.as_rotvec() / np.diff(self._s_tab)[:, None]
        self._omega_s_tab = np.vstack([w, w[-1:]])

        # Force profile.
        self._projected_points = path.projected[keep].astype(float)
        seg = path.segment[keep]
        forces = path.force_N[keep]
        change = np.flatnonzero(seg[1:] != seg[:-1])
        self._force_levels = np.concatenate([[forces[0]], forces[change + 1]])
        self._force_edges_m = 0.5 * (self.s_points[change] + self.s_points[change + 1])
        self.force_ramp_m = config.force_ramp_s * speed_mps
        self.timing = SpeedProfile(self.length_m, speed_mps, start_stop_ramp_s)

        # One uniform table for the per-step lookups of ``lookup`` (columns _ROW_*).
        self._ds_tab = self._s_tab[1] - self._s_tab[0]
        self._table = np.hstack([
            self.position(self._s_tab), tangent_tab, self._quat_tab, self._omega_s_tab,
            self.force_setpoint(self._s_tab)[:, None],
        ])

    # -- geometry, all vectorised over s [m] --

    def _u(self, s) -> np.ndarray:
        return np.interp(np.clip(s, 0.0, self.length_m), self._s_dense, self._u_dense)

    def position(self, s) -> np.ndarray:
        """Point of the B-spline at arc length s [m]; shape (..., 3)."""
        return self._spline(self._u(s)).T if np.ndim(s) else self._spline(self._u(s))

    def tangent(self, s) -> np.ndarray:
        """Unit tangent dp/ds at s."""
        d = self._spline.derivative(1)(self._u(s))
        d = d.T if np.ndim(s) else d
        return unit_vectors(d)

    def curvature(self, s) -> np.ndarray:
        """Curvature κ = |p' × p''| / |p'|³ of the spline at s [1/m]."""
        u = self._u(s)
        d1 = np.atleast_2d(self._spline.derivative(1)(u).T.reshape(-1, 3))
        d2 = np.atleast_2d(self._spline.derivative(2)(u).T.reshape(-1, 3))
        k = np.linalg.norm(np.cross(d1, d2), axis=1) / np.linalg.norm(d1, axis=1) ** 3
        return k if np.ndim(s) else float(k[0])

    def quaternion_xyzw(self, s) -> np.ndarray:
        """Tool orientation at s as a unit quaternion (x, y, z, w), from the dense table."""
        s = np.clip(s, 0.0, self.length_m)
        q = np.stack([np.interp(s, self._s_tab, self._quat_tab[:, i]) for i in range(4)], -1)
        return q / np.linalg.norm(q, axis=-1, keepdims=True)

    def rotation(self, s: float) -> RotationMatrix:
        """R_WG at s (columns b, a × b, a)."""
        x, y, z, w = self.quaternion_xyzw(float(s))
        return RotationMatrix(Quaternion(w, x, y, z))

    def approach(self, s) -> np.ndarray:
        """Unit approach vector a(s), into the surface (z axis of the tool frame)."""
        x, y, z, w = np.moveaxis(self.quaternion_xyzw(s), -1, 0)
        return np.stack([2 * (x * z + w * y), 2 * (y * z - w * x), 1 - 2 * (x * x + y * y)], -1)

    def omega_per_m(self, s) -> np.ndarray:
        """Angular velocity of the tool frame per unit path speed, dθ/ds in W [rad/m]."""
        s = np.clip(s, 0.0, self.length_m)
        return np.stack([np.interp(s, self._s_tab, self._omega_s_tab[:, i]) for i in range(3)], -1)

    def pose(self, s: float) -> RigidTransform:
        """X_WG (or X_OG for a model-frame path) of the tool at the contact point T(s)."""
        return RigidTransform(self.rotation(s), self.position(float(s)))

    def force_setpoint(self, s) -> np.ndarray:
        """Force setpoint at s [N]: segment levels blended over ``force_ramp_m``
        centred on each boundary (cosine blend)."""
        s = np.asarray(s, dtype=float)
        F = np.full(s.shape, self._force_levels[0])
        half = 0.5 * self.force_ramp_m
        for edge, before, after in zip(
            self._force_edges_m, self._force_levels[:-1], self._force_levels[1:]
        ):
            if half > 0:
                x = np.clip((s - (edge - half)) / (2 * half), 0.0, 1.0)
                blend = 0.5 - 0.5 * np.cos(np.pi * x)
            else:
                blend = (s >= edge).astype(float)
            F = F + (after - before) * blend
        return F if F.ndim else float(F)

    def lookup(self, s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, float]:
        """Fast per-step sample at s from the dense tables (linear interpolation):
        (p (3,), R (3, 3) columns [b, a × b, a], unit tangent (3,), ω per unit s (3,),
        force setpoint [N])."""
        x = min(max(s, 0.0), self.length_m) / self._ds_tab
        i = min(int(x), len(self._table) - 2)
        f = x - i
        row = (1.0 - f) * self._table[i] + f * self._table[i + 1]
        q = row[_ROW_QUAT_XYZW]
        qx, qy, qz, qw = q / math.sqrt(q @ q)
        R = np.array([
            [1 - 2 * (qy * qy + qz * qz), 2 * (qx * qy - qz * qw), 2 * (qx * qz + qy * qw)],
            [2 * (qx * qy + qz * qw), 1 - 2 * (qx * qx + qz * qz), 2 * (qy * qz - qx * qw)],
            [2 * (qx * qz - qy * qw), 2 * (qy * qz + qx * qw), 1 - 2 * (qx * qx + qy * qy)],
        ])
        t = row[_ROW_TANGENT]
        t = t / math.sqrt(t @ t)
        return row[_ROW_P], R, t, row[_ROW_OMEGA_S], float(row[_ROW_FORCE])

    @property
    def segment_edges_m(self) -> np.ndarray:
        """Arc lengths of the segment boundaries [m]."""
        return self._force_edges_m.copy()

    @property
    def duration_s(self) -> float:
        return self.timing.duration_s

    def s_of_t(self, t) -> np.ndarray:
        """Arc length reached t seconds after the motion starts [m] (``SpeedProfile``)."""
        return self.timing.s_of_t(t)

    def sample(self, n_or_spacing: float = 0.01) -> tuple[np.ndarray, ToolPath]:
        """Samples every ``n_or_spacing`` metres as (s, ToolPath) in this path's frame."""
        n = max(2, math.ceil(self.length_m / n_or_spacing) + 1)
        s = np.linspace(0.0, self.length_m, n)
        q = self.quaternion_xyzw(s)
        from scipy.spatial.transform import Rotation

        R = Rotation.from_quat(q).as_matrix()
        seg = np.searchsorted(self._force_edges_m, s, side="right")
        # A sample counts as projected only if both neighbouring points T_j were.
        projected = np.interp(s, self.s_points, self._projected_points) > 1.0 - 1e-9
        return s, ToolPath(self.name, self.position(s), R[:, :, 2], R[:, :, 0], seg,
                           self.force_setpoint(s), self.frame, projected)
