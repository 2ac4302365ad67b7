"""Work objects of the scene: mesh generators, OBJ I/O, and adding them to the plant.

The mesh generators are pure numpy and return ``(vertices (N, 3) float64 [m],
triangles (M, 3) int64)``: closed, watertight surfaces with consistent outward
(counter-clockwise seen from outside) winding, in the object frame ``O_obj``.

Barrel frame: origin at the centroid, axis along +x. Angles around the axis
(dents, fouling) are right-handed about +x with angle 0 at +z, so the outward
radial direction at angle theta is ``(0, -sin theta, cos theta)``: with the
barrel lying unrotated in the world, angle 0 is its top generatrix.

A scene holds the *real* object (``ObjectConfig.dents`` / ``fouling``: how it
deviates from its model); :func:`model_mesh` gives the nominal *model* that
identification and path planning use. :func:`add_object` needs pydrake; the
generators do not.
"""

# ruff: noqa: RUF009 (param() and section() of uuv_drake.schema return dataclasses.field();
# pyproject's flake8-bugbear.extend-immutable-calls should name them, then this goes)

# No "from __future__ import annotations": yaml_load_typed needs real field types.
import dataclasses
import itertools
from pathlib import Path

import numpy as np

from uuv_drake.errors import InputDataError, ScenarioError
from uuv_drake.schema import param, section

BARREL_RADIUS_m = 0.29
"""Nominal 200 L drum shell radius [m]."""
BARREL_LENGTH_m = 0.88
"""Nominal 200 L drum length between the end caps [m]."""


@dataclasses.dataclass
class Dent:
    """A smooth inward dent of the barrel's cylindrical surface.

    The radial surface moves inward by ``depth_m * (1 + cos(pi rho / radius_m)) / 2``
    where rho is the distance along the surface from the centre (axial
    position, arc length around), for rho < radius_m.
    """

    center_axial_m: float = param(0.0, "m")
    """Dent centre along the barrel axis, from the centroid [m]."""
    center_angle_rad: float = param(0.0, "rad")
    """Dent centre around the axis (0 = +z, right-handed about +x) [rad]."""
    depth_m: float = param(0.02, "m", ge=0, lt=BARREL_RADIUS_m, warn_above=0.1)
    """Inward displacement at the centre [m]."""
    radius_m: float = param(0.08, "m", gt=0)
    """Radius of the affected patch, measured along the surface [m]."""


@dataclasses.dataclass
class Fouling:
    """A smooth outward layer (marine growth, silt) over a patch of the barrel surface.

    Full thickness over the patch's core, feathered to zero with a cosine taper
    over the outer quarter of each half-extent.
    """

    thickness_m: float = param(0.01, "m", ge=0, warn_above=0.1)
    """Layer thickness in the patch core [m]."""
    center_axial_m: float = param(0.0, "m")
    """Patch centre along the axis [m]."""
    center_angle_rad: float = param(0.0, "rad")
    """Patch centre around the axis (0 = +z, right-handed about +x) [rad]."""
    extent_axial_m: float = param(0.3, "m", gt=0)
    """Full axial length of the patch [m]."""
    extent_angle_rad: float = param(1.0, "rad", gt=0, le=2 * np.pi)
    """Full angular width of the patch [rad]."""


OBJECT_KINDS = ("barrel", "starfish", "box", "rock")


