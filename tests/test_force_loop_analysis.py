"""The force loop's analysis: the pressing point, the linearised loop's parts and
stability, the bandwidth arithmetic, the ``analyze --json`` form, and the nonlinear
60 -> 90 N step of the short contact rig beside the linear prediction (slow)."""

import json
import math

import numpy as np
import pytest

from uuv_drake.analysis.frequency import closed_loop_bandwidth_hz
from uuv_drake.cli import main
from uuv_drake.scenarios import load_scenario

RIG_ARM = "arm.initial_q_rad=[0.34, -0.689, 0.524, 0.0, 0.165, 2.80]"
RIG = [
    ("paths=[{name: longitudinal, kind: barrel_longitudinal, segment_forces_N: [60.0, 90.0], "
     "line_length_m: 0.10}]"),
    "trajectory.approach_standoff_m=0.02", RIG_ARM, "trajectory.start_stop_ramp_s=1.0"]
"""The short contact rig (docs/tuning.md): 60 then 90 N over a 10 cm line."""
LOOP_KEYS = {"name", "phase_margin_deg", "gain_margin_db", "bandwidth_hz"}


def test_bandwidth_of_an_integrator_loop_is_its_crossover():
    """L = ω_c/(jω): T = ω_c/(jω + ω_c) is −3 dB at ω_c."""
    omega = np.logspace(-2, 3, 4000)
    crossover = 7.0
    L = crossover / (1j * omega)
    assert closed_loop_bandwidth_hz(omega, L) == pytest.approx(crossover / (2 * math.pi),
                                                               rel=1e-3)


def test_pressing_point_holds_the_set_force_at_rest():
    from uuv_drake.analysis.linear_parts import flat_discrete_state
    from uuv_drake.analysis.press_side import (
        build_press_side,
        contact_stiffness,
        find_pressing_point,
    )

    scenario = load_scenario("barrel_cleaning", [RIG_ARM])
    side = build_press_side(scenario)
    point = find_pressing_point(side, scenario, 60.0)
    assert point.force_N == pytest.approx(60.0, rel=1e-4)
    # The tool's axis is the approach direction, into the barrel (downward on its top).
    assert point.approach_W[2] < -0.9
    np.testing.assert_allclose(point.X_WG.rotation().matrix()[:, 2], point.approach_W,
                               atol=0.02)
    # The holding inputs keep it at rest: one step from rest barely moves.
    x_next = flat_discrete_state(side.system.EvalUniquePeriodicDiscreteUpdate(point.context))
    nq = side.plant.num_positions()
    assert np.abs(x_next[nq:side.plant.num_multibody_states()]).max() < 1e-6
    # docs/architecture.md: ≈ 56 N/mm at 60 N (hydroelastic tip on steel).
    assert 40e3 < contact_stiffness(side, point) < 80e3


@pytest.mark.parametrize("bandwidth, dob_kept", [(0.0, False), (2.0, True)])
def test_stabiliser_part_keeps_every_state_its_command_depends_on(bandwidth, dob_kept):
    """With the disturbance observer on, its states are in the linearised stabiliser
    (its command depends on them); off, they are not (it leaves them alone)."""
    from uuv_drake.analysis.force_loop import linearize_stabiliser_part
    from uuv_drake.analysis.linear_parts import linearize_stabiliser
    from uuv_drake.control.allocation import WRENCH_SIZE, ThrustAllocator
    from uuv_drake.control.stabiliser import StabiliserConfig, VehicleStabiliser

    config = StabiliserConfig(update_rate_hz=250.0,
                              disturbance_observer_bandwidth_radps=[bandwidth] * WRENCH_SIZE)
    allocator = ThrustAllocator(np.eye(WRENCH_SIZE), -np.inf, np.inf, config.allocation)
    inertia = np.array([60.0, 180.0, 190.0, 500.0, 500.0, 500.0])
    part = linearize_stabiliser_part(VehicleStabiliser(config, allocator, inertia,
                                                       rotor_time_constant_s=0.1))
    assert {"integral", "rotor", "arm_previous"} <= set(part.groups)
    assert ({"dob_z", "dob_r", "thrust_lagged"} <= set(part.groups)) == dob_kept
    assert bool({"dob_z", "dob_r", "thrust_lagged"} & set(part.groups)) == dob_kept
    # No state is left that only holds itself (an eigenvalue of exactly 1 but the
    # integral's).
    z = np.linalg.eigvals(part.A)
    assert np.sum(np.isclose(z, 1.0, atol=1e-9)) <= WRENCH_SIZE + (2 * WRENCH_SIZE
                                                                   if dob_kept else 0)
    # The hover loop's stabiliser part keeps the same states (its command: the wrench).
    Ac, _, Cc = linearize_stabiliser(VehicleStabiliser(config, allocator, inertia))
    assert Ac.shape[0] == (WRENCH_SIZE * (5 if dob_kept else 2))
    assert Cc.shape == (WRENCH_SIZE, Ac.shape[0])


def test_force_loop_with_the_exact_belief_is_stable_with_margins():
    """The rig's force loop at 60 N with the controllers' friction belief exact: no mode
    grows, no structurally neutral direction is left (the pose filters' memories on
    SO(3)'s tangent space), and the margins and bandwidth of docs/analysis.md."""
    from uuv_drake.analysis.force_loop import build_force_loop_model
    from uuv_drake.analysis.force_loop_report import force_loop_report

    scenario = load_scenario("barrel_cleaning",
                             [*RIG, "controller_model.joint_coulomb_friction=0.0"])
    model = build_force_loop_model(scenario, 60.0)
    assert model.sources.stabiliser_ins and model.sources.arm_axial_ins
    M, _, _, _ = model.assemble()
    z = np.linalg.eigvals(M)
    assert np.abs(z).max() < 1.0
    assert not np.any(np.abs(z - 1.0) < 1e-6)
    report = force_loop_report(model, frequency_points=300, step_s=0.5)
    assert report.stable
    assert 40.0 < report.phase_margin_deg < 60.0
    assert 8.0 < report.gain_margin_dB < 14.0
    assert 20.0 < report.bandwidth_hz < 40.0


