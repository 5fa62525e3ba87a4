"""The batched flight kernel: one compiled program flies a whole batch.

Everything a flight depends on is data: the aircraft (:class:`AircraftParams`), the
controller (:class:`Gains`), the initial state, the start and end times, the output times, the
tolerances, the state bounds and whether the inputs are saturated. Only the solver, the step
budget and the array shapes are compile-time constants, so one process compiles each kernel
once per shape. Every argument carries a leading batch axis; a single run is a batch of one.

Outputs have fixed shapes: samples past a stop are ``inf`` (diffrax's convention), and each
member carries an integer :class:`Status`.
"""

from __future__ import annotations

from functools import partial
from typing import NamedTuple

from ._config import jax_module

jax = jax_module()
import diffrax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import optimistix as optx  # noqa: E402

from ._aot import batch_map, kernel, register_export_types  # noqa: E402
from ._dynamics import AircraftParams, Gains, closed_loop, control_law, dynamics, kinematics, margins  # noqa: E402
from ._limits import apply_limits, input_violation  # noqa: E402
from ._linalg import eigvals, hurwitz_margin, sigma_max  # noqa: E402
from ._solvers import SOLVERS  # noqa: E402
from ._status import Status  # noqa: E402

__all__ = [
    "CHECKS",
    "SOLVERS",
    "Evaluation",
    "Flight",
    "Status",
    "apply_limits",
    "check_margins",
    "checked_flight_batch",
    "evaluate",
    "evaluate_batch",
    "flight_batch",
    "input_violation",
]


def _rhs(t, y, args):
    p, g, sat = args[0], args[1], args[2]
    x = y[:4]
    u = apply_limits(control_law(g, x), p.u_lo, p.u_hi, sat)
    return jnp.concatenate([dynamics(p, x, u), kinematics(x)])


def _leave(t, y, args, **kwargs):
    # Real-valued, so that diffrax root-finds the crossing instead of stopping at the end
    # of the step past it. A non-finite state counts as outside.
    p, x_lo, x_hi = args[0], args[3], args[4]
    m = jnp.min(margins(p, y[:4], x_lo, x_hi))
    return jnp.where(jnp.all(jnp.isfinite(y)), m, -1.0)


class Flight(NamedTuple):
    """One segment flown under one controller (leading batch axis when batched).

    ts : (N,) output times, ``inf`` past a stop; ys : (N, 6) ``[V, α, θ, q, X, h]``;
    status : :class:`Status` code; bound : index into :func:`margins` of the bound that
    stopped it (−1 when none); t_stop, y_stop : where it ended; t_first : (:data:`CHECKS`,)
    the first time each check of :func:`check_margins` failed, located between the samples
    (``inf`` when it never did or was not asked for).
    """

    ts: object
    ys: object
    status: object
    bound: object
    t_stop: object
    y_stop: object
    t_first: object


CHECKS = 5
"""The checks a flight can decide between its samples (:func:`check_margins`): A_G(x) Hurwitz,
then the four input limits ``[C_T ≥ lo, δe ≥ lo, C_T ≤ hi, δe ≤ hi]``."""

_LATCH = 99  # the status :func:`stop` gives a solve stopped by a check (never returned)


def check_margins(p, g, x):
    """``(CHECKS,)`` margins, each positive exactly where its check holds at ``x``: the
    Routh-Hurwitz margin of A_G(x) (:func:`~trustuav.engine._linalg.hurwitz_margin`), then the
    command's distances inside its limits ``[u − lo, hi − u]`` (before saturation)."""
    h = hurwitz_margin(jax.jacfwd(lambda x: closed_loop(p, g, x))(x))
    u = control_law(g, x)
    return jnp.concatenate([h[None], u - p.u_lo, p.u_hi - u])


def _leave_or_fail(t, y, args, **kwargs):
    # the state margins and the checks still open (args[5], 0/1 each); real-valued for the root finder
    p, g, x_lo, x_hi, open_ = args[0], args[1], args[3], args[4], args[5]
    m = jnp.minimum(
        jnp.min(margins(p, y[:4], x_lo, x_hi)),
        jnp.min(jnp.where(open_ > 0, check_margins(p, g, y[:4]), jnp.inf)),
    )
    return jnp.where(jnp.all(jnp.isfinite(y)), m, -1.0)