@dataclasses.dataclass
class ObjectConfig:
    """One work object in the scene, welded to the world.

    The mesh of the real object is generated from ``kind`` and its deviations
    (``dents``, ``fouling``: barrels only); the model (:func:`model_mesh`) never
    has them.
    """

    kind: str = param("barrel", choices=OBJECT_KINDS)
    name: str = param("barrel")
    """Model-instance and body name in the plant; also the OBJ file stem (unique, not
    empty: checked by the loader)."""
    position_W_m: list[float] = param([0.0, 0.0, 0.0], "m", length=3)
    """Position of the object frame in the world [m]."""
    rpy_W_rad: list[float] = param([0.0, 0.0, 0.0], "rad", length=3)
    """Roll-pitch-yaw of the object frame in the world [rad]."""
    size_m: list[float] = param([0.3, 0.3, 0.3], "m", length=3, gt=0, warn_above=10.0)
    """Bounding dimensions (x, y, z) for "box" and "rock" [m]; ignored for others."""
    dents: list[Dent] = section(list, min_length=0)
    """Dents of the real barrel (absent from its model)."""
    fouling: list[Fouling] = section(list, min_length=0)
    """Fouling layers on the real barrel (absent from its model)."""
    friction_coefficient: float = param(0.3, "", ge=0, warn_above=2.0)
    """Coulomb friction coefficient of the object's surface (static = dynamic)."""
    seed: int = param(0, "", ge=0, le=2**31 - 1)
    """Seed of the random shape of a "rock"."""
_COLORS_RGBA = {
    "barrel": [0.15, 0.3, 0.6, 1.0],
    "starfish": [0.9, 0.4, 0.2, 1.0],
    "box": [0.5, 0.5, 0.45, 1.0],
    "rock": [0.4, 0.38, 0.35, 1.0],
}
SEABED_COLOR_RGBA = [0.76, 0.70, 0.50, 1.0]


# ---------------------------------------------------------------- meshes


def _flat_top_window(u: np.ndarray, half_extent: float) -> np.ndarray:
    """1 on |u| <= 3/4 half_extent, cosine taper to 0 at |u| = half_extent."""
    taper = 0.25 * half_extent
    core = half_extent - taper
    a = np.abs(u)
    w = np.where(a <= core, 1.0, 0.0)
    ramp = (a > core) & (a < half_extent)
    w[ramp] = 0.5 * (1.0 + np.cos(np.pi * (a[ramp] - core) / taper))
    return w


def _wrap_angle(angle: np.ndarray) -> np.ndarray:
    return (angle + np.pi) % (2.0 * np.pi) - np.pi


def _hoop_profile(x: np.ndarray, centers, height: float, width: float) -> np.ndarray:
    """Raised rolling hoops: full height over the middle half, cosine flanks."""
    bump = np.zeros_like(x)
    for xc in centers:
        bump = np.maximum(bump, height * _flat_top_window(x - xc, 0.5 * width))
    return bump


def _axial_samples(length: float, n_along: int, hoops, hoop_width: float,
                   extra=()) -> np.ndarray:
    """Axial ring positions: uniform, plus dense rings across each hoop and at ``extra``."""
    xs = [np.linspace(-0.5 * length, 0.5 * length, n_along + 1)]
    for xc in hoops:
        xs.append(xc + np.linspace(-0.6, 0.6, 13) * hoop_width)
    xs.append(np.asarray(extra, dtype=float))
    x = np.unique(np.clip(np.concatenate(xs), -0.5 * length, 0.5 * length))
    # Merge rings closer than 0.5 mm (keeps triangles from degenerating).
    keep = np.concatenate([[True], np.diff(x) > 5e-4])
    x = x[keep]
    x[-1] = 0.5 * length
    return x


def _refine(base: np.ndarray, extra, min_gap: float) -> np.ndarray:
    """Sorted union of ``base`` and those ``extra`` samples at least ``min_gap`` from
    every sample kept (extras next to a base sample would make sliver triangles)."""
    kept = list(np.asarray(base, dtype=float))
    for value in np.sort(np.asarray(extra, dtype=float)):
        if np.min(np.abs(np.asarray(kept) - value)) >= min_gap:
            kept.append(value)
    return np.unique(kept)


def _taper_samples(center: float, half_extent: float, per_taper: int = 13) -> list:
    """Samples across both cosine tapers of a :func:`_flat_top_window` (centre ± half)."""
    taper = 0.25 * half_extent
    ramp = np.linspace(0.0, taper, per_taper)
    return list(center - half_extent + ramp) + list(center + half_extent - ramp)


