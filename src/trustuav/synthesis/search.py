"""The search: one synthesis problem for the kernels (:class:`Search`, its augmented-Lagrangian
runs) and the seeded multistart over it (:func:`run_search`), with the shipped library's
members as further seeds (:func:`library_seeds`)."""

from __future__ import annotations

import numpy as np

from .. import _checks as check
from .._numerics import sort_poles
from ..controllers.poles import representatives
from ..errors import TrustUAVError

__all__ = [
    "CT_MARGIN",
    "GAMMA_TOL",
    "N_EQ22",
    "Search",
    "continuation",
    "library_seeds",
    "phase_arg",
    "prepare_starts",
    "run_search",
    "search_summary",
    "trim_airspeed",
    "within_limits",
]

GAMMA_TOL = 1e-4
"""A synthesis must fly γ* to within this (rad), checked by an independent equilibrium solve."""
CT_MARGIN = 1e-4
"""The optimiser keeps every input this far inside its limits (the transients are sampled)."""
STARTS_SHAPES = (1, 8)
"""The transients' starting states are padded to one of these counts (one compiled shape each)."""
N_EQ22 = 256
"""Parent states at which eq. 22 is imposed."""
T_TRANSIENT = 12.0
"""How long each transient is flown inside the optimiser, s (the slowest pole, Re = −2, has
decayed by e^{−24} by then); the independent check flies 30 s."""
N_TS = 301


def _transient_times() -> np.ndarray:
    """The optimiser's samples of each transient: every 0.01 s for the first 2 s (where the
    fast modes dip), every 0.1 s after, to :data:`T_TRANSIENT`; :data:`N_TS` in all."""
    return np.r_[np.linspace(0.0, 2.0, 201), np.linspace(2.1, T_TRANSIENT, N_TS - 201)]


N_PRESCREEN = 256


