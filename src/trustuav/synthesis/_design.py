"""Host side of FCM synthesis: reference points, the multistart search, the independent check."""

from __future__ import annotations

import json
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .. import _checks as check
from .._io import tomllib
from .._numerics import sort_poles
from ..controllers.controller import Controller, controller_arg
from ..controllers.methods import lfc
from ..controllers.poles import check_poles, parse_poles, representatives
from ..errors import TrustUAVError
from ..model.aircraft import Aircraft
from ..model.linearize import LinearModel, linearize

__all__ = [
    "CHILD_POLE_REGION",
    "CT_MARGIN",
    "DEFAULT_POLES",
    "GAMMA_TOL",
    "ChildSynthesis",
    "Synthesis",
    "SynthesisError",
    "parse_pole_region",
    "reference_model",
    "reference_point",
    "synthesize",
    "synthesize_child",
    "transients",
]

DEFAULT_POLES = "-5±5.5j,-2±2.5j"
"""The poles of the paper's G1 and G2."""
GAMMA_TOL = 1e-4
"""A synthesis must fly γ* to within this (rad), checked by an independent equilibrium solve."""
CT_MARGIN = 1e-4
"""The optimiser keeps every input this far inside its limits (the transients are sampled)."""
EQ22_MARGIN = 0.02
"""Eq. 22 is imposed at the sampled parent states as σmax(E_child) ≤ σmax(E_parent) − this ×
max(0, σmax(E_parent) − σmax(E_open)), with E_open the error matrix at the same state without
feedback (u = u_ref): the margin is a fraction of what the parent's gain adds to the error. Near
the reference point the error is the aircraft's own nonlinearity, the same for every gain to
first order (for G3 at the paper's x0, σmax(E_open)/σmax(E_parent) = 0.9998), so a margin on the
whole error would ask a child for what no gain can give; there only :data:`EQ22_FLOOR` is asked."""
EQ22_FLOOR = 1e-5
"""The least margin of eq. 22 at a sample (relative), so that the optimiser's feasibility
tolerance cannot leave σmax(E_child) a hair above σmax(E_parent)."""
CHILD_POLE_REGION = "re=-6:-1,im=0.5:8"
"""Where a child's poles may move when neither poles nor a region are given. With the poles
fixed (4 free w less the γ* equality) eq. 22 along G3's path and γ* = +0.015 leave no feasible
member; with the poles free in this box one is found (docs/design-for-trust.md)."""
STARTS_SHAPES = (1, 8)
"""The transients' starting states are padded to one of these counts (one compiled shape each)."""
SIGMA_FLOOR = 1e-10
"""Parent states with σmax(E_parent) at or below this (the reference point itself) take no part
in eq. 22: the ratio there is 0/0."""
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


class SynthesisError(TrustUAVError):
    """No controller of the family flies γ* within the limits from this reference point.

    Attributes
    ----------
    nearest : float or None
        The flight-path angle nearest γ* that the search reached within the limits, rad.
    result : Synthesis or None
        The controller that flies ``nearest``.
    """

    def __init__(self, message: str, nearest: float | None = None, result=None):
        super().__init__(message)
        self.nearest = nearest
        self.result = result


# --------------------------------------------------------------------------- reference
def _read_point(path: Path) -> tuple[np.ndarray, np.ndarray]:
    from .._io import read_data_file

    hint = "give a TOML or JSON file with x = [V, alpha, theta, q] and u = [CT, delta_e]"
    text = read_data_file(path, "reference-point file", TrustUAVError, hint)
    try:
        raw = json.loads(text) if path.suffix.lower() == ".json" else tomllib.loads(text)
    except (json.JSONDecodeError, tomllib.TOMLDecodeError) as e:
        raise TrustUAVError(f"reference-point file {path} could not be parsed: {e}") from None
    if not isinstance(raw, dict):
        raise TrustUAVError(f"reference-point file {path}: expected a table with x and u; {hint}")
    if isinstance(raw.get("reference"), dict):
        raw = raw["reference"]
    keys = ("x", "u") if "x" in raw or "u" in raw else ("state", "input")
    missing = [k for k in keys if k not in raw]
    if missing:
        raise TrustUAVError(f"reference-point file {path} lacks key {missing[0]!r}; {hint}")
    out = []
    for k, n in zip(keys, (4, 2)):
        v = raw[k]
        ok = isinstance(v, list) and len(v) == n
        ok = ok and all(isinstance(e, (int, float)) and not isinstance(e, bool) for e in v)
        if not ok or not np.all(np.isfinite(np.asarray(v, float))):
            raise TrustUAVError(
                f"reference-point file {path}: key {k!r} must be {n} finite numbers, got {v!r}"
            )
        out.append(np.asarray(v, float))
    return out[0], out[1]


