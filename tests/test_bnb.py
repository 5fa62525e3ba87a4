"""The branch-and-bound's bookkeeping (``trustuav.certify._bnb.prove``), on bounds known exactly.

The bound program is replaced by the exact bounds of a toy problem: V = |z|² and V̇ = |z|² − ¼,
so that V̇ < 0 exactly on the open ball |z| < ½ and the largest provable level is ¼. Whatever
the budget, the level proven must not exceed it; a budget that runs out must give the level the
settled boxes reach (just below the lowest box still open), which grows with the budget.
"""

from __future__ import annotations

import numpy as np
import pytest

from trustuav.certify import _bnb

TRUE_LEVEL = 0.25


def _exact_bounds(d, zlo, zhi, *, kind="ball", exponents=()):
    zlo, zhi = np.asarray(zlo, float), np.asarray(zhi, float)
    B = zlo.shape[0]
    zc, r = 0.5 * (zlo + zhi), 0.5 * (zhi - zlo)
    v_lo = _bnb._ball_vlo(zlo, zhi)
    v_hi = np.sum(np.maximum(zlo**2, zhi**2), axis=1)
    one = np.ones(B)
    return _bnb.Bounds(
        v_lo,
        v_hi,
        v_hi,
        v_hi - TRUE_LEVEL,  # the exact sup of V̇ over the box
        np.sum(zc**2, axis=1),
        np.sum(zc**2, axis=1) - TRUE_LEVEL,
        np.sum(zc**2, axis=1),
        one,
        one,
        one,
        one,
        r,
        np.tile(2.0 * np.eye(4), (B, 1, 1)),  # V̇'s Hessian: the local bound never applies
        np.tile(2.0 * np.eye(4), (B, 1, 1)),
    )


@pytest.fixture
def exact(monkeypatch):
    monkeypatch.setattr(_bnb, "bounds_batch", _exact_bounds)


def _prove(calls):
    return _bnb.prove(None, 1.0, kind="ball", max_calls=calls, min_width=1e-3)


def test_a_budget_never_proves_more_than_the_truth_and_buys_the_settled_level(exact):
    runs = {calls: _prove(calls) for calls in (4, 8, 16, 32, 64, 128)}
    for calls, pr in runs.items():
        assert pr.budget_hit and pr.calls == calls
        assert 0.0 <= pr.level <= TRUE_LEVEL, (calls, pr.level)
        # the boxes' centres on the sphere |z| = ½ are states where V̇ = 0: counterexamples
        assert pr.counterexample_level == pytest.approx(TRUE_LEVEL)
    levels = [pr.level for pr in runs.values()]
    assert levels == sorted(levels), levels
    assert levels[-1] > 0.8 * TRUE_LEVEL, levels


def test_an_exhausted_budget_keeps_the_level_just_below_the_lowest_open_box(exact, monkeypatch):
    """Record the boxes bounded: at the budget's end the level lies just below the least V of
    the boxes the last call left open (here each box's priority is its exact least V, so the
    lowest box still open is one of them), within ``FRONTIER_MARGIN`` (the level was set 1 %
    below before 2026-12-21), and no open box holds a state of the set."""
    seen = []

    def recording(d, zlo, zhi, **kw):
        b = _exact_bounds(d, zlo, zhi, **kw)
        seen.append(b)
        return b

    monkeypatch.setattr(_bnb, "bounds_batch", recording)
    pr = _prove(32)
    assert pr.budget_hit and pr.calls == 32 and pr.counterexamples > 0
    b = seen[-1]
    c = (1.0 - 0.01) * pr.counterexample_level  # the level while the last call was bounded
    open_ = (b.vdot_hi >= 0) & (b.v_lo <= c)
    assert open_.any()
    lowest_open = float(np.min(b.v_lo[open_]))
    assert pr.level < lowest_open <= pr.level * (1.0 + 2.0 * _bnb.FRONTIER_MARGIN)


def test_the_centred_form_encloses_zdot_and_undoes_the_wrapping():
    """ż's enclosure over a box of z (``_bnb._centred``: the plain one intersected with the
    centred form) holds ż at states sampled in the box. With a map ``x = x_a + T z`` that mixes
    the states (as a shaped V's does), the plain enclosure wraps: ``f_G`` over the box's x-hull,
    mapped back by T⁻¹; the centred form is 3.5 to 25 times narrower here, per component."""
    import jax
    import jax.numpy as jnp
    import scipy.linalg

    import trustuav as tu
    from trustuav.engine._dynamics import closed_loop
    from trustuav.engine._interval import Interval, interval_eval

    ac = tu.load_aircraft()
    ctl = tu.paper_controllers(ac)["G4"]
    rng = np.random.default_rng(3)
    xa = np.asarray(ctl.x_ref, float)  # any state will do for an enclosure
    # T of the Lyapunov function of the closed loop's Jacobian there (P = T⁻ᵀT⁻¹): for G4 the
    # wrapping |T⁻¹||J||T| is about 200 times |T⁻¹JT| in norm
    A = np.asarray(jax.jacfwd(lambda x: closed_loop(ac.params, ctl.gains, x))(jnp.asarray(xa)))
    P = scipy.linalg.solve_continuous_lyapunov(A.T, -np.eye(4))
    T = np.linalg.inv(np.linalg.cholesky(P).T)
    d = _bnb.Data(ac.params, ctl.gains, xa, T, np.linalg.inv(T), np.zeros(1))

    @jax.jit
    def both(a, b):
        zd, J, _ = interval_eval(_bnb._zdot_derivs, Interval(a, b), d)
        c = _bnb._centred(zd, J, a, b, d)
        return zd.lo, zd.hi, c.lo, c.hi

    zdot = jax.jit(jax.vmap(lambda z: _bnb._zdot(z, d)))
    ratios = []
    for r in (1e-3, 1e-2, 1e-1):
        zc = rng.normal(size=4) * 0.3
        a, b = jnp.asarray(zc - r), jnp.asarray(zc + r)
        p_lo, p_hi, c_lo, c_hi = (np.asarray(v) for v in both(a, b))
        Z = zc + r * rng.uniform(-1, 1, (256, 4))
        Z[:16] = zc + r * np.sign(rng.normal(size=(16, 4)))  # corners
        F = np.asarray(zdot(jnp.asarray(Z)))
        assert np.all(F >= c_lo - 1e-9 * (1 + np.abs(F))) and np.all(F <= c_hi + 1e-9 * (1 + np.abs(F)))
        ratios.append((p_hi - p_lo) / (c_hi - c_lo))
    ratios = np.array(ratios)  # plain over centred width, per box (rows) and component
    assert ratios.min() > 3.0 and ratios.max(axis=1).min() > 8.0, np.round(ratios, 1)
