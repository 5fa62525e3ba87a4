"""An SOS certificate: a quartic ``V`` found by sum-of-squares programming on a Taylor model of the
closed loop, its level then re-proved on the true model by interval branch-and-bound.

1. **Coordinates.** ``z = Lᵀ(x − x_a)`` with ``LLᵀ = P``, the quadratic method's shaped P
   (:func:`trustuav.certify.quadratic.quadratic_certificate`, given about an eighth of the budget),
   scaled so that its estimated level is 1: the quadratic set is the unit ball in z, and every
   coordinate of z is of order 1 on it, which keeps the SDPs well conditioned.
2. **Taylor model.** ``ż = Lᵀ f_G(x_a + L⁻ᵀz)`` expanded to degree 3 about z = 0; its
   coefficients are the exact derivatives of the engine's own closed loop
   (:func:`trustuav.engine._dynamics.closed_loop`) by ``jax.jacfwd``: ``∂^α ż_i(0) / α!``.
3. **SOS program** (cvxpy, Clarabel). ``V(z) = m(z)ᵀ Q m(z)`` with ``m = [z, z_i z_j]`` (14
   monomials, V of degrees 2–4), ``Q ⪰ ε E`` (E the identity on the linear monomials), so that
   ``V ≥ ε|z|²`` everywhere. On the set ``{V ≤ γ}`` the program asks, by the S-procedure,
   ``−(V̇_T + ε₂|z|²) − s₂ (γ − V) ∈ Σ`` (V̇_T = ∇V·ż on the Taylor model; ``s₂ = zᵀSz``,
   S ⪰ 0) and, for each envelope margin (and under ``check`` each input margin) ``a + bᵀz``,
   ``(a + bᵀz) − s₃ (γ − V) ∈ Σ`` (s₃ ≥ 0). The products of unknowns are handled by the
   standard alternation, starting from ``V = |z|²``:

   - **s-step** (V fixed): the largest γ for which the multipliers exist, by bisection (each
     try an SDP in S and the s₃); V is then divided by γ, so the Taylor-model level is 1;
   - **cut pass** (after each s-step, while its share of the budget lasts): a short
     branch-and-bound (:data:`CUT_CALLS` calls) of ``{V ≤ 1}`` on the *true* model; each
     counterexample it meets (a state of the set where the true V̇ ≥ 0), and copies scattered
     about it (:data:`CUT_JITTER`), becomes a cut ``V̇_true(z_k) ≤ −ε₂|z_k|²`` of every later
     V-step: linear in V's coefficients, since ż at z_k is a number. The cuts are soft (their
     mean violation is penalised, :data:`CUT_PENALTY`). Measured on G3 ``ignore`` (2·10⁴ basin states):
     over its eight passes the lowest counterexample level rose from 0.55 to 0.996, where the
     Taylor model alone is refuted at 0.50;
   - **V-step** (multipliers fixed, level 1): the V that minimises the mean of V over target
     states (the simulated basin's converging states when given, else the unit ball of z),
     subject to the cuts: the set is pulled over the basin, whose thin curved shape a quadratic
     cannot follow.

   Each step keeps the previous V when its SDP fails; the loop ends when its share of the
   budget, counted in SDP solves (:data:`SOLVES_PER_SECOND`), is spent, and the last V is kept
   (it meets every cut). The cuts only steer the search: what is certified is the re-proof.
4. **Re-proof.** The Taylor model is only a model: its level over-claims. The level is proved
   again on the full nonlinear model by :func:`trustuav.certify._bnb.prove` (kind ``"poly"``: V̇
   = ∇V·f_G over boxes by the interval interpreter, the envelope and, under ``check``, the
   input limits on the whole set, the boxes about x_a by the local Hessian bound), in one pass
   from the Taylor-model level :data:`START_LEVEL`: the boxes are settled in the order of their
   lower bound of V, a counterexample lowers the level below it, and when the budget runs out
   the level drops below the lowest box still open, so what is proven grows with the budget, up
   to a later counterexample's η; a pass that settles everything with no counterexample is
   followed by one at a higher level (:data:`RAISE`). The budget is counted in the bound
   program's calls
   (:data:`POLY_CALLS_PER_SECOND`), so the certificate is the same on any machine and load.
   The outer box is ``|z_i| ≤ √(c/ε')`` with ``V ≥ ε'|z|²``: Q is projected onto the PSD
   cone and ε' is the least eigenvalue of its Schur complement on the linear monomials (the
   minimum of ``m(z)ᵀQm(z)`` over the quadratic monomials left free), which holds for the V
   written in the certificate. The search starts from a grid of :data:`GRID`⁴ boxes over that
   box.
"""