def reference_point(
    aircraft: Aircraft,
    at="paper",
    *,
    airspeed: float | None = None,
    gamma: float | None = None,
) -> tuple[np.ndarray, np.ndarray, str]:
    """The reference point ``(x_ref, u_ref, label)`` a design is built at.

    Parameters
    ----------
    aircraft : Aircraft
    at : "paper", "trim", a path, or a pair (x, u)
        ``"paper"``: the paper's x_e, u_e (not an equilibrium: each gain flies its own FCM).
        ``"trim"``: the exact trim at ``airspeed`` (default 21.021 m/s) and ``gamma``
        (default 0): every gain's auxiliary equilibrium is then that trim. A path: a TOML or
        JSON file holding ``x`` and ``u`` (top level or under ``[reference]``), or
        ``state`` and ``input`` (what ``trustuav trim --json`` prints).
    """
    from ..model.trim import trim

    if (airspeed is not None or gamma is not None) and not (isinstance(at, str) and at == "trim"):
        raise TrustUAVError("--airspeed and --gamma choose a trim: they apply to --at trim only")
    if isinstance(at, str) and at == "paper":
        from ..model.paper_data import paper_reference

        x, u = paper_reference()
        label = "paper"
    elif isinstance(at, str) and at == "trim":
        V = 21.021 if airspeed is None else check.real(airspeed, "airspeed")
        g = 0.0 if gamma is None else check.real(gamma, "gamma")
        op = trim(aircraft, V, g)
        x, u = op.state, op.input
        label = f"trim V={V:g} gamma={g:g}"
    elif isinstance(at, (tuple, list)) and len(at) == 2:
        x = check.array(at[0], "x_ref", (4,))
        u = check.array(at[1], "u_ref", (2,))
        label = "given"
    elif isinstance(at, (str, Path)):
        x, u = _read_point(Path(at))
        label = str(at)
    else:
        raise TrustUAVError(f"--at must be 'paper', 'trim' or the path of a file with x and u, got {at!r}")
    why = aircraft.envelope_violation(x)
    if why is not None:
        raise TrustUAVError(
            f"the reference point x = {np.asarray(x).tolist()} is outside the envelope: {why}"
        )
    viol = aircraft.input_violation(u)
    if np.any(viol > 0):
        raise TrustUAVError(
            f"the reference input u = {np.asarray(u).tolist()} is outside the aircraft's input limits"
        )
    return np.asarray(x, float), np.asarray(u, float), label


def reference_model(aircraft: Aircraft, at="paper", *, airspeed=None, gamma=None) -> LinearModel:
    """The linear model at :func:`reference_point`'s point."""
    x, u, _ = reference_point(aircraft, at, airspeed=airspeed, gamma=gamma)
    return linearize(aircraft, x, u)


# --------------------------------------------------------------------------- poles
def parse_pole_region(text) -> tuple[tuple[float, float], tuple[float, float]]:
    """``"re=-6:-1.5,im=0.5:8"`` → ``((re_lo, re_hi), (im_lo, im_hi))``: each conjugate pair's
    pole with Im > 0 (and each real pole, by its real part) stays in this box."""
    if isinstance(text, (tuple, list)) and len(text) == 2:
        (a, b), (c, d) = text
        box = {"re": (float(a), float(b)), "im": (float(c), float(d))}
    else:
        if not isinstance(text, str):
            raise TrustUAVError(f"--pole-region must be text like 're=-6:-1.5,im=0.5:8', got {text!r}")
        box = {}
        for part in text.replace(";", ",").split(","):
            if not part.strip():
                continue
            key, _, rng = part.partition("=")
            lo, _, hi = rng.partition(":")
            try:
                box[key.strip()] = (float(lo), float(hi))
            except ValueError:
                raise TrustUAVError(
                    f"--pole-region must read like 're=-6:-1.5,im=0.5:8', got {text!r}"
                ) from None
        if set(box) != {"re", "im"}:
            raise TrustUAVError(f"--pole-region needs re=LO:HI and im=LO:HI, got {text!r}")
    (a, b), (c, d) = box["re"], box["im"]
    if not all(np.isfinite([a, b, c, d])) or not (a < b < 0) or not (0 < c < d):
        raise TrustUAVError(
            "--pole-region must have re_lo < re_hi < 0 (stable) and 0 < im_lo < im_hi, "
            f"got re={a:g}:{b:g}, im={c:g}:{d:g}"
        )
    return (a, b), (c, d)


