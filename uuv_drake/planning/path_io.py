"""Tool paths in files: a user path read from CSV or YAML (model frame O), a planned path
written as CSV (``paths/<name>.csv`` of a run)."""

import csv
from pathlib import Path

import numpy as np

from uuv_drake.errors import InputDataError
from uuv_drake.planning.tool_path import ToolPath

__all__ = ["load_path", "save_path_csv"]

_CSV_COLUMNS = ("x", "y", "z", "ax", "ay", "az", "bx", "by", "bz", "force_N")
_MAX_PLAUSIBLE_COORDINATE_M = 50.0


def _segments_from_forces(force_N: np.ndarray) -> np.ndarray:
    """Consecutive points with equal force form one segment."""
    return np.concatenate([[0], np.cumsum(np.diff(force_N) != 0)])


def load_path(file: str | Path, name: str | None = None) -> ToolPath:
    """A user path from CSV or YAML, in the model frame O [m, N].

    CSV: header with columns x,y,z,ax,ay,az,bx,by,bz,force_N and optionally
    segment (else consecutive equal forces form one segment).
    YAML: a mapping with ``points`` (N×3), ``approach`` and ``along`` (N×3 or
    one 3-vector for all points), ``force_N`` (N or one value) and optionally
    ``segment`` (N) and ``name``.
    """
    path = Path(file)
    if not path.is_file():
        raise InputDataError(f"path file not found: {file}")
    label = name or path.stem
    if path.suffix.lower() in (".yaml", ".yml"):
        import yaml

        data = yaml.safe_load(path.read_text()) or {}
        missing = [k for k in ("points", "approach", "along", "force_N") if k not in data]
        if missing:
            raise InputDataError(f"path file {file} lacks key(s) {', '.join(missing)}")
        points = np.asarray(data["points"], dtype=float)
        force = np.broadcast_to(np.asarray(data["force_N"], float), (len(points),))
        segment = data.get("segment")
        tool_path = ToolPath(
            name=name or data.get("name", label),
            points=points,
            approach=data["approach"],
            along=data["along"],
            segment=_segments_from_forces(force) if segment is None else segment,
            force_N=force,
        )
    elif path.suffix.lower() == ".csv":
        with path.open(newline="") as f:
            rows = list(csv.DictReader(f))
        if not rows:
            raise InputDataError(f"path file {file} has no rows")
        missing = [c for c in _CSV_COLUMNS if c not in rows[0]]
        if missing:
            raise InputDataError(
                f"path file {file} lacks column(s) {', '.join(missing)}; "
                f"the header must name {','.join(_CSV_COLUMNS)}"
            )
        table = np.array([[float(r[c]) for c in _CSV_COLUMNS] for r in rows])
        force = table[:, 9]
        if "segment" in rows[0]:
            segment = np.array([int(float(r["segment"])) for r in rows])
        else:
            segment = _segments_from_forces(force)
        tool_path = ToolPath(label, table[:, :3], table[:, 3:6], table[:, 6:9], segment, force)
    else:
        raise InputDataError(f"path file {file}: unknown format; use .csv or .yaml")
    if np.abs(tool_path.points).max() > _MAX_PLAUSIBLE_COORDINATE_M:
        raise InputDataError(
            f"path file {file}: coordinates up to {np.abs(tool_path.points).max():.0f}; "
            "are they in millimetres? give metres"
        )
    return tool_path


def save_path_csv(file: str | Path, path: ToolPath, s_m: np.ndarray | None = None) -> None:
    """Write ``path`` as CSV, columns s_m,x,y,z,ax,ay,az,bx,by,bz,force_N,projected.

    s_m defaults to the cumulative chord length along the points [m].
    """
    if s_m is None:
        s_m = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(path.points, axis=0), axis=1))])
    with Path(file).open("w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(["s_m", *_CSV_COLUMNS, "projected"])
        for j in range(len(path)):
            writer.writerow(
                [f"{s_m[j]:.6f}"]
                + [f"{v:.6f}" for v in (*path.points[j], *path.approach[j], *path.along[j])]
                + [f"{path.force_N[j]:.3f}", int(path.projected[j])]
            )
