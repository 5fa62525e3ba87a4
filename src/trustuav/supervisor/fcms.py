"""A controller set as flight control modes: each controller with its auxiliary equilibrium,
γ, climb rate, mode, the feasibility of its steady inputs and, under uncertainty, the same for
every aircraft variant. Computed once, batched (one equilibrium solve for the whole set, one
for every controller × variant), and cached on the numbers."""

from __future__ import annotations

import hashlib
from collections.abc import Mapping
from dataclasses import dataclass, field, replace

import numpy as np

from ..analysis.equilibria import HOLD_TOLERANCE, classify_fcm
from ..errors import TrustUAVError
from .uncertainty import Variants

__all__ = ["FCMSet", "Mode", "fcm_set"]


@dataclass(frozen=True, eq=False)
class Mode:
    """One FCM of the set.

    Attributes
    ----------
    name : str
    controller : Controller
    state, input : ndarray
        x_a (4,) and the steady inputs there (2,), nominal aircraft, no wind.
    gamma, climb_rate : float
        γ = θ_a − α_a (rad) and ḣ = V_a sin γ (m/s).
    mode : str
        ``"ascent"``, ``"descent"`` or ``"hold"``.
    stable : bool
        A_G(x_a) Hurwitz.
    feasible : bool
        The steady inputs lie within the limits.
    problem : str
        Why the FCM cannot be used ("" when it can).
    variant_states : ndarray, shape (V, 4)
        x_a of each aircraft variant under the constant wind (row 0: the nominal aircraft).
    variant_gamma : ndarray, shape (V,)
    robust : bool
        Every variant has an equilibrium, stable, with feasible inputs and the same mode.
    robust_problem : str
    """

    name: str
    controller: object = field(repr=False)
    state: np.ndarray
    input: np.ndarray
    gamma: float
    climb_rate: float
    mode: str
    paper_label: str
    stable: bool
    feasible: bool
    problem: str
    variant_states: np.ndarray = field(repr=False)
    variant_gamma: np.ndarray = field(repr=False)
    robust: bool = True
    robust_problem: str = ""

    @property
    def usable(self) -> bool:
        return not self.problem

    def to_dict(self) -> dict:
        return {
            "state": self.state.tolist(),
            "input": self.input.tolist(),
            "gamma": self.gamma,
            "climb_rate": self.climb_rate,
            "mode": self.mode,
            "paper_label": self.paper_label,
            "stable": self.stable,
            "feasible": self.feasible,
            "problem": self.problem or None,
            "robust": self.robust,
            "robust_problem": self.robust_problem or None,
            "variant_gamma_range": [float(np.min(self.variant_gamma)), float(np.max(self.variant_gamma))],
        }


@dataclass(frozen=True, eq=False)
class FCMSet(Mapping):
    """The FCMs of a controller set, by name (a read-only mapping of :class:`Mode`).

    Attributes
    ----------
    aircraft : Aircraft
    params : AircraftParams
        The aircraft's numbers with the mission's input limits.
    u_lower, u_upper : ndarray (2,)
    variants : Variants
    hold : str
        The FCM used for "hold": a hold FCM, else the usable FCM with the smallest |γ|.
    hold_note : str
        Why that one.
    """

    modes: dict
    aircraft: object = field(repr=False)
    params: object = field(repr=False)
    u_lower: np.ndarray
    u_upper: np.ndarray
    variants: Variants = field(repr=False)
    hold: str | None
    hold_note: str
    hold_tolerance: float = HOLD_TOLERANCE

    def __getitem__(self, name: str) -> Mode:
        return self.modes[name]

    def __iter__(self):
        return iter(self.modes)

    def __len__(self) -> int:
        return len(self.modes)

    def to_dict(self) -> dict:
        return {n: m.to_dict() for n, m in self.modes.items()}


_CACHE: dict = {}


def _digest(*arrays) -> str:
    h = hashlib.sha256()
    for a in arrays:
        a = np.ascontiguousarray(np.asarray(a, float))
        h.update(str(a.shape).encode())
        h.update(a.tobytes())
    return h.hexdigest()