# --------------------------------------------------------------------------- results
@dataclass(frozen=True, eq=False)
class Synthesis:
    """A synthesised LFC and the FCM it flies, checked independently of the optimiser.

    Attributes
    ----------
    controller : Controller
    fcm : FCM
        Its auxiliary equilibrium (the engine's Newton solve, not the optimiser's).
    gamma_target : float
    starts : ndarray, shape (S, 4)
        The states whose transients were covered.
    min_CT : float
        The least C_T over the covered transients (30 s each, sampled every 0.01 s).
    min_CT_start : int
        Which start gave it; ``min_CT_time`` when, s.
    delta_e_range : (float, float)
        The elevator's range over the same transients, rad.
    objective : str
    elapsed : float
        Wall time of the synthesis, s.
    search : dict
        Multistart statistics.
    """

    controller: Controller
    fcm: object
    gamma_target: float
    starts: np.ndarray
    min_CT: float
    min_CT_start: int
    min_CT_time: float
    delta_e_range: tuple
    objective: str
    elapsed: float
    search: dict = field(default_factory=dict)

    @property
    def gamma(self) -> float:
        return self.fcm.gamma

    @property
    def kappa(self) -> float:
        return self.controller.kappa

    def to_dict(self) -> dict:
        c = self.controller
        return {
            "gain": c.gain.tolist(),
            "poles": [[float(p.real), float(p.imag)] for p in c.poles],
            "kappa": c.kappa,
            "reference": {"x": c.x_ref.tolist(), "u": c.u_ref.tolist()},
            "gamma": self.fcm.gamma,
            "state": self.fcm.state.tolist(),
            "min_CT": self.min_CT,
            "name": c.name,
            "gamma_target": self.gamma_target,
            "gamma_error": self.fcm.gamma - self.gamma_target,
            "input": self.fcm.input.tolist(),
            "climb_rate": self.fcm.climb_rate,
            "fcm": self.fcm.fcm,
            "bauer_fike_radius": c.bauer_fike_radius,
            "min_CT_start": self.starts[self.min_CT_start].tolist(),
            "min_CT_time": self.min_CT_time,
            "delta_e_range": list(self.delta_e_range),
            "starts": self.starts.tolist(),
            "w": [[[z.real, z.imag] for z in wi] for wi in c.info.get("w", [])],
            "objective": self.objective,
            "elapsed_s": self.elapsed,
            "search": self.search,
        }


@dataclass(frozen=True, eq=False)
class ChildSynthesis:
    """A child for a parent (eq. 22) and the fraction of decision times it is trusted from.

    Attributes
    ----------
    synthesis : Synthesis
    parent : str
    t_d : ndarray
        The decision times of the window.
    fraction : float
        Of ``t_d`` from which the switch parent → child verifies (input limits enforced).
    fraction_before : float
        The same for the plain synthesis at γ* (x0 only, no eq. 22).
    best_given : (str, float)
        The best of the given gains as the child, and its fraction.
    eq22_ratio : float
        max σmax(E_child)/σmax(E_parent) over the parent's trajectory in the window, every
        0.01 s (eq. 22 holds when ≤ 1).
    """

    synthesis: Synthesis
    parent: str
    t_d: np.ndarray
    fraction: float
    fraction_before: float
    best_given: tuple
    eq22_ratio: float
    verified: np.ndarray

    def to_dict(self) -> dict:
        return {
            **self.synthesis.to_dict(),
            "parent": self.parent,
            "t_d": self.t_d.tolist(),
            "fraction": self.fraction,
            "fraction_before": self.fraction_before,
            "best_given": {"name": self.best_given[0], "fraction": self.best_given[1]},
            "eq22_ratio": self.eq22_ratio,
            "verified": self.verified.tolist(),
        }


# --------------------------------------------------------------------------- flights
def transients(controller: Controller, starts, *, horizon: float = 30.0, dt: float = 0.01):
    """Fly ``controller`` alone from each row of ``starts`` (S, 4) for ``horizon`` s, with the
    engine's batched kernel. Returns ``(t (N,), X (S, N, 4), U (S, N, 2), status (S,))``."""
    from ..engine._api import broadcast, capacity, run_chunked
    from ..engine._kernel import flight_batch

    X0 = np.atleast_2d(np.asarray(starts, float))
    S = X0.shape[0]
    horizon, dt = check.positive(horizon, "horizon"), check.positive(dt, "dt")
    n = round(horizon / dt) + 1
    t = np.linspace(0.0, horizon, n)
    pad = np.full(capacity(n), horizon)
    pad[:n] = t
    ac = controller.aircraft
    full = lambda v: np.full(S, float(v))  # noqa: E731
    args = (
        broadcast(ac.params, S),
        broadcast(controller.gains, S),
        np.hstack([X0, np.zeros((S, 2))]),
        full(0.0),
        full(horizon),
        np.broadcast_to(pad, (S, pad.size)),
        full(1e-9),
        full(1e-11),
        np.full((S, 4), -np.inf),
        np.full((S, 4), np.inf),
        full(0.0),
    )
    fl = run_chunked(flight_batch, args, S, solver="tsit5", max_steps=200_000)
    X = fl.ys[:, :n, :4]
    U = controller.control(X.reshape(-1, 4)).reshape(S, n, 2)
    return t, X, U, fl.status


