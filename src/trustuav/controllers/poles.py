"""Poles: parsing them from text, writing them back, and the checks a pole set must pass
before a design places it (conjugate pairs complete, one per state, multiplicity at most
rank(B), a controllable pair (A, B))."""

from __future__ import annotations

import warnings
from collections.abc import Sequence

import numpy as np

from .. import _checks as check
from .._numerics import sort_poles
from ..errors import DesignError, UnstableDesignWarning

__all__ = [
    "MAX_POLE",
    "check_controllable",
    "check_pole_set",
    "check_poles",
    "format_pole",
    "parse_poles",
    "representatives",
]

_CONJ_TOL = 1e-9
MAX_POLE = 1e6
"""Largest pole magnitude a design accepts, rad/s; beyond it the gains overflow."""


_POLE_HELP = "expected a number like -5, -5+5.5j or -5±5.5j"


def parse_poles(text: str | Sequence) -> np.ndarray:
    """Parse poles from text such as ``"-5+5.5j,-5-5.5j,-2±2.5j"``; never evaluated as code.

    ``a±bj`` (or ``a+-bj``) expands to the pair ``a+bj, a−bj``. A sequence of numbers or
    strings is accepted too.

    Parameters
    ----------
    text : str or sequence
        Comma-separated poles, or a sequence of numbers or strings.

    Raises
    ------
    DesignError
        For text that is not a pole, a NaN or infinite pole, or one farther than
        :data:`MAX_POLE` from the origin.
    """
    if isinstance(text, str):
        tokens = [t for t in text.replace(";", ",").split(",") if t.strip()]
    elif isinstance(text, (Sequence, np.ndarray)) and not isinstance(text, bytes):
        if np.ndim(text) > 1:
            raise DesignError(f"poles must be one list of poles, got an array of shape {np.shape(text)}")
        tokens = list(np.asarray(text).reshape(-1)) if isinstance(text, np.ndarray) else list(text)
    else:
        raise DesignError(f"poles must be text like '-5±5.5j,-2±2.5j' or a sequence of numbers, got {text!r}")
    out: list[complex] = []
    for tok in tokens:
        if isinstance(tok, (bool, np.bool_)):
            raise DesignError(f"could not parse pole {tok!r}: {_POLE_HELP}")
        if isinstance(tok, (int, float, complex, np.number)):
            out.append(complex(tok))
            continue
        if not isinstance(tok, str):
            raise DesignError(f"could not parse pole {tok!r}: {_POLE_HELP}")
        s = tok.strip().replace(" ", "").replace("i", "j").replace("−", "-")
        for pm in ("±", "+-", "+/-"):
            if pm in s:
                re_s, im_s = s.split(pm, 1)
                try:
                    re_v = float(re_s) if re_s else 0.0
                    im_v = complex("+" + im_s if not im_s.startswith(("+", "-")) else im_s)
                except ValueError:
                    raise DesignError(f"could not parse pole {tok!r}: {_POLE_HELP}") from None
                b = abs(im_v.imag if im_v.imag else im_v.real)
                out += [complex(re_v, b), complex(re_v, -b)]
                break
        else:
            try:
                out.append(complex(s))
            except ValueError:
                raise DesignError(f"could not parse pole {tok!r}: {_POLE_HELP}") from None
    if not all(np.isfinite(p.real) and np.isfinite(p.imag) for p in out):
        raise DesignError(f"poles must be finite, got {out}")
    big = [p for p in out if abs(p) > MAX_POLE]
    if big:
        raise DesignError(
            f"pole {format_pole(big[0])} is farther than {MAX_POLE:g} rad/s from the origin; no gain for "
            "this model places it without overflowing: choose poles nearer the open-loop ones"
        )
    return np.asarray(out, dtype=complex)


def format_pole(p: complex, exact: bool = False) -> str:
    """``-5+5.5j``-style text of one pole (``{:g}``), or with ``exact`` each part's ``repr``
    (what a controller file stores: :func:`parse_poles` reads it back to the same number)."""
    f = repr if exact else "{:g}".format
    if not p.imag:
        return f(float(p.real))
    im = f(float(p.imag))
    return f"{f(float(p.real))}{'' if im.startswith('-') else '+'}{im}j"


def check_pole_set(poles: np.ndarray, n: int, rank_B: int) -> None:
    """Conjugate pairs complete, ``n`` poles, none repeated more than ``rank_B`` times."""
    for p in poles:
        if abs(p.imag) > _CONJ_TOL:
            n_p = np.sum(np.abs(poles - p) < _CONJ_TOL * max(1.0, abs(p)))
            n_c = np.sum(np.abs(poles - np.conj(p)) < _CONJ_TOL * max(1.0, abs(p)))
            if n_p != n_c:
                raise DesignError(
                    f"poles must come in conjugate pairs; got {format_pole(p)} without "
                    f"{format_pole(np.conj(p))}"
                )
    if poles.shape != (n,):
        raise DesignError(f"need {n} poles for this {n}-state model, got {poles.size}")
    for p in poles:
        mult = int(np.sum(np.abs(poles - p) < 1e-8 * max(1.0, abs(p))))
        if mult > rank_B:
            raise DesignError(
                f"pole {format_pole(p)} is repeated {mult} times, but state feedback through "
                f"rank(B) = {rank_B} inputs can place a pole at most {rank_B} times; "
                "move the copies apart"
            )


def check_poles(poles, A: np.ndarray, B: np.ndarray, allow_unstable: bool) -> np.ndarray:
    """``poles`` parsed, checked as a full set for (A, B), a controllable pair, sorted; warns
    (:class:`UnstableDesignWarning`) for poles outside the open left half plane."""
    if poles is None:
        raise DesignError(f"this design needs {check.name('poles')}, e.g. '-5±5.5j,-2±2.5j'")
    poles = parse_poles(poles)
    check.flag(allow_unstable, "allow_unstable")
    check_pole_set(poles, A.shape[0], np.linalg.matrix_rank(B))
    check_controllable(A, B)
    if np.any(poles.real >= 0) and not allow_unstable:
        bad = ", ".join(format_pole(p) for p in poles if p.real >= 0)
        warnings.warn(
            f"requested poles {bad} are not in the open left half plane: the closed loop is "
            f"unstable (pass {check.fix('allow_unstable')} to mean it)",
            UnstableDesignWarning,
            stacklevel=3,
        )
    return sort_poles(poles)


def check_controllable(A: np.ndarray, B: np.ndarray) -> None:
    """PBH test; names the uncontrollable modes."""
    n = A.shape[0]
    bad = []
    for lam in np.linalg.eigvals(A):
        M = np.hstack([A - lam * np.eye(n), B])
        if np.linalg.matrix_rank(M, tol=1e-9 * max(1.0, np.linalg.norm(M))) < n:
            bad.append(lam)
    if bad:
        modes = ", ".join(format_pole(complex(b)) for b in bad)
        raise DesignError(
            f"the pair (A, B) is not controllable: the mode(s) at {modes} cannot be moved by "
            "state feedback; no gain places arbitrary poles for this model"
        )


def representatives(poles: np.ndarray) -> list[complex]:
    """One pole per conjugate pair (Im > 0), plus each real pole, multiplicities kept."""
    reps = []
    for p in poles:
        if abs(p.imag) <= _CONJ_TOL:
            reps.append(complex(p.real, 0.0))
        elif p.imag > 0:
            reps.append(complex(p))
    return reps
