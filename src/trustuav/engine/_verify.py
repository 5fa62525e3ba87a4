"""Switch metrics and the verdict code (paper Definitions 2-5), one definition for every caller.

A switch parent → child at t_d is flown as the child from ``x_dp = x_p(t_d)`` over a horizon.
:func:`switch_metrics` reduces the child's samples to the numbers that decide trust; the
verdict code orders the reasons (the first that applies wins):

``PARENT_NOT_REACHED``  the parent did not reach t_d;
``DIVERGED``            the child's flight stopped (envelope, bound, non-finite, step limit);
``NOT_CONVERGED``       ‖x(t_d + horizon) − x_a(child)‖₂ ≥ tol;
``NOT_HURWITZ``         A_G(x) had an eigenvalue with Re λ ≥ 0 at a sample;
``INPUT_LIMIT``         a command left its limits, and the input policy is ``check``;
``TRUSTABLE``           none of these.
"""

from __future__ import annotations

from functools import partial
from typing import NamedTuple

from ._config import jax_module

jax = jax_module()
import jax.numpy as jnp  # noqa: E402

from ._aot import batch_map, kernel, register_pytree  # noqa: E402
from ._kernel import _flight, evaluate, input_violation  # noqa: E402
from ._linalg import max_real_eig_at_max  # noqa: E402
from ._status import Status, Verdict  # noqa: E402

__all__ = ["SwitchMetrics", "child_batch", "switch_batch", "switch_metrics"]


class SwitchMetrics(NamedTuple):
    """The child's flight after a switch, reduced (leading batch axis when batched).

    verdict : :class:`Verdict`; child_status : :class:`Status` of the child's flight;
    t_stop, x_stop : where it ended; final_distance : ‖x_stop − x_a‖₂; converged;
    max_real_eig, t_max_real_eig : the worst Re λ(A_G(x)) over the samples and when;
    hurwitz; worst_violation, worst_input (index, −1 when none), worst_time, worst_below
    (the violated limit is the lower one); max_V_K_dot; krasovskii_first_increase (NaN when
    V̇_K < 0 throughout, wherever f ≠ 0).
    """

    verdict: object
    child_status: object
    t_stop: object
    x_stop: object
    final_distance: object
    converged: object
    max_real_eig: object
    t_max_real_eig: object
    hurwitz: object
    worst_violation: object
    worst_input: object
    worst_time: object
    worst_below: object
    max_V_K_dot: object
    krasovskii_first_increase: object


def switch_metrics(p, g, ts, ys, n_valid, status, y_stop, x_a, tol, check_inputs, parent_ok=True):
    """Reduce one child flight (samples ``ts`` (N,), ``ys`` (N, 6), the first ``n_valid``
    meant) to :class:`SwitchMetrics`. Samples past a stop (``inf``) are ignored."""
    N = ts.shape[0]
    valid = (jnp.arange(N) < n_valid) & jnp.isfinite(ts) & jnp.all(jnp.isfinite(ys), axis=1)
    X = jnp.where(valid[:, None], ys[:, :4], y_stop[:4])  # masked rows: a harmless copy
    ev = jax.vmap(lambda x: evaluate(p, g, x, sigma=False))(X)
    # the largest Re λ(A_G) and where: one eigenvalue solve, at the sample that holds it
    re = max_real_eig_at_max(ev.jacobian, valid)
    return reduce_metrics(
        ts, valid, re, ev.V_K_dot, ev.f_norm, ev.command,
        p.u_lo, p.u_hi, status, y_stop, x_a, tol, check_inputs, parent_ok,
    )  # fmt: skip


def reduce_metrics(
    ts, valid, re, V_K_dot, f_norm, command, u_lo, u_hi, status, y_stop, x_a, tol, check_inputs, parent_ok
):
    """The verdict and its metrics from the monitoring terms at the child's samples: the
    one definition of convergence, the Jacobian test and the worst input violation."""
    re = jnp.where(valid, re, -jnp.inf)
    i_re = jnp.argmax(re)
    viol = jnp.where(valid[:, None], input_violation(command, u_lo, u_hi), 0.0)
    flat = jnp.argmax(viol)
    i_v, j_v = flat // viol.shape[1], flat % viol.shape[1]
    worst = viol[i_v, j_v]
    below = command[i_v, j_v] < u_lo[j_v]
    kras_bad = valid & (V_K_dot >= 0) & (f_norm >= 1e-9)
    first = jnp.where(kras_bad.any(), ts[jnp.argmax(kras_bad)], jnp.nan)
    dist = jnp.linalg.norm(y_stop[:4] - x_a)
    completed = status == Status.OK
    converged = completed & (dist < tol)
    hurwitz = re[i_re] < 0
    verdict = jnp.where(
        ~parent_ok,
        Verdict.PARENT_NOT_REACHED,
        jnp.where(
            ~completed,
            Verdict.DIVERGED,
            jnp.where(
                ~converged,
                Verdict.NOT_CONVERGED,
                jnp.where(
                    ~hurwitz,
                    Verdict.NOT_HURWITZ,
                    jnp.where((worst > 0) & check_inputs, Verdict.INPUT_LIMIT, Verdict.TRUSTABLE),
                ),
            ),
        ),
    )
    return SwitchMetrics(
        verdict=verdict,
        child_status=status,
        t_stop=ts[jnp.argmax(jnp.where(valid, ts, -jnp.inf))],
        x_stop=y_stop[:4],
        final_distance=dist,
        converged=converged,
        max_real_eig=re[i_re],
        t_max_real_eig=ts[i_re],
        hurwitz=hurwitz,
        worst_violation=worst,
        worst_input=jnp.where(worst > 0, j_v, -1),
        worst_time=jnp.where(worst > 0, ts[i_v], jnp.nan),
        worst_below=below & (worst > 0),
        max_V_K_dot=jnp.max(jnp.where(valid, V_K_dot, -jnp.inf)),
        krasovskii_first_increase=first,
    )


