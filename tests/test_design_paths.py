"""Design paths the main design tests do not reach, each checked against an independent
computation: the LFC null-space branch, KNV0, the python-control export, trim's elevator
limit, and flights with several switches or a start time other than zero."""

import dataclasses

import numpy as np
import pytest
from numpy.testing import assert_allclose
from scipy.integrate import solve_ivp

import trustuav as tu
from trustuav.analysis.simulate import closed_loop_vector_field
from trustuav.controllers.methods import lfc, robust
from trustuav.errors import TrimError

REF = dict(method="DOP853", rtol=1e-12, atol=1e-14)


def _placed(c):
    return np.sort_complex(np.linalg.eigvals(c.A0))


def test_lfc_pole_at_an_eigenvalue_of_A_uses_the_null_space(controllers):
    model = controllers["G3"].model
    lam = np.linalg.eigvals(model.A)
    lam = lam[np.argmin(lam.real)]  # the stable short-period pair of A itself
    assert np.linalg.cond(model.A - lam * np.eye(4)) > 1e10  # the branch the test is about
    poles = [lam, np.conj(lam), -2 + 2.5j, -2 - 2.5j]
    c = lfc(model, poles, [[1.0, 0.3], [0.4, 1.0]], name="nullspace")
    assert_allclose(_placed(c), np.sort_complex(np.array(poles)), atol=1e-6)
    # the eigenvector of A0 at λ satisfies (A − λI) v = B w with w = G v (docs/model.md#lfc-family)
    ev, V = np.linalg.eig(c.A0)
    v = V[:, np.argmin(np.abs(ev - lam))]
    assert_allclose((model.A - lam * np.eye(4)) @ v, model.B @ (c.gain @ v), atol=1e-8)


def test_knv0_places_real_poles(controllers):
    model = controllers["G3"].model
    poles = [-1.0, -2.0, -3.0, -4.0]
    c = robust(model, poles, method="KNV0", name="knv0")
    assert_allclose(np.sort(_placed(c).real), poles[::-1], atol=1e-8)
    assert np.all(np.abs(_placed(c).imag) < 1e-8)
    assert c.kappa >= 1.0


def test_to_control_matches_the_nominal_closed_loop(controllers):
    import control

    c = controllers["G1"]
    sys = c.to_control()
    assert_allclose(np.sort_complex(control.poles(sys)), _placed(c), atol=1e-10)
    # DC gain of Δẋ = A0 Δx + B v, y = Δx is −A0⁻¹ B
    assert_allclose(control.dcgain(sys), -np.linalg.solve(c.A0, c.model.B), atol=1e-10)
    assert sys.state_labels == list(tu.STATE_NAMES)


def test_trim_refuses_an_elevator_beyond_its_limit(aircraft):
    level = tu.trim(aircraft, 21.021, 0.0)
    de = level.input[1]  # about −0.0011 rad
    tight = dataclasses.replace(aircraft, input_lower=(0.0, -abs(de) / 2), input_upper=(np.inf, abs(de) / 2))
    with pytest.raises(TrimError, match="elevator") as info:
        tu.trim(tight, 21.021, 0.0)
    assert info.value.nearest == {"delta_e": pytest.approx(-abs(de) / 2)}


def _piecewise(aircraft, schedule, y0, t_end):
    y, out = np.asarray(y0, float), []
    bounds = [t for _, t in schedule[1:]] + [t_end]
    for (c, ta), tb in zip(schedule, bounds):
        sol = solve_ivp(closed_loop_vector_field(aircraft, c), (ta, tb), y, **REF)
        y = sol.y[:, -1]
        out.append(y)
    return out


def test_several_switches_agree_with_solve_ivp(aircraft, controllers, x0):
    cs = controllers
    tr = tu.simulate(aircraft, cs["G3"], x0, 9.0, switches=[(cs["G1"], 2.0), (cs["G4"], 5.0)], dt=0.5)
    assert tr.switch_times == (2.0, 5.0)
    assert list(dict.fromkeys(tr.active)) == ["G3", "G1", "G4"]
    ends = _piecewise(aircraft, [(cs["G3"], 0.0), (cs["G1"], 2.0), (cs["G4"], 5.0)], np.r_[x0, 0, 0], 9.0)
    for t, y in zip((2.0, 5.0, 9.0), ends):
        i = np.flatnonzero(np.isclose(tr.time, t))[0]  # the segment's own last sample
        assert_allclose(np.r_[tr.states[i], tr.position[i]], y, atol=1e-7)


def test_a_start_time_other_than_zero(aircraft, controllers, x0):
    c = controllers["G2"]
    tr = tu.simulate(aircraft, c, x0, 8.0, t0=2.5, dt=0.5, position0=(100.0, 50.0))
    assert tr.time[0] == 2.5 and tr.time[-1] == 8.0
    ref = solve_ivp(
        closed_loop_vector_field(aircraft, c), (2.5, 8.0), np.r_[x0, 100.0, 50.0], t_eval=tr.time, **REF
    )
    assert_allclose(np.c_[tr.states, tr.position], ref.y.T, atol=1e-7)
    # the dynamics are time-invariant: the same flight from 0 is the same numbers
    tr0 = tu.simulate(aircraft, c, x0, 5.5, dt=0.5, position0=(100.0, 50.0))
    assert_allclose(tr.states, tr0.states, atol=1e-9)
