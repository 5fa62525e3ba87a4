"""Certificates first (docs/supervisor.md, *Certificates first*): a decision state inside a
candidate's proof certificate switches to it without a flight, and says so; outside, the
flights decide as before; a certificate that does not hold under the input policy, a mission's
tighter limits, or an uncertain FCM set is not used; a switch a flight refutes is never
certified."""

from __future__ import annotations

import json

import numpy as np
import pytest

from trustuav.errors import TrustUAVError

S = np.array([0.005, 0.0005, 0.0005, 0.001])
"""The hand-built ellipsoids' half-axes along [V, α, θ, q] (m/s, rad, rad, rad/s): small enough
that G4's commands stay within the paper's limits on them (CT ≥ 0)."""


def _hand_certificate(fcm, name, *, input_policy="check", guarantee="proof", level=1.0, scale=None):
    """A hand-built quadratic "certificate" about ``fcm``'s x_a: the ellipsoid
    ``Σ (e_i / scale_i)² ≤ level``. Nothing proves it: it exists ONLY to test the supervisor's
    decision logic (which certificate it uses, when it skips a flight, what it logs), never what a
    certificate guarantees."""
    from trustuav.certify.certificate import Certificate

    s = np.array(S if scale is None else scale, float)
    return Certificate(
        fcm=name,
        center=np.asarray(fcm.state, float).copy(),
        method="quadratic",
        guarantee=guarantee,
        input_policy=input_policy,
        V_spec={"kind": "quadratic", "P": np.diag(1.0 / s**2).tolist()},
        level=float(level),
        box=4 * s,
    )


def _counting(sup):
    """Count the supervisor's verification flights and σmax(E) calls."""
    calls = {"verify": 0, "sigmas": 0}
    ver = sup._verifier
    verify, sigmas = ver.verify_states, ver.sigmas

    def counted_verify(*a, **k):
        calls["verify"] += 1
        return verify(*a, **k)

    def counted_sigmas(*a, **k):
        calls["sigmas"] += 1
        return sigmas(*a, **k)

    ver.verify_states, ver.sigmas = counted_verify, counted_sigmas
    return calls


@pytest.fixture(scope="module")
def nominal(controllers):
    from trustuav.supervisor import fcm_set

    return fcm_set(controllers)


def _supervisor(fcms, certs, **settings):
    from trustuav.supervisor import Settings, Supervisor

    s = Settings(**({"two_hop": False} | settings))
    return Supervisor(fcms, "G3", settings=s, certificates=certs)


def test_a_state_inside_a_certificate_switches_without_a_flight(nominal):
    """Inside G4's (hand-built) certificate by the margin: G4 is taken without a flight or a σ
    call, the events say "certified … switched without flying", with the guarantee "proof" and
    ``certified`` right after ``verified``; the decision agrees with certify.switch.inside_box
    and with the ellipsoid's own inequality, computed here."""
    from trustuav.certify.switch import inside_box, solver_margin

    cert = _hand_certificate(nominal["G4"], "G4")
    sup = _supervisor(nominal, {"G4": cert})
    calls = _counting(sup)
    x = nominal["G4"].state + S * np.array([0.5, 0.25, -0.25, 0.25])
    e = (x - cert.center) / S
    assert e @ e < 0.5  # well inside the unit ellipsoid, by far more than the margin (~2e-4 in V)
    assert inside_box(cert, x, solver_margin(x, sup.settings.rtol, sup.settings.atol))[0]

    sup.request({"do": "fcm", "fcm": ["G1", "G4"]})  # G1 first: it has no certificate
    sup.step(0.0, x)
    assert sup.active == "G4"
    assert calls == {"verify": 0, "sigmas": 0}
    check, switch = (e.to_dict() for e in sup.events[1:3])
    for ev in (check, switch):
        keys = list(ev)
        assert keys[keys.index("verified") + 1] == "certified"
        assert ev["verified"] is True and ev["certified"] is True
    assert switch["reason"].startswith(
        "certified: x is inside G4's quadratic proof certificate (check); switched without flying"
    )
    assert switch["guarantee"] == "proof" and switch["certification"]["guarantee"] == "proof"
    g1, g4 = check["candidates"]
    assert [g1["name"], g4["name"]] == ["G1", "G4"]
    assert g1["verified"] is None and g1["certified"] is False and "no certificate" in g1["reason"]
    assert g4["verdict"] == "certified" and g4["sigma"] is None and g4["certified"] is True
    V = float(np.sum(e**2))
    assert f"V(x − x_a) = {V:.3g}" in g4["reason"]
    json.dumps(check, allow_nan=False)  # the log line is plain JSON


