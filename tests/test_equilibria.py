"""Auxiliary equilibria and flight control modes (paper eq. 10, Table 1, model.md#flight-control-modes)."""

from __future__ import annotations

import numpy as np
import pytest
from numpy.testing import assert_allclose

from test_monitor import _A_G
from trustuav.analysis.equilibria import HOLD_TOLERANCE, auxiliary_equilibrium, classify_fcm
from trustuav.analysis.simulate import simulate

NAMES = ["G1", "G2", "G3", "G4"]
# model.md#reproduction-tolerances: V_a within 0.002 m/s, alpha_a within 0.0003 rad, theta_a within 0.0015 rad
TABLE1_ATOL = np.array([0.002, 0.0003, 0.0015, 1e-12])
PHYSICAL = {"G1": "descent", "G2": "ascent", "G3": "descent", "G4": "ascent"}


@pytest.fixture(scope="module")
def fcms(controllers):
    return {n: auxiliary_equilibrium(controllers[n]) for n in NAMES}


@pytest.mark.parametrize("name", NAMES)
def test_matches_table1(fcms, paper, name):
    f = fcms[name]
    row = paper["table1"][name]
    assert np.all(np.abs(f.state - np.array(row["state"])) <= TABLE1_ATOL), (f.state, row)
    assert f.gamma == pytest.approx(row["gamma"], abs=0.0015)
    assert f.gamma == pytest.approx(f.state[2] - f.state[1], abs=1e-15)
    # q_a is not snapped to zero: θ̇ = q is one of the equations, and Newton solves it
    assert abs(f.state[3]) < 1e-14


@pytest.mark.parametrize("name", NAMES)
def test_is_an_exact_equilibrium(fcms, controllers, aircraft, name):
    f = fcms[name]
    c = controllers[name]
    assert f.residual_norm < 1e-10
    u = c.u_ref - c.gain @ (f.state - c.x_ref)
    assert_allclose(f.input, u, rtol=0, atol=1e-15)
    assert np.linalg.norm(np.asarray(aircraft.dynamics(f.state, u))) < 1e-10
    # stable by numpy's eigenvalues of the closed loop's Jacobian at x_a (central differences)
    lam = np.linalg.eigvals(_A_G(c, f.state))
    assert np.all(lam.real < 0)
    assert_allclose(np.sort_complex(f.eigenvalues), np.sort_complex(lam), rtol=0, atol=1e-5)
    assert f.stable
    assert f.name == name


@pytest.mark.parametrize("name", NAMES)
def test_linear_prediction(fcms, controllers, name):
    f = fcms[name]
    c = controllers[name]
    expected = c.x_ref - np.linalg.solve(c.model.A - c.model.B @ c.gain, c.model.f_ref)
    assert_allclose(f.linear_prediction, expected, rtol=0, atol=1e-12)
    lin_atol = np.array([2.5e-3, 5e-5, 2e-3, 1e-12])
    assert np.all(np.abs(f.state - f.linear_prediction) <= lin_atol), f.state - f.linear_prediction


@pytest.mark.parametrize("name", NAMES)
def test_fcm_labels(fcms, paper, name):
    f = fcms[name]
    assert f.fcm == PHYSICAL[name]
    assert f.paper_label == paper["table1"][name]["paper_label"]
    assert np.sign(f.climb_rate) == np.sign(f.gamma)
    assert f.climb_rate == pytest.approx(f.state[0] * np.sin(f.gamma), rel=1e-14)
    d = f.to_dict()
    assert d["fcm"] == PHYSICAL[name]
    assert d["state"] == f.state.tolist()


@pytest.mark.parametrize("name", NAMES)
def test_long_simulation_settles_at_equilibrium(fcms, controllers, aircraft, x0, name):
    tr = simulate(aircraft, controllers[name], x0, 40.0, dt=1.0, rtol=1e-11, atol=1e-13)
    assert tr.completed
    assert_allclose(tr.states[-1], fcms[name].state, atol=1e-6, rtol=0)
    # the final climb rate is the FCM's
    dh = np.diff(tr.h[-5:]) / np.diff(tr.time[-5:])
    assert_allclose(dh, fcms[name].climb_rate, rtol=1e-4)


@pytest.mark.parametrize(
    ("gamma", "tol", "expected"),
    [
        (0.0, HOLD_TOLERANCE, ("hold", "Hold")),
        (5e-4, HOLD_TOLERANCE, ("hold", "Hold")),
        (-9.9e-4, HOLD_TOLERANCE, ("hold", "Hold")),
        (1.1e-3, HOLD_TOLERANCE, ("ascent", "Descent")),
        (-1.1e-3, HOLD_TOLERANCE, ("descent", "Ascent")),
        (0.02, HOLD_TOLERANCE, ("ascent", "Descent")),
        (0.005, 0.01, ("hold", "Hold")),
        (-0.02, 0.01, ("descent", "Ascent")),
        (5e-4, 1e-4, ("ascent", "Descent")),
    ],
)
def test_classify_fcm(gamma, tol, expected):
    assert classify_fcm(gamma, tol) == expected


def test_hold_tolerance_reaches_auxiliary_equilibrium(controllers):
    # every paper gain flies |gamma| < 0.024 rad, so a 0.03 rad tolerance calls all holds
    for name in NAMES:
        f = auxiliary_equilibrium(controllers[name], hold_tolerance=0.03)
        assert (f.fcm, f.paper_label) == ("hold", "Hold")
    assert HOLD_TOLERANCE == 1e-3


def test_equilibrium_errors(aircraft, controllers):
    """Every EquilibriumError: a singular A − BG, no convergence, and x_a outside the envelope."""
    import dataclasses

    from trustuav.controllers.controller import Controller
    from trustuav.controllers.files import paper_controllers
    from trustuav.errors import EquilibriumError

    c3 = controllers["G3"]
    # A − BG singular: choose G's θ column so that B G e_θ = A e_θ, a zero column of A0.
    G = c3.gain.copy()
    G[:, 2] = np.linalg.lstsq(c3.model.B, c3.model.A[:, 2], rcond=None)[0]
    sing = Controller("singular", G, c3.model)
    assert abs(np.linalg.det(sing.A0)) < 1e-12
    with pytest.raises(EquilibriumError, match="singular"):
        auxiliary_equilibrium(sing)
    # Outside the envelope: an aircraft whose envelope stops short of G1's x_a (V = 20.969 m/s).
    narrow = dataclasses.replace(aircraft, V_range=(20.99, 21.05))
    with pytest.raises(EquilibriumError, match="outside the envelope"):
        auxiliary_equilibrium(paper_controllers(narrow)["G1"])
    # No convergence: a residual tolerance below what float64 can reach.
    with pytest.raises(EquilibriumError, match="no auxiliary equilibrium found"):
        auxiliary_equilibrium(controllers["G2"], tol=1e-300)
