"""Controller design: the paper's gains, LFC, robust placement, LQR (model.md#linear-model-and-gains, §7)."""

from __future__ import annotations

import builtins
import warnings

import numpy as np
import pytest
import scipy.linalg
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from numpy.testing import assert_allclose
from scipy.optimize import linear_sum_assignment

from trustuav.controllers.controller import Controller
from trustuav.controllers.files import load_controllers, save_controllers
from trustuav.controllers.methods import lfc, lfc_family, lqr, robust
from trustuav.controllers.poles import parse_poles
from trustuav.errors import ControllerFileError, DesignError, OutputError, UnstableDesignWarning
from trustuav.model.linearize import LinearModel, linearize
from trustuav.model.paper_data import paper_reference

PAPER_POLES = "-5+5.5j,-5-5.5j,-2+2.5j,-2-2.5j"


@pytest.fixture(scope="module")
def model(aircraft) -> LinearModel:
    return linearize(aircraft, *paper_reference())


def _pole_error(placed, requested) -> np.ndarray:
    """Distance of each requested pole to its partner in the best one-to-one matching."""
    placed = np.asarray(placed, complex)
    requested = np.asarray(requested, complex)
    D = np.abs(requested[:, None] - placed[None, :])
    rows, cols = linear_sum_assignment(D)
    return D[rows, cols]


def _numpy_kappa(M) -> float:
    _, V = np.linalg.eig(M)
    return float(np.linalg.cond(V / np.linalg.norm(V, axis=0), 2))


# --------------------------------------------------------------------------- paper gains
@pytest.mark.parametrize("name", ["G1", "G2", "G3"])
def test_paper_gains_place_paper_poles(controllers, paper, name):
    c = controllers[name]
    requested = parse_poles(paper["controllers"][name]["poles"])
    assert_allclose(c.gain, np.array(paper["controllers"][name]["gain"]), rtol=0, atol=0)
    assert np.max(_pole_error(c.poles, requested)) < 0.01
    assert_allclose(np.sort_complex(c.poles), np.sort_complex(np.linalg.eigvals(c.A0)), atol=1e-12)
    assert c.is_stable


def test_G4_places_other_poles_than_printed(controllers, paper):
    c = controllers["G4"]
    really = [-2.99 + 7.51j, -2.99 - 7.51j, -1.51 + 2.50j, -1.51 - 2.50j]
    assert np.max(_pole_error(c.poles, really)) < 0.01
    printed = parse_poles(paper["controllers"]["G4"]["poles"])
    assert_allclose(np.sort_complex(c.requested_poles), np.sort_complex(printed), atol=0)
    assert np.max(_pole_error(c.poles, printed)) > 0.4


def test_A0_and_kappa_of_paper_gain(controllers, model):
    c = controllers["G3"]
    assert_allclose(c.A0, model.A - model.B @ c.gain, rtol=0, atol=1e-15)
    assert_allclose(c.kappa, _numpy_kappa(c.A0), rtol=1e-6)
    assert c.stability_radius == pytest.approx(np.min(np.abs(np.linalg.eigvals(c.A0).real)))
    assert c.bauer_fike_radius == pytest.approx(c.stability_radius / c.kappa)


