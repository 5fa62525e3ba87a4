"""Integer codes that the kernel returns, each member carrying its words.

The codes are plain integers to the kernels (compared in JAX, stored in NetCDF files); the
words ride on the members, as diffrax's ``RESULTS`` carries its messages, so every caller
(sweep attributes, reports, reasons, the CLI) reads the one copy:

- ``key``: ``name.lower()``, the identifier written to files (CF ``flag_meanings``,
  ``summary.json``'s ``verdicts``, the supervisor's ``verdict``);
- ``label``: the short words, lower case (``"not hurwitz"``), for legends and messages;
- ``text``: what the code means, one clause (a NetCDF ``flag_descriptions`` entry).

Sentences with a flight's numbers in them are written where the numbers are, not here.
"""

from __future__ import annotations

from enum import IntEnum

__all__ = ["Status", "Verdict"]


class _Code(IntEnum):
    """An integer code with its ``label`` and ``text`` (members: ``NAME = value, label, text``)."""

    label: str
    text: str

    def __new__(cls, value: int, label: str, text: str):
        member = int.__new__(cls, value)
        member._value_ = value
        member.label = label
        member.text = text
        return member

    @property
    def key(self) -> str:
        """``name.lower()``: the code's identifier in files."""
        return self.name.lower()


class Status(_Code):
    """How a flight ended. ``OK``: it reached its end time."""

    OK = 0, "ok", "the flight reached its end time"
    V_LOW = 1, "v low", "the airspeed V fell below the envelope"
    V_HIGH = 2, "v high", "the airspeed V rose above the envelope"
    ALPHA_LOW = 3, "alpha low", "the angle of attack alpha fell below the envelope"
    ALPHA_HIGH = 4, "alpha high", "the angle of attack alpha rose above the envelope"
    USER_BOUND = 5, "user bound", "a state crossed a bound set for the run"
    NONFINITE = 6, "nonfinite", "the state went non-finite"
    STEP_LIMIT = 7, "step limit", "the solver's step budget ran out"
    SOLVER_FAILED = 8, "solver failed", "the solver stopped: the step size collapsed"
    NOT_STARTED = 9, "not started", "the parent did not reach t_d"


class Verdict(_Code):
    """Why a switch is or is not trustable (the first reason that applies wins, see
    :mod:`trustuav.engine._verify`)."""

    TRUSTABLE = (
        0,
        "trustable",
        "the child converged to its own x_a, A_G(x) was Hurwitz at every monitoring sample and every solver "
        "step between them, and the inputs stayed within their limits (as the input policy asks)",
    )
    PARENT_NOT_REACHED = (
        1,
        "parent not reached",
        "the parent, flown alone from x0, left the envelope before t_d",
    )
    DIVERGED = (
        2,
        "diverged",
        "the child's flight stopped: it left the envelope, went non-finite or ran out of steps",
    )
    NOT_CONVERGED = (
        3,
        "not converged",
        "the child did not come within the convergence tolerance of its x_a by t_d + horizon",
    )
    NOT_HURWITZ = 4, "not hurwitz", "A_G(x) had an eigenvalue with Re >= 0 at a monitoring sample"
    INPUT_LIMIT = 5, "input limit", "a command left its limits at a monitoring sample (input policy 'check')"
