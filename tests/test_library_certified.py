"""Certified switches in the library's trust matrix (issue 16 §1): the dict contract with and
without the new keys, the rule that a refuted switch is never certified, and (slow) a real
matrix of library FCMs with their proof certificates checked against scipy's flights."""

from __future__ import annotations

import numpy as np
import pytest

from trustuav.certify.certificate import Certificate
from trustuav.certify.switch import CertCode, certify_final_states, solver_margin
from trustuav.synthesis.library import TrustMatrix

NEW_KEYS = (
    "sstt_certified",
    "sstt_certified_code",
    "ttt_certified_fraction",
    "sstt_certified_count",
    "certificates",
)


def _matrix(**extra) -> TrustMatrix:
    return TrustMatrix(
        names=["a", "b"],
        sstt=[[None, True], [False, None]],
        ttt_fraction=[[None, 0.75], [0.25, None]],
        t_d=[1.0, 2.0, 3.0, 4.0],
        x0=[21.0, 0.01, 0.0, 0.0],
        input_policy="check",
        sstt_verified=1,
        sstt_pairs=2,
        ttt_mean=0.5,
        fcm={n: {"gamma": 0.0, "input": [0.1, -0.02], "within_limits": True} for n in "ab"},
        **extra,
    )


def _cert(center, P=None, level=1.0, *, guarantee="proof", input_policy="check", fcm="b") -> Certificate:
    P = np.eye(4) if P is None else np.asarray(P, float)
    return Certificate(
        fcm=fcm,
        center=np.asarray(center, float),
        method="quadratic" if guarantee == "proof" else "statistical",
        guarantee=guarantee,
        input_policy=input_policy,
        V_spec={"kind": "quadratic", "P": P.tolist()},
        level=level,
        box=np.array([5.0, 0.25, 0.5, 2.0]),
    )


# --------------------------------------------------------------------------- the dict contract
def test_dict_without_certificates_has_the_new_keys_as_null():
    d = _matrix().to_dict()
    for k in NEW_KEYS:
        assert k in d and d[k] is None
    back = TrustMatrix.from_dict(d)
    assert back.to_dict() == d
    assert not back.certified_asked


def test_old_dict_without_the_new_keys_still_reads():
    d = _matrix().to_dict()
    old = {k: v for k, v in d.items() if k not in NEW_KEYS}
    back = TrustMatrix.from_dict(old)
    assert back.sstt_certified is None and back.sstt_certified_count is None
    assert back.to_dict() == d
    with pytest.raises(Exception, match="sstt_verified"):
        TrustMatrix.from_dict({k: v for k, v in old.items() if k != "sstt_verified"})


def test_dict_with_certificates_round_trips():
    m = _matrix(
        sstt_certified=[[None, True], [False, None]],
        sstt_certified_code=[[None, "certified"], ["refuted", None]],
        ttt_certified_fraction=[[None, 0.5], [0.0, None]],
        sstt_certified_count=1,
        certificates={
            "a": {"reason": "no proof certificate: not found"},
            "b": {
                "method": "quadratic",
                "guarantee": "proof",
                "input_policy": "check",
                "level": 1.0,
                "box_fraction": 1e-4,
            },
        },
    )
    d = m.to_dict()
    assert TrustMatrix.from_dict(d).to_dict() == d
    ds = m.to_xarray()
    assert float(ds["sstt_certified"].sel(parent="a", child="b")) == 1.0
    assert float(ds["ttt_certified_fraction"].sel(parent="b", child="a")) == 0.0
    assert ds.attrs["sstt_certified_count"] == 1


