"""The Jacobian test and the input limits decided between the monitoring samples, not only at
them (engine/_kernel._checked_flight; the supervisor's flights stop there): a verdict does not
depend on how many samples a flight keeps."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from test_monitor import _A_G
from test_trust import _flight

# A sweep cell of sweeps/paper.toml where the child's Jacobian loses Hurwitz for a moment,
# between the sweep's samples: parent G4, child G1, t_d = 1 s, 20 s horizon.
X0 = [20.721, -0.0098, 0.0201, -0.1999]
T_D, HORIZON = 1.0, 20.0


@pytest.fixture(scope="module")
def unstable_interval(aircraft, controllers):
    """Where max Re λ(A_G(x)) > 0 along the child's flight, by an independent computation:
    scipy (DOP853, rtol 1e-10) for the flights, central differences of the numpy model and
    numpy's eig for the Jacobian, every millisecond over the first 2 s after the switch."""
    parent, child = controllers["G4"], controllers["G1"]
    x_dp = _flight(aircraft, parent, np.r_[X0, 0.0, 0.0], 0.0, T_D).y[:, -1]
    ts = np.arange(T_D, T_D + 2.0, 1e-3)
    sol = _flight(aircraft, child, x_dp, T_D, ts[-1], t_eval=ts)
    re = np.array([np.linalg.eigvals(_A_G(child, x)).real.max() for x in sol.y[:4].T])
    bad = ts[re > 0]
    return x_dp, bad, float(re.max())


def test_the_case_is_unstable_only_between_coarse_samples(unstable_interval):
    _, bad, worst = unstable_interval
    assert bad.size and bad.max() - bad.min() < 0.2  # a short excursion
    assert 0 < worst < 0.01
    # the sweep's 51 samples over 20 s, at its quadratic spacing (sweep/config.py) or even, miss it
    s = np.linspace(0.0, 1.0, 51)
    for spacing in (s**2, s):
        t = T_D + HORIZON * spacing
        assert not np.any((t >= bad.min()) & (t <= bad.max()))


@pytest.mark.parametrize("dt", [0.4, 0.01])
def test_verify_switch_finds_it_at_any_sample_spacing(controllers, unstable_interval, dt):
    import trustuav as tu

    _, bad, _ = unstable_interval
    v = tu.verify_switch(
        controllers["G4"], controllers["G1"], X0, T_D, horizon=HORIZON, input_policy="check", dt=dt
    )
    assert not v.verified and not v.hurwitz
    assert v.to_dict()["t_not_hurwitz"] == v.t_not_hurwitz
    # located where the independent computation first sees a positive real part (to its 1 ms grid)
    assert abs(v.t_not_hurwitz - bad.min()) < 2e-3
    assert "not Hurwitz" in v.reason and f"{v.t_not_hurwitz:.4g}" in v.reason
    if dt == 0.4:
        assert v.max_real_eig < 0 and "between the monitoring samples" in v.reason


def test_the_engine_kernels_find_it_with_few_samples(aircraft, controllers, unstable_interval):
    """The library's and the sweep's kernel (child_batch, via switch_metrics) at 11 samples."""
    import trustuav as tu
    from trustuav.engine import Verdict
    from trustuav.engine._api import stack
    from trustuav.engine._verify import child_batch

    x_dp, bad, _ = unstable_interval
    child = controllers["G1"]
    x_a = tu.auxiliary_equilibrium(child).state
    one = lambda v: np.asarray(v, float)[None]  # noqa: E731
    inf = np.full((1, 4), np.inf)
    m = child_batch(
        stack([aircraft.params]), stack([child.gains]), x_dp[None], one(T_D), one(HORIZON), one(x_a),
        one(1e-4), one(1e-9), one(1e-11), -inf, inf, one(0.0), np.array([True]), np.array([True]),
        n_samples=11,
    )  # fmt: skip
    assert int(m.verdict[0]) == Verdict.NOT_HURWITZ
    assert not bool(m.hurwitz[0]) and float(m.max_real_eig[0]) < 0  # the samples alone say Hurwitz
    assert abs(float(m.t_not_hurwitz[0]) - bad.min()) < 2e-3


