"""Loading scene clouds and models; bad input gives one-line InputDataError messages."""

from pathlib import Path

import numpy as np
import pytest
from _synthetic import barrel_mesh

from uuv_drake.errors import InputDataError
from uuv_drake.perception import registration as reg
from uuv_drake.perception.api import identify_main
from uuv_drake.perception.io import ModelParams, load_model, load_scene

DATA = Path(__file__).parents[1].parent / "shared" / "data"
MUG_SCAN = DATA / "table_scene_mug_stereo_textured.pcd"


def _write_ply(path: Path, points: np.ndarray) -> None:
    header = f"ply\nformat ascii 1.0\nelement vertex {len(points)}\n"
    header += "property float x\nproperty float y\nproperty float z\nend_header\n"
    path.write_text(header + "".join(f"{x} {y} {z}\n" for x, y, z in points))


def _write_pcd(path: Path, points: np.ndarray, width: int, height: int) -> None:
    header = (
        "# .PCD v0.7\nVERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\n"
        f"WIDTH {width}\nHEIGHT {height}\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS {len(points)}\n"
        "DATA ascii\n"
    )
    path.write_text(header + "".join(f"{x} {y} {z}\n" for x, y, z in points))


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
    seg = reg.segment_object(scene.points, mug_extent)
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


def test_cli_bad_input_exit_2(tmp_path, capsys):
    code = identify_main(
        ["--model", str(tmp_path / "nope.obj"), "--scene", str(tmp_path / "x.pcd")]
    )
    assert code == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "not found" in err
