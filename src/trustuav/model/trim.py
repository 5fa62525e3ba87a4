"""Trim: steady flight at a given airspeed and flight-path angle.

Steady means ``f(x, u) = 0`` with ``x = [V, α, γ + α, 0]``: three equations (V̇, α̇, q̇) in
three unknowns (α and the two inputs, e.g. CT and δe), on any model structure. They are
solved with the exact Jacobian of the model, from the structure's first guess.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .. import _checks as check
from .._numerics import ShortRepr, solve_root
from ..errors import TrimError
from .aircraft import Aircraft, aircraft_arg

__all__ = [
    "OperatingPoint",
    "SteadyFlightProof",
    "SteadyGammaRange",
    "no_steady_flight",
    "steady_gamma_range",
    "trim",
    "trim_sweep",
]


@dataclass(frozen=True, eq=False, repr=False)
class OperatingPoint(ShortRepr):
    """A trimmed flight condition (python-control's ``OperatingPoint``, with flight data).

    Attributes
    ----------
    state : ndarray, shape (4,)
        ``[V, alpha, theta, q]``.
    input : ndarray, shape (2,)
        ``[CT, delta_e]``.
    residual_norm : float
        ``‖f(state, input)‖₂``.
    airspeed : float
        m/s.
    gamma : float
        Flight-path angle θ − α, rad; positive climbs.
    """

    state: np.ndarray
    input: np.ndarray
    residual_norm: float
    airspeed: float
    gamma: float


def _solve(aircraft: Aircraft, z0, V: float, gamma: float, CT: float, mode: int, tol: float):
    from ..engine._analysis import steady_jacobian, steady_residual

    args = (aircraft.params, float(V), float(gamma), float(CT), mode)
    return solve_root(steady_residual, steady_jacobian, z0, args, tol=tol)


def trim(
    aircraft: Aircraft,
    airspeed: float,
    gamma: float = 0.0,
    *,
    tol: float = 1e-10,
) -> OperatingPoint:
    """Trim for steady flight at ``airspeed`` (m/s) and flight-path angle ``gamma`` (rad).

    Parameters
    ----------
    aircraft : Aircraft
    airspeed : float
        True airspeed, m/s; must lie inside the aircraft's envelope.
    gamma : float, default 0
        Flight-path angle θ − α in rad; 0 is level flight, positive climbs.
    tol : float, default 1e-10
        Largest acceptable residual ``‖f(x, u)‖₂``.

    Returns
    -------
    OperatingPoint

    Raises
    ------
    TrimError
        When the solve does not converge, or the trim needs an input outside its limits or
        an angle of attack outside the envelope. For a descent too steep for ``CT >= 0``
        the message names the steepest γ reachable at the thrust limit, and
        ``err.nearest`` holds it.
    """
    aircraft_arg(aircraft)  # every argument, named in any error, before any work
    check.real(airspeed, "airspeed")
    check.real(gamma, "gamma")
    check.positive(tol, "tol")
    V = float(airspeed)
    gamma = float(gamma)
    lo, hi = aircraft.V_range
    if not lo <= V <= hi:
        raise TrimError(f"airspeed {V} m/s is outside the aircraft's envelope [{lo}, {hi}] m/s")
    if not abs(gamma) < np.pi / 2:
        raise TrimError(f"flight-path angle must be in (-pi/2, pi/2) rad, got {gamma}")

    z, res, ok = _solve(aircraft, list(aircraft.model.trim_guess), V, gamma, 0.0, 0, tol)
    if not ok:
        raise TrimError(
            f"no trim found at V = {V} m/s, gamma = {gamma} rad (residual {res:.3g}); "
            "the condition may be beyond the aircraft's lift or thrust"
        )
    alpha, CT, de = (float(v) for v in z)
    x = np.array([V, alpha, gamma + alpha, 0.0])
    u = np.array([CT, de])

    ct_lo, ct_hi = aircraft.input_lower[0], aircraft.input_upper[0]
    name0, name1 = aircraft.input_names
    if CT < ct_lo or CT > ct_hi:
        bound = ct_lo if CT < ct_lo else ct_hi
        zg, _, okg = _solve(aircraft, [alpha, gamma, de], V, 0.0, bound, 1, tol)
        nearest = None
        if okg:
            nearest = {
                "gamma": float(zg[1]),
                name0: bound,
                "alpha": float(zg[0]),
                name1: float(zg[2]),
            }
        kind = "descent" if CT < ct_lo else "climb"
        reach = "steepest descent" if CT < ct_lo else "steepest climb"
        msg = (
            f"no trim at V = {V} m/s, gamma = {gamma} rad within the input limits: it needs "
            f"{name0} = {CT:.5g}, outside [{ct_lo}, {ct_hi}]. This {kind} is too steep"
        )
        if nearest is not None:
            msg += f"; the {reach} reachable at {name0} = {bound} is gamma = {nearest['gamma']:.5f} rad"
        raise TrimError(msg, nearest=nearest)
    de_lo, de_hi = aircraft.input_lower[1], aircraft.input_upper[1]
    if not de_lo <= de <= de_hi:
        raise TrimError(
            f"no trim at V = {V} m/s, gamma = {gamma} rad within the elevator limits: it needs "
            f"{name1} = {de:.5g} rad, outside [{de_lo}, {de_hi}] rad",
            nearest={name1: float(np.clip(de, de_lo, de_hi))},
        )
    a_lo, a_hi = aircraft.alpha_range
    if not a_lo <= alpha <= a_hi:
        raise TrimError(
            f"no trim at V = {V} m/s inside the envelope: it needs alpha = {alpha:.5g} rad, "
            f"outside [{a_lo}, {a_hi}] rad; fly faster"
        )
    residual = float(np.linalg.norm(np.asarray(aircraft.dynamics(x, u))))
    return OperatingPoint(state=x, input=u, residual_norm=residual, airspeed=V, gamma=gamma)


# --------------------------------------------------------------------------- the trim sweep
TRIM_SWEEP_AIRSPEEDS = 281
"""Airspeeds of the trim sweep over the envelope (every 0.125 m/s for the default 5–40 m/s)."""


def _sweep_speeds(aircraft: Aircraft, n: int) -> np.ndarray:
    lo, hi = aircraft.V_range
    return np.linspace(lo, hi, check.integer(n, "airspeeds", lo=3, hi=100_000))


def _continued(aircraft: Aircraft, V, value: float, mode: int, z0, tol: float):
    """The steady-flight root at each airspeed of ``V`` (``mode`` 0: at γ = ``value``, unknowns
    α, C_T, δe; ``mode`` 1: at C_T = ``value``, unknowns α, γ, δe), continued in V from the
    middle of the sweep outwards (each root the start of the next). Returns ``(Z (n, 3), ok (n,))``."""
    n = len(V)
    Z, ok = np.full((n, 3), np.nan), np.zeros(n, bool)
    mid = n // 2
    for order in (range(mid, n), range(mid - 1, -1, -1)):
        z = np.asarray(z0, float) if order.start == mid else Z[mid]
        if not np.all(np.isfinite(z)):
            z = np.asarray(z0, float)
        for i in order:
            g, ct = (value, 0.0) if mode == 0 else (0.0, value)
            zi, _, good = _solve(aircraft, z, V[i], g, ct, mode, tol)
            if not good:  # a fresh start before giving this airspeed up
                zi, _, good = _solve(aircraft, z0, V[i], g, ct, mode, tol)
            if good:
                Z[i], ok[i], z = zi, True, zi
    return Z, ok


def _between_samples(V, e) -> float:
    """How far the least of a smooth ``e(V)`` may lie below the straight line between two
    neighbouring samples: h²/8 · max|e''|, e'' from the sweep's second differences, doubled."""
    if len(V) < 3:
        return float("inf")
    h = float(V[1] - V[0])
    d2 = np.abs(np.diff(e, 2)) / h**2
    return 2.0 * h * h / 8.0 * float(np.max(d2))


@dataclass(frozen=True, eq=False, repr=False)
class SteadyGammaRange(ShortRepr):
    """The flight-path angles of steady flight over the envelope's airspeeds, by a trim sweep.

    Attributes
    ----------
    lower, upper : float
        The steepest descent (at C_T = its lower limit) and climb (at its upper limit) over the
        sweep, refined by a bounded scalar search next to the extreme sample, rad; ∓inf where
        the C_T limit is infinite or a sweep solve did not converge.
    V_lower, V_upper : float
        Where they are reached, m/s (nan where unbounded).
    CT_range, V_range : (float, float)
    airspeeds : int
        Airspeeds in the sweep.
    """

    lower: float
    upper: float
    V_lower: float
    V_upper: float
    CT_range: tuple
    V_range: tuple
    airspeeds: int


def steady_gamma_range(aircraft: Aircraft, *, airspeeds: int = TRIM_SWEEP_AIRSPEEDS, tol: float = 1e-10):
    """The γ range of steady flight with C_T at its limits, over ``airspeeds`` evenly spaced
    airspeeds of the envelope: at each, the γ that C_T = lower limit (upper limit) flies (the
    elevator and α free), continued in V; the extreme refined between its neighbours by
    scipy's bounded scalar minimisation. Numerical evidence from a sweep, not a bound: see
    :func:`no_steady_flight` for the claim made from it."""
    import scipy.optimize

    aircraft_arg(aircraft)
    V = _sweep_speeds(aircraft, airspeeds)
    tol = check.positive(tol, "tol")
    ct_lo, ct_hi = aircraft.input_lower[0], aircraft.input_upper[0]
    out = {}
    for key, ct, sign in (("lower", ct_lo, 1.0), ("upper", ct_hi, -1.0)):
        if not np.isfinite(ct):
            out[key] = (-sign * np.inf, float("nan"))
            continue
        guess = aircraft.model.trim_guess
        Z, ok = _continued(aircraft, V, ct, 1, [max(guess[0], 0.02), 0.0, guess[2]], tol)
        if not ok.all():
            out[key] = (-sign * np.inf, float("nan"))
            continue
        g = Z[:, 1]
        i = int(np.argmin(sign * g))
        best = (float(g[i]), float(V[i]))
        lo_i, hi_i = max(i - 1, 0), min(i + 1, len(V) - 1)
        if hi_i > lo_i:

            def fun(v, z0=Z[i], ct=ct, sign=sign):
                zz, _, good = _solve(aircraft, z0, v, 0.0, ct, 1, tol)
                return sign * float(zz[1]) if good else np.inf

            r = scipy.optimize.minimize_scalar(fun, bounds=(V[lo_i], V[hi_i]), method="bounded",
                                               options={"xatol": 1e-6})  # fmt: skip
            if np.isfinite(r.fun) and sign * r.fun < sign * best[0]:
                best = (float(sign * r.fun), float(r.x))
        out[key] = best
    return SteadyGammaRange(
        lower=out["lower"][0],
        upper=out["upper"][0],
        V_lower=out["lower"][1],
        V_upper=out["upper"][1],
        CT_range=(ct_lo, ct_hi),
        V_range=tuple(aircraft.V_range),
        airspeeds=int(airspeeds),
    )


def trim_sweep(
    aircraft: Aircraft, gamma: float, *, airspeeds: int = TRIM_SWEEP_AIRSPEEDS, tol: float = 1e-10
):
    """The trim at ``gamma`` at ``airspeeds`` airspeeds evenly over the envelope, the inputs'
    limits not imposed (the root continued in V from the middle of the sweep). Returns ``(V (n,),
    U (n, 2) [C_T, δe] needed, NaN where the solve did not converge, converged (n,))``."""
    aircraft_arg(aircraft)
    V = _sweep_speeds(aircraft, airspeeds)
    g = float(check.real(gamma, "gamma"))
    guess = aircraft.model.trim_guess
    Z, ok = _continued(aircraft, V, g, 0, [max(guess[0], 0.02), *guess[1:]], check.positive(tol, "tol"))
    return V, Z[:, 1:], ok


@dataclass(frozen=True, eq=False, repr=False)
class SteadyFlightProof(ShortRepr):
    """Why no steady flight at γ exists within the limits anywhere in the envelope's airspeeds
    (:func:`no_steady_flight`).

    Attributes
    ----------
    gamma : float
    message : str
        The claim and how it was computed, in words.
    least_excess : float
        The least, over the sweep, of how far the trim at γ is outside the limits (C_T or
        δe, in their units), less the allowance between samples; > 0.
    range : SteadyGammaRange
    """

    gamma: float
    message: str
    least_excess: float
    range: SteadyGammaRange


def no_steady_flight(
    aircraft: Aircraft, gamma: float, *, airspeeds: int = TRIM_SWEEP_AIRSPEEDS, tol: float = 1e-10
) -> SteadyFlightProof | None:
    """Evidence that no steady flight at ``gamma`` exists with C_T and δe within their limits at
    any airspeed of the envelope, or ``None`` where the sweep shows none.

    Any auxiliary equilibrium x_a is a steady flight (f(x_a, u_a) = 0 gives q = 0, and x_a is a
    trim at (V_a, θ_a − α_a)), so when this holds no controller of any family flies ``gamma``
    with its steady input within the limits at an airspeed of the envelope.

    How it is computed: the trim at (V, ``gamma``) (unknowns α, C_T, δe; the root continued in V)
    at ``airspeeds`` airspeeds evenly over the envelope must need C_T or δe outside its limits
    at every one, by more than the allowance h²/8 · max|e''| (doubled; e the excess, e'' from
    the sweep's second differences) for what may happen between samples. This is numerical
    evidence, not interval arithmetic: it assumes the trim at each (V, γ) is the root the
    continued solve finds (one branch) and that the excess is smooth between samples. α is
    left free (a wider set than the envelope's, so the claim is only weakened by that)."""
    aircraft_arg(aircraft)
    g = float(check.real(gamma, "gamma"))
    if not abs(g) < np.pi / 2:
        return None
    lo, hi = np.asarray(aircraft.input_lower), np.asarray(aircraft.input_upper)
    # a coarse sweep first: one trim within the limits and there is nothing to prove
    _, Uc, okc = trim_sweep(aircraft, g, airspeeds=15, tol=tol)
    if np.any(okc & np.all((Uc >= lo) & (Uc <= hi), axis=1)):
        return None
    V, U, ok = trim_sweep(aircraft, g, airspeeds=airspeeds, tol=tol)
    if not ok.all():
        return None  # an airspeed without a converged trim: no claim about it
    with np.errstate(invalid="ignore"):
        excess = np.max(np.column_stack([lo - U, U - hi]), axis=1)  # > 0: outside a limit
    if not np.all(excess > 0):
        return None
    # the excess is one limit's on a side of γ; the allowance between samples for that one
    allowance = _between_samples(V, excess)
    least = float(excess.min() - allowance)
    if not least > 0:
        return None
    rng = steady_gamma_range(aircraft, airspeeds=airspeeds, tol=tol)
    ct_lo, ct_hi = aircraft.input_lower[0], aircraft.input_upper[0]
    c0, c1 = aircraft.input_symbols[0], aircraft.input_names[1]  # "C_T", "delta_e" on the paper's MAV
    needs = U[:, 0]
    steep = "descent" if needs.max() < ct_lo else "climb" if needs.min() > ct_hi else None
    if steep == "descent" and np.isfinite(rng.lower):
        reach = (
            f"steepest descent reachable gamma = {rng.lower:.5f} rad, at {c0} = {ct_lo:g}, "
            f"V = {rng.V_lower:.3f} m/s"
        )
    elif steep == "climb" and np.isfinite(rng.upper):
        reach = (
            f"steepest climb reachable gamma = {rng.upper:.5f} rad, at {c0} = {ct_hi:g}, "
            f"V = {rng.V_upper:.3f} m/s"
        )
    else:
        reach = (
            f"{c0} needed in [{needs.min():.5g}, {needs.max():.5g}], "
            f"{c1} in [{U[:, 1].min():.4g}, {U[:, 1].max():.4g}]"
        )
    msg = (
        f"ruled out by a trim sweep: no steady flight at gamma = {g:g} rad exists with {c0} in "
        f"[{ct_lo:g}, {ct_hi:g}] and {c1} in [{lo[1]:g}, {hi[1]:g}] "
        f"for V in [{V[0]:g}, {V[-1]:g}] m/s ({reach}), by a "
        f"trim sweep of {len(V)} airspeeds: at every one the trim at this gamma needs an input "
        f"outside its limits, by at least {excess.min():.3g} (less {allowance:.2g} allowed between "
        "samples). Every auxiliary equilibrium is a steady flight, so no controller flies it; this "
        "is numerical evidence from the sweep, not interval arithmetic"
    )
    return SteadyFlightProof(gamma=g, message=msg, least_excess=least, range=rng)