# --------------------------------------------------------------------------- LFC, random
@settings(derandomize=True, max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n_pairs=st.integers(0, 2))
def test_lfc_places_poles_on_random_controllable_pairs(aircraft, seed, n_pairs):
    rng = np.random.default_rng(seed)
    A = rng.standard_normal((4, 4))
    B = rng.standard_normal((4, 2))
    ctrb = np.hstack([np.linalg.matrix_power(A, k) @ B for k in range(4)])
    assume(np.linalg.matrix_rank(ctrb) == 4 and np.linalg.cond(ctrb) < 1e6)
    poles = []
    for _ in range(n_pairs):
        re, im = -rng.uniform(0.5, 8.0), rng.uniform(0.5, 8.0)
        poles += [complex(re, im), complex(re, -im)]
    poles += [complex(-rng.uniform(0.5, 8.0)) for _ in range(4 - 2 * n_pairs)]
    poles = np.asarray(poles)
    gaps = np.abs(poles[:, None] - poles[None, :])[~np.eye(4, dtype=bool)]
    assume(gaps.min() > 0.1)
    # poles too near an eigenvalue of A make (A - λI) nearly singular
    assume(np.min(np.abs(np.linalg.eigvals(A)[:, None] - poles[None, :])) > 1e-3)
    # one w per conjugate pair (complex) and per real pole (real), in lfc's order: the
    # poles sorted by real then imaginary part, the pole with Im > 0 standing for its pair
    ordered = poles[np.lexsort((poles.imag, poles.real))]
    w = [
        rng.standard_normal(2) + 1j * rng.standard_normal(2) if p.imag > 0 else rng.standard_normal(2)
        for p in ordered
        if p.imag >= 0
    ]
    x_ref, u_ref = paper_reference()
    m = LinearModel(A, B, x_ref, u_ref, np.zeros(4), aircraft)
    try:
        c = lfc(m, poles, w)
    except DesignError as e:  # a draw that makes V singular
        assume("singular" not in str(e))
        raise
    assume(c.kappa < 1e5)
    assert c.gain.shape == (2, 4)
    assert np.isrealobj(c.gain)
    err = _pole_error(np.linalg.eigvals(A - B @ c.gain), poles)
    assert np.all(err <= 1e-8 * np.maximum(1.0, np.abs(poles)))
    assert_allclose(c.kappa, _numpy_kappa(A - B @ c.gain), rtol=1e-6)


# --------------------------------------------------------------------------- LFC, paper model
def test_lfc_explicit_w_is_deterministic_and_w_changes_eigenvectors(model):
    w1 = [[1.0, 1j], [1.0, 0.0]]
    w2 = [[1.0, 0.0], [0.0, 1.0]]
    a = lfc(model, PAPER_POLES, w1)
    b = lfc(model, PAPER_POLES, w1)
    c = lfc(model, PAPER_POLES, w2)
    assert np.array_equal(a.gain, b.gain)
    assert a.kappa == b.kappa
    req = parse_poles(PAPER_POLES)
    for ctl in (a, c):
        assert np.max(_pole_error(ctl.poles, req)) < 1e-9
        assert ctl.method == "lfc"
    assert np.max(np.abs(a.gain - c.gain)) > 1e-2
    assert abs(a.kappa - c.kappa) > 1.0
    # w counts only up to scale
    s = 1 + 2j
    d = lfc(model, PAPER_POLES, [[s, s * 1j], [-3.0, 0.0]])
    assert_allclose(d.gain, a.gain, rtol=1e-9, atol=1e-12)


def test_lfc_family_seed(model):
    f1 = lfc_family(model, PAPER_POLES, count=5, seed=3)
    f2 = lfc_family(model, PAPER_POLES, count=5, seed=3)
    f3 = lfc_family(model, PAPER_POLES, count=5, seed=4)
    assert [c.name for c in f1] == ["LFC1", "LFC2", "LFC3", "LFC4", "LFC5"]
    for a, b in zip(f1, f2, strict=True):
        assert np.array_equal(a.gain, b.gain)
    for a, b in zip(f1, f3, strict=True):
        assert not np.allclose(a.gain, b.gain)
    req = parse_poles(PAPER_POLES)
    for c in f1 + f3:
        assert np.max(_pole_error(c.poles, req)) < 1e-9
    assert len({round(c.kappa, 6) for c in f1}) == 5


def test_lfc_family_best_is_min_kappa(model):
    family = lfc_family(model, PAPER_POLES, count=8, seed=1)
    (best,) = lfc_family(model, PAPER_POLES, count=8, seed=1, best=True)
    kappas = [c.kappa for c in family]
    assert best.kappa == min(kappas)
    assert np.array_equal(best.gain, family[int(np.argmin(kappas))].gain)


