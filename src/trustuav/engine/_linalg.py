"""Small-matrix linear algebra that is safe to run on several threads: σmax without a LAPACK
call, and eigenvalues by one unbatched LAPACK call per matrix.

``jnp.linalg.svd`` on the CPU is a LAPACK custom call. Batched, it splits its batch over XLA's
intra-op thread pool and waits for the pieces, and two programs doing that at once can
deadlock the pool (see :func:`trustuav.engine._aot._serialised`); each call also costs a few
microseconds of dispatch per 4×4 matrix. The largest singular value is the square root of the
largest eigenvalue of the symmetric EᵀE, and cyclic Jacobi rotations find that eigenvalue in
straight-line arithmetic that XLA fuses across a batch (five sweeps), cheaper than ``svd``
(docs/sweeps.md, *Measured costs*), to a relative 1e-15 of numpy's SVD (``tests/test_engine.py``).

The largest real part of a 4×4's eigenvalues along a flight comes from a few eigenvalue solves
(:func:`max_real_eig_candidates`): the Routh-Hurwitz terms of each characteristic polynomial,
shifted by the largest real part found so far, rule out the matrices that cannot exceed it.
Inside a compiled program, :func:`max_real_eig_at_max` finds the matrix that holds the
maximum by bisection on the same shifted test (:func:`max_real_part`, straight-line arithmetic
across the batch) and solves only that one.
"""

from __future__ import annotations

from ._config import jax_module

jax = jax_module()
import jax.numpy as jnp  # noqa: E402

__all__ = [
    "charpoly4",
    "eigvals",
    "hurwitz_margin",
    "max_real_eig_at_max",
    "max_real_eig_candidates",
    "max_real_part",
    "routh_hurwitz",
    "sigma_max",
]

SWEEPS = 5
"""Cyclic Jacobi sweeps. Convergence is quadratic: over 90,000 random and degenerate 4×4
matrices (``tests/test_engine.py``'s set, ×10) the largest relative error against numpy's SVD
is 1e-4 after three sweeps, 8e-10 after four, and 1e-15 after five and after six; along the
paper's flights three already give 1e-15. σmax is most of the monitoring kernel's cost, and
each sweep about 15 % of that kernel's time."""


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
    runs in the calling thread, somewhat dearer per matrix than the batched call
    (docs/sweeps.md, *Measured costs*), and programs that use it run side by side. Not
    differentiable (nothing differentiates it)."""
    return jnp.linalg.eigvals(J)


@eigvals.def_vmap
def _eigvals_vmap(axis_size, in_batched, J):
    (batched,) = in_batched
    if not batched:
        return eigvals(J), False
    return jax.lax.map(eigvals, J), True


def charpoly4(J):
    """Coefficients ``(a1, a2, a3, a4)`` of ``det(sI − J) = s⁴ + a1 s³ + a2 s² + a3 s + a4`` for
    4×4 matrices ``J`` (..., 4, 4), from the principal minors in straight-line arithmetic; for
    numpy or jax arrays."""
    j = [[J[..., r, c] for c in range(4)] for r in range(4)]

    def m2(a, b):  # the 2×2 minor of rows (a, b), columns (c, d)
        return lambda c, d: j[a][c] * j[b][d] - j[a][d] * j[b][c]

    def det3(a, b, c):
        return (
            j[a][a] * (j[b][b] * j[c][c] - j[b][c] * j[c][b])
            - j[a][b] * (j[b][a] * j[c][c] - j[b][c] * j[c][a])
            + j[a][c] * (j[b][a] * j[c][b] - j[b][b] * j[c][a])
        )

    a1 = -(j[0][0] + j[1][1] + j[2][2] + j[3][3])
    a2 = sum(m2(a, b)(a, b) for a in range(4) for b in range(a + 1, 4))
    a3 = -(det3(1, 2, 3) + det3(0, 2, 3) + det3(0, 1, 3) + det3(0, 1, 2))
    top, bottom = m2(0, 1), m2(2, 3)  # Laplace expansion along the first two rows
    a4 = (
        top(0, 1) * bottom(2, 3) - top(0, 2) * bottom(1, 3) + top(0, 3) * bottom(1, 2)
        + top(1, 2) * bottom(0, 3) - top(1, 3) * bottom(0, 2) + top(2, 3) * bottom(0, 1)
    )  # fmt: skip
    return a1, a2, a3, a4


def routh_hurwitz(a, shift=0.0):
    """The Routh-Hurwitz terms of the quartic with coefficients ``a = (a1, a2, a3, a4)``
    (:func:`charpoly4`) shifted by ``shift``, i.e. of ``det((s + shift) I − J)``:
    ``(b1, b3, b4, Δ2, Δ3)``. All are positive exactly when every root has real part below
    ``shift`` (with ``shift = 0``: ``J`` is Hurwitz). For numpy or jax arrays."""
    a1, a2, a3, a4 = a
    c = shift
    b1 = a1 + 4 * c
    b2 = a2 + 3 * a1 * c + 6 * c * c
    b3 = a3 + 2 * a2 * c + 3 * a1 * c * c + 4 * c**3
    b4 = a4 + c * (a3 + c * (a2 + c * (a1 + c)))
    d2 = b1 * b2 - b3
    return b1, b3, b4, d2, b3 * d2 - b1 * b1 * b4


def hurwitz_margin(J):
    """Positive exactly when the 4×4 ``J`` is Hurwitz: the smallest of the Routh-Hurwitz terms
    (:func:`routh_hurwitz`) of its characteristic polynomial, each scaled by a power of
    ``|a1|`` to be dimensionless. Continuous in ``J``, so a solver event can locate where a
    flight's Jacobian stops being Hurwitz (jax)."""
    a = charpoly4(J)
    b1, b3, b4, d2, d3 = routh_hurwitz(a)
    r = jnp.maximum(jnp.abs(a[0]), 1e-12)  # a scale, s⁻¹
    return jnp.min(jnp.stack([b1 / r, b3 / r**3, b4 / r**4, d2 / r**3, d3 / r**6]))


