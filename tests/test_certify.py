"""Certified trust: interval enclosures, the branch-and-bound proof, certificates and ``trustuav roa``.

The proofs are checked against the engine's own flights: states drawn inside a proven set are
flown 60 s and must all converge to x_a (and, under ``check``, keep their commands within the
limits). The slow tests do it for every paper FCM under both policies at the full budget.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

import trustuav as tu
from cli_helpers import fails
from roa_helpers import check_proof_certificate as _check_proof_certificate
from roa_helpers import ellipsoid_states as _ellipsoid_states
from trustuav.certify import _poly
from trustuav.certify.basin import Basin, fly_states
from trustuav.certify.certificate import CONTRACT_KEYS
from trustuav.engine._config import jax_module
from trustuav.engine._interval import RULES, Interval, interval_eval

jax = jax_module()
import jax.numpy as jnp  # noqa: E402

# Cold, the interval programs of two structures take minutes to compile on 2 cores: the whole
# module runs under `make test-slow` (and CI), not `make test`.
pytestmark = pytest.mark.slow

BOX = np.array([5.0, 0.25, 0.5, 2.0])


# --------------------------------------------------------------------------- interval enclosures
def _violations(fn, lo, hi, rng, samples=64):
    """How many sampled values of ``fn`` over the boxes [lo, hi] (B, n) fall outside its interval
    enclosure (a relative slack of 1e-12 for the round-to-nearest ends)."""
    enc = jax.jit(jax.vmap(lambda a, b: interval_eval(fn, Interval(a, b))))(lo, hi)
    B, n = lo.shape
    u = rng.random((B, samples, n))
    u[:, :4] = np.round(u[:, :4])  # corners too
    X = lo[:, None] + u * (hi - lo)[:, None]
    vals = np.asarray(jax.jit(jax.vmap(jax.vmap(fn)))(X))
    elo, ehi = np.asarray(enc.lo)[:, None], np.asarray(enc.hi)[:, None]
    tol = 1e-12 * (1.0 + np.abs(vals))
    return int(np.sum((vals < elo - tol) | (vals > ehi + tol)))


ELEMENTARY = {
    "sin": lambda x: jnp.sin(x[0]),
    "cos": lambda x: jnp.cos(x[0] * 3.0),
    "abs": lambda x: jnp.abs(x[0]) - x[1],
    "exp-sqrt": lambda x: jnp.exp(x[0]) + jnp.sqrt(x[1] ** 2 + 1.0),
    "powers": lambda x: x[0] ** 3 - x[1] ** 2 + x[0] ** 4,
    "div": lambda x: x[0] / (x[1] ** 2 + 0.5),
    "mul": lambda x: x[0] * x[1] * x[0],
    "where": lambda x: jnp.where(x[0] > 0, x[0], -2.0 * x[0]),
    "logistic-max": lambda x: jax.nn.sigmoid(3.0 * x[0]) + jnp.maximum(x[1], 0.2),
    "pow": lambda x: (x[0] ** 2 + 1.0) ** 1.5,
    "dot": lambda x: jnp.array([[1.0, -2.0], [0.5, 3.0]]) @ x,
    "polyval": lambda x: jnp.polyval(jnp.array([0.3, -1.0, 2.0, 0.1]), x[0]),
}


@pytest.mark.parametrize("name", sorted(ELEMENTARY))
def test_interval_rules_enclose_sampled_values(name):
    rng = np.random.default_rng(1)
    c = rng.normal(size=(400, 2)) * 2.0
    w = rng.random((400, 2)) ** 2 * 3.0
    assert _violations(ELEMENTARY[name], c - w, c + w, rng) == 0


def test_the_enclosure_check_catches_a_wrong_rule(monkeypatch):
    """A rule that forgets sin's maxima inside the interval is caught (the check can fail)."""
    monkeypatch.setitem(
        RULES,
        "sin",
        lambda x, **_: Interval(
            jnp.minimum(jnp.sin(x.lo), jnp.sin(x.hi)), jnp.maximum(jnp.sin(x.lo), jnp.sin(x.hi))
        ),
    )
    rng = np.random.default_rng(2)
    c = rng.normal(size=(200, 2))
    assert _violations(lambda x: jnp.sin(x[0]) + 0.0 * x[1], c - 1.5, c + 1.5, rng) > 0