def _flight(p, g, y0, t0, t1, ts, rtol, atol, x_lo, x_hi, saturate, checks=None, *, solver, max_steps):
    """One segment; ``checks`` (:data:`CHECKS`,) 0/1: the checks of :func:`check_margins` to
    decide between the samples (``None``: none; the flight is then one solve)."""
    if checks is not None:
        return _checked_flight(
            p, g, y0, t0, t1, ts, rtol, atol, x_lo, x_hi, saturate, checks, solver=solver, max_steps=max_steps
        )
    # ``ts=None``: only the end (or the stop) is kept, which spares the solver its search
    # for output times in every step.
    sol = diffrax.diffeqsolve(
        diffrax.ODETerm(_rhs),
        SOLVERS[solver](),
        t0,
        t1,
        None,
        y0,
        args=(p, g, saturate, x_lo, x_hi),
        saveat=diffrax.SaveAt(t1=True) if ts is None else diffrax.SaveAt(ts=ts, t1=True),
        stepsize_controller=diffrax.PIDController(rtol=rtol, atol=atol),
        event=diffrax.Event(_leave, root_finder=optx.Newton(rtol=1e-10, atol=1e-12)),
        max_steps=max_steps,
        adjoint=diffrax.ForwardMode(),
        throw=False,
    )
    t_stop, y_stop, status, bound = stop(sol, lambda x: margins(p, x, x_lo, x_hi))
    return Flight(sol.ts[:-1], sol.ys[:-1], status, bound, t_stop, y_stop, jnp.full(CHECKS, jnp.inf))


def _checked_flight(p, g, y0, t0, t1, ts, rtol, atol, x_lo, x_hi, saturate, checks, *, solver, max_steps):
    """A segment whose checks are decided at every solver step, not only at the samples: each
    open check's margin is an event, located by root finding where it crosses zero; the
    crossing is recorded and the flight goes on from there with that check closed, so the
    samples, the stop and the end are those of one uninterrupted flight. A check failing at
    ``t0`` is recorded at ``t0``. Once an input limit fails the other inputs close too, and once
    the Jacobian test fails every check closes (the verdict needs no more): at most three solves.
    An excursion that begins and ends inside one solver step is not seen."""
    n = CHECKS
    want = checks > 0
    m0 = check_margins(p, g, y0[:4])
    bad0 = want & ~(m0 > 0)
    t_first = jnp.where(bad0, t0, jnp.inf)

    def still_open(t_first):
        # a failed input closes every input; a failed Jacobian test closes everything
        inputs_open = ~jnp.isfinite(t_first[1:]).any()
        hurwitz_open = ~jnp.isfinite(t_first[0])
        inputs = jnp.concatenate([jnp.ones(1, bool), jnp.full(n - 1, inputs_open)])
        return want & ~jnp.isfinite(t_first) & hurwitz_open & inputs

    def solve(c):
        t_c, y_c, ts_out, ys_out, t_first, _, _, _, _, go, k = c
        open_ = still_open(t_first)
        # Under vmap every member runs every solve. A member that is done flies a stand-in, the
        # last thousandth of the segment from its start y0, and its results are not kept: a
        # solve over an empty interval costs a batch as much as several whole flights.
        t_a = jnp.where(go, t_c, t1 - 1e-3 * (t1 - t0))
        sol = diffrax.diffeqsolve(
            diffrax.ODETerm(_rhs),
            SOLVERS[solver](),
            t_a,
            t1,
            None,
            jnp.where(go, y_c, y0),
            args=(p, g, saturate, x_lo, x_hi, open_.astype(y_c.dtype)),
            saveat=diffrax.SaveAt(ts=jnp.clip(ts, t_a, t1), t1=True),
            stepsize_controller=diffrax.PIDController(rtol=rtol, atol=atol),
            # bisection, not Newton: the event is a minimum of margins, with kinks where the
            # smallest changes and tangencies where a command touches its limit and turns back;
            # Newton fails on those (a root-find failure would read as a failed flight)
            event=diffrax.Event(_leave_or_fail, root_finder=optx.Bisection(rtol=1e-10, atol=1e-12)),
            max_steps=max_steps,
            adjoint=diffrax.ForwardMode(),
            throw=False,
        )
        at = lambda x: jnp.concatenate(  # noqa: E731
            [margins(p, x, x_lo, x_hi), jnp.where(open_, check_margins(p, g, x), jnp.inf)]
        )
        t_stop, y_stop, status, bound = stop(sol, at, beyond=_LATCH)
        failed = (status == _LATCH) & (jnp.arange(n) == bound - STATE_MARGINS)
        mine = ts >= t_c  # the rows this solve flew; a failed check's row is flown again next
        ts_out = jnp.where(mine, sol.ts[:-1], ts_out)
        ys_out = jnp.where(mine[:, None], sol.ys[:-1], ys_out)
        again = (status == _LATCH) & (t_stop < t1)
        t_first = jnp.where(failed, t_stop, t_first)
        status = jnp.where(status == _LATCH, Status.OK, status)
        bound = jnp.where(status == Status.OK, -1, bound)
        new = (t_stop, y_stop, ts_out, ys_out, t_first, status, bound, t_stop, y_stop, again, k + 1)
        return jax.tree.map(lambda a, b: jnp.where(go, a, b), new, c)

    init = (t0, y0, ts, jnp.full((ts.shape[0], y0.shape[0]), jnp.inf), t_first,
            Status.OK, -1, t0, y0, True, 0)  # fmt: skip
    init = jax.tree.map(jnp.asarray, init)
    # each solve but the last closes a check: three at most (the counter only guards); the loop
    # ends as soon as no member of a batch has a solve left
    c = jax.lax.while_loop(lambda c: c[-2] & (c[-1] < 3), solve, init)
    _, _, ts_out, ys_out, t_first, status, bound, t_stop, y_stop, _, _ = c
    return Flight(ts_out, ys_out, status, bound, t_stop, y_stop, t_first)


