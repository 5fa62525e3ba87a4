"""The compiled engine: compiled once per problem shape, batched equals single, status codes.

The compile counter listens to JAX's own monitoring events: every trace of a function into a
jaxpr and every XLA compilation is recorded, so "zero" means that the second call reused the
program the first call built, with the new numbers passed as data.
"""

import contextlib

import numpy as np
import pytest

import trustuav as tu
from trustuav.engine import Status, fly_switches
from trustuav.engine._config import jax_module

jax = jax_module()
_EVENTS = ("/jax/core/compile/jaxpr_trace_duration", "/jax/core/compile/backend_compile_duration")
_COUNT = {"n": 0, "on": False}


def _listener(event, duration, **kwargs):
    if _COUNT["on"] and event in _EVENTS:
        _COUNT["n"] += 1


jax.monitoring.register_event_duration_secs_listener(_listener)


@contextlib.contextmanager
def count_compiles():
    _COUNT.update(n=0, on=True)
    box = {}
    try:
        yield box
    finally:
        _COUNT["on"] = False
        box["n"] = _COUNT["n"]


def _scaled_aircraft(tmp_path, aircraft_toml: str, **changes) -> tu.Aircraft:
    text = aircraft_toml
    for key, value in changes.items():
        lines = [ln if not ln.startswith(f"{key} ") else f"{key} = {value}" for ln in text.splitlines()]
        text = "\n".join(lines)
    p = tmp_path / "other.toml"
    p.write_text(text.replace('name = "langelaan-mav"', 'name = "other"'), encoding="utf-8")
    return tu.load_aircraft(p)


@pytest.fixture(scope="module")
def default_toml():
    from importlib import resources

    return (resources.files("trustuav") / "data" / "langelaan-mav.toml").read_text(encoding="utf-8")


def _everyday(aircraft, cs, x0, t_d, horizon, rtol):
    """The everyday calls: a flight with a switch, an equilibrium, a verification, a monitor."""
    tu.simulate(aircraft, cs["G3"], x0, t_d + horizon, switches=[(cs["G1"], t_d)], rtol=rtol)
    tu.auxiliary_equilibrium(cs["G4"])
    v = tu.verify_switch(cs["G3"], cs["G4"], x0, t_d, horizon=horizon)
    tu.monitor(cs["G2"], v.trajectory.states[:50])
    tu.linearize(aircraft, x0, [0.0163, 0.0])
    tu.trim(aircraft, 21.0, 0.01)


def test_second_call_with_new_data_compiles_nothing(tmp_path, default_toml, aircraft, controllers, x0):
    _everyday(aircraft, controllers, x0, 3.0, 10.0, 1e-9)  # warm: compiles what it needs
    other = _scaled_aircraft(tmp_path, default_toml, mass=1.05, Iyy=0.11)
    assert other != aircraft
    cs_other = tu.paper_controllers(other)
    swapped = {
        "G3": controllers["G2"],
        "G1": controllers["G4"],
        "G4": controllers["G1"],
        "G2": controllers["G3"],
    }
    with count_compiles() as c:
        _everyday(aircraft, controllers, x0 + np.array([0.002, 1e-4, -1e-4, 2e-3]), 3.0, 10.0, 1e-9)  # new x0
        _everyday(aircraft, swapped, x0, 2.5, 10.0, 1e-9)  # new gains, new t_d
        _everyday(aircraft, controllers, x0, 3.0, 14.0, 1e-8)  # new horizon, new tolerance
        _everyday(other, cs_other, x0, 3.0, 10.0, 1e-9)  # new aircraft file, same structure
    assert c["n"] == 0, f"{c['n']} traces or compiles for calls that differ only in data"


def test_aircraft_equality_compares_the_model_not_the_prose(tmp_path, default_toml, aircraft):
    p = tmp_path / "same.toml"
    p.write_text(default_toml.replace('description = "', 'description = "another text: '), encoding="utf-8")
    same = tu.load_aircraft(p)
    assert same == aircraft and hash(same) == hash(aircraft)
    # a controller designed on one flies on the other
    tu.simulate(same, tu.paper_controllers(aircraft)["G3"], tu.paper_x0(), 1.0)


