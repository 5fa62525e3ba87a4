"""Beard & McLain's Aerosonde: the longitudinal model of mavsim, as a pure function of data.

The structure is that of Beard & McLain, *Small Unmanned Aircraft: Theory and Practice*
(Princeton 2012, with the 2nd-edition material of BYU MAGICC's ``mavsim_python``): a lift
coefficient blended into flat-plate lift past stall by a sigmoid, a quadratic drag polar in
``C_L0 + C_Lα α``, and McLain's motor/propeller model (battery voltage ``V_max δ_t`` driving a
DC motor that balances the propeller's torque), the thrust along the body x axis through the
centre of gravity. The longitudinal equations are written in wind axes, without wind, for
``x = [V, α, θ, q]`` and ``u = [δ_t, δ_e]``.

Elevator sign: trustuav's, **positive δe pitches the nose up**. mavsim's positive elevator is
trailing edge down (nose down); the δe-derivatives of :class:`AerosondeParams`
(``C_L_delta_e``, ``C_D_delta_e``, ``C_m_delta_e``) are mavsim's with the sign flipped, so
``δe_trustuav = −δe_mavsim`` gives the same forces (drag is linear in δe in mavsim, so its
derivative flips too).
"""

from __future__ import annotations

from typing import NamedTuple

from ._config import jax_module

jax = jax_module()
import jax.numpy as jnp  # noqa: E402

__all__ = ["AerosondeParams", "aero_forces", "dynamics", "lift_coefficient", "propulsion"]


class AerosondeParams(NamedTuple):
    """The Aerosonde's numbers as arrays (SI units, radians, coefficients per radian; rate
    derivatives are per ``c q/(2V)``). Field names follow mavsim's ``aerosonde_parameters.py``.

    ``mass`` (kg), ``Jy`` (kg m², pitch inertia), ``S_wing`` (m²), ``c`` (m, mean chord),
    ``rho`` (kg/m³), ``gravity`` (m/s²), ``e`` (Oswald efficiency), ``AR`` (aspect ratio);
    lift ``C_L_0, C_L_alpha, C_L_q, C_L_delta_e``, sigmoid ``M`` (1/rad) and stall angle
    ``alpha0`` (rad); drag ``C_D_p, C_D_q, C_D_delta_e``; pitching moment ``C_m_0, C_m_alpha,
    C_m_q, C_m_delta_e``; propeller diameter ``D_prop`` (m), motor constants ``KV`` (V s/rad),
    ``KQ`` (N m/A), ``R_motor`` (Ω), no-load current ``i0`` (A), battery voltage ``V_max`` (V),
    propeller torque and thrust coefficients ``C_Q2, C_Q1, C_Q0``, ``C_T2, C_T1, C_T0`` (in the
    advance ratio ``J``). The δe-derivatives are in trustuav's sign (positive δe nose up).
    ``u_lo``, ``u_hi`` are the input limits on ``[δ_t, δ_e]``; ``V_range``, ``alpha_range`` the
    envelope.
    """

    mass: object
    Jy: object
    S_wing: object
    c: object
    rho: object
    gravity: object
    e: object
    AR: object
    C_L_0: object
    C_L_alpha: object
    C_L_q: object
    C_L_delta_e: object
    C_D_p: object
    C_D_q: object
    C_D_delta_e: object
    C_m_0: object
    C_m_alpha: object
    C_m_q: object
    C_m_delta_e: object
    M: object
    alpha0: object
    D_prop: object
    KV: object
    KQ: object
    R_motor: object
    i0: object
    V_max: object
    C_Q2: object
    C_Q1: object
    C_Q0: object
    C_T2: object
    C_T1: object
    C_T0: object
    u_lo: object
    u_hi: object
    V_range: object
    alpha_range: object


def lift_coefficient(p: AerosondeParams, alpha):
    """``C_L(α) = (1 − σ)(C_L0 + C_Lα α) + σ · 2 sin α |sin α| cos α`` (book eq. 4.9), with

    ``σ(α) = [1 + e^{−M(α−α0)} + e^{M(α+α0)}] / ([1 + e^{−M(α−α0)}][1 + e^{M(α+α0)}])``
    (eq. 4.10), evaluated as ``σ = 1 − s(M(α0 − α)) s(M(α0 + α))`` with the logistic
    ``s(z) = 1/(1 + e^{−z})``, the same function without overflow; ``2 sign(α) sin²α cos α`` is
    written ``2 sin α |sin α| cos α`` (continuously differentiable).
    """
    sigma = 1.0 - jax.nn.sigmoid(p.M * (p.alpha0 - alpha)) * jax.nn.sigmoid(p.M * (p.alpha0 + alpha))
    s = jnp.sin(alpha)
    flat_plate = 2.0 * s * jnp.abs(s) * jnp.cos(alpha)
    return (1.0 - sigma) * (p.C_L_0 + p.C_L_alpha * alpha) + sigma * flat_plate


