"""Every run starts with the vehicle already holding station, as a real one starts its task.

A vehicle that begins an intervention has been hovering for a while: its rotors spin,
and its stabiliser's integrators hold what its own model gets wrong about weight,
buoyancy, the current's drag and the thrusters' gains. Started from rest instead (rotors
still, integrators at zero), the first tens of seconds of every run would be that
settling, and the whole-run vehicle figures would measure it rather than the task.

:func:`start_on_station` sets that steady state in a fresh context: from the plant's own
(true) weight, buoyancy and current drag on every body at rest at the station, the
thrust each thruster must really give; from the controllers' belief of the thruster
gains, the thrust the stabiliser must command for that; the integral that makes its
command so, with the arm's feed-forward the force estimator gives at the start; and
each rotor spinning at its command. Where a limit prevents it (the integral's clamp,
a thrust limit) the start is as near as the limits allow, and the run shows the rest.
"""

import numpy as np


def start_on_station(diagram, scenario, context) -> None:
    """Put ``context`` (a fresh root context of ``diagram``) on station (module docstring)."""
    systems = diagram.systems
    thrusters = systems.thrusters
    rotor_context = thrusters.GetSubsystemByName("rotor").GetMyMutableContextFromRoot(context)
    stabiliser = systems.stabiliser
    if stabiliser is None:
        # A constant trim (no feedback): its rotors are spinning already, that is all.
        trim = diagram.GetSubsystemByName("thrust_trim")
        rotor = trim.get_output_port().Eval(trim.GetMyContextFromRoot(context))
    else:
        rotor = stabiliser.start_holding(
            stabiliser.GetMyMutableContextFromRoot(context),
            _station_command_V(diagram, scenario, stabiliser),
            _arm_feedforward_V(diagram, stabiliser, context))
    limit = scenario.thrusters.max_rotor_speed_rps
    rotor_context.SetDiscreteState(np.clip(rotor, -limit, limit))


def _station_command_V(diagram, scenario, stabiliser) -> np.ndarray:
    """The wrench the stabiliser must ask of the thrusters for them to hold the vehicle,
    arm and tool still at the station in the mean current (Drake order, about the CB in V)."""
    from uuv_drake.plant.statics import restoring_wrench_V

    scene, systems = diagram.scene, diagram.systems
    environment = restoring_wrench_V(
        scene, systems.hydrodynamics, scenario.vehicle.X_WV_station(), with_arm=True,
        current_velocity_W=scenario.current.velocity_W_mps)
    allocator = stabiliser.allocator
    true_thrust = allocator.B_pinv @ -environment
    # Believed gain g: a command T gives the thrust T / g; to get the true thrust, ask g T.
    gains = diagram.controller_model.thruster_gains(scenario.thrusters.frame_names)
    return allocator.B @ (gains * true_thrust)


def _arm_feedforward_V(diagram, stabiliser, context) -> np.ndarray:
    """What the stabiliser's feed-forward input holds on a vehicle that has been holding
    station: the force estimator's arm wrench with the arm at rest in free water and its
    tare learnt (the contact's share of the load torques zero: what remains is the arm's
    weight and buoyancy as the controllers believe them); else whatever is connected (a
    disturbance), else zero. (At t = 0 the estimator's output and the observer's are
    still their initial values: an estimate from them would be the wrong steady state.)"""
    systems = diagram.systems
    estimator = systems.force_estimator
    if estimator is not None:
        state = estimator.GetInputPort("state").Eval(estimator.GetMyContextFromRoot(context))
        model_share = -estimator.estimate(state, np.zeros(6), np.zeros(6)).M_ez
        return estimator.estimate(state, model_share, np.zeros(6)).wrench_arm_on_vehicle_C
    port = stabiliser.GetInputPort("wrench_arm_on_vehicle_C")
    stabiliser_context = stabiliser.GetMyContextFromRoot(context)
    if port.HasValue(stabiliser_context):
        return port.Eval(stabiliser_context)
    return np.zeros(6)
