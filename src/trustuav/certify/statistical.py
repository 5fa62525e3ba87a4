"""A statistical certificate: a set fitted to the simulated basin, then tested by the scenario
bound.

**The shape.** The basins here are thin slabs: thin along one direction (for the paper's MAV, a
combination close to the elevator command, whose gain on V is about 1 rad per m/s), wide and
curved in the three others, and cut by the box. The fit uses that: ``n``, the direction of least
spread of the basin's states (box-normalised), gives the thin coordinate ``t = n·(e/box)``;
the three box-normalised coordinates ``r`` left when the one most aligned with ``n`` is dropped
span the others. Along each of M lines ``r = const`` the basin is (very nearly) one interval
``[t_lo, t_hi]``; each line is scanned by flights at 16 points (a line whose scan meets the
basin more than once keeps its longest piece) and its two ends are found by bisection, 8
flights each. Polynomials fit the centre ``m(r)`` (degree 10 at most: ``PER_COEFFICIENT``)
and ``s(r)`` (degree 12), whose target is the square of the half-width the line's basin allows
about ``m`` (``min(m − t_lo, t_hi − m)``; a negative target on lines without basin, or whose
basin ``m`` misses); ``s`` is fitted in relative error (each line weighted by the inverse of
its target's size) and refitted 8 times, each doubling the weight of the training lines where
it claims more than that, and the set is

    ``V(e) = (t − m(r))² − s(r) ≤ −λ``          (a polynomial of degree up to 20 in e)

within a box about x_a (the calibration box below, cut to the set's reach: half as far again
as the fitted basin's states inside the set and the lines' ends), the slab the lines span and,
under ``check``, where the commands are within their limits. Under ``check`` a line's end where the
commands reach a limit (computed exactly: the commands are affine along a line) bounds nothing,
since the domain's input-limit cut ends the set there; the fit is asked only to respect the
other end.

**The lines and the shift.** M lines (``lines``, 8,000), ``r`` drawn arcsine-distributed
(denser near the box's faces, where a polynomial fit is weakest; under ``check`` half of them
about the basin's states). Three quarters fit ``m`` and ``s``; on the quarter held out, the
5 % asking for the largest shift each get 6 more lines scanned about them (where the fit is
weakest), and the fit is redone on all of these. Then M/2 fresh lines, never fitted, drawn
uniformly (as the test draws its states) within the calibration box (the basin's reach, its
states' and the lines' ends half as far again; the set's domain is cut to it), set ``a`` and
``λ``: ``s`` is scaled by ``a ≤ 1`` and ``λ`` is the smallest shift at which the set's share
outside the basin, estimated on the fresh lines (the length of each line's set interval, within
the calibration box, the slab and, under ``check``, the commands' limits, outside its measured
basin, over the set intervals' total length: a Monte-Carlo estimate of the volume share, since
the lines are uniform and the map from (t, r) to e is linear), is at most ``AIM``·ε; found
among the lines' own needs, then by bisection between two of them. The ``a`` is chosen for the
most coverage of the fitted lines' basin intervals. A fresh line whose scan met no basin where
the set is not empty is scanned again, finely, across the set's interval (a basin narrower than
the scan's step is missed by it). Under ``check`` too: an earlier rule there, λ keeping every
calibration line's set interval inside its basin (the lines drawn as the fit's, not uniform),
left G4's set empty (measured 2026-12-21: G4's basin under ``check`` is 170 of 10⁵ states).
λ only aims the test; the test alone vouches for the set.

**Where the coverage went** (measured on G3, ``ignore``, 2·10⁴ basin states, 4,000 lines):
with the earlier fit (degrees 4 and 8, ``s`` fitted to the
interval's own squared half-width, one least-squares pass) the set at ``a = 1, λ = 0`` held
94 % of the basin, but the held-out lines then asked for ``λ ≈ 1.2·10⁻³`` (the square of a
half-width of 0.035 in box-normalised t, the basin's median half-width being 0.048): every line
narrower than that was emptied and the set kept 64–68 %. The lines' ends never touch the box's
faces, lines meeting the basin twice were 0 of 4,000 on G3 (32 on G4), and a λ scaled by a
fitted error size did not help (the worst held-out lines are narrow ones the fit overshoots).
Degrees 6 and 12 and the allowed half-width as target gave 83 %; the reweighting, which pulls
``s`` under the lines it overshoots, brought the held-out ``λ`` to about 1.3·10⁻⁴ and the
coverage to 88–90 % on that basin, but 79–90 % over four held-out splits: one held-out line
sets λ, hence the extra lines about the worst ones and the fresh calibration lines. Under
``check``, 702 of G1's 2,260 lines with basin had an end at an input limit. Then (10⁵ basin
states, G1 and G3 ``ignore``): the set at ``a = 1, λ = 0`` covered about 94 % of the lines'
basin length, the loss mostly in ``s`` (with ``m`` exact, 94 % still; with ``s`` ideal, 98–99 %);
degree 10 for ``m`` and the relative fit each added about 1 %, and λ from the estimated share
outside, rather than from the one calibration line asking most, 1–2 % more on G3. On G1 two
fresh lines without basin (scanned again, finely) where ``s`` bulges above 0 set λ: the fit's
weakness is in the empty parts of the slab, not at the basin's edges.

**The test.** ``N = ⌈ln(A/δ)/ε⌉`` states are drawn uniformly inside the set (by rejection
from a parallelepiped of the domain's slabs: :func:`_draw_inside`) and each is flown 60 s by
the engine. When none fails, ``P(failure) ≤ ε`` at confidence ``1 − δ``: the scenario
bound (were the probability of failure above ε, N draws would all pass with probability
``(1 − ε)^N < e^{−εN} ≤ δ/A``). A draw that fails makes the set shrink to leave it out (by its
level, or by half-spaces cut from its domain, whichever keeps more of the basin: see
:func:`_leave_out`), and a fresh test runs; at most ``A`` = 3 tests, and δ is split among
them (union bound), so the confidence holds for the whole procedure. When all ``A`` fail there
is no certificate.
"""

