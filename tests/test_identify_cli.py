"""``uuv-drake identify``: its stdout/stderr and exit-status contract.

0 accepted, 1 not accepted, 2 bad input.  With --json stdout is exactly one JSON document
(the result, or {"error": ...} for bad input); bad input is one ``uuv-drake: error:`` line on
stderr and nothing else there, whatever Open3D or Drake print themselves.
"""

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from _synthetic import barrel_mesh, merge, plane_mesh, scan

from uuv_drake.cli import main
from uuv_drake.errors import InputDataError
from uuv_drake.perception import api

MUG_SCAN = (
    Path(__file__).parents[1].parent / "shared" / "data" / "table_scene_mug_stereo_textured.pcd"
)
RESULT_KEYS = ["pose", "fitness", "inlier_rmse_m", "Q_m", "accepted", "time_ms"]


def _write_obj(path: Path, vertices: np.ndarray, triangles: np.ndarray) -> None:
    lines = [f"v {x} {y} {z}" for x, y, z in vertices]
    lines += [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in triangles]
    path.write_text("\n".join(lines) + "\n")


def _write_binary_pcd(path: Path, grid: np.ndarray) -> None:
    H, W, _ = grid.shape
    header = (
        "# .PCD v0.7\nVERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\n"
        f"WIDTH {W}\nHEIGHT {H}\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS {W * H}\nDATA binary\n"
    )
    path.write_bytes(header.encode() + grid.reshape(-1, 3).astype("<f4").tobytes())


@pytest.fixture(scope="module")
def files(tmp_path_factory) -> dict[str, Path]:
    """A barrel model, a scan of it on a seabed, a scan of the seabed alone, and bad files."""
    d = tmp_path_factory.mktemp("identify")
    surface = barrel_mesh()
    _write_obj(d / "barrel.obj", surface.vertices, surface.triangles)
    X_CO = np.eye(4)
    X_CO[:3, 3] = [0.0, 0.1, 1.0]
    seabed = plane_mesh([0.0, 0.4, 1.0], [0.0, -1.0, -0.3])
    rng = np.random.default_rng(1)
    _write_binary_pcd(d / "scene.pcd", scan(merge([surface.transformed(X_CO, "C"), seabed]), rng))
    _write_binary_pcd(d / "seabed.pcd", scan(seabed, rng))
    raw = (d / "scene.pcd").read_bytes()
    (d / "cut.pcd").write_bytes(raw[: len(raw) // 2])
    (d / "fake.ply").write_text("solid cube\nendsolid cube\n")
    (d / "empty.ply").write_text(
        "ply\nformat ascii 1.0\nelement vertex 0\nproperty float x\nproperty float y\n"
        "property float z\nend_header\n"
    )
    (d / "nan.xyz").write_text("nan nan nan\n" * 10)
    np.savetxt(d / "huge.xyz", np.random.default_rng(0).uniform(-1e6, 1e6, size=(500, 3)))
    np.savetxt(d / "mm.xyz", (np.random.default_rng(0).uniform(-0.5, 0.5, (2000, 3)) + 1) * 1e3)
    V = surface.vertices.copy()
    V[500, 0], V[900, 1] = np.nan, np.inf
    _write_obj(d / "nan_model.obj", V, surface.triangles)
    return {p.name: p for p in d.iterdir()}


def _cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "uuv_drake.cli", "identify", *map(str, args)],
                          capture_output=True, text=True, timeout=600, check=False)  # fmt: skip


def _one_error_line(err: str) -> str:
    lines = err.splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("uuv-drake: error: "), err
    return lines[0]


def test_json_stdout_is_exactly_one_document_when_accepted(files):
    result = _cli("--model", files["barrel.obj"], "--scene", files["scene.pcd"], "--json")
    assert result.returncode == 0, result.stderr
    assert result.stdout.endswith("\n") and result.stdout.count("\n") == 1, result.stdout
    answer = json.loads(result.stdout)
    assert list(answer)[:6] == RESULT_KEYS
    assert answer["accepted"] is True
    assert np.linalg.norm(np.asarray(answer["pose"])[:3, 3] - [0.0, 0.1, 1.0]) < 0.01
    assert "Traceback" not in result.stderr