from __future__ import annotations

import math
import time
import warnings
from dataclasses import dataclass, field

import numpy as np

from ..engine._config import jax_module

jax = jax_module()
import jax.numpy as jnp  # noqa: E402

from ..engine._dynamics import closed_loop  # noqa: E402
from . import _poly  # noqa: E402
from ._bnb import COUNTEREXAMPLES_KEPT, Data, Proof, _zdot, prove  # noqa: E402
from .certificate import command_slabs  # noqa: E402

__all__ = ["SOSResult", "sos_certificate", "taylor_model"]

SOLVES_PER_SECOND = 2.0
"""The SDPs (an s-step's try or a V-step, Clarabel) a nominal second of budget buys (measured
2026-12-21 on this project's 2-core machine at load ≈ 1: 264 in 133 s on G3)."""

POLY_CALLS_PER_SECOND = 7.0
"""The re-proof's bound calls (quartic V, 2,048 boxes each, two compiled programs per call) a
nominal second buys (measured 2026-12-21 on this machine at load ≈ 2: 230 in 32 s on G3, 214 in
23 s on G1; before V̇'s derivatives were bounded by the product rule in a program of their own,
a call cost 6 times as much)."""

N = 4
DEG_F = 3
"""Degree of the Taylor model of ż."""
V_BASIS = [e for e in _poly.exponents(N, 2) if 1 <= sum(e) <= 2]
"""The Gram basis of V: V = m(z)ᵀ Q m(z) has every monomial of degree 2 to 4."""
V_EXPONENTS = tuple(tuple(e) for e in _poly.exponents(N, 4) if 2 <= sum(e) <= 4)
"""V's monomials in z (fixed, so that the branch-and-bound is compiled once)."""
ALL6 = _poly.exponents(N, 6)
IDX = {e: k for k, e in enumerate(ALL6)}
EPS_V = 0.1
"""``Q ⪰ EPS_V · E`` at level 1: V ≥ EPS_V |z|² (z in the units where the quadratic set is the
unit ball), so the set lies in the ball of radius √(1/EPS_V) and the proof's outer box is small."""
TARGET_RADIUS = 0.8
"""Targets farther than this share of the set's largest radius 1/√EPS_V (in z) are left out."""
START_LEVEL = 1.0
"""The level of V the re-proof starts from: the Taylor model's (1). Until 2026-12-21 it was 0.35,
then halved after a pass that ran out of calls and raised by bisection after one that did not;
each new pass started from nothing, and on G3 `ignore` the four passes proved 0.59 where one
pass from 1.0 with the same 336 calls proves 0.967 (0.957 with the 1 % margin a spent budget
then took, :data:`trustuav.certify._bnb.FRONTIER_MARGIN`)."""
RAISE, MIN_RAISE_CALLS = 1.25, 20
"""A pass that settles its whole set with no counterexample is followed by one at ``RAISE`` times
its level, while at least ``MIN_RAISE_CALLS`` calls are left."""
SOS_SHARE, CUT_SHARE, PROOF_SHARE = 0.22, 0.2, 0.4
"""The budget's shares of the SOS loop (SDP solves), the cut passes and the re-proof (bound
calls); the quadratic start has 0.12 (0.1 to shape P, 0.02 to prove its level)."""
GRID = 6
"""The branch-and-bound starts from a GRID⁴ grid of boxes over its outer box."""
CUT_CALLS = 20
"""Bound calls of each cut pass: after every s-step a short branch-and-bound on the true model at
the Taylor-model level 1 looks for counterexamples (states of the set where the true V̇ ≥ 0)."""
CUT_JITTER = (8, 0.03)
"""Each counterexample is cut with this many copies scattered about it (normal, this σ in z)."""
CUT_ROWS = COUNTEREXAMPLES_KEPT * (1 + CUT_JITTER[0])
"""The most cut states of one pass (each counterexample the branch-and-bound keeps, and its
copies)."""
CUT_PENALTY = 10.0
"""The V-step's weight on the mean violation of the cuts (they are soft: a cut the Taylor model
cannot meet does not make the SDP infeasible)."""
EPS_VDOT = 1e-4
"""The margin ``−V̇_T ≥ EPS_VDOT |z|²`` asked on the Taylor model."""


