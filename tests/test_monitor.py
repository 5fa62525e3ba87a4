"""Monitoring along a trajectory (paper eqs. 11-18, docs/model.md#monitoring), checked against numpy.

The reference values here are computed independently of trustuav's jax code: the closed
loop is written again in plain numpy from docs/model.md#the-aircraft-model's equations, its Jacobian and the
linear model come from central differences, the eigen-analysis from numpy and the
Lyapunov equation from a Kronecker-product solve.
"""

from __future__ import annotations

import numpy as np
import pytest
from numpy.testing import assert_allclose, assert_array_equal
from scipy.optimize import linear_sum_assignment

from trustuav.analysis.equilibria import auxiliary_equilibrium
from trustuav.analysis.monitor import error_matrix, monitor, monitor_trajectory
from trustuav.analysis.simulate import simulate
from trustuav.errors import ArgumentError

NAMES = ("G1", "G2", "G3", "G4")
TIGHT = {"rtol": 1e-11, "atol": 1e-13}
# From this state G4 leaves the envelope within 0.25 s; the others survive it.
FAR_X0 = [21.021, 0.0, 0.0, 1.0]


# --------------------------------------------------------------------------- numpy reference
def _dynamics(ac, x, u):
    """ẋ = f(x, u), docs/model.md#the-aircraft-model, in plain numpy floats."""
    V, alpha, theta, Q = (float(v) for v in x)
    CT, de = (float(v) for v in u)
    m, S, c = ac.mass, ac.wing_area, ac.chord
    qbar = 0.5 * ac.rho * V**2
    CL = ac.CL0 + ac.CL_alpha * alpha
    CD = 0.1723 * CL**4 - 0.3161 * CL**3 + 0.2397 * CL**2 - 0.0624 * CL + 0.0194
    rate = ac.rho * S * c / (4 * m)
    k = 1 + rate * ac.CL_alphadot
    V_dot = qbar * S / m * (CT * np.cos(alpha) - CD + ac.CD_de * de) - ac.g * np.sin(theta - alpha)
    alpha_dot = (
        Q - qbar * S / (m * V) * CL - rate * ac.CL_q * Q + ac.g / V * np.cos(theta - alpha)
    ) / k - qbar * S / (k * m * V) * (CT * np.sin(alpha) + ac.CL_de * de)
    Q_dot = qbar * S * c / ac.Iyy * (ac.Cm0 + ac.Cm_alpha * alpha + c / (2 * V) * ac.Cm_q * Q + ac.Cm_de * de)
    return np.array([V_dot, alpha_dot, Q, Q_dot])


def _f(c, x):
    """The closed loop f_G(x) = f(x, u_ref − G (x − x_ref)) in numpy."""
    x = np.asarray(x, float)
    G, xr, ur = np.asarray(c.gain), np.asarray(c.x_ref), np.asarray(c.u_ref)
    return _dynamics(c.aircraft, x, ur - G @ (x - xr))


def _central(fun, z, h=1e-6):
    z = np.asarray(z, float)
    cols = []
    for j in range(z.size):
        step = h * max(1.0, abs(z[j]))
        e = np.zeros_like(z)
        e[j] = step
        cols.append((fun(z + e) - fun(z - e)) / (2 * step))
    return np.stack(cols, axis=1)


def _A_G(c, x):
    return _central(lambda z: _f(c, z), x)


def _A0(c):
    """A − B G with A, B by central differences of the numpy model at the reference point."""
    ac, xr, ur = c.aircraft, np.asarray(c.x_ref), np.asarray(c.u_ref)
    A = _central(lambda z: _dynamics(ac, z, ur), xr)
    B = _central(lambda v: _dynamics(ac, xr, v), ur)
    return A - B @ np.asarray(c.gain)


def _lyap(A0):
    """P with A0ᵀP + P A0 = −I, by the Kronecker form (I⊗A0ᵀ + A0ᵀ⊗I) vec P = −vec I."""
    n = A0.shape[0]
    K = np.kron(np.eye(n), A0.T) + np.kron(A0.T, np.eye(n))
    return np.linalg.solve(K, -np.eye(n).reshape(-1, order="F")).reshape(n, n, order="F")


