"""The command line: JSON contracts and error handling."""

from __future__ import annotations

import json
import sys

import numpy as np
import pytest
from numpy.testing import assert_allclose

from cli_helpers import fails, ok_json
from trustuav.cli import app

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

PAPER_POLES = "-5+5.5j,-5-5.5j,-2+2.5j,-2-2.5j"


def _is_float(v) -> bool:
    return isinstance(v, float) and np.isfinite(v)


def _shape(v, shape):
    a = np.asarray(v, dtype=float)
    assert a.shape == shape
    assert np.all(np.isfinite(a))


# --------------------------------------------------------------------------- contracts
def test_trim_json(runner):
    d = ok_json(runner, ["trim", "--json"])
    _shape(d["state"], (4,))
    _shape(d["input"], (2,))
    assert _is_float(d["residual_norm"])
    assert d["residual_norm"] < 1e-10
    assert_allclose(d["state"], [21.021, -0.0017469, -0.0017469, 0.0], atol=2e-7, rtol=0)
    assert_allclose(d["input"], [0.0161590, -0.0010948], atol=2e-7, rtol=0)


def test_trim_json_options(runner):
    d = ok_json(runner, ["trim", "--airspeed", "25", "--gamma", "0.05", "--json"])
    assert d["state"][0] == 25.0
    assert d["state"][2] - d["state"][1] == pytest.approx(0.05, abs=1e-12)


def test_linearize_json_at_paper(runner, paper):
    d = ok_json(runner, ["linearize", "--at", "paper", "--json"])
    _shape(d["A"], (4, 4))
    _shape(d["B"], (4, 2))
    assert d["state"] == [21.021, 0.0, 0.0, 0.0]
    assert d["input"] == [0.0163, 0.0]
    assert_allclose(d["A"], paper["linear_model"]["A"], atol=1.5e-4, rtol=0)
    assert_allclose(d["B"], paper["linear_model"]["B"], atol=1.5e-4, rtol=0)


def test_linearize_json_at_trim(runner, aircraft):
    """At the level trim the state is the published one, ẋ vanishes, and A, B are the central
    differences of the model there."""
    from test_linearize import _central_difference

    d = ok_json(runner, ["linearize", "--at", "trim", "--json"])
    assert_allclose(d["state"], [21.021, -0.0017469, -0.0017469, 0.0], atol=2e-7, rtol=0)
    x, u = np.array(d["state"]), np.array(d["input"])
    assert np.linalg.norm(np.asarray(aircraft.dynamics(x, u))) < 1e-10
    A_fd, B_fd = _central_difference(aircraft, x, u)
    assert_allclose(d["A"], A_fd, atol=1e-6, rtol=1e-7)
    assert_allclose(d["B"], B_fd, atol=1e-6, rtol=1e-7)


def _check_controllers(d, n):
    cs = d["controllers"]
    assert len(cs) == n
    for c in cs:
        _shape(c["gain"], (2, 4))
        _shape(c["poles"], (4, 2))
        assert _is_float(c["kappa"])
        assert c["kappa"] >= 1.0
    return cs


WANTED = np.array([-5 + 5.5j, -5 - 5.5j, -2 + 2.5j, -2 - 2.5j])


def _paper_A_B(aircraft):
    """A and B at the paper's reference point, by central differences of the model."""
    from test_linearize import _central_difference
    from trustuav.model.paper_data import paper_reference

    x, u = paper_reference()
    return _central_difference(aircraft, np.asarray(x, float), np.asarray(u, float))


def _closed_loop_poles(aircraft, gain):
    A, B = _paper_A_B(aircraft)
    return np.sort_complex(np.linalg.eigvals(A - B @ np.asarray(gain)))


def test_design_lfc_json(runner, aircraft):
    args = ["design", "--poles", PAPER_POLES, "--method", "lfc", "--count", "3", "--seed", "1"]
    cs = _check_controllers(ok_json(runner, [*args, "--json"]), 3)
    for c in cs:  # numpy's eigenvalues of A − B G, not the poles the command reports
        assert_allclose(_closed_loop_poles(aircraft, c["gain"]), np.sort_complex(WANTED), atol=1e-5)
        reported = np.sort_complex(np.array(c["poles"]) @ [1, 1j])
        assert_allclose(reported, np.sort_complex(WANTED), atol=1e-6)
    assert len({json.dumps(c["gain"]) for c in cs}) == 3
    again = _check_controllers(ok_json(runner, [*args, "--json"]), 3)
    assert [c["gain"] for c in again] == [c["gain"] for c in cs]