def _aerosonde():
    from importlib import resources

    ac = tu.load_aircraft(resources.files("trustuav") / "data" / "aerosonde.toml")
    op = tu.trim(ac, 25.0)
    return ac, tu.lqr(tu.linearize(ac, op.state, op.input)), op.state


@pytest.mark.parametrize("structure", ["langelaan", "aerosonde"])
def test_closed_loop_and_jacobian_enclosures_hold_on_both_structures(structure, aircraft, controllers):
    from trustuav.engine._dynamics import closed_loop

    if structure == "langelaan":
        ac, c = aircraft, controllers["G3"]
        x0 = tu.auxiliary_equilibrium(c).state
    else:
        ac, c, x0 = _aerosonde()
    f = lambda x: closed_loop(ac.params, c.gains, x)  # noqa: E731
    rng = np.random.default_rng(3)
    B = 300
    centre = x0 + (2 * rng.random((B, 4)) - 1) * BOX * 0.6
    half = BOX * 0.4 * rng.random((B, 1)) ** 2 * rng.random((B, 4))
    lo, hi = centre - half, centre + half
    assert _violations(f, lo, hi, rng) == 0
    assert _violations(jax.jacfwd(f), lo, hi, rng, samples=24) == 0


def test_an_unknown_primitive_is_named():
    with pytest.raises(NotImplementedError, match="'erf_inv'"):
        interval_eval(lambda x: jax.scipy.special.erfinv(x), Interval(jnp.zeros(()), jnp.ones(()) * 0.5))


# --------------------------------------------------------------------------- polynomials
def test_a_polynomial_composed_with_an_affine_map_evaluates_the_same():
    rng = np.random.default_rng(4)
    exps = _poly.exponents(3, 4)
    coefs = rng.normal(size=len(exps))
    A, b = rng.normal(size=(3, 4)), rng.normal(size=3)
    p = _poly.compose(exps, coefs, A, b)
    E = rng.normal(size=(50, 4))
    direct = _poly.evaluate(exps, coefs, E @ A.T + b)
    ex, co = _poly.to_arrays(p)
    assert np.allclose(_poly.evaluate(ex, co, E), direct, rtol=1e-10, atol=1e-10)


# --------------------------------------------------------------------------- certificates by hand
def _by_hand(controller, kind="quadratic", domain=None):
    from trustuav.certify.certificate import limits_of

    xa = tu.auxiliary_equilibrium(controller).state
    if kind == "quadratic":
        spec = {"kind": "quadratic", "P": np.diag([4.0, 100.0, 25.0, 1.0]).tolist()}
        level, method, guarantee = 0.05, "quadratic", "proof"
    else:
        exps = _poly.exponents(4, 4)
        coefs = np.random.default_rng(5).normal(size=len(exps)) * 0.1
        coefs[exps.index((2, 0, 0, 0))] = 3.0
        spec = {"kind": "polynomial", "exponents": [list(e) for e in exps], "coefficients": coefs.tolist()}
        level, method, guarantee = 0.2, "statistical", "statistical"
    return tu.Certificate(
        fcm=controller.name,
        center=xa,
        method=method,
        guarantee=guarantee,
        input_policy="check",
        V_spec=spec,
        level=level,
        box=BOX,
        epsilon=1e-3 if guarantee == "statistical" else None,
        delta=1e-3 if guarantee == "statistical" else None,
        domain=domain,
        _limits=limits_of(controller),
    )


