"""A failed search is no proof (docs/design-for-trust.md#what-a-failure-means): the synthesis
commands say "ruled out" only where a trim sweep of the envelope rules γ* out, with the computed
bound, and "not found by the search" otherwise. Results are checked independently of the
optimiser (numpy eig of a central-difference Jacobian, a scipy solve_ivp flight, scipy's root)."""

import json
import re
from importlib import resources

import numpy as np
import pytest
import scipy.integrate
import scipy.optimize

from trustuav.cli import app
from trustuav.errors import TrimError
from trustuav.model.aircraft import load_aircraft
from trustuav.model.paper_data import paper_x0
from trustuav.model.trim import no_steady_flight, steady_gamma_range, trim, trim_sweep
from trustuav.synthesis import SynthesisError, synthesize


def _aircraft_file(tmp_path, old, new, name="narrow.toml"):
    text = (resources.files("trustuav") / "data" / "langelaan-mav.toml").read_text(encoding="utf-8")
    assert old in text
    p = tmp_path / name
    p.write_text(text.replace(old, new), encoding="utf-8")
    return p


@pytest.fixture(scope="module")
def narrow(tmp_path_factory):
    """The default aircraft with its envelope narrowed to 15–25 m/s: no steady descent at
    C_T >= 0 steeper than the zero-thrust glide at 25 m/s (about -0.0569 rad)."""
    p = _aircraft_file(tmp_path_factory.mktemp("ac"), "V = [5.0, 40.0]", "V = [15.0, 25.0]")
    return p, load_aircraft(p)


def _closed_loop(ac, G, x_ref, u_ref):
    def f(x):
        return np.asarray(ac.dynamics(x, u_ref - G @ (x - x_ref)), float)

    return f


def _number(pattern, text):
    m = re.search(pattern, text)
    assert m, (pattern, text)
    return float(m.group(1))


# --------------------------------------------------------------------------- a result
@pytest.mark.slow
def test_synthesize_minus_003_succeeds_and_flies_it(runner, aircraft):
    r = runner.invoke(app, ["synthesize", "--gamma", "-0.03", "--json"])
    assert r.exit_code == 0, r.stderr
    d = json.loads(r.stdout)
    G = np.asarray(d["gain"], float)
    x_ref, u_ref = np.asarray(d["reference"]["x"], float), np.asarray(d["reference"]["u"], float)
    f = _closed_loop(aircraft, G, x_ref, u_ref)
    # an independent flight (scipy, DOP853) from the paper's x0 converges to the reported x_a
    sol = scipy.integrate.solve_ivp(
        lambda t, x: f(x), (0.0, 60.0), paper_x0(), method="DOP853", rtol=1e-10, atol=1e-12
    )
    assert sol.success
    x_end = sol.y[:, -1]
    np.testing.assert_allclose(x_end, d["state"], atol=1e-6)
    assert np.linalg.norm(f(x_end)) < 1e-6
    # polished by scipy's root from there: an equilibrium, flying γ* = θ − α
    x_a = scipy.optimize.root(f, x_end, method="lm", options={"xtol": 1e-14, "ftol": 1e-14}).x
    assert np.linalg.norm(f(x_a)) < 1e-10
    assert abs((x_a[2] - x_a[1]) - (-0.03)) < 1e-4
    assert abs((x_end[2] - x_end[1]) - (-0.03)) < 1e-4
    # the steady input within the limits
    u_a = u_ref - G @ (x_a - x_ref)
    assert u_a[0] >= 0.0 and abs(u_a[1]) <= 0.35
    # stable: numpy's eigenvalues of the Jacobian at x_a (central differences) in the left half-plane
    h = 1e-6
    J = np.column_stack([(f(x_a + h * e) - f(x_a - h * e)) / (2 * h) for e in np.eye(4)])
    assert np.max(np.linalg.eigvals(J).real) < -0.05
    assert d["min_CT"] >= 0.0 and abs(d["gamma"] + 0.03) < 1e-4


# --------------------------------------------------------------------------- proven
def test_trim_sweep_bound_is_the_zero_thrust_glide_at_the_envelope_edge(narrow):
    _, ac = narrow
    rng = steady_gamma_range(ac)
    assert rng.airspeeds == 281 and rng.V_range == (15.0, 25.0)
    assert rng.upper == np.inf  # C_T has no upper limit: no climb bound
    assert rng.V_lower == pytest.approx(25.0, abs=1e-3)
    # independently: the trim at 25 m/s just shallower than the bound needs C_T >= 0, and just
    # steeper it needs C_T < 0 (TrimError names the same steepest descent)
    assert trim(ac, 25.0, rng.lower + 1e-4).input[0] >= 0.0
    with pytest.raises(TrimError) as err:
        trim(ac, 25.0, rng.lower - 1e-4)
    assert err.value.nearest["gamma"] == pytest.approx(rng.lower, abs=1e-8)
    assert -0.0575 < rng.lower < -0.0565
    # and at every airspeed of the envelope a trim at -0.06 needs C_T < 0
    _, U, ok = trim_sweep(ac, -0.06)
    assert ok.all() and np.all(U[:, 0] < 0)