def test_design_robust_and_lqr_json(runner, aircraft):
    from scipy.linalg import solve_continuous_are

    r = _check_controllers(
        ok_json(runner, ["design", "--poles", PAPER_POLES, "--method", "robust", "--json"]), 1
    )
    assert r[0]["method"] == "robust"
    assert_allclose(_closed_loop_poles(aircraft, r[0]["gain"]), np.sort_complex(WANTED), atol=1e-5)
    q = _check_controllers(ok_json(runner, ["design", "--method", "lqr", "--json"]), 1)
    assert q[0]["method"] == "lqr"
    # the LQR gain with Q = I, R = I: K = R⁻¹ Bᵀ P, P from scipy's Riccati solver
    A, B = _paper_A_B(aircraft)
    P = solve_continuous_are(A, B, np.eye(4), np.eye(2))
    assert_allclose(q[0]["gain"], B.T @ P, rtol=1e-4, atol=1e-6)
    assert np.all(_closed_loop_poles(aircraft, q[0]["gain"]).real < 0)


def test_design_save(runner, tmp_path):
    p = tmp_path / "c.toml"
    args = ["design", "--poles", PAPER_POLES, "--count", "2", "--save", str(p), "--json"]
    d = ok_json(runner, args)
    saved = tomllib.loads(p.read_text(encoding="utf-8"))  # the file, read without trustuav
    assert [c["gain"] for c in saved["controllers"].values()] == [c["gain"] for c in d["controllers"]]
    assert saved["reference"] == {"x": [21.021, 0.0, 0.0, 0.0], "u": [0.0163, 0.0]}
    before = p.read_bytes()
    msg = fails(runner, args)
    assert "exists" in msg
    assert p.read_bytes() == before
    ok_json(runner, [*args, "--force"])
    assert p.read_bytes() == before  # the same seed designs the same gains


def test_aux_json(runner, paper):
    d = ok_json(runner, ["aux", "--json"])
    assert list(d) == ["G1", "G2", "G3", "G4"]
    physical = {"G1": "descent", "G2": "ascent", "G3": "descent", "G4": "ascent"}
    for name, e in d.items():
        _shape(e["state"], (4,))
        _shape(e["linear_prediction"], (4,))
        assert _is_float(e["gamma"])
        assert e["fcm"] == physical[name]
        assert e["paper_label"] == paper["table1"][name]["paper_label"]
        assert e["gamma"] == pytest.approx(paper["table1"][name]["gamma"], abs=0.0015)


def _scipy_g3_g1(aircraft, controllers, x0, ts):
    """scipy's flight (rtol 1e-10) of G3 from x0, switched to G1 at 3 s, sampled at ``ts`` > 3."""
    from scipy.integrate import solve_ivp

    from trustuav.analysis.simulate import closed_loop_vector_field

    kw = dict(method="DOP853", rtol=1e-10, atol=1e-12)
    p = solve_ivp(closed_loop_vector_field(aircraft, controllers["G3"]), (0, 3), np.r_[x0, 0, 0], **kw)
    c = solve_ivp(
        closed_loop_vector_field(aircraft, controllers["G1"]), (3, max(ts)), p.y[:, -1], t_eval=ts, **kw
    )
    return c.y.T


def test_simulate_json_at_times(runner, aircraft, controllers, x0):
    args = ["simulate", "--controller", "G3", "--switch", "G1@3.0", "--t-final", "10"]
    d = ok_json(runner, [*args, "--at", "5,10", "--json"])
    assert d["t"] == [5.0, 10.0]
    ref = _scipy_g3_g1(aircraft, controllers, x0, [5.0, 10.0])
    assert_allclose(d["x"], ref[:, :4], rtol=0, atol=1e-6)
    assert_allclose(d["X"], ref[:, 4], rtol=0, atol=1e-5)
    assert_allclose(d["h"], ref[:, 5], rtol=0, atol=1e-5)
    G1 = controllers["G1"]
    assert_allclose(d["u"], G1.u_ref - (ref[:, :4] - G1.x_ref) @ G1.gain.T, rtol=0, atol=1e-6)
    assert d["active"] == ["G1", "G1"]
    assert d["completed"] is True
    assert d["inputs_within_limits"] is False
    # downrange grows by about V per second
    assert d["X"][1] - d["X"][0] == pytest.approx(5 * 21.0, rel=0.01)


