"""Argument checks for the public functions: a wrong type, shape or value is an
:class:`~trustuav.errors.ArgumentError` that names the argument, never an AttributeError,
an IndexError or a NaN further down.

The command line and the library spell arguments differently (``--t-final`` against
``t_final``, ``--force`` against ``overwrite=True``). Messages name an argument through
:func:`name` and a fix through :func:`fix`; the command line runs the library inside
:func:`cli_flags`, which maps each argument to its flag, so that one check speaks the
caller's language.

Each ``check_*`` function takes the arguments of the public function of the same name and
returns nothing; it raises on the first bad argument.
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Mapping, Sequence
from contextlib import contextmanager
from contextvars import ContextVar

import numpy as np

from .errors import ArgumentError

__all__ = [
    "MAX_COUNT",
    "MAX_SAMPLES",
    "MAX_STEPS",
    "array",
    "check_auxiliary_equilibrium",
    "check_linearize",
    "check_monitor",
    "check_simulate",
    "check_transcription",
    "check_trim",
    "check_verify_switch",
    "choice",
    "cli_flags",
    "fix",
    "flag",
    "integer",
    "name",
    "nonnegative",
    "positive",
    "real",
    "samples",
    "setting",
    "text",
]

MAX_SAMPLES = 200_000
"""Most output samples one flight may return (memory, and a JSON a person can read)."""

MAX_COUNT = 1000
"""Most controllers one design call may draw."""

MAX_STEPS = 10_000_000
"""Largest step budget per flight segment."""

_FLAGS: ContextVar[Mapping[str, str] | None] = ContextVar("trustuav_cli_flags", default=None)


# --------------------------------------------------------------------------- spelling
@contextmanager
def cli_flags(flags: Mapping[str, str]) -> Iterator[None]:
    """Within this block, messages name arguments by their command-line flags."""
    token = _FLAGS.set(flags)
    try:
        yield
    finally:
        _FLAGS.reset(token)


def name(arg: str) -> str:
    """How the caller spells argument ``arg``: its flag under the command line, else ``arg``."""
    flags = _FLAGS.get()
    return flags.get(arg, arg) if flags else arg


def fix(arg: str, value: str = "True") -> str:
    """How the caller asks for ``arg = value``: ``--force`` on the command line,
    ``overwrite=True`` in Python."""
    flags = _FLAGS.get()
    if flags and arg in flags:
        return flags[arg]
    return f"{arg}={value}"


def setting(arg: str, value) -> str:
    """How the caller sets ``arg`` to ``value``: ``--t-final 13`` or ``t_final=13``."""
    flags = _FLAGS.get()
    if flags and arg in flags:
        return f"{flags[arg]} {value}"
    return f"{arg}={value}"


def _show(value) -> str:
    r = repr(value)
    if len(r) > 60:
        r = r[:57] + "..."
    return f"{type(value).__name__} {r}"


def _fail(arg: str, what: str, value) -> ArgumentError:
    return ArgumentError(f"{name(arg)} must be {what}, got {_show(value)}", name(arg))


# --------------------------------------------------------------------------- scalars
def _is_number(value) -> bool:
    if isinstance(value, (bool, np.bool_)):
        return False
    if isinstance(value, (int, float, np.integer, np.floating)):
        return True
    # 0-d arrays (numpy or jax) of a real dtype
    dtype = getattr(value, "dtype", None)
    return getattr(value, "ndim", None) == 0 and dtype is not None and np.dtype(dtype).kind in "iuf"


def real(value, arg: str, *, finite: bool = True) -> float:
    """A real number (not a bool, not a string), finite unless ``finite=False`` (never NaN)."""
    if not _is_number(value):
        raise _fail(arg, "a number", value)
    v = float(value)
    if math.isnan(v) or (finite and math.isinf(v)):
        raise ArgumentError(f"{name(arg)} must be a finite number, got {v}", name(arg))
    return v


def positive(value, arg: str, unit: str = "") -> float:
    """A finite number > 0."""
    v = real(value, arg)
    if not v > 0:
        raise ArgumentError(f"{name(arg)} must be positive, got {v:g}{unit}", name(arg))
    return v


def nonnegative(value, arg: str, unit: str = "") -> float:
    """A finite number >= 0."""
    v = real(value, arg)
    if not v >= 0:
        raise ArgumentError(f"{name(arg)} must be zero or positive, got {v:g}{unit}", name(arg))
    return v


def integer(value, arg: str, *, lo: int | None = None, hi: int | None = None) -> int:
    """An integer (not a bool, not a float) within ``[lo, hi]``."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)):
        raise _fail(arg, "an integer", value)
    v = int(value)
    if (lo is not None and v < lo) or (hi is not None and v > hi):
        if lo is not None and hi is not None:
            rng = f"between {lo} and {hi}"
        elif lo is not None:
            rng = f"at least {lo}"
        else:
            rng = f"at most {hi}"
        raise ArgumentError(f"{name(arg)} must be {rng}, got {v}", name(arg))
    return v