def test_bad_input_in_a_subprocess_is_one_stderr_line_and_one_json_error(files, tmp_path):
    scene = files["cut.pcd"]
    if MUG_SCAN.exists():  # the real scan, cut short in its compressed data
        scene = tmp_path / "mug_cut.pcd"
        scene.write_bytes(MUG_SCAN.read_bytes()[:5000])
    result = _cli("--model", files["barrel.obj"], "--scene", scene, "--json")
    assert result.returncode == 2
    line = _one_error_line(result.stderr)
    assert "unreadable" in line and scene.name in line and "no points" not in line
    assert result.stdout.count("\n") == 1, result.stdout
    assert json.loads(result.stdout) == {"error": line.removeprefix("uuv-drake: error: ")}
    plain = _cli("--model", files["barrel.obj"], "--scene", scene)
    assert plain.returncode == 2 and plain.stdout == ""
    assert _one_error_line(plain.stderr) == line


@pytest.mark.parametrize("as_json", [True, False], ids=["json", "text"])
def test_not_found_is_exit_1(files, capfd, as_json):
    args = ["identify", "--model", str(files["barrel.obj"]), "--scene", str(files["seabed.pcd"])]
    assert main(args + ["--json"] * as_json) == 1
    out, err = capfd.readouterr()
    assert "Traceback" not in err
    if as_json:
        answer = json.loads(out)
        assert answer["accepted"] is False and answer["reason"]
    else:
        assert out.startswith("NOT accepted: ")


@pytest.mark.parametrize("model,scene,needles", [
    ("missing.obj", "scene.pcd", ["model file not found", "missing.obj"]),
    ("barrel.obj", "cut.pcd", ["cut.pcd is unreadable", "truncated"]),
    ("barrel.obj", "fake.ply", ["fake.ply is unreadable", "not a PLY file"]),
    ("fake.ply", "scene.pcd", ["fake.ply is unreadable", "not a PLY file"]),
    ("barrel.obj", "empty.ply", ["empty.ply has no points"]),
    ("barrel.obj", "nan.xyz", ["nan.xyz has only NaN/inf points"]),
    ("barrel.obj", "huge.xyz", ["huge.xyz has implausible coordinates"]),
    ("barrel.obj", "mm.xyz", ["looks like millimetres", "scale by 0.001"]),
    ("nan_model.obj", "scene.pcd", ["model mesh nan_model.obj has 2 non-finite vertices"]),
])  # fmt: skip
@pytest.mark.parametrize("as_json", [True, False], ids=["json", "text"])
def test_bad_input_is_exit_2_with_one_line(files, capfd, model, scene, needles, as_json):
    def path(name):
        return str(files.get(name, Path(files["barrel.obj"]).parent / name))

    args = ["identify", "--model", path(model), "--scene", path(scene)] + ["--json"] * as_json
    assert main(args) == 2
    out, err = capfd.readouterr()  # file descriptors: Open3D's C++ output would show here
    line = _one_error_line(err)
    for needle in needles:
        assert needle in line, line
    if "huge" in scene:
        assert "0.001" not in line
    if as_json:
        assert json.loads(out) == {"error": line.removeprefix("uuv-drake: error: ")}
    else:
        assert out == ""


@pytest.mark.parametrize("args,needle", [
    (["--model", "m.obj"], "required: --scene"),
    (["--model", "m.obj", "--scene", "s.pcd", "--seed", "x"], "--seed"),
    (["--model", "m.obj", "--scene", "s.pcd", "--bogus"], "--bogus"),
])  # fmt: skip
def test_usage_errors_are_one_line_and_json_when_asked(capfd, args, needle):
    assert main(["identify", *args]) == 2
    out, err = capfd.readouterr()
    assert needle in _one_error_line(err) and out == ""
    assert main(["identify", *args, "--json"]) == 2
    out, err = capfd.readouterr()
    assert needle in json.loads(out)["error"] and needle in _one_error_line(err)


