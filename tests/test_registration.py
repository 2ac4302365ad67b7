"""Registration (the paper's eq. (1)): recovery of random rigid transforms from partial scans."""

import time

import numpy as np
import pytest
from _synthetic import barrel_mesh, finite, in_view_scan, merge, plane_mesh, scan
from scipy.spatial.transform import Rotation

from uuv_drake.perception import registration as reg
from uuv_drake.perception import symmetry as sym
from uuv_drake.perception.api import identify
from uuv_drake.perception.baseline import open3d_baseline_register
from uuv_drake.perception.clouds import axis_angle_matrix, principal_extents
from uuv_drake.perception.io import load_model
from uuv_drake.perception.segmentation import segment_object

N_TRANSFORMS = 30
MAX_POSITION_ERROR_M = 1e-3
MAX_ROTATION_ERROR_DEG = 0.2


@pytest.fixture(scope="module")
def barrel():
    surface = barrel_mesh()
    model = load_model(surface)
    prepared = reg.prepare_model(model.points, model.normals, symmetry=sym.BARREL_SYMMETRY)
    return surface, model, prepared


def test_random_rigid_transforms_recovered(barrel):
    """30 random poses (any rotation, ≤ 0.5 m shift), noisy partial scans → ≤ 1 mm, ≤ 0.2°."""
    surface, _, prepared = barrel
    rng = np.random.default_rng(4)
    errors = []
    for _ in range(N_TRANSFORMS):
        X_CO, grid = in_view_scan(surface, rng, width=640, height=360)
        result = reg.register(prepared, finite(grid))
        errors.append((
            np.linalg.norm(result.X_SM[:3, 3] - X_CO[:3, 3]),
            sym.rotation_error_deg(result.X_SM[:3, :3], X_CO[:3, :3], sym.BARREL_SYMMETRY),
        ))  # fmt: skip
    errors = np.array(errors)
    assert errors[:, 0].max() <= MAX_POSITION_ERROR_M, errors[:, 0]
    assert errors[:, 1].max() <= MAX_ROTATION_ERROR_DEG, errors[:, 1]


def test_rotation_error_modulo_symmetry():
    R = axis_angle_matrix(np.array([1.0, 0, 0]), 1.0)  # about the barrel axis: no error
    assert sym.rotation_error_deg(R, np.eye(3), sym.BARREL_SYMMETRY) == pytest.approx(0, abs=1e-6)
    F = axis_angle_matrix(np.array([0, 0, 1.0]), np.pi)  # end-for-end flip: no error
    assert sym.rotation_error_deg(F, np.eye(3), sym.BARREL_SYMMETRY) == pytest.approx(0, abs=1e-6)
    T = axis_angle_matrix(np.array([0, 1.0, 0]), np.radians(10))
    assert sym.rotation_error_deg(T, np.eye(3), sym.BARREL_SYMMETRY) == pytest.approx(10)
    S = axis_angle_matrix(np.array([0, 0, 1.0]), np.radians(72 + 3))
    assert sym.rotation_error_deg(S, np.eye(3), sym.STARFISH_SYMMETRY) == pytest.approx(3)
    assert sym.rotation_error_deg(S, np.eye(3)) == pytest.approx(75)


def test_start_rotations_pruned_by_symmetry():
    full = sym.start_rotations(72, 40.0)
    barrel = sym.start_rotations(72, 40.0, sym.BARREL_SYMMETRY)
    starfish = sym.start_rotations(72, 40.0, sym.STARFISH_SYMMETRY)
    assert len(barrel) < len(starfish) < len(full)
    for R in full:
        assert np.allclose(R @ R.T, np.eye(3), atol=1e-9)