def test_simulate_warns_about_inputs_on_stderr(runner):
    res = runner.invoke(app, ["simulate", "--switch", "G1@3.0", "--at", "10", "--json"])
    assert res.exit_code == 0
    assert "inputs outside limits: worst CT" in " ".join(res.stderr.split())
    json.loads(res.stdout)


def test_simulate_csv(runner, tmp_path, aircraft, controllers, x0):
    """The CSV of a 1 s flight of G3 (the default controller) holds scipy's flight every 0.01 s."""
    from scipy.integrate import solve_ivp

    from trustuav.analysis.simulate import closed_loop_vector_field

    p = tmp_path / "t.csv"
    res = runner.invoke(app, ["simulate", "--t-final", "1", "--csv", str(p)])
    assert res.exit_code == 0, res.output
    data = np.genfromtxt(p, delimiter=",", names=True, dtype=None, encoding="utf-8")
    t = data["t_s"]
    assert_allclose(t, np.linspace(0.0, 1.0, 101), rtol=0, atol=1e-12)
    f = closed_loop_vector_field(aircraft, controllers["G3"])
    ref = solve_ivp(f, (0, 1), np.r_[x0, 0, 0], t_eval=t, method="DOP853", rtol=1e-10, atol=1e-12).y.T
    got = np.c_[[data[k] for k in ("V_mps", "alpha_rad", "theta_rad", "q_radps")]].T
    assert_allclose(got, ref[:, :4], rtol=0, atol=1e-6)
    assert set(data["active"]) == {"G3"}


# --------------------------------------------------------------------------- errors
def test_trim_too_steepfails(runner):
    msg = fails(runner, ["trim", "--gamma", "-0.05"])
    assert msg.startswith("error:")
    assert "needs CT = -0.0018" in msg
    assert "steepest descent reachable at CT = 0.0 is gamma = -0.04476 rad" in msg


def test_design_missing_conjugatefails(runner):
    msg = fails(runner, ["design", "--poles", "-5+5.5j,-2,-3,-4"])
    assert "poles must come in conjugate pairs; got -5+5.5j without -5-5.5j" in msg


def test_design_unparsable_polesfails(runner):
    msg = fails(runner, ["design", "--poles", "abc,-1,-2,-3"])
    assert "could not parse pole 'abc'" in msg


def test_missing_aircraft_filefails(runner, tmp_path):
    p = tmp_path / "nonexistent.toml"
    for cmd in (["trim"], ["linearize"], ["aux"]):
        msg = fails(runner, [*cmd, "--aircraft", str(p)])
        assert f"aircraft file {p} does not exist" in msg


def test_simulate_csv_existsfails(runner, tmp_path):
    p = tmp_path / "exists.csv"
    p.write_text("keep\n", encoding="utf-8")
    args = ["simulate", "--t-final", "1", "--csv", str(p)]
    msg = fails(runner, args)
    assert "exists; choose another path or pass --force" in msg
    assert p.read_text(encoding="utf-8") == "keep\n"
    res = runner.invoke(app, [*args, "--force"])
    assert res.exit_code == 0
    assert p.read_text(encoding="utf-8").startswith("t_s,")


@pytest.mark.parametrize(
    ("args", "fragment"),
    [
        (["linearize", "--at", "nowhere"], "--at must be 'paper' or 'trim'"),
        (["simulate", "--controller", "G9"], "no controller named 'G9'"),
        (["simulate", "--switch", "G1"], "--switch must be CHILD@T_D"),
        (["simulate", "--x0", "1,2"], "--x0 needs 4 numbers"),
        (["simulate", "--switch", "G1@20"], "must be after 0 and before --t-final = 10 s"),
        (["trim", "--airspeed", "100"], "outside the aircraft's envelope"),
    ],
)
def test_other_errors(runner, args, fragment):
    assert fragment in fails(runner, args)


def test_error_text_with_brackets_is_not_markup(runner):
    msg = fails(runner, ["simulate", "--x0", "[/]"])
    assert "[/]" in msg


def test_simulate_bound_stops_the_run(runner):
    d = ok_json(
        runner, ["simulate", "--controller", "G3", "--t-final", "10", "--bound", "theta=-0.005:", "--json"]
    )
    assert d["completed"] is False
    assert "theta = -0.005 fell below the bound -0.005" in d["message"]
    assert d["t"][-1] < 1.0
    assert min(x[2] for x in d["x"]) >= -0.005 - 1e-8


def test_simulate_bad_bound(runner):
    msg = fails(runner, ["simulate", "--bound", "pitch=0:1"])
    assert "--bound must be NAME=LO:HI with NAME one of V, alpha, theta, q, got 'pitch=0:1'" in msg
