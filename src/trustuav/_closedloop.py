"""The closed loop ``f_G(x) = f(x, u_ref − G (x − x_ref))`` (paper eqs. 9, 21), once, in jax."""

from __future__ import annotations

from collections.abc import Callable
from functools import lru_cache
from typing import NamedTuple

import jax

from .aircraft import Aircraft

__all__ = ["ClosedLoopFns", "closed_loop", "closed_loop_fns", "control_law"]


def control_law(G, x_ref, u_ref, x):
    """``u = u_ref − G (x − x_ref)`` (paper eq. 8)."""
    return u_ref - G @ (x - x_ref)


def closed_loop(aircraft: Aircraft, G, x_ref, u_ref, x):
    """``ẋ = f(x, u_ref − G (x − x_ref))`` for ``x = [V, alpha, theta, q]``."""
    return aircraft.dynamics(x, control_law(G, x_ref, u_ref, x))


class ClosedLoopFns(NamedTuple):
    """Jitted closed-loop functions, both called as ``fn(G, x_ref, u_ref, x)``."""

    f: Callable
    jacobian: Callable


@lru_cache(maxsize=32)
def closed_loop_fns(aircraft: Aircraft) -> ClosedLoopFns:
    """``f_G`` and its exact Jacobian ``A_G = ∂f_G/∂x`` at one state.

    ``A_G`` holds the ∂b/∂x·u terms and the −b(x)·G term (SPEC.md §4); it comes from
    ``jax.jacfwd`` (automatic differentiation). :mod:`trustuav.monitor` batches it over
    samples with ``vmap``.
    """

    def f(G, x_ref, u_ref, x):
        return closed_loop(aircraft, G, x_ref, u_ref, x)

    return ClosedLoopFns(jax.jit(f), jax.jit(jax.jacfwd(f, argnums=3)))
