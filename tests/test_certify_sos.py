"""The ``sos`` certificate: a quartic V by SOS programming on a Taylor model, its level re-proved
on the full model by interval branch-and-bound.

Checked against independent computations: the polynomial written in the certificate (in
``e = x − x_a``, evaluated by numpy) is positive at sampled states and decreases along the
engine's closed loop at states sampled inside the set; states drawn uniformly inside the set and
flown 60 s converge to x_a; the Taylor model matches the closed loop near x_a to third order; the
branch-and-bound's bounds of a quartic V (V̇ = ∇V·ż and its Hessian by the product rule from
enclosures of V's and ż's derivatives) hold the point values ``jax.grad`` and ``jax.hessian`` give
at states sampled in each box.
"""

from __future__ import annotations

import numpy as np
import pytest

import trustuav as tu
from trustuav.analysis.equilibria import auxiliary_equilibrium
from trustuav.certify import _poly
from trustuav.certify._bnb import _V, Data, _Vdot, bounds_batch
from trustuav.certify.basin import fly_states
from trustuav.certify.sos import V_EXPONENTS
from trustuav.engine._config import jax_module

jax = jax_module()
import jax.numpy as jnp  # noqa: E402

# a proof by branch and bound of up to four minutes, its program compiled (minutes, cold)
pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def sos_cert(controllers):
    # a generous budget: the proof is time-budgeted and the test machine is shared
    c = controllers["G1"]
    cert = tu.region_of_attraction(
        c.aircraft, c, method="sos", input_policy="ignore", samples=3000, budget=240.0, cache=False
    )
    return c, cert


def _inside_states(cert, n, rng):
    """States uniform inside the set, by rejection from a box in the coordinates z = Lᵀe of the
    quadratic start (where the set is of order 1)."""
    P = np.asarray(cert.info["proof"]["quadratic_start"]["P"], float)
    L = np.linalg.cholesky(P)
    R = np.sqrt(cert.level / cert.info["proof"]["v_lower_bound"])
    out = []
    for _ in range(40):
        Z = (2.0 * rng.random((200_000, 4)) - 1.0) * R
        X = cert.center + np.linalg.solve(L.T, Z.T).T
        out.append(X[cert.contains(X)])
        if sum(len(o) for o in out) >= n:
            break
    X = np.concatenate(out)
    return X[:n]


def test_the_sos_certificate_is_a_proof_in_the_contract(sos_cert):
    _, cert = sos_cert
    d = cert.to_dict()
    assert d["method"] == "sos" and d["guarantee"] == "proof" and d["V"]["kind"] == "polynomial"
    assert all(len(e) == 4 and 2 <= sum(e) <= 4 for e in d["V"]["exponents"])
    assert cert.level > 0 and cert.failures == 0
    proof = d["proof"]
    # the level re-proved on the true model is at most the Taylor model's
    assert 0 < proof["level"] <= proof["taylor_level"]
    assert proof["over_claim"] >= 1.0
    # the cut passes ran (20 calls each at most) and each met its counterexamples, if any, inside
    # the Taylor-model set {V ≤ 1}
    levels = proof["cut_counterexample_levels"]
    assert levels and 0 < proof["cut_calls"] <= 20 * len(levels)
    assert all(v is None or 0 < v <= 1.0 for v in levels)


def test_the_polynomial_is_positive_definite_at_sampled_states(sos_cert):
    _, cert = sos_cert
    rng = np.random.default_rng(3)
    box = np.array([5.0, 0.25, 0.5, 2.0])
    E = np.concatenate([(2 * rng.random((20000, 4)) - 1) * box * s for s in (1e-3, 1e-2, 0.1, 1.0)])
    v = _poly.evaluate(cert.V_spec["exponents"], cert.V_spec["coefficients"], E)
    assert np.all(v > 0)
    assert cert.V(cert.center) == pytest.approx(0.0, abs=1e-15)