def _noisy_identify(fail: bool):
    """Stands in for identify: writes like Open3D's C++ side (straight to the descriptors)."""

    def fake(model, scene, *, seed=0, camera_position=None):
        os.write(1, b"[Open3D WARNING] noise on stdout\n")
        os.write(2, b"[Open3D WARNING] noise on stderr\n")
        print("python noise")
        if fail:
            raise InputDataError("scene cloud s.pcd has no points; pass a non-empty point cloud")
        return api.IdentificationResult(np.eye(4), 0.9, 1e-3, 1e-3, True, 5.0, reason="verified")

    return fake


def test_library_output_never_reaches_stdout(monkeypatch, capfd):
    monkeypatch.setattr(api, "identify", _noisy_identify(fail=False))
    assert main(["identify", "--model", "m.obj", "--scene", "s.pcd", "--json"]) == 0
    out, err = capfd.readouterr()
    assert json.loads(out)["accepted"] is True
    assert "noise on stdout" in err and "noise on stderr" in err  # kept, on stderr

    monkeypatch.setattr(api, "identify", _noisy_identify(fail=True))
    assert main(["identify", "--model", "m.obj", "--scene", "s.pcd", "--json"]) == 2
    out, err = capfd.readouterr()
    assert json.loads(out) == {"error": _one_error_line(err).removeprefix("uuv-drake: error: ")}


def test_help_documents_the_exit_status_and_json_contract(capsys):
    with pytest.raises(SystemExit) as e:
        main(["identify", "--help"])
    assert e.value.code == 0
    out = capsys.readouterr().out
    for needle in ("exit status", "0  the object was found", "1  it was not", "2  bad input",
                   "exactly one JSON document", '{"error": MESSAGE}', "uuv-drake: error:"):  # fmt: skip
        assert needle in out, needle


# The real Kinect-class scene (issue 22): the mug cut out of it is the model, a point cloud.

MUG_TRANSFORMS = [  # (rotation vector [rad], shift [m]) of the model against the scene
    ([0.0, 0.0, 0.0], [0.0, 0.0, 0.0]),
    ([0.0, 0.0, np.pi], [0.5, 0.0, 0.0]),  # 180° about the optical axis
    ([np.pi, 0.0, 0.0], [0.0, 0.3, -0.4]),  # 180°: upside down
    ([0.0, np.pi / 2, 0.0], [-0.2, 0.2, 0.2]),
    ([0.6, -0.8, 0.0], [0.1, -0.4, 0.25]),  # 57°
    ([1.2, 1.2, 1.2], [0.3, 0.3, -0.2]),  # 119°
    ([-2.0, 0.5, 1.0], [-0.4, 0.1, 0.25]),  # 131°
    ([0.3, -2.5, 1.5], [0.0, -0.2, -0.45]),  # 168°
    ([2.2, 1.8, -0.4], [0.25, -0.1, 0.1]),  # 164°
]
MUG_MAX_POSITION_ERROR_M = 2e-3
MUG_MAX_ROTATION_ERROR_DEG = 0.5
real_scan = pytest.mark.skipif(not MUG_SCAN.exists(), reason=f"real scan not at {MUG_SCAN}")


def _without(scene, points: np.ndarray):
    """The organised scene with the pixels within 1 cm of ``points`` emptied (NaN)."""
    from scipy.spatial import cKDTree

    from uuv_drake.perception.io import SceneCloud

    grid = scene.grid.copy()
    flat = grid.reshape(-1, 3)
    d, _ = cKDTree(points).query(np.nan_to_num(flat, nan=1e3), distance_upper_bound=0.01)
    flat[np.isfinite(d)] = np.nan
    return SceneCloud(flat[np.isfinite(flat).all(axis=1)], grid, "edited", scene.viewpoint)


