"""A tool path as point samples: ``ToolPath`` (points, approach a_j, along b_j, segment
and force setpoint per point) and the frame helpers every planning step shares.

Tool frame G from a path sample: z_G = a (approach, the tool axis, see
docs/conventions.md), x_G = b (along the motion), y_G = a × b.
"""

import dataclasses

import numpy as np

from uuv_drake.errors import InputDataError

__all__ = ["ModelPath", "ToolPath", "orthonormalise", "tool_frames", "unit_vectors"]


@dataclasses.dataclass
class ToolPath:
    """A tool path as point samples, in the frame ``frame`` ("O" model, "W" world).

    points (N, 3) [m]; approach (N, 3) unit a_j, into the surface; along (N, 3)
    unit b_j ⟂ a_j, along the motion; segment (N,) int segment index;
    force_N (N,) force setpoint of the point's segment [N]; projected (N,) bool,
    False where the point is not on the scanned surface (model points, or scan holes).
    """

    name: str
    points: np.ndarray
    approach: np.ndarray
    along: np.ndarray
    segment: np.ndarray
    force_N: np.ndarray
    frame: str = "O"
    projected: np.ndarray | None = None

    def __post_init__(self) -> None:
        self.points = np.asarray(self.points, dtype=float).reshape(-1, 3)
        n = len(self.points)
        self.approach = unit_vectors(np.broadcast_to(np.asarray(self.approach, float), (n, 3)))
        along = np.broadcast_to(np.asarray(self.along, float), (n, 3))
        self.along = orthonormalise(self.approach, along)
        self.segment = np.broadcast_to(np.asarray(self.segment, dtype=int), (n,)).copy()
        self.force_N = np.broadcast_to(np.asarray(self.force_N, dtype=float), (n,)).copy()
        if self.projected is None:
            self.projected = np.zeros(n, dtype=bool)
        self.projected = np.broadcast_to(np.asarray(self.projected, dtype=bool), (n,)).copy()
        if n < 2:
            raise InputDataError(f"path '{self.name}' has {n} point(s); a path needs at least 2")

    def __len__(self) -> int:
        return len(self.points)

    def R_frames(self) -> np.ndarray:
        """(N, 3, 3) tool orientations, columns [b, a × b, a] (x_G = b, z_G = a)."""
        return tool_frames(self.approach, self.along)

    def replace(self, **changes) -> "ToolPath":
        return dataclasses.replace(self, **changes)


ModelPath = ToolPath
"""A ``ToolPath`` in the model frame O (frame == "O"), the X'_j, a'_j, b'_j of eq. (3)."""


def unit_vectors(v: np.ndarray) -> np.ndarray:
    v = np.asarray(v, dtype=float)
    norm = np.linalg.norm(v, axis=-1, keepdims=True)
    if np.any(norm < 1e-12):
        raise InputDataError("a tool orientation vector has zero length")
    return v / norm


def orthonormalise(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """b made perpendicular to the unit vectors a (Gram–Schmidt), unit length."""
    b = b - np.sum(b * a, axis=-1, keepdims=True) * a
    return unit_vectors(b)


def tool_frames(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.stack([b, np.cross(a, b), a], axis=-1)