def test_the_rows_of_a_certified_decision_follow_the_order_and_the_settings(nominal):
    """The rows of the candidates not flown are memoised (the same for every decision the
    certificate settles): they follow the instruction's order, and a change of settings (a
    state bound the certificate's set crosses) builds the table and the decision anew."""
    from trustuav.supervisor import Settings

    cert = _hand_certificate(nominal["G4"], "G4")
    sup = _supervisor(nominal, {"G4": cert})
    x = nominal["G4"].state + S * np.array([0.25, 0.0, 0.0, 0.0])
    a = sup.decide({"do": "fcm", "fcm": ["G1", "G4", "G2"]}, 0.0, x)
    b = sup.decide({"do": "fcm", "fcm": ["G1", "G4", "G2"]}, 1.0, x + S * np.array([0.0, 0.1, 0.0, 0.0]))
    assert a.certified and b.certified and [c.name for c in a.candidates] == ["G1", "G4", "G2"]
    assert [c.rank for c in a.candidates] == [1, 2, 3]
    assert a.candidates[0] is b.candidates[0] and a.candidates[2] is b.candidates[2]
    assert a.candidates[1].reason != b.candidates[1].reason  # V(x − x_a) of each state
    assert "G4's certificate decided" in a.candidates[0].reason
    assert a.candidates[2].reason == "not verified: G4, preferred to it, is certified"
    c = sup.decide({"do": "fcm", "fcm": ["G4", "G1"]}, 0.0, x)
    assert [(r.name, r.rank) for r in c.candidates] == [("G4", 1), ("G1", 2)]
    assert c.candidates[1].reason == "not verified: G4, preferred to it, is certified"
    inf, v_a = float("inf"), float(nominal["G4"].state[0])
    sup.settings = Settings(two_hop=False, x_upper=(v_a + 0.5 * S[0], inf, inf, inf))
    d = sup.decide({"do": "fcm", "fcm": ["G1", "G4", "G2"]}, 0.0, x)
    assert not d.certified and d.flown
    assert "outside the state bounds" in sup.certificates.table(sup.settings)["G4"]


def test_the_command_range_over_the_set_is_the_ellipsoids(nominal):
    """The commands' range the supervisor proves over a certificate's set (the ellipsoid's
    support function) is the extreme of u = u_ref − G (x − x_ref) over many states on the
    ellipsoid's boundary, computed here; and a mission's CT limit inside that range makes the
    certificate unusable (the flights decide)."""
    from trustuav.supervisor import fcm_set

    m = nominal["G4"]
    cert = _hand_certificate(m, "G4")
    sup = _supervisor(nominal, {"G4": cert})
    u = sup.certificates.table(sup.settings)["G4"]
    s = S
    d = np.random.default_rng(1).normal(size=(200_000, 4))
    X = m.state + s * d / np.linalg.norm(d, axis=1, keepdims=True)  # on the boundary
    U = np.asarray(m.controller.u_ref) - (X - m.controller.x_ref) @ np.asarray(m.controller.gain).T
    tol = 2e-3 * np.ptp(U, axis=0)
    assert np.all(np.abs(u.u_range[:, 0] - U.min(axis=0)) <= tol)
    assert np.all(np.abs(u.u_range[:, 1] - U.max(axis=0)) <= tol)
    assert np.all(u.u_range[:, 0] <= U.min(axis=0) + 1e-15)  # a bound: nothing on the set beyond it
    assert np.all(u.u_range[:, 1] >= U.max(axis=0) - 1e-15)

    hi = np.array([0.5 * (m.input[0] + u.u_range[0, 1]), 0.35])  # CT's limit inside the set's range
    tight = fcm_set(nominal_controllers(nominal), u_lower=[0.0, -0.35], u_upper=hi)
    sup2 = _supervisor(tight, {"G4": cert})
    why = sup2.certificates.table(sup2.settings)["G4"]
    assert isinstance(why, str) and "outside the limits" in why
    calls = _counting(sup2)
    d2 = sup2.decide({"do": "fcm", "fcm": ["G4"]}, 0.0, m.state + 0.5 * S * np.array([1.0, 0, 0, 0]))
    assert calls["verify"] == 1 and not d2.certified and d2.flown


