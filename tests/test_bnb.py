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
