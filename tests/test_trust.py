"""Transcription and trust (paper eqs. 19-23, Definitions 2-5, docs/model.md#transcription-and-trust)."""

from __future__ import annotations

import json

import numpy as np
import pytest
from numpy.testing import assert_allclose
from scipy.integrate import solve_ivp
from scipy.optimize import root

from cli_helpers import fails, ok_json
from test_monitor import _A0, _A_G, _f
from trustuav._numerics import json_safe
from trustuav.analysis.simulate import closed_loop_vector_field
from trustuav.analysis.trust import INPUT_POLICIES, criterion_windows, transcription, verify_switch
from trustuav.cli import app
from trustuav.errors import TrustUAVError

T_D = 3.0
# The paper's setup, measured: σmax(E) at t_d = 3 s from x0.
MEASURED_SIGMA = {"G1": 0.9855, "G3": 0.1735, "G4": 0.6169, "G2": 0.0906}
# A constructed disagreement: from here, at t_d = 0.1 s, eq. 19 passes G3 -> G4 but G4 diverges.
FAR_X0 = [21.021, 0.0, 0.0, 1.0]
# From here G1 leaves the envelope at 0.126 s, G2, G3 and G4 reach t_d = 0.15 s.
DIVERGE_X0 = [21.021, 0.2, 0.0, 0.0]
DIVERGE_T_D = 0.15


def _flight(aircraft, c, y0, t0, t1, **kw):
    """scipy's flight of ``c``'s closed loop (rtol 1e-10) from ``y0`` = [x, X, h]."""
    sol = solve_ivp(
        closed_loop_vector_field(aircraft, c), (t0, t1), y0, method="DOP853", rtol=1e-10, atol=1e-12, **kw
    )
    assert sol.success, sol.message
    return sol


def _numpy_sigma(c, x) -> float:
    """σmax(E(x)) of tests/test_monitor.py's numpy model: central differences, numpy's 2-norm."""
    return float(np.linalg.norm(_A_G(c, x) - _A0(c), 2))


@pytest.fixture(scope="module")
def at_t_d(aircraft, controllers, x0):
    """Each paper controller flown by scipy from x0 to t_d: its state there and σmax(E)."""
    out = {}
    for n, c in controllers.items():
        x = _flight(aircraft, c, np.r_[x0, 0.0, 0.0], 0.0, T_D).y[:4, -1]
        out[n] = (x, _numpy_sigma(c, x))
    return out


@pytest.fixture(scope="module")
def eq23_set(controllers):
    return {n: controllers[n] for n in ("G1", "G3", "G4")}


@pytest.fixture(scope="module")
def by_policy(eq23_set, x0):
    """The paper's eq. 23 transcription, once per input policy."""
    return {pol: transcription(eq23_set, x0, T_D, input_policy=pol) for pol in INPUT_POLICIES}


@pytest.fixture(scope="module")
def eq23(by_policy):
    return by_policy["check"]


@pytest.fixture(scope="module")
def g3_g2(controllers, x0):
    return transcription({n: controllers[n] for n in ("G3", "G2")}, x0, T_D, parent="G3")


@pytest.fixture(scope="module")
def far(controllers):
    return transcription({n: controllers[n] for n in ("G3", "G4")}, FAR_X0, 0.1, parent="G3")


@pytest.fixture(scope="module")
def diverging_child(controllers):
    return transcription(controllers, DIVERGE_X0, DIVERGE_T_D)


# --------------------------------------------------------------------------- eq. 23
def test_eq23_sigma_parent_and_children(eq23, paper):
    p = paper["eq23"]
    assert eq23.t_d == p["t_d"] == T_D
    assert set(eq23.sigma_max) == set(p["sigma_max"])
    for n, s in p["sigma_max"].items():
        assert eq23.sigma_max[n] == pytest.approx(s, rel=0.10), n
        assert eq23.sigma_max[n] == pytest.approx(MEASURED_SIGMA[n], abs=2e-4), n
    assert eq23.auto
    assert eq23.parent == p["parent"] == "G3"
    assert eq23.smallest_sigma == "G3"
    assert sorted(eq23.candidates) == ["G1", "G4"]
    assert eq23.ttt_children == p["children"] == ["G1", "G4"]
    for k in ("G1", "G4"):
        c = eq23.candidates[k]
        assert c.ttt is True
        assert c.sigma_max == eq23.sigma_max[k]