def flag(value, arg: str) -> bool:
    """A bool (numpy's too); 0, 1 and strings are not."""
    if not isinstance(value, (bool, np.bool_)):
        raise _fail(arg, "True or False", value)
    return bool(value)


def text(value, arg: str) -> str:
    if not isinstance(value, str):
        raise _fail(arg, "a string", value)
    return value


def choice(value, arg: str, options: Sequence[str]) -> str:
    if not isinstance(value, str) or value not in options:
        listed = ", ".join(repr(o) for o in options)
        raise ArgumentError(f"{name(arg)} must be one of {listed}, got {_show(value)}", name(arg))
    return value


def instance(value, arg: str, cls: type, what: str | None = None):
    if not isinstance(value, cls):
        raise _fail(arg, what or f"a {cls.__name__}", value)
    return value


# --------------------------------------------------------------------------- arrays
def array(value, arg: str, shape: tuple, *, what: str = "", allow_inf: bool = False) -> np.ndarray:
    """A real array of ``shape`` (``None`` for any length along an axis), never NaN, and
    finite unless ``allow_inf``."""
    if isinstance(value, (str, bytes)):
        raise _fail(arg, what or f"an array of shape {_shape_text(shape)}", value)
    try:
        a = np.asarray(value)
    except (ValueError, TypeError):
        raise _fail(arg, what or f"an array of shape {_shape_text(shape)}", value) from None
    if a.dtype.kind not in "iuf" or a.dtype.kind == "b":
        raise _fail(arg, (what or f"an array of shape {_shape_text(shape)}") + " of real numbers", value)
    a = a.astype(float)
    if a.ndim != len(shape) or any(s is not None and s != d for s, d in zip(shape, a.shape)):
        got = f"shape {a.shape}" if a.ndim else "a scalar"
        raise ArgumentError(
            f"{name(arg)} must be {what or 'an array'} of shape {_shape_text(shape)}, got {got}", name(arg)
        )
    if np.any(np.isnan(a)) or (not allow_inf and not np.all(np.isfinite(a))):
        bad = "NaN" if np.any(np.isnan(a)) else "inf"
        raise ArgumentError(f"{name(arg)} must hold finite numbers, got {bad} in {a.tolist()}", name(arg))
    return a


def _shape_text(shape: tuple) -> str:
    return (
        "(" + ", ".join("N" if s is None else str(s) for s in shape) + ("," if len(shape) == 1 else "") + ")"
    )


def state_arg(value, arg: str = "x0") -> np.ndarray:
    """``[V, alpha, theta, q]``: 4 finite numbers with V > 0 (the model divides by V)."""
    size = np.size(value) if not isinstance(value, (str, bytes)) else -1
    if size != 4 and np.asarray(value).dtype.kind in "iuf":
        raise ArgumentError(f"{name(arg)} must be [V, alpha, theta, q] (4 numbers), got {size}", name(arg))
    x = array(
        np.reshape(value, -1) if size == 4 else value, arg, (4,), what="[V, alpha, theta, q] (4 numbers)"
    )
    if not x[0] > 0:
        raise ArgumentError(
            f"{name(arg)}: the airspeed V = {x[0]:g} m/s must be positive (the model divides by V)",
            name(arg),
        )
    return x


def samples(n: float, what: str, fix: str) -> None:
    """Refuse a flight of more than :data:`MAX_SAMPLES` output samples: ``"{what} is N output
    samples, more than the M allowed; {fix}"``."""
    if not n <= MAX_SAMPLES:
        raise ArgumentError(f"{what} is {n:.4g} output samples, more than the {MAX_SAMPLES} allowed; {fix}")


# --------------------------------------------------------------------------- objects
def aircraft_arg(value, arg: str = "aircraft"):
    from .aircraft import Aircraft

    return instance(value, arg, Aircraft, "an Aircraft (trustuav.load_aircraft())")


def controller_arg(value, arg: str = "controller"):
    from .design import Controller

    return instance(value, arg, Controller, "a Controller (trustuav.paper_controllers(), lfc, lqr, ...)")


def linear_model_arg(value, arg: str = "model", *, optional: bool = True):
    from .linearize import LinearModel

    if value is None and optional:
        return None
    return instance(value, arg, LinearModel, "a LinearModel (trustuav.linearize()) or None")


# --------------------------------------------------------------------------- public functions
_AS: dict[type, type] = {}


def _as(domain: type, e: ArgumentError) -> ArgumentError:
    """``e`` as an error that is both an :class:`ArgumentError` and ``domain``'s."""
    cls = _AS.get(domain)
    if cls is None:
        cls = _AS[domain] = type(domain.__name__, (ArgumentError, domain), {"__module__": domain.__module__})
    return cls(str(e), e.argument)