@pytest.mark.parametrize("kind", ["quadratic", "polynomial"])
def test_contains_batched_equals_single(kind, controllers):
    c = controllers["G3"]
    cert = _by_hand(
        c, kind, domain=None if kind == "quadratic" else {"box": BOX.tolist(), "input_limits": True}
    )
    rng = np.random.default_rng(6)
    X = cert.center + (2 * rng.random((300, 4)) - 1) * BOX * (0.03 if kind == "quadratic" else 0.2)
    batch = cert.contains(X)
    assert batch.dtype == bool and batch.shape == (300,)
    assert 0 < batch.sum() < 300
    assert [cert.contains(x) for x in X] == batch.tolist()
    assert np.allclose([cert.V(x) for x in X], cert.V(X))
    assert isinstance(cert.contains(X[0]), bool) and isinstance(cert.V(X[0]), float)


def test_a_domain_restricts_a_statistical_set(controllers):
    c = controllers["G3"]
    free = _by_hand(c, "polynomial")
    cut = _by_hand(c, "polynomial", domain={"box": BOX.tolist(), "input_limits": True})
    rng = np.random.default_rng(7)
    X = cut.center + (2 * rng.random((2000, 4)) - 1) * BOX * 0.5
    u = c.control(X)
    within = np.all((u >= c.aircraft.u_lower) & (u <= c.aircraft.u_upper), axis=1)
    assert np.array_equal(cut.contains(X), free.contains(X) & within)


def test_the_json_contract_keys_and_a_round_trip(controllers):
    c = controllers["G3"]
    for cert in (_by_hand(c), _by_hand(c, "polynomial", {"box": BOX.tolist(), "input_limits": False})):
        d = json.loads(json.dumps(cert.to_dict()))
        assert list(d)[: len(CONTRACT_KEYS)] == list(CONTRACT_KEYS)
        assert d["V"]["kind"] in ("quadratic", "polynomial")
        assert d["guarantee"] in ("proof", "statistical") and d["method"] in (
            "quadratic",
            "sos",
            "statistical",
        )
        back = tu.Certificate.from_dict(d, c)
        X = cert.center + np.random.default_rng(8).normal(size=(100, 4)) * BOX * 0.05
        assert np.array_equal(back.contains(X), cert.contains(X))


# --------------------------------------------------------------------------- the proof
@pytest.fixture(scope="module")
def lyapunov_proof(controllers):
    """A proof for G3 (policy ignore) with P from the Lyapunov equation of A_G(x_a), started far
    above any level that holds."""
    import scipy.linalg

    from trustuav.certify._bnb import Data, prove
    from trustuav.engine._dynamics import closed_loop

    c = controllers["G3"]
    ac = c.aircraft
    xa = tu.auxiliary_equilibrium(c).state
    Ja = np.asarray(jax.jacfwd(lambda x: closed_loop(ac.params, c.gains, x))(jnp.asarray(xa)))
    P = scipy.linalg.solve_continuous_lyapunov(Ja.T, -np.diag(1.0 / BOX**2))
    P = 0.5 * (P + P.T) / 0.05  # the true level is near 1e-2 here
    L = np.linalg.cholesky(P)
    d = Data(ac.params, c.gains, xa, np.linalg.inv(L.T), L.T.copy(), np.zeros(1))
    return c, P, xa, prove(d, 1.0, max_seconds=30.0)


def test_the_proof_lowers_a_level_that_does_not_hold(lyapunov_proof):
    proof = lyapunov_proof[3]
    assert proof.counterexamples > 0 and 0 < proof.level < proof.counterexample_level < 1.0
    assert proof.local > 0  # the boxes about x_a settled by the local bound


def test_vdot_is_negative_at_states_sampled_in_the_proven_set(lyapunov_proof):
    from trustuav.engine._dynamics import closed_loop

    c, P, xa, proof = lyapunov_proof
    X = _ellipsoid_states(P, proof.level, xa, 20000, np.random.default_rng(9))
    f = np.asarray(jax.jit(jax.vmap(lambda x: closed_loop(c.aircraft.params, c.gains, x)))(X))
    vdot = 2.0 * np.einsum("ni,ij,nj->n", X - xa, P, f)
    assert np.all(vdot < 0)
    # and just above the counterexample's level V̇ ≥ 0 somewhere: the level is not far too low
    X2 = _ellipsoid_states(P, proof.counterexample_level * 1.2, xa, 50000, np.random.default_rng(10))
    f2 = np.asarray(jax.jit(jax.vmap(lambda x: closed_loop(c.aircraft.params, c.gains, x)))(X2))
    assert np.any(2.0 * np.einsum("ni,ij,nj->n", X2 - xa, P, f2) >= 0)


