"""A statistical certificate: a set fitted to the simulated basin, then tested by the scenario
bound.

**The shape.** The basins here are thin slabs: thin along one direction (for the paper's MAV, a
combination close to the elevator command, whose gain on V is about 1 rad per m/s), wide and
curved in the three others, and cut by the box. The fit uses that: ``n``, the direction of least
spread of the basin's states (box-normalised), gives the thin coordinate ``t = n·(e/box)``;
the three box-normalised coordinates ``r`` left when the one most aligned with ``n`` is dropped
span the others. Along each of M lines ``r = const`` the basin is (very nearly) one interval
``[t_lo, t_hi]``; each line is scanned by flights at 16 points and its two ends are found by
bisection, 10 flights each. Polynomials fit the centre ``m(r)`` (degree 4) and the squared
half-width ``s(r)`` (degree 8; a negative target on lines without basin), and the set is

    ``V(e) = (t − m(r))² − s(r) ≤ −λ``          (a polynomial of degree 8 in e)

within a box about x_a (the sampling box, cut to the set's reach: half as far again as the
fitted basin's states inside the set and the lines' ends; and, under ``check``, where the
commands are within their limits); ``s`` is scaled by
a factor ``a ≤ 1`` and ``λ`` is the smallest shift that keeps every held-out line's interval
inside its measured basin at that ``a``, the ``a`` chosen for the most coverage of the training
lines. The lines' ``r`` are drawn arcsine-distributed (denser near the box's faces, where a
polynomial fit is weakest).

**The test.** ``N = ⌈ln(A/δ)/ε⌉`` states are drawn uniformly inside the set and each is flown
60 s by the engine. When none fails, ``P(failure) ≤ ε`` at confidence ``1 − δ``: the scenario
bound (were the probability of failure above ε, N draws would all pass with probability
``(1 − ε)^N < e^{−εN} ≤ δ/A``). A draw that fails makes the set shrink to leave it out, and a
fresh test runs; at most ``A`` = 3 tests, and δ is split among them (union bound), so the
confidence holds for the whole procedure.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from . import _poly
from .basin import Basin, fly_states

__all__ = ["StatisticalResult", "scenario_samples", "statistical_certificate"]

ATTEMPTS = 3
"""Tests at most; δ is split among them."""

LINES = 4000
"""Lines scanned for the basin's two ends."""

SCAN = 16
"""Flights along each line before the bisection."""

BISECT = 10
"""Bisection flights at each end of each line."""

DEGREE_M, DEGREE_S = 4, 8
"""Degrees of the fitted centre m(r) and squared half-width s(r)."""

SHRINK = (1.0, 0.95, 0.9, 0.85, 0.8, 0.7)
"""The factors ``a`` tried in ``(t − m)² ≤ a·s − λ``."""


def scenario_samples(epsilon: float, delta: float, attempts: int = ATTEMPTS) -> int:
    """``N = ⌈ln(attempts/δ)/ε⌉``: the draws for P(failure) ≤ ε at confidence 1 − δ over up to
    ``attempts`` tests."""
    return math.ceil(math.log(attempts / delta) / epsilon)


@dataclass(frozen=True)
class StatisticalResult:
    """The fitted polynomial (``exponents``, ``coefficients`` in e), ``level`` (= −λ), the test
    (``samples`` N, ``failures`` in the last test, ``attempts``, ``epsilon``, ``delta``), the
    fit's flights, the time and the domain's half-widths ``domain_box``; ``ok`` False when the
    basin was too small to fit (``reason``)."""

    ok: bool
    reason: str
    exponents: list
    coefficients: list
    level: float
    samples: int
    failures: int
    attempts: int
    epsilon: float | None
    delta: float
    fit_flights: int
    seconds: float
    domain_box: np.ndarray | None = None
    slab: dict | None = None
    test_states: np.ndarray | None = None
    test_ok: np.ndarray | None = None


def _mono(R, exps):
    return np.stack([np.prod(R ** np.asarray(e), axis=1) for e in exps], axis=1)


def _in_basin(aircraft, controller, X, check_inputs):
    conv, within, _ = fly_states(aircraft, controller, X)
    return within if check_inputs else conv


def _limits_ok(aircraft, controller, X):
    u = controller._control(X).reshape(X.shape[0], -1)
    return ~(aircraft.input_violation(u) > 0).any(axis=1)


