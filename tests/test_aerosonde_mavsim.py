"""The Aerosonde model (trustuav.engine._aerosonde) against the check values published with mavsim.

The published values are printed in comments at the end of two scripts of the public repository
byu-magicc/mavsim_public, both at commit 004e1b0107ae01ed5ca1edf9c8e27f43eeca7861 (2024-01-29,
the last commit touching chap4_check.py; chap5_check.py is unchanged since a702b75, 2024-01-16):

- ``mavsim_python/launch_files/chap04/chap4_check.py``: propeller thrust/torque, body-axis forces
  and moments and state derivatives at given states and inputs;
- ``mavsim_python/launch_files/chap05/chap5_check.py``: a trim at V_a = 25 m/s, level flight, and
  its linear model ``A_lon``, ``B_lon`` (state ``[u, w, q, θ, h]``, inputs ``[δe, δt]``) built by
  forward differences with step 0.01.

They were generated with the parameter set of ``mavsim_python/parameters/aerosonde_parameters.py``
current from 93396471 (2023-02-01) to 1ec745d (2025-02-05), e.g. @ 5a55fc6 (2023-07-13), which is
src/trustuav/data/aerosonde.toml. The repository holds the exercise templates only (``##### TODO``);
the authors' solution code that printed the values is not public. Where a detail of that code
matters (gravity, the Euler-angle rate, the finite-difference steps), the test states it and
follows the common BYU solution (the ``f_euler`` with ``dTheta_dquat`` found in many course copies).

mavsim's elevator is positive trailing edge down (nose down); trustuav's is positive nose up:
``δe_trustuav = −δe_mavsim`` throughout.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from scipy.optimize import root

import trustuav
from trustuav.engine._aerosonde import AerosondeParams, aero_forces, dynamics, propulsion
from trustuav.engine._config import jax_module

jax = jax_module()
import jax.numpy as jnp  # noqa: E402

TOML = Path(trustuav.__file__).parent / "data" / "aerosonde.toml"

# ------------------------------------------------------------------------------------------------
# Published check values: byu-magicc/mavsim_public @ 004e1b0107ae01ed5ca1edf9c8e27f43eeca7861
# mavsim_python/launch_files/chap04/chap4_check.py (the comments at its end).
#
# The script never calls _update_velocity_data before its first two cases, so both use the
# airspeed and angle of attack the constructor computed from the initial state (u0 = 25 m/s,
# w0 = 0): Va = 25, alpha = 0, although case 2 sets a new state; its pitch rate q = 0.168736005 is
# read from that new state. The third case ("w/Wind") updates Va, alpha and prints them.
# fx, fz include gravity, m g R(e)ᵀ e_z, with mavsim's quaternion_to_rotation, which divides R by
# det(R) (the case-2 quaternion has |e|² = 1 + 7.7e-10; without that division fz is off by 2e-7).
# Elevator in mavsim's sign.
MAVSIM_REPO = "byu-magicc/mavsim_public"
CHECK_COMMIT = "004e1b0107ae01ed5ca1edf9c8e27f43eeca7861"
_Q_CASE2 = (9.38688796e-01, 2.47421558e-01, 6.56821468e-02, 2.30936730e-01)
CHAP4_CASES = {
    "case 1": dict(
        Va=25.0, alpha=0.0, q=0.0, delta_e=-0.2, delta_t=0.5, quat=(1.0, 0.0, 0.0, 0.0),
        T_p=-12.43072534597213, Q_p=-0.49879620097737787,
        fx=-12.109717001006562, fz=63.44373750624077, My=8.75643373378125,
    ),
    "case 2": dict(
        Va=25.0, alpha=0.0, q=1.68736005e-01, delta_e=-0.15705144, delta_t=1.0, quat=_Q_CASE2,
        T_p=37.7794805541605, Q_p=1.8098467397878482,
        fx=36.99938467421735, fz=46.97294443218653, My=5.982053219886495,
    ),
    "case w/wind": dict(
        Va=27.39323489287441, alpha=0.05259649205640062, q=1.68736005e-01, delta_e=-0.15705144,
        delta_t=1.0, quat=_Q_CASE2,
        T_p=31.31315544701058, Q_p=1.58778287798956,
        fx=36.22803068339798, fz=-39.39246596662818, My=0.1249623335264915,
    ),
}  # fmt: skip
# State derivatives, case 1 (state u = 25, all else 0: V = 25, alpha = theta = q = 0).
CHAP4_CASE1_XDOT = dict(u_dot=-1.1008833637278692, w_dot=5.767612500567343, q_dot=7.714919589234582)

# byu-magicc/mavsim_public @ 004e1b0107ae01ed5ca1edf9c8e27f43eeca7861
# mavsim_python/launch_files/chap05/chap5_check.py: its trim_state (u, w, quaternion) and
# trim_input (mavsim's elevator sign), the trim it prints, A_lon, B_lon, and f_euler_ at the trim.
CHAP5_TRIM_U, CHAP5_TRIM_W = 24.968743, 1.249755
CHAP5_TRIM_QUAT = (0.999687, 0.0, 0.025003, 0.0)
CHAP5_TRIM_DELTA_E, CHAP5_TRIM_DELTA_T = -0.124778, 0.676752
CHAP5_VA_TRIM = 25.000000291201477
CHAP5_ALPHA_TRIM = 0.05001104395214544
CHAP5_THETA_TRIM = 0.05001119284259128
CHAP5_A_LON = np.array(
    [
        [-0.20676658, 0.50039026, -1.21983882, -9.79511927, -0.0],
        [-0.56064206, -4.46393561, 24.37105023, -0.53938541, -0.0],
        [0.19993539, -3.99297865, -5.29473836, 0.0, -0.0],
        [0.0, 0.0, 0.99997406, 0.0, -0.0],
        [0.04999035, -0.9987497, -0.0, 24.99958361, 0.0],
    ]
)
CHAP5_B_LON = np.array(
    [
        [-0.13840016, 8.20722086],
        [-2.58618345, 0.0],
        [-36.11239041, 0.0],
        [0.0, 0.0],
        [-0.0, -0.0],
    ]
)
# f_euler_ at the trim, entries u, w, q of the 12-state Euler vector and h = −p_d.
CHAP5_F_TRIM = dict(u_dot=-5.12768098e-04, w_dot=9.98742522e-03, q_dot=-1.47473075e-06, h_dot=3.72226119e-06)
# Transfer-function coefficients at Va_trim (a_theta3 in mavsim's elevator sign) and the forward
# differences (step 0.01) of the thrust dT_dVa_, dT_ddelta_t_ at (mav._Va, throttle), first at the
# trim, then in the "Second Case". There the script sets mav._Va = 22.4, but f_euler (called by
# df_dx, df_du before dT_dVa) runs _update_velocity_data, so mav._Va is the airspeed of the case's
# state, |(u, v, w)| = |(27.3465947, 0.619628233, 1.42257772)| = 27.3906 m/s: the printed values
# match it to 2e-12 (and are 14 % off at 22.4 m/s).
CHAP5_A_THETA = (5.294738359662443, 99.94742395724161, -36.11239040790846)
_VA_CASE2 = float(np.linalg.norm([2.73465947e01, 6.19628233e-01, 1.42257772e00]))
CHAP5_DT = {
    (CHAP5_VA_TRIM, CHAP5_TRIM_DELTA_T): (-2.3521982958853327, 90.27942950194785),
    (_VA_CASE2, 0.5): (-2.3737948095355677, 60.69183591548715),
}
FD_STEP = 0.01  # compute_models.py: df_dx, df_du, dT_dVa, dT_ddelta_t all use `eps = 0.01`
QUAT_STEP = 0.001  # the solution's f_euler: dTheta_dquat by normalised forward differences


# ------------------------------------------------------------------------------------------------
def load_params(path: Path = TOML) -> AerosondeParams:
    """AerosondeParams from the shipped aircraft file, by trustuav's loader."""
    import trustuav as tu

    ac = tu.load_aircraft(path)
    assert ac.model.name == "aerosonde" and type(ac.params) is AerosondeParams
    return ac.params