def _reduce_batch(*args):
    """``reduce_metrics`` over a leading batch axis."""
    return jax.vmap(reduce_metrics)(*args)


def _child(
    p,
    g,
    y_dp,
    t_d,
    horizon,
    x_a,
    tol,
    rtol,
    atol,
    x_lo,
    x_hi,
    saturate,
    check_inputs,
    parent_ok,
    *,
    n_samples,
    solver,
    max_steps,
):
    ts = t_d + horizon * jnp.linspace(0.0, 1.0, n_samples)
    fl = _flight(
        p,
        g,
        y_dp,
        t_d,
        t_d + horizon,
        ts,
        rtol,
        atol,
        x_lo,
        x_hi,
        saturate,
        solver=solver,
        max_steps=max_steps,
    )
    return switch_metrics(
        p, g, fl.ts, fl.ys, n_samples, fl.status, fl.y_stop, x_a, tol, check_inputs, parent_ok
    )


def _child_batch(
    p,
    g,
    y_dp,
    t_d,
    horizon,
    x_a,
    tol,
    rtol,
    atol,
    x_lo,
    x_hi,
    saturate,
    check_inputs,
    parent_ok,
    *,
    n_samples=201,
    solver="tsit5",
    max_steps=20_000,
):
    """Fly each child from its switch state ``y_dp`` (B, 6) at ``t_d`` (B,) over ``horizon``
    (B,), sampled at ``n_samples`` evenly spaced times, and reduce to :class:`SwitchMetrics`.
    Every argument has a leading batch axis."""
    one = partial(_child, n_samples=n_samples, solver=solver, max_steps=max_steps)
    return batch_map(
        one, p, g, y_dp, t_d, horizon, x_a, tol, rtol, atol, x_lo, x_hi, saturate, check_inputs, parent_ok
    )


def _switch(
    p,
    gp,
    gc,
    x0,
    t_d,
    horizon,
    x_a,
    tol,
    rtol,
    atol,
    x_lo,
    x_hi,
    saturate,
    check_inputs,
    *,
    n_samples,
    solver,
    max_steps,
):
    y0 = jnp.concatenate([x0, jnp.zeros(2)])
    fp = _flight(
        p, gp, y0, 0.0, t_d, None, rtol, atol, x_lo, x_hi, saturate, solver=solver, max_steps=max_steps
    )
    ok = fp.status == Status.OK
    m = _child(
        p,
        gc,
        fp.y_stop,
        t_d,
        horizon,
        x_a,
        tol,
        rtol,
        atol,
        x_lo,
        x_hi,
        saturate,
        check_inputs,
        ok,
        n_samples=n_samples,
        solver=solver,
        max_steps=max_steps,
    )
    return fp.y_stop[:4], m


def _switch_batch(
    p,
    gp,
    gc,
    x0,
    t_d,
    horizon,
    x_a,
    tol,
    rtol,
    atol,
    x_lo,
    x_hi,
    saturate,
    check_inputs,
    *,
    n_samples=201,
    solver="tsit5",
    max_steps=20_000,
):
    """Parent from ``x0`` (B, 4) at t = 0 to ``t_d``, then the child over ``horizon``:
    returns ``(x_dp (B, 4), SwitchMetrics)``. Every argument has a leading batch axis."""
    one = partial(_switch, n_samples=n_samples, solver=solver, max_steps=max_steps)
    return batch_map(
        one, p, gp, gc, x0, t_d, horizon, x_a, tol, rtol, atol, x_lo, x_hi, saturate, check_inputs
    )


def _switch_states(p, gp, gc, x0, t_d, t_end, rtol, atol, x_lo, x_hi, saturate, *, solver, max_steps):
    y0 = jnp.concatenate([x0, jnp.zeros(2)])
    fp = _flight(
        p, gp, y0, 0.0, t_d, None, rtol, atol, x_lo, x_hi, saturate, solver=solver, max_steps=max_steps
    )
    fc = _flight(
        p,
        gc,
        fp.y_stop,
        t_d,
        t_end,
        None,
        rtol,
        atol,
        x_lo,
        x_hi,
        saturate,
        solver=solver,
        max_steps=max_steps,
    )
    status = jnp.where(fp.status == Status.OK, fc.status, Status.NOT_STARTED)
    return fp.y_stop, fc.y_stop, status


def _switch_states_batch(
    p, gp, gc, x0, t_d, t_end, rtol, atol, x_lo, x_hi, saturate, *, solver="tsit5", max_steps=20_000
):
    """Only the states: parent from ``x0`` to ``t_d``, child to ``t_end``; returns
    ``(y_dp (B, 6), y_end (B, 6), status (B,))``. The cheapest batched switch flight."""
    one = partial(_switch_states, solver=solver, max_steps=max_steps)
    return batch_map(one, p, gp, gc, x0, t_d, t_end, rtol, atol, x_lo, x_hi, saturate)


register_pytree(SwitchMetrics)
reduce_batch = kernel(_reduce_batch, "reduce_batch")
child_batch = kernel(_child_batch, "child_batch", static=("n_samples", "solver", "max_steps"))
switch_batch = kernel(_switch_batch, "switch_batch", static=("n_samples", "solver", "max_steps"))
switch_states_batch = kernel(_switch_states_batch, "switch_states_batch", static=("solver", "max_steps"))