def test_eq23_sigma_is_computed_again_without_the_pipeline(eq23, eq23_set, at_t_d):
    """σmax at t_d is that of each controller's own flight from x0: scipy's flight, numpy's
    error matrix and 2-norm; and the parent and children follow eq. 19 applied by hand."""
    for n in eq23_set:
        assert eq23.sigma_max[n] == pytest.approx(at_t_d[n][1], abs=1e-6), n
    sig = {n: at_t_d[n][1] for n in eq23_set}
    parent = min(sig, key=sig.get)
    assert eq23.parent == parent
    assert eq23.ttt_children == sorted(k for k in sig if k != parent and sig[parent] < sig[k])


def test_eq23_windows_hold_at_t_d(eq23):
    for k, c in eq23.candidates.items():
        assert c.windows, k
        assert any(a <= T_D <= b for a, b in c.windows), (k, c.windows)
        mp, md = eq23.monitors["G3"], eq23.monitors[k]
        # A property, not the formula again: eq. 19 holds at every sample inside a window
        # and fails at the samples just outside it.
        t, below = mp.time, mp.sigma_max < md.sigma_max
        for a, b in c.windows:
            inside = (t >= a) & (t <= b)
            assert below[inside].all(), (k, a, b)
            i0, i1 = np.flatnonzero(inside)[[0, -1]]
            assert i0 == 0 or not below[i0 - 1]
            assert i1 == t.size - 1 or not below[i1 + 1]
        assert below.sum() == sum(((t >= a) & (t <= b)).sum() for a, b in c.windows)
        # and eq. 19 holds at the end of the flight: G3 is below both at steady state
        assert c.windows[-1][1] == eq23.trajectories["G3"].t_end


# --------------------------------------------------------------------------- verification
# (policy, child): verified, reason fragment
EXPECTED = {
    ("check", "G1"): (False, "the child commands CT below its lower limit"),
    ("check", "G4"): (False, "the child commands CT below its lower limit"),
    ("saturate", "G1"): (False, "the child diverged"),
    ("saturate", "G4"): (True, "trustable"),
    ("ignore", "G1"): (True, "trustable"),
    ("ignore", "G4"): (True, "trustable"),
}
# the unsaturated children's worst CT command below 0: (violation, tolerance, when)
CT_DIP = {"G1": (0.022, 0.003, 3.15), "G4": (0.0093, 0.0015, 3.43)}


@pytest.mark.parametrize(("policy", "child"), list(EXPECTED))
def test_verification_of_the_paper_switches(by_policy, policy, child, aircraft):
    tr = by_policy[policy]
    assert tr.parent == "G3"
    assert tr.ttt_children == ["G1", "G4"]  # the criterion does not depend on the policy
    c = tr.candidates[child]
    v = c.verification
    verified, fragment = EXPECTED[policy, child]
    assert v.verified is verified
    assert fragment in v.reason
    assert (v.reason == "trustable") is verified
    assert c.agree is verified  # eq. 19 says yes for both
    assert (v.parent, v.child, v.t_d, v.input_policy, v.horizon) == ("G3", child, T_D, policy, 30.0)
    assert v.trajectory.switch_times == (T_D,)
    assert v.monitor.controller == v.trajectory.active
    if policy == "saturate" and child == "G1":
        assert not v.converged
        assert not v.trajectory.completed
        assert v.trajectory.t_end == pytest.approx(3.87, abs=0.03)
        assert "angle of attack alpha" in v.reason
        assert "left the envelope" in v.reason
        assert v.final_distance > 0.1
        assert v.max_real_eig > 0
        assert not v.hurwitz
        return
    assert v.converged
    assert v.trajectory.completed
    assert v.trajectory.t_end == T_D + 30.0
    assert v.final_distance < 1e-6
    assert_allclose(v.trajectory.states[-1], tr.fcms[child].state, rtol=0, atol=1e-6)
    assert v.hurwitz
    assert v.max_real_eig < 0
    after = np.array([a == child for a in v.trajectory.active])
    assert v.max_real_eig == pytest.approx(v.monitor.max_real_eig[after].max(), rel=1e-12)
    if policy == "saturate":
        assert v.trajectory.input_report.saturated
        assert v.trajectory.inputs[:, 0].min() >= 0.0  # flown clipped
        assert v.trajectory.commands[:, 0].min() < 0.0  # though commanded below
        return
    dip, tol, when = CT_DIP[child]
    assert not v.inputs_within_limits
    assert v.worst_input == "CT"
    assert v.worst_input_violation == pytest.approx(dip, abs=tol)
    assert v.worst_input_time == pytest.approx(when, abs=0.02)
    assert v.trajectory.inputs[:, 0].min() == pytest.approx(-v.worst_input_violation, abs=1e-15)
    if policy == "check":
        assert f"by {v.worst_input_violation:.3g} at t = {v.worst_input_time:.3g} s" in v.reason


