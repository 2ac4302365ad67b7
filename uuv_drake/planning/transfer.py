"""Eq. (3): the model path carried onto the identified object,
X_j = H_D + M_r2·M_r1·(X'_j − H_K), a_j = M_r2·M_r1·a'_j, b_j = M_r2·M_r1·b'_j."""

import dataclasses

import numpy as np
from pydrake.math import RigidTransform, RotationMatrix

from uuv_drake.planning.tool_path import ToolPath

__all__ = ["Eq3Transforms", "eq3_transforms", "transfer_path"]


@dataclasses.dataclass(frozen=True)
class Eq3Transforms:
    """The four rigid transforms of eq. (3), X_WO = X_HD · X_Mr2 · X_Mr1 · X_HK.

    X_HK: translation by −H_K (model points relative to the model cloud's centroid);
    X_Mr1, X_Mr2: the rotations M_r1 and M_r2; X_HD: translation by H_D, the
    centroid of the aligned model cloud in W.
    """

    X_HK: RigidTransform
    X_Mr1: RigidTransform
    X_Mr2: RigidTransform
    X_HD: RigidTransform

    def composed(self) -> RigidTransform:
        return self.X_HD @ self.X_Mr2 @ self.X_Mr1 @ self.X_HK


def eq3_transforms(
    X_WO: RigidTransform,
    H_K_O: np.ndarray | None = None,
    M_r1: RotationMatrix | np.ndarray | None = None,
) -> Eq3Transforms:
    """Split the identified pose X_WO into the transforms of eq. (3).

    H_K_O: centroid of the model cloud K_q in O [m] (default the origin; it cancels
    out of X_j, so any choice gives the same path). M_r1: the first rotation
    (e.g. of the first ICP pass; default identity), then M_r2 = R_WO · M_r1ᵀ so
    that M_r2·M_r1 = R_WO, and H_D = X_WO · H_K.
    """
    H_K = np.zeros(3) if H_K_O is None else np.asarray(H_K_O, dtype=float)
    R1 = RotationMatrix() if M_r1 is None else RotationMatrix(np.asarray(
        M_r1.matrix() if isinstance(M_r1, RotationMatrix) else M_r1, dtype=float))
    R2 = X_WO.rotation() @ R1.inverse()
    return Eq3Transforms(
        X_HK=RigidTransform(-H_K),
        X_Mr1=RigidTransform(R1),
        X_Mr2=RigidTransform(R2),
        X_HD=RigidTransform(X_WO @ H_K),
    )


def transfer_path(
    model_path: ToolPath,
    X_WO: RigidTransform,
    H_K_O: np.ndarray | None = None,
    M_r1: RotationMatrix | np.ndarray | None = None,
) -> ToolPath:
    """Eq. (3): the model path moved onto the identified object, in W.

    X_j = H_D + M_r2·M_r1·(X'_j − H_K), a_j = M_r2·M_r1·a'_j, b_j = M_r2·M_r1·b'_j,
    computed as the composition X_HD · X_Mr2 · X_Mr1 · X_HK (``eq3_transforms``),
    which equals X_WO for every split. ``projected`` is all False.
    """
    X = eq3_transforms(X_WO, H_K_O, M_r1).composed()
    R = X.rotation().matrix()
    return model_path.replace(
        points=model_path.points @ R.T + X.translation(),
        approach=model_path.approach @ R.T,
        along=model_path.along @ R.T,
        frame="W",
        projected=np.zeros(len(model_path), dtype=bool),
    )