def test_the_supervisor_stops_its_flight_there(controllers, unstable_interval):
    """The supervisor's verification kernel stops at the solver step that crosses (no root
    finder): the time is at or just after the crossing, and the verdict is NOT_HURWITZ."""
    from trustuav.engine import Verdict
    from trustuav.supervisor import Supervisor, fcm_set
    from trustuav.supervisor._kernel import verify_batch

    x_dp, bad, _ = unstable_interval
    sup = Supervisor(fcm_set(controllers), "G4")
    p, g, rest = sup._verifier.members(("G1",), False)
    # the inputs neither clipped nor checked (under 'check' G1's thrust command crosses its limit
    # first, and the first failure ends a supervisor's flight): the flight scipy flew
    rest = (*rest[:7], np.zeros(1), np.zeros(1), *rest[9:])
    out = verify_batch(p, g, x_dp[None], np.array([T_D]), *rest, n_samples=sup.settings.samples)
    assert int(out.verdict[0]) == Verdict.NOT_HURWITZ
    t = float(out.t_not_hurwitz[0])
    assert bad.min() - 1e-3 <= t < bad.min() + 0.05


def test_a_batched_flight_equals_the_flight_alone(aircraft, controllers):
    """Members of one batch end after different numbers of solves (one fails a check and flies
    on, its neighbour leaves the envelope in its first solve): each member's samples are those
    of its flight alone."""
    import jax
    import jax.numpy as jnp

    import trustuav as tu
    from trustuav.engine._api import stack
    from trustuav.engine._kernel import _flight as engine_flight

    x0 = [21.021, -0.02, 0.0001, -0.1]
    starts = [
        tu.verify_switch(controllers[p], controllers[c], x0, 1.0, horizon=10.0).x_dp
        for p, c in (("G3", "G1"), ("G4", "G2"))
    ]
    ts = jnp.asarray(1.0 + 10.0 * np.linspace(0.0, 1.0, 21) ** 2)
    inf = jnp.full(4, jnp.inf)

    def fly(g, x):
        return engine_flight(
            aircraft.params, g, jnp.r_[x, 0.0, 0.0], 1.0, 11.0, ts, 1e-9, 1e-11, -inf, inf, 0.0, jnp.ones(5),
            solver="tsit5", max_steps=20_000,
        )  # fmt: skip

    gains = [controllers["G1"].gains, controllers["G2"].gains]
    both = jax.vmap(fly)(stack(gains), jnp.asarray(np.stack(starts)))
    for i, (g, x) in enumerate(zip(gains, starts)):
        alone = fly(g, jnp.asarray(x))
        assert int(both.status[i]) == int(alone.status)
        np.testing.assert_allclose(np.asarray(both.t_first[i]), np.asarray(alone.t_first), rtol=1e-12)
        fin = np.isfinite(np.asarray(alone.ts))
        np.testing.assert_allclose(
            np.asarray(both.ys[i])[fin], np.asarray(alone.ys)[fin], rtol=1e-7, atol=1e-9
        )
    # the first fails its C_T limit at once and flies on to the end; the second leaves
    assert np.isfinite(float(both.t_first[0, 1])) and int(both.status[0]) == 0
    assert np.all(np.isfinite(np.asarray(both.ys[0])))
    assert int(both.status[1]) != 0