def test_switch_point_and_child_flights_are_scipys(by_policy, at_t_d, aircraft, controllers):
    """x_p(t_d) is G3's state at t_d by scipy's flight; after it, each unsaturated child flies
    as scipy flies it from there (``check`` and ``ignore`` alike: the policy only judges)."""
    xp = at_t_d["G3"][0]
    for k in ("G1", "G4"):
        ref = _flight(aircraft, controllers[k], np.r_[xp, 0.0, 0.0], T_D, T_D + 30.0, dense_output=True)
        for pol in ("check", "ignore"):
            v = by_policy[pol].candidates[k].verification
            assert_allclose(v.x_dp, xp, rtol=0, atol=1e-7, err_msg=k)
            tr = v.trajectory
            i, j = np.flatnonzero(tr.time == T_D)
            assert (tr.active[i], tr.active[j]) == ("G3", k)
            assert_allclose(tr.states[j], v.x_dp, rtol=0, atol=0)
            after = tr.time >= T_D
            after[i] = False
            assert_allclose(
                tr.states[after], ref.sol(tr.time[after])[:4].T, rtol=0, atol=1e-6, err_msg=(k, pol)
            )


def test_krasovskii_is_reported_not_decisive(by_policy):
    g4 = by_policy["ignore"].candidates["G4"].verification
    assert g4.verified
    assert not g4.krasovskii_decreasing
    assert g4.max_V_K_dot > 0
    assert g4.krasovskii_first_increase == pytest.approx(3.22, abs=0.02)
    g1 = by_policy["ignore"].candidates["G1"].verification
    assert g1.verified
    assert g1.krasovskii_decreasing
    assert g1.krasovskii_first_increase is None
    assert g1.max_V_K_dot <= 0


# --------------------------------------------------------------------------- disagreements
def test_criterion_yes_verification_no(far):
    assert far.parent == "G3"
    assert not far.auto
    assert far.sigma_max["G3"] == pytest.approx(2.94, rel=0.01)
    assert far.sigma_max["G4"] == pytest.approx(82.4, rel=0.01)
    c = far.candidates["G4"]
    assert c.ttt is True
    assert c.verification.verified is False
    assert "the child diverged" in c.verification.reason
    assert not c.verification.converged
    assert c.agree is False
    d = c.to_dict()
    assert d["criterion_agrees"] is False
    assert d["ttt"] is True
    assert d["verified"] is False


def test_criterion_no_verification_yes(g3_g2):
    c = g3_g2.candidates["G2"]
    assert g3_g2.sigma_max["G2"] == pytest.approx(MEASURED_SIGMA["G2"], abs=2e-4)
    assert g3_g2.sigma_max["G2"] < g3_g2.sigma_max["G3"]
    assert c.ttt is False
    assert c.sstt is False
    v = c.verification
    assert v.verified is True
    assert v.reason == "trustable"
    assert v.inputs_within_limits
    assert v.worst_input_violation == 0.0
    assert v.worst_input is None
    assert v.final_distance < 1e-6
    after = np.array([a == "G2" for a in v.trajectory.active])
    assert v.trajectory.inputs[after, 0].min() > 0.005  # C_T stays positive: 0.0122
    assert c.agree is False
    assert c.to_dict()["criterion_agrees"] is False