@pytest.fixture(scope="module")
def table_scene():
    from uuv_drake.perception.io import load_scene
    from uuv_drake.perception.segmentation import scene_clusters

    scene = load_scene(MUG_SCAN)
    clusters = scene_clusters(scene.points)  # the table removed, clustered
    mug = clusters[0]  # the nearest object, on the table 0.76 m from the camera
    assert 0.7 < np.linalg.norm(mug.mean(axis=0)) < 0.8 and 10_000 < len(mug) < 20_000
    return scene, mug, clusters[1:]


def _moved(points: np.ndarray, rotvec, shift):
    """The points moved by (R, t), and the true X_SM that maps them back into the scene."""
    from scipy.spatial.transform import Rotation

    R = Rotation.from_rotvec(rotvec).as_matrix()
    X_SM = np.eye(4)
    X_SM[:3, :3], X_SM[:3, 3] = R.T, -R.T @ np.asarray(shift)
    return points @ R.T + shift, X_SM


@real_scan
@pytest.mark.parametrize("rotvec,shift", MUG_TRANSFORMS)
def test_mug_cloud_model_found_in_the_real_scene(table_scene, rotvec, shift):
    from uuv_drake.perception.symmetry import rotation_error_deg

    scene, mug, _ = table_scene
    model, X_true = _moved(mug, rotvec, shift)
    result = api.identify(model, scene)
    assert result.accepted, result.reason
    assert not result.ambiguous, result.candidates
    assert np.linalg.norm(result.pose[:3, 3] - X_true[:3, 3]) <= MUG_MAX_POSITION_ERROR_M
    assert rotation_error_deg(result.pose[:3, :3], X_true[:3, :3]) <= MUG_MAX_ROTATION_ERROR_DEG
    assert result.camera_source == "PCD VIEWPOINT"
    assert 0.7 < result.range_m < 0.8 and 0 < result.Q_m <= result.threshold_m


@real_scan
def test_a_model_prepared_once_gives_the_same_answer(table_scene):
    """The second call with the same model content finds it prepared (its preparation left
    out of time_ms) and gives the same pose; a changed model is prepared again."""
    scene, mug, _ = table_scene
    model, _ = _moved(mug, [0.3, -0.2, 0.5], [0.1, 0.0, 0.2])
    first = api.identify(model.copy(), scene)
    again = api.identify(model.copy(), scene)
    assert not first.model_prepared_before and again.model_prepared_before
    assert first.stage_ms["preparation"] > again.stage_ms["preparation"]
    assert np.allclose(first.pose, again.pose) and again.accepted == first.accepted
    other = api.identify(model[::2], scene)
    assert not other.model_prepared_before


@real_scan
def test_mug_model_rejected_in_the_scene_without_the_mug(table_scene):
    scene, mug, _ = table_scene
    result = api.identify(_moved(mug, [0.3, 0.2, 0.1], [0.1, 0, 0])[0], _without(scene, mug))
    assert not result.accepted
    assert result.reason


@real_scan
def test_other_object_as_model_rejected_on_the_mug(table_scene):
    """Another object of the scene (13 × 13 × 6 cm, 2.4 m away) as the model, removed from
    the scene: the mug is the cluster of about its size, and the verification says no."""
    from uuv_drake.perception.clouds import principal_extents

    scene, mug, others = table_scene
    size = principal_extents(mug)[:2]
    other = min(others, key=lambda c: np.abs(np.log(principal_extents(c)[:2] / size)).sum())
    assert np.linalg.norm(other.mean(axis=0) - mug.mean(axis=0)) > 1.0
    result = api.identify(other, _without(scene, other))
    assert not result.accepted
    assert "rays" in result.reason or "not verifiable" in result.reason, result.reason


