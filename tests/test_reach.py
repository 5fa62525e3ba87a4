"""Interval reachability from a measurement box (trustuav.certify.reach).

The fast tests check the arguments, the frames and the hull without flying a tube; the slow ones
compile the tube program (about a minute cold) and check the tube against scipy flights at tight
tolerance, and a certified result against the certificate."""

from __future__ import annotations

import json

import numpy as np
import pytest
from scipy.integrate import solve_ivp

import trustuav as tu
from trustuav.certify import reach
from trustuav.errors import ArgumentError

BOX = np.array([0.05, 0.002, 0.002, 0.01])


@pytest.fixture(scope="module")
def ac():
    return tu.load_aircraft()


@pytest.fixture(scope="module")
def cs(ac):
    return tu.paper_controllers(ac)


def _f(ac, c):
    """The closed loop in numpy (independent of the JAX engine's compiled programs)."""
    import jax

    from trustuav.engine._dynamics import closed_loop

    fn = jax.jit(lambda x: closed_loop(ac.params, c.gains, x))
    return lambda t, x: np.asarray(fn(x))


# --------------------------------------------------------------------------- arguments (fast)
KW = dict(t0=1.0, horizon=20.0, input_policy="check", rtol=1e-9, atol=1e-11)


@pytest.mark.parametrize(
    "x, box, kw, match",
    [
        (np.zeros(3), BOX, {}, "x"),
        (np.full(4, np.nan), BOX, {}, "x"),
        (np.ones(4), -BOX, {}, "x_box"),
        (np.ones(4), BOX[:3], {}, "x_box"),
        (np.ones(4), BOX, {"horizon": 0.0}, "horizon"),
        (np.ones(4), BOX, {"input_policy": "clip"}, "input_policy"),
        (np.ones(4), BOX, {"rtol": -1.0}, "rtol"),
        (np.ones(4), BOX, {"partitions": ()}, "partitions"),
        (np.ones(4), BOX, {"frame": "polar"}, "frame"),
        (np.ones(4), BOX, {"inclusion": "natural"}, "inclusion"),
    ],
)
def test_bad_arguments_get_clear_errors(ac, cs, x, box, kw, match):
    with pytest.raises(ArgumentError, match=match):
        reach.tube_enters(ac, cs["G2"], None, x, box, **{**KW, **kw})


def test_not_a_certificate(ac, cs):
    with pytest.raises(ArgumentError, match="certificate"):
        reach.tube_enters(ac, cs["G2"], {"level": 1.0}, np.ones(4), BOX, **KW)


def test_batched_shapes_are_checked(ac, cs):
    with pytest.raises(ArgumentError, match="X"):
        reach.tubes_enter(ac, cs["G2"], None, np.ones(4), BOX, **KW)
    with pytest.raises(ArgumentError, match="t0"):
        reach.tubes_enter(ac, cs["G2"], None, np.ones((3, 4)), BOX, **{**KW, "t0": np.ones(2)})


# --------------------------------------------------------------------------- frames and hulls (fast)
def test_rotation_is_orthogonal_and_solves_rdot_is_sr():
    om = np.array([5.4, -2.3])
    S = np.asarray(reach._skew(reach.jnp.asarray(om)))
    for t in (0.0, 0.3, 1.7):
        R = reach._rot(om, t)
        np.testing.assert_allclose(R @ R.T, np.eye(4), atol=1e-14)
        h = 1e-6
        dR = (reach._rot(om, t + h) - reach._rot(om, t - h)) / (2 * h)
        np.testing.assert_allclose(dR, S @ R, atol=1e-8)


def _metzler_eig(ac, c, fr, t):
    import jax

    jnp = reach.jnp
    R = reach._rot(np.asarray(fr.omega), t)
    S = reach._skew(jnp.asarray(fr.omega))
    g = lambda w: reach._g(  # noqa: E731
        w, ac.params, c.gains, jnp.asarray(fr.T @ R), jnp.asarray(R.T @ fr.Tinv), S, jnp.asarray(fr.xa)
    )
    J = np.asarray(jax.jacfwd(g)(jnp.zeros(4)))
    M = np.where(np.eye(4, dtype=bool), J, np.abs(J))
    return np.linalg.eigvals(M).real.max()


@pytest.mark.parametrize("name", ["G1", "G4"])
def test_rotating_frame_makes_the_linear_embedding_contract(ac, cs, name):
    """At x_a the rotating frame's Metzler matrix is stable at every time; the static frames'
    are not (the paper's loops have complex poles with |Im| > |Re|)."""
    c = cs[name]
    fr = reach.frame_for(ac, c, "rotating")
    np.testing.assert_allclose(fr.T @ fr.Tinv, np.eye(4), atol=1e-9)
    for t in (0.0, 0.13, 0.7, 2.9):
        assert _metzler_eig(ac, c, fr, t) < -0.5
    for kind in ("schur", "jordan", "x"):
        assert _metzler_eig(ac, c, reach.frame_for(ac, c, kind), 0.0) > 0.0, kind


