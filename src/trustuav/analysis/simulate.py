"""Closed-loop simulation of the nonlinear aircraft (paper eq. 9), with controller switching.

The closed loop under a controller G is

    ẋ = f(x, u_ref − G (x − x_ref)),      Ẋ = V cos γ,  ḣ = V sin γ

integrated with diffrax (adaptive, float64). A *schedule* flies one controller, then
switches to the next at a decision time ``t_d`` (paper Definitions 2-3); the solver
restarts at each switch, from the state the previous controller left.

A run that leaves the model's envelope, goes non-finite or crosses a bound the user sets
stops there, and the :class:`Trajectory` says when and why instead of returning NaNs.
"""

from __future__ import annotations

import csv
import itertools
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .. import _checks as check
from .._numerics import ShortRepr, runs
from ..controllers.controller import Controller, controller_arg
from ..engine._limits import apply_limits
from ..errors import ArgumentError, SimulationError
from ..model.aircraft import Aircraft, aircraft_arg
from ..options import DEFAULT_SOLVER, SOLVERS, SolverOptions

__all__ = ["InputReport", "Trajectory", "simulate"]


# --------------------------------------------------------------------------- result
@dataclass(frozen=True)
class InputReport:
    """Inputs against their limits over a trajectory.

    Attributes
    ----------
    within_limits : bool
    worst_violation : float
        Largest distance outside a limit (0 when within).
    worst_input : str or None
        The input's name (``aircraft.input_names``: ``"CT"`` or ``"delta_e"`` on the paper's MAV).
    worst_time : float or None
        When the worst violation happened, s.
    saturated : bool
        Whether the simulation clipped the commands to the limits.
    """

    within_limits: bool
    worst_violation: float
    worst_input: str | None
    worst_time: float | None
    saturated: bool

    def to_dict(self) -> dict:
        return dict(self.__dict__)