def _angular_samples(n_around: int, radius: float, fouling) -> np.ndarray:
    """Angles of the shell's vertex lines in [0, 2 pi): uniform, plus dense lines across
    each fouling layer's angular tapers, so the mesh resolves them (a
    0.6 rad fouling's taper is 0.075 rad, 21 mm at the barrel's radius, against 65 mrad
    between the 96 uniform lines: one facet took the whole 6 mm rise)."""
    theta = 2.0 * np.pi * np.arange(n_around) / n_around
    for layer in fouling:
        half = 0.5 * layer.extent_angle_rad
        extra = np.mod(_taper_samples(layer.center_angle_rad, half), 2.0 * np.pi)
        theta = _refine(theta, extra, 0.25 * half / 24)
    # (Dents need no extra lines around: their radius spans several uniform ones, and
    # lines through a dent run the barrel's whole length, where a path along the
    # generatrix then meets 4 mm facets everywhere: 45 % more contact cost per step.)
    theta = np.unique(np.mod(theta, 2.0 * np.pi))
    # Merge lines closer than 0.5 mm of arc (keeps triangles from degenerating).
    keep = np.concatenate([[True], np.diff(theta) > 5e-4 / radius])
    theta = theta[keep]
    if 2.0 * np.pi - theta[-1] + theta[0] <= 5e-4 / radius:
        theta = theta[:-1]
    return theta