def aero_forces(p: AerosondeParams, V, alpha, q, delta_e):
    """Lift, drag and pitching moment ``(L, D, M_y)`` (N, N, N m), with ``q̄ = ½ρV²``::

        L   = q̄S (C_L(α) + C_Lq c q/(2V) + C_Lδe δe)
        D   = q̄S (C_D(α) + C_Dq c q/(2V) + C_Dδe δe),  C_D(α) = C_Dp + (C_L0 + C_Lα α)²/(π e AR)
        M_y = q̄Sc (C_m0 + C_mα α + C_mq c q/(2V) + C_mδe δe)

    ``C_L(α)`` as in :func:`lift_coefficient`; the drag polar is book eq. 4.11 (mavsim's
    "quadratic" drag), δe in trustuav's sign (positive nose up).
    """
    qbar_S = 0.5 * p.rho * V**2 * p.S_wing
    rate = p.c * q / (2.0 * V)
    CD = p.C_D_p + (p.C_L_0 + p.C_L_alpha * alpha) ** 2 / (jnp.pi * p.e * p.AR)
    lift = qbar_S * (lift_coefficient(p, alpha) + p.C_L_q * rate + p.C_L_delta_e * delta_e)
    drag = qbar_S * (CD + p.C_D_q * rate + p.C_D_delta_e * delta_e)
    moment = qbar_S * p.c * (p.C_m_0 + p.C_m_alpha * alpha + p.C_m_q * rate + p.C_m_delta_e * delta_e)
    return lift, drag, moment


def propulsion(p: AerosondeParams, V, delta_t):
    """Propeller thrust and torque ``(T, Q)`` (N, N m) at airspeed ``V`` and throttle ``δ_t``.

    McLain's model: the motor, driven by ``V_in = V_max δ_t``, turns at the speed ``Ω`` (rad/s)
    at which its torque ``KQ ((V_in − KV Ω)/R − i0)`` equals the propeller's, the positive root
    of ``a Ω² + b Ω + c = 0`` with ::

        a = ρ D⁵ C_Q0 / (2π)²
        b = ρ D⁴ C_Q1 V / (2π) + KQ KV / R
        c = ρ D³ C_Q2 V² − KQ V_in / R + KQ i0
        Ω = (−b + √(b² − 4ac)) / (2a)        (evaluated as −2c / (b + √(b² − 4ac)))

    and, with ``n = Ω/(2π)``, ``J = V/(n D)``, ``C_T = C_T2 J² + C_T1 J + C_T0`` (``C_Q`` alike),
    ``T = ρ n² D⁴ C_T``, ``Q = ρ n² D⁵ C_Q``, expanded in ``n`` and ``V`` so that nothing is
    divided by ``Ω``: ``T = ρ (D⁴ C_T0 n² + D³ C_T1 V n + D² C_T2 V²)``,
    ``Q = ρ (D⁵ C_Q0 n² + D⁴ C_Q1 V n + D³ C_Q2 V²)``. The thrust is negative (windmilling) at
    low throttle: ``T(25 m/s, 0.5) = −12.4 N``.
    """
    D, rho = p.D_prop, p.rho
    two_pi = 2.0 * jnp.pi
    v_in = p.V_max * delta_t
    a = rho * D**5 * p.C_Q0 / two_pi**2
    b = rho * D**4 * p.C_Q1 * V / two_pi + p.KQ * p.KV / p.R_motor
    c = rho * D**3 * p.C_Q2 * V**2 - p.KQ * v_in / p.R_motor + p.KQ * p.i0
    omega = -2.0 * c / (b + jnp.sqrt(b**2 - 4.0 * a * c))
    n = omega / two_pi
    thrust = rho * (D**4 * p.C_T0 * n**2 + D**3 * p.C_T1 * V * n + D**2 * p.C_T2 * V**2)
    torque = rho * (D**5 * p.C_Q0 * n**2 + D**4 * p.C_Q1 * V * n + D**3 * p.C_Q2 * V**2)
    return thrust, torque


def dynamics(p: AerosondeParams, x, u):
    """``ẋ = f(x, u)`` for ``x = [V, α, θ, q]``, ``u = [δ_t, δ_e]`` (δe positive nose up).

    Wind-axis longitudinal equations, no wind, thrust ``T`` along the body x axis through the
    centre of gravity, ``γ = θ − α``, ``L, D, M_y`` from :func:`aero_forces` and ``T`` from
    :func:`propulsion`::

        V̇ = (T cos α − D)/m − g sin γ
        α̇ = q − (L + T sin α)/(m V) + (g/V) cos γ
        θ̇ = q
        q̇ = M_y / J_y

    These are mavsim's body-axis equations ``u̇ = −q w + f_x/m``, ``ẇ = q u + f_z/m`` with
    ``f_x = T − D cos α + L sin α − m g sin θ``, ``f_z = −D sin α − L cos α + m g cos θ``, in
    ``V = √(u² + w²)``, ``α = atan2(w, u)``.
    """
    V, alpha, theta, q = x[0], x[1], x[2], x[3]
    delta_t, delta_e = u[0], u[1]
    lift, drag, moment = aero_forces(p, V, alpha, q, delta_e)
    thrust, _ = propulsion(p, V, delta_t)
    m, g = p.mass, p.gravity
    gamma = theta - alpha
    V_dot = (thrust * jnp.cos(alpha) - drag) / m - g * jnp.sin(gamma)
    alpha_dot = q - (lift + thrust * jnp.sin(alpha)) / (m * V) + g / V * jnp.cos(gamma)
    q_dot = moment / p.Jy
    return jnp.stack([V_dot, alpha_dot, q, q_dot])
