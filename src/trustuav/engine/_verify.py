"""Switch metrics and the verdict code (paper Definitions 2-5), one definition for every caller.

A switch parent → child at t_d is flown as the child from ``x_dp = x_p(t_d)`` over a horizon.
:func:`switch_metrics` reduces the child's samples to the numbers that decide trust; the
verdict code orders the reasons (the first that applies wins):

``PARENT_NOT_REACHED``  the parent did not reach t_d;
``INPUT_LIMIT``         (``input_stops``) the flight stopped where a command crossed a limit;
``DIVERGED``            the child's flight stopped (envelope, bound, non-finite, step limit);
``NOT_CONVERGED``       ‖x − x_a(child)‖₂ ≥ tol at the end (``tail_fraction`` > 0: at some
                        valid sample of the last ``tail_fraction`` of the horizon, or the end);
``NOT_HURWITZ``         A_G(x) was not Hurwitz somewhere along the flight: at a sample (the
                        per-sample ``instability`` measure ≥ 0: the engine's max Re λ, the
                        supervisor's −Routh–Hurwitz margin) or between the samples, where the
                        flight's Routh–Hurwitz margin crossed zero at a solver step
                        (``Flight.t_first``; the supervisor's flights stop there);
``INPUT_LIMIT``         a command left its limits, and the input policy is ``check``;
``TRUSTABLE``           none of these.

:func:`reduce_flight` is that tree and those definitions, for the engine's callers
(:func:`reduce_metrics`: ``trust``, ``verify_switch(es)``, the sweep, the library) and for the
supervisor's verification kernel, which passes its options (the tail of the horizon, the stop
at an input limit, its Hurwitz measure).
"""

from __future__ import annotations

from functools import partial
from typing import NamedTuple

from ._config import jax_module

jax = jax_module()
import jax.numpy as jnp  # noqa: E402

from ._aot import batch_map, kernel, register_export_types  # noqa: E402
from ._kernel import CHECKS, STATE_MARGINS, _flight, evaluate, input_violation  # noqa: E402
from ._linalg import max_real_eig_at_max  # noqa: E402
from ._status import Status, Verdict  # noqa: E402

__all__ = [
    "INPUT_STOP",
    "UNSTABLE_STOP",
    "Reduction",
    "SwitchMetrics",
    "child_batch",
    "child_checks",
    "reduce_flight",
    "sample_mask",
    "switch_batch",
    "switch_metrics",
]


INPUT_STOP = 20
"""Status of a flight stopped where a command crossed one of its limits (the supervisor's
verification flights; ``bound`` then indexes ``[CT lo, δe lo, CT hi, δe hi]`` after the
:data:`~trustuav.engine._kernel.STATE_MARGINS` state margins)."""
UNSTABLE_STOP = 21
"""Status of a flight stopped at the solver step where A_G(x) stopped being Hurwitz (the
supervisor's verification flights)."""