@dataclass(frozen=True, eq=False, repr=False)
class Trajectory(ShortRepr):
    """A simulated flight (python-control's ``TimeResponseData``, with flight data).

    Attributes
    ----------
    time : ndarray, shape (N,)
        Output times, s. A switch time appears twice: the parent's last sample and the
        child's first, so that the jump in the inputs shows.
    states : ndarray, shape (N, 4)
        ``[V, alpha, theta, q]``.
    inputs : ndarray, shape (N, 2)
        ``[CT, delta_e]`` as applied (after saturation, when saturation is on).
    commands : ndarray, shape (N, 2)
        ``u_ref − G (x − x_ref)`` before saturation.
    position : ndarray, shape (N, 2)
        ``[X, h]``, downrange and altitude (up), m.
    active : tuple of str, length N
        Name of the controller flying at each sample.
    switch_times : tuple of float
        Decision points where a switch happened.
    completed : bool
        True when the run reached ``t_final``.
    message : str
        Why the run ended.
    input_report : InputReport
    controllers : dict of str to Controller
    aircraft : Aircraft
    status : int
        The engine's :class:`~trustuav.engine.Status` code of the last segment flown.
    """

    time: np.ndarray
    states: np.ndarray
    inputs: np.ndarray
    commands: np.ndarray
    position: np.ndarray
    active: tuple[str, ...]
    switch_times: tuple[float, ...]
    completed: bool
    message: str
    input_report: InputReport
    controllers: dict = field(repr=False)
    aircraft: Aircraft = field(repr=False)
    status: int = 0

    # ---- convenient views
    @property
    def t_end(self) -> float:
        return float(self.time[-1])

    @property
    def X(self) -> np.ndarray:
        return self.position[:, 0]

    @property
    def h(self) -> np.ndarray:
        return self.position[:, 1]

    @property
    def gamma(self) -> np.ndarray:
        """Flight-path angle θ − α, rad."""
        return self.states[:, 2] - self.states[:, 1]

    def segment(self, name: str) -> slice:
        """Index range of the first stretch flown by controller ``name``.

        Raises
        ------
        ArgumentError
            When ``name`` is not a string, or names no controller active in this trajectory
            (an error that is a ``KeyError`` too, listing the names).
        """
        check.text(name, "name")
        found = self._runs(name)
        if not found:
            names = ", ".join(repr(n) for n in dict.fromkeys(self.active))
            raise check.NotFound(
                f"controller {name!r} is not active in this trajectory; "
                f"{check.name('name')} must be one of {names}",
                check.name("name"),
            )
        return found[0]

    def sample(self, times: Sequence[float]) -> Trajectory:
        """The samples at ``times`` (a 1-D array of finite times, each an output time; pass them to
        :func:`simulate` as ``timepts``). At a switch time the child's sample is taken.

        Raises
        ------
        SimulationError
            When ``times`` is not a 1-D array of finite numbers (also an ArgumentError naming
            it), or one of them is not an output time.
        """
        try:
            times = check.array(times, "times", (None,), what="a 1-D array of times")
            check.bounded(times.size, "times", check.MAX_SAMPLES, "times")
        except ArgumentError as e:
            raise check.as_error(SimulationError, e) from None
        idx = []
        for t in times.tolist():
            hits = np.nonzero(np.isclose(self.time, t, rtol=0, atol=1e-9))[0]
            if hits.size == 0:
                raise SimulationError(
                    f"t = {t} s is not an output time of this trajectory"
                    + (f" (it ended at {self.t_end:.4g} s)" if t > self.t_end else "")
                )
            idx.append(int(hits[-1]))
        idx = np.asarray(idx, dtype=int)
        return Trajectory(
            self.time[idx],
            self.states[idx],
            self.inputs[idx],
            self.commands[idx],
            self.position[idx],
            tuple(self.active[i] for i in idx),
            self.switch_times,
            self.completed,
            self.message,
            self.input_report,
            self.controllers,
            self.aircraft,
            self.status,
        )

    def to_dict(self) -> dict:
        """JSON-ready: ``t, x, u, X, h, active`` plus the run's status."""
        return {
            "t": self.time.tolist(),
            "x": self.states.tolist(),
            "u": self.inputs.tolist(),
            "X": self.X.tolist(),
            "h": self.h.tolist(),
            "active": list(self.active),
            "completed": self.completed,
            "message": self.message,
            "switch_times": list(self.switch_times),
            "inputs_within_limits": self.input_report.within_limits,
            "input_report": self.input_report.to_dict(),
        }

    def to_csv(self, path: str | Path, *, overwrite: bool = False) -> Path:
        """Write one row per sample: t, states, inputs, X, h, active controller.

        Refuses to overwrite an existing file unless ``overwrite=True``; the file appears
        whole or not at all (written to a temporary file, then renamed).
        """
        import os

        from .._io import atomic_path, check_output

        if not isinstance(path, (str, os.PathLike)):
            raise check.wrong("path", "the path of a CSV file (a str or a Path)", path)
        overwrite = check.flag(overwrite, "overwrite")
        p = check_output(path, overwrite=overwrite, arg="path")
        with atomic_path(p, overwrite=overwrite) as tmp:
            write_csv(tmp, self.time, self.states, self.inputs, self.position, self.active, self.aircraft)
        return p

    def plot(self, fig=None):
        """States, inputs and flight path against time, the active controller coloured
        (:func:`trustuav.analysis.figures.trajectory_figure`), into ``fig`` when given (a
        matplotlib ``Figure`` or ``SubFigure``), else a new one. Returns the ``Figure``."""
        if fig is not None:
            from matplotlib.figure import FigureBase

            check.instance(fig, "fig", FigureBase, "None or a matplotlib Figure")
        from .figures import trajectory_figure

        return trajectory_figure(self, fig)

    def _runs(self, name: str) -> list[slice]:
        return runs(np.array([a == name for a in self.active]))


