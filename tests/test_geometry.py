"""so3_exp / so3_log (scalar arithmetic) against SciPy's rotation vectors."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from uuv_drake.geometry import cross3, so3_exp, so3_log


@pytest.mark.parametrize("scale", [0.0, 1e-13, 1e-9, 1e-5, 1e-2, 1.0, 3.0])
def test_exp_and_log_match_scipy_down_to_tiny_angles(scale):
    rng = np.random.default_rng(int(1e3 * scale) + 1)
    for _ in range(50):
        direction = rng.normal(size=3)
        w = scale * direction / np.linalg.norm(direction)
        R = Rotation.from_rotvec(w).as_matrix()
        np.testing.assert_allclose(so3_exp(w), R, rtol=0, atol=1e-15)
        np.testing.assert_allclose(so3_log(R), w, rtol=1e-9, atol=1e-15)
        assert so3_exp(w) @ so3_exp(w).T == pytest.approx(np.eye(3), abs=1e-14)


def test_cross3_is_the_cross_product():
    rng = np.random.default_rng(5)
    for _ in range(100):
        a, b = rng.normal(size=3), rng.normal(size=3)
        np.testing.assert_allclose(cross3(a, b), np.cross(a, b), rtol=0, atol=1e-15)