def fcm_set(
    controllers,
    aircraft=None,
    *,
    u_lower=None,
    u_upper=None,
    variants: Variants | None = None,
    hold_tolerance: float = HOLD_TOLERANCE,
) -> FCMSet:
    """The FCMs of ``controllers`` (a mapping name → Controller, or a sequence).

    Parameters
    ----------
    controllers : mapping or sequence of Controller
    aircraft : Aircraft, optional
        Defaults to the controllers' own aircraft.
    u_lower, u_upper : array_like (2,), optional
        Input limits on ``[CT, delta_e]`` (default: the aircraft's).
    variants : Variants, optional
        Aircraft variants and wind (default: the nominal aircraft alone, no wind).
    hold_tolerance : float
        |γ| below this (rad) is a hold.
    """
    cs = dict(controllers) if isinstance(controllers, Mapping) else {c.name: c for c in controllers}
    if not cs:
        raise TrustUAVError("the controller set is empty")
    ac = aircraft or next(iter(cs.values())).aircraft
    lo = np.asarray(ac.u_lower if u_lower is None else u_lower, float)
    hi = np.asarray(ac.u_upper if u_upper is None else u_upper, float)
    params = ac.params._replace(u_lo=lo, u_hi=hi)
    if variants is None:
        from .uncertainty import nominal

        variants = nominal(params)
    key = _key(cs, params, variants, hold_tolerance)
    hit = _CACHE.get(key)
    if hit is not None:
        return hit
    x_a, res, J = _nominal_equilibria(cs, params)
    xv, resv, eigv = _variant_equilibria(cs, variants, x_a)
    modes = {}
    for i, nm in enumerate(cs):
        mode = _nominal_mode(nm, cs[nm], ac, x_a[i], res[i], J[i], lo, hi, hold_tolerance)
        robust, rproblem = (True, "")
        if variants.count > 1 and not mode.problem:
            robust, rproblem = _robustness(mode, variants, xv[i], resv[i], eigv[i], hold_tolerance)
        modes[nm] = replace(
            mode,
            variant_states=xv[i],
            variant_gamma=xv[i, :, 2] - xv[i, :, 1],
            robust=robust,
            robust_problem=rproblem,
        )
    hold, note = _hold(modes, hold_tolerance)
    out = FCMSet(modes, ac, params, lo, hi, variants, hold, note, hold_tolerance)
    _CACHE[key] = out
    return out


def _key(cs, params, variants, hold_tolerance) -> str:
    """The cache key: every number the FCMs depend on, and the names."""
    return _digest(
        *[np.asarray(leaf) for leaf in params],
        *[np.r_[c.gain.ravel(), c.x_ref, c.u_ref] for c in cs.values()],
        *[np.asarray(leaf) for leaf in variants.params],
        *[np.asarray(leaf) for leaf in variants.wind],
        [hold_tolerance],
    ) + "|".join(cs)


def _nominal_equilibria(cs, params):
    """Each controller's auxiliary equilibrium x_a (paper eq. 10) on the nominal aircraft, one
    batched Newton solve from the linearised guess: ``(x_a (n, 4), residual (n,), A_G(x_a))``."""
    from ..engine._analysis import equilibrium_batch
    from ..engine._api import broadcast, run_chunked, stack

    n = len(cs)
    lin = []
    for c in cs.values():
        try:
            lin.append(c.x_ref - np.linalg.solve(c.A0, c.model.f_ref))
        except np.linalg.LinAlgError:
            lin.append(np.asarray(c.x_ref, float))
    gains = stack([c.gains for c in cs.values()])
    return run_chunked(
        equilibrium_batch,
        (broadcast(params, n), gains, np.stack(lin), np.full(n, 1e-13), np.full(n, 1e-14)),
        n,
        flights=False,
    )


def _variant_equilibria(cs, variants, x_a):
    """Every controller × variant, from the nominal equilibrium, under the constant wind (one
    batched solve): ``(x (n, V, 4), residual (n, V), eigenvalues of A_G (n, V, 4))``."""
    from ..engine._api import run_chunked, stack
    from ._kernel import equilibrium_w_batch

    n, V = len(cs), variants.count
    gains = stack([c.gains for c in cs.values()])
    rep = lambda a: np.repeat(np.asarray(a), V, axis=0)  # noqa: E731  controller-major
    vp = variants.params
    tile = lambda a: np.tile(np.asarray(a), (n,) + (1,) * (np.ndim(a) - 1))  # noqa: E731
    xv, resv, eigv = run_chunked(
        equilibrium_w_batch,
        (
            type(vp)(*[tile(leaf) for leaf in vp]),
            type(gains)(*[rep(leaf) for leaf in gains]),
            tile(variants.wind.const),
            rep(x_a),
        ),
        n * V,
        flights=False,
    )
    return xv.reshape(n, V, 4), resv.reshape(n, V), eigv.reshape(n, V, 4)