from __future__ import annotations

import itertools
import math
import time
from dataclasses import dataclass

import numpy as np

from . import _poly
from .basin import Basin, fly_states
from .certificate import command_slabs, domain_slabs, in_slabs

__all__ = ["StatisticalResult", "scenario_samples", "statistical_certificate"]

ATTEMPTS = 3
"""Tests at most; δ is split among them."""

LINES = 8000
"""Lines first scanned for the basin's two ends (then ``ADAPT``·¼ of them × ``NEIGHBOURS``
about the worst held-out ones, and ``CALIBRATION``·``LINES`` fresh ones: 12,600 in all, about
3.4·10⁵ flights). Measured on the 10⁵-state basins (seed 1), 8,000 instead of 4,000, with a
failed test's set left out by its level only: G1 ``ignore`` 89.9 → 91.6 %, G4 ``ignore``
58.9 → 85.6 % (the fit's share outside the basin at λ = 0 fell from 1.0·10⁻³ to 3.7·10⁻⁴ on
G1, 1.6·10⁻³ to 7·10⁻⁴ on G4); with :func:`_leave_out` too, every FCM and policy gained
(docs/certificates.md). It doubles the fit's flights."""

SCAN = 16
"""Flights along each line before the bisection."""

BISECT = 8
"""Bisection flights at each end of each line."""

DEGREE_M, DEGREE_S = 10, 12
"""Degrees of the fitted centre m(r) (at most: see ``PER_COEFFICIENT``) and squared half-width
s(r) (V is then of degree 2·max(deg m, 6))."""

PER_COEFFICIENT = 16
"""m's degree is the highest (up to ``DEGREE_M``) with at least this many lines meeting the
basin per coefficient: under ``check`` the basin is small, few lines meet it, and a degree-10 m
(286 coefficients) overfits them (measured: G3 and G4 ``check`` lost their sets). 8 with 4,000
lines; 16 with 8,000, the same degrees: at 8 with 8,000 lines G4 ``check``'s set (λ = 0 from
calibration lines that barely meet it) failed all three of its tests."""

REWEIGHT, BOOST = 8, 2.0
"""Refits of s: each doubles the weight of the training lines where s claims more than the
line's basin allows, so the fit bends under them instead of averaging across them."""

SHRINK = (1.0, 0.98, 0.96, 0.94, 0.92, 0.9, 0.85, 0.8, 0.7)
"""The factors ``a`` tried in ``(t − m)² ≤ a·s − λ``."""

