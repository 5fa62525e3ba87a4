"""Shared numerical helpers: a root solve with exact Jacobians, and eigen-analysis."""

from __future__ import annotations

from collections.abc import Callable

import jax
import numpy as np
import scipy.optimize


def solve_root(fun: Callable, z0, *, tol: float = 1e-12) -> tuple[np.ndarray, float, bool]:
    """Solve ``fun(z) = 0`` with MINPACK's hybrid method and the exact Jacobian of ``fun``.

    ``fun`` is a ``jax.numpy`` function; its Jacobian comes from ``jax.jacfwd``, never from
    numerical differencing. Returns ``(z, residual_norm, converged)``.
    """
    f = jax.jit(fun)
    jac = jax.jit(jax.jacfwd(fun))
    sol = scipy.optimize.root(
        lambda z: np.asarray(f(z)),
        np.asarray(z0, dtype=float),
        jac=lambda z: np.asarray(jac(z)),
        method="hybr",
        options={"xtol": 1e-15},
    )
    z = np.asarray(sol.x, dtype=float)
    # One Newton polish: hybr stops on a step criterion, not the residual.
    r = np.asarray(f(z))
    if np.all(np.isfinite(r)):
        try:
            z_new = z - np.linalg.solve(np.asarray(jac(z)), r)
            r_new = np.asarray(f(z_new))
            if np.linalg.norm(r_new) < np.linalg.norm(r):
                z, r = z_new, r_new
        except np.linalg.LinAlgError:
            pass
    res = float(np.linalg.norm(r))
    return z, res, bool(np.isfinite(res) and res < tol)


def unit_eigvecs(M: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Eigenvalues (sorted by real part, then imaginary) and unit-column eigenvectors."""
    lam, V = np.linalg.eig(np.asarray(M, dtype=float))
    order = np.lexsort((lam.imag, lam.real))
    lam, V = lam[order], V[:, order]
    return lam, V / np.linalg.norm(V, axis=0)


def sort_poles(p) -> np.ndarray:
    p = np.asarray(p, dtype=complex)
    return p[np.lexsort((p.imag, p.real))]


def json_safe(obj):
    """Plain JSON types: numpy scalars unwrapped, NaN and inf as None, complex as [re, im]."""
    if isinstance(obj, (np.floating, np.integer, np.bool_)):
        obj = obj.item()
    if isinstance(obj, float):
        return obj if np.isfinite(obj) else None
    if isinstance(obj, complex):
        return [json_safe(obj.real), json_safe(obj.imag)]
    if isinstance(obj, dict):
        return {str(k): json_safe(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [json_safe(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return json_safe(obj.tolist())
    return obj
