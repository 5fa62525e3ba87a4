"""Shared coercers for the checks at the top of each public function.

A wrong type, shape or value is an :class:`~trustuav.errors.ArgumentError` that names the
argument (as the caller spells it, :mod:`trustuav._spelling`), never an AttributeError, an
IndexError or a NaN further down. Each coercer returns the value it checked, converted
(python-control's ``A = _ssmatrix(A, square=True, name="A")`` idiom)::

    t_final = check.positive(t_final, "t_final", " s")
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from ._spelling import cli_flags, fix, name, setting
from .errors import ArgumentError

__all__ = [
    "MAX_COUNT",
    "MAX_SAMPLES",
    "MAX_STEPS",
    "NotFound",
    "array",
    "as_error",
    "bounded",
    "choice",
    "cli_flags",
    "complex_array",
    "fix",
    "flag",
    "instance",
    "integer",
    "name",
    "nonnegative",
    "positive",
    "real",
    "samples",
    "setting",
    "state_arg",
    "text",
    "vector",
    "wrong",
]

MAX_SAMPLES = 200_000
"""Most output samples one flight may return (memory, and a JSON a person can read)."""

MAX_COUNT = 1000
"""Most controllers one design call may draw."""

MAX_STEPS = 10_000_000
"""Largest step budget per flight segment."""


def _show(value) -> str:
    r = repr(value)
    if len(r) > 60:
        r = r[:57] + "..."
    return f"{type(value).__name__} {r}"


def wrong(arg: str, what: str, value) -> ArgumentError:
    return ArgumentError(f"{name(arg)} must be {what}, got {_show(value)}", name(arg))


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
        raise wrong(arg, "a number", value)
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
        raise wrong(arg, "an integer", value)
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
        raise wrong(arg, "True or False", value)
    return bool(value)


def text(value, arg: str) -> str:
    if not isinstance(value, str):
        raise wrong(arg, "a string", value)
    return value


def choice(value, arg: str, options: Sequence[str]) -> str:
    if not isinstance(value, str) or value not in options:
        listed = ", ".join(repr(o) for o in options)
        raise ArgumentError(f"{name(arg)} must be one of {listed}, got {_show(value)}", name(arg))
    return value


def instance(value, arg: str, cls: type, what: str | None = None):
    if not isinstance(value, cls):
        raise wrong(arg, what or f"a {cls.__name__}", value)
    return value


def _numbers(value, arg: str, shape: tuple, what: str, kinds: str, noun: str) -> np.ndarray:
    """``value`` as an array of one of the dtype ``kinds`` and of ``shape`` (``None`` for any
    length along an axis), else an ArgumentError naming ``arg``."""
    expected = what or f"an array of shape {_shape_text(shape)}"
    if isinstance(value, (str, bytes)):
        raise wrong(arg, expected, value)
    try:
        a = np.asarray(value)
    except (ValueError, TypeError):
        raise wrong(arg, expected, value) from None
    if a.dtype.kind not in kinds:
        raise wrong(arg, f"{expected} of {noun}", value)
    if a.ndim != len(shape) or any(s is not None and s != d for s, d in zip(shape, a.shape)):
        got = f"shape {a.shape}" if a.ndim else "a scalar"
        raise ArgumentError(
            f"{name(arg)} must be {what or 'an array'} of shape {_shape_text(shape)}, got {got}", name(arg)
        )
    return a


def array(value, arg: str, shape: tuple, *, what: str = "", allow_inf: bool = False) -> np.ndarray:
    """A real array of ``shape`` (``None`` for any length along an axis), never NaN, and
    finite unless ``allow_inf``."""
    a = _numbers(value, arg, shape, what, "iuf", "real numbers").astype(float)
    if np.any(np.isnan(a)) or (not allow_inf and not np.all(np.isfinite(a))):
        bad = "NaN" if np.any(np.isnan(a)) else "inf"
        raise ArgumentError(f"{name(arg)} must hold finite numbers, got {bad} in {a.tolist()}", name(arg))
    return a


_FLOAT = np.dtype(float)


def vector(value, arg: str, n: int, *, batch: bool = False, finite: bool = True, what: str = ""):
    """``n`` real numbers (shape ``(n,)``), or with ``batch`` also rows of them (``(N, n)``):
    the check of a method called in loops, about a microsecond for a float array. Never NaN
    and never inf, unless ``finite=False`` (for a method that says why a state is not finite).

    A JAX tracer (under ``jit``, ``grad`` or ``vmap``) is checked by its shape and dtype only,
    and returned as it is; everything else comes back as a float ndarray."""
    a = value
    if type(a) is not np.ndarray or a.dtype != _FLOAT:
        a = _real_array(value, arg, n, batch, what)
    shape = a.shape
    if not (shape == (n,) or (batch and len(shape) == 2 and shape[1] == n)):
        want = f"({n},)" + (f" or (N, {n})" if batch else "")
        got = f"shape {shape}" if shape else "a scalar"
        raise ArgumentError(f"{name(arg)} must be {what or 'an array'} of shape {want}, got {got}", name(arg))
    if finite and type(a) is np.ndarray and not _finite(a):
        bad = "NaN" if np.isnan(a).any() else "inf"
        where = a.tolist() if a.ndim == 1 else f"row {int(np.flatnonzero(~np.isfinite(a).all(axis=1))[0])}"
        raise ArgumentError(f"{name(arg)} must hold finite numbers, got {bad} in {where}", name(arg))
    return a


def _finite(a: np.ndarray) -> bool:
    # a few numbers: a Python loop is four times faster than np.isfinite(a).all()
    return all(map(math.isfinite, a.tolist())) if a.ndim == 1 else bool(np.isfinite(a).all())


def _real_array(value, arg: str, n: int, batch: bool, what: str):
    """``value`` as a float ndarray, or a JAX tracer as it is (its dtype checked)."""
    want = (what or f"an array of {n} numbers") + (" or rows of them" if batch else "")
    if isinstance(value, (str, bytes)):
        raise wrong(arg, want, value)
    if type(value).__module__.startswith("jax"):
        try:
            a = np.asarray(value)
        except Exception:  # a tracer: no values to look at
            if np.dtype(value.dtype).kind not in "iuf":
                raise wrong(arg, want + " of real numbers", value) from None
            return value
    else:
        try:
            a = np.asarray(value)
        except (ValueError, TypeError):
            raise wrong(arg, want, value) from None
    if a.dtype.kind not in "iuf":
        raise wrong(arg, want + " of real numbers", value)
    return a.astype(float)


def complex_array(value, arg: str, shape: tuple, *, what: str = "") -> np.ndarray:
    """A complex (or real) array of ``shape`` (``None`` for any length), finite."""
    a = _numbers(value, arg, shape, what, "iufc", "numbers").astype(complex)
    if not np.all(np.isfinite(a)):
        raise ArgumentError(f"{name(arg)} must hold finite numbers, got {a.tolist()}", name(arg))
    return a


class NotFound(ArgumentError, KeyError):
    """An argument that names something absent (a controller, a sample time): an
    :class:`ArgumentError`, and a ``KeyError`` as the lookup raised before."""

    __str__ = BaseException.__str__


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


_AS: dict[type, type] = {}


def as_error(domain: type, e: ArgumentError) -> ArgumentError:
    """``e`` as an error that is both an :class:`ArgumentError` and ``domain``'s."""
    cls = _AS.get(domain)
    if cls is None:
        cls = _AS[domain] = type(domain.__name__, (ArgumentError, domain), {"__module__": domain.__module__})
    return cls(str(e), e.argument)


def bounded(size: int, arg: str, limit: int, what: str) -> int:
    """Refuse more than ``limit`` ``what`` in ``arg`` (a size a user gives is bounded before it
    allocates)."""
    if size > limit:
        raise ArgumentError(f"{name(arg)} has {size} {what}, more than the {limit} allowed", name(arg))
    return size