# --------------------------------------------------------------------------- the search
class _Search:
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
            "eq22": self.has_eq22,
        }
        # where the eq. 22 terms sit in the equilibrium kernels' values (after the head)
        self.eq22_head = slice(self.lay.state.stop, self.lay.state.stop + K_eq)
        self.lo, self.hi = self.ac.u_lower, self.ac.u_upper
        self.calls = {"eq": 0, "full": 0}
        self.v_target = None  # pin V_a too (x_a is then the trim at (V_a, γ*): it cannot move)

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


def _prepare_starts(starts, x0_default) -> np.ndarray:
    if starts is None:
        return np.asarray(x0_default, float)[None]
    S = np.atleast_2d(np.asarray(starts, float))
    if S.ndim != 2 or S.shape[1] != 4 or S.shape[0] < 1 or not np.all(np.isfinite(S)):
        raise TrustUAVError(f"starting states must be rows of 4 finite numbers, got shape {S.shape}")
    return S


def _search(sr: _Search, *, seed: int, multistart: int, refine: int, keep_all: bool = False, initial=None):
    """The multistart: a batched prescreen of random w, SLSQP on the equilibrium terms from
    the best draws, then SLSQP with the transients from the best of those. Returns the
    feasible ``[(objective, z, v)]`` sorted, and ``(γ nearest, z, v)`` for the nearest-γ search."""
    L = sr.lay
    rng = np.random.default_rng(seed)
    Z = sr.random(rng, N_PRESCREEN)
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
    stage1, as_given, within = [], [], []
    for z in [] if initial is None else np.atleast_2d(np.asarray(initial, float)):
        if z.size != Z.shape[1]:
            raise TrustUAVError(f"initial free parameters must have {Z.shape[1]} entries, got {z.size}")
        v0, _ = sr.vj(z, True)  # a start that already flies γ* within the limits is a result
        if sr.feasible(v0, True):
            as_given.append((float(sr._obj(v0, np.zeros((v0.size, 1)), "kappa")[0]), z, v0))
        elif sr.violation(v0, True) <= 1e-5 and v0[L.residual] < 1e-9:
            within.append((z, v0))  # within the limits, at another γ: a candidate for the nearest
        z1, v1 = sr.run(z, flights=False)
        stage1.append((z1, v1, sr.warm))
    for i in picks:
        z, v = sr.run(Z[i], flights=False)
        stage1.append((z, v, sr.warm))
    feas1 = sorted(
        [
            (sr._obj(v, np.zeros((v.size, 1)), "kappa")[0], z, w)
            for z, v, w in stage1
            if sr.feasible(v, False)
        ],
        key=lambda t: t[0],
    )
    # distinct optima only (the same w can be reached from several draws)
    distinct = []
    for obj, z, w in feas1:
        if all(abs(obj - o) > 1e-4 for o, _, _ in distinct):
            distinct.append((obj, z, w))
    found = []
    for _, z, warm in distinct[:refine]:
        z2, (v2, _) = z, sr.vj(z, True)  # often the transients are within the limits already
        if sr.feasible(v2, True):
            # the least objective of the equilibrium-only optima, and feasible: no other refines better
            found.append((float(sr._obj(v2, np.zeros((v2.size, 1)), "kappa")[0]), z2, v2))
            if not found[:-1] and not keep_all:
                break
            continue
        z2, v2 = sr.run(z, flights=True, warm=(warm[0], 10.0, warm[2]))
        if sr.feasible(v2, True):
            found.append((float(sr._obj(v2, np.zeros((v2.size, 1)), "kappa")[0]), z2, v2))
    found += as_given
    found.sort(key=lambda t: t[0])
    nearest = None
    if not found:
        # the nearest γ within the limits: min (γ − γ*)² subject to every limit
        seeds = [z for _, z, _ in distinct[:refine]] or [z for z, _, _ in stage1[:refine]]
        best = None
        for z, v in within:  # a start that is within the limits already counts as reached
            d = abs(v[L.gamma] - sr.gamma_t)
            if best is None or d < best[0]:
                best = (d, z, v)
        for z in seeds:
            z1, _ = sr.run(z, flights=False, mode="gamma")  # cheap: into the limits at x_a first
            z2, v2 = sr.run(z1, flights=True, mode="gamma")
            if sr.violation(v2, True) <= 1e-5 and v2[L.residual] < 1e-9:
                d = abs(v2[L.gamma] - sr.gamma_t)
                if best is None or d < best[0]:
                    best = (d, z2, v2)
        if best is not None:
            nearest = (float(best[2][L.gamma]), best[1], best[2])
            if best[0] <= 0.5 * GAMMA_TOL:
                # γ* is reachable within the limits after all: polish κ from there
                z3, v3 = sr.run(best[1], flights=True)
                if sr.feasible(v3, True):
                    found.append((float(sr._obj(v3, np.zeros((v3.size, 1)), "kappa")[0]), z3, v3))
                else:
                    obj = float(sr._obj(best[2], np.zeros((best[2].size, 1)), "kappa")[0])
                    found.append((obj, best[1], best[2]))
                nearest = None
    stats = {
        "prescreen": int(N_PRESCREEN),
        "multistart": len(picks),
        "stage1_feasible": len(feas1),
        "refined": min(refine, len(distinct)),
        "feasible": len(found),
        "kernel_calls": dict(sr.calls),
    }
    return found, nearest, stats