class Search:
    """One synthesis problem: the kernels' data, the SLSQP runs and their bookkeeping."""

    def __init__(
        self, model, P, free_poles, region, gamma_t, starts, Xp, sig_p, objective, margin, eq22_margin=None
    ):
        from ..engine._api import broadcast  # noqa: F401  (JAX configured before the kernels)
        from . import _kernel as K

        self.K = K
        self.model = model
        self.ac = model.aircraft
        reps = representatives(sort_poles(P))
        self.kinds = tuple("c" if r.imag else "r" for r in reps)
        self.reps = reps
        self.n_w = sum(2 if k == "c" else 1 for k in self.kinds)
        self.free_poles = bool(free_poles)
        self.region = region
        self.gamma_t = float(gamma_t)
        self.objective = objective
        self.margin = float(margin)
        S = starts.shape[0]
        S_pad = next((s for s in STARTS_SHAPES if s >= S), None)
        if S_pad is None:
            raise TrustUAVError(f"at most {STARTS_SHAPES[-1]} starting states, got {S}")
        st = np.vstack([starts, np.repeat(starts[-1:], S_pad - S, axis=0)])
        self.n_starts = S_pad
        K_eq = N_EQ22
        if Xp is None:
            Xp = np.repeat(model.x_ref[None], K_eq, axis=0)
            sig_p = np.zeros(K_eq)
        self.has_eq22 = bool(np.any(sig_p > 0))
        self.eq22_margin = np.asarray(0.0 if eq22_margin is None else eq22_margin, float)
        self.lay = K.layout(S_pad, K_eq, N_TS)
        self.pr = K.Problem(
            np.asarray(model.A, float),
            np.asarray(model.B, float),
            np.asarray(model.x_ref, float),
            np.asarray(model.u_ref, float),
            np.asarray(model.f_ref, float),
            np.array([r.real for r in reps]),
            np.array([r.imag for r in reps]),
            st,
            _transient_times(),
            np.asarray(Xp, float),
            np.asarray(sig_p, float),
            np.asarray(1e-7),
            np.asarray(1e-9),
        )
        self.pvec, self.data, pshapes, dims = K.pack(self.ac.params, self.pr)
        self.static = {
            "kinds": self.kinds,
            "free_poles": self.free_poles,
            "pshapes": pshapes,
            "dims": dims,
            "ptype": type(self.ac.params),
            "eq22": self.has_eq22,
        }
        # where the eq. 22 terms sit in the equilibrium kernels' values (after the head)
        self.eq22_head = slice(self.lay.state.stop, self.lay.state.stop + K_eq)
        self.lo, self.hi = self.ac.u_lower, self.ac.u_upper
        self.calls = {"eq": 0, "full": 0}
        self.v_target = None  # pin V_a too (x_a is then the trim at (V_a, γ*): it cannot move)
        self.on_phase = None  # on_phase(phase, done, total): where the search is, in words

    def phase(self, phase: str, done=None, total=None) -> None:
        """Say where the search is (``on_phase``, when one is given)."""
        if self.on_phase is not None:
            self.on_phase(phase, done, total)

    # free vector -------------------------------------------------------------
    def random(self, rng, n: int) -> np.ndarray:
        cols = []
        for k in self.kinds:
            cols.append(rng.uniform(0.0, np.pi, n))
            if k == "c":
                cols.append(rng.uniform(-np.pi, np.pi, n))
        if self.free_poles:
            # half the draws at the requested poles (the fixed-pole search is a special case),
            # half anywhere in the region
            (a, b), (c, d) = self.region
            at = np.arange(n) < n // 2
            for k, p0 in zip(self.kinds, self.reps):
                cols.append(np.where(at, p0.real, rng.uniform(a, b, n)))
                if k == "c":
                    cols.append(np.where(at, p0.imag, rng.uniform(c, d, n)))
        return np.column_stack(cols)

    def initial(self) -> np.ndarray:
        """The pole part of z at the requested poles (the w part is drawn)."""
        z = []
        for r, k in zip(self.reps, self.kinds):
            z.append(r.real)
            if k == "c":
                z.append(r.imag)
        return np.asarray(z)

    def bounds(self):
        b = [(None, None)] * self.n_w
        if self.free_poles:
            (a, bb), (c, d) = self.region
            for k in self.kinds:
                b.append((a, bb))
                if k == "c":
                    b.append((c, d))
        return b

    def poles_w(self, z):
        """The poles and the design.lfc free-parameter vectors for ``z``."""
        z = np.asarray(z, float)
        w, reps, i, j = [], [], 0, self.n_w
        for r, k in zip(self.reps, self.kinds):
            if k == "c":
                phi, psi = z[i], z[i + 1]
                i += 2
                w.append(np.array([np.cos(phi), np.sin(phi) * np.exp(1j * psi)]))
                lam = complex(z[j], z[j + 1]) if self.free_poles else r
                j += 2
                reps.append(lam)
            else:
                phi = z[i]
                i += 1
                w.append(np.array([np.cos(phi), np.sin(phi)]) + 0j)
                lam = complex(z[j], 0.0) if self.free_poles else r
                j += 1
                reps.append(lam)
        poles = []
        for lam in reps:
            poles += [lam, lam.conjugate()] if lam.imag else [lam]
        # design.lfc takes w in the order of the sorted poles' representatives
        order = representatives(sort_poles(np.asarray(poles)))
        w_sorted = []
        used = [False] * len(reps)
        for o in order:
            m = next(
                i for i, lam in enumerate(reps) if not used[i] and abs(lam - o) <= 1e-12 * max(1, abs(o))
            )
            used[m] = True
            w_sorted.append(w[m])
        return sort_poles(np.asarray(poles)), w_sorted

    # kernels -------------------------------------------------------------------
    def prescreen(self, Z):
        v = np.asarray(self.K.eq_batch(self.pvec, self.data, np.asarray(Z, float), **self.static))
        return v

    def vj(self, z, flights: bool):
        fn = self.K.full_vj if flights else self.K.eq_vj
        self.calls["full" if flights else "eq"] += 1
        v, J = fn(self.pvec, self.data, np.asarray(z, float), **self.static)
        v, J = np.asarray(v), np.asarray(J)
        bad = ~np.isfinite(v)
        if bad.any():
            v = np.where(bad, -1.0, v)
            v[0] = 1e3 if bad[0] else v[0]
        J = np.where(np.isfinite(J), J, 0.0)
        return v, J

    # the constraints ----------------------------------------------------------
    def _ineq(self, v, J, flights: bool):
        L = self.lay
        rows, vals = [], []

        def add(val, jac, scale):
            vals.append(np.atleast_1d(val) * scale)
            rows.append(np.atleast_2d(jac) * scale)

        lo, hi, m = self.lo, self.hi, self.margin
        for j, idx in enumerate((L.CT, L.de)):
            sc = 100.0 if j == 0 else 10.0
            if np.isfinite(lo[j]):
                add(v[idx] - lo[j] - m, J[idx], sc)
            if np.isfinite(hi[j]):
                add(hi[j] - m - v[idx], -J[idx], sc)
        add(-0.05 - v[L.max_re], -J[L.max_re], 1.0)  # A_G(x_a) Hurwitz, with a margin
        if flights:
            if np.isfinite(lo[0]):
                add(v[L.ct] - lo[0] - m, J[L.ct], 100.0)
            if np.isfinite(lo[1]):
                add(v[L.de_min] - lo[1] - m, J[L.de_min], 10.0)
            if np.isfinite(hi[1]):
                add(hi[1] - m - v[L.de_max], -J[L.de_max], 10.0)
        if self.has_eq22:  # no flight needed: imposed from the first stage on
            idx = L.eq22 if flights else self.eq22_head
            add(v[idx] - self.eq22_margin, J[idx], 1.0)
        return np.concatenate(vals), np.vstack(rows)

    def violation(self, v, flights: bool) -> float:
        """The largest constraint violation (scaled units), the γ equality aside."""
        g, _ = self._ineq(v, np.zeros((v.size, 1)), flights)
        return float(max(0.0, -g.min()))

    def _obj(self, v, J, mode):
        L = self.lay
        if mode == "gamma":
            d = (v[L.gamma] - self.gamma_t) * 100.0
            return d * d, 2 * d * 100.0 * J[L.gamma]
        if self.objective == "radius":
            return v[L.log_kappa] - v[L.log_R], J[L.log_kappa] - J[L.log_R]
        return v[L.log_kappa], J[L.log_kappa]

    def run(self, z0, *, flights: bool, mode: str = "kappa", outer: int = 10, maxiter: int = 100, warm=None):
        """An augmented-Lagrangian (PHR) search with BFGS inner solves: ``mode="kappa"``
        minimises the objective subject to γ = γ* and every limit; ``mode="gamma"`` minimises
        (γ − γ*)² subject to the limits (the nearest γ reachable)."""
        import scipy.optimize

        L = self.lay
        cache: dict = {}

        def get(z):
            k = np.asarray(z, float).tobytes()
            if k not in cache:
                if len(cache) > 4:
                    cache.clear()
                cache[k] = self.vj(z, flights)
            return cache[k]

        z = np.asarray(z0, float)
        v, J = get(z)
        lam_eq, mu, H = (0.0, 10.0, None) if warm is None else warm
        lam_v = 0.0
        iv = L.state.start
        lam_in = np.zeros(self._ineq(v, J, flights)[0].size)
        lo_b = [b[0] for b in self.bounds()] if self.free_poles else None

        def f(z):
            if lo_b is not None:  # poles kept in their region by clipping (BFGS is unbounded)
                z = np.clip(z, [b[0] if b[0] is not None else -np.inf for b in self.bounds()],
                            [b[1] if b[1] is not None else np.inf for b in self.bounds()])  # fmt: skip
            v, J = get(z)
            val, grad = self._obj(v, J, mode)
            val, grad = float(val), np.array(grad, float)
            if mode == "kappa":
                c, dc = (v[L.gamma] - self.gamma_t) * 100.0, 100.0 * J[L.gamma]
                val += lam_eq * c + 0.5 * mu * c * c
                grad += (lam_eq + mu * c) * dc
                if self.v_target is not None:
                    c2, dc2 = (v[iv] - self.v_target) * 10.0, 10.0 * J[iv]
                    val += lam_v * c2 + 0.5 * mu * c2 * c2
                    grad += (lam_v + mu * c2) * dc2
            g, Jg = self._ineq(v, J, flights)
            s = np.maximum(0.0, lam_in - mu * g)
            val += (s @ s - lam_in @ lam_in) / (2.0 * mu)
            grad -= s @ Jg
            return val, grad

        for k in range(outer):
            with np.errstate(all="ignore"):
                r = scipy.optimize.minimize(
                    f, z, jac=True, method="BFGS", options={"maxiter": maxiter, "gtol": 1e-7, "hess_inv0": H}
                )
            z = np.asarray(r.x, float)
            H = _posdef(r.hess_inv)
            if lo_b is not None:
                z = np.clip(z, [b[0] if b[0] is not None else -np.inf for b in self.bounds()],
                            [b[1] if b[1] is not None else np.inf for b in self.bounds()])  # fmt: skip
            v, J = get(z)
            c = (v[L.gamma] - self.gamma_t) * 100.0
            g, _ = self._ineq(v, J, flights)
            c2 = 0.0 if self.v_target is None else (v[iv] - self.v_target) * 10.0
            if mode == "kappa":
                lam_eq += mu * c
                lam_v += mu * c2
            lam_in = np.maximum(0.0, lam_in - mu * g)
            viol = max(0.0, -float(g.min()))
            done_eq = mode != "kappa" or (abs(c) < 1e-5 and abs(c2) < 1e-5)
            if done_eq and viol < 1e-7 and k >= 2:
                break
            mu = min(mu * 4.0, 1e7)
        self.warm = (lam_eq, mu, H)
        return z, get(z)[0]

    def feasible(self, v, flights: bool, gamma_tol: float = 0.05 * GAMMA_TOL) -> bool:
        L = self.lay
        return (
            bool(np.all(np.isfinite(v)))
            and v[L.residual] < 1e-9
            and abs(v[L.gamma] - self.gamma_t) <= gamma_tol
            and (self.v_target is None or abs(v[L.state.start] - self.v_target) <= 1e-5)
            and self.violation(v, flights) <= 1e-6
        )