ADAPT, NEIGHBOURS, ADAPT_STEP = 0.05, 6, 0.03
"""The share of the held-out lines, those asking for the largest λ, about which more lines are
scanned; how many about each; their spread (box-normalised)."""

CALIBRATION = 0.5
"""Fresh lines, as a share of ``lines``, that set (a, λ) after the last fit."""

AIM = 0.05
"""λ aims the set's share outside the basin, estimated on the calibration lines, at ``AIM``·ε:
were the estimate exact, the test would pass with probability about ``exp(−AIM·ln(A/δ))``,
0.67 at δ = 10⁻³ (a failed test shrinks the set, and a fresh one runs)."""

RELATIVE = 0.1
"""s is fitted in relative error: each line weighted by ``1/(|target| + RELATIVE·w²)``, w the
lines' median half-width, so that narrow lines (near the basin's edges) are fitted as closely,
relatively, as wide ones."""


def scenario_samples(epsilon: float, delta: float, attempts: int | None = None) -> int:
    """``N = ⌈ln(attempts/δ)/ε⌉``: the draws for P(failure) ≤ ε at confidence 1 − δ over up to
    ``attempts`` tests (default ``ATTEMPTS``, read at the call: the certificate's ε is computed
    with it too)."""
    return math.ceil(math.log((ATTEMPTS if attempts is None else attempts) / delta) / epsilon)


@dataclass(frozen=True)
class StatisticalResult:
    """The fitted polynomial (``exponents``, ``coefficients`` in e), ``level`` (= −λ), the test
    (``samples`` N, ``failures`` in the last test, ``attempts``, ``epsilon``, ``delta``), the
    fit's flights, the time and the domain's half-widths ``domain_box``; ``calibration``: the
    calibration lines, how many were scanned again, the shrink ``a``, the shift λ, the set's
    share outside the basin estimated on those lines at (a, λ), against its aim ``AIM``·ε, and
    the calibration box's half-widths (``box``, the domain lies within it); ``cuts``: the
    half-spaces (slabs ``{"normal", "range"}`` in e) that left failed tests' draws out, part of
    the domain; ``left_out``: for each failed test, how the set left its failing draws out
    (``by`` "level" with the new level, or "cut" with the cuts it added);
    ``ok`` False when the basin was too small to fit, or the set failed every one of its tests
    (``reason``)."""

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
    calibration: dict | None = None
    left_out: list | None = None
    cuts: list | None = None


@dataclass(frozen=True)
class Lines:
    """Scanned lines: ``R`` (m, 3), the basin interval ``[lo, hi]`` in t (NaN: none met),
    whether each end is at an input limit, and ``void``: no part of the line within the limits."""

    R: np.ndarray
    lo: np.ndarray
    hi: np.ndarray
    cut_lo: np.ndarray
    cut_hi: np.ndarray
    void: np.ndarray

    @property
    def has(self) -> np.ndarray:
        return np.isfinite(self.lo)

    def take(self, sel) -> Lines:
        return Lines(*(getattr(self, f)[sel] for f in _LINE_FIELDS))

    def join(self, other: Lines) -> Lines:
        return Lines(*(np.concatenate([getattr(self, f), getattr(other, f)]) for f in _LINE_FIELDS))


_LINE_FIELDS = ("R", "lo", "hi", "cut_lo", "cut_hi", "void")


def _mono(R, exps):
    return np.stack([np.prod(R ** np.asarray(e), axis=1) for e in exps], axis=1)


def _in_basin(aircraft, controller, X, check_inputs):
    conv, within, _ = fly_states(aircraft, controller, X)
    return within if check_inputs else conv