def _controller(sr: _Search, z, name: str, method_info: dict) -> Controller:
    poles, w = sr.poles_w(z)
    c = lfc(sr.model, poles, w, name=name)
    c.info.update(method_info)
    return c


def _finish(sr, z, name, gamma_t, starts, objective, t_start, stats, *, horizon=30.0) -> Synthesis:
    from ..analysis.equilibria import auxiliary_equilibrium

    c = _controller(sr, z, name, {"synthesis": {"gamma_target": gamma_t, "objective": objective}})
    stats = {**stats, "z": np.asarray(z, float).tolist()}
    fcm = auxiliary_equilibrium(c)
    t, _, U, _ = transients(c, starts, horizon=horizon)
    ct = U[:, :, 0]
    i, k = np.unravel_index(np.nanargmin(ct), ct.shape)
    return Synthesis(
        controller=c,
        fcm=fcm,
        gamma_target=float(gamma_t),
        starts=np.asarray(starts, float),
        min_CT=float(ct[i, k]),
        min_CT_start=int(i),
        min_CT_time=float(t[k]),
        delta_e_range=(float(np.nanmin(U[:, :, 1])), float(np.nanmax(U[:, :, 1]))),
        objective=objective,
        elapsed=time.perf_counter() - t_start,
        search=stats,
    )


def _setup(aircraft, model, at, airspeed, gamma, poles, pole_region):
    ac = aircraft or (model.aircraft if model is not None else Aircraft.default())
    if model is None:
        at_ = at
        if isinstance(at, str) and at == "trim":
            model = reference_model(ac, "trim", airspeed=airspeed, gamma=gamma)
        else:
            if airspeed is not None:
                raise TrustUAVError("--airspeed applies to --at trim only")
            model = reference_model(ac, at_)
    P = parse_poles(DEFAULT_POLES if poles is None else poles)
    P = check_poles(P, model.A, model.B, False)
    region = None if pole_region is None else parse_pole_region(pole_region)
    if region is not None:
        (a, b), (c, d) = region
        reps = representatives(P)
        outside = [r for r in reps if not (a <= r.real <= b and (r.imag == 0 or c <= r.imag <= d))]
        if outside:
            # start from the region's centre where a requested pole lies outside it
            mid = complex((a + b) / 2, (c + d) / 2)
            new = []
            for r in reps:
                q = r if r not in outside else (mid if r.imag else complex(mid.real, 0))
                new += [q, q.conjugate()] if q.imag else [q]
            P = sort_poles(np.asarray(new))
    return model, P, region


