"""The statistical certificate's pieces that need no flight: the test's sampler (uniform in the
set and its domain, against plain rejection from the box), the shift's search and how a failed
test leaves its draws out. Fast: the
certificate itself, which flies the basin and the test, is in ``test_certify.py`` (slow)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from trustuav.certify import _poly


@pytest.mark.parametrize("check_inputs", [False, True])
def test_the_sampler_draws_uniformly_in_the_set_and_its_domain(controllers, check_inputs):
    # the statistical test's draws come from a parallelepiped of the domain's slabs (the box's,
    # the thin slab's, the commands' limits): conditioned on the set, uniform in it. Against a
    # plain rejection from the box, filtered by the same domain, on an ellipsoid cut by them
    from scipy.stats import ks_2samp

    from trustuav.certify.statistical import _domain_slabs, _draw_inside, _proposal

    c = controllers["G3"]
    xa = np.asarray(c.x_ref, float)
    box = np.array([5.0, 0.25, 0.5, 2.0])
    exps = [[2 * int(i == j) for i in range(4)] for j in range(4)]
    coefs = (1.0 / box**2).tolist()
    slab = {"normal": (np.array([0.3, -1.0, 0.2, 0.05]) / box).tolist(), "range": [-0.3, 0.2]}
    A, lo, hi = _domain_slabs(xa, box, c.aircraft, c, check_inputs, slab)
    assert A.shape[0] == (7 if check_inputs else 5)  # the box's 4, the slab, each command's limits
    sel = _proposal(A, lo, hi)
    if check_inputs:  # the commands' limits are thinner than the box: the proposal uses one
        assert max(sel) >= 5
    rng = np.random.default_rng(1)
    X = _draw_inside(exps, coefs, 0.5, xa, box, 2000, rng, c.aircraft, c, check_inputs, slab)
    assert X.shape == (2000, 4)
    E = X - xa
    rng = np.random.default_rng(2)
    Y = (2.0 * rng.random((1_000_000, 4)) - 1.0) * box
    W = Y @ A.T
    Y = Y[np.all((W >= lo) & (W <= hi), axis=1) & (_poly.evaluate(exps, coefs, Y) <= 0.5)]
    assert Y.shape[0] > 2000, Y.shape
    for E_, tag in ((E, "sampler"), (Y, "plain")):
        W_ = E_ @ A.T
        assert np.all((W_ >= lo - 1e-12) & (W_ <= hi + 1e-12)), tag
    if check_inputs:
        u = c.control(X)
        assert np.all((u >= c.aircraft.u_lower) & (u <= c.aircraft.u_upper))
    for j in range(4):
        assert ks_2samp(E[:, j], Y[:, j]).pvalue > 1e-4, j


def test_the_smallest_shift_is_found_between_the_needs():
    from trustuav.certify.statistical import _smallest_shift

    need = np.array([-1.0, 0.2, 0.5, 0.9])
    assert _smallest_shift(lambda lam: lam >= 0.0, need, 0.9) == 0.0
    assert _smallest_shift(lambda lam: lam >= 0.5, need, 0.9) == pytest.approx(0.5)
    assert _smallest_shift(lambda lam: lam >= 0.37, need, 0.9) == pytest.approx(0.37, abs=1e-9)
    assert _smallest_shift(lambda lam: lam >= 0.37, need, 0.9) >= 0.37  # always on the passing side
    assert _smallest_shift(lambda lam: False, need, 0.9) == 0.9


def test_a_failed_test_leaves_its_draws_out_and_keeps_most_of_the_basin():
    # V = |e|², a ball of level 1 in a box of half-width 0.9: a failing draw near a face is left out
    # by a half-space just short of it (the level would drop below 0.9²), which keeps at least as
    # much of the basin as the axis' cut; where the level costs no basin state it is kept
    from trustuav.certify.certificate import in_slabs
    from trustuav.certify.statistical import LEAVE_CUT, LEAVE_LEVEL, _leave_out

    exps, coefs = [(2, 0, 0, 0), (0, 2, 0, 0), (0, 0, 2, 0), (0, 0, 0, 2)], [1.0] * 4
    rng = np.random.default_rng(3)
    E = rng.uniform(-1.0, 1.0, size=(20_000, 4))
    box = np.full(4, 0.9)
    domain = (np.eye(4), -box, box)

    def kept(level, cuts, X):
        A = np.concatenate([domain[0]] + [np.reshape(c["normal"], (1, 4)) for c in cuts])
        lo = np.concatenate([domain[1]] + [[c["range"][0]] for c in cuts])
        hi = np.concatenate([domain[2]] + [[c["range"][1]] for c in cuts])
        return (_poly.evaluate(exps, coefs, X) <= level) & in_slabs(X, A, lo, hi)

    bad = np.array([[0.1, -0.89, 0.2, 0.0]])
    level, cuts = _leave_out(exps, coefs, 1.0, box, bad, E, domain)
    assert level == 1.0 and len(cuts) == 1 and not kept(level, cuts, bad).any()
    axis = (E[:, 1] >= -(1 - LEAVE_CUT) * 0.89) & kept(1.0, [], E)  # the face's own cut, one side
    assert kept(level, cuts, E).sum() >= axis.sum() > kept(0.95 * 0.8421, [], E).sum()
    # the cut lies in the box-normalised directions' plane through x_a's side of the draw
    a = np.asarray(cuts[0]["normal"])
    assert a @ bad[0] > cuts[0]["range"][1] >= (1 - LEAVE_CUT) * (a @ bad[0]) - 1e-9
    # the last test's set: by the level only, though a cut would keep more
    level, cuts = _leave_out(exps, coefs, 1.0, box, bad, E, domain, cut=False)
    assert cuts == [] and level == pytest.approx((1 - LEAVE_LEVEL) * 0.8421, rel=1e-9)
    # two draws on opposite sides: two cuts, each just short of its draw
    bad = np.array([[0.85, 0.3, 0.0, 0.1], [-0.3, 0.0, -0.86, 0.2]])
    level, cuts = _leave_out(exps, coefs, 1.0, box, bad, E, domain)
    assert level == 1.0 and len(cuts) == 2 and not kept(level, cuts, bad).any()
    assert kept(level, cuts, E).sum() > 0.9 * kept(1.0, [], E).sum()
    # a basin inside radius 0.5 and a draw at 0.6: the lower level costs no basin state (nor does
    # the cut): the level is kept, the domain unchanged
    E_in = E[np.linalg.norm(E, axis=1) < 0.5]
    bad = np.array([[0.6, 0.0, 0.0, 0.0]])
    level, cuts = _leave_out(exps, coefs, 1.0, box, bad, E_in, domain)
    assert cuts == [] and level == pytest.approx((1 - LEAVE_LEVEL) * 0.36, rel=1e-9)
    assert kept(level, cuts, E_in).all() and not kept(level, cuts, bad).any()


@pytest.mark.parametrize("name", ["G1", "G3"])
def test_the_command_slabs_say_what_the_commands_say(controllers, name):
    # the one statement of "the commands are affine in the state" (the domains, the fit, the
    # sampler and the SOS margins use it): against the controller's own commands
    from trustuav.analysis.equilibria import auxiliary_equilibrium
    from trustuav.certify.certificate import command_slabs

    c = controllers[name]
    xa = np.asarray(auxiliary_equilibrium(c).state, float)
    box = np.array([5.0, 0.25, 0.5, 2.0])
    X = xa + (2.0 * np.random.default_rng(4).random((20_000, 4)) - 1.0) * box
    u = c.control(X)
    within = np.all((u >= c.aircraft.u_lower) & (u <= c.aircraft.u_upper), axis=1)
    assert 0 < within.sum() < len(X)  # both sides met
    for about in (None, xa):
        A, lo, hi = command_slabs(c.aircraft, c, about)
        s = (X - (c.x_ref if about is None else about)) @ A.T
        np.testing.assert_allclose(s, u - c.control(c.x_ref if about is None else about), atol=1e-12)
        assert np.array_equal(np.all((s >= lo) & (s <= hi), axis=1), within)


@pytest.mark.parametrize("name", ["G1", "G3"])
def test_the_command_range_over_a_parallelotope_is_exact(controllers, name):
    # the branch-and-bound's and the reachable tubes' input-limit tests take the commands' range
    # over ``xc + M s, |s| ≤ r`` as control_law(xc) ± |G M| r: every vertex lies within it, and
    # each bound is met by one vertex (the commands are affine), numpy and jax alike
    import itertools

    import jax.numpy as jnp

    from trustuav.engine._dynamics import command_range

    c = controllers[name]
    rng = np.random.default_rng(7)
    xc = np.asarray(c.x_ref, float) + rng.normal(size=4) * [1.0, 0.05, 0.1, 0.3]
    M, r = rng.normal(size=(4, 4)) * [1.0, 0.05, 0.1, 0.3], rng.random(4) * 0.5
    S = np.array(list(itertools.product([-1.0, 1.0], repeat=4))) * r
    U = c.control(xc + S @ M.T)  # the 16 vertices' commands
    uc, ur = command_range(c.gains, xc, M, r)
    np.testing.assert_allclose(uc - ur, U.min(axis=0), rtol=0, atol=1e-12)
    np.testing.assert_allclose(uc + ur, U.max(axis=0), rtol=0, atol=1e-12)
    jg = type(c.gains)(*map(jnp.asarray, c.gains))
    jc, jr = command_range(jg, jnp.asarray(xc), jnp.asarray(M), jnp.asarray(r))
    np.testing.assert_allclose(np.asarray(jc), uc, atol=1e-12)
    np.testing.assert_allclose(np.asarray(jr), ur, atol=1e-12)
    # batched as reach's judge calls it: centres (B, K, 4), generators (B, K, 4, k), r = 1
    Xc, Ms = xc + rng.normal(size=(3, 2, 4)), rng.normal(size=(3, 2, 4, 4))
    bc, br = command_range(c.gains, Xc, Ms, np.ones(4))
    np.testing.assert_allclose(br[1, 0], np.abs(c.gain @ Ms[1, 0]).sum(axis=1), atol=1e-12)
    np.testing.assert_allclose(bc[2, 1], c.control(Xc[2, 1]), atol=1e-12)


def test_a_domain_s_slab_and_cuts_restrict_a_statistical_set_and_its_boxes(controllers):
    # the thin slab and the half-spaces a failed test cut (domain_slabs: the one statement of a
    # domain) restrict contains, and inside_box takes a box's half-widths across each of them
    import json

    import trustuav as tu
    from trustuav.certify.certificate import inside_box

    c = controllers["G3"]
    box = np.array([5.0, 0.25, 0.5, 2.0])
    n, a = np.array([0.2, -2.0, 0.5, 0.1]), np.array([1.0, 0.0, 4.0, 0.0])
    dom = {
        "box": box.tolist(),
        "slab": {"normal": n.tolist(), "range": [-0.1, 0.08]},
        "cuts": [{"normal": a.tolist(), "range": [-10.0, 0.3]}],
        "input_limits": False,
    }

    def cert(domain):
        spec = {"kind": "polynomial", "exponents": [[2 * int(i == j) for i in range(4)] for j in range(4)]}
        spec["coefficients"] = (1.0 / box**2).tolist()
        return tu.Certificate(
            fcm="G3", center=np.asarray(c.x_ref, float), method="statistical", guarantee="statistical",
            input_policy="ignore", V_spec=spec, level=0.09, box=box, epsilon=1e-3, delta=1e-3, domain=domain,
        )  # fmt: skip

    free, cut = cert(None), cert(dom)
    X = cut.center + (2 * np.random.default_rng(9).random((4000, 4)) - 1) * box * 0.3
    E = X - cut.center
    by_hand = free.contains(X) & (E @ n >= -0.1) & (E @ n <= 0.08) & (E @ a <= 0.3)
    assert np.array_equal(cut.contains(X), by_hand) and 0 < by_hand.sum() < free.contains(X).sum()
    # a box is inside only if its farthest point along each normal is: ±D·|a| about the centre
    D = np.full((4000, 4), 1e-3) * box
    ok = inside_box(cut, X, D)
    assert not np.any(ok & ~by_hand)  # never a box about a state outside
    near = by_hand & (E @ a > 0.3 - D @ np.abs(a))
    assert near.any() and not ok[near].any()
    deep = by_hand & (E @ a < 0.2) & (np.abs(E @ n) < 0.05) & (free.V(X) < 0.05)
    assert deep.sum() > 10 and ok[deep].all()  # and boxes well inside are
    back = tu.Certificate.from_dict(json.loads(json.dumps(cut.to_dict())))
    assert np.array_equal(back.contains(X), by_hand)


def test_the_scenario_count_follows_the_tests_allowed(monkeypatch):
    # N = ⌈ln(A/δ)/ε⌉ with A the module's ATTEMPTS read at the call (the certificate's ε is
    # computed with the same A), or the one given
    from trustuav.certify import statistical

    assert statistical.scenario_samples(1e-3, 1e-3) == 8007
    monkeypatch.setattr(statistical, "ATTEMPTS", 5)
    assert statistical.scenario_samples(1e-3, 1e-3) == math.ceil(math.log(5 / 1e-3) / 1e-3) == 8518
    assert statistical.scenario_samples(1e-3, 1e-3, attempts=1) == 6908


def test_the_lines_follow_the_module_constant(monkeypatch):
    # The lines first scanned are ``LINES``, read at the call (as ATTEMPTS is), or the count
    # given: the first batch of flights is lines × SCAN points (fewer where a point leaves the
    # box); the fit is stopped there.
    from trustuav.certify import statistical
    from trustuav.certify.basin import Basin

    rng = np.random.default_rng(0)
    xa, box = np.zeros(4), np.ones(4)
    Y = rng.uniform(-1, 1, (400, 4))
    inside = np.abs(Y @ np.array([1.0, 0.2, 0.1, 0.05])) < 0.1  # a thin slab
    basin = Basin("toy", xa, box, "ignore", Y, inside, 1.0, 60.0, 1e-6, 0)
    batches = []

    class Stop(Exception):
        pass

    def first_batch(aircraft, controller, X, check_inputs):
        batches.append(len(X))
        raise Stop

    monkeypatch.setattr(statistical, "_in_basin", first_batch)
    for lines, expect in ((None, statistical.LINES), (120, 120)):
        with pytest.raises(Stop):
            statistical.statistical_certificate(None, None, basin, lines=lines)
        assert 0.5 * expect * statistical.SCAN < batches[-1] <= expect * statistical.SCAN
    monkeypatch.setattr(statistical, "LINES", 50)
    with pytest.raises(Stop):
        statistical.statistical_certificate(None, None, basin)
    assert 0.5 * 50 * statistical.SCAN < batches[-1] <= 50 * statistical.SCAN