class SwitchMetrics(NamedTuple):
    """The child's flight after a switch, reduced (leading batch axis when batched).

    verdict : :class:`Verdict`; child_status : :class:`Status` of the child's flight;
    t_stop, x_stop : where it ended; final_distance : ‖x_stop − x_a‖₂; converged;
    max_real_eig, t_max_real_eig : the worst Re λ(A_G(x)) over the samples and when;
    hurwitz : A_G(x) Hurwitz along the whole flight (decided between the samples too);
    t_not_hurwitz : the first time it was not (NaN when never); worst_violation, worst_input
    (index, −1 when none), worst_time, worst_below (the violated limit is the lower one);
    max_V_K_dot; krasovskii_first_increase (NaN when V̇_K < 0 throughout, wherever f ≠ 0).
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
    t_not_hurwitz: object


class Reduction(NamedTuple):
    """What :func:`reduce_flight` decides about one flight.

    verdict : :class:`Verdict`; completed : the flight reached its end (:data:`Status.OK`);
    final_distance : ‖x_stop − x_a‖₂; tail_distance : the distance convergence is judged by
    (``final_distance`` when ``tail_fraction`` is 0); converged; i_unstable : the valid sample
    with the largest ``instability`` (0 when none is valid), worst_instability : its value,
    hurwitz : it is negative and no check between the samples failed; worst_violation,
    worst_input (index, −1 when none), worst_time, worst_below (the violated limit is the lower
    one): the worst sampled input violation or, for a crossing found between the samples (or a
    flight stopped at an input limit, ``input_stops``), that crossing (violation 0 when no
    sample saw it); t_not_hurwitz : the first time the Jacobian test failed, between the
    samples or at one (NaN when never).
    """

    verdict: object
    completed: object
    final_distance: object
    tail_distance: object
    converged: object
    i_unstable: object
    worst_instability: object
    hurwitz: object
    worst_violation: object
    worst_input: object
    worst_time: object
    worst_below: object
    t_not_hurwitz: object


def sample_mask(ts, ys, n_valid=None):
    """The samples a flight's reduction reads: finite times and states (``inf`` past a stop),
    and, when given, the first ``n_valid`` only."""
    valid = jnp.isfinite(ts) & jnp.all(jnp.isfinite(ys), axis=1)
    if n_valid is not None:
        valid = valid & (jnp.arange(ts.shape[0]) < n_valid)
    return valid


def reduce_flight(
    ts,
    valid,
    instability,
    command,
    u_lo,
    u_hi,
    status,
    y_stop,
    x_a,
    tol,
    check_inputs,
    parent_ok=True,
    *,
    xs=None,
    t0=None,
    horizon=None,
    tail_fraction=0.0,
    input_stops=False,
    bound=None,
    t_stop=None,
    t_first=None,
):
    """The verdict of one flight (the tree in this module's docstring) from its samples: the
    one definition of convergence, of the Jacobian test and of the input-limit test.

    ``ts`` (N,) sample times, ``valid`` (N,) the samples to read (:func:`sample_mask`);
    ``instability`` (N,) per sample, negative exactly where A_G(x) is Hurwitz; ``command``
    (N, 2) ``u`` before limits; ``status``, ``y_stop`` how and where the flight ended;
    ``check_inputs`` (bool) the input policy is ``check``; ``parent_ok`` the flight started;
    ``t_first`` (:data:`~trustuav.engine._kernel.CHECKS`,) where the flight's checks failed
    between the samples (``Flight.t_first``; ``None``: decided at the samples only).

    Options (Python values, fixed per compiled program):

    tail_fraction : float
        0: convergence is the final distance. In (0, 1]: the largest ‖x − x_a‖₂ over the valid
        samples ``xs`` (N, 4) at ``ts ≥ t0 + (1 − tail_fraction) · horizon`` and the end.
    input_stops : bool
        A flight that stopped where a command crossed a limit (status :data:`INPUT_STOP`,
        ``bound`` its margin, at ``t_stop``) is ``INPUT_LIMIT`` before anything else; one
        that stopped where A_G(x) stopped being Hurwitz (:data:`UNSTABLE_STOP`) is
        ``NOT_HURWITZ``: the first failure decides, and the flight goes no further.
    """
    inst = jnp.where(valid, instability, -jnp.inf)
    i_un = jnp.argmax(inst)
    t_bad_sample = jnp.min(jnp.where(inst >= 0, ts, jnp.inf))
    t_unstable = t_bad_sample if t_first is None else jnp.minimum(t_bad_sample, t_first[0])
    hurwitz = (inst[i_un] < 0) & ~jnp.isfinite(t_unstable)
    viol = jnp.where(valid[:, None], input_violation(command, u_lo, u_hi), 0.0)
    flat = jnp.argmax(viol)
    i_v, j_v = flat // viol.shape[1], flat % viol.shape[1]
    worst = viol[i_v, j_v]
    below = command[i_v, j_v] < u_lo[j_v]
    worst_input = jnp.where(worst > 0, j_v, -1)
    worst_time = jnp.where(worst > 0, ts[i_v], jnp.nan)
    worst_below = below & (worst > 0)
    inputs_bad = (worst > 0) & check_inputs
    if t_first is not None:
        # a crossing between the samples: the first one, where no sample saw a violation
        j_x = jnp.argmin(t_first[1:])
        crossed = jnp.isfinite(t_first[1 + j_x])
        seen = worst > 0
        worst_input = jnp.where(seen, worst_input, jnp.where(crossed, j_x % 2, -1))
        worst_time = jnp.where(seen, worst_time, jnp.where(crossed, t_first[1 + j_x], jnp.nan))
        worst_below = jnp.where(seen, worst_below, crossed & (j_x < 2))
        inputs_bad = check_inputs & (seen | crossed)
    input_stop = unstable_stop = False
    if input_stops:
        # a flight stopped where a command crossed a limit: that crossing is the worst known
        input_stop = status == INPUT_STOP
        j_stop = jnp.clip(bound - STATE_MARGINS, 0, 3)
        worst_input = jnp.where(input_stop, j_stop % 2, worst_input)
        worst_time = jnp.where(input_stop, t_stop, worst_time)
        worst_below = jnp.where(input_stop, j_stop < 2, worst_below)
        inputs_bad = check_inputs & (input_stop | (worst > 0))
        worst = jnp.where(input_stop, 0.0, worst)
        # a flight stopped where A_G(x) stopped being Hurwitz
        unstable_stop = status == UNSTABLE_STOP
        t_unstable = jnp.where(unstable_stop, jnp.minimum(t_unstable, t_stop), t_unstable)
        hurwitz = hurwitz & ~unstable_stop
    final = jnp.linalg.norm(y_stop[:4] - x_a)
    tail_d = final
    if tail_fraction > 0:
        dist = jnp.linalg.norm(xs - x_a, axis=1)
        tail = valid & (ts >= t0 + (1.0 - tail_fraction) * horizon)
        tail_d = jnp.maximum(jnp.max(jnp.where(tail, dist, 0.0)), final)
    completed = status == Status.OK
    converged = completed & (tail_d < tol)
    verdict = jnp.where(
        jnp.logical_not(parent_ok),
        Verdict.PARENT_NOT_REACHED,
        jnp.where(
            input_stop,
            Verdict.INPUT_LIMIT,
            jnp.where(
                ~completed,
                jnp.where(unstable_stop, Verdict.NOT_HURWITZ, Verdict.DIVERGED),
                jnp.where(
                    ~converged,
                    Verdict.NOT_CONVERGED,
                    jnp.where(
                        ~hurwitz,
                        Verdict.NOT_HURWITZ,
                        jnp.where(inputs_bad, Verdict.INPUT_LIMIT, Verdict.TRUSTABLE),
                    ),
                ),
            ),
        ),
    )
    return Reduction(
        verdict=verdict,
        completed=completed,
        final_distance=final,
        tail_distance=tail_d,
        converged=converged,
        i_unstable=i_un,
        worst_instability=inst[i_un],
        hurwitz=hurwitz,
        worst_violation=worst,
        worst_input=worst_input,
        worst_time=worst_time,
        worst_below=worst_below,
        t_not_hurwitz=jnp.where(jnp.isfinite(t_unstable), t_unstable, jnp.nan),
    )


def switch_metrics(
    p, g, ts, ys, n_valid, status, y_stop, x_a, tol, check_inputs, parent_ok=True, t_first=None
):
    """Reduce one child flight (samples ``ts`` (N,), ``ys`` (N, 6), the first ``n_valid``
    meant; ``t_first`` its checks between the samples, ``Flight.t_first``) to
    :class:`SwitchMetrics`. Samples past a stop (``inf``) are ignored."""
    valid = sample_mask(ts, ys, n_valid)
    X = jnp.where(valid[:, None], ys[:, :4], y_stop[:4])  # masked rows: a harmless copy
    ev = jax.vmap(lambda x: evaluate(p, g, x, sigma=False))(X)
    # the largest Re λ(A_G) and where: one eigenvalue solve, at the sample that holds it
    re = max_real_eig_at_max(ev.jacobian, valid)
    return reduce_metrics(
        ts, valid, re, ev.V_K_dot, ev.f_norm, ev.command,
        p.u_lo, p.u_hi, status, y_stop, x_a, tol, check_inputs, parent_ok, t_first,
    )  # fmt: skip


def reduce_metrics(
    ts, valid, re, V_K_dot, f_norm, command, u_lo, u_hi, status, y_stop, x_a, tol, check_inputs, parent_ok,
    t_first=None,
):  # fmt: skip
    """:class:`SwitchMetrics` from the monitoring terms at the child's samples: the verdict of
    :func:`reduce_flight` (its Hurwitz measure ``re``, the largest Re λ(A_G) per sample; the
    final distance), with the engine's report (the Krasovskii terms, the last sample)."""
    r = reduce_flight(
        ts, valid, re, command, u_lo, u_hi, status, y_stop, x_a, tol, check_inputs, parent_ok, t_first=t_first
    )
    kras_bad = valid & (V_K_dot >= 0) & (f_norm >= 1e-9)
    first = jnp.where(kras_bad.any(), ts[jnp.argmax(kras_bad)], jnp.nan)
    return SwitchMetrics(
        verdict=r.verdict,
        child_status=status,
        t_stop=ts[jnp.argmax(jnp.where(valid, ts, -jnp.inf))],
        x_stop=y_stop[:4],
        final_distance=r.final_distance,
        converged=r.converged,
        max_real_eig=r.worst_instability,
        t_max_real_eig=ts[r.i_unstable],
        hurwitz=r.hurwitz,
        worst_violation=r.worst_violation,
        worst_input=r.worst_input,
        worst_time=r.worst_time,
        worst_below=r.worst_below,
        max_V_K_dot=jnp.max(jnp.where(valid, V_K_dot, -jnp.inf)),
        krasovskii_first_increase=first,
        t_not_hurwitz=r.t_not_hurwitz,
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
        p, g, y_dp, t_d, t_d + horizon, ts, rtol, atol, x_lo, x_hi, saturate, child_checks(check_inputs),
        solver=solver, max_steps=max_steps,
    )  # fmt: skip
    return switch_metrics(
        p, g, fl.ts, fl.ys, n_samples, fl.status, fl.y_stop, x_a, tol, check_inputs, parent_ok, fl.t_first
    )


def child_checks(check_inputs):
    """The checks a child's flight decides between its samples (``Flight.t_first``): the
    Jacobian test always, the input limits under the ``check`` policy."""
    c = jnp.asarray(check_inputs, float)
    return jnp.concatenate([jnp.ones(1), jnp.full(CHECKS - 1, c)])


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


register_export_types(SwitchMetrics, Reduction)
reduce_batch = kernel(_reduce_batch, "reduce_batch")
child_batch = kernel(_child_batch, "child_batch", static=("n_samples", "solver", "max_steps"))
switch_batch = kernel(_switch_batch, "switch_batch", static=("n_samples", "solver", "max_steps"))
switch_states_batch = kernel(_switch_states_batch, "switch_states_batch", static=("solver", "max_steps"))
