"""The model as pure functions of data: ``dynamics(params, x, u)`` and the closed loop.

The aircraft's numbers are a pytree of arrays (:class:`AircraftParams`), and a controller is a
pytree of arrays (:class:`Gains`), so a new aircraft of the same structure or a new gain is new
data for the same compiled program, never a new compilation. These are the only definitions
of the equations of motion and of the control law in trustuav.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from ._config import jax_module

jax = jax_module()
import jax.numpy as jnp  # noqa: E402

__all__ = [
    "POLAR_LEN",
    "AircraftParams",
    "Gains",
    "closed_loop",
    "command_range",
    "control_law",
    "dynamics",
    "kinematics",
    "langelaan_dynamics",
    "margins",
    "register_structure",
]

POLAR_LEN = 8
"""Drag-polar coefficients are padded with leading zeros to this length (a fixed shape)."""


class AircraftParams(NamedTuple):
    """An aircraft's numbers as arrays (SI units, radians; see :class:`trustuav.Aircraft`).

    ``drag_polar`` has shape (POLAR_LEN,), highest power first; ``u_lo``, ``u_hi`` are the
    input limits on ``[CT, delta_e]``; ``V_range``, ``alpha_range`` the envelope.
    """

    mass: object
    wing_area: object
    chord: object
    Iyy: object
    rho: object
    g: object
    CL0: object
    CL_alpha: object
    CL_alphadot: object
    CL_q: object
    CL_de: object
    CD_de: object
    Cm0: object
    Cm_alpha: object
    Cm_q: object
    Cm_de: object
    drag_polar: object
    u_lo: object
    u_hi: object
    V_range: object
    alpha_range: object


class Gains(NamedTuple):
    """A state-feedback controller as arrays: ``u = u_ref − G (x − x_ref)``.

    ``A0 = A − B G`` and ``P`` (``A0ᵀP + P A0 = −I``) travel with it for the monitoring terms.
    Shapes (unbatched): G (2, 4), x_ref (4,), u_ref (2,), A0 (4, 4), P (4, 4).
    """

    G: object
    x_ref: object
    u_ref: object
    A0: object
    P: object


def control_law(gains, x):
    """``u = u_ref − G (x − x_ref)`` (paper eq. 8), for numpy or jax arrays; ``x`` of shape
    (4,) or (N, 4) gives ``u`` of shape (2,) or (N, 2)."""
    return gains.u_ref - (x - gains.x_ref) @ gains.G.T


def command_range(gains, xc, M, r):
    """The commands over the parallelotope ``xc + M s``, ``|s| ≤ r``: centre and half-widths,
    ``(control_law(gains, xc), |G M| r)``. The commands are affine in the state, so the range is
    exact (an interval hull of the states first would widen it). numpy or jax; ``xc`` (..., 4),
    ``M`` (..., 4, k) and ``r`` (k,) broadcast as ``@`` does."""
    return control_law(gains, xc), abs(gains.G @ M) @ r


_STRUCTURES: dict = {}
"""The dynamics of each model structure, keyed by the type of its parameter pytree."""


def register_structure(params_type, fn) -> None:
    """Make ``fn(p, x, u)`` the dynamics of parameter pytrees of type ``params_type``.

    ``params_type`` is a NamedTuple whose last four fields are ``u_lo, u_hi, V_range,
    alpha_range`` (every structure's limits and envelope). The type is part of every compiled
    program's input structure, so one program is traced per structure, and a new aircraft of a
    structure already compiled is new data for it."""
    if tuple(params_type._fields[-4:]) != ("u_lo", "u_hi", "V_range", "alpha_range"):
        raise TypeError(f"{params_type.__name__}'s last four fields must be u_lo, u_hi, V_range, alpha_range")
    _STRUCTURES[params_type] = fn


def dynamics(p, x, u):
    """``ẋ = f(x, u)`` for ``x = [V, α, θ, q]`` and the structure's two inputs: the function
    registered for ``type(p)`` (:func:`register_structure`), chosen when the program is
    traced."""
    try:
        fn = _STRUCTURES[type(p)]
    except KeyError:
        raise TypeError(
            f"no model structure is registered for parameters of type {type(p).__name__}"
        ) from None
    return fn(p, x, u)


def langelaan_dynamics(p: AircraftParams, x, u):
    """``ẋ = f(x, u)`` for ``x = [V, α, θ, q]``, ``u = [CT, δe]`` (paper eq. 6).

    With ``q̄ = ½ρV²``, ``C_L = C_L0 + C_Lα α``, ``C_D = polyval(drag_polar, C_L)``,
    ``k = 1 + (ρSc/4m) C_Lα̇`` and ``γ = θ − α``::

        V̇ = (q̄S/m)(CT cos α − C_D + C_Dδe δe) − g sin γ
        α̇ = [q − (q̄S/(mV)) C_L − (ρSc/4m) C_Lq q + (g/V) cos γ]/k − (q̄S/(kmV))(CT sin α + C_Lδe δe)
        θ̇ = q
        q̇ = (q̄Sc/I_yy)(C_m0 + C_mα α + (c/2V) C_mq q + C_mδe δe)
    """
    V, alpha, theta, q = x[0], x[1], x[2], x[3]
    CT, de = u[0], u[1]
    m, S, c = p.mass, p.wing_area, p.chord
    qbar = 0.5 * p.rho * V**2
    CL = p.CL0 + p.CL_alpha * alpha
    CD = jnp.polyval(p.drag_polar, CL)
    rate = p.rho * S * c / (4.0 * m)
    k = 1.0 + rate * p.CL_alphadot
    gamma = theta - alpha
    V_dot = qbar * S / m * (CT * jnp.cos(alpha) - CD + p.CD_de * de) - p.g * jnp.sin(gamma)
    alpha_dot = (q - qbar * S / (m * V) * CL - rate * p.CL_q * q + p.g / V * jnp.cos(gamma)) / k - (
        qbar * S / (k * m * V)
    ) * (CT * jnp.sin(alpha) + p.CL_de * de)
    q_dot = qbar * S * c / p.Iyy * (p.Cm0 + p.Cm_alpha * alpha + c / (2.0 * V) * p.Cm_q * q + p.Cm_de * de)
    return jnp.stack([V_dot, alpha_dot, q, q_dot])


register_structure(AircraftParams, langelaan_dynamics)


def kinematics(x):
    """Position rates ``[Ẋ, ḣ] = V [cos γ, sin γ]``, γ = θ − α, h the altitude (up)."""
    gamma = x[2] - x[1]
    return jnp.stack([x[0] * jnp.cos(gamma), x[0] * jnp.sin(gamma)])


def closed_loop(p: AircraftParams, gains: Gains, x):
    """``f_G(x) = f(x, u_ref − G (x − x_ref))`` (paper eq. 9), unsaturated."""
    return dynamics(p, x, control_law(gains, x))


def margins(p: AircraftParams, x, x_lo, x_hi):
    """Distances inside each bound, all positive inside: ``[V − V_lo, V_hi − V, α − α_lo,
    α_hi − α, x − x_lo (4), x_hi − x (4)]``, the envelope first, then the run's own bounds."""
    env = jnp.stack(
        [x[0] - p.V_range[0], p.V_range[1] - x[0], x[1] - p.alpha_range[0], p.alpha_range[1] - x[1]]
    )
    return jnp.concatenate([env, x - x_lo, x_hi - x])


def params_from_numbers(numbers: dict, drag_polar, u_lo, u_hi, V_range, alpha_range) -> AircraftParams:
    """Build :class:`AircraftParams` (numpy float64 leaves) from plain numbers."""
    poly = np.zeros(POLAR_LEN)
    dp = np.asarray(drag_polar, float)
    poly[POLAR_LEN - dp.size :] = dp
    f = lambda v: np.asarray(v, dtype=float)  # noqa: E731
    return AircraftParams(
        **{k: f(numbers[k]) for k in AircraftParams._fields[:16]},
        drag_polar=poly,
        u_lo=f(u_lo),
        u_hi=f(u_hi),
        V_range=f(V_range),
        alpha_range=f(alpha_range),
    )


def _builtin_structures() -> None:
    """The structures shipped with trustuav besides the paper's (each in its own module)."""
    from ._aerosonde import AerosondeParams
    from ._aerosonde import dynamics as aerosonde_dynamics

    register_structure(AerosondeParams, aerosonde_dynamics)


_builtin_structures()