# --------------------------------------------------------------------------- criterion pieces
@pytest.mark.parametrize(
    ("sp", "sd", "expected"),
    [
        ([1, 1, 3, 3, 1, 1], [2] * 6, [(0.0, 0.5), (2.0, 2.5)]),
        ([3, 1, 3, 3, 3, 1], [2] * 6, [(0.5, 0.5), (2.5, 2.5)]),
        ([1] * 6, [2] * 6, [(0.0, 2.5)]),
        ([3] * 6, [2] * 6, []),
        ([2, 1, 2, 1, 2, 2], [2] * 6, [(0.5, 0.5), (1.5, 1.5)]),  # equal is not below
        ([1] * 6, [2, 2, np.nan, np.nan, 2, 2], [(0.0, 0.5), (2.0, 2.5)]),
    ],
)
def test_criterion_windows_synthetic(sp, sd, expected):
    t = np.arange(6) * 0.5
    got = criterion_windows(t, np.asarray(sp, float), np.asarray(sd, float))
    assert got == expected
    assert all(isinstance(a, float) and isinstance(b, float) for a, b in got)


def test_criterion_windows_empty():
    assert criterion_windows([], [], []) == []


def test_sstt_uses_the_parents_auxiliary_equilibrium(eq23, g3_g2, controllers):
    """x_a of G3 by scipy's root of the numpy closed loop, σmax(E(x_a)) by numpy."""
    c = controllers["G3"]
    xa = root(lambda x: _f(c, x), c.x_ref, tol=1e-14).x
    assert np.linalg.norm(_f(c, xa)) < 1e-10
    assert_allclose(eq23.fcms["G3"].state, xa, rtol=0, atol=1e-9)
    assert eq23.sigma_parent_aux == pytest.approx(_numpy_sigma(c, xa), abs=1e-6)
    assert eq23.sigma_parent_aux == pytest.approx(0.1737, abs=2e-4)
    # x_p(t_d) is near x_a but not on it: the two parent values differ
    assert abs(eq23.sigma_parent_aux - eq23.sigma_max["G3"]) > 1e-5
    for tr in (eq23, g3_g2):
        for k, c in tr.candidates.items():
            assert c.sstt is bool(tr.sigma_parent_aux < tr.sigma_max[k]), k
    assert eq23.candidates["G1"].sstt and eq23.candidates["G4"].sstt
    assert not g3_g2.candidates["G2"].sstt


def test_ttt_and_sstt_differ_early_in_the_transient(controllers, x0):
    """At t_d = 0.1 s the parent G3 is still near x_ref: σ_G3(x_p(t_d)) is below both
    children's, but σ_G3 at its auxiliary equilibrium (0.174) is above them: eq. 19 passes,
    eq. 20 does not."""
    tr = transcription({n: controllers[n] for n in ("G3", "G1", "G4")}, x0, 0.1, parent="G3")
    assert tr.sigma_parent_aux == pytest.approx(0.1737, abs=2e-4)
    for k in ("G1", "G4"):
        c = tr.candidates[k]
        assert tr.sigma_max["G3"] < c.sigma_max < tr.sigma_parent_aux, k
        assert c.ttt is True
        assert c.sstt is False
        # switching this early the children's thrust stays positive: trustable
        assert c.verification.verified is True
        assert c.verification.reason == "trustable"


# --------------------------------------------------------------------------- flights that end early
def test_parent_that_does_not_reach_t_d_raises(controllers):
    with pytest.raises(TrustUAVError, match=r"the parent G1 flown from x0 does not reach t_d = 0\.15 s") as e:
        transcription(controllers, DIVERGE_X0, DIVERGE_T_D, parent="G1")
    assert "left the envelope" in str(e.value)
    assert "pick another x0 or t_d" in str(e.value)


