"""The guarantee under uncertainty (docs/supervisor.md, *Uncertainty*): the variants are the
nominal aircraft, every corner of the declared box (at a few gust phases) and N random draws;
a switch is verified only when all pass, and the log states what that guarantees in numbers
(the scenario bound ε = ln(1/δ)/N at confidence 1 − δ)."""

from __future__ import annotations

import dataclasses
import itertools
import math
import re

import numpy as np
import pytest

from trustuav.errors import TrustUAVError

BOX = {"mass": 0.01, "CL_alpha": 0.10, "Cm_alpha": 0.10}


def _params():
    from trustuav.supervisor import fcm_set

    return fcm_set(__import__("trustuav").paper_controllers()).params


def test_the_corners_are_exactly_the_box_corners_at_each_gust_phase():
    """Variants 1 … 2^k·P are the 2^k corners of the box (itertools.product of 1 ∓ r, the
    parameters in the order declared), each at the P gust phases 2πj/P; the random draws
    after them are the seeded draws of before (the same generator calls, replayed here)."""
    from trustuav.supervisor.uncertainty import sample_variants

    p = _params()
    box = {"mass": 0.01, "CL_alpha": 0.1, "Cm_alpha": 0.05, "Iyy": 0.0}  # Iyy: no spread, no corner
    P, n, seed = 3, 9, 11
    var = sample_variants(p, n, seed=seed, relative=box, gust=(0.02, 0.001), corners=True, corner_phases=P)
    k = 3
    assert var.n_corners == 2**k * P and var.n_random == n - 1 and var.count == 1 + 2**k * P + n - 1
    corners = list(itertools.product(*[(1 - box[f], 1 + box[f]) for f in ("mass", "CL_alpha", "Cm_alpha")]))
    got = np.column_stack([var.scales[f][1 : 1 + var.n_corners] for f in ("mass", "CL_alpha", "Cm_alpha")])
    np.testing.assert_array_equal(got, np.repeat(np.array(corners), P, axis=0))
    np.testing.assert_array_equal(var.scales["Iyy"][: 1 + var.n_corners], 1.0)
    phase = np.asarray(var.wind.phase)
    np.testing.assert_allclose(phase[1 : 1 + var.n_corners, 0], np.tile(2 * np.pi * np.arange(P) / P, 2**k))
    np.testing.assert_array_equal(phase[1 : 1 + var.n_corners, 0], phase[1 : 1 + var.n_corners, 1])
    # the aircraft numbers of each corner are the nominal ones scaled
    for f in ("mass", "CL_alpha", "Cm_alpha"):
        np.testing.assert_allclose(
            np.asarray(getattr(var.params, f)), np.asarray(getattr(p, f)) * var.scales[f], rtol=1e-15
        )
    # variant 0 is the nominal aircraft at phase 0; the random draws are the generator's
    rng = np.random.default_rng(seed)
    drawn = {f: 1 + rng.uniform(-r, r, n - 1) for f, r in box.items()}
    drawn_phase = rng.uniform(0, 2 * np.pi, (n - 1, 2))
    for f in box:
        assert var.scales[f][0] == 1.0
        np.testing.assert_array_equal(var.scales[f][1 + var.n_corners :], drawn[f])
    np.testing.assert_array_equal(phase[0], 0.0)
    np.testing.assert_array_equal(phase[1 + var.n_corners :], drawn_phase)
    kinds = [var.kind(v) for v in range(var.count)]
    assert kinds == ["nominal"] + ["corner"] * var.n_corners + ["random"] * (n - 1)
    np.testing.assert_array_equal(var.is_corner(), np.array(kinds) == "corner")
    # without a gust a phase changes nothing: one per corner; corners = False: none
    assert sample_variants(p, n, seed=seed, relative=box, corners=True, corner_phases=P).n_corners == 2**k
    assert sample_variants(p, n, seed=seed, relative=box).n_corners == 0  # the call of before: no corners


def test_too_many_corners_and_bad_settings_are_clear_errors():
    from trustuav.supervisor.mission import MissionError, mission_from_dict
    from trustuav.supervisor.uncertainty import MAX_CORNER_FIELDS, UNCERTAIN_FIELDS, sample_variants

    many = {f: 0.01 for f in UNCERTAIN_FIELDS[: MAX_CORNER_FIELDS + 1]}
    with pytest.raises(TrustUAVError, match=r"has 2\^7 = 128 corners.*at most 6.*corners = false"):
        sample_variants(_params(), 2, relative=many, corners=True)
    assert sample_variants(_params(), 2, relative=many).n_corners == 0
    base = {"initial_fcm": "G3", "duration": 1.0}
    with pytest.raises(MissionError, match=r"has 2\^7 = 128 corners"):
        mission_from_dict(base | {"uncertainty": {"relative": many}})
    for bad in (0.0, 1.0, -0.1):
        with pytest.raises(MissionError, match=r"uncertainty\.delta"):
            mission_from_dict(base | {"uncertainty": {"delta": bad}})
        with pytest.raises(TrustUAVError, match=r"delta must be in \(0, 1\)"):
            sample_variants(_params(), 2, delta=bad)
    with pytest.raises(MissionError, match=r"uncertainty\.corner_phases"):
        mission_from_dict(base | {"uncertainty": {"corner_phases": 0}})