P = load_params()
F = jax.jit(lambda x, u: dynamics(P, x, u))
JAC = jax.jit(jax.jacfwd(lambda x, u: dynamics(P, x, u), argnums=(0, 1)))


def steady(V, *, gamma=None, delta_t=None):
    """Steady wings-level flight at airspeed V (q = 0): solve V̇ = α̇ = q̇ = 0 for α, δe and either
    δt (γ given) or γ (δt given). Returns (alpha, gamma, delta_t, delta_e), δe in trustuav's sign."""

    def unpack(z):
        a, free, de = z
        return (a, gamma, free, de) if delta_t is None else (a, free, delta_t, de)

    def res(z):
        a, g, dt, de = unpack(z)
        xdot = F(jnp.array([V, a, a + g, 0.0]), jnp.array([dt, de]))
        return np.asarray(xdot)[[0, 1, 3]]

    sol = root(res, [0.05, 0.6 if delta_t is None else 0.0, 0.1], method="hybr", tol=1e-14)
    # at this tolerance hybr may stop with "no further improvement" at a converged point
    assert np.max(np.abs(res(sol.x))) < 1e-12, sol.message
    return unpack(sol.x)


def body_forces(c):
    """mavsim's (fx, fz, My) at a chap4 case from trustuav's L, D, T, M_y (gravity included)."""
    Va, al = c["Va"], c["alpha"]
    lift, drag, My = (float(v) for v in aero_forces(P, Va, al, c["q"], -c["delta_e"]))
    T = float(propulsion(P, Va, c["delta_t"])[0])
    e0, e1, e2, e3 = c["quat"]
    R = np.array(  # mavsim tools/rotations.py quaternion_to_rotation (body to inertial), / det(R)
        [
            [e1**2 + e0**2 - e2**2 - e3**2, 2 * (e1 * e2 - e3 * e0), 2 * (e1 * e3 + e2 * e0)],
            [2 * (e1 * e2 + e3 * e0), e2**2 + e0**2 - e1**2 - e3**2, 2 * (e2 * e3 - e1 * e0)],
            [2 * (e1 * e3 - e2 * e0), 2 * (e2 * e3 + e1 * e0), e3**2 + e0**2 - e1**2 - e2**2],
        ]
    )
    fg = (R / np.linalg.det(R)).T @ np.array([0.0, 0.0, float(P.mass * P.gravity)])
    fx = T - drag * np.cos(al) + lift * np.sin(al) + fg[0]
    fz = -drag * np.sin(al) - lift * np.cos(al) + fg[2]
    return fx, fz, My


