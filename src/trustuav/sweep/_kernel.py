"""The sweep's one compiled program: a chunk of initial conditions, every controller flown
alone from each, then every (parent, child) pair switched at every decision time.

Built from the engine's single-member pieces (:func:`~trustuav.engine._kernel._flight`,
:func:`~trustuav.engine._kernel.evaluate`, :func:`~trustuav.engine._verify.switch_metrics`)
inside one program (the engine's :func:`~trustuav.engine._aot.kernel`, kept in the cache
directory). Everything that describes the problem is data: the aircraft, the stacked gains,
the auxiliary equilibria, the initial states, the decision times, the child's sample grid, the
horizon, the tolerances, the input policy and the pairs (as indices). Only the solver, the step
budget and the shapes (chunk size, number of controllers, decision times, pairs and samples)
are compile-time constants, so a sweep compiles once.
"""

from __future__ import annotations

from functools import partial

import numpy as np

from ..engine._config import jax_module

jax = jax_module()
import jax.numpy as jnp  # noqa: E402

from ..engine._aot import kernel  # noqa: E402
from ..engine._kernel import _flight, evaluate  # noqa: E402
from ..engine._verify import child_checks, switch_metrics  # noqa: E402

__all__ = ["OUTPUTS", "run_chunk"]

OUTPUTS = (
    "solo_x",
    "solo_ok",
    "solo_status",
    "solo_distance",
    "sigma",
    "verdict",
    "child_status",
    "final_distance",
    "max_real_eig",
    "t_max_real_eig",
    "t_not_hurwitz",
    "worst_violation",
    "worst_input",
    "worst_time",
    "max_V_K_dot",
    "x_stop",
)
"""Arrays :func:`run_chunk` returns, by name (shapes in its docstring)."""


def _solo(p, g, x_a, x0, t_d, horizon, rtol, atol, saturate, *, solver, max_steps):
    """One controller alone from ``x0`` over [0, horizon], saved at every t_d and at the end."""
    inf = jnp.full(4, jnp.inf)
    y0 = jnp.concatenate([x0, jnp.zeros(2)])
    ts = jnp.concatenate([t_d, horizon[None]])
    fl = _flight(
        p, g, y0, 0.0, horizon, ts, rtol, atol, -inf, inf, saturate, solver=solver, max_steps=max_steps
    )
    # A slot at or after a stop holds the stopping point (or inf), not the state at its time.
    ok = (fl.ts == ts) & jnp.all(jnp.isfinite(fl.ys), axis=1)
    y_td = jnp.where(ok[:-1, None], fl.ys[:-1], jnp.inf)
    sigma = jax.vmap(lambda y: evaluate(p, g, jnp.where(jnp.isfinite(y[:4]), y[:4], x_a)).sigma_max)(y_td)
    sigma = jnp.where(ok[:-1], sigma, jnp.nan)
    dist = jnp.linalg.norm(fl.y_stop[:4] - x_a)
    return y_td, ok[:-1], fl.status, dist, sigma


def _switch(p, g, x_a, y_dp, ok, t_d, s, horizon, tol, rtol, atol, saturate, check, *, solver, max_steps):
    """The child from the parent's state ``y_dp`` at ``t_d``, reduced to switch metrics."""
    inf = jnp.full(4, jnp.inf)
    y0 = jnp.where(ok, y_dp, jnp.concatenate([x_a, jnp.zeros(2)]))  # a harmless start when not reached
    ts = t_d + horizon * s
    fl = _flight(
        p, g, y0, t_d, t_d + horizon, ts, rtol, atol, -inf, inf, saturate, child_checks(check),
        solver=solver, max_steps=max_steps,
    )  # fmt: skip
    return switch_metrics(
        p, g, fl.ts, fl.ys, s.shape[0], fl.status, fl.y_stop, x_a, tol, check, ok, fl.t_first
    )