def test_the_scenario_bound_and_the_words_that_state_it():
    """ε = ln(1/δ)/N: were P(failure) ≥ ε, N passing draws would have probability (1 − ε)^N
    ≤ δ, so ε is at least the exact root 1 − δ^(1/N); the guarantee's words carry these
    numbers, for the mission's own δ."""
    from trustuav.supervisor.uncertainty import sample_variants, scenario_epsilon

    for n, delta in [(1, 0.5), (31, 1e-3), (64, 1e-3), (500, 1e-6)]:
        eps = scenario_epsilon(n, delta)
        assert math.isclose(eps * n, -math.log(delta), rel_tol=1e-14)
        assert (1 - min(eps, 1.0)) ** n <= delta * (1 + 1e-12)
        assert 1 - delta ** (1 / n) <= eps
    with pytest.raises(TrustUAVError, match="n_random"):
        scenario_epsilon(0)
    delta = 0.01
    var = sample_variants(
        _params(), 41, relative=BOX, gust=(0.02, 0.0), corners=True, corner_phases=2, delta=delta
    )
    g = var.guarantee()
    assert (g.corners, g.corner_phases, g.random) == (8, 2, 40)
    m = re.fullmatch(
        r"verified at the (\d+) corners \((\d+) gust phases each\) and (\d+) random variants: "
        r"P\(failure\) ≤ ([0-9.]+) at confidence ([0-9.]+)",
        g.text,
    )
    assert m, g.text
    assert [int(m[i]) for i in (1, 2, 3)] == [8, 2, 40]
    assert float(m[4]) == pytest.approx(math.log(1 / delta) / 40, rel=5e-3)
    assert float(m[5]) == 1 - delta
    only_corners = sample_variants(_params(), 1, relative=BOX, corners=True).guarantee()
    assert only_corners.epsilon is None and "no bound on P(failure)" in only_corners.text


@pytest.fixture(scope="module")
def hold_decision():
    """The state in which profile-uncertain.toml reaches 106 m and asks for the hold (G2 → G3),
    flown by the mission itself with the random variants alone (the verification before the
    corners), which took that switch."""
    from test_supervisor import _mission
    from trustuav.supervisor import run_mission

    m = _mission("profile-uncertain.toml", duration=27.0, uncertainty={"corners": False})
    res = run_mission(m)
    sw = [e for e in res.switches() if (e["from"], e["to"]) == ("G2", "G3")]
    assert sw, [(e["t"], e["from"], e["to"]) for e in res.switches()]
    return m, sw[0]


