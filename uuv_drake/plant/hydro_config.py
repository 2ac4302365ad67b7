"""Configuration of the hydrodynamics, and the per-body parameters it resolves to.

``CurrentConfig`` (the water current) and ``HydrodynamicsConfig`` (the vehicle's Fossen
coefficients, the links' geometry-derived Morison coefficients, per-body overrides) are
scenario sections; ``HydroBodyParameters`` and ``HydrodynamicModel`` are what
:func:`uuv_drake.plant.hydro_bodies.add_hydrodynamics` resolves them to (numpy, SI,
Fossen order ν = [u, v, w, p, q, r] about each body's centre of buoyancy C). The vehicle
defaults describe a 300 kg, 2.0 × 1.0 × 0.8 m work-class vehicle.
"""

# ruff: noqa: RUF009 (param() and section() of uuv_drake.schema return dataclasses.field();
# pyproject's flake8-bugbear.extend-immutable-calls should name them, then this goes)


import dataclasses
import typing

import numpy as np

from uuv_drake.errors import ScenarioError
from uuv_drake.schema import param, section


@dataclasses.dataclass
class CurrentConfig:
    """Water current: a constant plus a first-order Gauss–Markov process per world axis."""

    velocity_W_mps: list[float] = param([0.0, 0.0, 0.0], "m/s", length=3, warn_above=3.0)
    """Mean current velocity in world W [m/s]."""
    gauss_markov_std_mps: list[float] = param([0.0, 0.0, 0.0], "m/s", length=3, ge=0,
                                              warn_above=1.0)
    """Stationary standard deviation of the Gauss–Markov part per world axis [m/s]."""
    gauss_markov_time_constant_s: float = param(30.0, "s", gt=0)
    """Correlation time of the Gauss–Markov part [s]."""


@dataclasses.dataclass
class BodyHydroConfig:
    """Per-body override of the hydrodynamic parameters of an arm link, tool or other body.

    Empty lists and volume ≤ 0 keep the value derived from the collision geometry.
    """

    body_name: str = param("")
    model_name: str = param("")
    """Model instance of the body; empty: the body name must be unique in the plant."""
    volume_m3: float = param(0.0, "m³")
    """Displaced volume [m³]; ≤ 0: from the collision geometry."""
    center_of_buoyancy_B_m: list[float] = param([], "m", length=(0, 3))
    """Centre of buoyancy C in the body frame B [m]."""
    added_mass_diagonal: list[float] = param([], "kg ×3, kg·m² ×3", length=(0, 6), ge=0)
    """Diagonal of M_A about C in B axes, Fossen order [kg, kg, kg, kg·m², kg·m², kg·m²]."""
    linear_damping_diagonal: list[float] = param([], "N·s/m ×3, N·m·s/rad ×3", length=(0, 6),
                                                 ge=0)
    """Diagonal of D_l [N·s/m ×3, N·m·s/rad ×3]."""
    quadratic_damping_diagonal: list[float] = param([], "N·s²/m² ×3, N·m·s²/rad² ×3",
                                                    length=(0, 6), ge=0)
    """Diagonal of D_q [N·s²/m² ×3, N·m·s²/rad² ×3]."""


@dataclasses.dataclass
class HydrodynamicsConfig:
    """Hydrodynamic parameters of the vehicle (Fossen) and of the arm links (Morison)."""

    water_density_kgpm3: float = param(1025.0, "kg/m³", gt=0, warn_below=500.0,
                                       warn_above=2000.0)
    vehicle_volume_m3: typing.Optional[float] = param(None, "m³")  # noqa: UP045 (yaml_load_typed needs it)
    """Displaced volume of the vehicle [m³]; null or ≤ 0: auto-trim (see net_buoyancy_fraction)."""
    net_buoyancy_fraction: float = param(0.002, "", gt=-1, warn_above=0.5)
    """Auto-trim: total buoyancy = (1 + this) × total weight of all hydro bodies [-]."""
    vehicle_center_of_buoyancy_V_m: list[float] = param([0.0, 0.0, 0.0], "m", length=3)
    """Centre of buoyancy in the hull frame V [m] (the hull origin is the CB by convention)."""
    vehicle_added_mass_diagonal: list[float] = param([90.0, 300.0, 450.0, 30.0, 120.0, 100.0],
                                                     "kg ×3, kg·m² ×3", length=6, ge=0)
    """−[X_u̇, Y_v̇, Z_ẇ, K_ṗ, M_q̇, N_ṙ] about the CB [kg ×3, kg·m² ×3]."""
    vehicle_added_mass_matrix: list[float] = param([], "kg, kg·m, kg·m²", length=(0, 36))
    """Optional full symmetric 6×6 M_A, row-major, Fossen order; replaces the diagonal."""
    vehicle_linear_damping_diagonal: list[float] = param(
        [60.0, 120.0, 150.0, 30.0, 60.0, 50.0], "N·s/m ×3, N·m·s/rad ×3", length=6, ge=0)
    """D_l diagonal [N·s/m ×3, N·m·s/rad ×3]."""
    vehicle_quadratic_damping_diagonal: list[float] = param(
        [370.0, 820.0, 1130.0, 120.0, 400.0, 400.0], "N·s²/m² ×3, N·m·s²/rad² ×3", length=6,
        ge=0)
    """D_q diagonal (½ρC_dA: C_d ≈ 0.9–1.1 on 0.8, 1.6, 2.0 m²) [N·s²/m² ×3, N·m·s²/rad² ×3]."""
    link_model_names: list[str] = param(["puma560", "tool"], min_length=0)
    """Every body of these model instances (if present) gets geometry-derived parameters."""
    link_added_mass_coefficient: float = param(1.0, "", ge=0)
    """Multiplier on the ideal-flow (Lamb ellipsoid) added mass of the links [-]."""
    link_drag_coefficient: float = param(1.0, "", ge=0)
    """Morison drag coefficient C_d on the projected areas of the links [-]."""
    bodies: list[BodyHydroConfig] = section(list, min_length=0)
    """Per-body overrides (and extra bodies outside link_model_names)."""


@dataclasses.dataclass
class HydroBodyParameters:
    """Resolved hydrodynamic parameters of one body (numpy, SI, Fossen order about C)."""

    body_name: str
    model_name: str
    volume_m3: float
    p_BC_m: np.ndarray
    added_mass: np.ndarray
    linear_damping: np.ndarray
    quadratic_damping: np.ndarray
    fold_mass_kg: float = 0.0
    fold_inertia_kgm2: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros((3, 3)))


@dataclasses.dataclass
class HydrodynamicModel:
    """What ``add_hydrodynamics`` resolved: the density and one entry per hydro body."""

    water_density_kgpm3: float
    bodies: list[HydroBodyParameters]
    """The vehicle first, then the links in plant order."""
    added_mass_extrapolation: float = 1.0
    """β of the acceleration estimate a_prev + β(a_prev − a_prev2) (see HydrodynamicsConfig)."""



def config_vector(values, size: int, name: str) -> np.ndarray:
    """``values`` as a float array of ``size``; ScenarioError naming ``name`` otherwise."""
    v = np.asarray(values, dtype=float)
    if v.shape != (size,):
        raise ScenarioError(f"hydrodynamics: {name} needs {size} numbers, got {len(values)}")
    return v

