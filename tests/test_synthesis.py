"""FCM synthesis: poles, γ*, the transient C_T bound and eq. 22, each checked independently
of the optimiser (numpy eig, scipy root, scipy solve_ivp, the monitor on a dense flight)."""

import json

import numpy as np
import pytest
import scipy.integrate
import scipy.optimize

from trustuav.analysis.equilibria import auxiliary_equilibrium
from trustuav.analysis.simulate import closed_loop_vector_field
from trustuav.cli import app
from trustuav.synthesis import SynthesisError, reference_model, reference_point, synthesize

GAMMA = 0.02


@pytest.fixture(scope="module")
def synth(aircraft, x0, controllers):
    # cover x0 and the steady state of G1 (a descent): the transient from it is a real constraint
    g1 = auxiliary_equilibrium(controllers["G1"]).state
    return synthesize(aircraft, GAMMA, starts=np.vstack([x0, g1]), seed=0, multistart=2)


def _closed_loop(c):
    def f(x):
        u = c.u_ref - c.gain @ (x - c.x_ref)
        return np.asarray(c.aircraft.dynamics(x, u), float)

    return f


def test_poles_placed_to_1e8(synth):
    c = synth.controller
    eig = np.linalg.eigvals(c.model.A - c.model.B @ c.gain)
    want = c.requested_poles
    eig = eig[np.lexsort((eig.imag, eig.real))]
    assert np.max(np.abs(eig - want)) < 1e-8
    np.testing.assert_allclose(want, [-5 - 5.5j, -5 + 5.5j, -2 - 2.5j, -2 + 2.5j])


def test_flies_gamma_star_by_an_independent_root_solve(synth):
    c = synth.controller
    sol = scipy.optimize.root(_closed_loop(c), c.x_ref, method="lm", options={"xtol": 1e-14, "ftol": 1e-14})
    assert sol.success
    x_a = sol.x
    assert np.linalg.norm(_closed_loop(c)(x_a)) < 1e-10
    assert abs((x_a[2] - x_a[1]) - GAMMA) < 1e-4
    np.testing.assert_allclose(x_a, synth.fcm.state, atol=1e-8)
    u_a = c.u_ref - c.gain @ (x_a - c.x_ref)
    assert u_a[0] >= 0.0 and abs(u_a[1]) <= 0.35
    # stable: the Jacobian of the closed loop at x_a, by central differences, is Hurwitz
    h = 1e-6
    J = np.column_stack(
        [(_closed_loop(c)(x_a + h * e) - _closed_loop(c)(x_a - h * e)) / (2 * h) for e in np.eye(4)]
    )
    assert np.max(np.linalg.eigvals(J).real) < 0


def test_transient_ct_bound_holds_in_an_independent_flight(synth, aircraft):
    c = synth.controller
    rhs = closed_loop_vector_field(aircraft, c)
    worst = np.inf
    for s in synth.starts:
        sol = scipy.integrate.solve_ivp(
            lambda t, y: np.asarray(rhs(t, y), float), (0.0, 30.0), np.r_[s, 0.0, 0.0],
            method="DOP853", rtol=1e-10, atol=1e-12, dense_output=True,
        )  # fmt: skip
        t = np.linspace(0.0, 30.0, 30001)
        X = sol.sol(t)[:4].T
        ct = c.u_ref[0] - (X - c.x_ref) @ c.gain[0]
        worst = min(worst, ct.min())
        assert np.linalg.norm(X[-1] - synth.fcm.state) < 1e-6  # it converges to x_a
    assert worst >= 0.0
    assert abs(worst - synth.min_CT) < 2e-5
    assert synth.starts.shape == (2, 4)


@pytest.mark.slow
def test_infeasible_gamma_is_named_with_the_nearest_and_nothing_saved(runner, tmp_path):
    path = tmp_path / "steep.toml"
    r = runner.invoke(
        app, ["synthesize", "--gamma", "-0.06", "--cover", "none", "--multistart", "1", "--save", str(path)]
    )
    assert r.exit_code == 2
    msg = " ".join(r.stderr.split())
    # a search that found nothing says so, and does not claim that nothing exists
    assert "was not found by the search" in msg and "no proof that none exists" in msg
    assert "cannot be flown" not in msg
    nearest = float(msg.split("nearest gamma reached is ")[1].split()[0])
    # the search gets past the zero-thrust glide at 21 m/s (-0.0447) but not to -0.06, which a
    # trim sweep does not rule out (at V >= 26 m/s steady flight at -0.06 has C_T >= 0)
    assert -0.06 < nearest < -0.040
    assert not path.exists()