def check_simulate(
    aircraft,
    controller,
    x0,
    t_final,
    *,
    switches=(),
    t0=0.0,
    timepts=None,
    dt=0.01,
    rtol=1e-9,
    atol=1e-11,
    saturate=False,
    state_bounds=None,
    position0=(0.0, 0.0),
    solver="tsit5",
    max_steps=200_000,
    **_other,
) -> None:
    """The arguments of :func:`trustuav.simulate` (call it with ``**locals()``); raises a
    :class:`~trustuav.errors.SimulationError` that is an :class:`ArgumentError` too. The
    order of the switches and the solver's name are left to :func:`~trustuav.simulate`."""
    from .errors import SimulationError

    try:
        _check_simulate(
            aircraft, controller, x0, t_final, switches, t0, timepts, dt, rtol, atol, saturate,
            state_bounds, position0, max_steps,
        )  # fmt: skip
    except ArgumentError as e:
        raise _as(SimulationError, e) from None


def _check_simulate(
    aircraft, controller, x0, t_final, switches, t0, timepts, dt, rtol, atol, saturate, state_bounds,
    position0, max_steps,
) -> None:  # fmt: skip
    aircraft_arg(aircraft)
    controller_arg(controller)
    state_arg(x0, "x0")
    t0 = real(t0, "t0")
    t_final = real(t_final, "t_final")
    if not t_final > t0:
        raise ArgumentError(
            f"{name('t_final')} ({t_final:g} s) must be after {name('t0')} ({t0:g} s)", name("t_final")
        )
    if isinstance(switches, (str, bytes, Mapping)) or not isinstance(switches, Sequence):
        raise _fail("switches", "a sequence of (Controller, t_d) pairs", switches)
    for i, sw in enumerate(switches):
        if not (isinstance(sw, Sequence) and not isinstance(sw, str) and len(sw) == 2):
            raise _fail(f"switches[{i}]", "a (Controller, t_d) pair", sw)
        controller_arg(sw[0], f"switches[{i}][0]")
        real(sw[1], f"switches[{i}][1] (the switch time)")
    if timepts is None:
        dt = positive(dt, "dt", " s")
        samples(
            (t_final - t0) / dt + 1,
            f"a flight of {t_final - t0:g} s at {name('dt')} = {dt:g} s",
            f"raise {name('dt')} or shorten the flight",
        )
    else:
        ts = array(timepts, "timepts", (None,), what="a 1-D array of times")
        if ts.size > MAX_SAMPLES:
            raise ArgumentError(
                f"{name('timepts')} has {ts.size} times, more than the {MAX_SAMPLES} allowed", name("timepts")
            )
    positive(rtol, "rtol")
    positive(atol, "atol")
    flag(saturate, "saturate")
    if state_bounds is not None:
        if isinstance(state_bounds, (str, bytes)) or len(state_bounds) != 2:
            raise _fail("state_bounds", "a pair (lower, upper) of 4-vectors", state_bounds)
        lo = array(state_bounds[0], "state_bounds[0]", (4,), what="4 lower bounds", allow_inf=True)
        hi = array(state_bounds[1], "state_bounds[1]", (4,), what="4 upper bounds", allow_inf=True)
        if not np.all(lo < hi):
            raise ArgumentError(
                f"{name('state_bounds')} must have each lower bound below its upper bound, "
                f"got {lo.tolist()} and {hi.tolist()}",
                name("state_bounds"),
            )
    array(position0, "position0", (2,), what="[X, h], 2 numbers,")
    integer(max_steps, "max_steps", lo=1, hi=MAX_STEPS)


def _policy(input_policy) -> None:
    choice(input_policy, "input_policy", ("check", "saturate", "ignore"))


def check_verify_switch(
    parent,
    child,
    x0,
    t_d,
    *,
    horizon=30.0,
    tol=1e-4,
    input_policy="check",
    dt=0.01,
    child_fcm=None,
    **_other,
) -> None:
    """The arguments of :func:`trustuav.verify_switch` (call it with ``**locals()``)."""
    controller_arg(parent, "parent")
    controller_arg(child, "child")
    state_arg(x0, "x0")
    t_d = positive(t_d, "t_d", " s")
    horizon = positive(horizon, "horizon", " s")
    positive(tol, "tol")
    _policy(input_policy)
    dt = positive(dt, "dt", " s")
    samples(
        (t_d + horizon) / dt + 1,
        f"{name('t_d')} + {name('horizon')} = {t_d + horizon:g} s at {name('dt')} = {dt:g} s",
        f"raise {name('dt')}, or shorten {name('t_d')} or {name('horizon')}",
    )
    if child_fcm is not None:
        from .equilibria import FCM

        instance(child_fcm, "child_fcm", FCM, "an FCM (trustuav.auxiliary_equilibrium(child)) or None")


