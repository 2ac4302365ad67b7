"""control/arm_controller.py — placeholder: only its config schema exists so far."""

import dataclasses


@dataclasses.dataclass
class ArmControllerConfig:
    """Parameters of this stage (schema to be filled in by the issue that builds it)."""

    enabled: bool = True