STATE_MARGINS = 12
"""How many margins :func:`~trustuav.engine._dynamics.margins` gives (4 envelope, 8 bounds)."""


def stop(sol, margins_at, beyond=None):
    """Where a diffrax solve (``SaveAt(ts=…, t1=True)``, an event on ``min(margins_at(x))``)
    ended and why: ``(t_stop, y_stop, status, bound)``, ``bound`` the index of the margin that
    stopped it (−1 when none). A margin past the :data:`STATE_MARGINS` state margins stops
    with status ``beyond`` (the supervisor's input limits)."""
    # After an event diffrax writes the stopping point into the next output slot and fills
    # the rest (and the t1 slot) with inf: the stop is the last finite row.
    fin = jnp.isfinite(sol.ts) & jnp.all(jnp.isfinite(sol.ys), axis=1)
    last = jnp.where(fin.any(), sol.ts.shape[0] - 1 - jnp.argmax(fin[::-1]), sol.ts.shape[0] - 1)
    t_stop, y_stop = sol.ts[last], sol.ys[last]
    ok = sol.result == diffrax.RESULTS.successful
    event = sol.result == diffrax.RESULTS.event_occurred
    steps = sol.result == diffrax.RESULTS.max_steps_reached
    # At the stop a margin is (numerically) zero (without a root finder, just past zero); a
    # state that went non-finite has no row that is both finite and outside, so its smallest
    # margin stays positive.
    mg = margins_at(y_stop[:4])
    k = jnp.argmin(mg)
    at_bound = mg[k] < 1e-6 * (1.0 + jnp.abs(y_stop[:4]).max())
    kind = jnp.where(k < 4, k + 1, Status.USER_BOUND)
    if beyond is not None:
        kind = jnp.where(k < STATE_MARGINS, kind, beyond)
    on_event = jnp.where(at_bound, kind, Status.NONFINITE)
    status = jnp.where(
        ok, Status.OK, jnp.where(event, on_event, jnp.where(steps, Status.STEP_LIMIT, Status.SOLVER_FAILED))
    )
    bound = jnp.where(event & at_bound, k, -1)
    return t_stop, y_stop, status, bound


