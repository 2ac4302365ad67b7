"""Verification (the paper's eq. (2)): ray–triangle intersection and accept/reject of poses."""

import itertools

import numpy as np
import pytest
from _synthetic import barrel_mesh, box_mesh, in_view_scan, merge, occlude, plane_mesh, scan
from scipy.spatial.transform import Rotation

from uuv_drake.geometry import TriangleSurface
from uuv_drake.perception import verification as ver
from uuv_drake.perception.io import ModelParams, sample_surface

N_POSES = 34  # × 6 cases = 204 randomized trials
SCAN_W, SCAN_H = 240, 135
CLOUD_MODEL_SPACING_M = 0.005  # the model as a cloud at about a scan's density


def test_ray_triangle_hand_computed():
    v0, v1, v2 = np.array([0.0, 0, 1]), np.array([1.0, 0, 1]), np.array([0.0, 1, 1])
    # Straight down the z axis onto the plane z = 1: t = 1.
    assert ver.ray_triangle_intersect([0.2, 0.2, 0], [0, 0, 1], v0, v1, v2) == pytest.approx(1.0)
    # Non-unit direction: t in its units.
    assert ver.ray_triangle_intersect([0.2, 0.2, 0], [0, 0, 2], v0, v1, v2) == pytest.approx(0.5)
    # Oblique: from (0, 0, 0) toward (0.5, 0.25, 1): t = 1 on the unnormalised direction.
    assert ver.ray_triangle_intersect([0, 0, 0], [0.5, 0.25, 1], v0, v1, v2) == pytest.approx(1.0)
    # Outside the triangle (u + v > 1), behind the origin, and parallel to the plane: misses.
    assert np.isinf(ver.ray_triangle_intersect([0.8, 0.8, 0], [0, 0, 1], v0, v1, v2))
    assert np.isinf(ver.ray_triangle_intersect([0.2, 0.2, 2], [0, 0, 1], v0, v1, v2))
    assert np.isinf(ver.ray_triangle_intersect([0.2, 0.2, 1], [1, 0, 0], v0, v1, v2))
    assert np.isinf(ver.ray_triangle_intersect([0.2, 0.2, 0.5], [1, 1, 0], v0, v1, v2))


def test_raycasting_scene_agrees_with_eq2():
    rng = np.random.default_rng(0)
    V = rng.normal(size=(3, 3)) + [0, 0, 3]
    surface = TriangleSurface(V, np.array([[0, 1, 2]]))
    origins = rng.normal(size=(200, 3)) * 0.3
    directions = (V.mean(axis=0) + rng.normal(size=(200, 3)) * 0.5) - origins
    directions /= np.linalg.norm(directions, axis=1, keepdims=True)
    t_o3d, _ = surface.cast(origins, directions)
    t_ref = np.array([ver.ray_triangle_intersect(o, d, *V) for o, d in zip(origins, directions)])
    assert np.array_equal(np.isfinite(t_o3d), np.isfinite(t_ref))
    hit = np.isfinite(t_ref)
    assert hit.sum() > 20
    np.testing.assert_allclose(t_o3d[hit], t_ref[hit], atol=1e-5)


def test_posed_surface_casts_as_the_transformed_surface():
    """A mesh cast in its own frame under a pose (its scene built once) meets each ray where
    the moved copy does."""
    surface = barrel_mesh()
    rng = np.random.default_rng(2)
    X = np.eye(4)
    X[:3, :3], X[:3, 3] = Rotation.random(random_state=rng).as_matrix(), [0.2, -0.1, 1.5]
    moved, posed = surface.transformed(X, "C"), ver.PosedSurface(surface, X, "C")
    origins = rng.normal(scale=0.3, size=(400, 3))
    directions = X[:3, 3] - origins + rng.normal(scale=0.2, size=(400, 3))
    t_moved, n_moved = moved.cast(origins, directions)
    t_posed, n_posed = posed.cast(origins, directions)
    hit = np.isfinite(t_moved)
    assert 0.3 < hit.mean() and np.array_equal(hit, np.isfinite(t_posed))
    assert np.allclose(t_posed[hit], t_moved[hit], atol=1e-5)
    assert np.allclose(n_posed[hit], n_moved[hit], atol=1e-4)
    assert np.allclose(posed.vertices, moved.vertices)



def test_parallel_cast_meets_what_the_raycasting_scene_meets():
    """The check rays' caster (parallel rays, no BVH) meets a scan-like grid surface with
    holes and a depth step, and a mesh of large triangles, where Open3D's ray casting (eq. 2,
    ``test_raycasting_scene_agrees_with_eq2``) does."""
    rng = np.random.default_rng(3)
    u, v = np.meshgrid(np.linspace(-0.4, 0.4, 80), np.linspace(-0.3, 0.3, 60))
    z = 1.0 + 0.05 * np.sin(6 * u) + rng.normal(scale=0.002, size=u.shape)
    z[:, 50:] += 0.3  # a step: the triangles across it are cut
    grid = np.stack([u * z, v * z, z], -1)
    grid[rng.random(u.shape) < 0.05] = np.nan
    X = np.array([[0, 0, 1, 0.1], [0, 1, 0, 0], [-1, 0, 0, 1.2], [0, 0, 0, 1.0]])
    o = np.array([0.1, -0.05, 1.0]) / np.linalg.norm([0.1, -0.05, 1.0])
    for surface in (ver.grid_triangulate(grid), barrel_mesh().transformed(X, "C")):
        origins = rng.normal(scale=0.25, size=(2000, 3))
        origins -= np.outer(origins @ o, o)
        t = ver.cast_parallel(surface.vertices, surface.triangles, origins, o)
        t_ref, _ = surface.cast(origins, np.broadcast_to(o, origins.shape))
        hit = np.isfinite(t_ref)
        assert 0.2 < hit.mean() < 1.0
        assert np.array_equal(np.isfinite(t), hit)
        np.testing.assert_allclose(t[hit], t_ref[hit], atol=1e-5)