def test_hidden_point_removal_sphere_keeps_camera_facing_points():
    rng = np.random.default_rng(0)
    normals = rng.normal(size=(4000, 3))
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    center, radius, camera = np.array([0.0, 0.0, 2.0]), 0.3, np.zeros(3)
    points = center + radius * normals
    visible = reg.remove_hidden_points(points, camera, normals=normals)
    view = camera - points[visible]
    assert np.all(np.einsum("ij,ij->i", normals[visible], view) > 0.0)
    facing = np.einsum("ij,ij->i", normals, camera - points) > 0
    assert visible.sum() > 0.95 * facing.sum()
    # HPR alone (no normals) is approximate only at the silhouette: within 95° of the view.
    alone = reg.remove_hidden_points(points, camera)
    view = camera - points[alone]
    cos = np.einsum("ij,ij->i", normals[alone], view) / np.linalg.norm(view, axis=1)
    assert np.all(cos > np.cos(np.radians(95.0)))


def test_nearest_grid_finds_a_point_within_a_cell_of_the_nearest():
    """The coarse ICP's look-up: the point it finds is at most 2√3 cells farther than the
    true nearest (cKDTree), and nothing beyond the bound or outside the grid."""
    from scipy.spatial import cKDTree

    from uuv_drake.perception.clouds import NearestGrid

    rng = np.random.default_rng(3)
    cloud = rng.normal(size=(700, 3)) * [0.1, 0.05, 0.03]
    cell, bound = 0.004, 0.03
    grid = NearestGrid(cloud, cell, bound)
    queries = rng.normal(size=(5000, 3)) * [0.12, 0.07, 0.05]
    d, idx = grid.query(queries, distance_upper_bound=bound)
    exact, _ = cKDTree(cloud).query(queries)
    found = np.isfinite(d)
    assert found.mean() > 0.5
    assert np.allclose(d[found], np.linalg.norm(queries[found] - cloud[idx[found]], axis=1))
    # The cell nearest the query's cell holds a point within 2√3 cells of the nearest's
    # distance (half a diagonal from query to its cell's centre, one from there to the
    # nearest's cell, half a diagonal within the cell found).
    slack = 2.0 * np.sqrt(3.0) * cell
    assert np.all(d[found] <= exact[found] + slack)
    assert np.mean(d[found] - exact[found] < 1e-12) > 0.5  # mostly the nearest itself
    assert np.all(d[found] <= bound) and np.all(idx[~found] == len(cloud))
    assert np.all(exact[~found] > bound - slack)  # a miss is (nearly) a true miss
    far = grid.query(np.array([[5.0, 0.0, 0.0], [-5.0, -5.0, -5.0]]), bound)
    assert np.all(np.isinf(far[0])) and np.all(far[1] == len(cloud))


def test_mesh_visibility_is_exact_on_an_occluded_mesh():
    """A mesh model's hidden-point step casts rays on its mesh (in the model frame, under the
    pose): a small square 1 m from the camera in front of a large one at 1.5 m hides exactly
    the back points whose line of sight crosses it; the front points are all seen."""
    rng = np.random.default_rng(6)
    front, back = plane_mesh([0, 0, 1.0], [0, 0, -1], 0.1), plane_mesh([0, 0, 1.5], [0, 0, -1], 0.3)
    mesh_C = merge([front, back])
    uv = rng.uniform(-1.0, 1.0, size=(4000, 2))
    points_C = np.vstack([np.c_[0.1 * uv[:2000], np.full(2000, 1.0)],
                          np.c_[0.3 * uv[2000:], np.full(2000, 1.5)]])  # fmt: skip
    normals_C = np.tile([0.0, 0.0, -1.0], (len(points_C), 1))
    behind_front = np.all(np.abs(points_C[:, :2]) / points_C[:, 2:] < 0.1, axis=1)
    truth = ~(behind_front & (points_C[:, 2] > 1.2))
    X_SM = np.eye(4)
    X_SM[:3, :3], X_SM[:3, 3] = Rotation.random(random_state=rng).as_matrix(), [0.3, -0.2, 0.4]
    X_MS = np.linalg.inv(X_SM)
    mesh_M = mesh_C.transformed(X_MS, "O")
    visible = reg._visible(points_C, normals_C, np.zeros(3), True, reg.RegistrationParams(),
                           surface=mesh_M, X_SM=X_SM)  # fmt: skip
    # Lines of sight that graze the front square's edge (within 2 mm of it) are left out.
    edge = np.abs(np.max(np.abs(points_C[:, :2]) / points_C[:, 2:], axis=1) - 0.1) < 2e-3
    assert np.array_equal(visible[~edge], truth[~edge])
    assert truth.sum() < len(truth) - 200  # the front square hides a good part of the back