def _flight_batch(
    p, g, y0, t0, t1, ts, rtol, atol, x_lo, x_hi, saturate, *, solver="tsit5", max_steps=200_000
):
    """Fly a batch of segments. Every argument has a leading batch axis B:

    p : AircraftParams; g : Gains; y0 : (B, 6); t0, t1 : (B,); ts : (B, N) output times in
    [t0, t1], non-decreasing (pad with t1); rtol, atol : (B,); x_lo, x_hi : (B, 4) state
    bounds (±inf for none); saturate : (B,) 0 or 1. Returns a :class:`Flight` batch.
    """
    one = partial(_flight, solver=solver, max_steps=max_steps)
    return batch_map(one, p, g, y0, t0, t1, ts, rtol, atol, x_lo, x_hi, saturate)


def _checked_flight_batch(
    p, g, y0, t0, t1, ts, rtol, atol, x_lo, x_hi, saturate, checks, *, solver="tsit5", max_steps=200_000
):
    """:func:`_flight_batch` with ``checks`` (B, :data:`CHECKS`) 0/1 decided between the
    samples (``Flight.t_first``)."""
    one = partial(_flight, solver=solver, max_steps=max_steps)
    return batch_map(one, p, g, y0, t0, t1, ts, rtol, atol, x_lo, x_hi, saturate, checks)


class Evaluation(NamedTuple):
    """Paper eqs. 13-18 at one state: A_G(x), σmax(E), V_K, V̇_K, ‖f‖ and the command. The
    eigenvalues of A_G(x) are the caller's, from ``jacobian``: along a flight only the largest
    real part matters, and that needs few solves (:mod:`trustuav.engine._linalg`)."""

    jacobian: object
    sigma_max: object
    V_K: object
    V_K_dot: object
    f_norm: object
    command: object


def evaluate(p, g, x, *, sigma: bool = True):
    """The monitoring terms at one state ``x`` under controller ``g`` (paper eqs. 13-18);
    ``sigma=False`` leaves σmax out (``None``).

    ``A_G(x) = ∂f_G/∂x`` comes from ``jax.jacfwd``: it holds the ∂b/∂x·u terms and −b(x)·G.
    ``E = A_G − A0``; ``V_K = ½ fᵀPf``; ``V̇_K = ½ fᵀ(A_GᵀP + P A_G) f``.
    """

    def f(x):
        return closed_loop(p, g, x)

    fx = f(x)
    J = jax.jacfwd(f)(x)
    sig = sigma_max(J - g.A0) if sigma else None
    V = 0.5 * fx @ g.P @ fx
    V_dot = 0.5 * fx @ (J.T @ g.P + g.P @ J) @ fx
    return Evaluation(J, sig, V, V_dot, jnp.linalg.norm(fx), control_law(g, x))


def _evaluate_batch(p, g, X, *, sigma=True):
    """:func:`evaluate` over ``X`` (B, N, 4) with ``p``, ``g`` batched along B. ``sigma=False``
    leaves σmax out (``None``; :func:`_sigma_batch` gives it from the Jacobians): it is most of
    the cost."""
    one = lambda p, g, X: jax.vmap(lambda x: evaluate(p, g, x, sigma=sigma))(X)  # noqa: E731
    return jax.vmap(one)(p, g, X)


def _eigenvalues_batch(J):
    """Eigenvalues of each of the square matrices ``J`` (B, n, n), one LAPACK call each."""
    return jax.vmap(eigvals)(J)


def _sigma_batch(E):
    """σmax of each of the matrices ``E`` (B, n, n), the error matrices A_G(x) − A0."""
    return jax.vmap(sigma_max)(E)


register_export_types(AircraftParams, Gains, Flight, Evaluation)
flight_batch = kernel(_flight_batch, "flight_batch", static=("solver", "max_steps"))
checked_flight_batch = kernel(_checked_flight_batch, "checked_flight_batch", static=("solver", "max_steps"))
evaluate_batch = kernel(_evaluate_batch, "evaluate_batch", static=("sigma",))
eigenvalues_batch = kernel(_eigenvalues_batch, "eigenvalues_batch")
sigma_batch = kernel(_sigma_batch, "sigma_batch")
