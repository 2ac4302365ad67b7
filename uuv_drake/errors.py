"""Typed exceptions of uuv_drake.

Every error a user can cause by bad input is one of these; the CLI turns any
of them into a one-line message and exit code 2.
"""


class UuvDrakeError(Exception):
    """Base of all user-facing errors; str(e) is a one-line message."""


class ScenarioError(UuvDrakeError):
    """A scenario file or override is missing, malformed, or names an unknown key."""


class InputDataError(UuvDrakeError):
    """A point cloud or mesh file is missing, empty, all-NaN, in the wrong units, or has no faces."""


class IdentificationError(UuvDrakeError):
    """The object was not found or its pose could not be verified."""


class UnreachablePathError(UuvDrakeError):
    """A tool path point lies outside the arm's workspace from the current vehicle pose."""


class OutputFolderError(UuvDrakeError):
    """``--out`` names a file, an unwritable place, or a folder that uuv-drake did not write."""


class SimulationError(UuvDrakeError):
    """A run that went wrong: a non-finite state or signal, or a failed solver (exit code 3)."""


class ScenarioWarning(UserWarning):
    """A scenario value that is valid but unusual (a 100 m/s current, a 10 000 s run);
    the message is one line naming the key and the value."""