def test_states_sampled_in_a_proven_set_converge_when_flown(lyapunov_proof):
    c, P, xa, proof = lyapunov_proof
    X = _ellipsoid_states(P, proof.level, xa, 200, np.random.default_rng(11))
    converged, _, _ = fly_states(c.aircraft, c, X, 60.0)
    assert converged.all()


@pytest.mark.slow  # a proof by branch and bound (up to its budget) and 200 flights of 60 s
def test_region_of_attraction_proves_a_quadratic_set_whose_states_converge(controllers):
    c = controllers["G3"]
    cert = tu.region_of_attraction(
        c.aircraft, c, method="quadratic", input_policy="ignore", samples=3000, budget=120.0, cache=False
    )
    assert cert.method == "quadratic" and cert.level > 0 and cert.basin_fraction is not None
    _check_proof_certificate(cert, c)


def test_the_local_bound_tells_a_definite_hessian():
    from trustuav.certify._bnb import local_margin

    H = -np.diag([2.0, 1.0, 3.0, 0.5])
    assert local_margin(H[None] - 0.1, H[None] + 0.1)[0] < 0
    assert local_margin(H[None] - 0.1, H[None] + 2.0)[0] > 0


def test_the_scenario_bound_sample_count():
    from trustuav.certify.statistical import scenario_samples

    N = scenario_samples(1e-3, 1e-3)
    assert N == math.ceil(math.log(3 / 1e-3) / 1e-3) == 8007
    assert (1 - 1e-3) ** N < 1e-3 / 3


def test_a_scanned_line_keeps_its_longest_piece_of_basin():
    from trustuav.certify.statistical import _longest_run

    G = np.array(
        [
            [0, 1, 1, 0, 1, 1, 1, 0],  # two pieces: the longer, 4..6
            [1, 1, 0, 0, 0, 0, 0, 1],  # touching both ends: 0..1
            [0, 0, 0, 0, 0, 0, 0, 0],  # none
            [1, 1, 1, 1, 1, 1, 1, 1],  # all
        ],
        bool,
    )
    first, last = _longest_run(G)
    assert first.tolist() == [4, 0, 0, 0] and last.tolist() == [6, 1, 0, 7]
    rng = np.random.default_rng(3)
    for row in rng.random((200, 16)) < 0.5:  # against a plain count of each piece
        f, la = _longest_run(row[None])
        piece = row[f[0] : la[0] + 1]
        assert piece.all() or not row.any()
        best = max((len(r) for r in "".join("1" if b else "0" for b in row).split("0")), default=0)
        assert la[0] - f[0] + 1 == best or best == 0


# --------------------------------------------------------------------------- the command line
@pytest.mark.parametrize(
    ("args", "words"),
    [
        (["--method", "lyapunov"], "--method must be one of"),
        (["--input-policy", "saturate"], "--input-policy must be check or ignore"),
        (["--samples", "10"], "--samples must be at least 100"),
        (["--fcm", "G9"], "no controller named 'G9'"),
    ],
)
def test_roa_refuses_bad_input_in_one_line(runner, tmp_path, args, words):
    err = fails(runner, ["roa", "--out", str(tmp_path / "d"), *args])
    assert err.startswith("error:") and words in err
    assert not (tmp_path / "d").exists()


def test_roa_refuses_an_out_that_is_a_file_or_holds_results(runner, tmp_path):
    f = tmp_path / "file"
    f.write_text("x")
    assert "not a directory" in fails(runner, ["roa", "--out", str(f)])
    d = tmp_path / "d"
    d.mkdir()
    (d / "certificates.json").write_text("[]")
    assert "--force" in fails(runner, ["roa", "--out", str(d), "--fcm", "G3"])


def test_roa_needs_an_out(runner):
    res = runner.invoke(__import__("trustuav.cli", fromlist=["app"]).app, ["roa"])
    assert res.exit_code == 2 and "--out" in res.stderr


