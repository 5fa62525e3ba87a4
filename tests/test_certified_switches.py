"""Certified switches (trustuav.certify.switch): the margin test against sampled points, the rule
(a refuted switch is never certified), and, slow, real proof certificates of the paper's FCMs
through trust, verify_switches and the sweep, each certified flight re-flown by scipy."""

import json
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.integrate import solve_ivp
from tests.cli_helpers import fails, ok_json

import trustuav as tu
from trustuav.analysis.equilibria import auxiliary_equilibrium
from trustuav.certify.certificate import Certificate
from trustuav.certify.switch import (
    MARGIN_FACTOR,
    CertCode,
    certificate_for,
    certify_final_states,
    certify_verifications,
    inside_box,
    load_certificates,
    solver_margin,
)
from trustuav.errors import TrustUAVError


def _ellipsoid(controller, P, level, policy="check", guarantee="proof", method="quadratic"):
    """A hand-made Certificate, for the decision logic only: nothing proves this set."""
    xa = auxiliary_equilibrium(controller).state
    return Certificate(
        fcm=controller.name,
        center=xa,
        method=method,
        guarantee=guarantee,
        input_policy=policy,
        V_spec={"kind": "quadratic", "P": np.asarray(P, float).tolist()},
        level=float(level),
        box=np.array([5.0, 0.25, 0.5, 2.0]),
    )


def _corners(x, d):
    signs = np.array(np.meshgrid(*[[-1.0, 1.0]] * 4)).reshape(4, -1).T
    return x + signs * d


P_TEST = np.array([[2.0, 0.3, 0.0, 0.1], [0.3, 50.0, 4.0, 0.0], [0.0, 4.0, 30.0, 1.0], [0.1, 0.0, 1.0, 3.0]])


@settings(max_examples=60, deadline=None)
@given(
    st.lists(st.floats(-0.3, 0.3), min_size=4, max_size=4),
    st.lists(st.floats(0.0, 0.05), min_size=4, max_size=4),
)
def test_inside_box_quadratic_holds_at_every_point_of_the_box(controllers, e, d):
    """When the box is said to be inside, every corner and 200 random points of it are inside;
    the box of zero width is inside exactly when its point is."""
    cert = _ellipsoid(controllers["G3"], P_TEST, 0.5)
    x = cert.center + np.asarray(e)
    d = np.asarray(d)
    if inside_box(cert, x, d)[0]:
        rng = np.random.default_rng(0)
        pts = np.vstack([_corners(x, d), x + (2 * rng.random((200, 4)) - 1) * d])
        assert np.all(cert.V(pts) <= cert.level * (1 + 1e-12))
    assert inside_box(cert, x, np.zeros(4))[0] == (cert.V(x) <= cert.level)


@settings(max_examples=60, deadline=None)
@given(
    st.lists(st.floats(-0.2, 0.2), min_size=4, max_size=4),
    st.lists(st.floats(-0.05, 0.05), min_size=32, max_size=32),
)
def test_inside_box_with_generators_holds_at_every_point_of_the_parallelotope(controllers, e, g):
    """A tube's cross-section ``x + Σ sⱼ gⱼ`` (8 generators) said inside has every vertex
    sampled and 300 random points inside, for a quadratic V; a polynomial V's test (through the
    bounding box) never says inside where the quadratic one says outside."""
    cert = _ellipsoid(controllers["G3"], P_TEST, 0.5)
    x = cert.center + np.asarray(e)
    G = np.asarray(g).reshape(4, 8)
    m = solver_margin(x, 1e-9, 1e-11)
    if inside_box(cert, x, m, generators=G)[0]:
        rng = np.random.default_rng(0)
        S = np.vstack([np.sign(rng.standard_normal((256, 8))), 2 * rng.random((300, 8)) - 1])
        assert np.all(cert.V(x + S @ G.T) <= cert.level * (1 + 1e-12))
    assert inside_box(cert, x, m, generators=np.zeros((4, 8)))[0] == inside_box(cert, x, m)[0]
    hull = np.abs(G).sum(axis=1)
    if inside_box(cert, x, m + hull)[0]:  # the bounding box inside: the parallelotope too
        assert inside_box(cert, x, m, generators=G)[0]


