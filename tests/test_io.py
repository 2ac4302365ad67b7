"""Loading scene clouds and models; bad input gives one-line InputDataError messages.

Damaged files (cut short, or not of the format their name says) are "unreadable", naming the
file and why, never a cloud with "no points"; only millimetre-sized coordinates get the
"scale by 0.001" hint.
"""

from pathlib import Path

import numpy as np
import pytest
from _synthetic import barrel_mesh

from uuv_drake.errors import InputDataError
from uuv_drake.geometry import TriangleSurface
from uuv_drake.perception.io import ModelParams, check_cloud, load_model, load_scene
from uuv_drake.perception.segmentation import segment_object

DATA = Path(__file__).parents[1].parent / "shared" / "data"
MUG_SCAN = DATA / "table_scene_mug_stereo_textured.pcd"


def _write_ply(path: Path, points: np.ndarray) -> None:
    header = f"ply\nformat ascii 1.0\nelement vertex {len(points)}\n"
    header += "property float x\nproperty float y\nproperty float z\nend_header\n"
    path.write_text(header + "".join(f"{x} {y} {z}\n" for x, y, z in points))


def _pcd_header(n_points: int, width: int, height: int, data: str) -> str:
    return (
        "# .PCD v0.7\nVERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\n"
        f"WIDTH {width}\nHEIGHT {height}\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS {n_points}\n"
        f"DATA {data}\n"
    )


def _write_pcd(path: Path, points: np.ndarray, width: int, height: int) -> None:
    header = _pcd_header(len(points), width, height, "ascii")
    path.write_text(header + "".join(f"{x} {y} {z}\n" for x, y, z in points))


def _write_binary_pcd(path: Path, points: np.ndarray, width: int, height: int) -> None:
    header = _pcd_header(len(points), width, height, "binary").encode()
    path.write_bytes(header + np.asarray(points, "<f4").tobytes())


def _write_mesh_ply(path: Path, vertices: np.ndarray, triangles: np.ndarray) -> None:
    header = f"ply\nformat ascii 1.0\nelement vertex {len(vertices)}\n"
    header += "property float x\nproperty float y\nproperty float z\n"
    header += f"element face {len(triangles)}\nproperty list uchar int vertex_indices\nend_header\n"
    body = "".join(f"{x} {y} {z}\n" for x, y, z in vertices)
    body += "".join(f"3 {a} {b} {c}\n" for a, b, c in triangles)
    path.write_text(header + body)


def _cloud(n: int = 300, seed: int = 0) -> np.ndarray:
    """A metre-scale cloud 1 m in front of the camera."""
    return np.random.default_rng(seed).uniform(-0.5, 0.5, size=(n, 3)) + [0, 0, 1]


def _one_line_error(exc_info) -> str:
    message = str(exc_info.value)
    assert "\n" not in message and message
    return message


@pytest.mark.skipif(not MUG_SCAN.exists(), reason=f"real stereo scan not found at {MUG_SCAN}")
def test_real_stereo_scan_loads_organised_and_table_found():
    scene = load_scene(MUG_SCAN)
    assert scene.grid is not None and scene.grid.shape == (480, 640, 3)
    assert np.isnan(scene.grid).any()
    assert np.isfinite(scene.points).all() and 100_000 < len(scene.points) < 640 * 480
    # The table is the dominant plane; the mug (≈ 10 cm) is the cluster of that size.
    mug_extent = np.array([0.12, 0.1, 0.1])
    seg = segment_object(scene.points, mug_extent)
    assert seg.plane is not None
    normal = seg.plane[:3] / np.linalg.norm(seg.plane[:3])
    on_table = np.abs(scene.points @ seg.plane[:3] + seg.plane[3]) / np.linalg.norm(seg.plane[:3])
    assert (on_table < 0.01).mean() > 0.15
    assert abs(normal[2]) > 0.3  # the table is seen from above, not edge-on


