"""Fail safe: watch the contact work and the thrusters, and abort to a retract.

The ``SafetyMonitor`` sees what the vehicle's computer sees (the force estimate, the
trajectory's setpoint and phase, the thruster commands and the rotor speeds the
thrusters report) and raises its ``abort`` output, latched, on the first of:

* **contact lost**: while a path runs, the estimated force along the approach axis stays
  under ``contact_lost_fraction`` of the setpoint for ``contact_lost_time_s``;
* **over-force**: in contact (PRESS, RUN, DWELL, RELEASE) the estimated force along the
  axis stays above ``overforce_ratio`` times the largest setpoint of this contact (or
  ``overforce_floor_N``, whichever is larger) for ``overforce_time_s``;
* **thruster failure**: a thruster commanded beyond its dead band reports under a fifth
  of its commanded rotor speed for ``thruster_fault_time_s`` in all (a rotor lag is
  0.1 s); the times it is commanded too little to tell do not break the count, only a
  rotor seen turning as commanded does.

The trajectory (``abort`` input) then backs the tool off along the surface normal and
holds; the stabiliser goes on holding station, with a failed thruster left out of its
allocation (``thruster_failed``). ``events`` gives the time of each kind
(−1: did not happen); metrics.json lists them as ``safety_events``.
"""

import dataclasses

import numpy as np
from pydrake.systems.framework import Context, DiscreteValues, LeafSystem

from uuv_drake.schema import param

EVENT_KINDS = ("contact_lost", "overforce", "thruster_failure")
"""The kinds of ``events``, in its order."""
ACTION = "retract"
"""What every event triggers: the tool backs off along −a and the plan ends."""


@dataclasses.dataclass
class SafetyConfig:
    """When the safety monitor aborts the contact work (scenario key ``safety``)."""

    contact_lost_fraction: float = param(0.25, "", gt=0, lt=1)
    """Contact counts as lost below this fraction of the setpoint (while a path runs) [-]."""
    contact_lost_time_s: float = param(0.2, "s", ge=0)
    """... held this long [s]."""
    overforce_ratio: float = param(1.5, "", gt=1)
    """Over-force: above this times the contact's largest setpoint [-]."""
    overforce_time_s: float = param(0.02, "s", ge=0)
    """... held this long [s]."""
    overforce_floor_N: float = param(20.0, "N", ge=0)
    """The over-force limit is never under ``overforce_ratio`` times this: at the start of
    a press the setpoint ramps up from zero, and the estimate's noise alone would pass
    1.5 times a setpoint of a few newtons [N]."""
    thruster_fault_time_s: float = param(0.5, "s", gt=0)
    """A thruster is failed when it reports under 20 % of its commanded rotor speed for
    this long [s]."""


# Phase values (uuv_drake.planning.phases.Phase; control does not import planning).
_RUN = 3
_CONTACT = (2, 3, 4, 5)  # PRESS, RUN, DWELL, RELEASE


