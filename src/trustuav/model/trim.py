"""Trim: steady flight at a given airspeed and flight-path angle.

Steady means ``f(x, u) = 0`` with ``x = [V, α, γ + α, 0]``: three equations (V̇, α̇, q̇) in
three unknowns (α, CT, δe). They are solved with the exact Jacobian of the model.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .. import _checks as check
from .._numerics import ShortRepr, solve_root
from ..errors import TrimError
from .aircraft import Aircraft, aircraft_arg

__all__ = ["OperatingPoint", "trim"]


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

    z, res, ok = _solve(aircraft, [0.0, 0.02, 0.0], V, gamma, 0.0, 0, tol)
    if not ok:
        raise TrimError(
            f"no trim found at V = {V} m/s, gamma = {gamma} rad (residual {res:.3g}); "
            "the condition may be beyond the aircraft's lift or thrust"
        )
    alpha, CT, de = (float(v) for v in z)
    x = np.array([V, alpha, gamma + alpha, 0.0])
    u = np.array([CT, de])

    ct_lo, ct_hi = aircraft.input_lower[0], aircraft.input_upper[0]
    if CT < ct_lo or CT > ct_hi:
        bound = ct_lo if CT < ct_lo else ct_hi
        zg, _, okg = _solve(aircraft, [alpha, gamma, de], V, 0.0, bound, 1, tol)
        nearest = None
        if okg:
            nearest = {
                "gamma": float(zg[1]),
                "CT": bound,
                "alpha": float(zg[0]),
                "delta_e": float(zg[2]),
            }
        kind = "descent" if CT < ct_lo else "climb"
        reach = "steepest descent" if CT < ct_lo else "steepest climb"
        msg = (
            f"no trim at V = {V} m/s, gamma = {gamma} rad within the thrust limits: it needs "
            f"CT = {CT:.5g}, outside [{ct_lo}, {ct_hi}]. This {kind} is too steep"
        )
        if nearest is not None:
            msg += f"; the {reach} reachable at CT = {bound} is gamma = {nearest['gamma']:.5f} rad"
        raise TrimError(msg, nearest=nearest)
    de_lo, de_hi = aircraft.input_lower[1], aircraft.input_upper[1]
    if not de_lo <= de <= de_hi:
        raise TrimError(
            f"no trim at V = {V} m/s, gamma = {gamma} rad within the elevator limits: it needs "
            f"delta_e = {de:.5g} rad, outside [{de_lo}, {de_hi}] rad",
            nearest={"delta_e": float(np.clip(de, de_lo, de_hi))},
        )
    a_lo, a_hi = aircraft.alpha_range
    if not a_lo <= alpha <= a_hi:
        raise TrimError(
            f"no trim at V = {V} m/s inside the envelope: it needs alpha = {alpha:.5g} rad, "
            f"outside [{a_lo}, {a_hi}] rad; fly faster"
        )
    residual = float(np.linalg.norm(np.asarray(aircraft.dynamics(x, u))))
    return OperatingPoint(state=x, input=u, residual_norm=residual, airspeed=V, gamma=gamma)
