"""The supervisor's kernels, on the engine's pure functions (:mod:`trustuav.engine._dynamics`).

The engine's flight kernel has no disturbance input and stops only at the envelope and the
run's state bounds. The supervisor needs both a wind disturbance and, for verification, a
stop where a command leaves its limits, so its flights are written here, in the style of
:func:`trustuav.engine._kernel._flight` (diffrax, the engine's Tsit5, float64, an event at the
crossing, without a root finder: the flight ends at the step that crosses), with the engine's
``dynamics``, ``control_law``, ``kinematics``, ``margins``, ``evaluate`` and ``stop`` (where and
why a solve ended) as the only model.

Wind is a disturbance on the rates of V and α (docs/supervisor.md#uncertainty)::

    ẋ = f(x, u) + [d_V(t), d_α(t), 0, 0],   d(t) = const + amp · sin(ω t + phase)

Every kernel is wrapped with :func:`trustuav.engine._aot.kernel` (traced once per machine,
keyed by this file's source, so an edit here re-traces).
"""

from __future__ import annotations

from functools import partial
from typing import NamedTuple

from ..engine._config import jax_module

jax = jax_module()
import diffrax  # noqa: E402
import jax.numpy as jnp  # noqa: E402

from ..engine._aot import batch_map, kernel, register_export_types  # noqa: E402
from ..engine._dynamics import closed_loop, control_law, dynamics, kinematics, margins  # noqa: E402
from ..engine._kernel import (  # noqa: E402
    SOLVERS,
    STATE_MARGINS,
    evaluate,
    stop,
)
from ..engine._limits import apply_limits  # noqa: E402
from ..engine._linalg import charpoly4, eigvals, hurwitz_margin, max_real_part  # noqa: E402
from ..engine._verify import INPUT_STOP, UNSTABLE_STOP, reduce_flight, sample_mask  # noqa: E402

__all__ = [
    "INPUT_STOP",
    "TAIL_FRACTION",
    "Check",
    "Segment",
    "Wind",
    "equilibrium_w_batch",
    "segment_batch",
    "sigma_batch",
    "verify_batch",
]


TAIL_FRACTION = 0.25
"""The supervisor's verification judges convergence over the last quarter of the horizon (and
its end), where the engine's callers judge the end only: its ``tail_fraction`` option of the
engine's one reduction (:func:`~trustuav.engine._verify.reduce_flight`). Its other option,
``input_stops``: a flight stopped where a command crossed a limit (status
:data:`~trustuav.engine._verify.INPUT_STOP`) is ``INPUT_LIMIT``."""


class Wind(NamedTuple):
    """A disturbance on ``[V̇, α̇]``: ``const + amp · sin(omega · t + phase)``.

    Shapes (unbatched): const (2,) in m/s² and rad/s, amp (2,), omega () rad/s, phase (2,) rad.
    """

    const: object
    amp: object
    omega: object
    phase: object


def disturbance(w: Wind, t):
    """``[d_V(t), d_α(t), 0, 0]``."""
    d = w.const + w.amp * jnp.sin(w.omega * t + w.phase)
    return jnp.concatenate([d, jnp.zeros(2)])


def _rhs(t, y, args):
    p, g, sat, wind = args[0], args[1], args[2], args[3]
    x = y[:4]
    u = apply_limits(control_law(g, x), p.u_lo, p.u_hi, sat)
    return jnp.concatenate([dynamics(p, x, u) + disturbance(wind, t), kinematics(x)])


def _all_margins(p, g, x, x_lo, x_hi, check, unstable=False):
    """The engine's 12 state margins, then the 4 input margins ``[CT − lo, δe − lo, hi − CT,
    hi − δe]`` where ``check`` is set (``inf`` otherwise), then, with ``unstable`` (a Python
    flag), the Routh-Hurwitz margin of A_G(x) (index :data:`UNSTABLE_MARGIN`)."""
    u = control_law(g, x)
    m_in = jnp.concatenate([u - p.u_lo, p.u_hi - u])
    out = [margins(p, x, x_lo, x_hi), jnp.where(check > 0, m_in, jnp.inf)]
    if unstable:
        out.append(hurwitz_margin(jax.jacfwd(lambda x: closed_loop(p, g, x))(x))[None])
    return jnp.concatenate(out)


UNSTABLE_MARGIN = STATE_MARGINS + 4
"""The index of the Jacobian's margin among a verification flight's margins."""


def _leave(t, y, args, *, unstable=False, **kwargs):
    p, g, x_lo, x_hi, check = args[0], args[1], args[4], args[5], args[6]
    m = jnp.min(_all_margins(p, g, y[:4], x_lo, x_hi, check, unstable))
    return jnp.where(jnp.all(jnp.isfinite(y)), m, -1.0)


class Segment(NamedTuple):
    """One flight: ``ts`` (N,), ``ys`` (N, 6) (``inf`` past a stop), ``status`` (an engine
    :class:`~trustuav.engine.Status`, or :data:`INPUT_STOP`), ``bound`` (index into the 16
    margins, −1 when none), ``t_stop``, ``y_stop``, ``steps`` (the solver's steps)."""

    ts: object
    ys: object
    status: object
    bound: object
    t_stop: object
    y_stop: object
    steps: object