def _basis(lo: int, hi: int) -> list[tuple[int, ...]]:
    return [e for e in _poly.exponents(N, hi) if lo <= sum(e) <= hi]


def _add(a, b):
    return tuple(i + j for i, j in zip(a, b))


def _gram_map(basis) -> np.ndarray:
    """The (210, n²) matrix taking vec(Q) to the coefficients of ``m(z)ᵀ Q m(z)``."""
    n = len(basis)
    G = np.zeros((len(ALL6), n * n))
    for i, a in enumerate(basis):
        for j, b in enumerate(basis):
            G[IDX[_add(a, b)], i * n + j] += 1.0
    return G


def _mul_map(s: dict) -> np.ndarray:
    """The (210, 210) matrix of multiplication by the fixed polynomial ``s`` (degrees ≤ 6)."""
    M = np.zeros((len(ALL6), len(ALL6)))
    for k, a in enumerate(ALL6):
        for b, c in s.items():
            e = _add(a, b)
            if e in IDX:
                M[IDX[e], k] += c
    return M


def _vec(p: dict) -> np.ndarray:
    v = np.zeros(len(ALL6))
    for e, c in p.items():
        v[IDX[e]] += c
    return v


def _dict(v) -> dict:
    return {e: float(c) for e, c in zip(ALL6, v) if c != 0.0}


def taylor_model(aircraft, controller, xa, T, Tinv, degree: int = DEG_F) -> list[dict]:
    """The Taylor polynomial to ``degree`` of ``ż = Tinv f_G(x_a + T z)`` about z = 0, one
    ``{exponents: coefficient}`` per component: ``∂^α ż_i(0) / α!`` from ``jax.jacfwd`` of the
    engine's closed loop."""
    p, g = aircraft.params, controller.gains
    xa_j, T_j, Ti_j = jnp.asarray(xa), jnp.asarray(T), jnp.asarray(Tinv)

    def zdot(z):
        return Ti_j @ closed_loop(p, g, xa_j + T_j @ z)

    out = [dict() for _ in range(N)]
    d = zdot
    z0 = jnp.zeros(N)
    for k in range(degree + 1):
        D = np.asarray(d(z0))  # (N, N, ..., N): k derivative indices
        for e in _poly.exponents(N, degree):
            if sum(e) != k:
                continue
            idx = tuple(i for i in range(N) for _ in range(e[i]))
            fact = math.prod(math.factorial(a) for a in e)
            for i in range(N):
                c = float(D[(i, *idx)]) / fact
                if c != 0.0:
                    out[i][e] = c
        d = jax.jacfwd(d)
    return out


def _deriv_map(f: list[dict]) -> np.ndarray:
    """The (210, 210) matrix taking V's coefficients to those of ``∇V · f``."""
    M = np.zeros((len(ALL6), len(ALL6)))
    for k, a in enumerate(ALL6):
        if not 2 <= sum(a) <= 4:
            continue
        for i in range(N):
            if a[i] == 0:
                continue
            da = tuple(a[j] - (j == i) for j in range(N))
            for b, c in f[i].items():
                e = _add(da, b)
                if e in IDX:
                    M[IDX[e], k] += a[i] * c
    return M


def _monomial_values(E, exps) -> np.ndarray:
    """(len(E), len(exps)): each monomial at each row of E."""
    return np.stack([np.prod(E ** np.asarray(e), axis=1) for e in exps], axis=1)


@dataclass(frozen=True)
class SOSResult:
    """The certificate's V as a polynomial in ``e = x − x_a`` (``exponents``, ``coefficients``)
    and in z (``z_coefficients`` over :data:`V_EXPONENTS`, with ``x = x_a + T z``), its proven
    ``level``, the Taylor-model level (``taylor_level``: 1 by construction, V being scaled to
    it) and the proofs; the SOS loop's record (``iterations``, ``levels``: γ of each s-step;
    ``cut_calls``, the cut passes' bound calls, and ``cut_levels``, the lowest level of V at
    which each met a counterexample, inf for none) and the time of each step."""

    exponents: list
    coefficients: list
    z_coefficients: np.ndarray
    T: np.ndarray
    level: float
    taylor_level: float
    proof: Proof
    proofs: list
    P: np.ndarray
    quadratic_level: float
    iterations: int
    levels: list
    min_eig: float
    quadratic_seconds: float
    sos_seconds: float
    proof_seconds: float
    notes: list = field(default_factory=list)
    solves: int = 0
    cut_calls: int = 0
    cut_levels: list = field(default_factory=list)


