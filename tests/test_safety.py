"""The safety monitor: lost contact, over-force and a failed thruster each abort, once."""

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator

from uuv_drake.control.safety import SafetyConfig, SafetyMonitor, safety_events

A = np.array([0.0, 0.0, -1.0])  # the approach axis (down)


def _monitor(phase, force_N, setpoint_N, commands=None, rotor=None):
    monitor = SafetyMonitor(SafetyConfig(), 6, period_s=0.004)
    context = monitor.CreateDefaultContext()
    monitor.GetInputPort("approach_W").FixValue(context, A)
    monitor.GetInputPort("phase").FixValue(context, [phase])
    monitor.GetInputPort("force_setpoint_N").FixValue(context, [setpoint_N])
    F = monitor.GetInputPort("F_W_estimated").FixValue(context, force_N * A)
    if commands is not None:
        monitor.GetInputPort("rotor_speed_commands").FixValue(context, commands)
        monitor.GetInputPort("rotor_speed").FixValue(context, rotor)
    return monitor, context, Simulator(monitor, context), F


def _events(monitor, context):
    return monitor.GetOutputPort("events").Eval(context)


def test_pressing_at_the_setpoint_is_safe():
    monitor, context, simulator, _ = _monitor(3, 61.0, 60.0, np.full(6, 10.0), np.full(6, 9.0))
    simulator.AdvanceTo(2.0)
    assert monitor.GetOutputPort("abort").Eval(context)[0] == 0.0
    assert np.all(_events(monitor, context) == -1.0)


def test_lost_contact_while_running_aborts_after_its_time():
    monitor, context, simulator, F = _monitor(3, 60.0, 60.0)
    simulator.AdvanceTo(1.0)
    F.GetMutableData().set_value(5.0 * A)
    simulator.AdvanceTo(1.1)
    assert monitor.GetOutputPort("abort").Eval(context)[0] == 0.0  # not yet 0.2 s
    simulator.AdvanceTo(1.3)
    assert monitor.GetOutputPort("abort").Eval(context)[0] == 1.0
    t_lost = _events(monitor, context)[0]
    assert 1.19 <= t_lost <= 1.21
    F.GetMutableData().set_value(60.0 * A)  # latched: contact back changes nothing
    simulator.AdvanceTo(2.0)
    assert monitor.GetOutputPort("abort").Eval(context)[0] == 1.0
    assert _events(monitor, context)[0] == t_lost


def test_a_press_starting_from_zero_setpoint_is_not_an_overforce():
    """The press ramps the setpoint up from 0 N: a few newtons of estimate then are far
    above 1.5 x the setpoint, but under the floor."""
    monitor, context, simulator, F = _monitor(2, 3.0, 0.0)
    setpoint = monitor.GetInputPort("force_setpoint_N")
    for k in range(1, 50):
        setpoint.FixValue(context, [0.02 * k])
        F.GetMutableData().set_value((3.0 + 0.02 * k) * A)
        simulator.AdvanceTo(0.004 * k)
    assert monitor.GetOutputPort("abort").Eval(context)[0] == 0.0
    F.GetMutableData().set_value(31.0 * A)  # above 1.5 x the 20 N floor
    simulator.AdvanceTo(0.3)
    assert monitor.GetOutputPort("abort").Eval(context)[0] == 1.0


def test_overforce_counts_against_the_contacts_largest_setpoint():
    # Releasing from 90 N: the setpoint falls faster than the force; no over-force.
    monitor, context, simulator, F = _monitor(5, 80.0, 90.0)
    simulator.AdvanceTo(0.1)
    monitor.GetInputPort("force_setpoint_N").FixValue(context, [10.0])
    simulator.AdvanceTo(0.3)
    assert _events(monitor, context)[1] == -1.0
    F.GetMutableData().set_value(140.0 * A)  # > 1.5 x 90 N
    simulator.AdvanceTo(0.4)
    assert 0.315 <= _events(monitor, context)[1] <= 0.325  # 20 ms after, one update


def test_a_thruster_that_does_not_turn_is_failed_after_its_time():
    commands = np.full(6, 15.0)
    rotor = np.full(6, 14.0)
    rotor[4] = 0.0
    monitor, context, simulator, _ = _monitor(0, 0.0, 0.0, commands, rotor)
    simulator.AdvanceTo(0.4)
    assert _events(monitor, context)[2] == -1.0
    assert not monitor.GetOutputPort("thruster_failed").Eval(context).any()
    simulator.AdvanceTo(0.6)
    assert _events(monitor, context)[2] == pytest.approx(0.5, abs=0.005)
    np.testing.assert_array_equal(monitor.GetOutputPort("thruster_failed").Eval(context),
                                  [0, 0, 0, 0, 1, 0])
    assert safety_events(_events(monitor, context)) == [
        {"time_s": _events(monitor, context)[2], "kind": "thruster_failure", "action": "retract"}]


def test_a_failed_thruster_commanded_only_now_and_then_is_still_found():
    """Commanded beyond the dead band 0.1 s at a time, with pauses near zero between: the
    silent time adds up across the pauses (0.5 s of it after five bursts)."""
    commands, rotor = np.full(6, 15.0), np.full(6, 14.0)
    rotor[2] = 0.0
    monitor, context, simulator, _ = _monitor(0, 0.0, 0.0, commands, rotor)
    port = monitor.GetInputPort("rotor_speed_commands")
    t = 0.0
    for burst in range(6):
        commands[2] = 15.0
        port.FixValue(context, commands)
        t += 0.1
        simulator.AdvanceTo(t)
        if burst < 4:
            assert _events(monitor, context)[2] == -1.0
        commands[2] = 0.5  # under the dead band: nothing to judge by
        port.FixValue(context, commands)
        t += 0.2
        simulator.AdvanceTo(t)
    assert _events(monitor, context)[2] > 0.0
    np.testing.assert_array_equal(monitor.GetOutputPort("thruster_failed").Eval(context),
                                  [0, 0, 1, 0, 0, 0])


def test_a_turning_thruster_clears_its_silent_time():
    """0.3 s silent, then seen turning, then 0.3 s silent again: never 0.5 s in a row of
    evidence without a healthy turn between, so no failure."""
    commands, rotor = np.full(6, 15.0), np.full(6, 14.0)
    monitor, context, simulator, _ = _monitor(0, 0.0, 0.0, commands, rotor)
    rotor_port = monitor.GetInputPort("rotor_speed")
    for t0 in (0.0, 0.4, 0.8):
        rotor[2] = 0.0
        rotor_port.FixValue(context, rotor)
        simulator.AdvanceTo(t0 + 0.3)
        rotor[2] = 14.0
        rotor_port.FixValue(context, rotor)
        simulator.AdvanceTo(t0 + 0.4)
    assert _events(monitor, context)[2] == -1.0