@pytest.fixture
def fake_compute(monkeypatch, controllers):
    """``roa``'s flights and proofs replaced by hand-built results: the command's plumbing only."""
    import trustuav.certify.basin as basin_mod
    import trustuav.certify.figures as fig_mod
    import trustuav.certify.roa as roa_mod

    def basin(aircraft, controller, **kw):
        xa = tu.auxiliary_equilibrium(controller).state
        X = xa + (2 * np.random.default_rng(0).random((200, 4)) - 1) * BOX
        return Basin(controller.name, xa, BOX, kw["input_policy"], X, np.zeros(200, bool), 1.0, 60.0, 1e-4, 0)

    def cert(aircraft, controller, *, method, input_policy, **kw):
        c = _by_hand(controller, "quadratic" if method == "quadratic" else "polynomial")
        from trustuav.certify.certificate import GUARANTEES

        d = {**c.to_dict(), "input_policy": input_policy, "method": method, "guarantee": GUARANTEES[method]}
        return tu.Certificate.from_dict(d, controller)

    def slices(aircraft, controller, center, box, policy, **kw):
        from trustuav.certify.figures import SLICES, SliceBasin

        out = []
        for i, j in SLICES:
            a = center[i] + np.linspace(-1, 1, 21) * box[i] * 0.1
            b = center[j] + np.linspace(-1, 1, 21) * box[j] * 0.1
            out.append(SliceBasin((i, j), a, b, np.ones((21, 21), bool), policy))
        return out

    monkeypatch.setattr(basin_mod, "simulate_basin", basin)
    monkeypatch.setattr(roa_mod, "region_of_attraction", cert)
    monkeypatch.setattr(fig_mod, "slice_basins", slices)


def test_roa_json_is_the_contract_and_the_slices_are_drawn(runner, tmp_path, fake_compute):
    from trustuav.cli import app

    d = tmp_path / "out"
    res = runner.invoke(app, ["roa", "--controllers", "paper", "--method", "all", "--out", str(d), "--json"])
    assert res.exit_code == 0, (res.output, res.exception)
    got = json.loads(res.stdout)
    assert [(c["fcm"], c["method"]) for c in got] == [
        (g, m) for g in ("G1", "G2", "G3", "G4") for m in ("quadratic", "sos", "statistical")
    ]
    for c in got:
        assert list(c)[: len(CONTRACT_KEYS)] == list(CONTRACT_KEYS)
    assert json.loads((d / "certificates.json").read_text()) == got
    assert sorted(p.name for p in d.iterdir()) == sorted(
        ["certificates.json", *[f"roa_G{i}_check.png" for i in range(1, 5)]]
    )
    # a second run needs --force, and the table says how many proof-set states failed
    assert "--force" in fails(runner, ["roa", "--out", str(d)])
    res = runner.invoke(app, ["roa", "--out", str(d), "--force", "--fcm", "G3", "--method", "quadratic"])
    assert res.exit_code == 0 and "failed in the basin's flights: 0" in " ".join(res.stdout.split())


# --------------------------------------------------------------------------- slow: every FCM
@pytest.mark.slow
@pytest.mark.parametrize("policy", ["ignore", "check"])
@pytest.mark.parametrize("name", ["G1", "G2", "G3", "G4"])
def test_every_paper_proof_set_holds_when_flown(controllers, name, policy):
    c = controllers[name]
    cert = tu.region_of_attraction(c.aircraft, c, method="quadratic", input_policy=policy, samples=20000)
    _check_proof_certificate(cert, c)


