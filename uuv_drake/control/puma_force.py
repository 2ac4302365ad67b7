"""The paper's closed-form tool force from the PUMA's first four joint torques, eq. (4)-(5).

The paper (Konoplin et al.) recovers the force the object exerts on the tool,
``F_e`` in the tool frame G, from the external joint torques ``M_ez`` of the
first four PUMA joints (three positioning joints and one orienting joint):
the force at the tool gives, at joint i, the moment

    M_i = p_iG x (A_iG F_G)                                          (4)

(p_iG from the joint-i axis to the tool, A_iG the rotation from G to the
axis frame), whose component along the joint axis is what the drive feels;
collecting those components for joints 1...4 and solving for the three
components of F_G gives eq. (5). The printed eq. (5) is garbled in the paper's
text and was written for the paper's own Fig. 4 layout (in which joints 2, 3
and 4 are parallel, hence its c234 = cos(q2 + q3 + q4)); the same derivation
is carried out here for the standard-DH Puma 560 of ``models/puma560.sdf``
(whose joint 4 turns about the forearm): the axial moments of eq. (4) are
written out with the DH rotations and offsets, four equations in three
unknowns, solved in the least-squares sense through the 3x3 normal equations.

Sign conventions: ``F_G_on_object`` is the force the tool exerts ON THE OBJECT
(``F_imp = -F_e``), expressed in G, acting at the tool point P (default G);
``M_ez`` is the part of the load torque on the output shafts due to it,
``M_ez = J_Pᵀ F_imp`` (the drives must deliver it to push). These are the
signs of :mod:`uuv_drake.control.force_estimator`.

Pure numpy; everything is in the arm base frame 0 (= ``puma_base``).
"""

from __future__ import annotations

import numpy as np

from uuv_drake.plant.puma import puma_fk

NUM_PAPER_JOINTS = 4
"""The paper's eq. (5) uses joints 1...4 (three positioning, one orienting)."""


def puma_first_four_torque_map(
    q: np.ndarray,
    p_6P: np.ndarray,
    R_6G: np.ndarray | None = None,
) -> np.ndarray:
    """The (4, 3) matrix B(q) with M_ez[0:4] = B F_G for a force F_G at the tool point P.

    Row i is the axial component of eq. (4): z_{i-1} · ((p_0P - o_{i-1}) x R_0G F_G),
    with z_{i-1}, o_{i-1} the axis and origin of joint i (DH frame i-1).

    Args:
      q: (6,) joint angles [rad] (DH zero = joint zero).
      p_6P: (3,) the point where the force acts (the tool point), in the flange
        frame 6 [m] (the Puma flange + tool: ``tool_tip`` is at [0, 0, 0.175]).
      R_6G: (3, 3) orientation of the tool frame G in frame 6 (identity if None).
    """
    frames = puma_fk(q, all_frames=True)
    X_06 = frames[6]
    R_0G = X_06[:3, :3] if R_6G is None else X_06[:3, :3] @ np.asarray(R_6G)
    p_0P = X_06[:3, :3] @ np.asarray(p_6P, dtype=float) + X_06[:3, 3]
    B = np.empty((NUM_PAPER_JOINTS, 3))
    for i in range(NUM_PAPER_JOINTS):
        z_axis = frames[i][:3, 2]
        lever = p_0P - frames[i][:3, 3]
        # z · (r x R F) = (z x r) · R F, so the row is (z x r)ᵀ R_0G.
        B[i] = np.cross(z_axis, lever) @ R_0G
    return B


def paper_tool_force_first_four_joints(
    q: np.ndarray,
    M_ez_first_four: np.ndarray,
    p_6P: np.ndarray,
    R_6G: np.ndarray | None = None,
) -> np.ndarray:
    """F_G on the object [N, frame G] from the first four external joint torques, eq. (4)-(5).

    Solves B(q) F_G = M_ez[0:4] (four equations, three unknowns) in the
    least-squares sense, (BᵀB) F_G = Bᵀ M_ez. Exact when the torques come from a
    pure force at P; ill-conditioned where the first four joints cannot sense
    some direction of force (the arm's own singularities of the positioning
    joints; it is the pseudo-inverse over all six joints that the system uses).

    Args:
      q: (6,) joint angles [rad].
      M_ez_first_four: (4,) or longer; the first four external load torques [N m].
      p_6P, R_6G: the tool point and tool frame in frame 6, as for
        :func:`puma_first_four_torque_map`.
    """
    B = puma_first_four_torque_map(q, p_6P, R_6G)
    tau = np.asarray(M_ez_first_four, dtype=float)[:NUM_PAPER_JOINTS]
    return np.linalg.solve(B.T @ B, B.T @ tau)
