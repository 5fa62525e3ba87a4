"""Polynomials in the state deviation ``e = x − x_a``: monomials as exponent tuples, arithmetic
on ``{exponents: coefficient}`` dicts, affine changes of variables, batched evaluation."""

from __future__ import annotations

import itertools

import numpy as np

__all__ = ["add", "affine", "evaluate", "exponents", "from_arrays", "mul", "power", "scale", "to_arrays"]


def exponents(n: int, degree: int) -> list[tuple[int, ...]]:
    """Every exponent tuple of ``n`` variables with total degree ≤ ``degree``, by degree."""
    out = [e for e in itertools.product(range(degree + 1), repeat=n) if sum(e) <= degree]
    return sorted(out, key=lambda e: (sum(e), tuple(-k for k in e)))


def add(*ps: dict) -> dict:
    out: dict = {}
    for p in ps:
        for e, c in p.items():
            out[e] = out.get(e, 0.0) + c
    return out


def scale(p: dict, a: float) -> dict:
    return {e: a * c for e, c in p.items()}


def mul(p: dict, q: dict) -> dict:
    out: dict = {}
    for e1, c1 in p.items():
        for e2, c2 in q.items():
            e = tuple(a + b for a, b in zip(e1, e2))
            out[e] = out.get(e, 0.0) + c1 * c2
    return out


def power(p: dict, k: int, n: int) -> dict:
    out = {(0,) * n: 1.0}
    for _ in range(k):
        out = mul(out, p)
    return out


def affine(row, shift: float) -> dict:
    """The polynomial ``row · e + shift`` (``row`` of length n)."""
    n = len(row)
    p = {tuple(int(i == j) for i in range(n)): float(a) for j, a in enumerate(row) if a != 0.0}
    if shift != 0.0:
        p[(0,) * n] = float(shift)
    return p


def compose(exps, coefs, A, b) -> dict:
    """``q(w)`` with ``w = A e + b`` as a polynomial in ``e``: ``q`` has monomials ``exps`` (in
    the m variables of w) and coefficients ``coefs``; ``A`` is (m, n)."""
    A = np.asarray(A, float)
    m, n = A.shape
    lin = [affine(A[i], float(b[i])) for i in range(m)]
    cache: dict = {}

    def pw(i, k):
        if (i, k) not in cache:
            cache[(i, k)] = power(lin[i], k, n)
        return cache[(i, k)]

    out: dict = {}
    for e, c in zip(exps, coefs):
        if c == 0.0:
            continue
        term = {(0,) * n: float(c)}
        for i, k in enumerate(e):
            if k:
                term = mul(term, pw(i, k))
        out = add(out, term)
    return out


def to_arrays(p: dict, *, drop: float = 0.0) -> tuple[list[list[int]], list[float]]:
    """``(exponents, coefficients)`` sorted by degree, coefficients of magnitude ≤ ``drop``
    left out."""
    items = sorted(((e, c) for e, c in p.items() if abs(c) > drop), key=lambda ec: (sum(ec[0]), ec[0]))
    return [list(map(int, e)) for e, _ in items], [float(c) for _, c in items]


def from_arrays(exps, coefs) -> dict:
    return {tuple(int(k) for k in e): float(c) for e, c in zip(exps, coefs)}


def evaluate(exps, coefs, E) -> np.ndarray:
    """The polynomial at each row of ``E`` (N, n)."""
    E = np.atleast_2d(np.asarray(E, float))
    exps = np.asarray(exps, int).reshape(-1, E.shape[1])
    coefs = np.asarray(coefs, float)
    if exps.shape[0] == 0:
        return np.zeros(E.shape[0])
    dmax = int(exps.max()) if exps.size else 0
    powers = np.ones((dmax + 1, *E.shape))
    for k in range(1, dmax + 1):
        powers[k] = powers[k - 1] * E
    out = np.zeros(E.shape[0])
    cols = np.arange(E.shape[1])
    for e, c in zip(exps, coefs):
        out += c * np.prod(powers[e, :, cols].T, axis=1)
    return out
