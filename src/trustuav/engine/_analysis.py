"""Analysis kernels, jitted once with the aircraft and the controller as data: the
linearisation, a root solve for trim, and a batched Newton for auxiliary equilibria."""

from __future__ import annotations

from ._config import jax_module

jax = jax_module()
import jax.numpy as jnp  # noqa: E402
import optimistix as optx  # noqa: E402

from ._aot import kernel  # noqa: E402
from ._dynamics import closed_loop, dynamics  # noqa: E402

__all__ = ["equilibrium_batch", "linearization", "steady_jacobian", "steady_residual"]


def _linearization(p, x, u):
    """``(A, B, f)`` with ``A = ∂f/∂x``, ``B = ∂f/∂u`` (``jax.jacfwd``) and ``f = f(x, u)``."""
    A, B = jax.jacfwd(dynamics, argnums=(1, 2))(p, x, u)
    return A, B, dynamics(p, x, u)


def _steady(z, p, V, gamma, CT, mode):
    """Steady flight at airspeed V: three equations (V̇, α̇, q̇) with x = [V, α, γ + α, 0].

    ``mode`` 0: unknowns (α, CT, δe) at the given γ (trim); ``mode`` 1: unknowns (α, γ, δe) at
    the given CT (the steepest glide or climb a thrust limit allows)."""
    alpha, w, de = z[0], z[1], z[2]
    g = jnp.where(mode == 0, gamma, w)
    ct = jnp.where(mode == 0, w, CT)
    x = jnp.stack([V, alpha, g + alpha, jnp.zeros_like(V)])
    f = dynamics(p, x, jnp.stack([ct, de]))
    return jnp.stack([f[0], f[1], f[3]])


steady_residual = kernel(_steady, "steady_residual")
steady_jacobian = kernel(jax.jacfwd(_steady), "steady_jacobian")


def _equilibrium(p, g, x_lin, rtol, atol):
    fn = lambda x, args: closed_loop(p, g, x)  # noqa: E731
    sol = optx.root_find(fn, optx.Newton(rtol=rtol, atol=atol), x_lin, max_steps=64, throw=False)
    x = sol.value
    # One more Newton step: the solver stops on a step criterion, not on the residual.
    J = jax.jacfwd(lambda x: closed_loop(p, g, x))(x)
    r = closed_loop(p, g, x)
    x2 = x - jnp.linalg.solve(J, r)
    r2 = closed_loop(p, g, x2)
    better = jnp.all(jnp.isfinite(r2)) & (jnp.linalg.norm(r2) < jnp.linalg.norm(r))
    x = jnp.where(better, x2, x)
    r = jnp.where(better, r2, r)
    J = jax.jacfwd(lambda x: closed_loop(p, g, x))(x)
    return x, jnp.linalg.norm(r), J


def _equilibrium_batch(p, g, x_lin, rtol, atol):
    """Auxiliary equilibria ``f_G(x_a) = 0`` by Newton on the exact Jacobian (optimistix),
    from the linear predictions ``x_lin`` (B, 4): returns ``(x_a, residual, A_G(x_a))``."""
    return jax.vmap(_equilibrium)(p, g, x_lin, rtol, atol)


linearization = kernel(_linearization, "linearization")
equilibrium_batch = kernel(_equilibrium_batch, "equilibrium_batch")