def test_inside_box_quadratic_at_the_centre_and_across_the_boundary(controllers):
    """The property test above holds only where a box was said inside: here boxes that must be
    inside (small, about x_a) and boxes that must not (a corner outside the set) are tested."""
    cert = _ellipsoid(controllers["G3"], np.diag([4.0, 100.0, 25.0, 1.0]), 1.0)
    assert inside_box(cert, cert.center, [0.1, 0.01, 0.02, 0.1])[0]
    # the V-extent of the set is 0.5: a box reaching 0.55 in V is not inside, one of 0.45 is
    assert not inside_box(cert, cert.center, [0.55, 0.0, 0.0, 0.0])[0]
    assert inside_box(cert, cert.center, [0.45, 0.0, 0.0, 0.0])[0]
    edge = cert.center + np.array([0.49, 0.0, 0.0, 0.0])
    assert cert.contains(edge) and not inside_box(cert, edge, [0.02, 0.0, 0.0, 0.0])[0]


def test_inside_box_polynomial_encloses_the_samples(controllers):
    """The polynomial branch: the interval enclosure is an upper bound of V on the box."""
    xa = auxiliary_equilibrium(controllers["G2"]).state
    exps = [[2, 0, 0, 0], [0, 2, 0, 0], [0, 0, 2, 0], [0, 0, 0, 2], [4, 0, 0, 0], [1, 1, 0, 0], [0, 2, 1, 1]]
    coefs = [1.0, 20.0, 10.0, 2.0, 0.5, -0.7, 3.0]
    cert = Certificate(
        fcm="G2", center=xa, method="sos", guarantee="proof", input_policy="check",
        V_spec={"kind": "polynomial", "exponents": exps, "coefficients": coefs},
        level=0.2, box=np.array([5.0, 0.25, 0.5, 2.0]),
    )  # fmt: skip
    rng = np.random.default_rng(3)
    n_in = 0
    for _ in range(300):
        x = xa + (2 * rng.random(4) - 1) * np.array([0.5, 0.1, 0.1, 0.3])
        d = rng.random(4) * np.array([0.05, 0.01, 0.01, 0.03])
        if inside_box(cert, x, d)[0]:
            n_in += 1
            pts = np.vstack([_corners(x, d), x + (2 * rng.random((100, 4)) - 1) * d])
            assert np.all(cert.V(pts) <= cert.level + 1e-12)
    assert n_in > 10  # the test saw boxes inside


def test_solver_margin_is_100_times_the_tolerance():
    x = np.array([20.0, -0.1, 0.0, 1.0])
    np.testing.assert_allclose(solver_margin(x, 1e-9, 1e-11), MARGIN_FACTOR * (1e-11 + 1e-9 * np.abs(x)))


def test_a_refuted_switch_is_never_certified(controllers):
    """Whatever the state and the certificate, a flight that did not verify gives REFUTED; no
    certificate gives NO_CERTIFICATE; a state outside gives NOT_ENTERED."""
    cert = _ellipsoid(controllers["G4"], np.eye(4), 1.0)
    xa = cert.center
    X = np.array([xa, xa, xa + np.array([5.0, 0, 0, 0]), xa])
    verified = np.array([False, True, True, True])
    code = certify_final_states(verified, X, np.array([0, 0, 0, 1]), [cert, None], 1e-9, 1e-11)
    assert code.tolist() == [
        CertCode.REFUTED,
        CertCode.CERTIFIED,
        CertCode.NOT_ENTERED,
        CertCode.NO_CERTIFICATE,
    ]
    # NaN states (a parent that never reached t_d) are never inside
    code = certify_final_states(np.array([True]), np.full((1, 4), np.nan), np.array([0]), [cert], 1e-9, 1e-11)
    assert code.tolist() == [CertCode.NOT_ENTERED]


