"""A known wrench on the vehicle at the arm mount (the `hover_disturbed` experiment).

It stands in for the arm pushing on an object: while the arm presses with a
force F on the object, the object pushes back and the vehicle feels F's
reaction at the arm mount. Because the wrench is known exactly here, the same
signal is what the stabiliser's feed-forward port receives (in the full
experiment the force estimator supplies an estimate instead).
"""

# ruff: noqa: RUF009 (param() and section() of uuv_drake.schema return dataclasses.field();
# pyproject's flake8-bugbear.extend-immutable-calls should name them, then this goes)

import dataclasses

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.multibody.math import SpatialForce
from pydrake.multibody.plant import ExternallyAppliedSpatialForce
from pydrake.systems.framework import BasicVector, LeafSystem

from uuv_drake.schema import param


@dataclasses.dataclass
class DisturbanceConfig:
    """A wrench applied to the hull at a hull frame, on for an interval with smooth ramps."""

    frame_name: str = param("arm_mount")
    """Hull frame whose origin is the point of application."""
    force_V_N: list[float] = param([0.0, 0.0, 90.0], "N", length=3, warn_above=2000.0)
    """Force on the vehicle in vehicle axes V [N] (+z: the object pushes the arm up)."""
    start_s: float = param(5.0, "s", ge=0)
    duration_s: float = param(20.0, "s", ge=0)
    ramp_s: float = param(0.5, "s", ge=0)
    """Cosine ramp time at switch-on and switch-off [s]."""


def _envelope(t: float, config: DisturbanceConfig) -> float:
    """0 → 1 → 0 with cosine ramps; 1 on [start + ramp, start + duration]."""
    t_on, t_off, ramp = config.start_s, config.start_s + config.duration_s, config.ramp_s
    if t <= t_on or t >= t_off + ramp:
        return 0.0
    if ramp > 0 and t < t_on + ramp:
        return 0.5 - 0.5 * np.cos(np.pi * (t - t_on) / ramp)
    if ramp > 0 and t > t_off:
        return 0.5 + 0.5 * np.cos(np.pi * (t - t_off) / ramp)
    return 1.0


class ArmMountDisturbance(LeafSystem):
    """A known force on the hull at ``frame_name``, as an applied spatial force.

    Input ports:
      body_poses                   plant's body poses (the hull's orientation)
    Output ports:
      spatial_forces               [ExternallyAppliedSpatialForce] on the hull
      wrench_on_vehicle_C (6,)     the same wrench about the CB, in V, [m; f] [N·m, N]
    """

    def __init__(self, plant, vehicle, config: DisturbanceConfig):
        super().__init__()
        self._config = config
        hull = plant.GetBodyByName("hull", vehicle)
        frame = plant.GetFrameByName(config.frame_name, vehicle)
        self._p_VM = frame.GetFixedPoseInBodyFrame().translation()
        self._f_V = np.asarray(config.force_V_N, dtype=float)
        self._hull_index = int(hull.index())
        self._force = ExternallyAppliedSpatialForce()
        self._force.body_index = hull.index()
        self._force.p_BoBq_B = self._p_VM
        self._poses = self.DeclareAbstractInputPort(
            "body_poses", plant.get_body_poses_output_port().Allocate())
        self.DeclareAbstractOutputPort(
            "spatial_forces", lambda: AbstractValue.Make([ExternallyAppliedSpatialForce()]),
            self._calc_forces, prerequisites_of_calc={self.time_ticket(), self._poses.ticket()})
        self.DeclareVectorOutputPort(
            "wrench_on_vehicle_C", BasicVector(6), self._calc_wrench,
            prerequisites_of_calc={self.time_ticket()})

    def _calc_forces(self, context, output):
        R_WV = self._poses.Eval(context)[self._hull_index].rotation().matrix()
        s = _envelope(context.get_time(), self._config)
        self._force.F_Bq_W = SpatialForce(np.zeros(3), R_WV @ (s * self._f_V))
        output.set_value([self._force])

    def _calc_wrench(self, context, output):
        f = _envelope(context.get_time(), self._config) * self._f_V
        output.SetFromVector(np.concatenate([np.cross(self._p_VM, f), f]))
