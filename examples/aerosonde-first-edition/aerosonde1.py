"""A third model structure, written as a user would: Beard & McLain's Aerosonde with the
book's first-edition (2012) propulsion, ``T = ½ ρ S_prop C_prop ((k_motor δt)² − V²)``.

The aerodynamics are those of the shipped ``aerosonde`` structure (a lift curve blended to a
flat plate past stall, quadratic drag); the parameters are the first edition's Appendix E
(randybeard/mavsim_template_files @ 4b71690, ``mavsim_python/parameters/aerosonde_parameters.py``).
Elevator in trustuav's sign: positive pitches the nose up (the book's C_m_δe = −0.5 and
C_L_δe = −0.36 become +0.5 and +0.36).

Use it from an aircraft file (``structure = "aerosonde1:model"``, with this folder on
``PYTHONPATH``), or in Python: ``import aerosonde1; tu.trim(aerosonde1.model, 25.0)``.
"""

import jax.numpy as jnp

import trustuav as tu


def dynamics(p, x, u):
    """``[V̇, α̇, θ̇, q̇]`` for ``x = [V, α, θ, q]``, ``u = [δt, δe]``; ``p`` a dict of arrays."""
    V, alpha, theta, q = x[0], x[1], x[2], x[3]
    dt, de = u[0], u[1]
    qbar_S = 0.5 * p["rho"] * V**2 * p["S_wing"]
    # lift: linear, blended by a sigmoid into a flat plate past the stall angle alpha0
    e_minus = jnp.exp(-p["M"] * (alpha - p["alpha0"]))
    e_plus = jnp.exp(p["M"] * (alpha + p["alpha0"]))
    sigma = (1.0 + e_minus + e_plus) / ((1.0 + e_minus) * (1.0 + e_plus))
    linear = p["C_L_0"] + p["C_L_alpha"] * alpha
    plate = 2.0 * jnp.sin(alpha) * jnp.abs(jnp.sin(alpha)) * jnp.cos(alpha)
    rate = p["c"] * q / (2.0 * V)
    CL = (1.0 - sigma) * linear + sigma * plate + p["C_L_q"] * rate + p["C_L_delta_e"] * de
    CD = p["C_D_p"] + linear**2 / (jnp.pi * p["e"] * p["AR"]) + p["C_D_q"] * rate + p["C_D_delta_e"] * de
    Cm = p["C_m_0"] + p["C_m_alpha"] * alpha + p["C_m_q"] * rate + p["C_m_delta_e"] * de
    # first-edition propulsion: thrust along the body x axis, no torque
    T = 0.5 * p["rho"] * p["S_prop"] * p["C_prop"] * ((p["k_motor"] * dt) ** 2 - V**2)
    m, g = p["mass"], p["gravity"]
    gamma = theta - alpha
    V_dot = (T * jnp.cos(alpha) - qbar_S * CD) / m - g * jnp.sin(gamma)
    alpha_dot = q - (qbar_S * CL + T * jnp.sin(alpha)) / (m * V) + g / V * jnp.cos(gamma)
    q_dot = qbar_S * p["c"] * Cm / p["Jy"]
    return jnp.stack([V_dot, alpha_dot, q, q_dot])


PARAMETERS = {
    "mass": 13.5, "Jy": 1.135, "S_wing": 0.55, "c": 0.18994, "rho": 1.2682, "gravity": 9.8,
    "e": 0.9, "AR": 2.8956**2 / 0.55,
    "C_L_0": 0.28, "C_L_alpha": 3.45, "C_L_q": 0.0, "C_L_delta_e": 0.36,
    "C_D_p": 0.0437, "C_D_q": 0.0, "C_D_delta_e": 0.0,
    "C_m_0": -0.02338, "C_m_alpha": -0.38, "C_m_q": -3.6, "C_m_delta_e": 0.5,
    "M": 50.0, "alpha0": 0.4712,
    "S_prop": 0.2027, "C_prop": 1.0, "k_motor": 80.0,
}  # fmt: skip

UNITS = {"mass": "kg", "Jy": "kg m^2", "S_wing": "m^2", "c": "m", "rho": "kg/m^3", "gravity": "m/s^2",
         "alpha0": "rad", "S_prop": "m^2", "k_motor": "m/s"}  # fmt: skip

model = tu.Model.from_function(
    dynamics,
    PARAMETERS,
    inputs=("delta_t", "delta_e"),
    symbols=("δt", "δe"),
    limits={"delta_t": (0.0, 1.0), "delta_e": (-0.7853981634, 0.7853981634)},
    envelope={"V": (10.0, 40.0), "alpha": (-0.3, 0.3)},
    units=UNITS,
    positive=("mass", "Jy", "S_wing", "c", "rho", "gravity", "e", "AR", "S_prop", "C_prop", "k_motor"),
    trim_guess=(0.05, 0.5, 0.0),
    name="aerosonde-first-edition",
    description="Aerosonde, Beard & McLain 1st edition (2012) propulsion, written with Model.from_function",
)