# mavsim's Euler-state model, written with trustuav's dynamics: state [u, w, q, θ, h], inputs
# [δe (mavsim sign), δt], wings level (φ = ψ = p = r = v = 0).
def _theta_of(e):
    """θ from a quaternion (the corrected quaternion_to_euler; the template's formula at 004e1b0,
    −π/2 + atan2(√(1+s), √(1−s)), lacks the factor 2 and cannot have printed theta_trim)."""
    s = 2.0 * (e[0] * e[2] - e[1] * e[3])
    return -np.pi / 2.0 + 2.0 * np.arctan2(np.sqrt(1.0 + s), np.sqrt(1.0 - s))


def _quat(theta):
    return np.array([np.cos(theta / 2.0), 0.0, np.sin(theta / 2.0), 0.0])


def _theta_rate(theta, q):
    """mavsim's θ̇: dΘ/de · ė, with dΘ/de by forward differences of step 0.001 of the normalised
    quaternion and ė = ½ Ω(p, q, r) e. It is q · 0.99997406 at the trim, not q: the source of
    A_lon[3, 2] = 0.99997406."""
    e = _quat(theta)
    dtheta = np.empty(4)
    for j in range(4):
        ej = e.copy()
        ej[j] += QUAT_STEP
        dtheta[j] = (_theta_of(ej / np.linalg.norm(ej)) - theta) / QUAT_STEP
    e_dot = 0.5 * q * np.array([-e[2], 0.0, e[0], 0.0])
    return dtheta @ e_dot