def test_child_that_diverges_before_t_d(diverging_child):
    tr = diverging_child
    assert tr.trajectories["G1"].t_end < DIVERGE_T_D
    assert np.isnan(tr.sigma_max["G1"])
    assert tr.parent == "G2"  # the smallest σmax among those that reach t_d (11.8; G3 12.2)
    reachable = {n: s for n, s in tr.sigma_max.items() if np.isfinite(s)}
    assert set(reachable) == {"G2", "G3", "G4"}
    assert tr.parent == min(reachable, key=reachable.get)
    c = tr.candidates["G1"]
    assert np.isnan(c.sigma_max)
    assert c.ttt is False
    assert c.sstt is False
    assert "G1" not in tr.ttt_children
    d = json_safe(tr.to_dict())
    assert d["sigma_max"]["G1"] is None
    json.dumps(d, allow_nan=False)


def test_smallest_sigma_ignores_controllers_that_did_not_reach_t_d(diverging_child):
    tr = diverging_child
    assert next(iter(tr.sigma_max)) == "G1"
    assert tr.smallest_sigma == tr.parent == "G2"
    assert tr.to_dict()["smallest_sigma"] == "G2"


# --------------------------------------------------------------------------- bad input
def test_bad_input_policy_raises(controllers, x0):
    with pytest.raises(TrustUAVError, match="input_policy must be one of"):
        verify_switch(controllers["G3"], controllers["G1"], x0, T_D, input_policy="clip")
    with pytest.raises(TrustUAVError, match=r"input_policy must be one of .*'clip'"):
        transcription({n: controllers[n] for n in ("G3", "G1")}, x0, T_D, parent="G3", input_policy="clip")


def test_other_bad_arguments_raise(controllers, x0):
    with pytest.raises(TrustUAVError, match="t_d must be positive"):
        verify_switch(controllers["G3"], controllers["G1"], x0, 0.0)
    with pytest.raises(TrustUAVError, match="no controllers given"):
        transcription({}, x0, T_D)
    with pytest.raises(TrustUAVError, match="parent 'G9' is not among the controllers"):
        transcription(controllers, x0, T_D, parent="G9")
    with pytest.raises(TrustUAVError, match="child 'G9' is not among the controllers"):
        transcription(controllers, x0, T_D, parent="G3", children=["G9"])


# --------------------------------------------------------------------------- CLI
def test_cli_trust_json_contract(runner, at_t_d):
    d = ok_json(runner, ["trust", "--parent", "G3", "--children", "G1,G4", "--t-d", "3", "--json"])
    assert d["parent"] == "G3"
    assert d["t_d"] == 3.0
    assert isinstance(d["t_d"], float)
    assert set(d["sigma_max"]) == {"G3", "G1", "G4"}
    assert all(isinstance(v, float) for v in d["sigma_max"].values())
    assert set(d["candidates"]) == {"G1", "G4"}
    types = {
        "ttt": bool,
        "sstt": bool,
        "verified": bool,
        "reason": str,
        "final_distance": float,
        "max_real_eig": float,
    }
    for k, cand in d["candidates"].items():
        for key, typ in types.items():
            assert isinstance(cand[key], typ), (k, key)
        assert cand["ttt"] is (at_t_d["G3"][1] < at_t_d[k][1]) is True  # eq. 19 by hand
        assert cand["verified"] is False
        assert EXPECTED["check", k][1] in cand["reason"]
        assert cand["final_distance"] < 1e-6
        assert cand["max_real_eig"] < 0
    for n, s in d["sigma_max"].items():
        assert s == pytest.approx(at_t_d[n][1], abs=1e-6), n
    assert d["children"] == ["G1", "G4"]


def test_cli_trust_auto_picks_smallest_sigma(runner, at_t_d):
    d = ok_json(runner, ["trust", "--auto", "--controllers", "paper", "--t-d", "3", "--json"])
    assert set(d["sigma_max"]) == {"G1", "G2", "G3", "G4"}
    for n, s in MEASURED_SIGMA.items():
        assert d["sigma_max"][n] == pytest.approx(s, abs=2e-4)
        assert d["sigma_max"][n] == pytest.approx(at_t_d[n][1], abs=1e-6), n
    assert d["parent"] == "G2" == min(at_t_d, key=lambda n: at_t_d[n][1])
    assert d["auto"] is True
    assert set(d["candidates"]) == {"G1", "G3", "G4"}
    # G2 has the smallest σmax, so eq. 19 passes every other controller
    assert all(c["ttt"] for c in d["candidates"].values())