def test_batched_switches_equal_single_flights(aircraft, controllers, x0):
    rng = np.random.default_rng(1)
    X0 = x0 + rng.normal(size=(5, 4)) * [0.01, 1e-3, 1e-3, 1e-2]
    t_d = np.array([1.0, 2.0, 3.0, 4.5, 6.0])
    res = fly_switches(aircraft, controllers["G3"], controllers["G1"], X0, t_d, 10.0, rtol=1e-9, atol=1e-11)
    assert np.all(res.status == Status.OK)
    for i in range(5):
        tr = tu.simulate(
            aircraft, controllers["G3"], X0[i], t_d[i] + 10.0, switches=[(controllers["G1"], t_d[i])], dt=0.5
        )
        np.testing.assert_allclose(res.x_final[i], tr.states[-1], rtol=0, atol=1e-9)
        np.testing.assert_allclose(res.position_final[i], tr.position[-1], rtol=0, atol=1e-7)
        np.testing.assert_allclose(res.x_dp[i], tr.states[tr.active.index("G1")], rtol=0, atol=1e-9)


def test_batched_switches_against_solve_ivp(aircraft, controllers, x0):
    """Independent: scipy's DOP853 at rtol 1e-12 on the same vector field, two segments."""
    from scipy.integrate import solve_ivp

    from trustuav.analysis.simulate import closed_loop_vector_field

    X0 = np.stack([x0, x0 + np.array([0.02, 0.0, 0.0, 0.05])])
    res = fly_switches(aircraft, controllers["G3"], controllers["G4"], X0, 3.0, 7.0, rtol=1e-10, atol=1e-12)
    for i in range(2):
        y = np.r_[X0[i], 0.0, 0.0]
        for c, (a, b) in ((controllers["G3"], (0.0, 3.0)), (controllers["G4"], (3.0, 10.0))):
            f = closed_loop_vector_field(aircraft, c)
            y = solve_ivp(f, (a, b), y, method="DOP853", rtol=1e-12, atol=1e-14).y[:, -1]
        np.testing.assert_allclose(res.x_final[i], y[:4], rtol=0, atol=1e-8)


@pytest.mark.parametrize(
    ("x0_change", "bounds", "expected"),
    [
        ([0.0, 0.0, 0.0, 3.0], None, {Status.ALPHA_LOW, Status.ALPHA_HIGH, Status.V_LOW, Status.V_HIGH}),
        ([0.0, 0.0, 0.0, 0.0], ("theta", -0.005), {Status.USER_BOUND}),
    ],
)
def test_status_codes(aircraft, controllers, x0, x0_change, bounds, expected):
    lo, hi = np.full(4, -np.inf), np.full(4, np.inf)
    if bounds:
        lo[tu.STATE_NAMES.index(bounds[0])] = bounds[1]
    tr = tu.simulate(aircraft, controllers["G3"], x0 + x0_change, 20.0, state_bounds=(lo, hi))
    assert not tr.completed
    assert Status(tr.status) in expected
    if bounds:
        assert tr.states[-1, 2] == pytest.approx(-0.005, abs=1e-9)  # stopped on the bound itself


def test_step_budget_is_its_own_status(aircraft, controllers, x0):
    tr = tu.simulate(aircraft, controllers["G3"], x0, 10.0, max_steps=5)
    assert Status(tr.status) == Status.STEP_LIMIT
    assert "step budget" in tr.message