# --------------------------------------------------------------------------- robust, LQR
def test_robust_places_poles_with_small_kappa(model):
    r = robust(model, PAPER_POLES)
    req = parse_poles(PAPER_POLES)
    assert np.max(_pole_error(np.linalg.eigvals(r.A0), req)) < 1e-8 * np.max(np.abs(req))
    assert r.method == "robust"
    family = lfc_family(model, PAPER_POLES, count=20, seed=1)
    beaten = sum(r.kappa <= c.kappa for c in family)
    assert beaten >= 16, [c.kappa for c in family]
    assert_allclose(r.kappa, _numpy_kappa(r.A0), rtol=1e-6)


def test_robust_rejects_unknown_method(model):
    with pytest.raises(DesignError, match="robust method must be 'YT' or 'KNV0'"):
        robust(model, PAPER_POLES, method="XX")


@pytest.mark.parametrize(("Q", "R"), [(None, None), (np.diag([10.0, 1.0, 5.0, 0.1]), np.diag([2.0, 0.5]))])
def test_lqr_matches_riccati_solution(model, Q, R):
    c = lqr(model, Q, R)
    Qm = np.eye(4) if Q is None else Q
    Rm = np.eye(2) if R is None else R
    P = scipy.linalg.solve_continuous_are(model.A, model.B, Qm, Rm)
    K = np.linalg.solve(Rm, model.B.T @ P)
    assert_allclose(c.gain, K, rtol=1e-7, atol=1e-9)
    assert c.is_stable
    assert np.all(np.linalg.eigvals(model.A - model.B @ K).real < 0)


def test_lqr_rejects_bad_weights(model):
    with pytest.raises(DesignError, match="R must be positive definite"):
        lqr(model, None, np.diag([1.0, 0.0]))
    with pytest.raises(
        DesignError, match=r"Q must be 4 numbers \(the diagonal\) or a 4x4 matrix, got shape \(3, 3\)"
    ):
        lqr(model, np.eye(3), None)


# --------------------------------------------------------------------------- errors
@pytest.mark.parametrize(
    ("poles", "pattern"),
    [
        ("-5+5.5j,-2,-3,-4", r"conjugate pairs; got -5\+5\.5j without -5-5\.5j"),
        ("-1+1j,-1-2j,-2,-3", "conjugate"),
        ("-1,-1,-1,-2", r"pole -1 is repeated 3 times.*rank\(B\) = 2"),
        ("-1,-2,-3", "need 4 poles for this 4-state model, got 3"),
        ("-1,-2,-3,-4,-5", "need 4 poles for this 4-state model, got 5"),
    ],
)
@pytest.mark.parametrize("method", ["lfc", "robust", "family"])
def test_bad_pole_sets(model, poles, pattern, method):
    with pytest.raises(DesignError, match=pattern):
        if method == "lfc":
            lfc(model, poles, [[1.0, 0.0]] * 4)
        elif method == "robust":
            robust(model, poles)
        else:
            lfc_family(model, poles, count=2)


def test_uncontrollable_pair(aircraft):
    # state 0 obeys x0' = -x0 whatever the input: row 0 of A is [-1, 0, 0, 0] and B[0] = 0
    A = np.array(
        [
            [-1.0, 0.0, 0.0, 0.0],
            [0.3, 2.0, 1.0, 0.0],
            [0.0, 0.5, 3.0, 1.0],
            [0.1, 0.0, 0.2, 4.0],
        ]
    )
    B = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0], [1.0, 1.0]])
    x_ref, u_ref = paper_reference()
    m = LinearModel(A, B, x_ref, u_ref, np.zeros(4), aircraft)
    with pytest.raises(DesignError, match=r"not controllable: the mode\(s\) at -1 "):
        lfc(m, "-2,-3,-4,-5", [[1.0, 0.0]] * 4)
    with pytest.raises(DesignError, match="not controllable"):
        robust(m, "-2,-3,-4,-5")
    with pytest.raises(DesignError, match="not controllable"):
        lqr(m)