def _posdef(H):
    """``H`` symmetrised when it is a usable BFGS start (finite, positive definite), else None."""
    H = np.asarray(H, float)
    if not np.all(np.isfinite(H)):
        return None
    H = 0.5 * (H + H.T)
    try:
        np.linalg.cholesky(H)
    except np.linalg.LinAlgError:
        return None
    return H


def phase_arg(on_phase, arg: str = "on_phase"):
    """A progress callback ``on_phase(phase, done, total)`` as given (None: none), checked."""
    if on_phase is not None and not callable(on_phase):
        from .. import _checks as check

        raise check.wrong(arg, "a callable on_phase(phase, done, total) or None", on_phase)
    return on_phase


def prepare_starts(starts, x0_default) -> np.ndarray:
    if starts is None:
        return np.asarray(x0_default, float)[None]
    S = np.atleast_2d(check.vector(starts, "starts", 4, batch=True, what="[V, alpha, theta, q]"))
    if S.ndim != 2 or S.shape[1] != 4 or S.shape[0] < 1 or not np.all(np.isfinite(S)):
        raise TrustUAVError(f"starting states must be rows of 4 finite numbers, got shape {S.shape}")
    return S


def run_search(sr: Search, *, seed: int, multistart: int, refine: int, keep_all: bool = False, initial=None):
    """The multistart: a batched prescreen of random w, SLSQP on the equilibrium terms from
    the best draws, then SLSQP with the transients from the best of those. Returns the
    feasible ``[(objective, z, v)]`` sorted, and ``(γ nearest, z, v)`` for the nearest-γ search."""
    rng = np.random.default_rng(seed)
    Z = sr.random(rng, N_PRESCREEN)
    sr.phase(f"prescreening {N_PRESCREEN} draws (the first use compiles the synthesis program)")
    picks = _prescreen_picks(sr, Z, multistart)
    stage1, as_given, within = _from_initial(sr, initial, Z.shape[1])
    for k, i in enumerate(picks):
        sr.phase("local searches at the steady state", k, len(picks))
        z, v = sr.run(Z[i], flights=False)
        stage1.append((z, v, sr.warm))
    feas1 = sorted(
        [(_value(sr, v), z, w) for z, v, w in stage1 if sr.feasible(v, False)],
        key=lambda t: t[0],
    )
    # distinct optima only (the same w can be reached from several draws)
    distinct = []
    for obj, z, w in feas1:
        if all(abs(obj - o) > 1e-4 for o, _, _ in distinct):
            distinct.append((obj, z, w))
    found = _refine(sr, distinct[:refine], keep_all) + as_given
    found.sort(key=lambda t: t[0])
    nearest = None
    if not found:
        seeds = [z for _, z, _ in distinct[:refine]] or [z for z, _, _ in stage1[:refine]]
        nearest = _nearest(sr, seeds, within, found)
    stats = {
        "prescreen": int(N_PRESCREEN),
        "multistart": len(picks),
        "stage1_feasible": len(feas1),
        "refined": min(refine, len(distinct)),
        "feasible": len(found),
        "kernel_calls": dict(sr.calls),
    }
    return found, nearest, stats