def synthesize(
    aircraft: Aircraft | None = None,
    gamma: float = 0.0,
    *,
    model: LinearModel | None = None,
    at="paper",
    airspeed: float | None = None,
    poles=None,
    pole_region=None,
    starts=None,
    objective: str = "kappa",
    multistart: int = 3,
    refine: int = 2,
    initial=None,
    seed: int = 0,
    margin: float = CT_MARGIN,
    name: str = "FCM",
    airspeed_target: float | None = None,
    _eq22=None,
) -> Synthesis:
    """The LFC of one pole set whose auxiliary equilibrium flies ``gamma`` within the limits.

    Among the LFC family (its free parameters w, and the poles too when ``pole_region`` is
    given), find the member whose auxiliary equilibrium x_a has γ = θ_a − α_a = ``gamma``,
    whose inputs are within the aircraft's limits at x_a and along the transients from every
    state in ``starts``, and with the least κ(V) (``objective="kappa"``) or the largest
    Bauer–Fike radius R/κ (``objective="radius"``: the largest neighbourhood, in σmax(E), in
    which A_G(x) is guaranteed Hurwitz). Gradients: the equilibrium by implicit
    differentiation, the transients by forward sensitivities through diffrax; a seeded
    multistart (``seed``, ``multistart`` draws out of a prescreen of 256) keeps it off poor
    local minima.

    Parameters
    ----------
    aircraft : Aircraft, optional
    gamma : float
        γ*, rad; positive climbs.
    model : LinearModel, optional
        The reference point's linear model; else built from ``at`` (see
        :func:`reference_point`; ``at="trim"`` trims at ``airspeed`` and γ*).
    poles : str or sequence, optional
        The poles (default the paper's −5 ± 5.5j, −2 ± 2.5j); with ``pole_region``, where
        the search starts.
    pole_region : str or ((re_lo, re_hi), (im_lo, im_hi)), optional
    starts : array_like (S, 4), optional
        States whose transients must keep the inputs within limits (default: the paper's x0).
    margin : float
        How far inside its limits each input is kept inside the optimiser.
    airspeed_target : float, optional
        Also pin V_a (then x_a is the trim at (V_a, γ*); a library's later passes use it so
        that the steady states their transients start from do not move).

    Returns
    -------
    Synthesis

    Raises
    ------
    SynthesisError
        When no member flies γ* within the limits; ``err.nearest`` is the nearest γ reached.
    """
    from ..model.paper_data import paper_x0

    t_start = time.perf_counter()
    g_t = check.real(gamma, "gamma")
    if not abs(g_t) < 0.5:
        raise SynthesisError(f"--gamma {g_t:g} rad is not a flight-path angle this model can fly (|γ| < 0.5)")
    check.choice(objective, "objective", ("kappa", "radius"))
    multistart = check.integer(multistart, "multistart", lo=0 if initial is not None else 1, hi=64)
    refine = check.integer(refine, "refine", lo=1, hi=16)
    seed = check.integer(seed, "seed", lo=0)
    margin = check.nonnegative(margin, "margin")
    model, P, region = _setup(
        aircraft,
        model,
        at,
        airspeed,
        g_t if isinstance(at, str) and at == "trim" else None,
        poles,
        pole_region,
    )
    S = _prepare_starts(starts, paper_x0())
    Xp, sig_p, m22 = (None, None, None) if _eq22 is None else _eq22
    sr = _Search(model, P, region is not None, region, g_t, S, Xp, sig_p, objective, margin, m22)
    if airspeed_target is not None:
        sr.v_target = check.positive(airspeed_target, "airspeed_target")
    found, nearest, stats = _search(
        sr, seed=seed, multistart=multistart, refine=refine, keep_all=_eq22 is not None, initial=initial
    )
    seeds = _library_seeds(g_t, sr) if not found and initial is None else None
    if seeds is not None:
        # A search that found nothing is no proof of absence: start again from the shipped
        # library's members nearest γ* (their free parameters), as continuation in γ* would.
        found, near2, stats2 = _search(
            sr, seed=seed, multistart=multistart, refine=refine, keep_all=_eq22 is not None, initial=seeds
        )
        stats = {**stats2, "library_seeds": int(seeds.shape[0]), "first_pass": stats}
        if near2 is not None and (nearest is None or abs(near2[0] - g_t) < abs(nearest[0] - g_t)):
            nearest = near2
    if not found:
        where = (
            "the paper's reference point"
            if np.allclose(model.x_ref, [21.021, 0, 0, 0])
            else "this reference point"
        )
        searched = _searched(stats)
        if nearest is None:
            raise SynthesisError(
                f"no controller flying gamma = {g_t:g} rad from {where} with its inputs within the limits "
                f"was found by the search ({searched}), nor any within the limits at all; this is no "
                "proof that none exists: try other poles, --pole-region or another --seed"
            )
        res = _finish(sr, nearest[1], name, g_t, S, objective, t_start, stats)
        raise SynthesisError(
            f"gamma = {g_t:g} rad with the inputs within the limits (C_T >= {sr.lo[0]:g} at x_a and "
            f"along the transients from {S.shape[0]} starting state(s)) was not found by the search from "
            f"{where} ({searched}); the nearest gamma reached is {res.gamma:.5f} rad (kappa "
            f"{res.kappa:.4g}). This is no proof that none exists: try another --seed, widen "
            "--pole-region, or design at a trim (--at trim)",
            nearest=res.gamma,
            result=res,
        )
    out = []
    for _, z, _ in found if _eq22 is not None else found[:1]:
        r = _checked(sr, z, name, g_t, S, objective, t_start, stats)
        if r is not None:
            out.append(r)
    if not out:
        raise SynthesisError(
            f"gamma = {g_t:g} rad: the optimum keeps C_T >= {sr.lo[0]:g} at its samples but not along the "
            "independently flown transients; try another --seed"
        )
    return out if _eq22 is not None else out[0]


def _searched(stats: dict) -> str:
    """What the search tried, in words: the draws, the local searches and the library seeds."""
    first = stats.get("first_pass", stats)
    text = f"{first['prescreen']} draws prescreened, {first['multistart']} local searches"
    if "library_seeds" in stats:
        text += f", then {stats['library_seeds']} seeds from the shipped library's members nearest gamma"
    return text


def _library_seeds(gamma: float, sr: _Search, count: int = 3) -> np.ndarray | None:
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