def test_infeasible_raises_synthesis_error(aircraft):
    with pytest.raises(SynthesisError, match="outside the range the synthesis accepts"):
        synthesize(aircraft, 0.7)


def test_design_at_a_trim_flies_that_trim(aircraft):
    # with an exact trim as the reference point, every gain's x_a is the trim: gain scheduling
    import trustuav as tu

    x, _, _ = reference_point(aircraft, "trim", airspeed=21.021, gamma=0.03)
    model = reference_model(aircraft, "trim", airspeed=21.021, gamma=0.03)
    assert np.linalg.norm(model.f_ref) < 1e-10
    for c in tu.lfc_family(model, "-5±5.5j,-2±2.5j", count=3, seed=2):
        f = auxiliary_equilibrium(c)
        np.testing.assert_allclose(f.state, x, atol=1e-9)
        assert abs(f.gamma - 0.03) < 1e-9


def test_cli_synthesize_json_contract(runner, tmp_path):
    path = tmp_path / "c.toml"
    r = runner.invoke(
        app,
        [
            "synthesize",
            "--gamma",
            "0.01",
            "--cover",
            "none",
            "--multistart",
            "1",
            "--json",
            "--save",
            str(path),
        ],
    )
    assert r.exit_code == 0, r.stderr
    d = json.loads(r.stdout)
    for k in ("gain", "poles", "kappa", "reference", "gamma", "state", "min_CT"):
        assert k in d
    assert np.shape(d["gain"]) == (2, 4) and np.shape(d["poles"]) == (4, 2)
    assert set(d["reference"]) >= {"x", "u"} and len(d["state"]) == 4
    assert abs(d["gamma"] - 0.01) < 1e-4 and d["min_CT"] >= 0
    from trustuav.controllers.files import load_controllers

    (c,) = load_controllers(path).values()
    np.testing.assert_allclose(c.gain, d["gain"], rtol=1e-12)


@pytest.mark.slow
def test_child_keeps_eq22_on_a_dense_grid(aircraft, controllers, x0):
    import trustuav as tu
    from trustuav.synthesis import synthesize_child

    # G3, the paper's parent: with the poles fixed no child keeps eq. 22 and flies +0.015, so
    # the poles move in the default region
    parent = controllers["G3"]
    r = synthesize_child(parent, 0.015, x0=x0, window=(0.0, 8.0), t_d_step=2.0, multistart=1, refine=1)
    child = r.synthesis.controller
    # independent: the parent flown by simulate at 0.0025 s, both error matrices by the monitor
    tr = tu.simulate(aircraft, parent, x0, 8.0, dt=0.0025)
    s_p = tu.monitor(parent, tr.states).sigma_max
    s_c = tu.monitor(child, tr.states).sigma_max
    keep = s_p > 1e-9
    assert keep.sum() > 3000
    assert np.all(s_c[keep] <= s_p[keep])
    assert r.eq22_ratio < 1.0
    assert abs(r.synthesis.gamma - 0.015) < 1e-4
    # its poles are placed (numpy eig) and lie in the region
    eig = np.linalg.eigvals(child.model.A - child.model.B @ child.gain)
    assert np.max(np.abs(np.sort_complex(eig) - np.sort_complex(child.poles))) < 1e-8
    assert np.all((eig.real >= -6 - 1e-9) & (eig.real <= -1 + 1e-9))
    # the plain synthesis for +0.015 is not trusted from G3's path at t_d = 2, 4, 6, 8 s; the child is
    assert r.t_d.size == 4
    assert r.fraction_before == 0.0 and r.fraction == 1.0
    assert r.verified.all()


def test_transients_sample_the_flight_for_an_integer_horizon(aircraft, controllers, x0):
    # an int horizon once gave an int output grid (every sample the state at a whole second)
    from trustuav.synthesis import transients

    c = controllers["G3"]
    t, X, _, status = transients(c, x0, horizon=2, dt=0.01)
    assert status[0] == 0 and t.dtype == float and t.size == 201
    ref = scipy.integrate.solve_ivp(
        _closed_loop_ivp(c), (0.0, 2.0), x0, method="DOP853", t_eval=t, rtol=1e-12, atol=1e-14
    )
    np.testing.assert_allclose(X[0], ref.y.T, atol=1e-8)


def _closed_loop_ivp(c):
    f = _closed_loop(c)
    return lambda t, x: f(x)