def check_transcription(
    controllers,
    x0,
    t_d,
    *,
    parent=None,
    children=None,
    t_final=20.0,
    horizon=30.0,
    input_policy="check",
    dt=0.01,
    **_other,
) -> None:
    """The arguments of :func:`trustuav.transcription` (call it with ``**locals()``);
    ``t_final`` must pass ``t_d``."""
    if isinstance(controllers, Mapping):
        for k, c in controllers.items():
            text(k, "controllers (a key)")
            controller_arg(c, f"controllers[{k!r}]")
    elif isinstance(controllers, Sequence) and not isinstance(controllers, (str, bytes)):
        for i, c in enumerate(controllers):
            controller_arg(c, f"controllers[{i}]")
    else:
        raise _fail(
            "controllers", "a mapping of names to Controllers, or a sequence of Controllers", controllers
        )
    if len(controllers) == 0:
        raise ArgumentError(f"no controllers given ({name('controllers')} is empty)", name("controllers"))
    state_arg(x0, "x0")
    t_d = positive(t_d, "t_d", " s")
    if parent is not None:
        text(parent, "parent")
    if children is not None:
        if isinstance(children, (str, bytes)) or not isinstance(children, Sequence):
            raise _fail("children", "a sequence of controller names (not one string)", children)
        for k in children:
            text(k, "children (an entry)")
        if len(children) == 0:
            raise ArgumentError(
                f"{name('children')} names no controller; give at least one, or leave it out for all",
                name("children"),
            )
        dup = sorted({k for k in children if list(children).count(k) > 1})
        if dup:
            raise ArgumentError(f"{name('children')} names {', '.join(dup)} twice", name("children"))
        if parent is not None and parent in children:
            raise ArgumentError(
                f"{name('children')} includes the parent {parent}; a controller cannot switch to itself",
                name("children"),
            )
    t_final = positive(t_final, "t_final", " s")
    if not t_final > t_d:
        raise ArgumentError(
            f"{name('t_final')} ({t_final:g} s) must be after {name('t_d')} ({t_d:g} s): the flights "
            f"from x0 must pass the decision time; pass {setting('t_final', f'{t_d + 10:g}')} for instance",
            name("t_final"),
        )
    horizon = positive(horizon, "horizon", " s")
    _policy(input_policy)
    dt = positive(dt, "dt", " s")
    samples(
        max(t_final, t_d + horizon) / dt + 1,
        f"a flight of {max(t_final, t_d + horizon):g} s at {name('dt')} = {dt:g} s",
        f"raise {name('dt')}, or shorten {name('t_final')}, {name('t_d')} or {name('horizon')}",
    )


def check_trim(aircraft, airspeed, gamma=0.0, *, tol=1e-10, **_other) -> None:
    """The arguments of :func:`trustuav.trim` (call it with ``**locals()``)."""
    aircraft_arg(aircraft)
    real(airspeed, "airspeed")
    real(gamma, "gamma")
    positive(tol, "tol")


def check_linearize(aircraft, x, u, **_other) -> None:
    """The arguments of :func:`trustuav.linearize` (call it with ``**locals()``)."""
    aircraft_arg(aircraft)
    state_arg(x, "x")
    array(u, "u", (2,), what="[CT, delta_e], 2 numbers,")


def check_monitor(controller, states, time=None, **_other) -> None:
    """The arguments of :func:`trustuav.monitor` (call it with ``**locals()``)."""
    controller_arg(controller)
    X = np.asarray(states) if not isinstance(states, (str, bytes)) else states
    shape = (4,) if getattr(X, "ndim", 2) == 1 else (None, 4)
    X = array(states, "states", shape, what="rows of [V, alpha, theta, q]")
    X = np.atleast_2d(X)
    if X.shape[0] == 0:
        raise ArgumentError(f"{name('states')} has no rows", name("states"))
    if X.shape[0] > MAX_SAMPLES:
        raise ArgumentError(
            f"{name('states')} has {X.shape[0]} rows, more than the {MAX_SAMPLES} allowed", name("states")
        )
    if np.any(X[:, 0] <= 0):
        raise ArgumentError(
            f"{name('states')}: every airspeed V must be positive (the model divides by V)", name("states")
        )
    if time is not None:
        array(time, "time", (X.shape[0],), what="one time per row of states")


def check_auxiliary_equilibrium(controller, *, hold_tolerance=1e-3, tol=1e-10, **_other) -> None:
    """The arguments of :func:`trustuav.auxiliary_equilibrium` (call it with ``**locals()``)."""
    controller_arg(controller)
    nonnegative(hold_tolerance, "hold_tolerance", " rad")
    positive(tol, "tol")
