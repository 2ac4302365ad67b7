"""The force loop's analysis: the pressing point, the bandwidth arithmetic, and the
``analyze --json`` form (one JSON document, every loop with its margins and bandwidth)."""

import json
import math

import numpy as np
import pytest

from uuv_drake.analysis.frequency import closed_loop_bandwidth_hz
from uuv_drake.cli import main
from uuv_drake.scenarios import load_scenario

RIG_ARM = "arm.initial_q_rad=[0.34, -0.689, 0.524, 0.0, 0.165, 2.80]"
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