def statistical_certificate(
    aircraft,
    controller,
    basin: Basin,
    *,
    epsilon: float = 1e-3,
    delta: float = 1e-3,
    lines: int | None = None,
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
    lines : int, optional
        Lines first scanned for the basin's ends (module docstring: more follow); default
        ``LINES``, read at the call.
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
    M = int(LINES if lines is None else lines)

    def draw_r(m):
        # arcsine-distributed (denser near the box's faces, where a polynomial fit is weakest)
        Rq = -np.cos(np.pi * rng.random((m, 3)))
        if check_inputs:
            near = Y[inside][:, rest][rng.integers(int(inside.sum()), size=m // 2)]
            Rq[: m // 2] = np.clip(near + 0.05 * rng.normal(size=near.shape), -1, 1)
        return Rq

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

    if check_inputs:
        A_u, s_lo, s_hi = command_slabs(aircraft, controller, xa)
    tol_end = 4.0 * (ts[1] - ts[0]) / 2**BISECT

    def limit_interval(Rq):
        """Under check, the part [l1, l2] of each line where the commands are within their
        limits (affine in t along a line); else the whole scan."""
        m = Rq.shape[0]
        if not check_inputs:
            return np.full(m, -np.inf), np.full(m, np.inf)
        e0 = to_y(np.zeros(m), Rq) * box  # the line e0 + t·de, e = x − x_a
        de = to_y(np.ones(m), Rq) * box - e0
        s0, ds = e0 @ A_u.T, de @ A_u.T  # s0 + t·ds within [s_lo, s_hi]
        with np.errstate(divide="ignore", invalid="ignore"):
            ta, tb = (s_lo - s0) / ds, (s_hi - s0) / ds
        inf = np.inf
        l1 = np.max(np.where(ds > 0, ta, np.where(ds < 0, tb, np.where(s0 >= s_lo, -inf, inf))), axis=1)
        l2 = np.min(np.where(ds > 0, tb, np.where(ds < 0, ta, np.where(s0 <= s_hi, inf, -inf))), axis=1)
        return l1, l2

    def scan(Rq, T=None):
        """Each line's basin interval [lo, hi] (NaN where the scan met no basin), whether each
        end is where the commands reach a limit (under check: the domain cuts the set there, so
        the basin may reach further for all the set needs), and whether the line has no part
        within the limits in the scan's range (its set is empty whatever V says). ``T`` (m,
        SCAN): each line's scan points (default the slab's range)."""
        m = Rq.shape[0]
        T = np.tile(ts, (m, 1)) if T is None else T
        G = member(T.ravel(), np.repeat(Rq, SCAN, axis=0)).reshape(m, SCAN)
        first, last = _longest_run(G)
        ii = np.nonzero(G.any(axis=1))[0]
        lo, hi = np.full(m, np.nan), np.full(m, np.nan)

        def bisect(out_t, in_t):
            a, b = out_t.copy(), in_t.copy()
            for _ in range(BISECT):
                mid = 0.5 * (a + b)
                inn = member(mid, Rq[ii])
                a, b = np.where(inn, a, mid), np.where(inn, mid, b)
            return b  # the end that was in the basin

        if ii.size:
            f, la = first[ii], last[ii]
            lo[ii] = bisect(T[ii, np.maximum(f - 1, 0)], T[ii, f])
            hi[ii] = bisect(T[ii, np.minimum(la + 1, SCAN - 1)], T[ii, la])
        l1, l2 = limit_interval(Rq)
        void = (np.maximum(l1, ts[0]) >= np.minimum(l2, ts[-1])) & ~np.isfinite(lo)
        return Lines(Rq, lo, hi, np.abs(lo - l1) < tol_end, np.abs(hi - l2) < tol_end, void)

    L_a = scan(draw_r(M))
    if L_a.has.sum() < 30:
        return StatisticalResult(
            False,
            f"only {int(L_a.has.sum())} of {M} lines meet the basin; too few to fit a set",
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
    deg_m = max(
        [d for d in range(1, DEGREE_M + 1) if math.comb(d + 3, 3) * PER_COEFFICIENT <= L_a.has.sum()] or [1]
    )
    Em, Es = _poly.exponents(3, deg_m), _poly.exponents(3, DEGREE_S)
    w_neg = float(np.nanmedian(0.5 * (L_a.hi - L_a.lo))) ** 2

    def fit(L):
        """m (least squares on the lines with basin, both ends not at a limit when there are
        enough of those) and s (all lines, reweighted)."""
        has = L.has & ~L.cut_lo & ~L.cut_hi
        if has.sum() < 30:
            has = L.has
        cm = np.linalg.lstsq(_mono(L.R[has], Em), 0.5 * (L.lo[has] + L.hi[has]), rcond=None)[0]
        allow = allowed(L, cm)
        # s's target: the square of the half-width the line's basin allows about m (not the
        # interval's own half-width: m is not exactly its centre); a negative one on lines
        # without basin, or whose basin m misses
        target = np.where(allow > 0, allow, -w_neg)
        A_s = _mono(L.R, Es)
        w = 1.0 / (np.abs(target) + RELATIVE * w_neg)
        w /= w.mean()
        for _ in range(REWEIGHT + 1):
            sw = np.sqrt(w)
            cs = np.linalg.lstsq(A_s * sw[:, None], target * sw, rcond=None)[0]
            w = np.where(A_s @ cs > allow, BOOST * w, w)
        return cm, cs

    def allowed(L, cm):
        """The squared half-width each line's basin allows about m (0: its set must be empty):
        an end at a limit bounds nothing (the domain cuts the set there), the width capped at
        twice the interval's."""
        m_q = _mono(L.R, Em) @ cm
        cap = 2.0 * (L.hi - L.lo)
        d_lo = np.where(L.cut_lo, cap, m_q - L.lo)
        d_hi = np.where(L.cut_hi, cap, L.hi - m_q)
        d = np.where(L.has, np.minimum(np.minimum(d_lo, d_hi), cap), 0.0)
        return np.where(d > 0, d, 0.0) ** 2

    def needs(L, cm, cs, a):
        """The λ each line asks for at shrink a: its set interval inside its basin's (none for
        a line with no part within the limits)."""
        allow = allowed(L, cm)
        s_q = a * (_mono(L.R, Es) @ cs)
        return np.where(L.void, -np.inf, np.where(allow > 0, s_q - allow, s_q))

    # first fit on three quarters of the lines; the quarter held out probes it, and where a
    # probe asks for most, it joins the fit with lines scanned about it (the fit is weakest
    # there); then the fit on all of these, and (a, λ) from lines it never saw
    val = rng.random(M) < 0.25
    cm, cs = fit(L_a.take(~val))
    nd = needs(L_a.take(val), cm, cs, 1.0)
    worst = L_a.R[val][np.argsort(nd)[::-1][: max(1, int(ADAPT * val.sum()))]]
    R_add = np.clip(
        np.repeat(worst, NEIGHBOURS, axis=0) + ADAPT_STEP * rng.normal(size=(len(worst) * NEIGHBOURS, 3)),
        -1,
        1,
    )
    L_f = L_a.join(scan(R_add))
    cm, cs = fit(L_f)
    # calibration lines uniform in r (as the test's draws are) within the calibration box (the
    # basin's reach, half as far again: the set's domain is cut to it): their set and basin
    # lengths are then a Monte-Carlo estimate of the set's share outside the basin
    Lb = L_f.take(L_f.has)
    Yb = np.concatenate([Y[inside], to_y(Lb.lo, Lb.R), to_y(Lb.hi, Lb.R)])
    cal_half = np.minimum(1.0, 1.5 * np.abs(Yb).max(axis=0) + 1e-9)
    m_cal = int(CALIBRATION * M)
    L_c = scan(cal_half[rest] * (2.0 * rng.random((m_cal, 3)) - 1.0))
    # (a, λ): at each a the smallest λ whose set's share outside the basin, estimated on the
    # calibration lines, is at most AIM·ε; the a whose set covers most of the fit lines' basin
    # intervals
    Lh = L_f.take(L_f.has)
    m_f, s_f = _mono(Lh.R, Em) @ cm, _mono(Lh.R, Es) @ cs
    m_c, s_c = _mono(L_c.R, Em) @ cm, _mono(L_c.R, Es) @ cs
    # a calibration line whose scan met no basin where the set is not empty is scanned again,
    # finely, across the set's interval: a basin narrower than the scan's step is missed there,
    # and the line would count as the set's failure
    again = np.nonzero(~L_c.has & ~L_c.void & (s_c > 0))[0]
    if again.size:
        w0 = 1.1 * np.sqrt(s_c[again])
        T = m_c[again, None] + w0[:, None] * np.linspace(-1.0, 1.0, SCAN)[None]
        Lr = scan(L_c.R[again], T)
        L_c = Lines(*(_put(getattr(L_c, f), again, getattr(Lr, f)) for f in _LINE_FIELDS))
    cap_c = 2.0 * (L_c.hi - L_c.lo)
    b_lo = np.where(L_c.cut_lo, L_c.lo - cap_c, L_c.lo)  # an end at a limit: the domain cuts there
    b_hi = np.where(L_c.cut_hi, L_c.hi + cap_c, L_c.hi)

    # where each calibration line is in the calibration box, the slab and (under check) the
    # commands' limits: the set's domain there
    c_k = L_c.R @ n[rest]
    l1, l2 = limit_interval(L_c.R)
    d_lo = np.maximum(np.maximum(ts[0], c_k - abs(n[k]) * cal_half[k]), l1)
    d_hi = np.minimum(np.minimum(ts[-1], c_k + abs(n[k]) * cal_half[k]), l2)

    def outside_share(a, lam):
        w = np.where(L_c.void, 0.0, np.sqrt(np.clip(a * s_c - lam, 0.0, None)))
        lo, hi = np.maximum(m_c - w, d_lo), np.minimum(m_c + w, d_hi)
        length = np.clip(hi - lo, 0.0, None)
        inter = np.where(L_c.has, np.clip(np.minimum(hi, b_hi) - np.maximum(lo, b_lo), 0, None), 0.0)
        total = float(length.sum())
        return float((length - inter).sum()) / total if total > 0 else 0.0

    best, aim = None, AIM * epsilon
    for a in SHRINK:
        need = needs(L_c, cm, cs, a)
        lam_max = max(0.0, float(need.max()) if need.size else 0.0)
        lam_a = _smallest_shift(lambda lam, a=a: outside_share(a, lam) <= aim, need, lam_max)
        w = np.sqrt(np.clip(a * s_f - lam_a, 0.0, None))
        inter = np.clip(np.minimum(m_f + w, Lh.hi) - np.maximum(m_f - w, Lh.lo), 0, None)
        cover = float(inter.sum() / max((Lh.hi - Lh.lo).sum(), 1e-300))
        if best is None or cover > best[0]:
            best = (cover, a, lam_a)
    _, a_best, lam = best
    calibration = {
        "lines": int(L_c.R.shape[0]),
        "rescanned": int(again.size),
        "shrink": float(a_best),
        "shift": float(lam),
        "outside_estimate": outside_share(a_best, lam),
        "outside_aim": aim,
        "degree_m": deg_m,
        "box": (cal_half * box).tolist(),
    }
    cs = cs * a_best
    L_all = L_f.join(L_c)
    L_all = L_all.take(L_all.has)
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
    ends = np.concatenate([to_y(L_all.lo, L_all.R), to_y(L_all.hi, L_all.R)]) * box
    reach = np.abs(np.concatenate([near, ends])).max(axis=0) if near.size + ends.size else box
    dbox = np.minimum(cal_half * box, 1.5 * reach + 1e-9)
    slab = {"normal": (n / box).tolist(), "range": [float(t_lo - pad), float(t_hi + pad)]}
    # --- the scenario test
    N = scenario_samples(epsilon, delta)
    attempts = failures = 0
    test_X = test_ok = None
    level = -lam
    empty = False
    left_out: list[dict] = []
    cuts: list[dict] = []
    while attempts < ATTEMPTS:
        attempts += 1
        X = _draw_inside(exps, coefs, level, xa, dbox, N, rng, aircraft, controller, check_inputs, slab, cuts)
        if X.shape[0] < N:
            empty = True
            break
        ok = _in_basin(aircraft, controller, X, check_inputs)
        flights += N
        failures = int((~ok).sum())
        test_X, test_ok = X, ok
        if failures == 0:
            break
        level, added = _leave_out(
            exps,
            coefs,
            level,
            dbox,
            X[~ok] - xa,
            E_in[inside],
            _domain_slabs(xa, dbox, aircraft, controller, check_inputs, slab, cuts),
            cut=attempts < ATTEMPTS - 1,
        )
        cuts = cuts + added
        left_out.append(
            {"failures": failures, "by": "cut", "cuts": added}
            if added
            else {"failures": failures, "by": "level", "level": level}
        )
    # no test passed: no certificate (a set with failures among its draws vouches for nothing)
    reason = (
        f"fewer than {N:,} states were found inside the fitted set in {DRAWS * N:,} uniform draws "
        "from its domain: the set is empty, or too small a part of its domain for rejection "
        "sampling (no test could be run)"
        if empty
        else f"the fitted set failed each of its {ATTEMPTS} tests ({failures} of {N} draws in the last)"
        if failures
        else ""
    )
    return StatisticalResult(
        not reason,
        reason,
        exps,
        coefs,
        level,
        0 if empty else N,
        0 if empty else failures,
        attempts,
        None if reason else math.log(ATTEMPTS / delta) / N,
        delta,
        flights,
        time.perf_counter() - t0,
        dbox,
        slab,
        None if empty else test_X,
        None if empty else test_ok,
        calibration,
        left_out,
        cuts,
    )


LEAVE_LEVEL, LEAVE_CUT, CUT_DIRECTIONS = 0.05, 0.01, 512
"""A failed test's set leaves its failing draws out by the level (``LEAVE_LEVEL``·|V| below the
lowest failing V) or by half-spaces, one through each failing draw that the cuts before it left
in (``LEAVE_CUT`` of its distance from the plane through x_a, box-normalised, inside it),
each of the best of ``CUT_DIRECTIONS`` random directions and the eight of the axes."""


def _leave_out(exps, coefs, level, box, E_bad, E_basin, domain, cut=True) -> tuple[float, list[dict]]:
    """The set after a failed test, without its failing draws ``E_bad`` (``e = x − x_a``): a lower
    level, or cuts of its domain ``domain`` (slabs ``A, lo, hi`` in e; ``box`` its half-widths),
    whichever keeps more of the basin's states ``E_basin``. A cut is a half-space ``a·e ≤ b``
    just short of a failing draw, in the direction (of the axes' eight and ``CUT_DIRECTIONS``
    random ones, box-normalised) that keeps most basin states; one is added for each failing
    draw the cuts before it have not left out. A failure where the basin pinches off near the
    set's edge then costs a thin cap of the set rather than a layer all round it. Measured on
    G1 ``ignore`` (10⁵ basin states): the first test's one failure lay at α −0.996 and θ 0.998
    of the box's half-widths; the lower level kept 91.6 % of the basin, θ's half-width cut to
    0.494 rad (both sides: the rule before this one) 92.8 %. The new set is then tested afresh.
    ``cut`` False (the statistical test's last set): by the level only. A second failed test
    says the set's edge is wrong in more places than its failing draws show, and the level
    shrinks it all round. Measured on G4 ``check`` (10⁵ basin states, 170 inside): each test's
    failing draws lay within 5·10⁻⁷ of its level (0), the cuts kept every basin state, and with
    cuts after the second test too the third test failed again (no certificate), where the
    level after it gave 38.2 %.
    Returns the level and the cuts added (slabs ``{"normal", "range"}`` in e: none when the
    level left the draws out)."""
    box = np.asarray(box, float)
    v = _poly.evaluate(exps, coefs, E_basin)
    keep = in_slabs(E_basin, *domain) & (v <= level)
    v_bad = _poly.evaluate(exps, coefs, E_bad)
    lower = float(min(level, v_bad.min() - LEAVE_LEVEL * abs(v_bad.min()) - 1e-12))
    if not cut:
        return lower, []
    D = np.random.default_rng(0).normal(size=(CUT_DIRECTIONS, 4))
    D = np.concatenate([np.eye(4), -np.eye(4), D / np.linalg.norm(D, axis=1, keepdims=True)])
    Yb, Ybad = E_basin / box, E_bad / box  # box-normalised: the directions act there
    T_basin = Yb @ D.T
    kept, cuts = keep.copy(), []  # cuts: (direction index, b), d·y ≤ b in box-normalised y
    for y in Ybad[np.argsort(-np.abs(Ybad).max(axis=1))]:  # the outermost first
        if any(y @ D[k] > b for k, b in cuts):
            continue  # already left out
        t = D @ y
        b = t - LEAVE_CUT * np.abs(t) - 1e-12
        k = int(np.argmax(np.sum(kept[:, None] & (T_basin <= b[None, :]), axis=0)))
        cuts.append((k, float(b[k])))
        kept &= T_basin[:, k] <= b[k]
    if int(np.sum(keep & (v <= lower))) >= int(kept.sum()):
        return lower, []
    # as slabs in e: a·e ≤ b with a = d/box; the lower end is where no cut reaches (−Σ|d|)
    return level, [
        {"normal": (D[k] / box).tolist(), "range": [-float(np.abs(D[k]).sum()), b]} for k, b in cuts
    ]


def _smallest_shift(ok, need, lam_max, steps: int = 40) -> float:
    """The smallest λ ≥ 0 with ``ok(λ)``: the first of 0 and the lines' needs (where a line's
    set interval leaves its basin) that passes, then bisection between it and the need before
    it (a line's share outside its basin shrinks continuously between needs); ``lam_max`` when
    none passes."""
    cands = np.r_[0.0, np.sort(need[need > 0])]
    j = next((i for i, lam in enumerate(cands) if ok(lam)), None)
    if j is None:
        return lam_max
    if j == 0:
        return 0.0
    bad, good = float(cands[j - 1]), float(cands[j])
    for _ in range(steps):
        mid = 0.5 * (bad + good)
        bad, good = (bad, mid) if ok(mid) else (mid, good)
    return good


def _put(a, idx, v) -> np.ndarray:
    out = a.copy()
    out[idx] = v
    return out


def _longest_run(G) -> tuple[np.ndarray, np.ndarray]:
    """The first and last index of each row's longest run of True (0, 0 for a row without): a
    line whose scan meets the basin more than once keeps only its longest piece, so that no set
    interval spans a gap the scan saw."""
    M = G.shape[0]
    first, last = np.zeros(M, int), np.zeros(M, int)
    for i in np.nonzero(G.any(axis=1))[0]:
        d = np.diff(np.r_[0, G[i].astype(int), 0])
        starts, ends = np.nonzero(d == 1)[0], np.nonzero(d == -1)[0] - 1
        j = int(np.argmax(ends - starts))
        first[i], last[i] = starts[j], ends[j]
    return first, last


DRAWS = 2000
"""The rejection sampler gives up after about ``DRAWS``·N draws."""


def _domain_slabs(xa, box, aircraft, controller, check_inputs, slab, cuts=()):
    """The set's domain as slabs ``lo ≤ a·e ≤ hi`` (rows of ``A``, :func:`~.certificate.domain_slabs`):
    the box's four, the thin slab's, the cuts', and under ``check`` one for each command (the
    commands are affine in the state; an infinite end stays infinite)."""
    domain = {"box": box, "slab": slab, "cuts": list(cuts), "input_limits": check_inputs}
    if not check_inputs:
        return domain_slabs(domain, xa)
    A_u, s_lo, s_hi = command_slabs(aircraft, controller, xa)
    return domain_slabs(domain, xa, (A_u, xa, s_lo, s_hi))


def _proposal(A, lo, hi):
    """Of the domain's slabs, the four (independent) whose intersection, a parallelepiped, has
    the least volume ``Π widths / |det|``: the sampler draws uniformly in it."""
    best = None
    finite = np.isfinite(hi - lo)
    for idx in itertools.combinations(np.nonzero(finite)[0], 4):
        det = abs(np.linalg.det(A[list(idx)]))
        if det < 1e-9 * np.prod(np.linalg.norm(A[list(idx)], axis=1)):
            continue
        vol = float(np.prod(hi[list(idx)] - lo[list(idx)])) / det
        if best is None or vol < best[0]:
            best = (vol, list(idx))
    return best[1]


def _draw_inside(exps, coefs, level, xa, box, N, rng, aircraft, controller, check_inputs, slab=None, cuts=()):
    """N states uniform in ``{V ≤ level}`` within the box (and the slab, and the input limits
    under ``check``), by rejection from a parallelepiped that holds the whole domain: of the
    domain's slabs (the box's, the thin slab's, under ``check`` the commands' limits), the four
    whose intersection is smallest. Uniform in that parallelepiped (a linear map of a box),
    conditioned on the set: uniform in the set. A command's limits, when both are finite and the
    gains swing it across them within a small part of the box, make a thinner proposal than the
    box (for the paper's FCMs, 1.0–1.2 times smaller: C_T has no upper limit)."""
    A, lo, hi = _domain_slabs(xa, box, aircraft, controller, check_inputs, slab, cuts)
    sel = _proposal(A, lo, hi)
    A_inv = np.linalg.inv(A[sel])
    out, kept, drawn = [], 0, 0
    while kept < N and drawn < DRAWS * N:
        m = 200_000
        Z = lo[sel] + (hi[sel] - lo[sel]) * rng.random((m, 4))
        E = Z @ A_inv.T
        E = E[in_slabs(E, A, lo, hi)]
        drawn += m
        E = E[_poly.evaluate(exps, coefs, E) <= level]
        out.append(xa + E)
        kept += E.shape[0]
    X = np.concatenate(out) if out else np.empty((0, 4))
    return X[:N]