def _fly(
    p, g, y0, t0, t1, ts, rtol, atol, x_lo, x_hi, saturate, check, wind, *, solver, max_steps, unstable=False
):
    """``unstable`` (a verification flight): the flight also stops at the step where A_G(x)
    stops being Hurwitz (status :data:`~trustuav.engine._verify.UNSTABLE_STOP`), so the
    Jacobian test is decided at every solver step, not only at the samples."""
    sol = diffrax.diffeqsolve(
        diffrax.ODETerm(_rhs),
        SOLVERS[solver](),
        t0,
        t1,
        None,
        y0,
        args=(p, g, saturate, wind, x_lo, x_hi, check),
        saveat=diffrax.SaveAt(ts=ts, t1=True),
        stepsize_controller=diffrax.PIDController(rtol=rtol, atol=atol),
        event=diffrax.Event(partial(_leave, unstable=unstable), root_finder=None, direction=False),
        max_steps=max_steps,
        adjoint=diffrax.ForwardMode(),
        throw=False,
    )
    margins_at = lambda x: _all_margins(p, g, x, x_lo, x_hi, check, unstable)  # noqa: E731
    t_stop, y_stop, status, bound = stop(sol, margins_at, beyond=INPUT_STOP)
    status = jnp.where(bound == UNSTABLE_MARGIN, UNSTABLE_STOP, status)
    return Segment(sol.ts[:-1], sol.ys[:-1], status, bound, t_stop, y_stop, sol.stats["num_steps"])


def _segment_batch(
    p, g, y0, t0, t1, rtol, atol, x_lo, x_hi, saturate, wind, *, n_out=3, solver="tsit5", max_steps=20_000
):
    """The flown aircraft over one control period ``[t0, t1]``, ``n_out`` evenly spaced
    outputs; inputs are never a stop here (the truth flies on and is flagged)."""

    def one(p, g, y0, t0, t1, rtol, atol, x_lo, x_hi, saturate, wind):
        ts = t0 + (t1 - t0) * jnp.linspace(0.0, 1.0, n_out)
        return _fly(
            p,
            g,
            y0,
            t0,
            t1,
            ts,
            rtol,
            atol,
            x_lo,
            x_hi,
            saturate,
            0.0,
            wind,
            solver=solver,
            max_steps=max_steps,
        )

    return batch_map(one, p, g, y0, t0, t1, rtol, atol, x_lo, x_hi, saturate, wind)


class Check(NamedTuple):
    """One candidate flown from the decision state and reduced (leading batch axis when
    batched).

    verdict : engine :class:`~trustuav.engine.Verdict` code; status, bound : how the flight
    ended; t_stop, x_stop; final_distance : ‖x_stop − x_a‖; tail_distance : the largest
    ‖x − x_a‖ over the last quarter of the horizon (:data:`TAIL_FRACTION`) and the end, the
    distance convergence is judged by; max_jacobian (4, 4) :
    A_G at the sample with the largest real part of an eigenvalue (found by bisection on the
    Routh-Hurwitz terms, :func:`~trustuav.engine._linalg.max_real_part`; the caller takes its
    eigenvalues: this kernel makes no LAPACK call, so its chunks run side by side),
    t_max_real_eig : that sample's time;
    worst_violation, worst_input (−1 none), worst_time, worst_below : the worst sampled input
    violation (or, for a flight stopped at a limit, the crossing); u_min, u_max : (2,) the
    range of the commands over the samples; steps : the solver's steps (its cost);
    t_not_hurwitz : the first time A_G(x) was not Hurwitz, at a sample or at the solver step
    that stopped the flight there (NaN when never).
    """

    verdict: object
    status: object
    bound: object
    t_stop: object
    x_stop: object
    final_distance: object
    tail_distance: object
    max_jacobian: object
    t_max_real_eig: object
    worst_violation: object
    worst_input: object
    worst_time: object
    worst_below: object
    u_min: object
    u_max: object
    steps: object
    t_not_hurwitz: object