def test_analyze_hover_json_is_one_document_of_the_hover_loops(capsys):
    assert main(["analyze", "hover", "--json"]) == 0
    document = json.loads(capsys.readouterr().out)
    names = [loop["name"] for loop in document["loops"]]
    assert names == [f"vehicle_{d}" for d in ("roll", "pitch", "yaw", "x", "y", "z")]
    for loop in document["loops"]:
        assert LOOP_KEYS <= set(loop)
        assert loop["phase_margin_deg"] > 45.0
        assert loop["gain_margin_db"] > 6.0
        assert 0.05 < loop["bandwidth_hz"] < 5.0


def test_analyze_bad_input_is_one_line_not_a_traceback(capsys):
    assert main(["analyze", "no_such_scenario", "--json"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("uuv-drake: error:") and "Traceback" not in err
    assert main(["analyze", "hover", "--set", "navigation.delay_s=-1"]) == 2
    assert "Traceback" not in capsys.readouterr().err


@pytest.mark.slow
def test_analyze_barrel_cleaning_json_gives_the_force_loops_and_plots(capsys, tmp_path):
    """The default experiment end to end: the force loops at 60 and 90 N and the hover
    loops in one document, the Bode and step plots written."""
    rc = main(["analyze", "barrel_cleaning", "--json", "--plots", str(tmp_path)])
    document = json.loads(capsys.readouterr().out)
    assert rc == (0 if document["stable"] else 1)
    names = [loop["name"] for loop in document["loops"]]
    assert names[:2] == ["force", "force_90N"]
    for loop in document["loops"][:2]:
        assert LOOP_KEYS <= set(loop)
        assert loop["phase_margin_deg"] > 30.0 and loop["gain_margin_db"] > 6.0
    assert {p.name for p in tmp_path.iterdir()} == {"force_loop_bode.png",
                                                    "force_loop_step.png"}


@pytest.mark.slow
def test_nonlinear_force_step_beside_the_linear_prediction(tmp_path):
    """The rig's 60 -> 90 N step, simulated (the true normal force from the plant's
    contact), beside the linear force loop at 60 N driven by the same logged set-force
    ramp (from 22.72 s, 60 -> 90 N in 1.0 s). Measured (docs/analysis.md): the force
    crosses 75 N at 0.47 s (linear 0.48 s), rises 10-90 % in 0.62 s (0.58 s), peaks at
    90.7 N (90.4 N) in the first 1.5 s, and the two differ by 0.53 N rms over 3 s."""
    from uuv_drake.analysis.force_loop import build_force_loop_model
    from uuv_drake.analysis.force_loop_report import response_to_logged_setpoint
    from uuv_drake.run import run_scenario

    scenario = load_scenario("barrel_cleaning", [
        *RIG, "duration_s=26.5", "output.recording=false", "output.plots=false",
        "output.diagram_svg=false"])
    logs = run_scenario(scenario, tmp_path / "rig", progress=False).logs
    t, setpoint = logs["force_setpoint_N"][0], logs["force_setpoint_N"][1][0]
    t_contact, contact = logs["tool_contact_W"]
    normal = -np.einsum("ik,ik->k", contact[:3], contact[7:10])
    t0 = t[np.flatnonzero((setpoint[1:] > 60.01) & (setpoint[:-1] <= 60.01))[-1]]
    model = build_force_loop_model(scenario, 60.0)
    linear = response_to_logged_setpoint(model, t, setpoint, t0, 3.0)
    nonlinear = np.interp(linear["t"], t_contact - t0, normal)

    def crossing(y, level):
        return linear["t"][np.argmax(y >= level)]

    early = linear["t"] <= 1.5
    print("75 N at {:.3f} / {:.3f} s; 63-87 N rise {:.3f} / {:.3f} s; peak {:.2f} / {:.2f} N; "
          "rms difference {:.2f} N (nonlinear / linear)".format(
              crossing(nonlinear, 75.0), crossing(linear["force"], 75.0),
              crossing(nonlinear, 87.0) - crossing(nonlinear, 63.0),
              crossing(linear["force"], 87.0) - crossing(linear["force"], 63.0),
              nonlinear[early].max(), linear["force"][early].max(),
              np.sqrt(np.mean((nonlinear - linear["force"]) ** 2))))
    for name, y in (("nonlinear", nonlinear), ("linear", linear["force"])):
        assert y[-1] == pytest.approx(90.0, abs=2.0), name
    assert crossing(nonlinear, 75.0) == pytest.approx(crossing(linear["force"], 75.0),
                                                      abs=0.05)
    rise_nl = crossing(nonlinear, 87.0) - crossing(nonlinear, 63.0)
    rise_l = crossing(linear["force"], 87.0) - crossing(linear["force"], 63.0)
    assert rise_nl == pytest.approx(rise_l, rel=0.2)
    assert nonlinear[early].max() == pytest.approx(linear["force"][early].max(), abs=2.0)
    assert np.sqrt(np.mean((nonlinear - linear["force"]) ** 2)) < 1.0