def test_v_decreases_and_states_inside_converge_when_flown(sos_cert):
    from trustuav.engine._dynamics import closed_loop

    c, cert = sos_cert
    X = _inside_states(cert, 2000, np.random.default_rng(5))
    assert len(X) >= 200
    exps = np.asarray(cert.V_spec["exponents"])
    coefs = jnp.asarray(cert.V_spec["coefficients"])

    def V(e):
        return coefs @ jnp.prod(e[None, :] ** exps, axis=1)

    vdot = jax.jit(
        jax.vmap(lambda x: jax.grad(V)(x - cert.center) @ closed_loop(c.aircraft.params, c.gains, x))
    )
    assert np.all(np.asarray(vdot(jnp.asarray(X))) < 0)
    converged, _, x_end = fly_states(c.aircraft, c, X[:200], 60.0)
    assert converged.all()
    assert np.abs(x_end - cert.center).max() < 1e-3


def test_the_taylor_model_matches_the_closed_loop_to_third_order(controllers):
    from trustuav.certify.sos import taylor_model
    from trustuav.engine._dynamics import closed_loop

    c = controllers["G2"]
    xa = tu.auxiliary_equilibrium(c).state
    T = np.diag([1.0, 0.05, 0.1, 0.4])
    f = taylor_model(c.aircraft, c, xa, T, np.linalg.inv(T))
    rng = np.random.default_rng(1)
    errs = []
    for h in (1e-1, 5e-2):
        Z = rng.normal(size=(50, 4)) * h
        true = np.asarray(
            jax.vmap(lambda z: jnp.linalg.inv(T) @ closed_loop(c.aircraft.params, c.gains, xa + T @ z))(Z)
        )
        model = np.stack([_poly.evaluate(*_poly.to_arrays(f[i]), Z) for i in range(4)], axis=1)
        errs.append(np.abs(true - model).max())
    # the remainder is of fourth order: halving the step divides it by about 16
    assert errs[1] < errs[0] / 8


def test_polynomial_bounds_enclose_vdot_its_hessian_and_v_at_sampled_states(controllers):
    c = controllers["G3"]
    xa = np.asarray(auxiliary_equilibrium(c).state, float)
    rng = np.random.default_rng(3)
    T = np.diag([1.0, 0.02, 0.05, 0.1])
    coef = np.array(
        [
            1.0 if sum(e) == 2 and max(e) == 2 else (0.05 * rng.normal() if sum(e) > 2 else 0.0)
            for e in V_EXPONENTS
        ]
    )
    d = Data(c.aircraft.params, c.gains, xa, T, np.linalg.inv(T), coef)
    B = 64
    lo = rng.uniform(-1.0, 0.8, (B, 4))
    hi = lo + rng.uniform(0.01, 0.2, (B, 4))
    b = bounds_batch(d, lo, hi, kind="poly", exponents=V_EXPONENTS)
    Vd = lambda z: _Vdot(z, d, "poly", V_EXPONENTS)  # noqa: E731
    V = lambda z: _V(z, d, "poly", V_EXPONENTS)  # noqa: E731
    pts = lo[:, None] + (hi - lo)[:, None] * rng.random((B, 20, 4))
    flat = pts.reshape(-1, 4)
    vd = np.asarray(jax.vmap(Vd)(flat)).reshape(B, 20)
    hv = np.asarray(jax.vmap(jax.hessian(Vd))(flat)).reshape(B, 20, 4, 4)
    v = np.asarray(jax.vmap(V)(flat)).reshape(B, 20)
    tol = 1e-9
    assert np.all(vd <= np.asarray(b.vdot_hi)[:, None] + tol)
    assert np.all(hv >= np.asarray(b.h_lo)[:, None] - tol) and np.all(hv <= np.asarray(b.h_hi)[:, None] + tol)
    assert np.all(v >= np.asarray(b.v_lo)[:, None] - tol) and np.all(v <= np.asarray(b.v_hi)[:, None] + tol)
    # and they are not vacuous: V̇'s bound within a box's spread of the values sampled in it
    spread = vd.max(axis=1) - vd.min(axis=1)
    assert np.all(np.isfinite(np.asarray(b.vdot_hi)))
    assert np.median((np.asarray(b.vdot_hi) - vd.max(axis=1)) / np.maximum(spread, 1e-12)) < 10.0
