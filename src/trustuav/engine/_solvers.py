"""diffrax's explicit Runge-Kutta pairs with their stages unrolled.

diffrax computes the stages of a Runge-Kutta step in a ``while_loop`` over the stage index,
writing each stage into a buffer (that keeps its autodiff general). On the CPU every loop
iteration is a run of small XLA operations, so for the 4-state model here the stage loop, not
the model, is most of the cost of a step. The solvers below are diffrax's own classes (the
same tableau, error estimate, FSAL state, dense output and interpolation; diffrax still does
the step-size control, events and output), with one method replaced: ``step`` writes the
stages out as straight-line code, which XLA fuses.

On the paper's switch this makes both a batch and a single flight cheaper (the figures, dated,
are in docs/sweeps.md, *Measured costs*).
``tests/test_engine.py`` checks a step against diffrax's to round-off.
"""

from __future__ import annotations

from ._config import jax_module

jax = jax_module()
import diffrax  # noqa: E402
import equinox.internal as eqxi  # noqa: E402
import jax.numpy as jnp  # noqa: E402

__all__ = ["SOLVERS", "Dopri5", "Dopri8", "Tsit5"]


class _UnrolledFSAL:
    """``step`` for an explicit, first-same-as-last tableau on an ``ODETerm`` with an array
    state; the result is diffrax's ``(y1, y_error, dense_info, solver_state, result)``."""

    def step(self, terms, t0, t1, y0, args, solver_state, made_jump):
        tab = self.tableau
        first_step, f_prev = solver_state
        control = terms.contr(t0, t1)
        # The stored last stage is stale on the first step and after a jump (as in diffrax).
        fresh = eqxi.unvmap_any(first_step | made_jump)
        f = jax.lax.cond(fresh, lambda: terms.vf(t0, y0, args), lambda: f_prev)
        ks = [terms.prod(f, control)]
        dt = t1 - t0
        for a, c in zip(tab.a_lower, tab.c):
            yi = y0 + sum(float(aj) * kj for aj, kj in zip(a, ks) if aj != 0)
            f = terms.vf(t1 if c == 1 else t0 + float(c) * dt, yi, args)
            ks.append(terms.prod(f, control))
        # First same as last: the last stage is evaluated at (t1, y1), so y1 is its input.
        y1 = yi
        y_error = sum(float(b) * k for b, k in zip(tab.b_error, ks) if b != 0)
        dense_info = dict(y0=y0, y1=y1, k=jnp.stack(ks))
        return y1, y_error, dense_info, (False, f), diffrax.RESULTS.successful


class Tsit5(_UnrolledFSAL, diffrax.Tsit5):
    """diffrax's Tsit5 with an unrolled step."""


class Dopri5(_UnrolledFSAL, diffrax.Dopri5):
    """diffrax's Dopri5 with an unrolled step."""


class Dopri8(_UnrolledFSAL, diffrax.Dopri8):
    """diffrax's Dopri8 (14 stages, first same as last) with an unrolled step."""


SOLVERS = {"tsit5": Tsit5, "dopri5": Dopri5, "dopri8": Dopri8}
"""The solvers a flight may name."""