def nominal_controllers(fcms) -> dict:
    return {n: fcms[n].controller for n in fcms}


def test_a_state_outside_flies_as_before(nominal):
    """Outside every certificate the decision is the one without certificates: the same
    candidates, verdicts and reasons, one verification call, ``certified`` false."""
    cert = _hand_certificate(nominal["G4"], "G4")
    x = nominal["G3"].state + np.array([0.02, 0.0005, 0.0, 0.001])  # far from G4's x_a
    with_c = _supervisor(nominal, {"G4": cert})
    without = _supervisor(nominal, None)
    calls = _counting(with_c)
    ins = {"do": "fcm", "fcm": ["G1", "G2", "G4"]}
    a, b = with_c.decide(ins, 0.0, x), without.decide(ins, 0.0, x)
    assert calls["verify"] == 1 and a.flown and not a.certified
    assert (a.outcome, a.to, a.transcription) == (b.outcome, b.to, b.transcription)
    for ca, cb in zip(a.candidates, b.candidates):
        assert (ca.name, ca.verified, ca.reason, ca.sigma) == (cb.name, cb.verified, cb.reason, cb.sigma)
        assert ca.certified is False and cb.certified is False
    g4 = next(c for c in a.candidates if c.name == "G4")
    assert g4.check.certification["code"] in ("refuted", "not_entered", "certified")
    assert "certification" not in next(c for c in b.candidates if c.name == "G4").to_dict()


@pytest.mark.parametrize(("policy", "guarantee"), [("ignore", "proof"), ("check", "statistical")])
def test_a_certificate_that_does_not_hold_under_check_is_not_used(nominal, policy, guarantee):
    """A proof proven under ``ignore`` does not keep the commands within their limits, and a
    statistical certificate is not a proof: under policy ``check`` neither settles a switch,
    even with the state at the centre of its set; the flights decide, and the table says why."""
    cert = _hand_certificate(nominal["G4"], "G4", input_policy=policy, guarantee=guarantee)
    sup = _supervisor(nominal, [cert])
    calls = _counting(sup)
    d = sup.decide({"do": "fcm", "fcm": ["G4"]}, 0.0, nominal["G4"].state)
    assert calls["verify"] == 1 and d.flown and not d.certified
    why = sup.certificates.table(sup.settings)["G4"]
    assert isinstance(why, str) and f"{guarantee} under '{policy}'" in why
    assert d.candidates[0].check.certification["code"] == "no_certificate"