def f_mavsim(x5, u2):
    """[u̇, ẇ, q̇, θ̇, ḣ] of trustuav's model at mavsim's [u, w, q, θ, h], [δe_mavsim, δt]:
    u̇ = V̇ cos α − V α̇ sin α, ẇ = V̇ sin α + V α̇ cos α, ḣ = V sin(θ − α)."""
    u, w, q, theta, _ = x5
    V, al = np.hypot(u, w), np.arctan2(w, u)
    V_dot, al_dot, _, q_dot = np.asarray(F(jnp.array([V, al, theta, q]), jnp.array([u2[1], -u2[0]])))
    return np.array(
        [
            V_dot * np.cos(al) - V * al_dot * np.sin(al),
            V_dot * np.sin(al) + V * al_dot * np.cos(al),
            q_dot,
            _theta_rate(theta, q),
            V * np.sin(theta - al),
        ]
    )


CHAP5_X0 = np.array([CHAP5_TRIM_U, CHAP5_TRIM_W, 0.0, _theta_of(np.array(CHAP5_TRIM_QUAT)), 100.0])
CHAP5_U0 = np.array([CHAP5_TRIM_DELTA_E, CHAP5_TRIM_DELTA_T])


def forward_jacobians(x0, u0, step=FD_STEP):
    """compute_models.py's df_dx, df_du restricted to A_lon, B_lon (forward differences)."""
    f0 = f_mavsim(x0, u0)
    A = np.column_stack([(f_mavsim(x0 + step * ei, u0) - f0) / step for ei in np.eye(5)])
    B = np.column_stack([(f_mavsim(x0, u0 + step * ei) - f0) / step for ei in np.eye(2)])
    return A, B


def modes(eigs):
    """(short-period, phugoid) eigenvalues with positive imaginary part; a zero (h) dropped."""
    eigs = np.asarray(eigs)
    eigs = eigs[np.abs(eigs) > 1e-9]
    upper = sorted(eigs[eigs.imag > 0], key=abs)
    assert len(upper) == 2 and len(eigs) == 4
    return upper[1], upper[0]


# ------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("name", list(CHAP4_CASES))
def test_chap4_propulsion_forces_moments(name):
    c = CHAP4_CASES[name]
    T, Q = (float(v) for v in propulsion(P, c["Va"], c["delta_t"]))
    fx, fz, My = body_forces(c)
    # 16-17 printed digits; the remaining differences (<= 5e-14 relative) are round-off.
    np.testing.assert_allclose([T, Q], [c["T_p"], c["Q_p"]], rtol=1e-12, atol=0)
    np.testing.assert_allclose([fx, fz, My], [c["fx"], c["fz"], c["My"]], rtol=1e-12, atol=1e-12)


def test_chap4_state_derivatives_case1():
    V_dot, alpha_dot, theta_dot, q_dot = np.asarray(
        F(jnp.array([25.0, 0.0, 0.0, 0.0]), jnp.array([0.5, 0.2]))
    )
    d = CHAP4_CASE1_XDOT  # at α = 0, q = 0: V̇ = u̇, α̇ = ẇ/V
    np.testing.assert_allclose(
        [V_dot, alpha_dot * 25.0, q_dot], [d["u_dot"], d["w_dot"], d["q_dot"]], rtol=1e-12, atol=0
    )
    assert theta_dot == 0.0