def _psd_floor(Qv):
    """``(Q, ε')``: Q projected onto the PSD cone and ε' with ``V = m(z)ᵀQm(z) ≥ ε'|z|²``, the
    smallest eigenvalue of the Schur complement ``A − B C⁻¹ Bᵀ`` (Q = [[A, B], [Bᵀ, C]], A on
    the linear monomials): the minimum over the quadratic monomials w of m(z)ᵀQm(z) with
    m = [z, w] and w free."""
    w, U = np.linalg.eigh(0.5 * (Qv + Qv.T))
    w = np.maximum(w, 1e-9 * max(w.max(), 1e-300))
    Qv = (U * w) @ U.T
    A, Bq, C = Qv[:N, :N], Qv[:N, N:], Qv[N:, N:]
    min_eig = 0.99 * float(np.linalg.eigvalsh(A - Bq @ np.linalg.solve(C, Bq.T)).min())
    if not min_eig > 0:
        min_eig = float(np.linalg.eigvalsh(Qv).min())
    return Qv, min_eig


def _solve(prob, cp):
    """Solve with Clarabel; whether a solution came back ("optimal_inaccurate" counts: every
    level it leads to is proven again on the true model, so cvxpy's warning about it is
    silenced here)."""
    try:
        with warnings.catch_warnings():
            warnings.filterwarnings("ignore", message="Solution may be inaccurate")
            prob.solve(solver=cp.CLARABEL)
    except (cp.error.SolverError, ValueError, ArithmeticError):
        return False
    return prob.status in ("optimal", "optimal_inaccurate")


def _margins(aircraft, controller, xa, T, check_inputs):
    """The affine margins ``a + bᵀz`` (envelope; inputs under check) that must stay positive."""
    p = aircraft.params
    rows = []
    Vr, ar = np.asarray(p.V_range, float), np.asarray(p.alpha_range, float)
    rows += [(xa[0] - Vr[0], T[0]), (Vr[1] - xa[0], -T[0]), (xa[1] - ar[0], T[1]), (ar[1] - xa[1], -T[1])]
    if check_inputs:  # lo ≤ A e ≤ hi with e = T z
        A, lo, hi = command_slabs(aircraft, controller, xa)
        AT = A @ T
        for j in range(A.shape[0]):
            rows += [(-lo[j], AT[j]), (hi[j], -AT[j])]
    # a limit at ±inf (e.g. no upper limit on the thrust) asks nothing
    return [(float(a), np.asarray(b, float)) for a, b in rows if np.isfinite(a)]