def test_singular_eigenvector_matrix(model):
    # sorted poles are -3, -2, -1, -1: the same w (up to scale) for both copies of -1 gives
    # the same eigenvector twice
    for w_last in ([1.0, 1.0], [-2.0, -2.0]):
        with pytest.raises(DesignError, match="eigenvector matrix V is singular"):
            lfc(model, "-3,-2,-1,-1", [[1.0, 0.0], [0.0, 1.0], [1.0, 1.0], w_last])
    # two independent w for the repeated pole are fine
    c = lfc(model, "-3,-2,-1,-1", [[1.0, 0.0], [0.0, 1.0], [1.0, 1.0], [1.0, -1.0]])
    assert np.max(_pole_error(c.poles, [-3, -2, -1, -1])) < 1e-6


def test_wrong_free_parameters(model):
    with pytest.raises(DesignError, match="need 2 free-parameter vectors w"):
        lfc(model, PAPER_POLES, [[1.0, 0.0]])
    with pytest.raises(DesignError, match="must have 2 entries"):
        lfc(model, PAPER_POLES, [[1.0, 0.0, 1.0], [1.0, 0.0, 0.0]])
    with pytest.raises(DesignError, match="w is zero"):
        lfc(model, PAPER_POLES, [[0.0, 0.0], [1.0, 0.0]])
    with pytest.raises(DesignError, match="must be real"):
        lfc(model, "-1,-2,-3,-4", [[1.0, 1j], [1.0, 0.0], [0.0, 1.0], [1.0, 1.0]])


@pytest.mark.parametrize("text", ["abc", "-1,-2,x,-4", "__import__('os')", "1+", "-2±", "()"])
def test_unparsable_poles(text, monkeypatch):
    def forbidden(*args, **kwargs):
        raise AssertionError("parse_poles must never evaluate its input")

    monkeypatch.setattr(builtins, "eval", forbidden)
    monkeypatch.setattr(builtins, "exec", forbidden)
    with pytest.raises(DesignError, match="could not parse pole"):
        parse_poles(text)


def test_parse_poles_never_runs_code(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    with pytest.raises(DesignError, match="could not parse pole"):
        parse_poles("__import__('pathlib').Path('pwned').touch()")
    assert not (tmp_path / "pwned").exists()


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        ("-2±2.5j", [-2 + 2.5j, -2 - 2.5j]),
        ("-2+-2.5j", [-2 + 2.5j, -2 - 2.5j]),
        ("-5+5.5j, -5-5.5j ; -1", [-5 + 5.5j, -5 - 5.5j, -1]),
        ("−3±1i", [-3 + 1j, -3 - 1j]),
        ([-1, "-2±1j", -3.5], [-1, -2 + 1j, -2 - 1j, -3.5]),
    ],
)
def test_parse_poles(text, expected):
    assert_allclose(parse_poles(text), np.asarray(expected, complex), rtol=0, atol=0)


def test_nonfinite_pole():
    with pytest.raises(DesignError, match="finite"):
        parse_poles("nan,-1,-2,-3")


def test_unstable_poles_warn_unless_allowed(model):
    poles = "1,-1,-2,-3"
    w = [[1.0, 0.0], [0.0, 1.0], [1.0, 1.0], [1.0, -1.0]]
    with pytest.warns(UnstableDesignWarning, match="not in the open left half plane"):
        c = lfc(model, poles, w)
    assert not c.is_stable
    with pytest.warns(UnstableDesignWarning, match="not in the open left half plane"):
        robust(model, poles)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        c = lfc(model, poles, w, allow_unstable=True)
        robust(model, poles, allow_unstable=True)
        lfc_family(model, poles, count=2, allow_unstable=True)
    assert np.max(_pole_error(c.poles, [1, -1, -2, -3])) < 1e-8


def test_stable_design_does_not_warn(model):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        lfc_family(model, PAPER_POLES, count=2)
        robust(model, PAPER_POLES)


