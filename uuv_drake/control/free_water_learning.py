"""What the force estimate learns in free water: its drives' friction error and a tare.

Sensorless, the contact force is what is left of the load torques once the model's share
is taken away (:mod:`uuv_drake.control.force_estimator`); every error of the controllers'
model (:mod:`uuv_drake.control.controller_model`) is left in it too. Wherever the tool is
in free water (the trajectory's TRANSIT and APPROACH, and the wait before them) that
remainder, the contact's share M_ez, must be zero: what it is instead is the model's
error, observed. Per joint j it is modelled as

    r_j = Δc_j tanh(v_j / v_s) + Δb_j v_j + β_j

the errors of the Coulomb and viscous friction (the drives' law,
:func:`uuv_drake.plant.drives.drive_friction_torque`) and a static part β_j (weight,
buoyancy and centre-of-mass errors at the present pose). A Kalman filter per joint
estimates [Δc, Δb, β]: β walks as the arm moves (its variance grows with the joints'
travel), the friction errors are constants. In contact (PRESS, RUN, DWELL, RELEASE,
RETRACT) nothing is learned and the estimate subtracts Δc tanh(v/v_s) + Δb v + β: the
friction learned in the moves before, and β as it was at the end of the approach, near
the contact pose (the tare that a real system takes just before touching).

The state is a flat vector in the estimator's Context (:data:`STATE_SIZE` values).
"""

import numpy as np

JOINTS = 6
STATE_SIZE = JOINTS * 3 + JOINTS * 9 + JOINTS
"""[x (6 x [Δc, Δb, β]); P (6 x 3 x 3); q at the last update (6)]."""


STATIC_WALK_RATIO = 0.25
"""β's random walk per square root of radian travelled, relative to its prior standard
deviation: the static error changes with the pose over about a radian, and a faster walk
lets β absorb what is friction [-]."""


class FreeWaterLearning:
    """The per-joint Kalman filters (pure: the state lives in a vector the caller keeps).

    ``uncertainty_fraction`` f: the prior standard deviation of each joint's Coulomb and
    viscous friction errors is f times the believed value, of β f times the believed
    Coulomb friction, and β's variance grows by (STATIC_WALK_RATIO f c_j)² per radian the
    joints travel;
    the residual's noise is ``noise_fraction`` times the believed Coulomb friction.
    """

    def __init__(self, coulomb_Nm, viscous_Nms, velocity_scale_radps: float,
                 uncertainty_fraction: float, noise_fraction: float):
        c = np.asarray(coulomb_Nm, dtype=float)
        b = np.asarray(viscous_Nms, dtype=float)
        f = float(uncertainty_fraction)
        self._vs = float(velocity_scale_radps)
        self._P0 = np.zeros((JOINTS, 3, 3))
        self._P0[:, 0, 0] = (f * c) ** 2
        self._P0[:, 1, 1] = (f * b) ** 2
        self._P0[:, 2, 2] = (f * c) ** 2
        self._walk = (STATIC_WALK_RATIO * f * c) ** 2
        self._R = np.maximum(noise_fraction * c, 1e-3) ** 2

    def initial_state(self, q: np.ndarray | None = None) -> np.ndarray:
        x = np.zeros(STATE_SIZE)
        x[18:72] = self._P0.ravel()
        if q is not None:
            x[72:] = q
        return x

    def _regressors(self, v: np.ndarray) -> np.ndarray:
        return np.stack([np.tanh(v / self._vs), v, np.ones(JOINTS)], axis=1)  # (6, 3)

    def correction(self, state: np.ndarray, v: np.ndarray) -> np.ndarray:
        """(6,) the model error to subtract from M_ez at joint velocities ``v`` [N m]."""
        theta = state[:18].reshape(JOINTS, 3)
        return np.einsum("jk,jk->j", self._regressors(v), theta)

    def learn(self, state: np.ndarray, residual: np.ndarray, q: np.ndarray, v: np.ndarray,
              started: bool) -> np.ndarray:
        """The state after one free-water update with the uncorrected M_ez ``residual``."""
        nxt = state.copy()
        theta = nxt[:18].reshape(JOINTS, 3)
        P = nxt[18:72].reshape(JOINTS, 3, 3)
        travel = float(np.abs(q - state[72:]).sum()) if started else 0.0
        P[:, 2, 2] += self._walk * travel
        H = self._regressors(v)
        PH = np.einsum("jab,jb->ja", P, H)
        S = np.einsum("ja,ja->j", H, PH) + self._R
        K = PH / S[:, None]
        innovation = residual - np.einsum("ja,ja->j", H, theta)
        theta += K * innovation[:, None]
        P -= np.einsum("ja,jb->jab", K, PH)
        nxt[72:] = q
        return nxt

    def parameters(self, state: np.ndarray) -> dict:
        """The learned errors, for reports: Coulomb [N m], viscous [N m s/rad], β [N m]."""
        theta = state[:18].reshape(JOINTS, 3)
        return {"coulomb_error_Nm": theta[:, 0].tolist(),
                "viscous_error_Nms": theta[:, 1].tolist(),
                "static_error_Nm": theta[:, 2].tolist()}