@pytest.mark.parametrize(("Va", "delta_t"), list(CHAP5_DT))
def test_chap5_thrust_derivatives(Va, delta_t):
    thrust = lambda V, dt: float(propulsion(P, V, dt)[0])  # noqa: E731
    T0 = thrust(Va, delta_t)
    dT_dVa = (thrust(Va + FD_STEP, delta_t) - T0) / FD_STEP
    dT_ddt = (thrust(Va, delta_t + FD_STEP) - T0) / FD_STEP
    np.testing.assert_allclose([dT_dVa, dT_ddt], CHAP5_DT[(Va, delta_t)], rtol=1e-10, atol=0)


def test_chap5_a_theta():
    """a_θ1 = −∂q̇/∂q, a_θ2 = −∂q̇/∂α, a_θ3 = ∂q̇/∂δe_mavsim at Va_trim, exact derivatives."""
    A, B = JAC(jnp.array([CHAP5_VA_TRIM, CHAP5_ALPHA_TRIM, CHAP5_THETA_TRIM, 0.0]), jnp.array([0.6, 0.12]))
    ours = (-float(A[3, 3]), -float(A[3, 1]), -float(B[3, 1]))
    np.testing.assert_allclose(ours, CHAP5_A_THETA, rtol=1e-12, atol=0)


def test_chap5_trim():
    """Exact trim at 25 m/s level vs the printed, not fully converged one (0.01 m/s² left).
    Measured: α 9.6e-5, δt 2.4e-5, δe 2.7e-4."""
    alpha, gamma, delta_t, delta_e = steady(25.0, gamma=0.0)
    assert gamma == 0.0
    np.testing.assert_allclose(
        [alpha, delta_t, delta_e],
        [CHAP5_ALPHA_TRIM, CHAP5_TRIM_DELTA_T, -CHAP5_TRIM_DELTA_E],
        rtol=0,
        atol=3e-3,
    )
    # the printed trim point, through the printed state: theta_trim and alpha_trim
    np.testing.assert_allclose(CHAP5_X0[3], CHAP5_THETA_TRIM, rtol=0, atol=1e-15)
    np.testing.assert_allclose(np.arctan2(CHAP5_TRIM_W, CHAP5_TRIM_U), CHAP5_ALPHA_TRIM, rtol=0, atol=1e-15)


def test_chap5_residual_at_printed_trim():
    """Our model at their trim state and input gives their printed f_euler_ (their residual)."""
    d = CHAP5_F_TRIM
    np.testing.assert_allclose(
        f_mavsim(CHAP5_X0, CHAP5_U0),
        [d["u_dot"], d["w_dot"], d["q_dot"], 0.0, d["h_dot"]],
        rtol=0,
        atol=5e-12,
    )


def test_chap5_forward_differences_reproduce_A_lon_B_lon():
    """Their numerics: forward differences (step 0.01) of our model in their coordinates at their
    trim. Every entry within 5e-9 of the 8 printed decimals, A_lon[3, 2] = 0.99997406 included,
    which comes from their θ̇ (:func:`_theta_rate`); with θ̇ = q it would be 1 (2.6e-5 off)."""
    A, B = forward_jacobians(CHAP5_X0, CHAP5_U0)
    np.testing.assert_allclose(A, CHAP5_A_LON, rtol=0, atol=1e-8)
    np.testing.assert_allclose(B, CHAP5_B_LON, rtol=0, atol=1e-8)


