"""Shared numerical helpers: a root solve with exact Jacobians, eigen-analysis, JSON."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np


def solve_root(
    fun: Callable, jac: Callable, z0, args=(), *, tol: float = 1e-12
) -> tuple[np.ndarray, float, bool]:
    """Solve ``fun(z, *args) = 0`` with MINPACK's hybrid method and the exact Jacobian ``jac``.

    ``fun`` and ``jac`` are jitted once at module level (``jac`` from ``jax.jacfwd``, never
    from numerical differencing); ``args`` are data, so a new condition is no new compile.
    Returns ``(z, residual_norm, converged)``.
    """
    f = lambda z: np.asarray(fun(z, *args))  # noqa: E731
    J = lambda z: np.asarray(jac(z, *args))  # noqa: E731
    import scipy.optimize

    sol = scipy.optimize.root(f, np.asarray(z0, dtype=float), jac=J, method="hybr", options={"xtol": 1e-15})
    z = np.asarray(sol.x, dtype=float)
    # One Newton polish: hybr stops on a step criterion, not the residual.
    r = f(z)
    if np.all(np.isfinite(r)):
        try:
            z_new = z - np.linalg.solve(J(z), r)
            r_new = f(z_new)
            if np.linalg.norm(r_new) < np.linalg.norm(r):
                z, r = z_new, r_new
        except np.linalg.LinAlgError:
            pass
    res = float(np.linalg.norm(r))
    return z, res, bool(np.isfinite(res) and res < tol)


class ShortRepr:
    """A dataclass mixin whose repr shows numbers and names in full and arrays by shape, so
    that a result prints in a line or two instead of dumping its samples."""

    def __repr__(self) -> str:
        import dataclasses

        parts = []
        for f in dataclasses.fields(self):
            if not f.repr:
                continue
            v = getattr(self, f.name)
            if isinstance(v, np.ndarray):
                text = f"array{v.shape}" if v.size > 6 else np.array2string(v, precision=5, separator=", ")
            elif isinstance(v, (dict, list, tuple)) and len(v) > 6:
                text = f"{type(v).__name__}({len(v)} items)"
            elif isinstance(v, dict):
                text = "{" + ", ".join(map(str, v)) + "}"
            elif hasattr(v, "name") and not isinstance(v, (str, int, float)):
                text = f"<{type(v).__name__} {v.name}>"
            else:
                text = repr(v)
            parts.append(f"{f.name}={text}")
        return f"{type(self).__name__}({', '.join(parts)})"


def runs(flags) -> list[slice]:
    """The maximal stretches where ``flags`` is true, as index slices (run-length encoding)."""
    f = np.concatenate([[False], np.asarray(flags, bool), [False]])
    edges = np.flatnonzero(np.diff(f.astype(np.int8)))
    return [slice(int(a), int(b)) for a, b in zip(edges[::2], edges[1::2])]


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
