"""uuv_drake: a UUV with a PUMA arm doing sensorless force-controlled work, in Drake.

    from uuv_drake import load_scenario, make_diagram, identify, sweep
"""

from __future__ import annotations

__version__ = "0.1.0"
__all__ = ["identify", "load_scenario", "make_diagram", "run_scenario", "sweep"]


def __getattr__(name: str):
    # Lazy, so that `import uuv_drake` stays cheap (Open3D is imported only for identify).
    if name == "make_diagram":
        from uuv_drake.diagram import make_diagram

        return make_diagram
    if name == "load_scenario":
        from uuv_drake.scenarios import load_scenario

        return load_scenario
    if name == "identify":
        from uuv_drake.perception.api import identify

        return identify
    if name == "run_scenario":
        from uuv_drake.run import run_scenario

        return run_scenario
    if name == "sweep":
        # The module is sweeps (plural): a submodule named sweep would replace this
        # function on the package as soon as it is imported.
        from uuv_drake.sweeps import sweep

        return sweep
    raise AttributeError(f"module 'uuv_drake' has no attribute {name!r}")