def _nominal_mode(nm, c, ac, x_a, res, J, lo, hi, hold_tolerance) -> Mode:
    """The FCM of controller ``c`` on the nominal aircraft: its equilibrium ``x_a`` (Newton
    ``res``idual, A_G there ``J``), γ, mode, stability, the feasibility of its steady inputs
    within ``[lo, hi]``, and its problem ("" when usable). The variants' fields are left empty."""
    x = np.asarray(x_a)
    ok = bool(np.isfinite(res) and res < 1e-8)
    why = ac.envelope_violation(x) if ok else None
    gamma = float(x[2] - x[1]) if ok else float("nan")
    mode, label = classify_fcm(gamma, hold_tolerance) if ok else ("none", "None")
    eig = np.linalg.eigvals(np.asarray(J)) if ok else np.full(4, np.nan)
    stable = bool(ok and np.all(eig.real < 0))
    u = np.asarray(c.control(x)) if ok else np.full(2, np.nan)
    viol = np.clip(lo - u, 0, None) + np.clip(u - hi, 0, None) if ok else np.full(2, np.inf)
    feasible = bool(ok and np.all(viol == 0))
    if not ok:
        problem = f"no auxiliary equilibrium found (residual {float(res):.3g})"
    elif why is not None:
        problem = f"its auxiliary equilibrium is outside the envelope: {why}"
    elif not stable:
        problem = f"its auxiliary equilibrium is unstable (Re λ = {float(np.max(eig.real)):.3g})"
    elif not feasible:
        j = int(np.argmax(viol))
        side = "below its lower" if u[j] < lo[j] else "above its upper"
        problem = f"its steady {c.aircraft.input_names[j]} = {u[j]:.4g} is {side} limit"
    else:
        problem = ""
    return Mode(
        name=nm,
        controller=c,
        state=x,
        input=u,
        gamma=gamma,
        climb_rate=float(x[0] * np.sin(gamma)) if ok else float("nan"),
        mode=mode,
        paper_label=label,
        stable=stable,
        feasible=feasible,
        problem=problem,
        variant_states=None,
        variant_gamma=None,
    )


def _robustness(m: Mode, variants, xv, resv, eigv, hold_tolerance) -> tuple[bool, str]:
    """Whether every variant has an equilibrium (``xv`` (V, 4), residuals ``resv``, eigenvalues
    ``eigv``) under FCM ``m``, stable, with feasible inputs and ``m``'s mode; else the first
    variant that does not, and why."""
    gv = xv[:, 2] - xv[:, 1]
    vp = variants.params
    for v in range(variants.count):
        uv = np.asarray(m.controller._control(xv[v]))
        lov, hiv = np.asarray(vp.u_lo[v]), np.asarray(vp.u_hi[v])
        who = f"variant {v} ({variants.describe(v)})"
        mv = classify_fcm(float(gv[v]), hold_tolerance)[0]
        if not (np.isfinite(resv[v]) and resv[v] < 1e-8):
            return False, f"{who} has no equilibrium under it"
        if np.any(eigv[v].real >= 0):
            return False, f"{who} makes its equilibrium unstable"
        if np.any(uv < lov) or np.any(uv > hiv):
            return False, f"{who} needs steady inputs {np.round(uv, 5).tolist()} outside the limits"
        if mv != m.mode:
            return False, f"{who} flies it as a {mv} (γ = {gv[v]:+.4f} rad, nominal {m.gamma:+.4f})"
    return True, ""


def _hold(modes, hold_tolerance) -> tuple[str | None, str]:
    """The FCM used for "hold" and why: a hold FCM, else the usable FCM with the smallest |γ|."""
    holds = [nm for nm, m in modes.items() if m.usable and m.mode == "hold"]
    usable = [nm for nm, m in modes.items() if m.usable]
    if holds:
        hold = min(holds, key=lambda nm: abs(modes[nm].gamma))
        return hold, f"{hold} is a hold FCM (|γ| = {abs(modes[hold].gamma):.2g} rad < {hold_tolerance:g})"
    if not usable:
        return None, "no FCM of the set is usable"
    hold = min(usable, key=lambda nm: abs(modes[nm].gamma))
    m = modes[hold]
    return hold, (
        f"the set has no hold FCM (|γ| < {hold_tolerance:g} rad); {hold} has the smallest |γ| "
        f"({m.gamma:+.4f} rad, {'climbs' if m.climb_rate > 0 else 'descends'} at "
        f"{abs(m.climb_rate):.2f} m/s) and is used as hold"
    )