def test_scene_formats_round_trip(tmp_path):
    rng = np.random.default_rng(0)
    P = rng.uniform(-0.5, 0.5, size=(300, 3)) + [0, 0, 1]
    _write_ply(tmp_path / "s.ply", P)
    np.savetxt(tmp_path / "s.xyz", P)
    grid = P.reshape(15, 20, 3).copy()
    grid[0, :5] = np.nan
    _write_pcd(tmp_path / "s.pcd", grid.reshape(-1, 3), 20, 15)
    for name in ("s.ply", "s.xyz"):
        np.testing.assert_allclose(load_scene(tmp_path / name).points, P, atol=1e-5)
    scene = load_scene(tmp_path / "s.pcd")
    assert scene.grid.shape == (15, 20, 3) and len(scene.points) == 295


def test_model_from_mesh_samples_at_density(tmp_path):
    surface = barrel_mesh()
    m = load_model(surface, params=ModelParams(spacing_m=0.02))
    area = 2 * np.pi * 0.29 * 0.88 + 2 * np.pi * 0.29**2
    assert 0.8 * area / 0.02**2 < len(m.points) < 1.3 * area / 0.02**2
    np.testing.assert_allclose(np.linalg.norm(m.normals, axis=1), 1.0)
    mesh = surface.to_open3d()
    import open3d as o3d

    o3d.io.write_triangle_mesh(str(tmp_path / "barrel.stl"), mesh)
    m2 = load_model(tmp_path / "barrel.stl", params=ModelParams(spacing_m=0.02))
    assert m2.surface is not None and len(m2.points) > 1000
    m3 = load_model(surface, params=ModelParams(spacing_m=0.03, sampling="poisson_disk"))
    assert len(m3.points) > 100


def test_bad_inputs_one_line_errors(tmp_path):
    _write_ply(tmp_path / "empty.ply", np.zeros((0, 3)))
    with pytest.raises(InputDataError) as e:
        load_scene(tmp_path / "empty.ply")
    assert "no points" in _one_line_error(e)

    _write_pcd(tmp_path / "nan.pcd", np.full((6, 3), np.nan), 3, 2)
    with pytest.raises(InputDataError) as e:
        load_scene(tmp_path / "nan.pcd")
    assert "NaN" in _one_line_error(e)

    rng = np.random.default_rng(0)
    mm = (rng.uniform(-0.5, 0.5, size=(2000, 3)) + [0, 0, 1.5]) * 1000.0
    np.savetxt(tmp_path / "mm.xyz", mm)
    with pytest.raises(InputDataError) as e:
        load_scene(tmp_path / "mm.xyz")
    assert "millimetres" in _one_line_error(e) and "0.001" in str(e.value)

    (tmp_path / "faceless.obj").write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\n")
    with pytest.raises(InputDataError) as e:
        load_model(tmp_path / "faceless.obj")
    assert "no faces" in _one_line_error(e)

    with pytest.raises(InputDataError) as e:
        load_scene(tmp_path / "missing.pcd")
    assert "not found" in _one_line_error(e)

    (tmp_path / "scan.las").write_text("x")
    with pytest.raises(InputDataError) as e:
        load_scene(tmp_path / "scan.las")
    assert "extension" in _one_line_error(e)


def _unreadable_message(exc_info, name: str) -> str:
    message = _one_line_error(exc_info)
    assert "unreadable" in message and name in message, message
    assert "no points" not in message, message
    return message


def test_valid_binary_files_pass_the_header_checks(tmp_path):
    import open3d as o3d

    P = _cloud()
    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(P))
    for name, kwargs in [("b.ply", {}), ("b.pcd", {}), ("c.pcd", {"compressed": True})]:
        o3d.io.write_point_cloud(str(tmp_path / name), pcd, write_ascii=False, **kwargs)
        np.testing.assert_allclose(load_scene(tmp_path / name).points, P, atol=1e-5)
    grid = P.reshape(15, 20, 3).copy()
    grid[3, 4] = np.nan
    _write_binary_pcd(tmp_path / "organised.pcd", grid.reshape(-1, 3), 20, 15)
    assert load_scene(tmp_path / "organised.pcd").grid.shape == (15, 20, 3)
    o3d.io.write_triangle_mesh(str(tmp_path / "barrel.ply"), barrel_mesh().to_open3d())
    assert load_model(tmp_path / "barrel.ply", params=ModelParams(spacing_m=0.05)).surface