class SafetyMonitor(LeafSystem):
    """Latched abort on lost contact, over-force or a failed thruster (module docstring).

    Input ports:
      F_W_estimated (3,)        the force estimate, tool on object, W [N]
      approach_W (3,)           the tool's approach axis a, W [-]
      force_setpoint_N (1,)     the setpoint along a [N]
      phase (1,)                the trajectory's phase value
      rotor_speed_commands (n,) what the stabiliser commands [rev/s] (optional)
      rotor_speed (n,)          what the thrusters report [rev/s] (optional)
    Output ports:
      abort (1,)                1 once any event has happened
      thruster_failed (n,)      1 for each thruster found failed (for the stabiliser's
                                allocation, which then spreads the wrench over the rest)
      events (3,)               the time of each of ``EVENT_KINDS`` [s] (−1: none)
    """

    def __init__(self, config: SafetyConfig, num_thrusters: int, period_s: float,
                 offset_s: float = 0.0, dead_band_rps: float = 1.0):
        super().__init__()
        self._config = config
        self._period = period_s
        self._n = num_thrusters
        self._dead_band = max(float(dead_band_rps), 1.0)
        self._F = self.DeclareVectorInputPort("F_W_estimated", 3)
        self._a = self.DeclareVectorInputPort("approach_W", 3)
        self._setpoint = self.DeclareVectorInputPort("force_setpoint_N", 1)
        self._phase = self.DeclareVectorInputPort("phase", 1)
        self._commands = self.DeclareVectorInputPort("rotor_speed_commands", num_thrusters)
        self._rotor = self.DeclareVectorInputPort("rotor_speed", num_thrusters)
        # [abort, events (3), low-force timer, over-force timer, largest setpoint of this
        #  contact, thruster timers (n)].
        x0 = np.zeros(7 + num_thrusters)
        x0[1:4] = -1.0
        self._x = self.DeclareDiscreteState(x0)
        self.DeclarePeriodicDiscreteUpdateEvent(period_s, offset_s, self._update)
        self.DeclareVectorOutputPort(
            "abort", 1, lambda c, out: out.SetFromVector(c.get_discrete_state(self._x).value()[:1]),
            prerequisites_of_calc={self.xd_ticket()})
        self.DeclareVectorOutputPort(
            "thruster_failed", num_thrusters,
            lambda c, out: out.SetFromVector(
                (c.get_discrete_state(self._x).value()[7:] >= config.thruster_fault_time_s)
                .astype(float)),
            prerequisites_of_calc={self.xd_ticket()})
        self.DeclareVectorOutputPort(
            "events", 3, lambda c, out: out.SetFromVector(c.get_discrete_state(self._x).value()[1:4]),
            prerequisites_of_calc={self.xd_ticket()})

    def _update(self, context: Context, state: DiscreteValues) -> None:
        x = context.get_discrete_state(self._x).get_value().copy()
        t, dt, config = context.get_time(), self._period, self._config
        phase = round(self._phase.Eval(context)[0]) if self._phase.HasValue(context) else -1
        setpoint = self._setpoint.Eval(context)[0] if self._setpoint.HasValue(context) else 0.0
        force = 0.0
        if self._F.HasValue(context) and self._a.HasValue(context):
            force = float(self._F.Eval(context) @ self._a.Eval(context))
        in_contact = phase in _CONTACT
        x[6] = max(x[6], setpoint) if in_contact else 0.0
        low = phase == _RUN and setpoint > 0.0 and force < config.contact_lost_fraction * setpoint
        x[4] = x[4] + dt if low else 0.0
        over = in_contact and force > config.overforce_ratio * max(
            x[6], config.overforce_floor_N)
        x[5] = x[5] + dt if over else 0.0
        failed = False
        if self._commands.HasValue(context) and self._rotor.HasValue(context):
            command = self._commands.Eval(context)
            rotor = self._rotor.Eval(context)
            commanded = np.abs(command) > 3.0 * self._dead_band
            silent = commanded & (np.abs(rotor) < 0.2 * np.abs(command))
            turning = commanded & ~silent
            # Silence counts; a command too small to judge by holds the count (a failed
            # thruster that the allocation only touches now and then is still found);
            # only a thruster seen turning as commanded clears it. A failed thruster
            # stays failed (its timer keeps counting).
            failed_before = x[7:] >= config.thruster_fault_time_s
            x[7:] = np.where(silent | failed_before, x[7:] + dt,
                             np.where(turning, 0.0, x[7:]))
            failed = bool(np.any(x[7:] >= config.thruster_fault_time_s))
        happened = (x[4] >= max(config.contact_lost_time_s, dt),
                    x[5] >= max(config.overforce_time_s, dt), failed)
        for i, now in enumerate(happened):
            if now and x[1 + i] < 0.0:
                x[1 + i] = t
                x[0] = 1.0
        state.set_value(self._x, x)


def safety_events(event_times) -> list[dict]:
    """metrics.json's ``safety_events``: one entry per event that happened, in time order."""
    events = [{"time_s": float(t), "kind": kind, "action": ACTION}
              for kind, t in zip(EVENT_KINDS, event_times, strict=True) if t >= 0.0]
    return sorted(events, key=lambda e: e["time_s"])