def _value(sr: Search, v):
    """The objective (``"kappa"`` mode) at the kernels' values ``v``."""
    return sr._obj(v, np.zeros((v.size, 1)), "kappa")[0]


def _prescreen_picks(sr: Search, Z, multistart: int) -> list:
    """The rows of ``Z`` the local searches start from: the ``multistart`` best of the batched
    prescreen (near γ*, low κ, eq. 22 kept or nearly), alternating at the requested poles and
    anywhere in the region when the poles are free."""
    L = sr.lay
    V = sr.prescreen(Z)
    ok = np.all(np.isfinite(V), axis=1) & (V[:, L.residual] < 1e-8) & (V[:, L.max_re] < 0)
    ok &= V[:, L.CT] >= sr.lo[0]
    score = np.abs(V[:, L.gamma] - sr.gamma_t) / 0.002 + V[:, L.log_kappa]
    if sr.has_eq22:  # draws that already keep eq. 22, or nearly, first
        short = np.maximum(0.0, sr.eq22_margin - V[:, sr.eq22_head]).max(axis=1)
        score = score + short / 0.002
    score = np.where(ok, score, np.inf)
    order = np.argsort(score)
    if sr.free_poles:  # alternate: the best draws at the requested poles, then anywhere
        half = Z.shape[0] // 2
        at, free = order[order < half], order[order >= half]
        order = np.ravel(np.column_stack([at[: free.size], free[: at.size]]))
    picks = [i for i in order[:multistart] if np.isfinite(score[i])]
    if not picks:
        picks = list(range(min(multistart, Z.shape[0])))
    return picks


