"""Tool paths: generation, eq. (3) transfer, projection onto a dented + fouled barrel, B-spline."""

from __future__ import annotations

import math

import numpy as np
import pytest
from pydrake.math import RigidTransform, RollPitchYaw, RotationMatrix

from uuv_drake.errors import InputDataError, ScenarioError
from uuv_drake.geometry import TriangleSurface
from uuv_drake.planning.paths import (
    PathConfig,
    SmoothPath,
    SpeedProfile,
    ToolPath,
    barrel_transverse_path,
    drop_tool_sphere,
    eq3_transforms,
    load_path,
    make_model_path,
    project_path,
    save_path_csv,
    transfer_path,
)
from uuv_drake.plant.objects import BARREL_RADIUS_m, Dent, Fouling, barrel_mesh

R_MODEL = 0.29
DENT = Dent(center_axial_m=0.11, center_angle_rad=0.0, depth_m=0.020, radius_m=0.06)
FOULING = Fouling(thickness_m=0.010, center_axial_m=-0.11, extent_axial_m=0.32,
                  center_angle_rad=0.0, extent_angle_rad=2 * np.pi)  # a band all around
HOLE_X = -0.15  # a hole in the scan on the top generatrix, in the fouled band
HOLE_RADIUS = 0.02
X_WO = RigidTransform(RollPitchYaw(0.1, -0.05, 0.7), [1.2, -0.4, -1.3])


def real_barrel(spacing_m: float, keep=None) -> TriangleSurface:
    """The real barrel (hoops, the dent, the fouling band) in W, ~spacing_m triangles;
    ``keep(centroids_O)`` selects triangles (to make a partial scan with a hole)."""
    V, F = barrel_mesh(R_MODEL, 0.88, n_around=round(2 * np.pi * R_MODEL / spacing_m),
                       n_along=round(0.88 / spacing_m), dents=[DENT], fouling=FOULING)
    if keep is not None:
        F = F[keep(V[F].mean(axis=1))]
    return TriangleSurface(V, F, "O").transformed(X_WO, "W")


@pytest.fixture(scope="module")
def barrel():
    """(real surface in W, scan in W): the scan is a coarser triangulation of the real
    surface, its upper part only (what a camera above sees), with a hole."""

    def visible(c):
        hole = np.hypot(c[:, 0] - HOLE_X, np.hypot(c[:, 1], c[:, 2] - R_MODEL)) < HOLE_RADIUS
        return (c[:, 2] > -0.05) & (np.abs(c[:, 0]) < 0.43) & ~hole

    return real_barrel(0.004), real_barrel(0.007, keep=visible)


def distance_to(surface: TriangleSurface, points: np.ndarray) -> np.ndarray:
    import open3d as o3d

    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(o3d.core.Tensor(surface.vertices.astype(np.float32)),
                        o3d.core.Tensor(surface.triangles.astype(np.uint32)))
    return scene.compute_distance(o3d.core.Tensor(points.astype(np.float32))).numpy()


LONGITUDINAL = PathConfig(name="longitudinal")
TRANSVERSE = PathConfig(name="transverse", kind="barrel_transverse", segment_forces_N=[60.0, 90.0],
                        axial_position_m=-0.07)


# --- model paths -----------------------------------------------------------------------


