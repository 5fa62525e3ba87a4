"""Exceptions raised by trustuav.

Every error is a ``ValueError`` subclass (scipy's convention for bad input) whose message
names what was wrong and what was expected, so that a command-line user can act on it.
"""

from __future__ import annotations

__all__ = [
    "AircraftFileError",
    "ArgumentError",
    "ControllerFileError",
    "DesignError",
    "EquilibriumError",
    "OutputError",
    "SimulationError",
    "TrimError",
    "TrustUAVError",
    "UnstableDesignWarning",
]


class TrustUAVError(ValueError):
    """Base class of every error trustuav raises on bad input or an impossible request."""


class ArgumentError(TrustUAVError):
    """An argument of a public function has the wrong type, shape or value.

    Attributes
    ----------
    argument : str or None
        The argument's name, as the caller spells it (``"t_final"`` from Python,
        ``"--t-final"`` from the command line).
    """

    def __init__(self, message: str, argument: str | None = None):
        super().__init__(message)
        self.argument = argument


class OutputError(TrustUAVError):
    """An output file cannot be written: it exists, is a directory or a device, its folder
    is read-only or under a file, or the disk is full. Nothing is left half written."""


class AircraftFileError(TrustUAVError):
    """An aircraft data file is missing, not TOML, or does not follow the schema."""


class ControllerFileError(TrustUAVError):
    """A controller data file is missing, not TOML, or does not follow the schema."""


class TrimError(TrustUAVError):
    """No trim exists for the requested flight condition within the limits.

    Attributes
    ----------
    nearest : dict or None
        The nearest feasible condition, where one is known (for instance the steepest
        flight-path angle reachable at zero thrust).
    """

    def __init__(self, message: str, nearest: dict | None = None):
        super().__init__(message)
        self.nearest = nearest


class DesignError(TrustUAVError):
    """A controller cannot be designed: bad poles, uncontrollable pair, singular eigenvectors."""


class EquilibriumError(TrustUAVError):
    """The closed loop has no auxiliary equilibrium near the reference point."""


class SimulationError(TrustUAVError):
    """A simulation cannot be set up (bad schedule, bad initial condition)."""


class UnstableDesignWarning(UserWarning):
    """A designed gain leaves a closed-loop pole in the closed right half plane."""