def test_hull_is_the_parallelotopes_range():
    rng = np.random.default_rng(1)
    T = rng.normal(size=(4, 4))
    fr = reach.Frame(rng.normal(size=4), T, np.linalg.inv(T), np.array([3.0, -1.0]))
    ts = np.array([0.0, 0.4])
    lo = rng.normal(size=(1, 2, 4))
    hi = lo + rng.uniform(0.1, 1.0, size=lo.shape)
    xc, xr, Mk, _ = reach._hull(fr, ts, lo, hi)
    W = lo + (hi - lo) * rng.uniform(size=(5000, 1, 2, 4))
    X = fr.xa + np.einsum("kij,nbkj->nbki", Mk, W)
    assert np.all(X >= xc - xr - 1e-12) and np.all(X <= xc + xr + 1e-12)
    corners = np.stack(np.meshgrid(*[[0, 1]] * 4, indexing="ij"), -1).reshape(-1, 4)
    Wc = lo + (hi - lo) * corners[:, None, None, :]
    Xc = fr.xa + np.einsum("kij,nbkj->nbki", Mk, Wc)
    np.testing.assert_allclose(Xc.max(0), xc + xr, atol=1e-12)  # attained at a corner
    np.testing.assert_allclose(Xc.min(0), xc - xr, atol=1e-12)


def test_partition_tiles_the_box():
    X = np.array([[1.0, 2.0, 3.0, 4.0]])
    lo, hi = reach._partition(X, BOX, 3)
    assert lo.shape == (81, 4)
    np.testing.assert_allclose(lo.min(0), X[0] - BOX)
    np.testing.assert_allclose(hi.max(0), X[0] + BOX)
    vol = np.prod(hi - lo, axis=1).sum()
    np.testing.assert_allclose(vol, np.prod(2 * BOX), rtol=1e-12)


def test_result_is_json_safe():
    r = reach.TubeResult(False, None, "the tube was stopped", 16, 0.5)
    d = r.to_dict()
    assert json.loads(json.dumps(d)) == d and d["validated"] is False and d["boxes"] == 16