def max_real_eig_candidates(J, seeds: int = 8):
    """The largest real part of the eigenvalues of each 4×4 ``J`` (N, 4, 4) where it may be the
    largest over all N, ``-inf`` where it is certainly not: the maximum and where it is reached
    are those of the full eigenvalue solve, at a few dozen solves instead of N.

    Eigenvalues are solved (numpy) at ``seeds`` evenly spaced matrices; ``c`` is the largest real
    part so far. A matrix with every eigenvalue below ``c`` (:func:`routh_hurwitz` on its
    characteristic polynomial shifted by ``c``) cannot hold the maximum; of the others, ``seeds``
    evenly spaced ones are solved next, until none is left. A matrix with a non-finite entry
    gets NaN (numpy's solve refuses it), as a full solve through LAPACK gives."""
    import numpy as np

    J = np.asarray(J, float)
    N = J.shape[0]
    re = np.full(N, -np.inf)
    finite = np.all(np.isfinite(J), axis=(1, 2))
    re[~finite] = np.nan
    if not finite.any():
        return re
    a = charpoly4(J)
    done = ~finite
    rows = np.flatnonzero(finite)
    todo = rows[np.unique(np.linspace(0, rows.size - 1, max(seeds, 2)).astype(int))]
    while todo.size:
        re[todo] = np.linalg.eigvals(J[todo]).real.max(axis=1)
        done[todo] = True
        c = np.max(re[done & finite])
        rest = np.flatnonzero(~done)
        below = np.logical_and.reduce([t > 0 for t in routh_hurwitz(tuple(x[rest] for x in a), c)])
        maybe = rest[~below]
        todo = maybe if maybe.size <= seeds else maybe[np.linspace(0, maybe.size - 1, seeds).astype(int)]
    return re


BISECTIONS = 60
"""Bisection steps of :func:`max_real_part`: the bracket starts at twice Fujiwara's bound on
the roots' moduli and halves each step, so 60 steps leave 2⁻⁵⁸ of that bound, below the
round-off of the Routh-Hurwitz terms themselves."""


def max_real_part(a, steps: int = BISECTIONS):
    """The largest real part of the roots of ``s⁴ + a1 s³ + a2 s² + a3 s + a4`` (``a`` from
    :func:`charpoly4`, any batch shape; jax), by bisection on :func:`routh_hurwitz`: the
    smallest shift left of which no root lies. Over random 4×4 matrices it agrees with numpy's
    eigenvalues to a relative 1e-13 (``tests/test_engine.py``); a k-fold root at the maximum
    costs accuracy as the k-th root of the round-off does (1e-8 for a double root)."""
    a1, a2, a3, a4 = a
    # Fujiwara: every root has modulus below 2 max(|a1|, |a2|^½, |a3|^⅓, |a4/2|^¼)
    bound = 2.0 * jnp.maximum(
        jnp.maximum(jnp.abs(a1), jnp.sqrt(jnp.abs(a2))),
        jnp.maximum(jnp.cbrt(jnp.abs(a3)), jnp.sqrt(jnp.sqrt(jnp.abs(0.5 * a4)))),
    )
    hi = 2.0 * bound + 1e-300  # every root lies left of hi, none left of lo
    lo = -hi

    def step(_, bracket):
        lo, hi = bracket
        mid = 0.5 * (lo + hi)
        left = jnp.all(jnp.stack([t > 0 for t in routh_hurwitz(a, mid)]), axis=0)
        return jnp.where(left, lo, mid), jnp.where(left, mid, hi)

    return jax.lax.fori_loop(0, steps, step, (lo, hi))[1]


def max_real_eig_at_max(J, valid):
    """For matrices ``J`` (N, 4, 4) and a mask ``valid`` (N,): the largest real part of the
    eigenvalues of the valid matrix that holds the maximum over them, in its row, and ``-inf``
    in every other row; so the maximum and where it is reached are those of a full eigenvalue
    solve, at one solve (:func:`eigvals`) instead of N. The row comes from :func:`max_real_part`
    (a near tie, within its error, may pick the other row; the value then differs by less)."""
    estimate = jnp.where(valid, max_real_part(charpoly4(J)), -jnp.inf)
    i = jnp.argmax(estimate)
    exact = eigvals(J[i]).real.max()
    return jnp.where(jnp.arange(J.shape[0]) == i, exact, -jnp.inf)
