"""Exception classes of nhtrack.

Every class subclasses a builtin, so ``except ValueError`` keeps working for
callers that do not know nhtrack.
"""
from __future__ import annotations

__all__ = [
    "NhtrackError",
    "ParameterError",
    "ConfigError",
    "InvalidReferenceError",
    "SimulationError",
    "OutputError",
]


class NhtrackError(Exception):
    """Base class of every nhtrack error."""


class ParameterError(NhtrackError, ValueError):
    """A parameter, gain or option is invalid. The message names the field."""


class ConfigError(ParameterError):
    """A configuration file is malformed. The message names the key."""


class InvalidReferenceError(NhtrackError, ValueError):
    """A reference trajectory returned a bad value (wrong shape, non-finite)."""


class SimulationError(NhtrackError, RuntimeError):
    """A simulation could not proceed (raised only on request; results carry a status)."""


class OutputError(NhtrackError, OSError):
    """A file could not be written (a full disk, a folder that vanished). ``filename`` is the user's path,
    never a temporary one."""