def test_a_failing_corner_is_caught_where_the_random_variants_pass(hold_decision):
    """At the mission's G2 → G3 decision the random variants all pass (the switch the mission
    took), but at the corner mass ×0.99, C_Lα ×0.90 G3 commands C_T below its limit 0: with
    the corners the supervisor does not verify the switch, says which corner fails, and
    states no guarantee. scipy flies that corner (its gust phase too) from the same state,
    with tight tolerances, and finds C_T below 0 at the time the supervisor reports."""
    from scipy.integrate import solve_ivp

    from test_monitor import _dynamics as numpy_dynamics
    from test_supervisor import _mission
    from trustuav.supervisor import Supervisor

    m_old, sw = hold_decision
    t, x, pos = sw["t"], np.asarray(sw["state"]), np.asarray(sw["position"])
    ins = {"do": "fcm", "fcm": "G3"}
    m = _mission("profile-uncertain.toml")
    var = m.fcms.variants
    assert var.n_corners == 8 * 4 and var.n_random == m_old.fcms.variants.n_random
    verdicts = {}
    for label, mm in (("random only", m_old), ("with the corners", m)):
        sup = Supervisor(mm.fcms, "G2", settings=mm.settings, position0=list(pos))
        cand = next(c for c in sup.decide(ins, t, x).candidates if c["name"] == "G3")
        verdicts[label] = cand
    old, new = verdicts["random only"], verdicts["with the corners"]
    assert old["verified"] and old["variants_failed"] == 0
    assert old["guarantee"] == m_old.fcms.variants.guarantee().text and "random variants" in old["guarantee"]
    assert not new["verified"] and new["guarantee"] is None
    assert new["corners_failed"] >= 1 and new["corners_failed"] == new["variants_failed"]  # the random pass
    assert new["verdict"] == "input_limit"
    w = re.search(
        r"G3 would command CT below its lower limit 0 at t = ([0-9.]+) s for variant (\d+) "
        r"\(corner \d+ of 8: mass ×([0-9.]+), CL_alpha ×([0-9.]+), Cm_alpha ×([0-9.]+), gust phase",
        new["reason"],
    )
    assert w, new["reason"]
    v = int(w[2])
    assert var.kind(v) == "corner"
    assert float(w[3]) == pytest.approx(1 - BOX["mass"]) and float(w[4]) == pytest.approx(1 - BOX["CL_alpha"])

    # scipy: that corner's aircraft and wind, G3's law, from the decision state
    ac = m.aircraft.replace(**{f: getattr(m.aircraft, f) * var.scales[f][v] for f in var.scales})
    w_ = var.wind
    const, amp = np.asarray(w_.const)[v], np.asarray(w_.amp)[v]
    omega, phase = float(np.asarray(w_.omega)[v]), np.asarray(w_.phase)[v]
    c = m.fcms["G3"].controller
    G, xr, ur = np.asarray(c.gain), np.asarray(c.x_ref), np.asarray(c.u_ref)
    CT = lambda s, z: float((ur - G @ (z - xr))[0])  # noqa: E731

    def rhs(s, z):
        d = const + amp * np.sin(omega * s + phase)
        return numpy_dynamics(ac, z, ur - G @ (z - xr)) + np.r_[d, 0.0, 0.0]

    CT.direction, CT.terminal = -1, False
    sol = solve_ivp(
        rhs, (t, t + m.settings.horizon), x, method="DOP853", rtol=1e-11, atol=1e-13,
        dense_output=True, events=CT,
    )  # fmt: skip
    assert sol.success, sol.message
    ts = np.linspace(t, t + m.settings.horizon, 4001)
    cmd = np.array([CT(s, z) for s, z in zip(ts, sol.sol(ts).T)])
    lo = float(m.fcms.u_lower[0])
    assert cmd.min() < lo - 1e-4, cmd.min()
    assert sol.t_events[0].size >= 1
    # the supervisor's flight stops at the end of the solver step that crosses (no root finder,
    # docs/supervisor.md, *Speed*): at or after scipy's crossing, within a step (printed to 4 digits)
    t_cross, t_said = float(sol.t_events[0][0]), float(w[1])
    assert t_cross - 0.006 <= t_said <= t_cross + 0.1, (t_cross, t_said)
    # the nominal aircraft (phase 0) from the same state keeps C_T above its limit
    nom = dataclasses.replace(m.aircraft)
    sol0 = solve_ivp(
        lambda s, z: numpy_dynamics(nom, z, ur - G @ (z - xr))
        + np.r_[np.asarray(w_.const)[0] + np.asarray(w_.amp)[0] * np.sin(omega * s), 0.0, 0.0],
        (t, t + m.settings.horizon), x, method="DOP853", rtol=1e-11, atol=1e-13, dense_output=True,
    )  # fmt: skip
    assert min(CT(s, z) for s, z in zip(ts, sol0.sol(ts).T)) > lo


def test_a_verified_switch_states_the_guarantee_in_numbers():
    """The first switch of profile-uncertain.toml (G3 → G2 at 2 s) verifies at every variant,
    corners included; its log line states the guarantee with the mission's counts and δ."""
    from test_supervisor import _mission
    from trustuav.supervisor import run_mission

    m = _mission("profile-uncertain.toml", duration=3.0)
    res = run_mission(m)
    sw = res.switches()
    assert [(e["from"], e["to"]) for e in sw] == [("G3", "G2")]
    check = res.events[res.events.index(sw[0]) - 1]
    cand = next(c for c in check["candidates"] if c["name"] == "G2")
    var, u = m.fcms.variants, m.spec.uncertainty
    assert cand["verified"] and cand["variants"] == var.count == 1 + 8 * u.corner_phases + u.variants - 1
    eps = math.log(1 / u.delta) / (u.variants - 1)
    words = (
        f"verified at the 8 corners ({u.corner_phases} gust phases each) and {u.variants - 1} random "
        f"variants: P(failure) ≤ {eps:.3g} at confidence {1 - u.delta:g}"
    )
    assert cand["guarantee"] == words
    assert sw[0]["reason"].endswith(words)