# --------------------------------------------------------------------------- tubes (slow)
@pytest.mark.slow
@pytest.mark.parametrize("name, scale, offset", [("G2", 0.001, 0.0), ("G3", 0.03, 1.0)])
def test_tube_holds_the_flights_from_the_box(ac, cs, name, scale, offset):
    """States drawn in the box (its corners among them), flown by scipy at rtol 1e-10, lie in
    the tube's hull at every saved time where the tube is finite."""
    c = cs[name]
    xa = tu.auxiliary_equilibrium(c).state
    x = xa + offset * np.array([0.1, 0.004, 0.006, 0.02])
    b = scale * BOX
    ts, lo, hi = reach.tube_hull(ac, c, x, b, horizon=4.0, rtol=1e-9, atol=1e-11)
    fin = np.all(np.isfinite(lo) & np.isfinite(hi), axis=1)
    assert fin[:5].all()  # the tube is finite for a while at least
    rng = np.random.default_rng(0)
    corners = np.stack(np.meshgrid(*[[-1, 1]] * 4, indexing="ij"), -1).reshape(-1, 4)
    starts = x + b * np.concatenate([corners, rng.uniform(-1, 1, (24, 4))])
    f = _f(ac, c)
    for x0 in starts:
        sol = solve_ivp(f, (0.0, ts[-1]), x0, t_eval=ts, rtol=1e-10, atol=1e-12, method="DOP853")
        Y = sol.y.T[fin]
        slack = 1e-9 * (1 + np.abs(Y))
        assert np.all(Y >= lo[fin] - slack) and np.all(Y <= hi[fin] + slack)
    if scale < 0.01:  # a small box: the tube is close to the linearised flow's exact image
        assert fin.all()
        exact = _linear_hull(ac, c, x, b, ts)
        assert np.all(0.5 * (hi - lo) >= exact * (1.0 - 1e-6))  # it holds the linear image
        # its size, the largest half-width in box units, against the linear image's
        ratio = (0.5 * (hi - lo) / b).max(axis=1) / (exact / b).max(axis=1)
        assert np.all(ratio[: len(ts) // 4] < 1.2) and np.all(ratio < 2.5)


def _linear_hull(ac, c, x, b, ts):
    """Half-widths of ``Φ(t) [−b, b]`` (exact image of the box under the flow linearised along
    the flight from ``x``; scipy's DOP853 on the variational equation, rtol 1e-11)."""
    import jax

    from trustuav.engine._dynamics import closed_loop

    f = jax.jit(lambda z: closed_loop(ac.params, c.gains, z))
    J = jax.jit(jax.jacfwd(lambda z: closed_loop(ac.params, c.gains, z)))

    def rhs(t, y):
        Phi = y[4:].reshape(4, 4)
        return np.concatenate([np.asarray(f(y[:4])), (np.asarray(J(y[:4])) @ Phi).ravel()])

    y0 = np.concatenate([x, np.eye(4).ravel()])
    sol = solve_ivp(rhs, (0.0, ts[-1]), y0, t_eval=ts, rtol=1e-11, atol=1e-13, method="DOP853")
    return np.einsum("ijk,k->ij", np.abs(sol.y.T[:, 4:].reshape(-1, 4, 4)), b)


@pytest.mark.slow
def test_variational_tube_is_tighter_than_the_rotating_one(ac, cs):
    """From the same small box about a transient state the variational tube's hull stays finite
    and is narrower than the rotating frame's wherever that one is finite."""
    c = cs["G2"]
    x = tu.auxiliary_equilibrium(c).state + np.array([0.1, 0.004, 0.006, 0.02])
    b = 0.001 * BOX
    _, lo_v, hi_v = reach.tube_hull(ac, c, x, b, horizon=4.0, rtol=1e-9, atol=1e-11, frame="variational")
    _, lo_r, hi_r = reach.tube_hull(ac, c, x, b, horizon=4.0, rtol=1e-9, atol=1e-11, frame="rotating")
    w_v, w_r = (hi_v - lo_v).max(axis=1), (hi_r - lo_r).max(axis=1)
    assert np.isfinite(w_v).all()  # measured: the rotating tube is lost after about 1.3 s here
    fin = np.isfinite(w_r)
    assert fin.sum() > 10 and np.all(w_v[fin] < w_r[fin])


@pytest.fixture(scope="module")
def cert_g2(ac, cs):
    got = tu.proof_certificates(ac, {"G2": cs["G2"]}, budget=30, samples=2000)["G2"]
    if isinstance(got, str):
        pytest.skip(f"no proof certificate for G2: {got}")
    return got


@pytest.mark.slow
def test_certified_box_flies_into_the_certificate(ac, cs, cert_g2):
    c = cs["G2"]
    xa = tu.auxiliary_equilibrium(c).state
    ext = np.sqrt(cert_g2.level * np.diag(np.linalg.inv(np.asarray(cert_g2.V_spec["P"]))))
    x = xa + 1.5 * ext * np.array([1.0, 0.0, 0.0, 0.0])  # outside the set, close to it
    assert not cert_g2.contains(x)
    b = 0.001 * BOX
    r = reach.tube_enters(ac, c, cert_g2, x, b, **KW)
    assert r.certified, r.reason
    assert r.t_enter > KW["t0"] and "not validated" in r.reason and r.boxes >= 1
    rng = np.random.default_rng(2)
    f = _f(ac, c)
    for x0 in x + b * rng.uniform(-1, 1, (16, 4)):
        sol = solve_ivp(f, (0.0, r.t_enter - KW["t0"]), x0, rtol=1e-10, atol=1e-12, method="DOP853")
        assert cert_g2.contains(sol.y[:, -1])
    ok, t_enter = reach.tubes_enter(ac, c, cert_g2, np.stack([x, x]), b, **{**KW, "t0": np.array([1.0, 3.0])})
    assert ok.all()
    np.testing.assert_allclose(t_enter - [1.0, 3.0], r.t_enter - 1.0)


@pytest.mark.slow
def test_box_leaving_the_envelope_is_not_certified(ac, cs, cert_g2):
    c = cs["G2"]
    x = tu.auxiliary_equilibrium(c).state.copy()
    x[1] = ac.params.alpha_range[1] - 0.001  # alpha 1 mrad inside the envelope's edge
    r = reach.tube_enters(ac, c, cert_g2, x, 0.001 * BOX + np.array([0, 0.002, 0, 0]), **KW)
    assert not r.certified and r.t_enter is None
    assert "envelope" in r.reason or "limits" in r.reason or "stopped" in r.reason


# --------------------------------------------------------------------------- refutation
@pytest.mark.slow
def test_box_whose_corner_commands_leave_the_limits_is_refuted(ac, cs):
    """G4 at its own x_a with the sweep's box: a corner's commands are past the limits at once
    (the command is affine in the state: checked here by hand), so under ``check`` the box is
    refuted by a flight; under ``ignore`` every corner converges; ``saturate`` flies nothing."""
    c = cs["G4"]
    xa = tu.auxiliary_equilibrium(c).state
    corners = xa + BOX * np.stack(np.meshgrid(*[[-1, 1]] * 4, indexing="ij"), -1).reshape(-1, 4)
    U = c._control(corners).reshape(16, -1)
    past = (U < np.asarray(ac.u_lower)) | (U > np.asarray(ac.u_upper))
    assert past.any()
    ref, why = reach.box_counterexamples(ac, c, np.stack([xa, xa]), BOX, input_policy="check")
    assert ref.all() and "input limits" in why[0] and "16 corners" in why[0]
    ref, why = reach.box_counterexamples(ac, c, xa, BOX, input_policy="ignore")
    assert not ref.any() and why == [""]
    ref, _ = reach.box_counterexamples(ac, c, xa, BOX, input_policy="saturate")
    assert not ref.any()
    ref, _ = reach.box_counterexamples(ac, c, xa, 0.0 * BOX, input_policy="check")
    assert not ref.any()  # a point: nothing to refute beyond the switch's own flight