@real_scan
def test_the_camera_position_is_used(table_scene):
    """The scan moved by a rigid transform T (its camera now at T's shift): with that camera
    position given, the mug is found at T · X_SM, 0.76 m from it, and verified."""
    from scipy.spatial.transform import Rotation

    from uuv_drake.perception.io import SceneCloud
    from uuv_drake.perception.symmetry import rotation_error_deg

    scene, mug, _ = table_scene
    X_true = api.identify(mug, scene).pose
    T = np.eye(4)
    T[:3, :3] = Rotation.from_rotvec([0.3, -0.4, 0.2]).as_matrix()
    T[:3, 3] = [0.4, -0.3, 1.5]
    grid = scene.grid @ T[:3, :3].T + T[:3, 3]
    moved = SceneCloud(grid[np.isfinite(grid).all(axis=-1)], grid, "moved")
    result = api.identify(mug, moved, camera_position=T[:3, 3])
    assert result.camera_source == "given" and np.allclose(result.camera_position, T[:3, 3])
    assert result.accepted, result.reason
    assert 0.7 < result.range_m < 0.8  # from the camera given, not from the origin
    X = T @ X_true
    assert np.linalg.norm(result.pose[:3, 3] - X[:3, 3]) <= MUG_MAX_POSITION_ERROR_M
    assert rotation_error_deg(result.pose[:3, :3], X[:3, :3]) <= MUG_MAX_ROTATION_ERROR_DEG


@real_scan
def test_cli_identifies_a_pcd_cloud_model_with_camera_option(table_scene, tmp_path, capfd):
    _, mug, _ = table_scene
    model, X_true = _moved(mug, [0.0, 0.0, np.pi], [0.5, 0.0, 0.0])
    header = (
        "# .PCD v0.7\nVERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\n"
        f"WIDTH {len(model)}\nHEIGHT 1\nPOINTS {len(model)}\nDATA binary\n"
    )
    (tmp_path / "mug.pcd").write_bytes(header.encode() + model.astype("<f4").tobytes())
    args = ["identify", "--model", str(tmp_path / "mug.pcd"), "--scene", str(MUG_SCAN)]
    assert main([*args, "--camera", "0,0,0", "--json"]) == 0
    answer = json.loads(capfd.readouterr().out)
    assert answer["accepted"] is True and answer["ambiguous"] is False
    assert answer["camera_source"] == "given" and answer["camera_position"] == [0, 0, 0]
    assert np.linalg.norm(np.asarray(answer["pose"])[:3, 3] - X_true[:3, 3]) < 2e-3
    assert answer["threshold_m"] > 0 and 0.7 < answer["range_m"] < 0.8
    assert main(args) == 0
    out = capfd.readouterr().out
    assert "(PCD VIEWPOINT)" in out and "threshold" in out and "range 0.7" in out


@real_scan
@pytest.mark.slow
def test_true_accepts_on_the_real_scene_at_least_99_percent(table_scene):
    """100 random rigid transforms (any rotation, shifts ≤ 0.5 m) of the mug model."""
    from scipy.spatial.transform import Rotation

    from uuv_drake.perception.symmetry import rotation_error_deg

    scene, mug, _ = table_scene
    rng = np.random.default_rng(22)
    good = 0
    for _ in range(100):
        rotvec = Rotation.random(random_state=rng.integers(2**31)).as_rotvec()
        model, X_true = _moved(mug, rotvec, rng.uniform(-0.5, 0.5, 3) / np.sqrt(3))
        result = api.identify(model, scene)
        good += bool(
            result.accepted and not result.ambiguous
            and np.linalg.norm(result.pose[:3, 3] - X_true[:3, 3]) <= MUG_MAX_POSITION_ERROR_M
            and rotation_error_deg(result.pose[:3, :3], X_true[:3, :3])
            <= MUG_MAX_ROTATION_ERROR_DEG
        )  # fmt: skip
    assert good >= 99