CSV_COLUMNS = (
    "t_s",
    "V_mps",
    "alpha_rad",
    "theta_rad",
    "q_radps",
    "CT",
    "delta_e_rad",
    "X_m",
    "h_m",
    "active",
)
"""The trajectory CSV format: one row per sample, SI units in the column names (the paper's
MAV; another structure's inputs take its names: :func:`csv_columns`)."""


def csv_columns(aircraft: Aircraft | None = None) -> tuple:
    """:data:`CSV_COLUMNS` with ``aircraft``'s input names, each with its unit (``delta_t``,
    ``delta_e_rad`` on the Aerosonde)."""
    if aircraft is None:
        return CSV_COLUMNS
    names = tuple(
        n if u in ("-", "") else f"{n}_{u}" for n, u in zip(aircraft.input_names, aircraft.model.input_units)
    )
    return (*CSV_COLUMNS[:5], *names, *CSV_COLUMNS[7:])


def write_csv(path: Path, time, states, inputs, position, active, aircraft: Aircraft | None = None) -> None:
    """Write a flight in the trajectory CSV format (:func:`csv_columns`), numbers exact."""
    with Path(path).open("w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh)
        w.writerow(csv_columns(aircraft))
        for i in range(len(time)):
            w.writerow(
                [repr(float(time[i]))]
                + [repr(float(v)) for v in states[i]]
                + [repr(float(v)) for v in inputs[i]]
                + [repr(float(v)) for v in position[i]]
                + [active[i]]
            )


# --------------------------------------------------------------------------- solver


def simulate(
    aircraft: Aircraft,
    controller: Controller,
    x0,
    t_final: float,
    *,
    switches: Sequence[tuple[Controller, float]] = (),
    t0: float = 0.0,
    timepts=None,
    dt: float = 0.01,
    extra_times=None,
    rtol: float = DEFAULT_SOLVER.rtol,
    atol: float = DEFAULT_SOLVER.atol,
    saturate: bool = False,
    state_bounds: tuple | None = None,
    position0=(0.0, 0.0),
    solver: str = DEFAULT_SOLVER.solver,
    max_steps: int = DEFAULT_SOLVER.max_steps,
) -> Trajectory:
    """Fly the nonlinear closed loop from ``x0``, switching controllers at decision points.

    Parameters
    ----------
    aircraft : Aircraft
    controller : Controller
        The controller flying from ``t0`` (the parent).
    x0 : array_like, shape (4,)
        Initial ``[V, alpha, theta, q]``.
    t_final : float
        End time, s.
    switches : sequence of (Controller, float)
        ``(child, t_d)`` pairs in increasing ``t_d``; at each ``t_d`` the child takes over.
    t0 : float
        Start time, s.
    timepts : array_like, optional
        Output times; defaults to a grid of step ``dt``. Switch times are always added.
    dt : float
        Output spacing when ``timepts`` is not given, s.
    extra_times : array_like, optional
        Times that must be samples too (added to the grid), s.
    rtol, atol : float
        Tolerances of diffrax's PID step-size controller.
    saturate : bool
        Clip the commanded inputs to the aircraft's limits. Without it, commands outside
        the limits are flown as they are, and flagged in ``input_report``.
    state_bounds : (array_like, array_like), optional
        Lower and upper bounds on ``[V, alpha, theta, q]`` (use ±inf for none); the run
        stops when one is crossed. The aircraft's envelope always applies.
    position0 : (float, float)
        Initial ``[X, h]``, m.
    solver : {"tsit5", "dopri5", "dopri8"}
    max_steps : int
        Step budget per segment.

    Returns
    -------
    Trajectory
    """
    try:  # every argument, named in any error, before any work
        x0, t0, t_final, dt, grid, x_lo, x_hi = _check_flight(
            aircraft, controller, x0, t_final, switches, t0, timepts, dt, extra_times, rtol, atol,
            saturate, state_bounds, position0, solver, max_steps,
        )  # fmt: skip
    except ArgumentError as e:
        raise check.as_error(SimulationError, e) from None
    why = aircraft.envelope_violation(x0)
    if why is not None:
        raise SimulationError(
            f"initial condition x0 = {x0.tolist()} is outside the envelope: {why}; give an initial state "
            "inside it"
        )
    schedule = [(controller, t0)] + [(c, float(t)) for c, t in switches]
    for (_, ta), (c, tb) in itertools.pairwise(schedule):
        if not ta < tb:
            raise SimulationError(f"switch to {c.name} at t = {tb} s is not after the previous one ({ta} s)")
    if schedule[-1][1] >= t_final:
        raise SimulationError(f"switch at t = {schedule[-1][1]} s is not before t_final = {t_final} s")
    for c, _ in schedule:
        if c.aircraft != aircraft:
            raise SimulationError(
                f"controller {c.name} was designed on aircraft {c.aircraft.name!r}, not {aircraft.name!r}"
            )
    if np.any(x0 < x_lo) or np.any(x0 > x_hi):
        raise SimulationError(f"x0 = {x0.tolist()} is outside the state bounds set for this run")
    grid = grid[(grid >= t0) & (grid <= t_final)]

    y = np.concatenate([x0, np.asarray(position0, dtype=float)])
    opts = dict(options=SolverOptions(solver, rtol, atol, max_steps), x_lo=x_lo, x_hi=x_hi, saturate=saturate)
    pieces, completed, message, status = fly_schedule(aircraft, schedule, y, float(t_final), grid, **opts)
    return assemble(aircraft, pieces, saturate, completed, message, status, [t for _, t in schedule[1:]])


def _check_flight(
    aircraft, controller, x0, t_final, switches, t0, timepts, dt, extra_times, rtol, atol, saturate,
    state_bounds, position0, solver, max_steps,
):  # fmt: skip
    """:func:`simulate`'s arguments, checked and converted: ``x0, t0, t_final, dt``, the output
    grid (before clipping to ``[t0, t_final]``) and the state bounds."""
    aircraft_arg(aircraft)
    controller_arg(controller)
    x0 = check.state_arg(x0, "x0")
    t0 = check.real(t0, "t0")
    t_final = check.real(t_final, "t_final")
    if not t_final > t0:
        raise ArgumentError(
            f"{check.name('t_final')} ({t_final:g} s) must be after {check.name('t0')} ({t0:g} s)",
            check.name("t_final"),
        )
    if isinstance(switches, (str, bytes, Mapping)) or not isinstance(switches, Sequence):
        raise check.wrong("switches", "a sequence of (Controller, t_d) pairs", switches)
    for i, sw in enumerate(switches):
        if not (isinstance(sw, Sequence) and not isinstance(sw, str) and len(sw) == 2):
            raise check.wrong(f"switches[{i}]", "a (Controller, t_d) pair", sw)
        controller_arg(sw[0], f"switches[{i}][0]")
        check.real(sw[1], f"switches[{i}][1] (the switch time)")
    dt, grid = _output_grid(t0, t_final, timepts, dt, extra_times)
    _check_solver(rtol, atol, saturate, solver, max_steps)
    x_lo, x_hi = np.full(4, -np.inf), np.full(4, np.inf)
    if state_bounds is not None:
        if (
            isinstance(state_bounds, (str, bytes))
            or not isinstance(state_bounds, Sequence)
            or len(state_bounds) != 2
        ):
            raise check.wrong("state_bounds", "a pair (lower, upper) of 4-vectors", state_bounds)
        x_lo = check.array(state_bounds[0], "state_bounds[0]", (4,), what="4 lower bounds", allow_inf=True)
        x_hi = check.array(state_bounds[1], "state_bounds[1]", (4,), what="4 upper bounds", allow_inf=True)
        if not np.all(x_lo < x_hi):
            raise ArgumentError(
                f"{check.name('state_bounds')} must have each lower bound below its upper bound, "
                f"got {x_lo.tolist()} and {x_hi.tolist()}",
                check.name("state_bounds"),
            )
    check.array(position0, "position0", (2,), what="[X, h], 2 numbers,")
    return x0, t0, t_final, dt, grid, x_lo, x_hi


def _output_grid(t0: float, t_final: float, timepts, dt, extra_times=None) -> tuple[float, np.ndarray]:
    """``dt`` and the output times: ``timepts``, or a grid of step ``dt`` over ``[t0, t_final]``,
    with ``extra_times`` added; at most MAX_SAMPLES of each."""
    if timepts is None:
        dt = check.positive(dt, "dt", " s")
        check.samples(
            (t_final - t0) / dt + 1,
            f"a flight of {t_final - t0:g} s at {check.name('dt')} = {dt:g} s",
            f"raise {check.name('dt')} or shorten the flight",
        )
        grid = np.arange(t0, t_final + 0.5 * dt, dt)
    else:
        grid = check.array(timepts, "timepts", (None,), what="a 1-D array of times")
        check.bounded(grid.size, "timepts", check.MAX_SAMPLES, "times")
    if extra_times is not None:
        extra = check.array(extra_times, "extra_times", (None,), what="a 1-D array of times")
        check.bounded(extra.size, "extra_times", check.MAX_SAMPLES, "times")
        grid = np.union1d(grid, extra)
    return dt, grid


def _check_solver(rtol, atol, saturate, solver, max_steps) -> None:
    check.positive(rtol, "rtol")
    check.positive(atol, "atol")
    check.flag(saturate, "saturate")
    check.choice(solver, "solver", SOLVERS)
    check.integer(max_steps, "max_steps", lo=1, hi=check.MAX_STEPS)


def simulate_many(
    aircraft: Aircraft,
    controllers: Sequence[Controller],
    x0s,
    t_final: float,
    *,
    timepts=None,
    dt: float = 0.01,
    rtol: float = DEFAULT_SOLVER.rtol,
    atol: float = DEFAULT_SOLVER.atol,
    saturate: bool = False,
    solver: str = DEFAULT_SOLVER.solver,
    max_steps: int = DEFAULT_SOLVER.max_steps,
) -> list[Trajectory]:
    """Fly each ``controllers[i]`` from ``x0s[i]`` over ``[0, t_final]``, all in one batch.

    The same flights as :func:`simulate` without switches, one engine call for the lot.

    Parameters
    ----------
    aircraft : Aircraft
    controllers : sequence of Controller
    x0s : array_like, shape (B, 4)
        One initial state per controller.
    t_final : float
        End time, s.
    timepts : array_like, optional
        Output times (default: a grid of step ``dt``).
    dt : float
        Output spacing when ``timepts`` is not given, s.
    rtol, atol : float
    saturate : bool
    solver : {"tsit5", "dopri5", "dopri8"}
    max_steps : int
    """
    try:  # every argument, named in any error, before any work
        aircraft_arg(aircraft)
        if isinstance(controllers, (str, bytes, Mapping)) or not isinstance(controllers, Sequence):
            raise check.wrong("controllers", "a sequence of Controllers", controllers)
        controllers = [controller_arg(c, f"controllers[{i}]") for i, c in enumerate(controllers)]
        check.bounded(len(controllers), "controllers", check.MAX_COUNT, "controllers")
        X0 = check.array(
            np.atleast_2d(x0s) if np.ndim(x0s) == 1 else x0s, "x0s", (len(controllers), 4),
            what="one row [V, alpha, theta, q] per controller",
        )  # fmt: skip
        for i, x in enumerate(X0):
            check.state_arg(x, f"x0s[{i}]")
        t_final = check.positive(t_final, "t_final", " s")
        dt, grid = _output_grid(0.0, t_final, timepts, dt)
        _check_solver(rtol, atol, saturate, solver, max_steps)
    except ArgumentError as e:
        raise check.as_error(SimulationError, e) from None
    for c, x in zip(controllers, X0):
        if c.aircraft != aircraft:
            raise SimulationError(
                f"controller {c.name} was designed on another aircraft than {aircraft.name!r}"
            )
        why = aircraft.envelope_violation(x)
        if why is not None:
            raise SimulationError(
                f"initial condition {x.tolist()} is outside the envelope: {why}; give an initial state "
                "inside it"
            )
    g = _segment_grid(grid, 0.0, float(t_final))
    opts = dict(options=SolverOptions(solver, rtol, atol, max_steps), saturate=saturate)
    opts.update(x_lo=np.full(4, -np.inf), x_hi=np.full(4, np.inf))
    items = [(c, np.r_[x, 0.0, 0.0], 0.0, float(t_final), g) for c, x in zip(controllers, X0)]
    out = []
    for (c, *_), (seg_t, seg_y, status, message) in zip(items, fly_segments(aircraft, items, **opts)):
        ok = int(status) == 0
        msg = f"reached t_final = {t_final} s" if ok else message
        out.append(assemble(aircraft, [(c, seg_t, seg_y)], saturate, ok, msg, status, []))
    return out


def fly_schedule(aircraft: Aircraft, schedule, y0, t_final: float, grid, **opts):
    """Fly ``schedule`` (``[(controller, t_start), ...]``) from ``y0`` = ``[x, X, h]`` to
    ``t_final``, one engine segment per controller, sampled on ``grid``. Returns
    ``(pieces, completed, message, status)`` with ``pieces`` a list of
    ``(controller, times, [x, X, h] rows)``; the run stops at the first segment that stops."""
    from ..engine._status import Status

    bounds = [t for _, t in schedule[1:]] + [float(t_final)]
    pieces, y = [], np.asarray(y0, float)
    for (c, ta), tb in zip(schedule, bounds):
        (seg,) = fly_segments(aircraft, [(c, y, ta, tb, _segment_grid(grid, ta, tb))], **opts)
        seg_t, seg_y, status, message = seg
        pieces.append((c, seg_t, seg_y))
        if status != Status.OK:
            return pieces, False, message, status
        y = seg_y[-1]
    return pieces, True, f"reached t_final = {t_final} s", Status.OK


def _segment_grid(grid, ta: float, tb: float) -> np.ndarray:
    """The output times of a segment [ta, tb]: its ends and the grid points between them."""
    return np.concatenate([[ta], grid[(grid > ta) & (grid < tb)], [tb]])


def fly_segments(aircraft: Aircraft, items, *, options: SolverOptions, x_lo, x_hi, saturate, checks=None):
    """Fly single-controller segments as one batch: ``items`` is a list of ``(controller, y0,
    t_start, t_end, output_times)``, flown with the solver ``options``. Returns, per item,
    ``(times, rows, status, message)`` with the samples past a stop removed and the message
    naming why it stopped. ``checks`` (:data:`~trustuav.engine._kernel.CHECKS`,) 0/1, for
    every item: those checks are decided between the samples too, and each tuple gains a fifth
    member, ``Flight.t_first``."""
    from ..engine._api import broadcast, capacity, run_chunked, stack
    from ..engine._kernel import checked_flight_batch, flight_batch
    from ..engine._status import Status

    B = len(items)
    cap = capacity(max(len(it[4]) for it in items))
    ts = np.empty((B, cap))
    for i, it in enumerate(items):
        n = len(it[4])
        ts[i, :n], ts[i, n:] = it[4], it[3]
    full = lambda v: np.full(B, float(v))  # noqa: E731
    args = (
        broadcast(aircraft.params, B),
        stack([it[0].gains for it in items]),
        np.stack([np.asarray(it[1], float) for it in items]),
        np.array([it[2] for it in items], float),
        np.array([it[3] for it in items], float),
        ts,
        full(options.rtol),
        full(options.atol),
        np.broadcast_to(np.asarray(x_lo, float), (B, 4)),
        np.broadcast_to(np.asarray(x_hi, float), (B, 4)),
        full(saturate),
    )
    if checks is not None:
        args = (*args, np.broadcast_to(np.asarray(checks, float), (B, len(checks))))
    program = flight_batch if checks is None else checked_flight_batch
    fl = run_chunked(program, args, B, solver=options.solver, max_steps=int(options.max_steps))
    out = []
    for i, (c, _, ta, _, grid) in enumerate(items):
        seg_t, seg_y = fl.ts[i, : len(grid)], fl.ys[i, : len(grid)]
        keep = np.isfinite(seg_t) & np.all(np.isfinite(seg_y), axis=1)
        seg_t, seg_y = seg_t[keep], seg_y[keep]
        status = Status(int(fl.status[i]))
        message = ""
        last = float(seg_t[-1]) if seg_t.size else ta
        if status in (Status.STEP_LIMIT, Status.SOLVER_FAILED):
            message = (
                f"under {c.name} the solver's step budget of {options.max_steps} steps per segment ran out "
                f"at t = {last:.4g} s; raise max_steps or loosen rtol/atol"
                if status == Status.STEP_LIMIT
                else f"under {c.name} the solver stopped at t = {last:.4g} s (the step size collapsed): "
                "the closed loop is probably diverging"
            )
        elif status != Status.OK:
            x_end = seg_y[-1, :4] if seg_t.size else fl.y_stop[i, :4]
            message = f"under {c.name} at t = {last:.4g} s: " + aircraft.stop_reason(
                status, int(fl.bound[i]), x_end, x_lo, x_hi
            )
        out.append((seg_t, seg_y, status, message) + (() if checks is None else (np.asarray(fl.t_first[i]),)))
    return out


def assemble(aircraft: Aircraft, pieces, saturate: bool, completed: bool, message: str, status, switch_times):
    """A :class:`Trajectory` from flown ``pieces`` ``[(controller, times, rows), ...]``: the
    commands from the one control law, the applied inputs and the input report."""
    time = np.concatenate([t for _, t, _ in pieces])
    Y = np.vstack([y for _, _, y in pieces])
    states = Y[:, :4]
    active = sum(((c.name,) * t.size for c, t, _ in pieces), ())
    gains = {c.name: c for c, _, _ in pieces}
    commands = np.vstack([c._control(y[:, :4]).reshape(-1, 2) for c, _, y in pieces])
    applied = apply_limits(commands, aircraft.u_lower, aircraft.u_upper, bool(saturate))
    viol = aircraft.input_violation(commands)
    worst = float(viol.max()) if viol.size else 0.0
    if worst > 0:
        i, j = np.unravel_index(np.argmax(viol), viol.shape)
        report = InputReport(False, worst, aircraft.input_names[j], float(time[i]), bool(saturate))
    else:
        report = InputReport(True, 0.0, None, None, bool(saturate))
    return Trajectory(
        time=time,
        states=states,
        inputs=applied,
        commands=commands,
        position=Y[:, 4:6],
        active=active,
        switch_times=tuple(t for t in switch_times if t <= time[-1]),
        completed=completed,
        message=message,
        input_report=report,
        controllers=gains,
        aircraft=aircraft,
        status=int(status),
    )


def closed_loop_vector_field(aircraft: Aircraft, controller: Controller, *, saturate: bool = False):
    """``(t, y) -> ẏ`` of the closed loop on ``[V, alpha, theta, q, X, h]``, the kernel's own
    right-hand side jitted, for use with other integrators (scipy's ``solve_ivp`` in the tests)."""
    from ..engine._config import jax_module
    from ..engine._kernel import _rhs

    jax = jax_module()
    f = jax.jit(_rhs)
    args = (aircraft.params, controller.gains, float(saturate))
    return lambda t, y: np.asarray(f(t, np.asarray(y, float), args))