def _checked(sr, z, name, g_t, S, objective, t_start, stats):
    """:func:`_finish`, and where the independent 30 s flights find an input outside its limits
    between the optimiser's samples, the search again with the margin widened by the deficit."""
    margin0 = sr.margin
    try:
        for _ in range(3):
            r = _finish(sr, z, name, g_t, S, objective, t_start, stats)
            deficit = max(sr.lo[0] - r.min_CT, sr.lo[1] - r.delta_e_range[0], r.delta_e_range[1] - sr.hi[1])
            if deficit <= 0:
                return r
            sr.margin += deficit + CT_MARGIN
            z, v = sr.run(z, flights=True)
            if not sr.feasible(v, True):
                return None
        return None
    finally:
        sr.margin = margin0


def _eq22_states(t, sig_p, must=()) -> np.ndarray:
    """:data:`N_EQ22` indices into the parent's path (sampled at the sorted times ``t``) where
    eq. 22 is imposed: ``must`` first, then evenly in time, denser over the window's first tenth
    (the fast modes), and the rest where σmax(E_parent) is least (where the ratio is most
    sensitive)."""
    pick = list(dict.fromkeys(int(i) for i in must))
    near = lambda ts: np.clip(np.searchsorted(t, ts), 0, t.size - 1)  # noqa: E731
    even = near(np.linspace(t[0], t[-1], 96))
    fast = near(np.linspace(t[0], t[0] + (t[-1] - t[0]) / 10, 64))
    low = np.argsort(np.where(sig_p > SIGMA_FLOOR, sig_p, np.inf))
    for i in (*even, *fast, *low):
        if len(pick) >= N_EQ22:
            break
        if int(i) not in pick:
            pick.append(int(i))
    return np.asarray(sorted(pick))


def _eq22_ratio(controller: Controller, X, sig_p) -> np.ndarray:
    """σmax(E_child)/σmax(E_parent) at each row of ``X`` (0 where σmax(E_parent) ≤
    :data:`SIGMA_FLOOR`)."""
    from ..engine._api import evaluate_blocks

    sig_c = evaluate_blocks(controller.aircraft.params, controller.gains, X).sigma_max
    m = sig_p > SIGMA_FLOOR
    return np.where(m, sig_c / np.where(m, sig_p, 1.0), 0.0)


def _open_loop_sigma(controller: Controller, X) -> np.ndarray:
    """σmax(E) at each row of ``X`` with the feedback taken out (u = u_ref, G = 0): the error
    matrix that the aircraft's own nonlinearity gives, which no gain changes to first order."""
    from ..engine._api import evaluate_blocks

    g = controller.gains
    open_loop = g._replace(G=np.zeros_like(g.G), A0=np.asarray(controller.model.A, float))
    return evaluate_blocks(controller.aircraft.params, open_loop, X).sigma_max


def _td_grid(window, step) -> np.ndarray:
    t0, t1 = (float(v) for v in window)
    if not (np.isfinite(t0) and np.isfinite(t1) and 0 <= t0 < t1):
        raise TrustUAVError(f"--t-d-window must be LO:HI with 0 <= LO < HI, got {t0:g}:{t1:g}")
    step = check.positive(step, "t_d_step")
    grid = np.arange(t0, t1 + 1e-9, step)
    grid = grid[grid > 0]
    if grid.size == 0 or grid.size > 400:
        raise TrustUAVError(f"the window {t0:g}:{t1:g} at step {step:g} s gives {grid.size} decision times")
    return grid


