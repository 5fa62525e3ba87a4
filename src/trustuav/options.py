"""Options shared by every layer: one definition of each default.

- :data:`INPUT_POLICIES`: how a verification treats the input limits;
- :data:`SOLVERS`: the ODE solvers a flight may use;
- :class:`SolverOptions`: a solver with its tolerances and step budget, passed as one object
  (as diffrax passes ``PIDController(rtol, atol)``).
"""

from __future__ import annotations

from dataclasses import dataclass

from . import _checks as check

__all__ = ["CHECK_SOLVER", "DEFAULT_SOLVER", "INPUT_POLICIES", "SOLVERS", "SolverOptions"]

INPUT_POLICIES = ("check", "saturate", "ignore")
"""How a verification treats the input limits: ``check`` fails a switch whose commands leave
them, ``saturate`` clips the commands and flies on, ``ignore`` flies the commands as they are."""

SOLVERS = ("tsit5", "dopri5", "dopri8")
"""diffrax's explicit Runge-Kutta solvers a flight may use (5th, 5th and 8th order)."""


@dataclass(frozen=True)
class SolverOptions:
    """An adaptive solver and its PID step-size control.

    Attributes
    ----------
    solver : {"tsit5", "dopri5", "dopri8"}
    rtol, atol : float
        Relative and absolute tolerances of the step-size controller.
    max_steps : int
        Step budget of one flight segment.
    """

    solver: str = "tsit5"
    rtol: float = 1e-9
    atol: float = 1e-11
    max_steps: int = 200_000

    def __post_init__(self):
        check.choice(self.solver, "solver", SOLVERS)
        object.__setattr__(self, "rtol", check.positive(self.rtol, "rtol"))
        object.__setattr__(self, "atol", check.positive(self.atol, "atol"))
        check.integer(self.max_steps, "max_steps", lo=1, hi=check.MAX_STEPS)

    def to_dict(self) -> dict:
        return {"solver": self.solver, "rtol": self.rtol, "atol": self.atol, "max_steps": self.max_steps}


DEFAULT_SOLVER = SolverOptions()
"""A flight's defaults (:func:`trustuav.simulate`, a verification's parent and child flights)."""

CHECK_SOLVER = SolverOptions(max_steps=20_000)
"""The defaults of the batched kernels that reduce each flight to metrics (sweeps, the library,
the supervisor, :func:`trustuav.engine.fly_switches`): the same tolerances, a smaller step
budget (a flight that needs more than 20,000 steps over a horizon of tens of seconds is
stiff or diverging, and is reported as a step-limit stop)."""
