"""Cloud helpers (``uuv_drake.perception.clouds``) that the identification's speed rests on:
each gives what the plain NumPy expression it replaces gives."""

import numpy as np

from uuv_drake.perception.clouds import column_bounds, finite_points, first_per_voxel


def _first_per_voxel_reference(points: np.ndarray, voxel_m: float) -> np.ndarray:
    keys = np.floor(points / voxel_m).astype(np.int64)
    keys -= keys.min(axis=0)
    span = keys.max(axis=0) + 1
    flat = (keys[:, 0] * span[1] + keys[:, 1]) * span[2] + keys[:, 2]
    return np.unique(flat, return_index=True)[1]


def test_first_per_voxel_is_the_first_point_of_each_voxel_in_key_order():
    rng = np.random.default_rng(0)
    for n in (1, 2, 7, 1000, 40000):
        points = rng.uniform(-1.0, 1.0, (n, 3)) + [0.3, -2.0, 1.5]
        for voxel_m in (0.008, 0.1, 3.0):
            np.testing.assert_array_equal(first_per_voxel(points, voxel_m),
                                          _first_per_voxel_reference(points, voxel_m))
    # Many points per voxel, repeated: the first of each, not any.
    points = np.repeat(rng.uniform(0.0, 0.05, (50, 3)), 4, axis=0)
    np.testing.assert_array_equal(first_per_voxel(points, 0.01),
                                  _first_per_voxel_reference(points, 0.01))


def test_column_bounds_and_finite_points_match_numpy():
    rng = np.random.default_rng(1)
    points = rng.normal(size=(5000, 3))
    low, high = column_bounds(points)
    np.testing.assert_array_equal(low, points.min(axis=0))
    np.testing.assert_array_equal(high, points.max(axis=0))
    keys = rng.integers(-50, 50, (300, 2))
    np.testing.assert_array_equal(column_bounds(keys)[0], keys.min(axis=0))
    points[::7, rng.integers(0, 3)] = np.nan
    points[3, 1] = np.inf
    np.testing.assert_array_equal(finite_points(points, "cloud"),
                                  points[np.isfinite(points).all(axis=1)])