def test_import_and_help_do_not_import_jax():
    import subprocess
    import sys

    code = (
        "import sys, trustuav\n"
        "from typer.testing import CliRunner\n"
        "from trustuav.cli import app\n"
        "r = CliRunner().invoke(app, ['--help'])\n"
        "assert r.exit_code == 0, r.output\n"
        "print(sorted(m for m in sys.modules if m == 'jax' or m.startswith(('jax.', 'diffrax'))))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]", out.stdout


def test_xla_flags_compile_solver_loops_whole_and_keep_the_users_settings():
    import os

    from trustuav.engine._config import SMALL_LOOP_BYTES, xla_flags

    ours = f"--xla_backend_extra_options=xla_cpu_small_while_loop_byte_threshold={SMALL_LOOP_BYTES}"
    assert xla_flags("") == ours
    assert xla_flags("--xla_dump_to=/tmp/d") == f"--xla_dump_to=/tmp/d {ours}"
    # one list of backend options: ours joins the user's
    merged = xla_flags("--xla_backend_extra_options=xla_cpu_disable_loop_unrolling --xla_dump_to=/d")
    assert merged == (
        f"--xla_backend_extra_options=xla_cpu_small_while_loop_byte_threshold={SMALL_LOOP_BYTES},"
        "xla_cpu_disable_loop_unrolling --xla_dump_to=/d"
    )
    mine = "--xla_backend_extra_options=xla_cpu_small_while_loop_byte_threshold=64"
    assert xla_flags(mine) == mine
    assert xla_flags(xla_flags("")) == ours  # idempotent
    jax_module()
    assert "xla_cpu_small_while_loop_byte_threshold" in os.environ["XLA_FLAGS"]


@pytest.mark.parametrize("name", ["tsit5", "dopri5", "dopri8"])
@pytest.mark.parametrize("fresh", [True, False])
def test_unrolled_step_equals_diffrax_step(aircraft, controllers, name, fresh):
    """The engine's unrolled Runge-Kutta step gives diffrax's step (same y1, error estimate,
    dense stages and FSAL state) to round-off, on the first step and on a later one."""
    import diffrax
    import jax.numpy as jnp

    from trustuav.engine._dynamics import closed_loop
    from trustuav.engine._solvers import SOLVERS

    p, g = aircraft.params, controllers["G3"].gains
    terms = diffrax.ODETerm(lambda t, y, args: closed_loop(p, g, y))
    y0 = jnp.asarray(np.asarray(tu.paper_x0()) + np.array([0.3, 0.01, -0.02, 0.05]))
    t0, t1 = 0.7, 0.7 + 0.08
    ours, theirs = (
        SOLVERS[name](),
        {"tsit5": diffrax.Tsit5, "dopri5": diffrax.Dopri5, "dopri8": diffrax.Dopri8}[name](),
    )
    state = theirs.init(terms, t0, t1, y0, None)
    if not fresh:  # a later step: the stored last stage is the field at y0
        state = (jnp.array(False), closed_loop(p, g, y0))
    a = ours.step(terms, t0, t1, y0, None, state, False)
    b = theirs.step(terms, t0, t1, y0, None, state, False)
    assert type(ours) is not type(theirs) and isinstance(ours, type(theirs))
    for x, y in [
        (a[0], b[0]),
        (a[1], b[1]),
        (a[2]["k"], b[2]["k"]),
        (a[2]["y1"], b[2]["y1"]),
        (a[3][1], b[3][1]),
    ]:
        np.testing.assert_allclose(np.asarray(x), np.asarray(y), rtol=1e-13, atol=1e-13)  # |y| ~ 21
    assert not bool(a[3][0]) and bool(a[4] == b[4])


def test_charpoly_and_routh_hurwitz_against_numpy():
    """The characteristic polynomial is numpy's ``poly``; the shifted Routh-Hurwitz terms are
    all positive exactly when every eigenvalue lies left of the shift."""
    from trustuav.engine._linalg import charpoly4, routh_hurwitz

    rng = np.random.default_rng(3)
    J = rng.normal(size=(2000, 4, 4)) * rng.choice([0.1, 1.0, 10.0], size=(2000, 1, 1))
    ref = np.stack([np.poly(m)[1:] for m in J])
    np.testing.assert_allclose(
        np.stack(charpoly4(J), axis=1), ref, rtol=1e-10, atol=1e-10 * np.abs(ref).max()
    )
    alpha = np.linalg.eigvals(J).real.max(axis=1)
    shift = alpha + rng.choice([-1.0, 1.0], size=alpha.size) * 1e-3 * (1 + np.abs(alpha))
    below = np.logical_and.reduce([t > 0 for t in routh_hurwitz(charpoly4(J), shift)])
    np.testing.assert_array_equal(below, alpha < shift)


@pytest.mark.parametrize("seed", range(4))
def test_max_real_eig_candidates_gives_numpys_maximum_and_where(seed):
    """Along smooth paths of 4×4 matrices (as along a flight), the pruned search gives exactly
    the largest Re λ of numpy's full solve and the sample where it is reached, with far fewer
    solves (entries it does not solve are -inf, never above the maximum)."""
    from trustuav.engine._linalg import max_real_eig_candidates

    rng = np.random.default_rng(seed)
    t = np.linspace(0.0, 1.0, 3001)[:, None, None]
    for _ in range(25):
        scale = rng.choice([1.0, 10.0, 100.0])
        J = scale * rng.normal(size=(4, 4)) - 2 * np.eye(4) + np.sin(6 * t) * rng.normal(size=(4, 4))
        J = J + t * rng.normal(size=(4, 4))
        full = np.linalg.eigvals(J).real.max(axis=1)
        ours = max_real_eig_candidates(J)
        assert ours.max() == full.max() and np.argmax(ours) == np.argmax(full)
        solved = np.isfinite(ours)
        np.testing.assert_array_equal(ours[solved], full[solved])
        assert solved.sum() < 200
    # a matrix with a non-finite entry is NaN (as LAPACK gives), and the others are unaffected
    J[5, 1, 2] = np.nan
    ours = max_real_eig_candidates(J)
    assert np.isnan(ours[5])
    keep = np.arange(J.shape[0]) != 5
    full = np.linalg.eigvals(J[keep]).real.max(axis=1)
    assert np.nanmax(ours) == full.max() and np.nanargmax(ours) == np.flatnonzero(keep)[np.argmax(full)]


def test_max_real_part_by_bisection_against_numpy():
    """The bisection on the shifted Routh-Hurwitz test gives numpy's largest Re λ: to a
    relative 1e-12 for random matrices; a k-fold root at the maximum costs accuracy as a
    k-th root of the round-off does (about 1e-8 for a double root, 1e-4 for a fourfold one)."""
    from trustuav.engine._linalg import charpoly4, max_real_part

    jnp = jax_module().numpy
    rng = np.random.default_rng(5)
    J = rng.normal(size=(4000, 4, 4)) * rng.choice([0.01, 1.0, 100.0], size=(4000, 1, 1))
    exact = np.linalg.eigvals(J).real.max(axis=1)
    ours = np.asarray(max_real_part(charpoly4(jnp.asarray(J))))
    scale = np.abs(np.linalg.eigvals(J)).max(axis=1)
    assert np.max(np.abs(ours - exact) / scale) < 1e-12
    # repeated roots: a double real maximum, a fourfold one, the zero matrix, a double pair
    D = np.stack([np.diag([-1.0, -1.0, -3.0, -4.0]), np.diag([2.0, 2.0, 2.0, 2.0]), np.zeros((4, 4))])
    R = np.array([[0.0, 1.0], [-1.0, 0.0]])
    pair = np.block([[-0.5 * np.eye(2) + R, np.zeros((2, 2))], [np.zeros((2, 2)), -0.5 * np.eye(2) + R]])
    D = np.concatenate([D, pair[None]])
    ours = np.asarray(max_real_part(charpoly4(jnp.asarray(D))))
    assert np.all(np.abs(ours - [-1.0, 2.0, 0.0, -0.5]) < [1e-7, 1e-4, 1e-12, 1e-7]), ours


def test_max_real_eig_at_max_is_the_full_solves_maximum_and_where():
    """In a compiled program, one eigenvalue solve at the sample the bisection picks gives the
    full solve's maximum and its sample; masked rows are never picked."""
    from trustuav.engine._linalg import max_real_eig_at_max

    jax = jax_module()
    f = jax.jit(max_real_eig_at_max)
    rng = np.random.default_rng(7)
    t = np.linspace(0.0, 1.0, 501)[:, None, None]
    for _ in range(20):
        scale = rng.choice([1.0, 10.0, 100.0])
        J = scale * rng.normal(size=(4, 4)) - 2 * np.eye(4) + np.sin(6 * t) * rng.normal(size=(4, 4))
        J = J + t * rng.normal(size=(4, 4))
        valid = rng.random(J.shape[0]) < 0.9
        full = np.where(valid, np.linalg.eigvals(J).real.max(axis=1), -np.inf)
        ours = np.asarray(f(J, valid))
        i = int(np.argmax(full))
        assert int(np.argmax(ours)) == i
        np.testing.assert_allclose(ours[i], full[i], rtol=1e-13, atol=1e-13)
        assert np.all(np.delete(ours, i) == -np.inf)


def test_sigma_max_equals_numpy_svd():
    """The engine's LAPACK-free σmax (Jacobi on EᵀE) is numpy's largest singular value to a
    relative 1e-13, over random matrices at several scales and degenerate ones (repeated,
    clustered and zero singular values, nearly dependent columns)."""
    from trustuav.engine._linalg import sigma_max

    rng = np.random.default_rng(7)
    Q = np.linalg.qr(rng.normal(size=(4, 4)))[0]
    special = [
        np.eye(4),
        np.diag([1.0, 1.0, 0.5, 0.1]),
        Q @ np.diag([2.0, 2.0, 2.0, 1.0]) @ Q.T,
        Q @ np.diag([3.0, 3.0 - 1e-9, 1.0, 0.0]) @ Q.T,
        np.zeros((4, 4)),
        np.outer([1.0, 2.0, 3.0, 4.0], [1.0, -1.0, 0.5, 2.0]),
    ]
    A = np.concatenate([rng.normal(size=(3000, 4, 4)), np.stack(special)])
    A = np.concatenate([A * s for s in (1e-6, 1.0, 1e6)])
    A[::7] *= np.logspace(-8, 0, 4)  # ill-conditioned columns
    ours = np.asarray(jax.jit(jax.vmap(sigma_max))(A))
    ref = np.linalg.svd(A, compute_uv=False)[:, 0]
    np.testing.assert_allclose(ours, ref, rtol=1e-13, atol=0)


def test_engine_kernels_make_no_batched_lapack_call(aircraft, controllers):
    """Two programs with batched LAPACK calls running at once deadlock XLA's intra-op pool on
    a 2-core machine, so the engine's monitoring and switch kernels keep every LAPACK call to
    one matrix (and run side by side), and a batched call is recognised (and serialised)."""
    import jax.numpy as jnp

    from trustuav.engine._aot import _batched_lapack
    from trustuav.engine._api import broadcast
    from trustuav.engine._kernel import _evaluate_batch
    from trustuav.engine._verify import _child_batch

    B = 4
    p, g = broadcast(aircraft.params, B), broadcast(controllers["G1"].gains, B)
    x = np.broadcast_to(np.asarray(tu.paper_x0()), (B, 4))
    y = np.concatenate([x, np.zeros((B, 2))], axis=1)
    full = lambda v: np.full(B, float(v))  # noqa: E731
    child = jax.jit(_child_batch, static_argnames=("n_samples", "solver", "max_steps")).lower(
        p, g, y, full(0), full(5), x, full(1e-4), full(1e-9), full(1e-11),
        np.full((B, 4), -np.inf), np.full((B, 4), np.inf), full(0), np.ones(B, bool), np.ones(B, bool),
        n_samples=11, solver="tsit5", max_steps=2000,
    ).as_text()  # fmt: skip
    monitor = jax.jit(_evaluate_batch).lower(p, g, np.broadcast_to(x[:, None], (B, 8, 4))).as_text()
    batched = jax.jit(jnp.linalg.eigvals).lower(np.zeros((B, 4, 4))).as_text()
    assert "lapack_" in child and not _batched_lapack(child)
    assert "lapack_" not in monitor  # σmax by Jacobi rotations, eigenvalues left to the caller
    assert _batched_lapack(batched)