def _add_cap(vertices: np.ndarray, rim_idx: np.ndarray, center: np.ndarray, n_rings: int,
             outward: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Close the planar rim ring ``rim_idx`` with concentric rings and a centre vertex.

    Returns (vertices with the cap's appended, cap triangles wound along ``outward``).
    """
    n = len(rim_idx)
    rim = vertices[rim_idx]
    new = [center + (k / n_rings) * (rim - center) for k in range(n_rings - 1, 0, -1)]
    start = len(vertices)
    vertices = np.vstack([vertices, *new, center[None, :]])
    rings = [rim_idx] + [start + k * n + np.arange(n) for k in range(n_rings - 1)]
    center_idx = len(vertices) - 1
    j = np.arange(n)
    jn = (j + 1) % n
    tris = []
    for outer, inner in itertools.pairwise(rings):
        tris.append(np.stack([outer[j], inner[j], outer[jn]], axis=1))
        tris.append(np.stack([outer[jn], inner[j], inner[jn]], axis=1))
    tris.append(np.stack([rings[-1][j], np.full(n, center_idx), rings[-1][jn]], axis=1))
    tris = np.concatenate(tris)
    a, b, c = (vertices[tris[:, k]] for k in range(3))
    if np.cross(b - a, c - a).sum(axis=0) @ outward < 0:
        tris = tris[:, ::-1]
    return vertices, tris


def barrel_mesh(
    radius: float = BARREL_RADIUS_m,
    length: float = BARREL_LENGTH_m,
    hoop_positions: tuple[float, ...] | list[float] = (-0.22, 0.22),
    hoop_height: float = 0.012,
    hoop_width: float = 0.03,
    n_around: int = 96,
    n_along: int | None = None,
    dents: tuple[Dent, ...] | list[Dent] = (),
    fouling: Fouling | list[Fouling] | tuple[Fouling, ...] | None = None,
    n_cap_rings: int = 4,
) -> tuple[np.ndarray, np.ndarray]:
    """A closed 200 L drum: axis along x, origin at the centroid, two rolling hoops, flat caps.

    Args:
      radius, length: shell radius and length between the caps [m].
      hoop_positions: axial centres of the rolling hoops [m].
      hoop_height, hoop_width: hoop radial height and axial width [m].
      n_around: uniform vertex lines around the circumference (more are added across
        the fouling's tapers; rings across them and across the dents).
      n_along: uniform axial intervals (default: about 2 cm each); rings are
        added across the hoops and at dent centres.
      dents: inward :class:`Dent` deformations of the cylindrical surface.
      fouling: one or more outward :class:`Fouling` layers.
      n_cap_rings: concentric rings of each end cap.

    Returns:
      (vertices (N, 3) [m], triangles (M, 3)), watertight, outward winding.
    """
    if fouling is None:
        fouling = []
    elif isinstance(fouling, Fouling):
        fouling = [fouling]
    if n_along is None:
        n_along = max(4, int(np.ceil(length / 0.02)))
    x = _axial_samples(length, n_along, hoop_positions, hoop_width,
                       extra=[d.center_axial_m for d in dents])
    for dent in dents:
        x = _refine(x, dent.center_axial_m + dent.radius_m * np.linspace(-1, 1, 9),
                    dent.radius_m / 8)
    for layer in fouling:
        half = 0.5 * layer.extent_axial_m
        x = _refine(x, _taper_samples(layer.center_axial_m, half), 0.25 * half / 24)
    x = x[(x >= -0.5 * length) & (x <= 0.5 * length)]
    theta = _angular_samples(n_around, radius, fouling)
    n_around = len(theta)
    X, TH = np.meshgrid(x, theta, indexing="ij")
    r = radius + _hoop_profile(X, hoop_positions, hoop_height, hoop_width)
    for dent in dents:
        arc = radius * _wrap_angle(TH - dent.center_angle_rad)
        rho = np.hypot(X - dent.center_axial_m, arc)
        inside = rho < dent.radius_m
        r = r - np.where(inside, dent.depth_m * 0.5 * (1 + np.cos(np.pi * rho / dent.radius_m)), 0)
    for layer in fouling:
        w = _flat_top_window(X - layer.center_axial_m, 0.5 * layer.extent_axial_m)
        w = w * _flat_top_window(_wrap_angle(TH - layer.center_angle_rad),
                                 0.5 * layer.extent_angle_rad)
        r = r + layer.thickness_m * w
    side = np.stack([X, -r * np.sin(TH), r * np.cos(TH)], axis=-1)
    n_x = len(x)
    vertices = side.reshape(-1, 3)
    idx = np.arange(n_x * n_around).reshape(n_x, n_around)
    i0, i1 = idx[:-1], idx[1:]
    j1 = np.roll(idx, -1, axis=1)
    k0, k1 = j1[:-1], j1[1:]
    # Winding (d/dtheta x d/dx) points outward.
    tris = [
        np.stack([i0, k0, i1], axis=-1).reshape(-1, 3),
        np.stack([k0, k1, i1], axis=-1).reshape(-1, 3),
    ]
    for end, ring in ((-1.0, idx[0]), (1.0, idx[-1])):
        center = np.array([end * 0.5 * length, 0.0, 0.0])
        vertices, cap_tris = _add_cap(vertices, ring, center, n_cap_rings,
                                      np.array([end, 0.0, 0.0]))
        tris.append(cap_tris)
    return vertices, np.concatenate(tris).astype(np.int64)


def starfish_mesh(
    arm_length: float = 0.15,
    n_arms: int = 5,
    thickness: float = 0.03,
    core_radius_fraction: float = 0.35,
    arm_sharpness: float = 1.5,
    n_per_arm: int = 24,
    n_rings: int = 8,
) -> tuple[np.ndarray, np.ndarray]:
    """A closed star-shaped "pillow": centre at the origin, lying in xy, thickness along z.

    The outline radius is ``R(phi) = r_core + (arm_length - r_core) c(phi)^p`` with
    ``c = (1 + cos(n_arms phi)) / 2``, so arm tips lie at ``arm_length`` on the
    directions ``phi = 2 pi k / n_arms`` (first arm along +x) and the mesh maps
    onto itself under a rotation by ``2 pi / n_arms`` about z. The surface is
    ``z = +-(thickness / 2) sqrt(1 - s^2)`` at fraction ``s`` of the outline.

    Args:
      arm_length: centre-to-tip radius [m].
      n_arms: number of arms.
      thickness: thickness at the centre [m].
      core_radius_fraction: radius between the arms, as a fraction of arm_length.
      arm_sharpness: exponent p (larger = slimmer arms).
      n_per_arm: outline vertices per arm.
      n_rings: concentric rings on each face.
    """
    n = n_arms * n_per_arm
    phi = 2.0 * np.pi * np.arange(n) / n
    r_core = core_radius_fraction * arm_length
    c = 0.5 * (1.0 + np.cos(n_arms * phi))
    outline = r_core + (arm_length - r_core) * c**arm_sharpness
    verts = []
    # Rim ring (s = 1), then rings of the top face and bottom face inward.
    verts.append(np.stack([outline * np.cos(phi), outline * np.sin(phi), np.zeros(n)], axis=1))
    s_values = np.arange(n_rings - 1, 0, -1) / n_rings
    for sign in (1.0, -1.0):
        for s in s_values:
            z = sign * 0.5 * thickness * np.sqrt(1.0 - s * s)
            verts.append(np.stack([s * outline * np.cos(phi), s * outline * np.sin(phi),
                                   np.full(n, z)], axis=1))
    vertices = np.vstack(verts + [np.array([[0, 0, 0.5 * thickness], [0, 0, -0.5 * thickness]])])
    top_c, bot_c = len(vertices) - 2, len(vertices) - 1
    m = n_rings - 1
    j = np.arange(n)
    jn = (j + 1) % n
    tris = []
    for face, center in ((0, top_c), (1, bot_c)):
        rings = [j] + [n * (1 + face * m + k) + j for k in range(m)]
        for outer, inner in itertools.pairwise(rings):
            outer_n, inner_n = outer[jn], inner[jn]
            t = np.concatenate([np.stack([outer, outer_n, inner], axis=1),
                                np.stack([outer_n, inner_n, inner], axis=1)])
            tris.append(t if face == 0 else t[:, ::-1])
        last = rings[-1]
        t = np.stack([last, last[jn], np.full(n, center)], axis=1)
        tris.append(t if face == 0 else t[:, ::-1])
    return vertices, np.concatenate(tris).astype(np.int64)


def box_mesh(size: tuple[float, float, float] | list[float] = (1.0, 1.0, 1.0)
             ) -> tuple[np.ndarray, np.ndarray]:
    """A closed box centred at the origin with edge lengths ``size`` (x, y, z) [m]."""
    hx, hy, hz = 0.5 * np.asarray(size, dtype=float)
    vertices = np.array([[sx * hx, sy * hy, sz * hz]
                         for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)])
    # Vertex index = 4*(x>0) + 2*(y>0) + (z>0); quads listed counter-clockwise from outside.
    quads = [(0, 1, 3, 2), (4, 6, 7, 5), (0, 4, 5, 1), (2, 3, 7, 6), (0, 2, 6, 4), (1, 5, 7, 3)]
    tris = [[a, b, c] for a, b, c, d in quads] + [[a, c, d] for a, b, c, d in quads]
    return vertices, np.array(tris, dtype=np.int64)


def rock_mesh(size: tuple[float, float, float] | list[float] = (0.3, 0.25, 0.2), seed: int = 0,
              roughness: float = 0.15, n_lat: int = 16, n_lon: int = 32
              ) -> tuple[np.ndarray, np.ndarray]:
    """A lumpy closed ellipsoid about ``size`` (x, y, z) across [m], shape drawn from ``seed``.

    The radius is modulated by a few random low-order harmonics of relative
    amplitude ``roughness``.
    """
    rng = np.random.default_rng(seed)
    lat = np.pi * np.arange(1, n_lat) / n_lat
    lon = 2.0 * np.pi * np.arange(n_lon) / n_lon
    LAT, LON = np.meshgrid(lat, lon, indexing="ij")
    u = np.stack([np.sin(LAT) * np.cos(LON), np.sin(LAT) * np.sin(LON), np.cos(LAT)], axis=-1)
    poles = np.array([[0.0, 0.0, 1.0], [0.0, 0.0, -1.0]])
    dirs = np.vstack([u.reshape(-1, 3), poles])
    scale = np.ones(len(dirs))
    for _ in range(4):
        k = rng.normal(size=3)
        k *= rng.uniform(1.0, 3.0) / np.linalg.norm(k)
        scale += roughness / 4 * np.sin(dirs @ k + rng.uniform(0, 2 * np.pi))
    vertices = dirs * scale[:, None] * (0.5 * np.asarray(size, dtype=float))
    idx = np.arange((n_lat - 1) * n_lon).reshape(n_lat - 1, n_lon)
    nxt = np.roll(idx, -1, axis=1)
    top, bottom = len(dirs) - 2, len(dirs) - 1
    tris = [
        np.stack([idx[:-1], idx[1:], nxt[:-1]], axis=-1).reshape(-1, 3),
        np.stack([nxt[:-1], idx[1:], nxt[1:]], axis=-1).reshape(-1, 3),
        np.stack([np.full(n_lon, top), idx[0], nxt[0]], axis=1),
        np.stack([np.full(n_lon, bottom), nxt[-1], idx[-1]], axis=1),
    ]
    return vertices, np.concatenate(tris).astype(np.int64)


def mesh_volume(vertices: np.ndarray, triangles: np.ndarray) -> float:
    """Enclosed volume of a closed, outward-wound triangle mesh [m^3] (divergence theorem)."""
    a, b, c = (vertices[triangles[:, k]] for k in range(3))
    return float(np.einsum("ij,ij->i", a, np.cross(b, c)).sum() / 6.0)


# ---------------------------------------------------------------- OBJ I/O


def write_obj(path: str | Path, vertices: np.ndarray, triangles: np.ndarray) -> Path:
    """Write a triangle mesh as Wavefront OBJ (vertices in metres, 1-based faces)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    lines = ["# uuv_drake mesh, units: m"]
    lines += [f"v {x:.6f} {y:.6f} {z:.6f}" for x, y, z in np.asarray(vertices)]
    lines += [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in np.asarray(triangles)]
    path.write_text("\n".join(lines) + "\n")
    return path


def read_obj(path: str | Path) -> tuple[np.ndarray, np.ndarray]:
    """Read vertices and faces of an OBJ file; polygons are fan-triangulated.

    Raises:
      InputDataError: the file is missing or has no vertices or no faces.
    """
    path = Path(path)
    if not path.is_file():
        raise InputDataError(f"mesh file not found: {path}")
    vertices, triangles = [], []
    for line in path.read_text().splitlines():
        parts = line.split()
        if not parts:
            continue
        if parts[0] == "v":
            vertices.append([float(v) for v in parts[1:4]])
        elif parts[0] == "f":
            ids = [int(p.split("/")[0]) for p in parts[1:]]
            ids = [i - 1 if i > 0 else len(vertices) + i for i in ids]
            triangles += [[ids[0], ids[k], ids[k + 1]] for k in range(1, len(ids) - 1)]
    if not vertices or not triangles:
        raise InputDataError(f"{path}: mesh has no {'vertices' if not vertices else 'faces'}; "
                             "give an OBJ with 'v' and 'f' lines")
    return np.array(vertices, dtype=float), np.array(triangles, dtype=np.int64)


# ---------------------------------------------------------------- objects in the plant


def _check_kind(config: ObjectConfig) -> None:
    if config.kind not in OBJECT_KINDS:
        raise ScenarioError(f"object '{config.name}': unknown kind '{config.kind}'; "
                            f"use one of {', '.join(OBJECT_KINDS)}")
    if (config.dents or config.fouling) and config.kind != "barrel":
        raise ScenarioError(f"object '{config.name}': dents/fouling are only modelled for "
                            "kind 'barrel'")


def model_mesh(config: ObjectConfig) -> tuple[np.ndarray, np.ndarray]:
    """The object's nominal MODEL (no dents, no fouling) in its object frame [m]."""
    _check_kind(config)
    if config.kind == "barrel":
        return barrel_mesh()
    if config.kind == "starfish":
        return starfish_mesh()
    if config.kind == "box":
        return box_mesh(config.size_m)
    return rock_mesh(config.size_m, seed=config.seed)


def real_mesh(config: ObjectConfig) -> tuple[np.ndarray, np.ndarray]:
    """The REAL object in the scene (model plus its dents and fouling) in its object frame [m]."""
    _check_kind(config)
    if config.kind == "barrel":
        return barrel_mesh(dents=list(config.dents), fouling=list(config.fouling))
    return model_mesh(config)


def _rigid_hydroelastic_properties(friction_coefficient: float, resolution_hint_m: float):
    from pydrake.geometry import (
        AddContactMaterial,
        AddRigidHydroelasticProperties,
        ProximityProperties,
    )
    from pydrake.multibody.plant import CoulombFriction

    props = ProximityProperties()
    AddRigidHydroelasticProperties(resolution_hint_m, props)
    AddContactMaterial(dissipation=None, point_stiffness=None,
                       friction=CoulombFriction(friction_coefficient, friction_coefficient),
                       properties=props)
    return props


def add_object(plant, config: ObjectConfig, mesh_dir: str | Path):
    """Add the real object welded to the world; returns its ModelInstanceIndex.

    Writes ``mesh_dir/<name>.obj`` (the real mesh, with dents and fouling) and
    registers it as visual geometry (illustration + perception, for Meshcat and
    the camera) and as rigid hydroelastic collision geometry: hydroelastic
    contact uses the mesh itself, so concave dents are kept (point contact
    would use its convex hull). The body ``<name>`` has its frame at the object
    frame ``O_obj``, at ``position_W_m`` / ``rpy_W_rad`` in the world.
    """
    from pydrake.geometry import Mesh
    from pydrake.math import RigidTransform, RollPitchYaw
    from pydrake.multibody.tree import SpatialInertia

    vertices, triangles = real_mesh(config)
    obj_path = write_obj(Path(mesh_dir) / f"{config.name}.obj", vertices, triangles)
    instance = plant.AddModelInstance(config.name)
    # Welded to the world: its inertia never enters the dynamics.
    body = plant.AddRigidBody(config.name, instance, SpatialInertia.Zero())
    shape = Mesh(str(obj_path))
    plant.RegisterVisualGeometry(body, RigidTransform(), shape, f"{config.name}_visual",
                                 np.array(_COLORS_RGBA[config.kind]))
    plant.RegisterCollisionGeometry(
        body, RigidTransform(), shape, f"{config.name}_collision",
        _rigid_hydroelastic_properties(config.friction_coefficient, 0.02))
    X_WO = RigidTransform(RollPitchYaw(config.rpy_W_rad), config.position_W_m)
    plant.WeldFrames(plant.world_frame(), body.body_frame(), X_WO)
    return instance


def add_seabed(plant, z_m: float, size_xy_m: tuple[float, float] = (20.0, 20.0),
               thickness_m: float = 0.5, friction_coefficient: float = 0.5,
               name: str = "seabed"):
    """Add a flat seabed: a large box welded to the world with its top face at ``z_m``.

    Rigid hydroelastic collision, sandy visual. Returns its ModelInstanceIndex.
    """
    from pydrake.geometry import Box
    from pydrake.math import RigidTransform
    from pydrake.multibody.tree import SpatialInertia

    instance = plant.AddModelInstance(name)
    body = plant.AddRigidBody(name, instance,
                              SpatialInertia.SolidBoxWithMass(1.0, 1.0, 1.0, 1.0))
    shape = Box(size_xy_m[0], size_xy_m[1], thickness_m)
    X_BG = RigidTransform([0.0, 0.0, -0.5 * thickness_m])
    plant.RegisterVisualGeometry(body, X_BG, shape, f"{name}_visual",
                                 np.array(SEABED_COLOR_RGBA))
    plant.RegisterCollisionGeometry(body, X_BG, shape, f"{name}_collision",
                                    _rigid_hydroelastic_properties(friction_coefficient,
                                                                   thickness_m))
    plant.WeldFrames(plant.world_frame(), body.body_frame(), RigidTransform([0.0, 0.0, z_m]))
    return instance