def _match(a, b):
    """Largest distance between two sets of eigenvalues, optimally paired."""
    d = np.abs(np.asarray(a)[:, None] - np.asarray(b)[None, :])
    i, j = linear_sum_assignment(d)
    return float(d[i, j].max())


def _states(aircraft, c, seed):
    """x_ref perturbed at random, plus samples of c's own flight from a far state."""
    rng = np.random.default_rng(seed)
    scale = np.array([1.5, 0.05, 0.05, 0.3])
    pert = c.x_ref + rng.uniform(-1, 1, size=(6, 4)) * scale
    tr = simulate(aircraft, c, FAR_X0, 1.0, dt=0.1)
    return np.vstack([pert, tr.states[:: max(1, tr.time.size // 5)]])


@pytest.fixture(scope="module")
def samples(aircraft, controllers):
    return {n: _states(aircraft, controllers[n], seed) for seed, n in enumerate(NAMES)}


@pytest.fixture(scope="module")
def g3_g4(aircraft, controllers, x0):
    """G3 from x0, switched to G4 at 3 s, on a fine grid (for the time derivative of V_K)."""
    return simulate(
        aircraft, controllers["G3"], x0, 5.0, switches=[(controllers["G4"], 3.0)], dt=1e-3, **TIGHT
    )


# --------------------------------------------------------------------------- error matrix
@pytest.mark.parametrize("name", NAMES)
def test_sigma_vanishes_at_the_reference_point(controllers, name):
    c = controllers[name]
    m = monitor(c, c.x_ref[None])
    assert m.sigma_max.shape == (1,)
    assert m.sigma_max[0] <= 1e-12
    assert_allclose(m.jacobian[0], c.A0, rtol=0, atol=1e-12)
    assert m.guaranteed[0]


@pytest.mark.parametrize("name", NAMES)
def test_jacobian_and_error_matrix_match_numpy(controllers, samples, name):
    c = controllers[name]
    X = samples[name]
    m = monitor(c, X)
    A0 = _A0(c)
    assert_allclose(c.A0, A0, rtol=0, atol=1e-6)
    sig = []
    for i, x in enumerate(X):
        J = _A_G(c, x)
        assert_allclose(m.jacobian[i], J, rtol=0, atol=1e-6)
        E = J - A0
        assert_allclose(error_matrix(c, x), E, rtol=0, atol=2e-6)
        sig.append(np.linalg.norm(E, 2))
        assert m.f_norm[i] == pytest.approx(np.linalg.norm(_f(c, x)), rel=1e-9, abs=1e-12)
    assert_allclose(m.sigma_max, sig, rtol=0, atol=2e-6)
    # the states are far enough from x_ref for the error matrix to matter
    assert max(sig) > 0.5


@pytest.mark.parametrize("name", NAMES)
def test_eigenvalues_match_numpy(controllers, samples, name):
    c = controllers[name]
    X = samples[name]
    m = monitor(c, X)
    assert m.eigenvalues.shape == (X.shape[0], 4)
    for i, x in enumerate(X):
        assert _match(m.eigenvalues[i], np.linalg.eigvals(_A_G(c, x))) < 1e-5
    assert_allclose(m.max_real_eig, m.eigenvalues.real.max(axis=1), rtol=0, atol=0)
    assert_array_equal(m.hurwitz, m.max_real_eig < 0)


@pytest.mark.parametrize("name", NAMES)
def test_kappa_and_bauer_fike_radius_match_numpy(controllers, samples, name):
    c = controllers[name]
    m = monitor(c, samples[name])
    lam, V = np.linalg.eig(_A0(c))
    V = V / np.linalg.norm(V, axis=0)
    kappa = np.linalg.cond(V, 2)
    radius = np.min(np.abs(lam.real)) / kappa
    assert_allclose(m.kappa, kappa, rtol=1e-5)
    assert_allclose(m.bauer_fike_radius, radius, rtol=1e-5)
    assert_allclose(m.margin, radius - m.sigma_max, rtol=0, atol=5e-6)
    assert kappa > 30  # the paper's gains are far from normal: κ of 38 to 93


def _bauer_fike_flights(aircraft, controllers, x0):
    cs = controllers
    return {
        "G3->G4 from x0 (converges)": simulate(
            aircraft, cs["G3"], x0, 8.0, switches=[(cs["G4"], 3.0)], dt=0.01
        ),
        "G3->G1 saturated (diverges)": simulate(
            aircraft, cs["G3"], x0, 8.0, switches=[(cs["G1"], 3.0)], dt=0.01, saturate=True
        ),
        "G3->G4 from a far state (diverges)": simulate(
            aircraft, cs["G3"], FAR_X0, 5.0, switches=[(cs["G4"], 0.1)], dt=0.01
        ),
    }


def test_bauer_fike_guarantee_holds_along_trajectories(aircraft, controllers, x0):
    flights = _bauer_fike_flights(aircraft, controllers, x0)
    saw_unstable, n_guaranteed = False, 0
    for label, tr in flights.items():
        m = monitor_trajectory(tr)
        # the sufficient test (eq. 18): a guaranteed sample has a Hurwitz A_G(x)
        assert np.all(m.hurwitz[m.guaranteed]), label
        n_guaranteed += int(m.guaranteed.sum())
        # and the theorem itself (eq. 17): every eigenvalue of A_G(x) lies within κ σmax(E)
        # of an eigenvalue of A0, at every sample
        for i in range(0, tr.time.size, 13):
            poles = tr.controllers[tr.active[i]].poles
            dist = np.abs(m.eigenvalues[i][:, None] - poles[None, :]).min(axis=1)
            assert np.all(dist <= m.kappa[i] * m.sigma_max[i] * (1 + 1e-9) + 1e-9), (label, i)
        if "diverges" in label:
            assert not tr.completed, label
            saw_unstable |= bool((~m.hurwitz).any())
    # the property is not vacuous: many samples are guaranteed, and some do lose Hurwitz
    assert n_guaranteed >= 5  # R/κ is small (0.019 to 0.053): only near x_ref
    assert saw_unstable


# --------------------------------------------------------------------------- Krasovskii
@pytest.mark.parametrize("name", NAMES)
def test_lyapunov_matrix(controllers, name):
    c = controllers[name]
    P = c.P  # A0ᵀP + P A0 = −I (paper eq. 14 with Q = I)
    A0 = c.A0
    assert np.max(np.abs(A0.T @ P + P @ A0 + np.eye(4))) < 1e-9
    assert_allclose(P, P.T, rtol=0, atol=1e-9 * np.abs(P).max())
    assert np.linalg.eigvalsh(0.5 * (P + P.T)).min() > 0
    assert_allclose(P, _lyap(A0), rtol=1e-8, atol=1e-10 * np.abs(P).max())


@pytest.mark.parametrize("name", NAMES)
def test_krasovskii_matches_numpy(controllers, samples, name):
    c = controllers[name]
    X = samples[name]
    m = monitor(c, X)
    P = _lyap(_A0(c))
    V_K, V_K_dot = [], []
    for x in X:
        f, J = _f(c, x), _A_G(c, x)
        V_K.append(0.5 * f @ P @ f)
        V_K_dot.append(0.5 * f @ (J.T @ P + P @ J) @ f)
    V_K, V_K_dot = np.array(V_K), np.array(V_K_dot)
    assert_allclose(m.V_K, V_K, rtol=1e-5, atol=1e-14)
    assert_allclose(m.V_K_dot, V_K_dot, rtol=1e-5, atol=1e-6 * np.abs(V_K_dot).max())
    assert np.all(m.V_K > 0)
    assert_array_equal(m.krasovskii_decreasing, (m.V_K_dot < 0) | (m.f_norm < 1e-9))


def test_krasovskii_vanishes_at_the_auxiliary_equilibrium(controllers):
    for c in controllers.values():
        xa = auxiliary_equilibrium(c).state
        m = monitor(c, xa[None])
        assert m.f_norm[0] < 1e-9
        assert abs(m.V_K[0]) < 1e-18
        assert abs(m.V_K_dot[0]) < 1e-18
        assert m.krasovskii_decreasing[0]


def test_krasovskii_derivative_is_the_time_derivative_of_V_K(g3_g4):
    m = monitor_trajectory(g3_g4)
    active = np.array(g3_g4.active)
    checked = 0
    for name in ("G3", "G4"):
        idx = np.flatnonzero(active == name)
        t, V = g3_g4.time[idx], m.V_K[idx]
        num = np.gradient(V, t)
        inner = slice(5, -5)  # one-sided differences at the ends, and the switch
        ref = m.V_K_dot[idx][inner]
        assert_allclose(num[inner], ref, rtol=1e-3, atol=1e-3 * np.abs(ref).max())
        checked += ref.size
    assert checked > 4900
    # after the switch to G4, V̇_K turns positive (first at about 3.22 s)
    after = g3_g4.time > 3.0
    first = g3_g4.time[after][np.argmax(m.V_K_dot[after] > 0)]
    assert (m.V_K_dot[after] > 0).any()
    assert first == pytest.approx(3.22, abs=0.02)


# --------------------------------------------------------------------------- batching
def test_monitor_trajectory_uses_the_active_controller(aircraft, controllers, x0):
    tr = simulate(aircraft, controllers["G3"], x0, 6.0, switches=[(controllers["G1"], 3.0)], dt=0.01)
    m = monitor_trajectory(tr)
    assert m.controller == tr.active
    assert_array_equal(m.time, tr.time)
    assert_array_equal(m.states, tr.states)
    # each sample under its active controller, by the numpy model (every 25th sample)
    for i in range(0, tr.time.size, 25):
        c = controllers[tr.active[i]]
        J = _A_G(c, tr.states[i])
        assert_allclose(m.jacobian[i], J, rtol=0, atol=1e-6, err_msg=str(i))
        assert m.sigma_max[i] == pytest.approx(np.linalg.norm(J - _A0(c), 2), abs=2e-6), i
        assert _match(m.eigenvalues[i], np.linalg.eigvals(J)) < 1e-5, i
        assert m.f_norm[i] == pytest.approx(np.linalg.norm(_f(c, tr.states[i])), rel=1e-9, abs=1e-12), i
    # at the switch the same state appears twice, once under each controller
    i, j = np.flatnonzero(tr.time == 3.0)
    assert_array_equal(m.states[i], m.states[j])
    assert (m.controller[i], m.controller[j]) == ("G3", "G1")
    assert m.kappa[i] == pytest.approx(controllers["G3"].kappa)
    assert m.kappa[j] == pytest.approx(controllers["G1"].kappa)
    assert m.sigma_max[j] - m.sigma_max[i] > 0.2  # 0.47 under G1, 0.17 under G3
    assert m.at(3.0) == j


def test_monitor_is_batched(controllers, samples):
    c = controllers["G3"]
    X = samples["G3"][:7]
    m = monitor(c, X)
    N = X.shape[0]
    assert m.jacobian.shape == (N, 4, 4)
    assert m.eigenvalues.shape == (N, 4)
    for key in ("sigma_max", "kappa", "bauer_fike_radius", "V_K", "V_K_dot", "f_norm", "time"):
        assert getattr(m, key).shape == (N,), key
    assert len(m.controller) == N
    assert set(m.controller) == {"G3"}
    assert_array_equal(m.time, np.arange(N, dtype=float))
    # one state (a 1-d x) is a batch of one, with the numpy model's values
    A0 = _A0(c)
    for i in range(N):
        one = monitor(c, X[i])
        assert one.sigma_max.shape == (1,)
        J = _A_G(c, X[i])
        assert one.sigma_max[0] == pytest.approx(np.linalg.norm(J - A0, 2), abs=2e-6), i
        assert_allclose(one.jacobian[0], J, rtol=0, atol=1e-6)
    # distinct states give distinct answers: the batch is not one state broadcast
    assert np.unique(np.round(m.sigma_max, 12)).size == N
    with pytest.raises(ValueError, match=r"shape \(N, 4\)"):
        monitor(c, np.zeros((3, 5)))
    with pytest.raises(KeyError, match="not a sample"):
        m.at(0.5)
    with pytest.raises(
        ArgumentError, match=r"^t = 0.5 s is not a sample of this monitor \(samples from 0 to 6 s\)"
    ):
        m.at(0.5)
    with pytest.raises(ArgumentError, match=r"^t must be a finite number, got nan"):
        m.at(float("nan"))