def sos_certificate(
    aircraft,
    controller,
    xa,
    *,
    check_inputs: bool,
    seed: int = 0,
    budget: float = 120.0,
    targets=None,
    n_targets: int = 2000,
) -> SOSResult:
    """Find a quartic V by SOS programming on a Taylor model and re-prove its level on the true
    model (module docstring).

    Parameters
    ----------
    aircraft, controller
    xa : ndarray (4,)
        The auxiliary equilibrium.
    check_inputs : bool
        The commands must be within their limits on the set too (asked in the SOS program and
        proven by the branch-and-bound).
    seed : int
    budget : float
        Seconds in all: about 12 % for the quadratic P, 22 % for the SOS loop, 20 % for its cut
        passes, 40 % for the re-proof (the compilation, once per machine, not counted).
    targets : ndarray (M, 4), optional
        States (x, not e) the set should cover, e.g. the simulated basin's converging states;
        the V-step minimises the mean of V over (at most ``n_targets`` of) them.
    n_targets : int
    """
    import cvxpy as cp

    from .quadratic import quadratic_certificate

    xa = np.asarray(xa, float)
    rng = np.random.default_rng(seed + 11)
    notes: list = []
    t0 = time.perf_counter()
    q = quadratic_certificate(
        aircraft,
        controller,
        xa,
        check_inputs=check_inputs,
        seed=seed,
        shape_budget=0.1 * budget,
        proof_budget=0.02 * budget,
    )
    t_q = time.perf_counter() - t0
    P = np.asarray(q.P, float)  # the estimated level of P is 1
    L = np.linalg.cholesky(P)
    Tinv = L.T.copy()  # z = Lᵀ e
    T = np.linalg.inv(Tinv)

    t1 = time.perf_counter()
    f = taylor_model(aircraft, controller, xa, T, Tinv)
    Dm = _deriv_map(f)
    nV = len(V_BASIS)
    GV = _gram_map(V_BASIS)
    B3 = _basis(1, 3)
    G3 = _gram_map(B3)
    B2 = _basis(0, 2)
    G2 = _gram_map(B2)
    B1 = _basis(1, 1)
    G1 = _gram_map(B1)
    zz = _vec({tuple(2 * int(i == j) for i in range(N)): 1.0 for j in range(N)})  # |z|²
    one = _vec({(0,) * N: 1.0})
    E = np.zeros((nV, nV))
    E[:N, :N] = np.eye(N)
    margins = _margins(aircraft, controller, xa, T, check_inputs)
    m_vecs = [_vec(_poly.affine(b, a)) for a, b in margins]
    # the targets, in z
    if targets is not None and len(targets):
        Zt = (np.asarray(targets, float) - xa) @ Tinv.T
        # only those the set can reach (V ≥ EPS_V |z|² puts it inside |z| ≤ 1/√EPS_V): the far
        # ones, where the Taylor model says little, would only pull V out of shape
        rz = np.linalg.norm(Zt, axis=1)
        near = rz <= TARGET_RADIUS / math.sqrt(EPS_V)
        Zt = Zt[near] if near.sum() >= 50 else Zt[np.argsort(rz)[:500]]
        if Zt.shape[0] > n_targets:
            Zt = Zt[rng.choice(Zt.shape[0], n_targets, replace=False)]
    else:
        g_ = rng.normal(size=(n_targets, N))
        Zt = g_ * (rng.random((n_targets, 1)) ** 0.25) / np.linalg.norm(g_, axis=1, keepdims=True)
    # mean of V over the targets, as a linear functional of V's coefficients
    wt = np.zeros(len(ALL6))
    mv = _monomial_values(Zt, ALL6).mean(axis=0)
    for k, e in enumerate(ALL6):
        if 2 <= sum(e) <= 4:
            wt[k] = mv[k]
    rows_all = np.arange(len(ALL6))

    def nz_rows(*mats):
        keep = np.zeros(len(ALL6), bool)
        for M in mats:
            keep |= np.abs(M).sum(axis=1) > 0 if M.ndim == 2 else M != 0
        return rows_all[keep]

    # ---- s-step: V fixed (cV numeric), γ a parameter
    def s_step_problem(cV):
        gam = cp.Parameter(nonneg=True)
        S = cp.Variable((N, N), symmetric=True)
        Q3 = cp.Variable((len(B3), len(B3)), symmetric=True)
        MV = _mul_map(_dict(cV))  # multiplication by V
        cs2 = G1 @ cp.vec(S, order="F")
        vdot = Dm @ cV
        # −(V̇ + ε|z|²) − s₂(γ − V) = Gram
        lhs = -(vdot + EPS_VDOT * zz) - (gam * cs2 - MV @ cs2)
        r = nz_rows(G3, Dm, MV @ G1, zz)
        cons = [S >> 0, Q3 >> 0, G3[r] @ cp.vec(Q3, order="F") == lhs[r]]
        s3 = cp.Variable(len(m_vecs), nonneg=True)
        for k, m in enumerate(m_vecs):
            Qk = cp.Variable((len(B2), len(B2)), symmetric=True)
            lhs_k = m - gam * s3[k] * one + s3[k] * cV
            rk = nz_rows(G2, m, cV, one)
            cons += [Qk >> 0, G2[rk] @ cp.vec(Qk, order="F") == lhs_k[rk]]
        return cp.Problem(cp.Minimize(0), cons), gam, S, s3

    solves = 0  # the SDPs solved: the SOS loop's budget of work
    max_solves = max(4, round(SOS_SHARE * budget * SOLVES_PER_SECOND))

    def spent() -> bool:
        return solves >= max_solves

    def s_step(cV):
        prob, gam, S, s3 = s_step_problem(cV)

        def feasible(g_):
            nonlocal solves
            gam.value = g_
            solves += 1
            ok = _solve(prob, cp)
            return (ok, (np.array(S.value), np.array(s3.value))) if ok else (False, None)

        lo, sol_lo, hi = 0.0, None, None
        g_ = 1.0
        for _ in range(12):  # bracket
            ok, sol = feasible(g_)
            if ok:
                lo, sol_lo = g_, sol
                g_ *= 2.0
            else:
                hi = g_
                if sol_lo is not None:
                    break
                g_ *= 0.25
            if spent():
                break
        if sol_lo is None:
            return 0.0, None
        for _ in range(7):
            if hi is None or spent() or hi / lo < 1.1:
                break
            mid = math.sqrt(lo * hi)
            ok, sol = feasible(mid)
            if ok:
                lo, sol_lo = mid, sol
            else:
                hi = mid
        return lo, sol_lo

    # ---- cuts: the true model's counterexamples, where the Taylor model misleads the program
    zdot_true = jax.jit(jax.vmap(_zdot, in_axes=(0, None)))  # one shape: CUT_ROWS states
    vcols = [k for k, e in enumerate(ALL6) if 2 <= sum(e) <= 4]
    cut_W: list = []  # rows: V̇ on the true model at a cut state, linear in V's coefficients
    cut_zz: list = []
    cut_calls = 0  # the cut passes' bound calls
    max_cut_calls = max(CUT_CALLS, round(CUT_SHARE * budget * POLY_CALLS_PER_SECOND))
    cut_levels: list = []  # the lowest counterexample level each cut pass met (inf: none)

    def cut_pass(Qv_):
        """A short branch-and-bound of V (level 1) on the true model; its counterexamples (and
        copies scattered about them) become cuts ``V̇_true(z_k) ≤ −ε|z_k|²`` of the next V-step."""
        nonlocal cut_calls
        Qp, floor = _psd_floor(Qv_)
        cV_ = GV @ Qp.reshape(-1, order="F")
        d_ = Data(
            aircraft.params, controller.gains, xa, T, Tinv, np.array([cV_[IDX[e]] for e in V_EXPONENTS])
        )
        pr = run_pass(d_, 1.0, floor, CUT_CALLS)
        cut_calls += pr.calls
        cut_levels.append(float(pr.counterexample_level))
        Zc = pr.counterexample_states
        if Zc.shape[0] == 0:
            return 0
        n_copies, sigma = CUT_JITTER
        J = np.concatenate([Zc] + [Zc + sigma * rng.normal(size=Zc.shape) for _ in range(n_copies)])
        pad = np.zeros((CUT_ROWS - J.shape[0], N))  # the states in a batch of fixed shape
        Zd = np.asarray(zdot_true(np.concatenate([J, pad]), d_))[: J.shape[0]]
        Wj = np.zeros((J.shape[0], len(ALL6)))
        for k in vcols:
            e = ALL6[k]
            for i in range(N):
                if e[i]:
                    de = tuple(e[j] - (j == i) for j in range(N))
                    Wj[:, k] += e[i] * np.prod(J ** np.asarray(de), axis=1) * Zd[:, i]
        cut_W.append(Wj)
        cut_zz.append(np.sum(J**2, axis=1))
        return J.shape[0]

    # ---- V-step: multipliers fixed, level 1
    def v_step(S, s3):
        nonlocal solves
        solves += 1
        Qv = cp.Variable((nV, nV), symmetric=True)
        cV = GV @ cp.vec(Qv, order="F")
        s2 = _dict(G1 @ S.reshape(-1, order="F"))
        M2 = _mul_map(s2)
        cs2 = _vec(s2)
        Q3 = cp.Variable((len(B3), len(B3)), symmetric=True)
        lhs = -(Dm @ cV + EPS_VDOT * zz) - (cs2 - M2 @ cV)
        r = nz_rows(G3, Dm @ GV, M2 @ GV, zz, cs2)
        cons = [Qv - EPS_V * E >> 0, Q3 >> 0, G3[r] @ cp.vec(Q3, order="F") == lhs[r]]
        for k, m in enumerate(m_vecs):
            Qk = cp.Variable((len(B2), len(B2)), symmetric=True)
            lhs_k = m - s3[k] * one + s3[k] * cV
            rk = nz_rows(G2, m, GV, one)
            cons += [Qk >> 0, G2[rk] @ cp.vec(Qk, order="F") == lhs_k[rk]]
        obj = wt @ cV
        if cut_W:
            Wc, zc = np.concatenate(cut_W), np.concatenate(cut_zz)
            slack = cp.Variable(Wc.shape[0], nonneg=True)
            cons += [Wc @ cV <= -EPS_VDOT * zc + slack]
            obj = obj + CUT_PENALTY * cp.sum(slack) / Wc.shape[0]
        prob = cp.Problem(cp.Minimize(obj), cons)
        if not _solve(prob, cp):
            return None
        return np.array(Qv.value)

    def run_pass(d_, c0, floor, calls):
        """The branch-and-bound of ``{V ≤ c0}`` (V ≥ floor·|z|²) from a GRID⁴ grid of boxes."""
        R = np.full(N, math.sqrt(c0 / floor))
        edges = np.linspace(-1.0, 1.0, GRID + 1)
        cells = np.stack(np.meshgrid(*[np.arange(GRID)] * N, indexing="ij"), -1).reshape(-1, N)
        return prove(
            d_,
            c0,
            kind="poly",
            exponents=V_EXPONENTS,
            outer=R,
            check_inputs=check_inputs,
            max_calls=calls,
            start=(edges[cells] * R, edges[cells + 1] * R),
            v_floor=floor,
        )

    Qv = E.copy()  # V = |z|²: the quadratic method's P
    cV = GV @ Qv.reshape(-1, order="F")
    levels: list = []
    last = None  # the V of the last s-step
    it = 0
    while not spent():
        gam, sol = s_step(cV)
        levels.append(float(gam))
        if sol is None or not gam > 0:
            notes.append(f"s-step {it}: no multipliers at any level")
            break
        Qv = Qv / gam
        cV = cV / gam
        S, s3 = sol
        s3 = s3 * gam
        last = Qv.copy()  # kept: each V-step meets the cuts of every pass before it
        it += 1
        if spent():
            break
        if cut_calls + CUT_CALLS <= max_cut_calls:
            notes.append(f"cut pass {it}: {cut_pass(Qv)} cut states")
        Qn = v_step(S, s3)
        if Qn is None:
            notes.append(f"V-step {it}: the SDP failed; the last V is kept")
            break
        Qv = Qn
        cV = GV @ Qv.reshape(-1, order="F")
    if last is None:
        raise np.linalg.LinAlgError("the SOS program found no V on the Taylor model")
    Qv = last
    # V ≥ ε'|z|² for the V written down
    Qv, min_eig = _psd_floor(Qv)
    cV = GV @ Qv.reshape(-1, order="F")
    t_sos = time.perf_counter() - t1

    # ---- the re-proof on the true model
    coef = np.array([cV[IDX[e]] for e in V_EXPONENTS])
    d = Data(aircraft.params, controller.gains, xa, T, Tinv, coef)
    t2 = time.perf_counter()
    proof_calls = max(1, round(PROOF_SHARE * budget * POLY_CALLS_PER_SECOND))
    used = 0  # the bound program's calls: the re-proof's budget of work
    proofs = []

    def run(c0, calls):
        nonlocal used
        pr = run_pass(d, c0, min_eig, calls)
        used += pr.calls
        proofs.append(pr)
        return pr

    # the branch-and-bound settles boxes in the order of their lower bound of V, and when its
    # calls run out the level drops to just below the lowest box still open: what a pass proves
    # grows with its calls and depends little on where it starts (G3 `ignore`, 336 calls, the 1 %
    # margin of before: 0.957 from 1.0 and from 1.3), while passes that start again lose what
    # they had settled. So one pass from the Taylor-model level gets every call; only when it
    # settles its whole set with no counterexample and calls to spare is a higher level tried
    best_pr, c_try = None, START_LEVEL
    while True:
        pr = run(c_try, proof_calls - used)
        if best_pr is None or pr.level > best_pr.level:
            best_pr = pr
        if pr.budget_hit or pr.counterexamples or proof_calls - used < MIN_RAISE_CALLS:
            break
        c_try *= RAISE
    t_p = time.perf_counter() - t2
    Ve = _poly.compose(list(V_EXPONENTS), coef, Tinv, np.zeros(N))  # V in e = x − x_a
    exps, coefs = _poly.to_arrays(Ve)
    return SOSResult(
        exps,
        coefs,
        coef,
        T,
        float(best_pr.level),
        1.0,
        best_pr,
        proofs,
        P,
        float(q.level),
        it,
        levels,
        min_eig,
        t_q,
        t_sos,
        t_p,
        notes,
        solves,
        cut_calls,
        cut_levels,
    )