def test_plot_marks_certified_cells(tmp_path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    m = _matrix(
        sstt_certified=[[None, True], [False, None]],
        sstt_certified_code=[[None, "certified"], ["refuted", None]],
        ttt_certified_fraction=[[None, 0.5], [0.0, None]],
        sstt_certified_count=1,
        certificates={},
    )
    fig, ax = plt.subplots()
    m.plot(ax)
    texts = [t.get_text() for t in ax.texts]
    assert any("\ncertified" in t for t in texts) and any("not certified" in t for t in texts)
    assert len(ax.patches) == 1  # the frame of the one certified cell
    assert "certified 1/2" in ax.get_title()
    plt.close(fig)
    fig, ax = plt.subplots()
    _matrix().plot(ax)  # not asked: no certification marks
    assert not any("certified" in t.get_text() for t in ax.texts) and not ax.patches
    plt.close(fig)


# --------------------------------------------------------------------------- the rule
def test_a_refuted_switch_is_never_certified():
    """Whatever the state (at x_a itself, deep inside the set), a flight that did not verify
    gives REFUTED; the same states verified give CERTIFIED, and a state outside NOT_ENTERED."""
    xa = np.array([21.0, 0.05, 0.03, 0.0])
    cert = _cert(xa, level=1.0)
    e_V = np.array([1.0, 0.0, 0.0, 0.0])
    X = np.stack([xa, xa + 0.1 * e_V, xa + 3.0 * e_V, xa * np.nan])
    refuted = certify_final_states(np.zeros(4, bool), X, 0, [cert], rtol=1e-6, atol=1e-9)
    assert refuted.dtype == np.int8
    assert np.all(refuted == int(CertCode.REFUTED))
    verified = certify_final_states(np.ones(4, bool), X, 0, [cert], rtol=1e-6, atol=1e-9)
    assert verified.tolist() == [int(CertCode.CERTIFIED)] * 2 + [int(CertCode.NOT_ENTERED)] * 2
    none = certify_final_states(np.ones(4, bool), X, 0, [None], rtol=1e-6, atol=1e-9)
    assert np.all(none == int(CertCode.NO_CERTIFICATE))


def test_the_margin_decides_at_the_boundary():
    """A state just inside V ≤ level but within the solver's margin of the boundary is not
    certified; the margin is 100·(atol + rtol·|x|) per component."""
    xa = np.zeros(4)
    cert = _cert(xa, level=1.0)
    rtol, atol = 1e-3, 1e-6
    x = np.array([0.0, 0.0, 0.0, 0.999])  # V = 0.998, inside the set
    assert cert.contains(x)
    d = solver_margin(x, rtol, atol)
    assert d[3] == pytest.approx(100 * (atol + rtol * 0.999))
    code = certify_final_states([True], x[None], 0, [cert], rtol, atol)
    assert code[0] == int(CertCode.NOT_ENTERED)  # 0.999 + 0.1 > 1 (the margin crosses the boundary)
    code = certify_final_states([True], np.array([[0.0, 0.0, 0.0, 0.5]]), 0, [cert], rtol, atol)
    assert code[0] == int(CertCode.CERTIFIED)


def test_certificates_are_chosen_by_policy_and_x_a():
    from trustuav.synthesis.library import _chosen_certificates

    xa = {"a": np.zeros(4), "b": np.ones(4)}
    given = {
        "a": "the proof found no level",
        "b": [_cert(np.ones(4), input_policy="ignore"), _cert(np.ones(4), guarantee="statistical")],
    }
    certs, summ = _chosen_certificates(given, ["a", "b"], xa, "check")
    assert certs == [None, None]  # an ignore-proof does not vouch under check; a statistical set never
    assert "the proof found no level" in summ["a"]["reason"]
    assert "input policy 'check'" in summ["b"]["reason"]
    certs, summ = _chosen_certificates(given, ["a", "b"], xa, "ignore")
    assert certs[1] is given["b"][0] and summ["b"]["method"] == "quadratic"
    # a certificate of the same name about another x_a (another library's FCM) is not used
    certs, summ = _chosen_certificates([_cert(np.zeros(4))], ["a", "b"], xa, "check")
    assert certs == [None, None] and "another controller" in summ["b"]["reason"]
    with pytest.raises(Exception, match="certificates"):
        _chosen_certificates("certs.json", ["a", "b"], xa, "check")


# --------------------------------------------------------------------------- a real matrix
@pytest.mark.slow
def test_library_matrix_certified_switches_against_scipy():
    """Three FCMs of the shipped library with their quadratic proof certificates: certified ⊆
    verified (SSTT and TTT), and each certified SSTT switch's child, flown by scipy (DOP853,
    rtol 1e-10) from the parent's x_a for the horizon, ends inside the child's certificate."""
    from scipy.integrate import solve_ivp

    import trustuav as tu
    from trustuav.analysis.simulate import closed_loop_vector_field
    from trustuav.certify.switch import proof_certificates
    from trustuav.synthesis.library import HORIZON, trust_matrix

    ac = tu.load_aircraft()
    lib = tu.load_controllers("library", ac)
    cs = {n: lib[n] for n in ("hold", "climb2", "descend2")}
    certs = proof_certificates(ac, cs, input_policy="check", budget=60, samples=10_000)
    tm = trust_matrix(cs, t_d_grid=[2.0, 5.0, 10.0], certificates=certs)
    d = tm.to_dict()
    assert TrustMatrix.from_dict(d).to_dict() == d
    n = len(tm.names)
    assert tm.sstt_certified_count == sum(bool(tm.sstt_certified[i][j]) for i in range(n) for j in range(n))
    checked = 0
    for i, p in enumerate(tm.names):
        for j, c in enumerate(tm.names):
            if i == j:
                assert tm.sstt_certified[i][j] is None
                continue
            assert not tm.sstt_certified[i][j] or tm.sstt[i][j]  # certified ⊆ verified
            assert tm.ttt_certified_fraction[i][j] <= tm.ttt_fraction[i][j] + 1e-12
            code = tm.sstt_certified_code[i][j]
            assert (code == "certified") == tm.sstt_certified[i][j]
            if not tm.sstt[i][j]:
                assert code == "refuted"
            if not tm.sstt_certified[i][j]:
                continue
            cert = certs[c]
            assert tm.certificates[c]["level"] == pytest.approx(cert.level)
            x_a = tu.auxiliary_equilibrium(cs[p]).state
            f = closed_loop_vector_field(ac, cs[c])
            sol = solve_ivp(f, (0.0, HORIZON), np.r_[x_a, 0.0, 0.0], method="DOP853", rtol=1e-10, atol=1e-12)
            assert sol.success
            x_end = sol.y[:4, -1]
            assert cert.contains(x_end), (p, c, cert.V(x_end), cert.level)
            checked += 1
    assert checked > 0, "no certified SSTT switch to check"


# --------------------------------------------------------------------------- the report's section
def test_roa_section_is_computed_from_the_numbers():
    from trustuav.paper.report import roa_lines

    roa = {
        "input_policy": "check",
        "samples": 20_000,
        "budget_s": 60.0,
        "methods": ["quadratic", "statistical"],
        "sets": {
            "paper": {
                "G2": {
                    "certificates": [
                        {"method": "quadratic", "guarantee": "proof", "basin_fraction": 0.0123,
                         "box_fraction": 2e-7, "samples": 40, "failures": 0, "epsilon": None,
                         "delta": None, "seconds": 31.25},
                        {"method": "statistical", "guarantee": "statistical", "basin_fraction": 0.5,
                         "box_fraction": 0.01, "samples": 6905, "failures": 0, "epsilon": 1e-3,
                         "delta": 1e-3, "seconds": 4.0},
                    ],
                    "missing": {},
                    "figure": "roa/roa_paper_G2.png",
                },
                "G1": {"certificates": [], "missing": {"quadratic": "no level proven"}, "figure": None},
            }
        },
    }  # fmt: skip
    md = "\n".join(roa_lines(roa))
    assert "basin of 20,000 states" in md and "at most 60 s each" in md
    assert "1 proof set was found" in md and "0 failed in flight" in md
    assert "| quadratic | proof | 1.2 % | < 0.0001 % | 31.2 |" in md
    assert "| statistical | statistical (ε = 0.001, δ = 0.001) | 50.0 % | 1.0 % | 4.0 |" in md
    assert "![regions of attraction, G2](roa/roa_paper_G2.png)" in md
    assert "No quadratic certificate: no level proven" in md
    assert "the proof set holds 1.2 % of the basin's converging states" in md
    r = {"regions_of_attraction": roa}
    from trustuav.paper import report

    present = [a for a, _, _, p in report.SECTIONS if a == "regions-of-attraction" and p(r)]
    assert present == ["regions-of-attraction"]
    assert not report.SECTIONS[-1][3]({"regions_of_attraction": None})
