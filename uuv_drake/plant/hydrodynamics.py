"""Hydrodynamic forces — placeholder: only its config schema exists so far."""

import dataclasses


@dataclasses.dataclass
class CurrentConfig:
    """Water current (placeholder)."""

    velocity_W_mps: list[float] = dataclasses.field(default_factory=lambda: [0.0, 0.0, 0.0])


@dataclasses.dataclass
class HydrodynamicsConfig:
    """Hydrodynamic parameters (placeholder)."""

    water_density_kgpm3: float = 1025.0