def test_segment_object_on_seabed_and_timing(barrel):
    """Barrel lying on a seabed plane: the plane is removed, the barrel cluster chosen."""
    surface, model, _ = barrel
    X = np.eye(4)
    X[:3, 3] = [0.0, 0.1, 1.0]
    seabed = plane_mesh([0.0, 0.1 + 0.3, 1.0], [0.0, -1.0, -0.3])
    grid = scan(merge([surface.transformed(X, "C"), seabed]), np.random.default_rng(1),
                width=640, height=360)  # fmt: skip
    seg = segment_object(finite(grid), principal_extents(model.points))
    assert seg.plane is not None
    assert np.linalg.norm(seg.points.mean(axis=0) - X[:3, 3]) < 0.25
    t0 = time.perf_counter()
    result = identify(surface, grid, symmetry=sym.BARREL_SYMMETRY)
    elapsed = time.perf_counter() - t0
    assert result.accepted, result.reason
    assert np.linalg.norm(result.pose[:3, 3] - X[:3, 3]) < 2e-3
    print(f"identify on {grid.shape[1]}x{grid.shape[0]}: {elapsed * 1e3:.0f} ms")


def test_open3d_baseline_runs(barrel):
    surface, model, _ = barrel
    _, grid = in_view_scan(surface, np.random.default_rng(2), width=320, height=180)
    X, fitness, _, ms = open3d_baseline_register(model.points, finite(grid))
    assert X.shape == (4, 4) and 0.0 <= fitness <= 1.0 and ms > 0


@pytest.fixture(scope="module")
def barrel_on_seabed():
    X = np.eye(4)
    X[:3, 3] = [0.0, 0.1, 1.0]
    return X, plane_mesh([0.0, 0.4, 1.0], [0.0, -1.0, -0.3])


def test_symmetric_object_without_its_symmetry_is_ambiguous(barrel, barrel_on_seabed):
    """The barrel without its declared symmetry: turns about its axis fit and verify alike,
    so the answer is ambiguous with the candidates; declared, it is one pose."""
    surface, _, _ = barrel
    X, seabed = barrel_on_seabed
    grid = scan(merge([surface.transformed(X, "C"), seabed]), np.random.default_rng(1),
                width=640, height=360)  # fmt: skip
    plain = identify(surface, grid)
    assert plain.accepted and plain.ambiguous, plain.candidates
    assert sum(c["accepted"] for c in plain.candidates) >= 2
    assert "ambiguous" in plain.reason
    declared = identify(surface, grid, symmetry=sym.BARREL_SYMMETRY)
    assert declared.accepted and not declared.ambiguous


def test_near_symmetric_object_resolved_by_the_verification(barrel, barrel_on_seabed):
    """A barrel with a knob on the side facing the camera: the pose turned 180° about the
    axis fits almost as well (the knob is a few % of the points) but does not verify."""
    from _synthetic import box_mesh

    from uuv_drake.geometry import TriangleSurface

    surface, _, _ = barrel
    X, seabed = barrel_on_seabed
    X_knob = np.eye(4)
    X_knob[:3, 3] = [0.2, 0.0, -0.31]  # on the barrel's −z side, toward the camera
    both = merge([surface, box_mesh((0.12, 0.12, 0.1)).transformed(X_knob, "O")])
    model = TriangleSurface(both.vertices, both.triangles, "O")
    grid = scan(merge([model.transformed(X, "C"), seabed]), np.random.default_rng(1),
                width=640, height=360)  # fmt: skip
    result = identify(model, grid)
    assert result.accepted and not result.ambiguous, result.candidates
    assert len(result.candidates) >= 2 and not all(c["accepted"] for c in result.candidates)
    assert np.linalg.norm(result.pose[:3, 3] - X[:3, 3]) < 2e-3
    assert sym.rotation_error_deg(result.pose[:3, :3], X[:3, :3]) < 1.0
