"""The force estimate's free-water learning: friction errors and the static error."""

import numpy as np

from uuv_drake.control.free_water_learning import FreeWaterLearning
from uuv_drake.plant.drives import JointDrivesConfig


def test_learns_friction_errors_from_moves_both_ways_and_predicts_new_speeds():
    drives = JointDrivesConfig()
    c = np.asarray(drives.coulomb_friction_Nm)
    b = np.asarray(drives.viscous_friction_Nms)
    vs = drives.coulomb_velocity_scale_radps
    learning = FreeWaterLearning(c, b, vs, 0.2, 0.1)
    rng = np.random.default_rng(3)
    dc, db, beta = 0.15 * c, -0.12 * b, 0.1 * c  # the model's errors
    state = learning.initial_state()
    dt, q = 0.004, np.zeros(6)
    for k in range(2500):  # 10 s of back-and-forth moves at 0.3 rad/s
        t = k * dt
        v = 0.3 * np.sin(2 * np.pi * t / 4.0 + np.arange(6))
        q = q + v * dt
        residual = dc * np.tanh(v / vs) + db * v + beta + 0.05 * c * rng.standard_normal(6)
        state = learning.learn(state, residual, q, v, started=k > 0)
    learned = learning.parameters(state)
    np.testing.assert_allclose(learned["coulomb_error_Nm"], dc, atol=0.03 * c.max())
    np.testing.assert_allclose(learned["static_error_Nm"], beta, atol=0.03 * c.max())
    v_new = np.full(6, 0.02)  # a slow slide, as along a path
    truth = dc * np.tanh(v_new / vs) + db * v_new + beta
    untrained = learning.correction(learning.initial_state(), v_new)
    assert np.all(untrained == 0.0)
    error = np.abs(learning.correction(state, v_new) - truth)
    assert np.all(error < 0.1 * np.abs(truth) + 0.01 * c)


def test_nothing_learned_with_zero_uncertainty():
    drives = JointDrivesConfig()
    learning = FreeWaterLearning(drives.coulomb_friction_Nm, drives.viscous_friction_Nms,
                                 drives.coulomb_velocity_scale_radps, 0.0, 0.1)
    state = learning.initial_state()
    for k in range(100):
        state = learning.learn(state, np.ones(6), np.full(6, 0.01 * k), np.full(6, 0.1), k > 0)
    assert np.all(learning.correction(state, np.full(6, 0.1)) == 0.0)