def _from_initial(sr: Search, initial, n: int):
    """The given starting points: each one's equilibrium-stage search, those that are results
    as given (γ* within the limits) and those within the limits at another γ. Returns
    ``(stage1, as_given, within)``."""
    L = sr.lay
    stage1, as_given, within = [], [], []
    given = [] if initial is None else list(np.atleast_2d(np.asarray(initial, float)))
    for k, z in enumerate(given):
        if z.size != n:
            raise TrustUAVError(f"initial free parameters must have {n} entries, got {z.size}")
        sr.phase("local searches from the given starting points", k, len(given))
        v0, _ = sr.vj(z, True)  # a start that already flies γ* within the limits is a result
        if sr.feasible(v0, True):
            as_given.append((float(_value(sr, v0)), z, v0))
        elif sr.violation(v0, True) <= 1e-5 and v0[L.residual] < 1e-9:
            within.append((z, v0))  # within the limits, at another γ: a candidate for the nearest
        z1, v1 = sr.run(z, flights=False)
        stage1.append((z1, v1, sr.warm))
    return stage1, as_given, within


def _refine(sr: Search, distinct, keep_all: bool) -> list:
    """The equilibrium-stage optima with the transients: ``[(objective, z, v)]`` of those
    feasible (the first feasible only, unless ``keep_all``, when it needs no further run)."""
    found = []
    for k, (_, z, warm) in enumerate(distinct):
        sr.phase("refining with the transients flown", k, len(distinct))
        z2, (v2, _) = z, sr.vj(z, True)  # often the transients are within the limits already
        if sr.feasible(v2, True):
            # the least objective of the equilibrium-only optima, and feasible: no other refines better
            found.append((float(_value(sr, v2)), z2, v2))
            if not found[:-1] and not keep_all:
                break
            continue
        z2, v2 = sr.run(z, flights=True, warm=(warm[0], 10.0, warm[2]))
        if sr.feasible(v2, True):
            found.append((float(_value(sr, v2)), z2, v2))
    return found


