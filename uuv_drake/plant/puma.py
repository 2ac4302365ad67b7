"""Puma 560 kinematics and in-air rigid-body parameters, standard DH (pure numpy).

The numbers are those of Corke & Armstrong-Helouvry, "A search for consensus
among model parameters reported for the PUMA 560 robot" (ICRA 1994), as in
Corke's ``mdl_puma560``: standard (distal) Denavit-Hartenberg parameters with
the base frame 0 on the shoulder (d1 = 0) and joint zero = DH zero.

Frame i is rigidly attached to link i; joint i turns about z of frame i-1, and

    X_{i-1,i}(q_i) = Rz(q_i) Tz(d_i) Tx(a_i) Rx(alpha_i).

``models/puma560.sdf`` places each link's body frame at DH frame i, so its
forward kinematics equal :func:`puma_fk` exactly (``tests/test_models.py``).

Link ``i`` below (1..6) indexes arrays with ``i - 1``. Link centres of mass
``PUMA560_COM_LINK_m`` are in link frame i; ``PUMA560_INERTIA_DIAG_kgm2`` are
the published principal moments about the centre of mass, in link-frame axes.
Two of them violate the triangle inequality of a physical rigid body (link 1:
[0, 0.35, 0]; link 3: Ixx + Izz < Iyy); the SDF adjusts those, the constants
here keep the published values. Neither enters the gravity torques.
"""

from __future__ import annotations

import numpy as np

PUMA560_A_m = np.array([0.0, 0.4318, 0.0203, 0.0, 0.0, 0.0])
"""DH link lengths a_i [m]."""
PUMA560_D_m = np.array([0.0, 0.0, 0.15005, 0.4318, 0.0, 0.0])
"""DH link offsets d_i [m]."""
PUMA560_ALPHA_rad = np.deg2rad([90.0, 0.0, -90.0, 90.0, -90.0, 0.0])
"""DH link twists alpha_i [rad]."""
PUMA560_DH = {"a": PUMA560_A_m, "d": PUMA560_D_m, "alpha": PUMA560_ALPHA_rad}
"""The three DH arrays by name (theta_i = q_i, no joint offsets)."""

PUMA560_QLIM_rad = np.deg2rad(
    [[-160.0, 160.0], [-45.0, 225.0], [-225.0, 45.0], [-110.0, 170.0], [-100.0, 100.0],
     [-266.0, 266.0]]
)
"""Joint limits (lower, upper) per joint [rad] (Corke ``qlim``)."""

PUMA560_MASS_kg = np.array([0.0, 17.4, 4.8, 0.82, 0.34, 0.09])
"""In-air link masses m_1..m_6 [kg]; m_1 = 0 is Armstrong's (lumped into the base)."""
PUMA560_COM_LINK_m = np.array(
    [
        [0.0, 0.0, 0.0],
        [-0.3638, 0.006, 0.2275],
        [-0.0203, -0.0141, 0.070],
        [0.0, 0.019, 0.0],
        [0.0, 0.0, 0.0],
        [0.0, 0.0, 0.032],
    ]
)
"""Centre of mass of link i in link frame i [m]."""
PUMA560_INERTIA_DIAG_kgm2 = np.array(
    [
        [0.0, 0.35, 0.0],
        [0.13, 0.524, 0.539],
        [0.066, 0.086, 0.0125],
        [1.8e-3, 1.3e-3, 1.8e-3],
        [0.3e-3, 0.4e-3, 0.3e-3],
        [0.15e-3, 0.15e-3, 0.04e-3],
    ]
)
"""Published (Ixx, Iyy, Izz) of link i about its centre of mass, link-frame axes [kg m^2]."""


def dh_transform(a: float, d: float, alpha: float, theta: float) -> np.ndarray:
    """Standard DH homogeneous transform X_{i-1,i} = Rz(theta) Tz(d) Tx(a) Rx(alpha), (4, 4)."""
    ct, st = np.cos(theta), np.sin(theta)
    ca, sa = np.cos(alpha), np.sin(alpha)
    return np.array(
        [
            [ct, -st * ca, st * sa, a * ct],
            [st, ct * ca, -ct * sa, a * st],
            [0.0, sa, ca, d],
            [0.0, 0.0, 0.0, 1.0],
        ]
    )


def puma_fk(q: np.ndarray, all_frames: bool = False) -> np.ndarray | list[np.ndarray]:
    """Forward kinematics in the base frame 0 (= ``puma_base``).

    Args:
      q: (6,) joint angles [rad], DH zero.
      all_frames: if True, return [X_00, X_01, ..., X_06] (seven 4x4 poses of the
        DH frames in frame 0); otherwise only X_06 (the flange, ``puma_flange``).
    """
    q = np.asarray(q, dtype=float).reshape(6)
    X = np.eye(4)
    frames = [X]
    for i in range(6):
        X = X @ dh_transform(PUMA560_A_m[i], PUMA560_D_m[i], PUMA560_ALPHA_rad[i], q[i])
        frames.append(X)
    return frames if all_frames else X


def puma_gravity_torques_dh(
    q: np.ndarray,
    g_vec_in_base: np.ndarray,
    masses_kg: np.ndarray = PUMA560_MASS_kg,
    com_link_m: np.ndarray = PUMA560_COM_LINK_m,
) -> np.ndarray:
    """Generalised forces of gravity on the joints, tau_g = sum_i J_com_i^T m_i g [N m].

    Same sign as Drake's ``CalcGravityGeneralizedForces`` (the torque gravity
    exerts, i.e. minus the torque a drive needs to hold the arm still).

    Args:
      q: (6,) joint angles [rad].
      g_vec_in_base: (3,) gravitational acceleration expressed in frame 0 [m/s^2]
        (e.g. [0, 0, -9.81] with the base upright, [0, 0, +9.81] hung upside down).
      masses_kg, com_link_m: link masses and centres of mass (defaults: in-air
        Puma values; pass net weights-minus-buoyancy for the underwater case).
    """
    frames = puma_fk(q, all_frames=True)
    g = np.asarray(g_vec_in_base, dtype=float).reshape(3)
    # Joint j (1-based) turns about z of frame j-1 through its origin.
    axes = [X[:3, 2] for X in frames[:6]]
    origins = [X[:3, 3] for X in frames[:6]]
    tau = np.zeros(6)
    for i in range(1, 7):
        p_com = frames[i][:3, :3] @ com_link_m[i - 1] + frames[i][:3, 3]
        force = masses_kg[i - 1] * g
        for j in range(i):
            tau[j] += np.dot(np.cross(axes[j], p_com - origins[j]), force)
    return tau