def test_model_paths_lie_on_the_model_with_unit_orthogonal_frames():
    for config in (LONGITUDINAL, TRANSVERSE):
        path = make_model_path(config)
        radius = np.hypot(path.points[:, 1], path.points[:, 2])
        np.testing.assert_allclose(radius, BARREL_RADIUS_m, atol=1e-12)
        np.testing.assert_allclose(np.linalg.norm(path.approach, axis=1), 1.0, atol=1e-12)
        np.testing.assert_allclose(np.sum(path.approach * path.along, axis=1), 0.0, atol=1e-12)
        # a' points into the barrel: toward its axis.
        radial = path.points.copy()
        radial[:, 0] = 0.0
        assert np.all(np.sum(path.approach * radial, axis=1) < 0)
        # b' follows the motion.
        step = np.diff(path.points, axis=0)
        assert np.all(np.sum(step * path.along[:-1], axis=1) > 0)
    lon = make_model_path(LONGITUDINAL)
    assert list(np.unique(lon.force_N)) == [60.0, 90.0] and lon.segment.max() == 2
    assert lon.force_N[0] == 60 and lon.force_N[len(lon) // 2] == 90 and lon.force_N[-1] == 60
    tra = make_model_path(TRANSVERSE)
    np.testing.assert_allclose(tra.points[[0, -1], 2], 0.0, atol=1e-12)  # a semicircle
    assert tra.force_N[0] == 60 and tra.force_N[-1] == 90


def test_bad_path_configs_are_scenario_errors():
    with pytest.raises(ScenarioError, match="unknown kind"):
        make_model_path(PathConfig(kind="spiral"))
    with pytest.raises(ScenarioError, match="segment_fractions"):
        make_model_path(PathConfig(segment_fractions=[0.5, 0.5]))
    with pytest.raises(ScenarioError, match="tool_envelope 'ball' is not one of none, scan"):
        make_model_path(PathConfig(tool_envelope="ball"))


def test_load_path_csv_and_yaml_round_trip(tmp_path):
    path = make_model_path(LONGITUDINAL)
    save_path_csv(tmp_path / "p.csv", path)
    loaded = load_path(tmp_path / "p.csv")
    np.testing.assert_allclose(loaded.points, path.points, atol=1e-6)
    np.testing.assert_allclose(loaded.approach, path.approach, atol=1e-6)
    np.testing.assert_array_equal(loaded.segment, path.segment)
    (tmp_path / "p.yaml").write_text(
        "name: mine\npoints: [[0, 0, 0.29], [0.1, 0, 0.29], [0.2, 0, 0.29]]\n"
        "approach: [0, 0, -1]\nalong: [1, 0, 0]\nforce_N: [50, 50, 70]\n"
    )
    mine = load_path(tmp_path / "p.yaml")
    assert mine.name == "mine" and list(mine.segment) == [0, 0, 1]
    with pytest.raises(InputDataError, match="not found"):
        load_path(tmp_path / "missing.csv")
    (tmp_path / "mm.yaml").write_text(
        "points: [[0, 0, 290], [100, 0, 290]]\napproach: [0, 0, -1]\nalong: [1, 0, 0]\nforce_N: 60\n"
    )
    with pytest.raises(InputDataError, match="millimetres"):
        load_path(tmp_path / "mm.yaml")


# --- transfer, eq. (3) -----------------------------------------------------------------


def test_transfer_is_exact_for_a_known_pose_and_equals_literal_eq3():
    path = make_model_path(TRANSVERSE)
    moved = transfer_path(path, X_WO)
    np.testing.assert_allclose(moved.points, np.array([X_WO @ p for p in path.points]), atol=1e-9)
    R = X_WO.rotation().matrix()
    np.testing.assert_allclose(moved.approach, path.approach @ R.T, atol=1e-9)
    np.testing.assert_allclose(moved.along, path.along @ R.T, atol=1e-9)
    assert moved.frame == "W" and not moved.projected.any()

    # Literal eq. (3) with a non-trivial split M_r2·M_r1 and centroid H_K.
    H_K = np.array([0.02, -0.01, 0.15])
    M_r1 = RotationMatrix(RollPitchYaw(0.3, 0.2, -0.4)).matrix()
    parts = eq3_transforms(X_WO, H_K, M_r1)
    M_r2 = parts.X_Mr2.rotation().matrix()
    H_D = parts.X_HD.translation()
    literal = H_D + (M_r2 @ M_r1 @ (path.points - H_K).T).T
    moved_split = transfer_path(path, X_WO, H_K, M_r1)
    np.testing.assert_allclose(moved_split.points, literal, atol=1e-9)
    np.testing.assert_allclose(moved_split.approach, (M_r2 @ M_r1 @ path.approach.T).T, atol=1e-9)
    np.testing.assert_allclose(parts.composed().GetAsMatrix4(), X_WO.GetAsMatrix4(), atol=1e-12)
    np.testing.assert_allclose(M_r2 @ M_r1, R, atol=1e-12)


# --- projection onto the scanned, dented, fouled barrel ----------------------------------


def test_projection_puts_the_path_on_the_real_surface(barrel):
    real, scan = barrel
    path_W = transfer_path(make_model_path(LONGITUDINAL), X_WO)
    miss = distance_to(real, path_W.points)
    # Without projection the tool would aim up to the dent depth off the real barrel.
    assert miss.max() == pytest.approx(DENT.depth_m, abs=1e-3)

    projected = project_path(path_W, scan, LONGITUDINAL)
    x_O = np.array([X_WO.inverse() @ p for p in projected.points])[:, 0]
    in_hole = np.abs(x_O - HOLE_X) < HOLE_RADIUS - 0.007
    assert in_hole.any() and not projected.projected[in_hole].any()
    assert projected.projected.sum() >= len(projected) - in_hole.sum() - 4
    on = projected.projected
    assert distance_to(real, projected.points[on]).max() < 0.5e-3
    # The hole sits in the fouled part: filling with the neighbours' offset stays on the surface,
    assert distance_to(real, projected.points[~on]).max() < 1.0e-3
    # while falling back to the model point would be a fouling-thickness off.
    model_fill = project_path(path_W, scan, PathConfig(name="m", hole_fill="model"))
    assert distance_to(real, model_fill.points[~model_fill.projected]).max() > 0.8 * FOULING.thickness_m

    # a_j follows the real surface's normal (into it), b_j stays perpendicular: the
    # reference is the fine real mesh's facet normal under each point.
    _, n_real = real.cast(projected.points - 0.05 * projected.approach, projected.approach)
    cos = np.abs(np.sum(projected.approach * n_real, axis=1))
    angle = np.degrees(np.arccos(np.clip(cos, -1.0, 1.0)))
    # Where the surface bends (dent walls tilt up to 28°, the fouling's edge 21°) the
    # normal smoothing blurs a little; on the plain parts a_j is the exact normal.
    flank = FOULING.extent_axial_m / 8
    fouling_edges = FOULING.center_axial_m + np.array([-1, 1]) * (FOULING.extent_axial_m / 2 - flank)
    bent = (np.abs(x_O - DENT.center_axial_m) < DENT.radius_m + 0.01) | (
        np.min(np.abs(x_O[:, None] - fouling_edges), axis=1) < flank + 0.01)
    # (The reference, a facet of 4 mm rings, itself turns by up to κ·4 mm ≈ 6° there.)
    assert angle[on].max() < 6.0
    assert angle[on & ~bent].max() < 1.0  # facets of the two meshes span 0.8° and 1.4°
    np.testing.assert_allclose(np.sum(projected.approach * projected.along, 1), 0.0, atol=1e-12)


def test_projection_along_camera_direction_and_transverse_arc(barrel):
    real, scan = barrel
    path_W = transfer_path(make_model_path(TRANSVERSE), X_WO)
    assert distance_to(real, path_W.points).min() > 0.9 * FOULING.thickness_m  # in the fouled part
    projected = project_path(path_W, scan, TRANSVERSE)
    on = projected.projected
    assert on.mean() > 0.85  # the lowest points of the arc lie below what the camera saw
    assert distance_to(real, projected.points[on]).max() < 0.5e-3
    # The paper's ±o projection (camera straight above): fine near the top, the same hits.
    o_W = X_WO.rotation().matrix() @ np.array([0.0, 0.0, -1.0])
    config_o = PathConfig(name="o", kind="barrel_transverse", projection_direction="camera",
                          axial_position_m=-0.07)
    along_o = project_path(path_W, scan, config_o, o_W=o_W)
    top = np.abs(np.arange(len(path_W)) - len(path_W) // 2) < 20
    assert along_o.projected[top].all()
    assert distance_to(real, along_o.points[top]).max() < 0.5e-3
    with pytest.raises(ScenarioError, match="o_W"):
        project_path(path_W, scan, config_o)


# --- smoothing and timing --------------------------------------------------------------


@pytest.fixture(scope="module")
def smooth(barrel):
    _, scan = barrel
    projected = project_path(transfer_path(make_model_path(LONGITUDINAL), X_WO), scan, LONGITUDINAL)
    return projected, SmoothPath(projected, LONGITUDINAL, speed_mps=0.02, start_stop_ramp_s=2.0)


def test_bspline_passes_through_projected_points_with_bounded_curvature(smooth):
    from scipy.spatial import cKDTree

    projected, path = smooth
    s_fine = np.linspace(0.0, path.length_m, int(path.length_m / 1e-4))
    curve = path.position(s_fine)
    gap, _ = cKDTree(curve).query(projected.points)
    assert gap.max() < 0.2e-3
    kappa = path.curvature(s_fine)
    tool_tip_radius = 0.025
    assert kappa.max() < 1.0 / tool_tip_radius  # a 25 mm tip sphere can follow every bend
    assert kappa.max() > 10.0  # ... and the dent is really there
    # Orientation: z_G = a, x_G = the tangent made perpendicular to a.
    for s_k in np.linspace(0.0, path.length_m, 7):
        R = path.pose(s_k).rotation().matrix()
        a = path.approach(s_k)
        np.testing.assert_allclose(R[:, 2], a, atol=1e-9)
        t = path.tangent(s_k)
        b = t - (t @ a) * a
        np.testing.assert_allclose(R[:, 0], b / np.linalg.norm(b), atol=2e-3)


def test_speed_is_the_set_speed_between_smooth_start_and_stop(smooth):
    _, path = smooth
    timing = path.timing
    assert timing.duration_s == pytest.approx(path.length_m / 0.02 + 2.0)
    dt = 0.01
    t = np.arange(0.0, timing.duration_s + dt, dt)
    p = path.position(path.s_of_t(t))
    speed = np.linalg.norm(np.diff(p, axis=0), axis=1) / dt
    t_mid = 0.5 * (t[1:] + t[:-1])
    cruise = (t_mid > timing.ramp_s) & (t_mid < timing.duration_s - timing.ramp_s)
    np.testing.assert_allclose(speed[cruise], 0.02, rtol=0.02)
    assert speed[0] < 1e-4 and speed[-1] < 1e-4 and speed.max() < 0.02 * 1.02
    np.testing.assert_allclose(path.s_of_t([0.0, 1e9]), [0.0, path.length_m])


def test_speed_profile_is_smooth_and_consistent():
    profile = SpeedProfile(length_m=0.1, speed_mps=0.02, ramp_s=2.0)
    t = np.linspace(0, profile.duration_s, 2001)
    s = profile.s_of_t(t)
    np.testing.assert_allclose(np.gradient(s, t), profile.sdot_of_t(t), atol=2e-5)
    assert np.all(np.diff(s) >= 0)
    scalar = np.array([profile.at(t_k) for t_k in t])  # the per-step fast path agrees
    np.testing.assert_allclose(scalar[:, 0], s, atol=1e-12)
    np.testing.assert_allclose(scalar[:, 1], profile.sdot_of_t(t), atol=1e-12)
    short = SpeedProfile(length_m=0.01, speed_mps=0.02, ramp_s=2.0)  # too short for full ramps
    assert short.ramp_s == pytest.approx(0.5) and short.s_of_t(short.duration_s) == pytest.approx(0.01)


def test_force_profile_switches_at_segment_boundaries_with_the_ramp(smooth):
    _, path = smooth
    edges = path.segment_edges_m
    assert len(edges) == 2
    # The boundaries stay where they are on the object (thirds of the model line),
    # though the projected path is longer than the model's (dent, fouling).
    x_O = np.array([(X_WO.inverse() @ path.position(e))[0] for e in edges])
    third = LONGITUDINAL.line_length_m / 6
    np.testing.assert_allclose(x_O, [-third, third], atol=LONGITUDINAL.point_spacing_m)
    ramp = LONGITUDINAL.force_ramp_s * 0.02
    assert path.force_ramp_m == pytest.approx(ramp)
    for edge, before, after in zip(edges, (60.0, 90.0), (90.0, 60.0)):
        F = path.force_setpoint(np.array([edge - ramp / 2 - 1e-6, edge, edge + ramp / 2 + 1e-6]))
        np.testing.assert_allclose(F, [before, 0.5 * (before + after), after], atol=1e-6)
    # Monotone inside the ramp, which at the set speed lasts force_ramp_s.
    s = np.linspace(edges[0] - ramp, edges[0] + ramp, 101)
    assert np.all(np.diff(path.force_setpoint(s)) >= 0)
    assert math.isclose(path.force_setpoint(0.0), 60.0) and path.force_setpoint(path.length_m) == 60


def test_reversed_transverse_arc_is_the_same_arc_travelled_backwards():
    forward = barrel_transverse_path(PathConfig(name="t", kind="barrel_transverse",
                                                segment_forces_N=[60.0, 90.0]))
    backward = barrel_transverse_path(PathConfig(name="t", kind="barrel_transverse",
                                                 segment_forces_N=[60.0, 90.0], reverse=True))
    np.testing.assert_allclose(backward.points, forward.points[::-1], atol=1e-12)
    np.testing.assert_allclose(backward.approach, forward.approach[::-1], atol=1e-12)
    np.testing.assert_allclose(backward.along, -forward.along[::-1], atol=1e-12)
    # The force levels follow the travel order: 60 N first, then 90 N.
    assert backward.force_N[0] == 60.0 and backward.force_N[-1] == 90.0


def test_surface_fit_averages_the_scan_noise_and_keeps_the_dent():
    import dataclasses

    # The upper half of the real barrel, triangulated at 4 mm (a stereo cloud is denser
    # still), every vertex off by 1 mm of Gaussian noise.
    real = real_barrel(0.004)
    scan = real_barrel(0.004, keep=lambda c: c[:, 2] > -0.05)
    rng = np.random.default_rng(7)
    noisy = TriangleSurface(scan.vertices + rng.normal(0.0, 1e-3, scan.vertices.shape),
                            scan.triangles, "W")
    path_W = transfer_path(make_model_path(LONGITUDINAL), X_WO)
    fit = dataclasses.replace(LONGITUDINAL, surface_fit_radius_m=0.02)
    raw, fitted = project_path(path_W, noisy, LONGITUDINAL), project_path(path_W, noisy, fit)
    on = raw.projected & fitted.projected
    assert on.sum() > 0.8 * len(path_W)
    e_raw, e_fit = distance_to(real, raw.points[on]), distance_to(real, fitted.points[on])
    rms = lambda e: float(np.sqrt(np.mean(e**2)))
    print(f"projection error RMS: raw hit {1e3 * rms(e_raw):.2f} mm, "
          f"fitted {1e3 * rms(e_fit):.2f} mm")
    # The raw hits follow the noise; the quadric over a 20 mm patch averages it.
    assert rms(e_raw) > 0.4e-3
    assert rms(e_fit) < 0.6 * rms(e_raw)
    # The dent (20 mm deep, 60 mm radius) is still followed: at its centre the fitted
    # points lie on the real (dented) surface within the fit's error, not on the model's.
    x_O = np.array([X_WO.inverse() @ p for p in fitted.points])[:, 0]
    centre = on & (np.abs(x_O - DENT.center_axial_m) < 0.01)
    assert centre.any()
    assert distance_to(real, fitted.points[centre]).max() < 1.5e-3
    # On the noise-free scan the fit moves nothing off the surface (the quadric takes
    # the barrel's curvature: no bias toward its axis).
    clean = project_path(path_W, scan, fit)
    plain = clean.projected & (np.abs(x_O - DENT.center_axial_m) > DENT.radius_m + 0.02)
    assert np.median(distance_to(real, clean.points[plain])) < 0.2e-3


def _noisy_arc_path(seed: int = 2):
    """A 0.2 m arc of radius 0.3 m, points every 5 mm, the approach a_j tilted by
    ±1.5° of noise (a scan's normals) about the inward radial."""
    rng = np.random.default_rng(seed)
    theta = np.linspace(-0.33, 0.33, 41)
    points = 0.3 * np.stack([np.zeros_like(theta), np.sin(theta), np.cos(theta)], axis=1)
    tilt = np.deg2rad(1.5) * rng.normal(size=(len(theta), 2))
    approach = -points / 0.3 + np.stack([tilt[:, 0], tilt[:, 1] * np.cos(theta),
                                         -tilt[:, 1] * np.sin(theta)], axis=1)
    return ToolPath("arc", points, approach, along=[0.0, 1.0, 0.0], segment=0, force_N=60.0,
                    frame="W")


def _angular_rate_jumps(path: SmoothPath) -> float:
    """Largest change of dθ/ds between neighbouring 0.1 mm samples [rad/m]."""
    s = np.linspace(0.01, path.length_m - 0.01, int((path.length_m - 0.02) / 1e-4))
    return float(np.linalg.norm(np.diff(path.omega_per_m(s), axis=0), axis=1).max())


def _slerp_rate_jumps(path: ToolPath, s_points: np.ndarray) -> float:
    """Largest jump of dθ/ds at a point of a tool turned point to point at constant rate
    (a slerp of the approach vectors a_j at arc lengths s_points) [rad/m]."""
    a = path.approach
    angle = np.arccos(np.clip(np.einsum("ij,ij->i", a[1:], a[:-1]), -1.0, 1.0))
    axis = np.cross(a[:-1], a[1:])
    axis /= np.linalg.norm(axis, axis=1, keepdims=True)
    rate = axis * (angle / np.diff(s_points))[:, None]
    return float(np.linalg.norm(np.diff(rate, axis=0), axis=1).max())


def test_orientation_spline_makes_the_tool_turn_smoothly_through_its_points():
    tool_path = _noisy_arc_path()
    config = PathConfig(name="arc", smoothing_rms_m=0.0, smoothing_max_error_m=0.0)
    spline = SmoothPath(tool_path, config, speed_mps=0.02, start_stop_ramp_s=1.0)
    # It passes through every point's a_j (interpolating) ...
    a = spline.approach(spline.s_points)
    cos = np.einsum("ij,ij->i", a, tool_path.approach)
    assert np.degrees(np.arccos(np.clip(cos, -1, 1))).max() < 0.05
    # ... and its angular rate does not jump at the points as a point-to-point slerp's does.
    assert _angular_rate_jumps(spline) < 0.1 * _slerp_rate_jumps(tool_path, spline.s_points)
    # Smoothing at the noise's level within a bound: no a_j farther than the bound, and
    # the tool turns less than half as much (the arc itself turns 3.3 rad/m).
    smoothed = SmoothPath(tool_path, PathConfig(**{
        **config.__dict__, "orientation_smoothing_rms_rad": 0.026,
        "orientation_smoothing_max_error_rad": 0.06}), speed_mps=0.02, start_stop_ramp_s=1.0)
    a = smoothed.approach(smoothed.s_points)
    angle = np.arccos(np.clip(np.einsum("ij,ij->i", a, tool_path.approach), -1, 1))
    assert angle.max() <= 0.06 + 1e-9
    s = np.linspace(0.0, smoothed.length_m, 2000)
    turning = [np.abs(np.linalg.norm(p.omega_per_m(s), axis=1)).mean() for p in (spline, smoothed)]
    assert turning[1] < 0.5 * turning[0]


def _step_profile(x: np.ndarray) -> np.ndarray:
    """Height of a 6 mm step rising over a 21 mm cosine taper (the fouling's edge) [m]:
    its concave foot bends at 15 mm radius, tighter than a 25 mm tool sphere."""
    u = np.clip((x + 0.0105) / 0.021, 0.0, 1.0)
    return 0.006 * 0.5 * (1.0 - np.cos(np.pi * u))


def _step_path(spacing_m: float = 0.005):
    x = np.arange(-0.05, 0.05 + 1e-9, spacing_m)
    points = np.stack([x, np.zeros_like(x), _step_profile(x)], axis=1)
    # The tool axis straight down (into the surface), as a normal averaged wide would be.
    return ToolPath("step", points, approach=[0.0, 0.0, -1.0], along=[1.0, 0.0, 0.0],
                    segment=0, force_N=60.0, frame="W")


def _clearance(centres: np.ndarray, radius: float) -> np.ndarray:
    """Distance of each sphere centre from the dense step profile, minus the radius [m]."""
    x = np.linspace(-0.08, 0.08, 32001)
    profile = np.stack([x, np.zeros_like(x), _step_profile(x)], axis=1)
    d = np.linalg.norm(centres[:, None, :] - profile[None, :, :], axis=2).min(axis=1)
    return d - radius


def test_tool_sphere_dropped_on_a_step_rests_on_it_instead_of_cutting_in():
    r = 0.025
    path = _step_path()
    naive = path.points - r * path.approach
    assert _clearance(naive, r).min() < -1e-3  # the plain offset cuts 1+ mm into the foot
    dropped = drop_tool_sphere(path, r)
    centres = dropped.points - r * dropped.approach
    clearance = _clearance(centres, r)
    # Every sphere now rests on the profile: touching, nowhere inside it (to the 50 µm by
    # which the section, a cubic through points 5 mm apart, misses the cosine taper).
    assert clearance.min() > -5e-5
    assert clearance.max() < 5e-5
    lift = np.linalg.norm(dropped.points - path.points, axis=1)
    assert lift.max() > 1e-3
    # Points on the plain away from the step (> r + taper) are not moved.
    far = np.abs(path.points[:, 0]) > r + 0.011
    assert np.all(lift[far] < 1e-9)


def test_tool_sphere_dropped_on_a_triangulated_surface_and_on_a_convex_arc():
    r = 0.025
    path = _step_path()
    # The same step as a triangulated strip, 1 mm spacing: the sphere rests on it too.
    x = np.linspace(-0.08, 0.08, 161)
    y = np.linspace(-0.03, 0.03, 61)
    X, Y = np.meshgrid(x, y, indexing="ij")
    V = np.stack([X, Y, _step_profile(X)], axis=-1).reshape(-1, 3)
    idx = np.arange(len(x) * len(y)).reshape(len(x), len(y))
    a, b, c, d = idx[:-1, :-1], idx[1:, :-1], idx[1:, 1:], idx[:-1, 1:]
    F = np.concatenate([np.stack([a, b, c], -1).reshape(-1, 3),
                        np.stack([a, c, d], -1).reshape(-1, 3)])
    dropped = drop_tool_sphere(path, r, surface=TriangleSurface(V, F, "W"))
    clearance = _clearance(dropped.points - r * dropped.approach, r)
    assert clearance.min() > -5e-5 and clearance.max() < 5e-5
    # A convex arc (the barrel's section) is flatter than the sphere: nothing moves.
    theta = np.linspace(-0.3, 0.3, 61)
    arc = 0.29 * np.stack([np.zeros_like(theta), np.sin(theta), np.cos(theta)], axis=1)
    on_arc = ToolPath("arc", arc, -arc / 0.29, along=[0.0, 1.0, 0.0], segment=0, force_N=60.0,
                      frame="W")
    np.testing.assert_allclose(drop_tool_sphere(on_arc, r).points, arc, atol=1e-12)