def test_chap5_eigenvalues():
    """Eigenvalues of our exact Jacobian at our exact trim vs those of the printed A_lon.

    Phugoid: within 1e-2 (measured 9.3e-4). Short period: measured 1.04e-3, over the 5e-4 asked,
    and the cause is their forward-difference step 0.01, not the model: the eigenvalues of our own
    forward-difference Jacobian (test above) equal the printed A_lon's to 1e-7, and the exact
    Jacobian of our model in their coordinates at their trim (central differences, step 1e-5, θ̇ =
    q) has the short period of our exact trim to 2e-5. So the short period is held to 1.5e-3
    against the printed A_lon, and to 5e-5 against the exact Jacobian at their trim point.
    """
    alpha, _, delta_t, delta_e = steady(25.0, gamma=0.0)
    A, _ = JAC(jnp.array([25.0, alpha, alpha, 0.0]), jnp.array([delta_t, delta_e]))
    sp, ph = modes(np.linalg.eigvals(np.asarray(A)))
    sp_pub, ph_pub = modes(np.linalg.eigvals(CHAP5_A_LON))
    assert abs(ph - ph_pub) < 1e-2
    assert abs(sp - sp_pub) < 1.5e-3

    A_fd, _ = forward_jacobians(CHAP5_X0, CHAP5_U0)
    sp_fd, ph_fd = modes(np.linalg.eigvals(A_fd))
    assert abs(sp_fd - sp_pub) < 1e-7 and abs(ph_fd - ph_pub) < 1e-7

    h = 1e-5
    x0, u0 = CHAP5_X0, CHAP5_U0
    A_exact = np.column_stack(
        [(f_mavsim(x0 + h * ei, u0) - f_mavsim(x0 - h * ei, u0)) / (2 * h) for ei in np.eye(5)]
    )
    A_exact[3] = [0.0, 0.0, 1.0, 0.0, 0.0]
    sp_ex, _ = modes(np.linalg.eigvals(A_exact))
    assert abs(sp_ex - sp) < 5e-5


STATES = [
    ([25.0, 0.05, 0.05, 0.0], [0.68, 0.12]),
    ([18.0, -0.12, 0.1, 0.4], [0.2, -0.3]),
    ([35.0, 0.28, -0.2, -0.7], [0.95, 0.5]),
    ([12.0, 0.45, 0.3, 0.2], [0.05, 0.0]),  # near the stall blend (α0 = 0.47)
]


@pytest.mark.parametrize(("x", "u"), STATES)
def test_jacobian_matches_central_differences(x, u):
    x, u = np.array(x), np.array(u)
    A, B = (np.asarray(J) for J in JAC(jnp.array(x), jnp.array(u)))
    h = 1e-6
    f = lambda x, u: np.asarray(F(jnp.array(x), jnp.array(u)))  # noqa: E731
    A_cd = np.column_stack([(f(x + h * e, u) - f(x - h * e, u)) / (2 * h) for e in np.eye(4)])
    B_cd = np.column_stack([(f(x, u + h * e) - f(x, u - h * e)) / (2 * h) for e in np.eye(2)])
    np.testing.assert_allclose(A, A_cd, rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(B, B_cd, rtol=1e-6, atol=1e-6)


def test_vmap_equals_single():
    xs = jnp.array([s[0] for s in STATES])
    us = jnp.array([s[1] for s in STATES])
    batched = np.asarray(jax.vmap(F)(xs, us))
    single = np.stack([np.asarray(F(x, u)) for x, u in zip(xs, us)])
    np.testing.assert_allclose(batched, single, rtol=1e-13, atol=1e-13)


def test_steady_descent_and_climb_at_25():
    """Steepest steady descent (δt = 0: windmilling, T = −22.6 N) and climb (δt = 1) at 25 m/s:
    γ = −0.2199 rad (−12.6°) and +0.3493 rad (+20.0°), inside the limits and the envelope."""
    down = steady(25.0, delta_t=0.0)
    up = steady(25.0, delta_t=1.0)
    np.testing.assert_allclose([down[1], up[1]], [-0.21994, 0.34930], rtol=0, atol=5e-5)
    for alpha, _, _, delta_e in (down, up):
        assert P.alpha_range[0] < alpha < P.alpha_range[1]
        assert P.u_lo[1] < delta_e < P.u_hi[1]