@pytest.mark.slow
def test_a_statistical_certificate_passes_its_test_and_states_inside_converge(controllers):
    c = controllers["G3"]
    cert = tu.region_of_attraction(c.aircraft, c, method="statistical", input_policy="ignore", samples=20000)
    assert cert.guarantee == "statistical" and cert.failures == 0 and cert.samples == 8007
    assert cert.epsilon == pytest.approx(math.log(3 / 1e-3) / 8007)
    # the shift was aimed by the estimated share outside the basin, at most AIM·ε, and is the
    # set's level unless a failed test shrank it
    from trustuav.certify.statistical import AIM, CALIBRATION, DEGREE_M, LINES

    cal = cert.info["test"]["calibration"]
    assert cal["outside_aim"] == pytest.approx(AIM * 1e-3)
    assert 0.0 <= cal["outside_estimate"] <= cal["outside_aim"]
    assert 1 <= cal["degree_m"] <= DEGREE_M and cal["shift"] >= 0.0
    assert cal["lines"] == int(CALIBRATION * LINES)
    # each failed test left its draws out, by the level or by cuts of the domain, and the
    # certificate's domain holds every cut made
    left = cert.info["test"]["left_out"]
    assert len(left) == cert.info["test"]["attempts"] - 1
    assert {lo["by"] for lo in left} <= {"level", "cut"}
    if any(lo["by"] == "level" for lo in left):
        assert cert.level < -cal["shift"]
    else:
        assert cert.level == pytest.approx(-cal["shift"])
    assert cert.domain["cuts"] == [c for lo in left for c in lo.get("cuts", [])]
    assert all(lo["cuts"] for lo in left if lo["by"] == "cut")
    from trustuav.certify.statistical import ATTEMPTS

    if len(left) == ATTEMPTS - 1:  # the last test's set is left out by the level only
        assert left[-1]["by"] == "level"
    from trustuav.certify.statistical import _draw_inside

    X = _draw_inside(
        cert.V_spec["exponents"],
        cert.V_spec["coefficients"],
        cert.level,
        cert.center,
        BOX,
        300,
        np.random.default_rng(13),
        c.aircraft,
        c,
        False,
    )
    assert cert.contains(X).all()
    converged, _, _ = fly_states(c.aircraft, c, X, 60.0)
    assert converged.mean() > 0.98  # a statistical set may hold a rare failure; ε ≤ 1e-3 says how rare
    # the coverage it reports is the count of the basin's states inside it, counted again here
    from trustuav.certify.basin import simulate_basin

    basin = simulate_basin(c.aircraft, c, samples=20000, input_policy="ignore")
    counted = (cert.contains(basin.states) & basin.inside).sum() / basin.inside.sum()
    assert cert.basin_fraction == pytest.approx(counted)
    assert cert.basin_fraction > 0.5  # measured 0.901 (G3 ignore, 2·10⁴ basin states)


@pytest.mark.slow
def test_a_statistical_certificate_under_check_keeps_its_states_within_the_limits(controllers):
    # the fit treats a line's end at an input limit as open (the domain cuts the set there): the
    # set's states must still be within the limits at the start and all along their flights
    c = controllers["G2"]
    cert = tu.region_of_attraction(c.aircraft, c, method="statistical", input_policy="check", samples=20000)
    assert cert.failures == 0 and cert.samples == 8007 and cert.domain["input_limits"]
    # under check too the shift is aimed by the share outside the basin estimated on uniform
    # lines in the calibration box, and the set's domain lies within that box
    from trustuav.certify.statistical import AIM

    cal = cert.info["test"]["calibration"]
    assert 0.0 <= cal["outside_estimate"] <= cal["outside_aim"] == pytest.approx(AIM * 1e-3)
    assert np.all(np.asarray(cert.domain["box"]) <= np.asarray(cal["box"]) + 1e-12)
    from trustuav.certify.statistical import _draw_inside

    X = _draw_inside(
        cert.V_spec["exponents"],
        cert.V_spec["coefficients"],
        cert.level,
        cert.center,
        np.asarray(cert.domain["box"], float),
        300,
        np.random.default_rng(14),
        c.aircraft,
        c,
        True,
        cert.domain["slab"],
    )
    assert len(X) == 300 and cert.contains(X).all()
    u = c.control(X)
    assert np.all((u >= c.aircraft.u_lower) & (u <= c.aircraft.u_upper))
    _, within, _ = fly_states(c.aircraft, c, X, 60.0)
    assert within.mean() > 0.98  # a statistical set may hold a rare failure; ε ≤ 1e-3 says how rare
