"""perception/identifier.py — placeholder: only its config schema exists so far."""

import dataclasses


@dataclasses.dataclass
class IdentificationConfig:
    """Parameters of this stage (schema to be filled in by the issue that builds it)."""

    enabled: bool = True
