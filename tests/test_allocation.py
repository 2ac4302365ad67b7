"""Thrust allocation: B from the model's thruster frames, exact inside the envelope,
better than clipping outside."""

import numpy as np
import pytest

from uuv_drake.control.allocation import (
    ThrustAllocator,
    check_controls_all_dof,
    clip_allocation,
    vehicle_allocation_matrix,
)
from uuv_drake.errors import ScenarioError

THRUST_MAX_N = 100.0
THRUST_MIN_N = -70.0


@pytest.fixture(scope="module")
def allocator():
    return ThrustAllocator(vehicle_allocation_matrix(), THRUST_MIN_N, THRUST_MAX_N)


def test_matrix_of_the_model_layout_has_full_rank_and_known_columns():
    """models/uuv.sdf: k = 0.8 m, l = 0.35 m, h = 0.2 m (its header comment)."""
    B = vehicle_allocation_matrix()
    assert B.shape == (6, 6)
    assert np.linalg.matrix_rank(B) == 6
    k, l, h = 0.8, 0.35, 0.2
    # T1 at (-k, +l, 0) pushing +x: yaw moment -l, surge force 1.
    np.testing.assert_allclose(B[:, 0], [0, 0, -l, 1, 0, 0], atol=1e-12)
    # T3 at (0, 0, -h) pushing +y: roll moment +h.
    np.testing.assert_allclose(B[:, 2], [h, 0, 0, 0, 1, 0], atol=1e-12)
    # T4 at (+k, 0, 0) pushing +z: pitch moment -k (nose up is -my).
    np.testing.assert_allclose(B[:, 3], [0, -k, 0, 0, 0, 1], atol=1e-12)


def test_a_layout_that_misses_a_dof_is_refused_naming_the_direction():
    B = vehicle_allocation_matrix()
    check_controls_all_dof(B)
    # Without the sway thruster T3 nothing pushes along y.
    with pytest.raises(ScenarioError, match=r"rank 5.*0\.0, 0\.0, 0\.0, 0\.0, 1\.0, 0\.0"):
        check_controls_all_dof(np.delete(B, 2, axis=1))
    with pytest.raises(ScenarioError, match="shape"):
        check_controls_all_dof(B[:5])


def test_wrenches_inside_the_envelope_are_reproduced(allocator):
    rng = np.random.default_rng(3)
    for _ in range(50):
        T_true = rng.uniform(THRUST_MIN_N, THRUST_MAX_N, 6)
        w = allocator.B @ T_true
        T, saturated = allocator.allocate(w)
        assert not saturated
        np.testing.assert_allclose(allocator.B @ T, w, atol=1e-9)


def test_wrenches_outside_the_envelope_beat_clipping_and_respect_limits(allocator):
    rng = np.random.default_rng(4)
    improved = 0
    for _ in range(50):
        T_true = rng.uniform(3 * THRUST_MIN_N, 3 * THRUST_MAX_N, 6)
        T_true[0] = 2.5 * THRUST_MAX_N  # at least one thruster is out of range
        w = allocator.B @ T_true
        T, saturated = allocator.allocate(w)
        assert saturated
        assert np.all(T >= THRUST_MIN_N) and np.all(T <= THRUST_MAX_N)
        error_qp = np.linalg.norm(allocator.B @ T - w)
        error_clip = np.linalg.norm(
            allocator.B @ clip_allocation(allocator.B, w, THRUST_MIN_N, THRUST_MAX_N) - w
        )
        assert error_qp <= error_clip * (1 + 1e-6) + 1e-6
        improved += error_qp < 0.99 * error_clip
    assert improved > 25


def test_thrust_limits_from_the_thruster_config():
    from uuv_drake.control.allocation import thrust_limits_N
    from uuv_drake.plant.thrusters import ThrusterConfig

    config = ThrusterConfig()
    T_min, T_max = thrust_limits_N(config, 6)
    n = config.max_rotor_speed_rps
    np.testing.assert_allclose(T_max, min(config.max_thrust_N, config.k_forward_N_per_rps2 * n**2))
    np.testing.assert_allclose(T_min, -min(config.max_thrust_N, config.k_reverse_N_per_rps2 * n**2))


def test_without_a_failed_thruster_it_gives_nothing_and_the_rest_do_their_best(allocator):
    failed = np.zeros(allocator.B.shape[1], dtype=bool)
    failed[2] = True
    reduced = allocator.without(failed)
    wrench = allocator.B @ np.array([10.0, -5.0, 8.0, 3.0, -2.0, 6.0])
    T = reduced.thrusts(wrench)
    assert T[2] == 0.0
    # The best the other five can do: least squares over them (the QP's weights aside,
    # no worse than the plain least-squares residual by much).
    others = np.delete(allocator.B, 2, axis=1)
    best = np.linalg.lstsq(others, wrench, rcond=None)[0]
    residual = np.linalg.norm(allocator.B @ T - wrench)
    assert residual <= 1.5 * np.linalg.norm(others @ best - wrench) + 1e-6
    assert residual < np.linalg.norm(allocator.B @ np.where(failed, 0.0, allocator.thrusts(
        wrench)) - wrench)  # better than just dropping the failed one's share