def test_which_certificate_vouches_for_a_policy(controllers):
    """A check certificate holds under every policy, an ignore one under ignore only, a
    statistical one never for a certified switch."""
    c = controllers["G1"]
    chk, ign = _ellipsoid(c, np.eye(4), 1.0, "check"), _ellipsoid(c, np.eye(4), 2.0, "ignore")
    stat = _ellipsoid(c, np.eye(4), 9.0, "check", guarantee="statistical", method="statistical")
    assert certificate_for([ign], "G1", "check") is None
    assert certificate_for([ign, chk], "G1", "saturate") is chk
    assert certificate_for({"G1": [chk, ign]}, "G1", "ignore") is ign
    assert certificate_for([stat], "G1", "ignore") is None
    assert certificate_for([chk], "G2", "check") is None


def test_certify_verification_enters_at_the_first_sample_inside(controllers, x0):
    """A flown switch and a hand-made ellipsoid: t_certified is the first child sample whose
    margin box is inside (computed here independently), and a refuted switch stays refuted."""
    p, c = controllers["G3"], controllers["G2"]
    v = tu.verify_switch(p, c, x0, 3.0, horizon=10.0)
    assert v.verified
    cert = _ellipsoid(c, np.diag([1.0, 100.0, 100.0, 10.0]), 1e-4)
    (vc,) = certify_verifications([v], [c], {"G2": cert})
    t, X = v.trajectory.time, v.trajectory.states
    m = t >= v.t_d
    d = MARGIN_FACTOR * (1e-11 + 1e-9 * np.abs(X[m]))
    E = X[m] - cert.center
    r = np.sqrt(np.einsum("ni,ij,nj->n", E, cert.V_spec["P"], E)) + d @ np.sqrt(np.diag(cert.V_spec["P"]))
    first = t[m][np.argmax(r**2 <= cert.level)]
    assert vc.certified and vc.certification.code == "certified"
    assert vc.certification.t_certified == pytest.approx(first)
    assert v.t_d < first < v.t_d + 10.0
    assert vc.to_dict()["certified"] is True
    # refuted: under check, G3 -> G1 at 3 s commands C_T below its limit
    bad = tu.verify_switch(p, controllers["G1"], x0, 3.0, horizon=10.0)
    assert not bad.verified
    (bc,) = certify_verifications(
        [bad], [controllers["G1"]], {"G1": _ellipsoid(controllers["G1"], np.eye(4), 1e6)}
    )
    assert not bc.certified and bc.certification.code == "refuted"


def test_certification_json_of_an_uncertified_verification(controllers, x0):
    v = tu.verify_switch(controllers["G3"], controllers["G2"], x0, 3.0, horizon=5.0)
    d = v.to_dict()
    assert d["certified"] is False and d["certification"] is None


def test_load_certificates_refuses_bad_files(tmp_path):
    with pytest.raises(TrustUAVError, match="no certificates at"):
        load_certificates(tmp_path)
    (tmp_path / "certificates.json").write_text("{not json")
    with pytest.raises(TrustUAVError, match=r"is not a certificates\.json"):
        load_certificates(tmp_path)
    (tmp_path / "certificates.json").write_text(json.dumps([{"fcm": "G1"}]))
    with pytest.raises(TrustUAVError, match="entry 0 is not a certificate"):
        load_certificates(tmp_path)


def test_cli_certify_flags_refused_in_one_line(runner, tmp_path):
    assert "--x-box" in fails(runner, ["trust", "--parent", "G3", "--x-box", "0.1,0,0,0"])
    assert "exclude each other" in fails(
        runner, ["trust", "--parent", "G3", "--certify", "--certificates", str(tmp_path)]
    )
    assert "--x-box" in fails(runner, ["trust", "--parent", "G3", "--certify", "--x-box", "0.1,0,0"])
    assert "no certificates at" in fails(runner, ["trust", "--parent", "G3", "--certificates", str(tmp_path)])