def test_default_aircraft_descent_to_minus_006_is_not_ruled_out(aircraft):
    # steady flight at -0.06 with C_T >= 0 exists at 28 m/s: the sweep must not claim otherwise
    assert trim(aircraft, 28.0, -0.06).input[0] > 0.0
    assert no_steady_flight(aircraft, -0.06) is None
    assert no_steady_flight(aircraft, 0.3) is None  # no C_T upper limit: any climb is steady somewhere


def test_cli_synthesize_reports_a_proven_infeasible_gamma_with_the_bound(runner, narrow, tmp_path):
    path, ac = narrow
    save = tmp_path / "x.toml"
    r = runner.invoke(app, ["synthesize", "--gamma", "-0.08", "--aircraft", str(path), "--save", str(save)])
    assert r.exit_code == 2
    msg = " ".join(r.stderr.split())
    assert (
        "ruled out by a trim sweep: no steady flight at gamma = -0.08 rad exists with C_T in [0, inf]" in msg
    )
    assert "for V in [15, 25] m/s" in msg and "by a trim sweep of 281 airspeeds" in msg
    assert "not interval arithmetic" in msg and "not found by the search" not in msg
    bound = _number(r"steepest descent reachable gamma = (-?[0-9.]+) rad", msg)
    assert bound == pytest.approx(steady_gamma_range(ac).lower, abs=1e-5)
    assert -0.0575 < bound < -0.0565
    assert not save.exists()


def test_proof_in_python_and_for_a_climb_with_a_thrust_ceiling(tmp_path):
    weak = load_aircraft(_aircraft_file(tmp_path, "CT = [0.0, inf]", "CT = [0.0, 0.026]", "weak.toml"))
    with pytest.raises(SynthesisError) as err:
        synthesize(weak, 0.2)
    p = err.value.proof
    assert p is not None and err.value.nearest is None
    assert "ruled out by a trim sweep: no steady flight at gamma = 0.2 rad" in str(err.value)
    assert "steepest climb reachable gamma = " in str(err.value)
    assert p.range.V_upper == pytest.approx(40.0, abs=1e-3)
    assert 0.100 < p.range.upper < 0.110
    # independently: at 40 m/s just below the bound C_T <= 0.026 suffices, above it does not
    assert trim(weak, 40.0, p.range.upper - 1e-4).input[0] <= 0.026
    with pytest.raises(TrimError, match="too steep"):
        trim(weak, 40.0, p.range.upper + 1e-4)


def test_library_build_and_child_say_proven_too(runner, narrow, tmp_path):
    path, _ = narrow
    spec = tmp_path / "s.toml"
    spec.write_text('[[fcm]]\nname = "hold"\ngamma = 0.0\n\n[[fcm]]\nname = "dive"\ngamma = -0.08\n')
    r = runner.invoke(
        app, ["library", "build", str(spec), "--out", str(tmp_path / "l.toml"), "--aircraft", str(path)]
    )
    assert r.exit_code == 2
    msg = " ".join(r.stderr.split())
    assert "fcm 'dive'" in msg and "ruled out by a trim sweep: no steady flight at gamma = -0.08 rad" in msg
    r = runner.invoke(
        app, ["synthesize-child", "--parent", "G3", "--gamma", "-0.08", "--aircraft", str(path)]
    )
    assert r.exit_code == 2
    msg = " ".join(r.stderr.split())
    assert "ruled out by a trim sweep: no steady flight at gamma = -0.08 rad" in msg


# --------------------------------------------------------------------------- not found
def test_a_failed_search_from_given_seeds_says_not_found(aircraft):
    # the search from descend3's free parameters alone (as a library's later pass runs it):
    # quick, and -0.06 is not ruled out by the trim sweep, so the words are "not found"
    from trustuav.synthesis.library import load_library

    z = np.asarray(load_library()[1]["descend3"]["free_parameters"], float)
    with pytest.raises(SynthesisError) as err:
        synthesize(aircraft, -0.06, starts=paper_x0()[None], multistart=0, initial=[z])
    e = err.value
    msg = " ".join(str(e).split())
    assert e.proof is None and "proven" not in msg and "ruled out" not in msg
    assert "was not found by the search" in msg and "no proof that none exists" in msg
    assert "nor does a trim sweep of the envelope's airspeeds rule steady flight at this gamma out" in msg
    assert e.result is not None and e.result.min_CT >= 0.0
    assert -0.06 < e.nearest <= -0.03 + 1e-4
    assert e.nearest == pytest.approx(e.result.fcm.gamma, abs=1e-12)


@pytest.mark.slow
def test_a_failed_search_without_proof_says_not_found(aircraft):
    with pytest.raises(SynthesisError) as err:
        synthesize(aircraft, -0.06, starts=paper_x0()[None], multistart=1)
    e = err.value
    msg = " ".join(str(e).split())
    assert e.proof is None
    assert "was not found by the search" in msg and "no proof that none exists" in msg
    assert "proven" not in msg and "ruled out" not in msg and "cannot be flown" not in msg
    assert "continuation in gamma*" in msg
    # the nearest γ is a real controller within the limits
    assert e.result is not None and e.result.min_CT >= 0.0
    assert -0.06 < e.nearest < -0.040
    assert e.nearest == pytest.approx(e.result.fcm.gamma, abs=1e-12)