@pytest.mark.skipif(not MUG_SCAN.exists(), reason=f"real stereo scan not found at {MUG_SCAN}")
def test_truncated_real_pcd_is_unreadable_not_empty(tmp_path):
    cut = tmp_path / "mug_cut.pcd"
    cut.write_bytes(MUG_SCAN.read_bytes()[:5000])  # binary_compressed, cut in its data
    with pytest.raises(InputDataError) as e:
        load_scene(cut)
    assert "truncated" in _unreadable_message(e, "mug_cut.pcd")


@pytest.mark.parametrize("data", ["ascii", "binary"])
def test_truncated_pcd_is_unreadable(tmp_path, data):
    full, cut = tmp_path / "full.pcd", tmp_path / "cut.pcd"
    write = _write_pcd if data == "ascii" else _write_binary_pcd
    write(full, _cloud(), 300, 1)
    raw = full.read_bytes()
    cut.write_bytes(raw[: len(raw) - len(raw) // 3])
    with pytest.raises(InputDataError) as e:
        load_scene(cut)
    assert "truncated" in _unreadable_message(e, "cut.pcd")
    # A header cut off before its DATA line is no PCD at all.
    cut.write_bytes(raw[:60])
    with pytest.raises(InputDataError) as e:
        load_scene(cut)
    assert "DATA" in _unreadable_message(e, "cut.pcd")


def test_truncated_ply_is_unreadable(tmp_path):
    import open3d as o3d

    _write_ply(tmp_path / "ascii.ply", _cloud())
    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(_cloud()))
    o3d.io.write_point_cloud(str(tmp_path / "binary.ply"), pcd, write_ascii=False)
    for name in ("ascii.ply", "binary.ply"):
        raw = (tmp_path / name).read_bytes()
        (tmp_path / f"cut_{name}").write_bytes(raw[: len(raw) // 2])
        with pytest.raises(InputDataError) as e:
            load_scene(tmp_path / f"cut_{name}")
        assert "truncated" in _unreadable_message(e, f"cut_{name}")
    # Open3D fills a cut ASCII PLY mesh up; as a model it is unreadable, too.
    surface = barrel_mesh()
    _write_mesh_ply(tmp_path / "mesh.ply", surface.vertices, surface.triangles)
    raw = (tmp_path / "mesh.ply").read_bytes()
    (tmp_path / "cut_mesh.ply").write_bytes(raw[: int(0.9 * len(raw))])
    with pytest.raises(InputDataError) as e:
        load_model(tmp_path / "cut_mesh.ply")
    _unreadable_message(e, "cut_mesh.ply")


def test_files_of_another_format_are_unreadable(tmp_path):
    not_ply = tmp_path / "scan.ply"
    not_ply.write_text("solid cube\n  facet normal 0 0 1\nendsolid cube\n")
    with pytest.raises(InputDataError) as e:
        load_scene(not_ply)
    assert "not a PLY file" in _unreadable_message(e, "scan.ply")
    with pytest.raises(InputDataError) as e:
        load_model(not_ply)
    assert "not a PLY file" in _unreadable_message(e, "scan.ply")

    (tmp_path / "model.obj").write_bytes(bytes(range(256)) * 4)
    with pytest.raises(InputDataError) as e:
        load_model(tmp_path / "model.obj")
    _unreadable_message(e, "model.obj")
    (tmp_path / "model.stl").write_text("not a mesh\n")
    with pytest.raises(InputDataError) as e:
        load_model(tmp_path / "model.stl")
    _unreadable_message(e, "model.stl")
    (tmp_path / "scan.xyz").write_bytes(b"\x89PNG\r\n\x1a\n" + bytes(range(256)))
    with pytest.raises(InputDataError) as e:
        load_scene(tmp_path / "scan.xyz")
    _unreadable_message(e, "scan.xyz")

    (tmp_path / "zero.pcd").write_bytes(b"")
    with pytest.raises(InputDataError) as e:
        load_scene(tmp_path / "zero.pcd")
    assert "empty (0 bytes)" in _one_line_error(e) and "zero.pcd" in str(e.value)


@pytest.mark.parametrize("cloud", [
    np.random.default_rng(0).uniform(-1e6, 1e6, size=(2000, 3)),  # kilometres wide
    _cloud(2000) + 1e6,  # a small cloud 1000 km away
    np.random.default_rng(0).uniform(-1e4, 1e4, size=(30, 3)),  # too sparse in any unit
], ids=["spread", "offset", "sparse"])  # fmt: skip
def test_huge_coordinates_are_implausible_not_millimetres(tmp_path, cloud):
    np.savetxt(tmp_path / "huge.xyz", cloud)
    with pytest.raises(InputDataError) as e:
        load_scene(tmp_path / "huge.xyz")
    message = _one_line_error(e)
    assert "implausible" in message and "huge.xyz" in message
    assert "0.001" not in message and "scale by" not in message
    with pytest.raises(InputDataError) as e:
        check_cloud(cloud, "cloud")
    assert "implausible" in str(e.value)


def test_millimetres_still_get_the_hint():
    mm = _cloud(2000) * 1000.0
    with pytest.raises(InputDataError) as e:
        check_cloud(mm, "scene cloud s.xyz")
    assert "looks like millimetres" in str(e.value) and "0.001" in str(e.value)
    np.testing.assert_allclose(check_cloud(mm / 1000.0, "scene cloud s.xyz"), mm / 1000.0)


def test_model_mesh_with_non_finite_vertices_is_named(tmp_path):
    surface = barrel_mesh()
    V = surface.vertices.copy()
    V[[3, 10, 20]] = np.nan
    _write_mesh_ply(tmp_path / "nan.ply", V, surface.triangles)
    with pytest.raises(InputDataError) as e:
        load_model(tmp_path / "nan.ply")
    assert "model mesh nan.ply has 3 non-finite vertices" in _one_line_error(e)
    obj = "v 0 0 0\nv nan 0 0\nv 0 1 0\nv 1 1 0\nf 1 2 3\nf 1 3 4\n"
    (tmp_path / "nan.obj").write_text(obj)
    with pytest.raises(InputDataError) as e:
        load_model(tmp_path / "nan.obj")
    assert "model mesh nan.obj has 1 non-finite vertices" in _one_line_error(e)
    with pytest.raises(InputDataError) as e:
        load_model(TriangleSurface(V, surface.triangles, "O"))
    assert "has 3 non-finite vertices" in _one_line_error(e)


def test_degenerate_models_are_bad_input(tmp_path):
    np.savetxt(tmp_path / "point.xyz", np.tile([0.1, 0.2, 0.3], (5, 1)))
    with pytest.raises(InputDataError) as e:
        load_model(tmp_path / "point.xyz")
    assert "one place" in _one_line_error(e)
    flat = np.array([[0, 0, 0], [1, 0, 0], [2, 0, 0]])
    with pytest.raises(InputDataError) as e:
        load_model(TriangleSurface(flat, np.array([[0, 1, 2]]), "O"))
    assert "zero-area" in _one_line_error(e)


def test_pcd_viewpoint_is_the_camera_pose(tmp_path):
    grid = _cloud(300).reshape(15, 20, 3)
    header = _pcd_header(300, 20, 15, "ascii").replace("VIEWPOINT 0 0 0 1 0 0 0",
                                                       "VIEWPOINT 0.1 -0.2 0.3 1 0 0 0")
    (tmp_path / "v.pcd").write_text(header + "".join(f"{x} {y} {z}\n" for x, y, z in
                                                     grid.reshape(-1, 3)))  # fmt: skip
    assert load_scene(tmp_path / "v.pcd").viewpoint[:3].tolist() == [0.1, -0.2, 0.3]
    np.savetxt(tmp_path / "s.xyz", grid.reshape(-1, 3))
    assert load_scene(tmp_path / "s.xyz").viewpoint is None
    bad = header.replace("VIEWPOINT 0.1 -0.2 0.3 1 0 0 0", "VIEWPOINT 0.1 nope")
    (tmp_path / "bad.pcd").write_text(bad + "0 0 1\n" * 300)
    with pytest.raises(InputDataError) as e:
        load_scene(tmp_path / "bad.pcd")
    assert "VIEWPOINT" in _one_line_error(e) and "bad.pcd is unreadable" in str(e.value)