def test_an_uncertain_fcm_set_does_not_skip_the_flights(nominal, controllers):
    """With aircraft variants a nominal certificate covers none of them: the state inside it
    still flies (every variant), the check event says why, and nothing is certified."""
    from trustuav.supervisor import fcm_set, sample_variants

    variants = sample_variants(nominal.params, 3, seed=5, relative={"mass": 0.002})
    fcms = fcm_set(controllers, variants=variants)
    cert = _hand_certificate(nominal["G4"], "G4")
    sup = _supervisor(fcms, {"G4": cert})
    calls = _counting(sup)
    sup.request({"do": "fcm", "fcm": ["G4"]})
    sup.step(0.0, nominal["G4"].state + 0.2 * S * np.array([1.0, 0, 0, 0]))
    assert calls["verify"] == 1
    check = next(e.to_dict() for e in sup.events if e["kind"] == "check")
    assert check["certified"] is False
    assert "certificates not used" in check["certificates"] and "3 aircraft variants" in check["certificates"]
    cand = check["candidates"][0]
    assert cand["certified"] is False and "variants" in cand["certification"]["reason"]
    assert not any(e.get("certified") for e in sup.events)


def test_a_switch_a_flight_refutes_is_never_certified(nominal, controllers):
    """From a state just outside G4's (hand-built) set the flight ends inside it after 4 s (as
    tu.simulate shows, here): with a convergence tolerance the 4 s flight meets, the switch
    verifies and is certified by its flight; with one it cannot meet (1e-12), the flight
    refutes it and it is not certified, although it ended in the same place."""
    import trustuav as tu

    m = nominal["G4"]
    s = S
    cert = _hand_certificate(m, "G4", level=1.0)
    x = m.state + 1.05 * s * np.array([1.0, 0.0, 0.0, 0.0])  # V = 1.1025 > level 1
    end = tu.simulate(m.controller.aircraft, m.controller, x, 4.0, rtol=1e-10, atol=1e-12).states[-1]
    e = (end - m.state) / s
    assert e @ e < 0.5  # the flight's end is well inside the set
    for tol, verified in ((0.05, True), (1e-12, False)):
        sup = _supervisor(nominal, {"G4": cert}, horizon=4.0, tolerance=tol)
        d = sup.decide({"do": "fcm", "fcm": ["G4"]}, 0.0, x)
        c = d.candidates[0]
        assert d.flown and c.verified is verified
        assert c.certified is verified and d.certified is verified
        assert c.check.certification["code"] == ("certified" if verified else "refuted")
        if verified:
            assert "ended inside G4's quadratic proof certificate" in d.reason


def test_certificates_that_are_not_certificates_are_refused(nominal):
    with pytest.raises(
        TrustUAVError, match="certificates must be a mapping of controller names to Certificates"
    ):
        _supervisor(nominal, {"G4": 3})
    with pytest.raises(
        TrustUAVError, match="certificates must be a mapping of controller names to Certificates"
    ):
        _supervisor(nominal, ["G4"])
    other = _hand_certificate(nominal["G2"], "G4")  # G2's x_a under G4's name
    sup = _supervisor(nominal, [other])
    assert "not this FCM's x_a" in sup.certificates.table(sup.settings)["G4"]
    empty = _hand_certificate(nominal["G4"], "G4", level=0.0)  # a proof that proved no level
    sup = _supervisor(nominal, [empty])
    assert "has no set" in sup.certificates.table(sup.settings)["G4"]


def test_mission_certificates_table_is_one_of_path_or_compute(tmp_path):
    """``[certificates]`` takes ``path`` or ``compute = true``, not both nor neither; a missing
    or malformed file is a MissionError naming it, before anything flies."""
    from trustuav.supervisor.mission import MissionError, mission_from_dict

    base = {"initial_fcm": "G3", "duration": 1.0}
    for bad in ({"path": "x.json", "compute": True}, {}):
        with pytest.raises(MissionError, match="either path"):
            mission_from_dict(base | {"certificates": bad})
    with pytest.raises(MissionError, match=r"not found .*relative paths start at the mission's folder"):
        mission_from_dict(base | {"certificates": {"path": "nowhere/certificates.json"}}, base=tmp_path)
    (tmp_path / "certificates.json").write_text("{not json")
    with pytest.raises(MissionError, match=r"key 'certificates': .* is not a certificates.json"):
        mission_from_dict(base | {"certificates": {"path": "."}}, base=tmp_path)