def test_check_path_lies_in_plane_perpendicular_to_o():
    S, H = np.array([0.1, -0.2, 0.0]), np.array([0.3, 0.1, 1.2])
    for kind in ("circle", "line"):
        c, o = ver.check_path(H, S, 0.2, 16, kind=kind)
        assert np.allclose(o, (H - S) / np.linalg.norm(H - S))
        np.testing.assert_allclose((c - S) @ o, 0.0, atol=1e-12)
    c, _ = ver.check_path(H, S, 0.2, 16)
    np.testing.assert_allclose(np.linalg.norm(c - S, axis=1), 0.2)


def test_threshold_grows_with_range():
    t = [ver.acceptance_threshold(z) for z in (0.5, 1.0, 2.0, 5.0)]
    assert all(a < b for a, b in itertools.pairwise(t))
    sigma_1m = 1.0 * 0.2 / (700 * 0.12)
    assert t[1] == pytest.approx(1.5 * sigma_1m + 1.0 / 700)


def test_grid_triangulation_cuts_depth_jumps():
    z = np.ones((20, 20))
    z[:, 10:] = 2.0  # a 1 m step: no triangle may bridge it
    u, v = np.meshgrid(np.arange(20) * 0.005, np.arange(20) * 0.005)
    grid = np.stack([u * z, v * z, z], -1)
    grid[0, 0] = np.nan
    s = ver.grid_triangulate(grid)
    tri_z = s.vertices[s.triangles][..., 2]
    assert np.all(np.ptp(tri_z, axis=1) == 0.0)
    assert len(s.triangles) == 2 * (19 * 18) - 1


@pytest.fixture(scope="module")
def trials():
    """204 randomized trials: correct, 3 cm off, 10° off, a box, object removed, 40 % occluded;
    and 68 with the model given as a cloud (correct, 10° off)."""
    barrel, box = barrel_mesh(), box_mesh()
    rng = np.random.default_rng(7)
    out = {k: [] for k in ("correct", "shift", "rotation", "box", "removed", "occluded",
                           "cloud_correct", "cloud_rotation")}  # fmt: skip
    cloud, _ = sample_surface(barrel, ModelParams(spacing_m=CLOUD_MODEL_SPACING_M))
    for _ in range(N_POSES):
        X, _ = in_view_scan(barrel, rng, max_shift_m=0.3, width=80, height=45)
        background = plane_mesh(X[:3, 3] + [0, 0, 0.6], rng.normal(size=3) * 0.3 + [0, 0, -1])
        obj = barrel.transformed(X, "C")

        def tri(surfaces):
            return ver.grid_triangulate(scan(merge(surfaces), rng, width=SCAN_W, height=SCAN_H))

        def check(scan_surface, X_model):
            return ver.verify(scan_surface, barrel.transformed(X_model, "C"))

        def check_cloud(scan_surface, X_model):
            """The model as a cloud (no faces): its camera-side re-gridding is the surface."""
            points = cloud @ X_model[:3, :3].T + X_model[:3, 3]
            return ver.verify(scan_surface, ver.triangulate_unorganised(points),
                              center=points.mean(axis=0))  # fmt: skip

        scene = tri([obj, background])
        out["correct"].append(check(scene, X))
        d = rng.normal(size=3)
        X_shift = X.copy()
        X_shift[:3, 3] += 0.03 * d / np.linalg.norm(d)
        out["shift"].append(check(scene, X_shift))
        axis = np.cross(X[:3, 0], rng.normal(size=3))  # ⟂ the barrel axis: not a symmetry
        X_rot = X.copy()
        X_rot[:3, :3] = (
            Rotation.from_rotvec(np.radians(10) * axis / np.linalg.norm(axis)).as_matrix()
            @ X[:3, :3]
        )
        out["rotation"].append(check(scene, X_rot))
        out["cloud_correct"].append(check_cloud(scene, X))
        out["cloud_rotation"].append(check_cloud(scene, X_rot))
        out["box"].append(check(tri([box.transformed(X, "C"), background]), X))
        out["removed"].append(check(tri([background]), X))
        grid = scan(merge([obj, background]), rng, width=SCAN_W, height=SCAN_H)
        alone = scan(obj, None, width=SCAN_W, height=SCAN_H)
        occluder_depth = max(np.nanmin(alone[..., 2]) - 0.2, 0.2)
        out["occluded"].append(
            check(ver.grid_triangulate(occlude(grid, alone, 0.4, occluder_depth)), X)
        )
    return out


def test_zero_false_accepts_over_200_trials(trials):
    assert sum(len(v) for v in trials.values()) >= 200
    for case in ("shift", "rotation", "box", "removed", "cloud_rotation"):
        accepted = [r for r in trials[case] if r.accepted]
        assert not accepted, (case, [r.Q_m for r in accepted])


def test_correct_pose_accepted_also_under_40_percent_occlusion(trials):
    for case in ("correct", "occluded", "cloud_correct"):
        rejected = [r.reason for r in trials[case] if not r.accepted]
        assert not rejected, (case, rejected)