def test_cli_trust_prints_the_disagreement(runner, aircraft, controllers):
    args = ["trust", "--parent", "G3", "--children", "G4", "--t-d", "0.1", "--x0", "21.021,0,0,1.0"]
    res = runner.invoke(app, args)
    assert res.exit_code == 0, (res.output, res.exception)
    text = " ".join(res.stdout.split())
    assert "G4: the TTT criterion says yes but verification says no" in text
    assert "the child diverged" in text
    d = ok_json(runner, [*args, "--json"])
    assert d["candidates"]["G4"]["criterion_agrees"] is False
    assert d["candidates"]["G4"]["ttt"] is True
    assert d["candidates"]["G4"]["verified"] is False
    x = _flight(aircraft, controllers["G4"], np.r_[FAR_X0, 0.0, 0.0], 0.0, 0.1).y[:4, -1]
    assert d["sigma_max"]["G4"] == pytest.approx(_numpy_sigma(controllers["G4"], x), abs=1e-5)


def test_cli_trust_agreeing_switch_prints_no_disagreement(runner):
    args = ["trust", "--parent", "G3", "--children", "G4", "--t-d", "3", "--input-policy", "ignore"]
    res = runner.invoke(app, args)
    assert res.exit_code == 0, (res.output, res.exception)
    text = " ".join(res.stdout.split())
    assert "G4: trustable" in text
    assert "the criterion says" not in text


@pytest.mark.parametrize(
    ("args", "fragment"),
    [
        (["trust", "--parent", "G3", "--auto"], "--parent and --auto exclude each other"),
        (["trust"], "give --parent NAME, or --auto"),
        (["trust", "--parent", "G9"], "no controller named 'G9'"),
        (
            ["trust", "--parent", "G3", "--children", "G4", "--input-policy", "clip"],
            "-input-policy must be one of",
        ),
    ],
)
def test_cli_trust_errors(runner, args, fragment):
    msg = fails(runner, args)
    assert msg.startswith("error:")
    assert fragment in msg


def test_switch_to_itself_is_refused(controllers, x0):
    with pytest.raises(TrustUAVError, match="child must differ from the parent; both are G3"):
        verify_switch(controllers["G3"], controllers["G3"], x0, 3.0)


def test_bad_input_policy_is_refused_before_flying(controllers, x0, monkeypatch):
    import trustuav.analysis.trust as trust_mod

    def no_flight(*args, **kwargs):
        raise AssertionError("flew before checking input_policy")

    monkeypatch.setattr(trust_mod, "simulate_many", no_flight)
    with pytest.raises(TrustUAVError, match="input_policy must be one of"):
        transcription(controllers, x0, 3.0, input_policy="clip")


def test_cli_auto_chooses_the_parent_among_the_named_children(runner):
    d = ok_json(runner, ["trust", "--auto", "--children", "G1,G3,G4", "--t-d", "3", "--json"])
    assert d["parent"] == "G3"
    assert set(d["sigma_max"]) == {"G1", "G3", "G4"}
    assert set(d["candidates"]) == {"G1", "G4"}


def test_the_solver_options_reach_every_flight_of_a_verification(controllers, x0):
    """verify_switch passes its SolverOptions to the parent's and the child's flights: another
    solver at tighter tolerances gives the same verdict and x_dp within its tolerance, and a
    step budget too small to reach t_d stops the parent (the verdict says so)."""
    from trustuav.options import SolverOptions

    base = verify_switch(controllers["G3"], controllers["G2"], x0, 1.0, horizon=5.0)
    tight = verify_switch(
        controllers["G3"], controllers["G2"], x0, 1.0, horizon=5.0,
        solver_options=SolverOptions(solver="dopri8", rtol=1e-11, atol=1e-13),
    )  # fmt: skip
    assert tight.verified == base.verified
    np.testing.assert_allclose(tight.x_dp, base.x_dp, rtol=0, atol=1e-8)
    starved = verify_switch(
        controllers["G3"], controllers["G2"], x0, 1.0, horizon=5.0, solver_options=SolverOptions(max_steps=3)
    )
    assert not starved.verified
    assert "did not reach t_d" in starved.reason and "step budget of 3 steps" in starved.reason
