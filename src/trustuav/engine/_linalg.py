"""Small-matrix linear algebra that is safe to run on several threads: σmax without a LAPACK
call, and eigenvalues by one unbatched LAPACK call per matrix.

``jnp.linalg.svd`` on the CPU is a LAPACK custom call. Batched, it splits its batch over XLA's
intra-op thread pool and waits for the pieces, and two programs doing that at once can
deadlock the pool (see :func:`trustuav.engine._aot._serialised`); each call also costs a few
microseconds of dispatch per 4×4 matrix. The largest singular value is the square root of the
largest eigenvalue of the symmetric EᵀE, and cyclic Jacobi rotations find that eigenvalue in
straight-line arithmetic that XLA fuses across a batch: 1.8 µs a sample instead of 3.1 for
``svd`` on this machine, to a relative 1e-15 of numpy's SVD (``tests/test_engine.py``).
"""

from __future__ import annotations

from ._config import jax_module

jax = jax_module()
import jax.numpy as jnp  # noqa: E402

__all__ = ["eigvals", "sigma_max"]

SWEEPS = 6
"""Cyclic Jacobi sweeps. Convergence is quadratic; for 4×4 the off-diagonal part is at round-off
after four, and six leave a margin."""


def _largest_symmetric_eigenvalue(M, sweeps: int = SWEEPS):
    n = M.shape[0]
    a = [[M[i, j] for j in range(n)] for i in range(n)]
    for _ in range(sweeps):
        for p in range(n):
            for q in range(p + 1, n):
                apq, app, aqq = a[p][q], a[p][p], a[q][q]
                nonzero = apq != 0
                # the rotation that zeroes a[p][q]: t = tan θ, the smaller root (stable)
                tau = (aqq - app) / (2.0 * jnp.where(nonzero, apq, 1.0))
                t = jnp.where(tau >= 0, 1.0, -1.0) / (jnp.abs(tau) + jnp.sqrt(1.0 + tau * tau))
                t = jnp.where(nonzero, t, 0.0)
                c = 1.0 / jnp.sqrt(1.0 + t * t)
                s = t * c
                for k in range(n):
                    if k != p and k != q:
                        akp, akq = a[k][p], a[k][q]
                        a[k][p] = a[p][k] = c * akp - s * akq
                        a[k][q] = a[q][k] = s * akp + c * akq
                a[p][p] = app - t * apq
                a[q][q] = aqq + t * apq
                a[p][q] = a[q][p] = jnp.zeros_like(apq)
    return jnp.max(jnp.stack([a[i][i] for i in range(n)]))


def sigma_max(E):
    """The largest singular value (the 2-norm) of a small square matrix ``E``."""
    return jnp.sqrt(jnp.maximum(_largest_symmetric_eigenvalue(E.T @ E), 0.0))


@jax.custom_batching.custom_vmap
def eigvals(J):
    """``jnp.linalg.eigvals`` of one square matrix, kept unbatched under any ``vmap``: a batch
    becomes a loop (``lax.map``) of single-matrix LAPACK calls. JAX's batched eigenvalue call
    splits its batch over the intra-op pool and waits for the pieces, which deadlocks two
    programs running at once (:func:`trustuav.engine._aot._serialised`); one matrix at a time it
    runs in the calling thread, at 5.8 µs a 4×4 matrix instead of 3.9 (measured here), and
    programs that use it run side by side. Not differentiable (nothing differentiates it)."""
    return jnp.linalg.eigvals(J)


@eigvals.def_vmap
def _eigvals_vmap(axis_size, in_batched, J):
    (batched,) = in_batched
    if not batched:
        return eigvals(J), False
    return jax.lax.map(eigvals, J), True
