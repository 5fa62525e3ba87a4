"""Linearisation of the aircraft at any point (paper eq. 7), by automatic differentiation."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .. import _checks as check
from .._numerics import ShortRepr
from .aircraft import STATE_NAMES, Aircraft, aircraft_arg

__all__ = ["LinearModel", "linearize"]


@dataclass(frozen=True, eq=False, repr=False)
class LinearModel(ShortRepr):
    """``Δẋ = A Δx + B Δu`` about the reference point ``(x_ref, u_ref)`` (paper eq. 7).

    Attributes
    ----------
    A : ndarray, shape (4, 4)
    B : ndarray, shape (4, 2)
    x_ref : ndarray, shape (4,)
    u_ref : ndarray, shape (2,)
    f_ref : ndarray, shape (4,)
        ``f(x_ref, u_ref)``; zero only when the reference point is an exact equilibrium.
        The paper's is not (docs/model.md#auxiliary-equilibria), which is why each gain flies its own FCM.
    aircraft : Aircraft
    """

    A: np.ndarray
    B: np.ndarray
    x_ref: np.ndarray
    u_ref: np.ndarray
    f_ref: np.ndarray
    aircraft: Aircraft

    def to_control(self):
        """The model as a python-control ``StateSpace`` (C = I, D = 0), states and inputs named."""
        import control

        n, m = self.B.shape
        return control.ss(
            self.A,
            self.B,
            np.eye(n),
            np.zeros((n, m)),
            states=list(STATE_NAMES),
            inputs=list(self.aircraft.input_names),
            outputs=list(STATE_NAMES),
            name=f"{self.aircraft.name}-linear",
        )


def linearize(aircraft: Aircraft, x, u) -> LinearModel:
    """Jacobians ``A = ∂f/∂x``, ``B = ∂f/∂u`` at ``(x, u)``, exact (``jax.jacfwd``).

    Parameters
    ----------
    aircraft : Aircraft
    x : array_like, shape (4,)
        ``[V, alpha, theta, q]``; need not be an equilibrium.
    u : array_like, shape (2,)
        ``[CT, delta_e]``.
    """
    aircraft_arg(aircraft)  # every argument, named in any error, before any work
    check.state_arg(x, "x")
    check.array(u, "u", (2,), what="[CT, delta_e], 2 numbers,")
    x = np.asarray(x, dtype=float).reshape(4)
    u = np.asarray(u, dtype=float).reshape(2)
    from ..engine._analysis import linearization

    A, B, f = linearization(aircraft.params, x, u)
    return LinearModel(np.asarray(A), np.asarray(B), x, u, np.asarray(f), aircraft)


def linear_model_arg(value, arg: str = "model", *, optional: bool = True) -> LinearModel | None:
    """``value`` if it is a :class:`LinearModel` (or ``None`` where ``optional``)."""
    if value is None and optional:
        return None
    return check.instance(value, arg, LinearModel, "a LinearModel (trustuav.linearize()) or None")