def _nearest(sr: Search, seeds, within, found: list):
    """The nearest γ within the limits: min (γ − γ*)² subject to every limit, from ``seeds``
    (and the given starts ``within`` the limits). Returns ``(γ, z, v)``, or None; where γ* is
    reached after all, the result is appended to ``found`` instead (and None returned)."""
    L = sr.lay
    best = None
    for z, v in within:  # a start that is within the limits already counts as reached
        d = abs(v[L.gamma] - sr.gamma_t)
        if best is None or d < best[0]:
            best = (d, z, v)
    for k, z in enumerate(seeds):
        sr.phase("searching for the nearest reachable gamma", k, len(seeds))
        z1, _ = sr.run(z, flights=False, mode="gamma")  # cheap: into the limits at x_a first
        z2, v2 = sr.run(z1, flights=True, mode="gamma")
        if sr.violation(v2, True) <= 1e-5 and v2[L.residual] < 1e-9:
            d = abs(v2[L.gamma] - sr.gamma_t)
            if best is None or d < best[0]:
                best = (d, z2, v2)
    if best is None:
        return None
    if best[0] > 0.5 * GAMMA_TOL:
        return (float(best[2][L.gamma]), best[1], best[2])
    # γ* is reachable within the limits after all: polish κ from there
    z3, v3 = sr.run(best[1], flights=True)
    if sr.feasible(v3, True):
        found.append((float(_value(sr, v3)), z3, v3))
    else:
        found.append((float(_value(sr, best[2])), best[1], best[2]))
    return None


CONTINUATION_STEPS = 4
"""Most steps of one continuation in γ*, over all its starts (each step one or two local searches)."""
CONTINUATION_MIN_STEP = 5.0 * GAMMA_TOL
"""A continuation from one start gives up when its step in γ* has been halved below this, rad."""


def within_limits(sr: Search, Z) -> list:
    """Of the free parameters ``Z`` (rows), those whose member is within every limit (at x_a
    and along the transients) at its own γ: ``[(γ, z)]``, nearest γ* first."""
    L = sr.lay
    out = []
    for z in [] if Z is None else np.atleast_2d(np.asarray(Z, float)):
        v, _ = sr.vj(z, True)
        if np.all(np.isfinite(v)) and v[L.residual] < 1e-9 and sr.violation(v, True) <= 1e-5:
            out.append((float(v[L.gamma]), z))
    out.sort(key=lambda t: abs(t[0] - sr.gamma_t))
    return out


def continuation(
    sr: Search,
    starts,
    *,
    airspeed=None,
    steps: int = CONTINUATION_STEPS,
    min_step: float = CONTINUATION_MIN_STEP,
):
    """Continuation in γ*: from each of ``starts`` ``[(γ, z)]`` in turn (members within the limits
    at their γ) step γ* toward the search's target, each success (κ-optimal at its γ, the
    transients within the limits) the seed of the next step; a failed step is halved, a
    successful one grown by half; ``steps`` local-search steps in all. With ``airspeed`` V*
    the steps pin V_a too, moved in proportion from the start's V_a to V* (the airspeed at which
    a trim sweep finds steady flight at γ* within the limits: a steep descent needs a faster
    x_a than the κ-optimal path keeps). The local searches are sequential (each starts where
    the last ended); only the prescreen is batched.

    Returns ``(found, reached, stats)``: ``found`` ``[(objective, z, v)]`` at the target (empty
    unless it was reached), ``reached`` ``(γ, z, v)``, the success nearest the target short of
    it (None if none), and ``stats`` (the starts' γ, the γ* of each successful step, the steps
    tried)."""
    L = sr.lay
    target, v_pin = sr.gamma_t, sr.v_target
    path, tried, reached, begun = [], 0, None, []
    try:
        for g_start, z_start in starts:
            if tried >= steps:
                break
            g0, z0 = float(g_start), np.asarray(z_start, float)
            if g0 == target:
                continue
            begun.append(g0)
            V0 = float(sr.vj(z0, False)[0][L.state.start])
            s0, ds = 0.0, 0.25  # a quarter of the way first: a nearest γ is at the limits' edge
            while tried < steps and ds * abs(target - g0) >= min_step and s0 < 1.0:
                sr.phase("continuation in gamma*" + ("" if airspeed is None else " and V_a"), tried, steps)
                tried += 1
                s = min(1.0, s0 + ds)
                g = target if s == 1.0 else g0 + s * (target - g0)
                sr.gamma_t = g
                if airspeed is not None:
                    sr.v_target = V0 + s * (float(airspeed) - V0)
                z1, v1 = sr.run(z0, flights=False)
                z2, v2 = z1, None
                if sr.feasible(v1, False):
                    v2, _ = sr.vj(z1, True)
                    if not sr.feasible(v2, True):
                        z2, v2 = sr.run(z1, flights=True)
                if v2 is not None and sr.feasible(v2, True):
                    path.append(g)
                    s0, z0 = s, z2
                    if reached is None or abs(target - g) < abs(target - reached[0]):
                        reached = (g, z2, v2)
                    ds = min(1.0 - s0, 1.5 * ds)
                else:
                    ds = 0.5 * ds
            if reached is not None and reached[0] == target:
                break
    finally:
        sr.gamma_t, sr.v_target = target, v_pin
    stats = {"continuation_steps": tried, "continuation_path": path, "continuation_starts": begun}
    if airspeed is not None:
        stats["continuation_airspeed"] = float(airspeed)
    if reached is not None and reached[0] == target:
        z, v = reached[1], reached[2]
        if airspeed is not None and v_pin is None:  # V_a free again: κ polished from there
            z3, v3 = sr.run(z, flights=True)
            if sr.feasible(v3, True):
                z, v = z3, v3
        return [(float(_value(sr, v)), z, v)], None, stats
    return [], reached, stats


