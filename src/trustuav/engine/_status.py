"""Integer codes that the kernel returns; words are given to them only by trust and the CLI."""

from __future__ import annotations

from enum import IntEnum

__all__ = ["Status", "Verdict"]


class Status(IntEnum):
    """How a flight ended. ``OK``: it reached its end time."""

    OK = 0
    V_LOW = 1
    V_HIGH = 2
    ALPHA_LOW = 3
    ALPHA_HIGH = 4
    USER_BOUND = 5
    NONFINITE = 6
    STEP_LIMIT = 7
    SOLVER_FAILED = 8
    NOT_STARTED = 9


class Verdict(IntEnum):
    """Why a switch is or is not trustable (see the module docstring for the order)."""

    TRUSTABLE = 0
    PARENT_NOT_REACHED = 1
    DIVERGED = 2
    NOT_CONVERGED = 3
    NOT_HURWITZ = 4
    INPUT_LIMIT = 5