# --------------------------------------------------------------------------- real certificates (slow)
@pytest.fixture(scope="module")
def proofs(aircraft, controllers):
    got = tu.proof_certificates(aircraft, controllers, input_policy="check", budget=30, samples=2000)
    return {k: v for k, v in got.items() if isinstance(v, Certificate)}


def _fly(aircraft, controller, x, t0, t1):
    """The child's closed loop by scipy's solve_ivp (LSODA, rtol 1e-11), independent of the engine."""
    import jax

    from trustuav.engine._dynamics import closed_loop

    f = jax.jit(lambda x: closed_loop(aircraft.params, controller.gains, x))
    sol = solve_ivp(lambda t, x: np.asarray(f(x)), (t0, t1), x, method="LSODA", rtol=1e-11, atol=1e-13)
    assert sol.success
    return sol.y[:, -1]


@pytest.mark.slow
def test_trust_certificates_json_certified_flights_end_inside(
    runner, aircraft, controllers, proofs, tmp_path
):
    """trust --certificates DIR --json (the proofs written as trustuav roa writes them):
    certified ⊆ verified; each certified child, re-flown by scipy from the switch state to
    t_certified, is inside its certificate there."""
    assert set(proofs) == {"G1", "G2", "G3", "G4"}  # the budget is work, not time: the same anywhere
    (tmp_path / "certificates.json").write_text(json.dumps([c.to_dict() for c in proofs.values()]))
    d = ok_json(runner, ["trust", "--parent", "G3", "--t-d", "3", "--certificates", str(tmp_path), "--json"])
    seen = 0
    for name, c in d["candidates"].items():
        cz = c["verification"]["certification"]
        assert cz is not None and c["certified"] == cz["certified"]
        if c["certified"]:
            seen += 1
            assert c["verified"] and cz["guarantee"] == "proof"
            x = _fly(
                aircraft, controllers[name], np.asarray(c["verification"]["x_dp"]), 3.0, cz["t_certified"]
            )
            assert proofs[name].contains(x)
        else:
            assert cz["code"] in ("refuted", "not_entered")
            if not c["verified"]:
                assert cz["code"] == "refuted"
    assert seen >= 1


@pytest.mark.slow
def test_sweep_certified_is_within_trustable(tmp_path, controllers, proofs):
    """A small sweep with certificates: certified ⊆ trustable, and ≥ 95 % of the verified
    switches certified (the issue's goal on the paper's grid)."""
    src = Path(__file__).resolve().parents[1] / "sweeps" / "paper.toml"
    text = src.read_text()
    text = text.replace("t_d = [1.0, 3.0, 6.0]", "t_d = [3.0]")
    for n, k in (("7", "2"), ("5", "1")):
        text = text.replace(f"num = {n} }}", f"num = {k} }}")
    text = text.replace("num = 3 }", "num = 1 }")
    cfg = tmp_path / "s.toml"
    cfg.write_text(text)
    from trustuav.sweep.run import run_sweep

    res = run_sweep(cfg, tmp_path / "s.nc", progress=False, certificates=proofs)
    ds = res.dataset()
    cert, trust = ds["certified"].values, ds["trustable"].values
    assert not np.any(cert & ~trust)
    assert trust.sum() > 0 and cert.sum() / trust.sum() >= 0.95
    assert "certificates" in ds.attrs and ds["certification"].attrs["flag_meanings"].startswith("certified")