def _verify(
    p,
    g,
    y0,
    t0,
    horizon,
    x_a,
    tol,
    rtol,
    atol,
    x_lo,
    x_hi,
    saturate,
    check,
    wind,
    *,
    n_samples,
    solver,
    max_steps,
    tail_fraction,
    input_stops,
):
    ts = t0 + horizon * jnp.linspace(0.0, 1.0, n_samples)
    fl = _fly(
        p,
        g,
        y0,
        t0,
        t0 + horizon,
        ts,
        rtol,
        atol,
        x_lo,
        x_hi,
        saturate,
        check,
        wind,
        solver=solver,
        max_steps=max_steps,
        unstable=input_stops,
    )
    valid = sample_mask(fl.ts, fl.ys)
    X = jnp.where(valid[:, None], fl.ys[:, :4], fl.y_stop[:4])
    # A_G(x) Hurwitz at every sample by the Routh-Hurwitz conditions on its characteristic
    # polynomial (necessary and sufficient; no eigenvalue solve in the kernel): the measure
    # −margin is negative exactly where A_G is Hurwitz.
    J = jax.vmap(jax.jacfwd(lambda x: closed_loop(p, g, x)))(X)
    cmd = control_law(g, X)
    r = reduce_flight(
        ts, valid, -jax.vmap(hurwitz_margin)(J), cmd, p.u_lo, p.u_hi, fl.status, fl.y_stop,
        x_a, tol, check > 0, xs=X, t0=t0, horizon=horizon, tail_fraction=tail_fraction,
        input_stops=input_stops, bound=fl.bound, t_stop=fl.t_stop,
    )  # fmt: skip
    i_max = jnp.argmax(jnp.where(valid, max_real_part(charpoly4(J)), -jnp.inf))
    big = jnp.where(valid[:, None], cmd, jnp.inf)
    small = jnp.where(valid[:, None], cmd, -jnp.inf)
    return Check(
        verdict=r.verdict,
        status=fl.status,
        bound=fl.bound,
        t_stop=fl.t_stop,
        x_stop=fl.y_stop[:4],
        final_distance=r.final_distance,
        tail_distance=r.tail_distance,
        max_jacobian=J[i_max],
        t_max_real_eig=ts[i_max],
        worst_violation=r.worst_violation,
        worst_input=r.worst_input,
        worst_time=r.worst_time,
        worst_below=r.worst_below,
        u_min=big.min(axis=0),
        u_max=small.max(axis=0),
        steps=fl.steps,
        t_not_hurwitz=r.t_not_hurwitz,
    )


def _verify_batch(
    p,
    g,
    y0,
    t0,
    horizon,
    x_a,
    tol,
    rtol,
    atol,
    x_lo,
    x_hi,
    saturate,
    check,
    wind,
    *,
    n_samples=26,
    solver="tsit5",
    max_steps=20_000,
    sequential=False,
    tail_fraction=TAIL_FRACTION,
    input_stops=True,
):
    """Fly each member's candidate from ``y0`` (B, 6) at ``t0`` (B,) over ``horizon`` (B,),
    under its own aircraft ``p`` and wind, and reduce to :class:`Check`. Every argument has a
    leading batch axis; ``check`` (B,) 1 stops a flight where a command crosses its limits.
    ``sequential``: the members one after the other, unbatched (:func:`batch_map`).
    ``tail_fraction``, ``input_stops``: the options of the engine's reduction
    (:func:`~trustuav.engine._verify.reduce_flight`); 0 and False verify as the engine does."""
    one = partial(
        _verify,
        n_samples=n_samples,
        solver=solver,
        max_steps=max_steps,
        tail_fraction=tail_fraction,
        input_stops=input_stops,
    )
    args = (p, g, y0, t0, horizon, x_a, tol, rtol, atol, x_lo, x_hi, saturate, check, wind)
    return batch_map(one, *args, sequential=sequential)


def _equilibrium_w(p, g, d, x_guess):
    """Newton on ``f_G(x) + [d, 0, 0] = 0`` with the exact Jacobian, a fixed 24 iterations
    (quadratic convergence from the nominal equilibrium takes about 5)."""

    def F(x):
        return closed_loop(p, g, x) + jnp.concatenate([d, jnp.zeros(2)])

    def body(_, x):
        step = jnp.linalg.solve(jax.jacfwd(F)(x), F(x))
        x_new = x - step
        return jnp.where(jnp.all(jnp.isfinite(x_new)), x_new, x)

    x = jax.lax.fori_loop(0, 24, body, x_guess)
    J = jax.jacfwd(F)(x)
    return x, jnp.linalg.norm(F(x)), eigvals(J)


def _equilibrium_w_batch(p, g, d, x_guess):
    """Equilibria of the closed loop under a constant disturbance ``d`` (B, 2) on [V̇, α̇],
    from ``x_guess`` (B, 4): ``(x (B, 4), residual (B,), eigenvalues of A_G (B, 4))``."""
    return jax.vmap(_equilibrium_w)(p, g, d, x_guess)


def _sigma_batch(p, g, x):
    """σmax(E_G(x)) (paper eq. 16) of each member's controller at its state ``x`` (B, 4)."""
    return jax.vmap(lambda p, g, x: evaluate(p, g, x).sigma_max)(p, g, x)


register_export_types(Wind, Segment, Check)
segment_batch = kernel(_segment_batch, "supervisor_segment", static=("n_out", "solver", "max_steps"))
verify_batch = kernel(
    _verify_batch,
    "supervisor_verify",
    static=("n_samples", "solver", "max_steps", "sequential", "tail_fraction", "input_stops"),
)
equilibrium_w_batch = kernel(_equilibrium_w_batch, "supervisor_equilibrium")
sigma_batch = kernel(_sigma_batch, "supervisor_sigma")