def synthesize_child(
    parent: Controller,
    gamma: float,
    *,
    x0=None,
    window=(0.0, 20.0),
    t_d_step: float = 1.0,
    poles=None,
    pole_region=None,
    objective: str = "kappa",
    multistart: int = 6,
    refine: int = 3,
    seed: int = 0,
    horizon: float = 30.0,
    name: str = "child",
    given: dict | None = None,
) -> ChildSynthesis:
    """A child LFC for ``parent`` (paper eq. 22) that flies ``gamma``.

    Besides γ* and the input limits (at x_a and along the transients from the parent's
    states in the window), the child's error matrix stays below the parent's along the
    parent's trajectory: σmax(E_child(x_p(t))) ≤ σmax(E_parent(x_p(t))) for t in ``window``.
    Of the feasible optima of the multistart, the one whose switch verifies (input limits
    enforced) from the largest fraction of decision times in the window is kept.

    ``given`` (default: the paper's G1..G4) are the gains the fraction is compared with.
    With neither ``poles`` nor ``pole_region`` the poles move in :data:`CHILD_POLE_REGION`,
    starting from the paper's G1/G2 poles.
    """
    from ..controllers.files import paper_controllers
    from ..engine._api import evaluate_blocks
    from ..model.paper_data import paper_x0
    from .library import switch_verdicts

    controller_arg(parent, "parent")
    x0 = paper_x0() if x0 is None else check.state_arg(x0, "x0")
    t_ds = _td_grid(window, t_d_step)
    if poles is None and pole_region is None:
        pole_region = CHILD_POLE_REGION
    t0, t1 = float(window[0]), float(window[1])
    # the parent's trajectory over the window: every 0.01 s, and every 0.001 s over the first
    # second, where the fast modes turn the ratio of eq. 22 within a few milliseconds
    t, X, _, status = transients(parent, x0[None], horizon=t1, dt=0.01)
    if int(status[0]) != 0:
        raise TrustUAVError(f"the parent {parent.name} flown from x0 leaves the envelope before t = {t1:g} s")
    t_f, X_f, _, _ = transients(parent, x0[None], horizon=min(1.0, t1), dt=0.001)
    fine = (t_f >= t0) & (np.round(t_f / 0.01, 6) % 1 != 0)
    tw = np.r_[t[t >= t0], t_f[fine]]
    order = np.argsort(tw, kind="stable")
    tw, Xw = tw[order], np.vstack([X[0][t >= t0], X_f[0][fine]])[order]
    sig_dense = evaluate_blocks(parent.aircraft.params, parent.gains, Xw).sigma_max
    sig_open = _open_loop_sigma(parent, Xw)
    pick = _eq22_states(tw, sig_dense)
    # transients from the parent's states at the decision times, spread along the path
    Xd = np.array([X[0][round(td / 0.01)] for td in t_ds])
    scale = np.maximum(np.ptp(Xd, axis=0), 1e-9)
    arc = np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(Xd / scale, axis=0), axis=1))]
    idx = sorted({int(np.argmin(np.abs(arc - s))) for s in np.linspace(0, arc[-1], 7)})
    starts = np.vstack([x0[None], Xd[idx]])
    t_start = time.perf_counter()
    m = sig_dense > SIGMA_FLOOR
    for _ in range(3):
        sig_p = np.where(m[pick], sig_dense[pick], 0.0)
        gain_part = np.clip(1.0 - sig_open[pick] / np.where(sig_p > 0, sig_p, 1.0), 0.0, 1.0)
        m22 = np.maximum(EQ22_FLOOR, EQ22_MARGIN * gain_part)
        results = synthesize(
            parent.aircraft,
            gamma,
            model=parent.model,
            poles=poles,
            pole_region=pole_region,
            starts=starts,
            objective=objective,
            multistart=multistart,
            refine=refine,
            seed=seed,
            name=name,
            _eq22=(Xw[pick], sig_p, m22),
        )
        # eq. 22 between the samples, on the whole dense path
        ratios = [_eq22_ratio(r.controller, Xw, sig_dense) for r in results]
        kept = [(r, float(q.max())) for r, q in zip(results, ratios) if q.max() <= 1.0]
        if kept:
            break
        # impose it where the best candidate broke it, in place of evenly spaced samples
        worst = np.flatnonzero(ratios[0] > 1.0)
        pick = _eq22_states(tw, sig_dense, must=worst[np.argsort(-ratios[0][worst])][: N_EQ22 // 4])
    else:
        raise SynthesisError(
            f"a child flying gamma = {float(gamma):g} rad keeps eq. 22 at the sampled parent states but "
            "not between them (every 0.001 s over the first second, 0.01 s after); try another --seed "
            "or a wider --pole-region"
        )
    best = None
    for r, q in kept:
        ver = switch_verdicts(parent, r.controller, x0, t_ds, horizon=horizon)
        key = (float(np.mean(ver)), -r.kappa)
        if best is None or key > best[0]:
            best = (key, r, ver, q)
    _, res, ver, ratio = best
    elapsed = time.perf_counter() - t_start
    res = Synthesis(**{**res.__dict__, "elapsed": elapsed})
    ratio = ratio if m.any() else float("nan")
    plain = synthesize(
        parent.aircraft, gamma, model=parent.model, poles=poles, pole_region=pole_region, seed=seed
    )
    frac_before = float(np.mean(switch_verdicts(parent, plain.controller, x0, t_ds, horizon=horizon)))
    givens = paper_controllers(parent.aircraft) if given is None else dict(given)
    best_given = (None, float("nan"))
    for n, c in givens.items():
        if n == parent.name:
            continue
        f = float(np.mean(switch_verdicts(parent, c, x0, t_ds, horizon=horizon)))
        if best_given[0] is None or f > best_given[1]:
            best_given = (n, f)
    return ChildSynthesis(
        synthesis=res,
        parent=parent.name,
        t_d=t_ds,
        fraction=float(np.mean(ver)),
        fraction_before=frac_before,
        best_given=best_given,
        eq22_ratio=ratio,
        verified=np.asarray(ver, bool),
    )