@pytest.mark.slow
def test_sweep_from_the_box_refutes_with_a_corner_that_fails(tmp_path, aircraft, controllers, proofs):
    """The same small sweep with the measurement box ``--x-box 0.05,0.002,0.002,0.01``: certified
    from the box ⊆ certified from the point; and each ``box_refuted`` switch has a corner whose
    commands leave the input limits, found here by scipy flights of the corners (LSODA, rtol
    1e-10, commands sampled every 5 ms), independent of the engine."""
    import jax

    from trustuav.engine._dynamics import closed_loop
    from trustuav.sweep.run import run_sweep

    src = Path(__file__).resolve().parents[1] / "sweeps" / "paper.toml"
    text = src.read_text().replace("t_d = [1.0, 3.0, 6.0]", "t_d = [3.0]")
    for n, k in (("7", "2"), ("5", "1")):
        text = text.replace(f"num = {n} }}", f"num = {k} }}")
    cfg = tmp_path / "s.toml"
    cfg.write_text(text.replace("num = 3 }", "num = 1 }"))
    box = np.array([0.05, 0.002, 0.002, 0.01])
    point = run_sweep(cfg, tmp_path / "p.nc", progress=False, certificates=proofs).dataset()
    ds = run_sweep(cfg, tmp_path / "b.nc", progress=False, certificates=proofs, x_box=box).dataset()
    code, pcode = ds["certification"].values, point["certification"].values
    assert not np.any(ds["certified"].values & ~point["certified"].values)
    refuted = np.argwhere(code == int(CertCode.BOX_REFUTED))
    assert refuted.shape[0] > 0 and np.all(pcode[tuple(refuted.T)] == int(CertCode.CERTIFIED))
    names = list(ds.controller.values)
    lo, hi = np.asarray(aircraft.u_lower), np.asarray(aircraft.u_upper)
    signs = np.stack(np.meshgrid(*[[-1.0, 1.0]] * 4, indexing="ij"), -1).reshape(-1, 4)
    for s, t, j in refuted[:4]:
        parent, child = str(ds.parent.values[j]), str(ds.child.values[j])
        c = controllers[child]
        x = ds.x_solo.values[s, t, names.index(parent)]
        f = jax.jit(lambda z, c=c: closed_loop(aircraft.params, c.gains, z))
        past = False
        for corner in x + signs * box:
            ts = np.arange(0.0, 20.0, 0.005)
            sol = solve_ivp(
                lambda _, z, f=f: np.asarray(f(z)),
                (0, 20.0),
                corner,
                t_eval=ts,
                method="LSODA",
                rtol=1e-10,
                atol=1e-12,
            )
            U = c._control(sol.y.T).reshape(len(sol.t), -1)
            if np.any((U < lo) | (U > hi)):
                past = True
                break
        assert past, (parent, child, x)


@pytest.mark.slow
def test_trust_from_the_box_refutes_or_leaves_undecided(runner, proofs, tmp_path):
    """trust --certificates DIR --x-box (the sweep's box) --json: a verified candidate from the
    box is certified, refuted by a corner's flight (box_refuted, its reason names the corner) or
    undecided (tube_not_inside); never certified where its point state is not."""
    (tmp_path / "certificates.json").write_text(json.dumps([c.to_dict() for c in proofs.values()]))
    base = ["trust", "--parent", "G3", "--t-d", "3", "--certificates", str(tmp_path), "--json"]
    point = ok_json(runner, base)["candidates"]
    d = ok_json(runner, [*base, "--x-box", "0.05,0.002,0.002,0.01"])["candidates"]
    codes = set()
    for name, c in d.items():
        cz = c["verification"]["certification"]
        codes.add(cz["code"])
        assert not c["certified"] or point[name]["certified"]
        if c["verified"]:
            assert cz["code"] in ("certified", "box_refuted", "tube_not_inside")
            assert cz["x_box"] == [0.05, 0.002, 0.002, 0.01] and cz["tube"] is not None
        if cz["code"] == "box_refuted":
            assert "refuted" in cz["reason"] and "corners fail" in cz["reason"]
        if cz["code"] == "tube_not_inside":  # undecided: the tube's own reason, which says what it rests on
            assert "not validated" in cz["reason"] and "corners fail" not in cz["reason"]
    assert codes & {"box_refuted", "tube_not_inside"}  # measured: G3 → G1, G2 undecided at this box