TRIM_CT_CLEARANCE = 0.002
"""The airspeed continuation aims at (:func:`trim_airspeed`) keeps the trim's C_T this far inside
its limits, so that the transients into it have room."""


def trim_airspeed(sr: Search) -> float | None:
    """The airspeed nearest the reference point's at which steady flight at the search's γ*
    has C_T at least :data:`TRIM_CT_CLEARANCE` inside its limits and δe within its limits, by
    the trim sweep (:func:`trustuav.model.trim.trim_sweep`); None where the sweep finds none."""
    from ..model.trim import trim_sweep

    V, U, ok = trim_sweep(sr.ac, sr.gamma_t)
    with np.errstate(invalid="ignore"):
        good = ok & (U[:, 0] >= sr.lo[0] + TRIM_CT_CLEARANCE) & (U[:, 0] <= sr.hi[0] - TRIM_CT_CLEARANCE)
        good &= (U[:, 1] >= sr.lo[1]) & (U[:, 1] <= sr.hi[1])
    if not good.any():
        return None
    Vg = V[good]
    return float(Vg[np.argmin(np.abs(Vg - float(sr.model.x_ref[0])))])


def search_summary(stats: dict) -> str:
    """What the search tried, in words: the draws, the local searches, the library seeds and
    the continuation in γ*."""
    first = stats.get("first_pass", stats)
    text = f"{first['prescreen']} draws prescreened, {first['multistart']} local searches"
    if "library_seeds" in stats:
        text += f", then {stats['library_seeds']} seeds from the shipped library's members nearest gamma"
    if stats.get("continuation_path") is not None:
        path = stats["continuation_path"]
        froms = ", ".join(f"{g:.5f}" for g in stats["continuation_starts"])
        text += f", then {stats['continuation_steps']} steps of continuation in gamma* from {froms} rad" + (
            f" (steps reached {', '.join(f'{g:.4f}' for g in path)})" if path else " (no step succeeded)"
        )
    a = stats.get("airspeed_continuation")
    if a is not None and a.get("continuation_path") is not None:
        path = a["continuation_path"]
        text += (
            f", then {a['continuation_steps']} steps of continuation in gamma* and V_a toward the trim at "
            f"V = {a['continuation_airspeed']:.3f} m/s"
            + (f" (steps reached {', '.join(f'{g:.4f}' for g in path)})" if path else " (no step succeeded)")
        )
    return text


def library_seeds(gamma: float, sr: Search, count: int = 3) -> np.ndarray | None:
    """The free parameters of the shipped library's members nearest ``gamma`` (at most
    ``count``), as starting points for a search with as many free parameters; ``None`` when
    none fits."""
    from .library import load_library

    try:
        _, tables = load_library()
    except TrustUAVError:
        return None
    n = sr.random(np.random.default_rng(0), 1).shape[1]
    cands = [
        (abs(float(t["gamma"]) - gamma), np.asarray(t["free_parameters"], float))
        for t in tables.values()
        if "free_parameters" in t and len(t["free_parameters"]) == n
    ]
    cands.sort(key=lambda c: c[0])
    return np.array([z for _, z in cands[:count]]) if cands else None