# --------------------------------------------------------------------------- a real proof certificate
@pytest.fixture(scope="module")
def g4_proof(aircraft, controllers):
    import trustuav as tu

    cert = tu.proof_certificates(aircraft, {"G4": controllers["G4"]}, budget=30, samples=2000)["G4"]
    assert not isinstance(cert, str), cert
    assert cert.guarantee == "proof" and cert.input_policy == "check"
    # the budget buys a count of work, not of seconds: the same set on any machine and load
    assert cert.level > 0
    return cert


def fcm_set_of(controllers):
    from trustuav.supervisor import fcm_set

    return fcm_set(controllers)


def _inside(cert, fraction=0.5):
    """A state on the ray along V from x_a, ``fraction`` of the way to the set's boundary."""
    P = np.asarray(cert.V_spec["P"], float)
    v = np.array([1.0, 0.0, 0.0, 0.0])
    return cert.center + fraction * v / np.sqrt(v @ P @ v / cert.level)


@pytest.mark.slow
def test_real_certificate_settles_a_decision(g4_proof, nominal):
    """With G4's quadratic proof certificate (budget 30 s, 2000 basin states): a state half way
    to its boundary switches without flying; just beyond the boundary the flights decide."""
    x = _inside(g4_proof)
    assert g4_proof.contains(x)
    sup = _supervisor(nominal, {"G4": g4_proof})
    calls = _counting(sup)
    d = sup.decide({"do": "fcm", "fcm": ["G4"]}, 0.0, x)
    assert d.certified and not d.flown and d.to == "G4" and calls["verify"] == 0
    d_out = sup.decide({"do": "fcm", "fcm": ["G4"]}, 0.0, _inside(g4_proof, 1.02))
    assert d_out.flown and calls["verify"] == 1


@pytest.mark.slow
def test_mission_file_and_cli_take_certificates(nominal, tmp_path, runner):
    """The mission file's ``[certificates] path`` and the CLI's ``--certificates`` (a
    certificates.json, here of a hand-built certificate, ONLY to test the plumbing) settle the
    switch in a flown mission; the summary counts it certified and the page has the column."""
    import tomli_w

    from trustuav.cli import app
    from trustuav.supervisor.mission import mission_from_dict, run_mission

    cert = _hand_certificate(nominal["G4"], "G4")
    x = nominal["G4"].state + 0.5 * S * np.array([1.0, 0.0, 0.0, 0.0])
    (tmp_path / "roa").mkdir()
    (tmp_path / "roa" / "certificates.json").write_text(json.dumps([cert.to_dict()]))
    raw = {
        "initial_fcm": "G3",
        "x0": x.tolist(),
        "duration": 1.0,
        "instructions": [{"do": "fcm", "fcm": "G4"}],
    }
    res = run_mission(mission_from_dict(raw | {"certificates": {"path": "roa"}}, base=tmp_path))
    sw = res.switches()
    assert [e["to"] for e in sw] == ["G4"] and sw[0]["certified"] is True
    assert sw[0]["reason"].startswith("certified: x is inside G4's quadratic proof certificate (check)")

    (tmp_path / "m.toml").write_text(tomli_w.dumps(raw))
    out = tmp_path / "out"
    args = ["mission", str(tmp_path / "m.toml"), "--out", str(out), "--json"]
    r = runner.invoke(app, [*args, "--certificates", str(tmp_path / "roa")])
    assert r.exit_code == 0, r.output
    summ = json.loads(r.stdout)
    assert summ["certified_switches"] == 1 and summ["switches"][0]["certified"] is True
    assert "<th>certified</th>" in (out / "mission.html").read_text(encoding="utf-8")
    r = runner.invoke(app, [*args, "--force"])  # without them: flown, not certified
    assert r.exit_code == 0, r.output
    summ = json.loads(r.stdout)
    assert summ["certified_switches"] == 0 and summ["switches"][0]["certified"] is False
