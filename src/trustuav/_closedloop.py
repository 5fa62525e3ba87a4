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
    """Jitted closed-loop functions, all called as ``fn(G, x_ref, u_ref, x)``."""

    f: Callable
    jacobian: Callable
    f_batch: Callable
    jacobian_batch: Callable


@lru_cache(maxsize=32)
def closed_loop_fns(aircraft: Aircraft) -> ClosedLoopFns:
    """``f_G`` and its exact Jacobian ``A_G = ∂f_G/∂x``, single and batched over x (vmap).

    ``A_G`` holds the ∂b/∂x·u terms and the −b(x)·G term (SPEC.md §4); it comes from
    ``jax.jacfwd``, never from finite differences.
    """

    def f(G, x_ref, u_ref, x):
        return closed_loop(aircraft, G, x_ref, u_ref, x)

    jac = jax.jacfwd(f, argnums=3)
    over_x = (None, None, None, 0)
    return ClosedLoopFns(
        jax.jit(f), jax.jit(jac), jax.jit(jax.vmap(f, over_x)), jax.jit(jax.vmap(jac, over_x))
    )