def statistical_certificate(
    aircraft,
    controller,
    basin: Basin,
    *,
    epsilon: float = 1e-3,
    delta: float = 1e-3,
    lines: int = LINES,
    seed: int = 1,
) -> StatisticalResult:
    """Fit a set to ``basin`` and test it (module docstring).

    Parameters
    ----------
    aircraft, controller
    basin : Basin
        The simulated basin (its policy is the certificate's).
    epsilon, delta : float
        The scenario bound's P(failure) ≤ ε at confidence 1 − δ.
    lines : int
        Lines scanned for the basin's ends.
    seed : int
    """
    t0 = time.perf_counter()
    check_inputs = basin.input_policy == "check"
    xa, box = basin.center, basin.box
    rng = np.random.default_rng(seed)
    Y = (basin.states - xa) / box
    inside = basin.inside
    if inside.sum() < 20:
        return StatisticalResult(
            False,
            f"only {int(inside.sum())} of {basin.n} sampled states are in the basin; too few to fit a set",
            [],
            [],
            0.0,
            0,
            0,
            0,
            None,
            delta,
            0,
            time.perf_counter() - t0,
        )
    C = np.cov(Y[inside].T)
    _, vecs = np.linalg.eigh(C)
    n = vecs[:, 0]
    k = int(np.argmax(np.abs(n)))
    rest = [i for i in range(4) if i != k]
    tb = Y[inside] @ n
    t_lo, t_hi = float(tb.min()), float(tb.max())
    pad = 0.5 * (t_hi - t_lo)

    def to_y(t, R):
        out = np.empty((len(t), 4))
        out[:, rest] = R
        out[:, k] = (t - R @ n[rest]) / n[k]
        return out

    # --- the lines: r uniform in the box (under check, half of them about the basin's states)
    M = int(lines)
    # arcsine-distributed (denser near the box's faces, where a polynomial fit is weakest)
    R = -np.cos(np.pi * rng.random((M, 3)))
    if check_inputs:
        near = Y[inside][:, rest][rng.integers(int(inside.sum()), size=M // 2)]
        R[: M // 2] = np.clip(near + 0.05 * rng.normal(size=near.shape), -1, 1)
    ts = np.linspace(t_lo - pad, t_hi + pad, SCAN)
    flights = 0

    def member(t, R):
        nonlocal flights
        y = to_y(t, R)
        ok = np.all(np.abs(y) <= 1.0, axis=1)
        X = xa + np.clip(y, -1, 1) * box
        res = np.zeros(len(t), bool)
        if ok.any():
            res[ok] = _in_basin(aircraft, controller, X[ok], check_inputs)
            flights += int(ok.sum())
        return res

    G = member(np.tile(ts, M), np.repeat(R, SCAN, axis=0)).reshape(M, SCAN)
    has = G.any(axis=1)
    first = np.argmax(G, axis=1)
    last = SCAN - 1 - np.argmax(G[:, ::-1], axis=1)
    idx = np.nonzero(has)[0]
    if idx.size < 30:
        return StatisticalResult(
            False,
            f"only {idx.size} of {M} lines meet the basin; too few to fit a set",
            [],
            [],
            0.0,
            0,
            0,
            0,
            None,
            delta,
            flights,
            time.perf_counter() - t0,
        )

    def bisect(out_t, in_t):
        lo, hi = out_t.copy(), in_t.copy()
        for _ in range(BISECT):
            mid = 0.5 * (lo + hi)
            inn = member(mid, R[idx])
            lo, hi = np.where(inn, lo, mid), np.where(inn, mid, hi)
        return hi  # the end that was in the basin

    f, la = first[idx], last[idx]
    lo_t = bisect(ts[np.maximum(f - 1, 0)], ts[f])
    hi_t = bisect(ts[np.minimum(la + 1, SCAN - 1)], ts[la])
    # --- fit m (non-empty lines) and s (all lines) on three quarters of the lines
    val = rng.random(M) < 0.25
    Em, Es = _poly.exponents(3, DEGREE_M), _poly.exponents(3, DEGREE_S)
    mid_t, half_t = 0.5 * (lo_t + hi_t), 0.5 * (hi_t - lo_t)
    tr = ~val[idx]
    cm = np.linalg.lstsq(_mono(R[idx][tr], Em), mid_t[tr], rcond=None)[0]
    w_neg = float(np.median(half_t)) ** 2
    target = np.full(M, -w_neg)
    target[idx] = half_t**2
    cs = np.linalg.lstsq(_mono(R[~val], Es), target[~val], rcond=None)[0]
    m_all, s_all = _mono(R, Em) @ cm, _mono(R, Es) @ cs
    # (a, λ): every held-out line's set interval inside its basin interval (an empty line's set
    # empty) for the smallest λ at each a; the a whose set covers most of the training lines'
    # basin intervals
    pos = np.full(M, -1)
    pos[idx] = np.arange(idx.size)
    d2 = np.full(M, -np.inf)  # -inf: the line's set must be empty
    for i in range(M):
        j = pos[i]
        if j >= 0 and lo_t[j] < m_all[i] < hi_t[j]:
            d2[i] = min(m_all[i] - lo_t[j], hi_t[j] - m_all[i]) ** 2
    tr_lines = ~val & (pos >= 0)
    jj = pos[tr_lines]
    best = None
    for a in SHRINK:
        need = np.where(np.isfinite(d2), a * s_all - d2, a * s_all)[val]
        lam_a = max(0.0, float(need.max()) if need.size else 0.0)
        w = np.sqrt(np.clip(a * s_all[tr_lines] - lam_a, 0.0, None))
        inter = np.clip(
            np.minimum(m_all[tr_lines] + w, hi_t[jj]) - np.maximum(m_all[tr_lines] - w, lo_t[jj]), 0, None
        )
        cover = float(inter.sum() / max((hi_t[jj] - lo_t[jj]).sum(), 1e-300))
        if best is None or cover > best[0]:
            best = (cover, a, lam_a)
    _, a_best, lam = best
    cs = cs * a_best
    # --- V as a polynomial in e: t = n·(e/box), r = e[rest]/box[rest]
    A_t = (n / box)[None]
    A_r = np.zeros((3, 4))
    for j, i in enumerate(rest):
        A_r[j, i] = 1.0 / box[i]
    m_e = _poly.compose(Em, cm, A_r, np.zeros(3))
    s_e = _poly.compose(Es, cs, A_r, np.zeros(3))
    t_e = _poly.compose([(1,)], [1.0], A_t, np.zeros(1))
    diff = _poly.add(t_e, _poly.scale(m_e, -1.0))
    V = _poly.add(_poly.mul(diff, diff), _poly.scale(s_e, -1.0))
    exps, coefs = _poly.to_arrays(V)
    # --- the domain: the box, cut to the set's reach (the fitted basin's states inside the set and
    # the lines' ends, half as far again): a polynomial may have far pieces the fit never saw,
    # and the test can only vouch for where it draws
    E_in = basin.states - xa
    near = E_in[inside & (_poly.evaluate(exps, coefs, E_in) <= -lam)]
    ends = np.concatenate([to_y(lo_t, R[idx]), to_y(hi_t, R[idx])]) * box
    reach = np.abs(np.concatenate([near, ends])).max(axis=0) if near.size + ends.size else box
    dbox = np.minimum(box, 1.5 * reach + 1e-9)
    slab = {"normal": (n / box).tolist(), "range": [float(t_lo - pad), float(t_hi + pad)]}
    # --- the scenario test
    N = scenario_samples(epsilon, delta)
    attempts = failures = 0
    test_X = test_ok = None
    level = -lam
    for attempts in range(1, ATTEMPTS + 1):
        X = _draw_inside(exps, coefs, level, xa, dbox, N, rng, aircraft, controller, check_inputs, slab)
        if X.shape[0] < N:
            return StatisticalResult(
                False,
                "the fitted set is empty",
                exps,
                coefs,
                level,
                0,
                0,
                attempts,
                None,
                delta,
                flights,
                time.perf_counter() - t0,
                dbox,
                slab,
            )
        ok = _in_basin(aircraft, controller, X, check_inputs)
        flights += N
        failures = int((~ok).sum())
        test_X, test_ok = X, ok
        if failures == 0:
            break
        v_bad = _poly.evaluate(exps, coefs, X[~ok] - xa)
        level = float(min(level, v_bad.min() - 0.05 * abs(v_bad.min()) - 1e-12))
    eps = math.log(ATTEMPTS / delta) / N if failures == 0 else None
    return StatisticalResult(
        True,
        "",
        exps,
        coefs,
        level,
        N,
        failures,
        attempts,
        eps,
        delta,
        flights,
        time.perf_counter() - t0,
        dbox,
        slab,
        test_X,
        test_ok,
    )


def in_slab(slab, E) -> np.ndarray:
    """Whether each row of ``E`` (deviations from x_a) lies in the slab ``lo ≤ n·e ≤ hi``."""
    t = np.asarray(E, float) @ np.asarray(slab["normal"], float)
    lo, hi = slab["range"]
    return (t >= lo) & (t <= hi)


def _draw_inside(exps, coefs, level, xa, box, N, rng, aircraft, controller, check_inputs, slab=None):
    """N states uniform in ``{V ≤ level}`` within the box (and the slab, and the input limits
    under ``check``), by rejection: from the slab's part of the box when a slab is given (the
    thin coordinate uniform in its range, the three others uniform in the box: a linear map of
    a box, so uniform in e), else from the box."""
    out, kept, drawn = [], 0, 0
    if slab is not None:
        nrm = np.asarray(slab["normal"], float)
        k = int(np.argmax(np.abs(nrm * box)))
        rest = [i for i in range(4) if i != k]
        t_lo, t_hi = slab["range"]
    while kept < N and drawn < 2000 * N:
        m = 200_000
        if slab is None:
            E = (2.0 * rng.random((m, 4)) - 1.0) * box
        else:
            E = np.empty((m, 4))
            E[:, rest] = (2.0 * rng.random((m, 3)) - 1.0) * box[rest]
            t = t_lo + (t_hi - t_lo) * rng.random(m)
            E[:, k] = (t - E[:, rest] @ nrm[rest]) / nrm[k]
            E = E[np.abs(E[:, k]) <= box[k]]
        drawn += m
        if check_inputs:
            E = E[_limits_ok(aircraft, controller, xa + E)]
        E = E[_poly.evaluate(exps, coefs, E) <= level]
        out.append(xa + E)
        kept += E.shape[0]
    X = np.concatenate(out) if out else np.empty((0, 4))
    return X[:N]