def _chunk_program(
    p, gains, x_a, x0, t_d, s, horizon, tol, rtol, atol, saturate, check, parent, child, *, solver, max_steps
):
    S, K, T, P = x0.shape[0], x_a.shape[0], t_d.shape[0], parent.shape[0]
    # Every sample under every controller, flattened to one batch axis of S·K members.
    i_s, i_k = jnp.repeat(jnp.arange(S), K), jnp.tile(jnp.arange(K), S)
    take = lambda tree, i: jax.tree.map(lambda a: a[i], tree)  # noqa: E731
    solo = partial(_solo, solver=solver, max_steps=max_steps)
    y_td, ok, status, dist, sigma = jax.vmap(solo, in_axes=(None, 0, 0, 0, None, None, None, None, None))(
        p, take(gains, i_k), x_a[i_k], x0[i_s], t_d, horizon, rtol, atol, saturate
    )
    y_td, ok = y_td.reshape(S, K, T, 6), ok.reshape(S, K, T)
    # Each pair's child from its parent's state at each t_d: S·T·P members, sample-major.
    j_s = jnp.repeat(jnp.arange(S), T * P)
    j_t = jnp.tile(jnp.repeat(jnp.arange(T), P), S)
    j_p = jnp.tile(jnp.arange(P), S * T)
    c = child[j_p]
    sw = partial(_switch, solver=solver, max_steps=max_steps)
    m = jax.vmap(sw, in_axes=(None, 0, 0, 0, 0, 0, None, None, None, None, None, None, None))(
        p,
        take(gains, c),
        x_a[c],
        y_td[j_s, parent[j_p], j_t],
        ok[j_s, parent[j_p], j_t],
        t_d[j_t],
        s,
        horizon,
        tol,
        rtol,
        atol,
        saturate,
        check,
    )
    per_pair = lambda a: a.reshape(S, T, P)  # noqa: E731
    return {
        "solo_x": y_td[..., :4],  # (S, K, T, 4)
        "solo_ok": ok,  # (S, K, T)
        "solo_status": status.reshape(S, K),
        "solo_distance": dist.reshape(S, K),
        "sigma": sigma.reshape(S, K, T),
        "verdict": per_pair(m.verdict),  # (S, T, P) from here on
        "child_status": per_pair(m.child_status),
        "final_distance": per_pair(m.final_distance),
        "max_real_eig": per_pair(m.max_real_eig),
        "t_max_real_eig": per_pair(m.t_max_real_eig),
        "t_not_hurwitz": per_pair(m.t_not_hurwitz),
        "worst_violation": per_pair(m.worst_violation),
        "worst_input": per_pair(m.worst_input),
        "worst_time": per_pair(m.worst_time),
        "max_V_K_dot": per_pair(m.max_V_K_dot),
        "x_stop": m.x_stop.reshape(S, T, P, 4),  # where each child's flight ended
    }


_chunk = kernel(_chunk_program, "sweep_chunk", static=("solver", "max_steps"))
"""The chunk program, traced once per machine and kept in the cache directory (a new process,
a Dask worker included, loads it instead of tracing it again)."""


def run_chunk(problem: dict, x0: np.ndarray) -> dict:
    """Run one chunk: ``problem`` holds the data (see :func:`trustuav.sweep.run.problem_arrays`),
    ``x0`` (S, 4) the chunk's initial states. Returns numpy arrays keyed by :data:`OUTPUTS`."""
    f = lambda k: np.asarray(problem[k], float)  # noqa: E731
    out = _chunk(
        problem["params"],
        problem["gains"],
        f("x_a"),
        np.asarray(x0, float),
        f("t_d"),
        f("s"),
        f("horizon"),
        f("tol"),
        f("rtol"),
        f("atol"),
        f("saturate"),
        np.asarray(problem["check_inputs"], bool),
        np.asarray(problem["parent"], np.int32),
        np.asarray(problem["child"], np.int32),
        solver=problem["solver"],
        max_steps=int(problem["max_steps"]),
    )
    return {k: np.asarray(v) for k, v in out.items()}
