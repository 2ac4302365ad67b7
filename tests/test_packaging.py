"""The package as a user installs it: a wheel, outside the checkout.

The wheel is built from a copy of the sources (so the checkout gets no build/ or
egg-info from the test), installed into a fresh virtual environment, and the
installed ``uuv-drake`` is run from a folder outside the checkout. The fresh
environment borrows Drake, Open3D and the rest from this one through a ``.pth``
path line (Python does not process the .pth files in a folder a path line adds,
so this environment's editable uuv_drake stays out of it).
"""

import os
import shutil
import subprocess
import sys
import sysconfig
import zipfile
from pathlib import Path

from uuv_drake.resources import DIAGRAMS_DIR, MODELS_DIR
from uuv_drake.scenarios import list_scenarios, resolve_scenario_path

ROOT = Path(__file__).resolve().parents[1]
SOURCES = ("pyproject.toml", "README.md", "uuv_drake", "models", "diagrams")
"""What the build reads (pyproject.toml's readme included)."""
RUN_TIMEOUT_S = 300


def _run(args: list[str | Path], cwd: Path) -> subprocess.CompletedProcess:
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}
    result = subprocess.run([str(a) for a in args], cwd=cwd, env=env, capture_output=True,
                            text=True, timeout=RUN_TIMEOUT_S, check=False)
    assert result.returncode == 0, (
        f"{' '.join(map(str, args))} exited {result.returncode}\n{result.stdout}\n{result.stderr}")
    return result


def _build_wheel(tmp_path: Path) -> Path:
    src = tmp_path / "src"
    src.mkdir()
    for name in SOURCES:
        path = ROOT / name
        if path.is_dir():
            # symlinks=True keeps uuv_drake/models -> ../models as a link (into the copy).
            shutil.copytree(path, src / name, symlinks=True,
                            ignore=shutil.ignore_patterns("__pycache__"))
        else:
            shutil.copy2(path, src / name)
    dist = tmp_path / "dist"
    _run([sys.executable, "-m", "pip", "wheel", ".", "--no-deps", "--no-build-isolation",
          "--disable-pip-version-check", "-q", "-w", dist], cwd=src)
    (wheel,) = dist.glob("uuv_drake-*.whl")
    return wheel


def _fresh_venv(tmp_path: Path, wheel: Path) -> Path:
    venv = tmp_path / "venv"
    _run([sys.executable, "-m", "venv", "--without-pip", venv], cwd=tmp_path)
    python = venv / "bin" / "python"
    _run([sys.executable, "-m", "pip", "--python", python, "install", "--no-deps",
          "--disable-pip-version-check", "-q", wheel], cwd=tmp_path)
    # After the install, so that pip sees an environment without this one's uuv_drake.
    site = _run([python, "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                cwd=tmp_path).stdout.strip()
    paths = {sysconfig.get_paths()["purelib"], sysconfig.get_paths()["platlib"]}
    (Path(site) / "uuv_drake_test_deps.pth").write_text("\n".join(sorted(paths)) + "\n")
    return venv


def test_package_data_comes_from_the_top_level_folders():
    assert (MODELS_DIR / "package.xml").is_file()
    assert (MODELS_DIR / "puma560.sdf").samefile(ROOT / "models" / "puma560.sdf")
    assert (DIAGRAMS_DIR / "hover.yaml").samefile(ROOT / "diagrams" / "hover.yaml")
    assert list_scenarios() == sorted(p.stem for p in (ROOT / "diagrams").glob("*.yaml"))


def test_folder_named_like_a_scenario_does_not_shadow_it(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "hover").mkdir()
    assert resolve_scenario_path("hover") == DIAGRAMS_DIR / "hover.yaml"
    (tmp_path / "mine.yaml").write_text("name: mine\n")
    assert resolve_scenario_path("mine.yaml") == Path("mine.yaml")


def test_wheel_installs_and_runs_outside_the_checkout(tmp_path):
    wheel = _build_wheel(tmp_path)
    with zipfile.ZipFile(wheel) as archive:
        sizes = {info.filename: info.file_size for info in archive.infolist()}
    for name in list_scenarios():
        assert sizes.get(f"uuv_drake/diagrams/{name}.yaml", 0) > 0, name
    for path in MODELS_DIR.rglob("*"):
        if path.is_file():
            name = f"uuv_drake/models/{path.relative_to(MODELS_DIR).as_posix()}"
            # A real copy (a symlink in a wheel would be a few bytes of target path).
            assert sizes.get(name) == path.stat().st_size, name

    venv = _fresh_venv(tmp_path, wheel)
    work = tmp_path / "work"
    work.mkdir()
    (work / "hover").mkdir()  # must not shadow the shipped scenario

    # The installed copy, its data and package:// URIs, not the checkout's.
    probe = _run([venv / "bin" / "python", "-c", (
        "import uuv_drake, uuv_drake.resources as r\n"
        "from pydrake.multibody.plant import MultibodyPlant\n"
        "from uuv_drake.plant.scene import make_parser\n"
        "plant = MultibodyPlant(0.0)\n"
        "parser = make_parser(plant)\n"
        "parser.AddModels(url='package://uuv_drake/barrel.sdf')\n"
        "print(uuv_drake.__file__, r.MODELS_DIR, r.DIAGRAMS_DIR,"
        " parser.package_map().GetPath('uuv_drake'), sep='\\n')\n")], cwd=work)
    installed = probe.stdout.split()
    assert len(installed) == 4
    for path in installed:
        assert Path(path).resolve().is_relative_to(venv.resolve()), path
        assert not Path(path).resolve().is_relative_to(ROOT), path

    cli = venv / "bin" / "uuv-drake"
    listed = _run([cli, "list"], cwd=work).stdout.split()
    assert listed == list_scenarios()
    _run([cli, "run", "hover", "--duration", "1", "--out", "OUT"], cwd=work)
    assert (work / "OUT" / "metrics.json").is_file()
    assert (work / "OUT" / "recording.html").is_file()