# --------------------------------------------------------------------------- files
def test_save_load_round_trip(tmp_path, model, aircraft):
    cs = [*lfc_family(model, PAPER_POLES, count=2, seed=5), robust(model, PAPER_POLES)]
    p = save_controllers(cs, tmp_path / "sub" / "ctl.toml")
    assert p.is_file()
    loaded = load_controllers(p, aircraft)
    assert list(loaded) == ["LFC1", "LFC2", "RPA"]
    for c in cs:
        back = loaded[c.name]
        assert isinstance(back, Controller)
        assert np.array_equal(back.gain, c.gain)
        assert back.method == c.method
        assert_allclose(back.requested_poles, c.requested_poles, rtol=0, atol=0)
        assert_allclose(back.x_ref, c.x_ref, rtol=0, atol=0)
        assert_allclose(back.u_ref, c.u_ref, rtol=0, atol=0)
        assert_allclose(back.poles, c.poles, atol=1e-12)
        assert back.kappa == pytest.approx(c.kappa, rel=1e-12)


def test_save_refuses_to_overwrite(tmp_path, model):
    cs = lfc_family(model, PAPER_POLES, count=1)
    p = tmp_path / "ctl.toml"
    p.write_text("keep me\n", encoding="utf-8")
    with pytest.raises(OutputError, match=r"exists; choose another path or pass overwrite=True"):
        save_controllers(cs, p)
    assert p.read_text(encoding="utf-8") == "keep me\n"
    save_controllers(cs, p, overwrite=True)
    assert np.array_equal(load_controllers(p)["LFC1"].gain, cs[0].gain)


def test_load_controllers_errors(tmp_path):
    with pytest.raises(ControllerFileError, match="does not exist"):
        load_controllers(tmp_path / "none.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("[controllers.G]\ngain = [[1.0, 2.0, 3.0], [1.0, 2.0, 3.0]]\n", encoding="utf-8")
    with pytest.raises(ControllerFileError, match=r"key 'controllers\.G\.gain'"):
        load_controllers(bad)


@pytest.mark.parametrize("name", ["my gain", "G.1"])
def test_save_load_round_trip_any_name(tmp_path, model, name):
    c = robust(model, PAPER_POLES, name=name)
    p = save_controllers([c], tmp_path / "ctl.toml")
    assert np.array_equal(load_controllers(p)[name].gain, c.gain)


def test_save_load_round_trip_is_exact(tmp_path, model):
    """tomli_w writes each float as its repr: gains, reference and poles read back bit for bit,
    and the file written from what was read is the same file, byte for byte."""
    from trustuav._io import tomllib

    cs = [
        lqr(model, name="LQR"),
        *lfc_family(model, PAPER_POLES, count=2),
        robust(model, PAPER_POLES, name="my gain"),
    ]
    p = save_controllers(cs, tmp_path / "a.toml")
    text = p.read_text(encoding="utf-8")
    assert text.startswith("# trustuav controllers: u = u_ref - G (x - x_ref)\n")
    assert f"# LQR: kappa = {cs[0].kappa:.6g}\n" in text
    raw = tomllib.loads(text)
    assert raw["reference"] == {"x": model.x_ref.tolist(), "u": model.u_ref.tolist()}
    back = load_controllers(p)
    assert list(back) == [c.name for c in cs]
    for c in cs:
        b = back[c.name]
        assert raw["controllers"][c.name]["gain"] == c.gain.tolist()
        assert np.array_equal(b.gain, c.gain) and b.method == c.method
        assert np.array_equal(b.requested_poles, c.requested_poles)
    q = save_controllers(list(back.values()), tmp_path / "b.toml")
    assert q.read_bytes() == p.read_bytes()


def test_save_refuses_a_name_it_could_not_read_back(tmp_path, model):
    c = robust(model, PAPER_POLES)
    bad = Controller("tab\there", c.gain, model)
    with pytest.raises(ControllerFileError, match="printable"):
        save_controllers([bad], tmp_path / "c.toml")
    assert not (tmp_path / "c.toml").exists()