def test_a_command_that_grazes_its_limit_is_located_and_the_flight_goes_on(aircraft, controllers):
    """A sweep cell of benchmarks/sweep-1e5.toml (G4 → G3 at t_d = 3 s) where C_T dips just
    below 0 and turns back: the crossing is located (a root finder that needs a smooth margin
    fails there, and its failure read as a diverged flight) and the flight reaches its end."""
    import jax.numpy as jnp

    from trustuav.engine._kernel import _flight as engine_flight

    x0 = np.array([21.0738027, -0.00813563608, 0.00522439259, -0.137088011])
    parent, child = controllers["G4"], controllers["G3"]
    y_dp = _flight(aircraft, parent, np.r_[x0, 0.0, 0.0], 0.0, 3.0).y[:, -1]
    ts = jnp.asarray(3.0 + 10.0 * np.linspace(0.0, 1.0, 51) ** 2)
    inf = jnp.full(4, jnp.inf)
    fl = engine_flight(
        aircraft.params, child.gains, jnp.asarray(y_dp), 3.0, 13.0, ts, 1e-8, 1e-10, -inf, inf, 0.0,
        jnp.ones(5), solver="tsit5", max_steps=20_000,
    )  # fmt: skip
    assert int(fl.status) == 0 and float(fl.t_stop) == 13.0
    # scipy's flight: where C_T first goes below its lower limit
    t = np.arange(3.0, 3.3, 1e-5)
    sol = _flight(aircraft, child, y_dp, 3.0, t[-1], t_eval=t)
    ct = np.array([child.control(x)[0] for x in sol.y[:4].T])
    below = t[ct < aircraft.u_lower[0]]
    assert below.size and below.max() - below.min() < 0.1  # a brief dip
    assert abs(float(fl.t_first[1]) - below.min()) < 2e-5
    assert np.isinf(float(fl.t_first[0]))  # A_G(x) stays Hurwitz


def test_a_check_failing_at_the_start_is_recorded_there(aircraft, controllers, unstable_interval):
    """A_G(x) not Hurwitz at the flight's first state (no crossing for an event to see): the
    state in the middle of the unstable interval, by scipy."""
    import jax.numpy as jnp

    from trustuav.engine._kernel import _flight as engine_flight
    from trustuav.engine._kernel import check_margins

    x_dp, bad, _ = unstable_interval
    c = controllers["G1"]
    t_mid = 0.5 * (bad.min() + bad.max())
    y = _flight(aircraft, c, x_dp, T_D, t_mid).y[:, -1]
    assert np.linalg.eigvals(_A_G(c, y[:4])).real.max() > 0
    assert float(check_margins(aircraft.params, c.gains, jnp.asarray(y[:4]))[0]) < 0
    ts = jnp.linspace(t_mid, t_mid + 0.5, 6)
    fl = engine_flight(
        aircraft.params, c.gains, jnp.asarray(y), t_mid, t_mid + 0.5, ts, 1e-8, 1e-10, jnp.full(4, -jnp.inf),
        jnp.full(4, jnp.inf), 0.0, jnp.array([1.0, 0, 0, 0, 0]), solver="tsit5", max_steps=20_000,
    )  # fmt: skip
    assert float(fl.t_first[0]) == t_mid
    assert np.all(np.isinf(np.asarray(fl.t_first[1:])))  # the inputs were not asked for


@pytest.mark.slow
def test_a_sweep_gives_the_same_verdicts_at_40_times_the_samples(tmp_path):
    """sweeps/paper.toml's first V slice at t_d = 1 s (45 initial conditions × 12 pairs = 540
    switches) at its 51 samples and at 2,041: the same verdict code in every cell. (The whole
    sweep, 11,340 switches, gives 0 differences too: benchmarks/dense_checks.py.)"""
    import tomllib
    import xarray as xr

    from trustuav.sweep import parse_config, run_sweep
    from trustuav.sweep.config import plan

    raw = tomllib.loads(
        (Path(__file__).parent.parent / "src/trustuav/data/sweep-paper.toml").read_text(encoding="utf-8")
    )
    raw["initial_conditions"]["V"] = 20.721
    raw["t_d"] = [1.0]
    verdicts = []
    for n in (51, 2041):
        cfg = parse_config({**raw, "samples_per_flight": n})
        out = tmp_path / f"s{n}.nc"
        run_sweep(plan(cfg, base=tmp_path), out, progress=False)
        with xr.open_dataset(out) as ds:
            verdicts.append(ds.verdict.values.copy())
    a, b = verdicts
    assert a.shape == (45, 1, 12)
    np.testing.assert_array_equal(a, b)
    assert len(np.unique(a)) >= 4  # trustable and several ways of failing
