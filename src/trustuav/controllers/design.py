"""Controllers: state-feedback gains designed on one linear model (paper eqs. 7-8, 15).

Every controller here is a gain ``G`` (2×4) with the control law

    u = u_ref − G (x − x_ref)

and the nominal closed loop ``A0 = A − B G`` (paper eq. 15), with ``A`` and ``B`` the
model's own linearisation at ``(x_ref, u_ref)``. Design methods:

``given``
    a gain typed in, or the paper's G1..G4 (:func:`paper_controllers`).
``lfc``
    the paper's "linear functional controllers": pole placement with the eigenvector
    freedom a multi-input system leaves (docs/model.md#lfc-family, :func:`lfc`, :func:`lfc_family`).
``robust``
    scipy's robust pole placement, Tits-Yang or KNV0 (:func:`robust`).
``lqr``
    python-control's linear quadratic regulator (:func:`lqr`).
"""

from __future__ import annotations

import json
import os
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from functools import cached_property
from importlib import resources
from pathlib import Path

import numpy as np
import scipy.linalg
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

from .. import _checks as check
from .._numerics import sort_poles, unit_eigvecs
from ..errors import ArgumentError, ControllerFileError, DesignError, UnstableDesignWarning
from ..model.aircraft import Aircraft, aircraft_arg, schema_message
from ..model.linearize import LinearModel, linear_model_arg, linearize

__all__ = [
    "Controller",
    "design",
    "given",
    "lfc",
    "lfc_family",
    "load_controllers",
    "lqr",
    "paper_controllers",
    "parse_poles",
    "robust",
    "save_controllers",
]

_CONJ_TOL = 1e-9
_SINGULAR_COND = 1e12
MAX_POLE = 1e6
"""Largest pole magnitude a design accepts, rad/s; beyond it the gains overflow."""
MAX_CONTROLLERS = 1000
"""Most controllers one controller file may hold."""


# --------------------------------------------------------------------------- the object
@dataclass(frozen=True, eq=False)
class Controller:
    """A state-feedback controller ``u = u_ref − G (x − x_ref)`` on one linear model.

    Attributes
    ----------
    name : str
    gain : ndarray, shape (2, 4)
        ``G``.
    model : LinearModel
        The linear model (A, B at x_ref, u_ref) the gain was designed on.
    method : str
        ``"given"``, ``"lfc"``, ``"robust"`` or ``"lqr"``.
    requested_poles : ndarray of complex or None
        The poles the design asked for (for ``given``, the poles printed with the gain).
    info : dict
        Design parameters (free parameters ``w``, seed, Q and R, ...).
    """

    name: str
    gain: np.ndarray
    model: LinearModel
    method: str = "given"
    requested_poles: np.ndarray | None = None
    info: dict = field(default_factory=dict)

    def __repr__(self) -> str:
        try:
            poles = ", ".join(_fmt(complex(p)) for p in self.poles)
            extra = f", poles=[{poles}], kappa={self.kappa:.4g}"
        except (np.linalg.LinAlgError, ValueError):
            extra = ""
        return f"Controller(name={self.name!r}, method={self.method!r}{extra})"

    @property
    def x_ref(self) -> np.ndarray:
        return self.model.x_ref

    @property
    def u_ref(self) -> np.ndarray:
        return self.model.u_ref

    @property
    def aircraft(self) -> Aircraft:
        return self.model.aircraft

    @cached_property
    def A0(self) -> np.ndarray:
        """Nominal closed loop ``A − B G`` (paper eq. 15)."""
        return self.model.A - self.model.B @ self.gain

    @cached_property
    def _eig(self) -> tuple[np.ndarray, np.ndarray]:
        return unit_eigvecs(self.A0)

    @property
    def poles(self) -> np.ndarray:
        """Closed-loop poles the gain actually places, eig(A0), sorted."""
        return self._eig[0]

    @property
    def eigenvectors(self) -> np.ndarray:
        """Eigenvector (modal) matrix of A0 with unit columns, same order as :attr:`poles`."""
        return self._eig[1]

    @cached_property
    def kappa(self) -> float:
        """κ(V): 2-norm condition number of the unit-column modal matrix (paper eq. 17)."""
        return float(np.linalg.cond(self.eigenvectors, 2))

    @property
    def stability_radius(self) -> float:
        """R = min |Re λ(A0)|: the radius of the largest discs about the poles that stay
        in the open left half plane (paper eq. 18)."""
        return float(np.min(np.abs(self.poles.real)))

    @property
    def bauer_fike_radius(self) -> float:
        """R / κ(V): ``σmax(E) < R/κ`` guarantees A_G(x) is Hurwitz (paper eq. 18)."""
        return self.stability_radius / self.kappa

    @property
    def is_stable(self) -> bool:
        return bool(np.all(self.poles.real < 0))

    @cached_property
    def P(self) -> np.ndarray:
        """The Lyapunov matrix solving ``A0ᵀP + P A0 = −I`` (paper eq. 14 with Q = I)."""
        return scipy.linalg.solve_continuous_lyapunov(self.A0.T, -np.eye(self.A0.shape[0]))

    @cached_property
    def gains(self):
        """The controller as a :class:`~trustuav.engine.Gains` pytree: data for the kernel."""
        from ..engine._dynamics import Gains

        return Gains(self.gain, self.x_ref, self.u_ref, self.A0, self.P)

    def control(self, x) -> np.ndarray:
        """``u = u_ref − G (x − x_ref)``, unsaturated (rows of ``x`` give rows of ``u``)."""
        from ..engine._dynamics import control_law

        return control_law(self.gains, np.asarray(x, float))

    def to_control(self):
        """The nominal linear closed loop as a python-control ``StateSpace``.

        ``Δẋ = A0 Δx + B v`` with ``Δu = −G Δx + v``; outputs are the states.
        """
        import control

        from ..model.aircraft import INPUT_NAMES, STATE_NAMES

        n, m = self.model.B.shape
        return control.ss(
            self.A0,
            self.model.B,
            np.eye(n),
            np.zeros((n, m)),
            states=list(STATE_NAMES),
            inputs=[f"v_{s}" for s in INPUT_NAMES],
            outputs=list(STATE_NAMES),
            name=self.name,
        )

    def summary(self) -> dict:
        """JSON-ready summary: gain, poles as ``[re, im]``, κ, Bauer-Fike radius."""
        return {
            "gain": self.gain.tolist(),
            "poles": [[float(p.real), float(p.imag)] for p in self.poles],
            "kappa": self.kappa,
            "method": self.method,
            "bauer_fike_radius": self.bauer_fike_radius,
            "requested_poles": None
            if self.requested_poles is None
            else [[float(p.real), float(p.imag)] for p in self.requested_poles],
        }


# --------------------------------------------------------------------------- pole input
def controller_arg(value, arg: str = "controller") -> Controller:
    """``value`` if it is a :class:`Controller`, else an ArgumentError naming ``arg``."""
    return check.instance(
        value, arg, Controller, "a Controller (trustuav.paper_controllers(), lfc, lqr, ...)"
    )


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
            f"pole {_fmt(big[0])} is farther than {MAX_POLE:g} rad/s from the origin; no gain for this "
            "model places it without overflowing: choose poles nearer the open-loop ones"
        )
    return np.asarray(out, dtype=complex)


def _fmt(p: complex, exact: bool = False) -> str:
    f = repr if exact else "{:g}".format
    if not p.imag:
        return f(float(p.real))
    im = f(float(p.imag))
    return f"{f(float(p.real))}{'' if im.startswith('-') else '+'}{im}j"


def _check_pole_set(poles: np.ndarray, n: int, rank_B: int) -> None:
    """Conjugate pairs complete, ``n`` poles, none repeated more than ``rank_B`` times."""
    for p in poles:
        if abs(p.imag) > _CONJ_TOL:
            n_p = np.sum(np.abs(poles - p) < _CONJ_TOL * max(1.0, abs(p)))
            n_c = np.sum(np.abs(poles - np.conj(p)) < _CONJ_TOL * max(1.0, abs(p)))
            if n_p != n_c:
                raise DesignError(
                    f"poles must come in conjugate pairs; got {_fmt(p)} without {_fmt(np.conj(p))}"
                )
    if poles.shape != (n,):
        raise DesignError(f"need {n} poles for this {n}-state model, got {poles.size}")
    for p in poles:
        mult = int(np.sum(np.abs(poles - p) < 1e-8 * max(1.0, abs(p))))
        if mult > rank_B:
            raise DesignError(
                f"pole {_fmt(p)} is repeated {mult} times, but state feedback through "
                f"rank(B) = {rank_B} inputs can place a pole at most {rank_B} times; "
                "move the copies apart"
            )


def _check_poles(poles, A: np.ndarray, B: np.ndarray, allow_unstable: bool) -> np.ndarray:
    if poles is None:
        raise DesignError(f"this design needs {check.name('poles')}, e.g. '-5±5.5j,-2±2.5j'")
    poles = parse_poles(poles)
    check.flag(allow_unstable, "allow_unstable")
    _check_pole_set(poles, A.shape[0], np.linalg.matrix_rank(B))
    _check_controllable(A, B)
    if np.any(poles.real >= 0) and not allow_unstable:
        bad = ", ".join(_fmt(p) for p in poles if p.real >= 0)
        warnings.warn(
            f"requested poles {bad} are not in the open left half plane: the closed loop is "
            f"unstable (pass {check.fix('allow_unstable')} to mean it)",
            UnstableDesignWarning,
            stacklevel=3,
        )
    return sort_poles(poles)


def _finite_gain(G: np.ndarray, what: str) -> np.ndarray:
    if not np.all(np.isfinite(G)):
        raise DesignError(
            f"the {what} gain came out non-finite: the poles or weights are too extreme for this model; "
            "choose poles nearer the open-loop ones or milder weights"
        )
    return G


def _check_controllable(A: np.ndarray, B: np.ndarray) -> None:
    """PBH test; names the uncontrollable modes."""
    n = A.shape[0]
    bad = []
    for lam in np.linalg.eigvals(A):
        M = np.hstack([A - lam * np.eye(n), B])
        if np.linalg.matrix_rank(M, tol=1e-9 * max(1.0, np.linalg.norm(M))) < n:
            bad.append(lam)
    if bad:
        modes = ", ".join(_fmt(complex(b)) for b in bad)
        raise DesignError(
            f"the pair (A, B) is not controllable: the mode(s) at {modes} cannot be moved by "
            "state feedback; no gain places arbitrary poles for this model"
        )


def _warn_if_unstable(c: Controller, allow_unstable: bool) -> Controller:
    if not c.is_stable and not allow_unstable:
        bad = ", ".join(_fmt(p) for p in c.poles if p.real >= 0)
        warnings.warn(
            f"controller {c.name} leaves closed-loop pole(s) {bad} in the closed right half "
            "plane: the closed loop is unstable",
            UnstableDesignWarning,
            stacklevel=3,
        )
    return c


def _model(model: LinearModel | None, aircraft: Aircraft | None) -> LinearModel:
    linear_model_arg(model, "model")
    if model is not None:
        return model
    from ..model.paper_data import paper_reference

    return linearize(aircraft or Aircraft.default(), *paper_reference())


def _name(name, default: str) -> str:
    check.text(name, "name")
    if not name.strip() or not name.isprintable():
        raise ArgumentError(f"{check.name('name')} must be printable text, got {name!r}", check.name("name"))
    return name


# --------------------------------------------------------------------------- given
def given(
    model: LinearModel | None = None,
    gain=None,
    *,
    name: str = "G",
    poles=None,
    allow_unstable: bool = False,
) -> Controller:
    """A controller from a gain typed in (``method = "given"``).

    ``given(model, gain)``, the model first as in :func:`lfc`, :func:`robust` and
    :func:`lqr`. The older order ``given(gain, model)`` (and ``given(gain)``) still works,
    with a ``DeprecationWarning``.

    Parameters
    ----------
    model : LinearModel or None
        None: the default aircraft linearised at the paper's reference point.
    gain : array_like, shape (2, 4)
    name : str
    poles : optional
        The poles the gain is meant to place (kept for comparison with what it places):
        conjugate pairs complete, one per state, none repeated more than rank(B) times.
    allow_unstable : bool
        Silence the warning for a gain that does not stabilise A − B G.
    """
    if (
        model is not None
        and not isinstance(model, LinearModel)
        and (gain is None or isinstance(gain, LinearModel))
    ):
        warnings.warn(
            "given(gain, model) is deprecated; pass the model first: given(model, gain)",
            DeprecationWarning,
            stacklevel=2,
        )
        model, gain = gain, model
    if gain is None:
        raise ArgumentError("given needs a gain: given(model, gain)", "gain")
    model = _model(model, None)
    name = _name(name, "G")
    check.flag(allow_unstable, "allow_unstable")
    n, m = model.B.shape
    try:
        G = check.array(gain, "gain", (m, n), what=f"a {m}x{n} matrix (inputs x states)")
    except ArgumentError as e:
        raise DesignError(f"gain {name}: {e}") from None
    req = None
    if poles is not None:
        req = parse_poles(poles)
        _check_pole_set(req, n, np.linalg.matrix_rank(model.B))
        req = sort_poles(req)
    return _warn_if_unstable(Controller(name, G, model, "given", req), allow_unstable)


# --------------------------------------------------------------------------- LFC
def _representatives(poles: np.ndarray) -> list[complex]:
    """One pole per conjugate pair (Im > 0), plus each real pole, multiplicities kept."""
    reps = []
    for p in poles:
        if abs(p.imag) <= _CONJ_TOL:
            reps.append(complex(p.real, 0.0))
        elif p.imag > 0:
            reps.append(complex(p))
    return reps


def _eigvec_pair(A, B, lam: complex, w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(v, w) with (A − λI) v = B w (docs/model.md#lfc-family)."""
    n = A.shape[0]
    M = A - lam * np.eye(n)
    if np.linalg.cond(M) < 1e10:
        return np.linalg.solve(M, B @ w), w
    # λ is an eigenvalue of A: the free parameter is a coordinate in null([A − λI, −B]).
    N = scipy.linalg.null_space(np.hstack([M, -B]))
    vw = N[:, : w.size] @ w
    return vw[:n], vw[n:]


def lfc(
    model: LinearModel | None,
    poles,
    w: Sequence,
    *,
    name: str = "LFC",
    allow_unstable: bool = False,
) -> Controller:
    """A linear functional controller: poles placed, eigenvectors chosen (docs/model.md#lfc-family).

    For each pole λᵢ the closed-loop eigenvector is ``vᵢ = (A − λᵢI)⁻¹ B wᵢ`` and
    ``G = W V⁻¹``. The ``wᵢ`` are the free parameters.

    Parameters
    ----------
    model : LinearModel or None
        None: the default aircraft at the paper's reference point.
    poles : str or sequence of complex
        Closed-loop poles, conjugate pairs complete.
    w : sequence of array_like, each shape (m,)
        One free-parameter vector per conjugate pair (for the pole with Im > 0; its
        conjugate takes the conjugate vector) and per real pole (real), in the order of
        the poles sorted by real then imaginary part. Each counts only up to scale.
        Where λ is an eigenvalue of A, ``w`` is the coordinate in a basis of
        null([A − λI, −B]).
    name : str
    allow_unstable : bool
        Silence the warning for poles outside the open left half plane.

    Raises
    ------
    DesignError
        For missing conjugates, a pole repeated more than rank(B) times, an uncontrollable
        pair, a wrong number of free parameters, or a singular eigenvector matrix.
    """
    model = _model(model, None)
    name = _name(name, "LFC")
    A, B = model.A, model.B
    m = B.shape[1]
    P = _check_poles(poles, A, B, allow_unstable)
    reps = _representatives(P)
    if isinstance(w, (str, bytes)) or not isinstance(w, (Sequence, np.ndarray)):
        raise DesignError(f"w must be a sequence of free-parameter vectors, got {w!r}")
    try:
        w = [np.asarray(wi, dtype=complex).reshape(-1) for wi in w]
    except (TypeError, ValueError):
        raise DesignError("each free-parameter vector w must hold numbers") from None
    if not all(np.all(np.isfinite(wi)) for wi in w):
        raise DesignError("the free-parameter vectors w must be finite")
    if len(w) != len(reps):
        raise DesignError(
            f"need {len(reps)} free-parameter vectors w (one per conjugate pair and per real "
            f"pole), got {len(w)}"
        )
    for lam, wi in zip(reps, w):
        if wi.size != m:
            raise DesignError(f"each free-parameter vector w must have {m} entries, got {wi.size}")
        if not np.any(wi):
            raise DesignError("a free-parameter vector w is zero; it must be nonzero")
        if lam.imag == 0 and np.any(np.abs(wi.imag) > 0):
            raise DesignError(f"w for the real pole {_fmt(lam)} must be real, got {wi}")
    try:
        G = _lfc_gain(A, B, reps, w)
    except (np.linalg.LinAlgError, FloatingPointError, OverflowError):
        raise DesignError(
            f"the LFC design failed numerically for poles {', '.join(_fmt(p) for p in P)}: they are "
            "too extreme for this model; choose poles nearer the open-loop ones"
        ) from None
    info = {"w": [[complex(z) for z in wi] for wi in w]}
    return Controller(name, _finite_gain(np.ascontiguousarray(G), "LFC"), model, "lfc", P, info)


def _lfc_gain(A, B, reps, w) -> np.ndarray:
    V_cols, W_cols = [], []
    for lam, wi in zip(reps, w):
        if lam.imag == 0:
            v, ww = _eigvec_pair(A, B, lam.real, wi.real)
            V_cols.append(v)
            W_cols.append(ww)
        else:
            v, ww = _eigvec_pair(A, B, lam, wi)
            V_cols += [v, np.conj(v)]
            W_cols += [ww, np.conj(ww)]
    V = np.column_stack(V_cols)
    W = np.column_stack(W_cols)
    Vn = V / np.linalg.norm(V, axis=0)
    cond = np.linalg.cond(Vn)
    if not np.isfinite(cond) or cond > _SINGULAR_COND:
        raise DesignError(
            f"the eigenvector matrix V is singular (cond {cond:.3g}): these free parameters w "
            "make two closed-loop eigenvectors parallel; choose other w"
        )
    G = np.linalg.solve(V.T, W.T).T  # G = W V⁻¹
    if np.max(np.abs(G.imag)) > 1e-8 * max(1.0, np.max(np.abs(G.real))):
        raise DesignError("the LFC gain came out complex; conjugate poles need conjugate w")
    return G.real


def lfc_family(
    model: LinearModel | None,
    poles,
    *,
    count: int = 10,
    seed: int | None = 0,
    best: bool = False,
    name: str = "LFC",
    allow_unstable: bool = False,
) -> list[Controller]:
    """Members of the LFC family for one pole set, from a seeded random draw of ``w``.

    Parameters
    ----------
    model, poles, name, allow_unstable
        As :func:`lfc`.
    count : int
        How many members to draw.
    seed : int or None
        Seed of ``numpy.random.default_rng``; the same seed gives the same family.
    best : bool
        Return only the member with the smallest κ(V).

    Returns
    -------
    list of Controller
        Named ``{name}1``, ``{name}2``, ...; draws that make V singular are redrawn.
    """
    count = check.integer(count, "count", lo=1, hi=check.MAX_COUNT)
    if seed is not None:
        seed = check.integer(seed, "seed", lo=0)
    check.flag(best, "best")
    name = _name(name, "LFC")
    model = _model(model, None)
    P = _check_poles(poles, model.A, model.B, allow_unstable)
    reps = _representatives(P)
    m = model.B.shape[1]
    rng = np.random.default_rng(seed)
    out: list[Controller] = []
    tries = 0
    while len(out) < count:
        tries += 1
        if tries > 20 * count:
            raise DesignError("could not draw a nonsingular eigenvector matrix; check the poles")
        w = [rng.standard_normal(m) + (1j * rng.standard_normal(m) if lam.imag else 0.0) for lam in reps]
        try:
            c = lfc(model, P, w, name=f"{name}{len(out) + 1}", allow_unstable=True)
        except DesignError:
            continue
        c.info["seed"] = seed
        out.append(c)
    if best:
        c = min(out, key=lambda c: c.kappa)
        c.info["picked"] = f"smallest kappa of {count} draws"
        return [c]
    return out


# --------------------------------------------------------------------------- robust, LQR
def robust(
    model: LinearModel | None,
    poles,
    *,
    method: str = "YT",
    name: str = "RPA",
    allow_unstable: bool = False,
) -> Controller:
    """Robust pole assignment with ``scipy.signal.place_poles`` (Tits-Yang or KNV0).

    Parameters
    ----------
    model, poles, name, allow_unstable
        As :func:`lfc`.
    method : {"YT", "KNV0"}
        scipy's algorithm; both minimise the sensitivity (κ) of the modal matrix.
    """
    model = _model(model, None)
    name = _name(name, "RPA")
    if not isinstance(method, str) or method not in ("YT", "KNV0"):
        raise DesignError(f"robust {check.name('method')} must be 'YT' or 'KNV0', got {method!r}")
    P = _check_poles(poles, model.A, model.B, allow_unstable)
    if method == "KNV0" and np.any(P.imag != 0):
        raise DesignError("KNV0 places real poles only; use method 'YT' for complex poles")
    import scipy.signal

    try:
        res = scipy.signal.place_poles(model.A, model.B, P, method=method, maxiter=100)
    except (np.linalg.LinAlgError, ValueError, FloatingPointError) as e:
        raise DesignError(
            f"robust pole placement ({method}) failed for poles {', '.join(_fmt(p) for p in P)}: {e}"
        ) from None
    info = {"algorithm": method, "rtol": float(res.rtol), "iterations": int(res.nb_iter)}
    G = _finite_gain(np.asarray(res.gain_matrix, dtype=float), "robust")
    return Controller(name, G, model, "robust", P, info)


def _weight(W, arg: str, k: int) -> np.ndarray:
    """A weight matrix from ``None`` (identity), its diagonal (k numbers) or the full k×k."""
    if W is None:
        return np.eye(k)
    what = f"{k} numbers (the diagonal) or a {k}x{k} matrix"
    try:
        raw = np.asarray(W)
    except (TypeError, ValueError):
        raise DesignError(f"{check.name(arg)} must be {what}, got {W!r}") from None
    if isinstance(W, (str, bytes)) or raw.dtype.kind not in "iuf":
        raise DesignError(f"{check.name(arg)} must be {what} of real numbers, got {W!r}")
    M = raw.astype(float)
    if M.shape == (k,):
        M = np.diag(M)
    if M.shape != (k, k):
        raise DesignError(f"{check.name(arg)} must be {what}, got shape {raw.shape}")
    if not np.all(np.isfinite(M)):
        raise DesignError(f"{check.name(arg)} must hold finite numbers, got {M.tolist()}")
    scale = float(np.max(np.abs(M)))
    if not np.allclose(M, M.T, rtol=1e-10, atol=1e-12 * max(1.0, scale)):
        raise DesignError(f"{check.name(arg)} must be symmetric, got {M.tolist()}")
    if scale > 1e12 or (scale and scale < 1e-12):
        raise DesignError(
            f"{check.name(arg)}'s largest entry must lie between 1e-12 and 1e12 in size, got {scale:g}; "
            "weights only matter relative to each other: scale them"
        )
    return M


def lqr(
    model: LinearModel | None,
    Q=None,
    R=None,
    *,
    name: str = "LQR",
) -> Controller:
    """Linear quadratic regulator from python-control's ``lqr``.

    Parameters
    ----------
    model : LinearModel or None
    Q : array_like, shape (4, 4) or (4,), default identity
        State weight, symmetric positive semidefinite (a vector is the diagonal).
    R : array_like, shape (2, 2) or (2,), default identity
        Input weight, symmetric positive definite (a vector is the diagonal).
    name : str
    """
    import control

    model = _model(model, None)
    name = _name(name, "LQR")
    n, m = model.B.shape
    Qm, Rm = _weight(Q, "Q", n), _weight(R, "R", m)
    if np.any(np.linalg.eigvalsh(Qm) < -1e-12 * max(1.0, float(np.max(np.abs(Qm))))):
        raise DesignError(f"{check.name('Q')} must be positive semidefinite")
    if np.any(np.linalg.eigvalsh(Rm) <= 0):
        raise DesignError(f"{check.name('R')} must be positive definite")
    _check_controllable(model.A, model.B)
    try:
        K, _, E = control.lqr(model.A, model.B, Qm, Rm)
    except Exception as e:  # python-control raises its own ControlArgument, LinAlgError, ValueError
        raise DesignError(f"lqr failed for these weights: {e}") from None
    info = {"Q": Qm.tolist(), "R": Rm.tolist()}
    K = _finite_gain(np.asarray(K, dtype=float), "LQR")
    return Controller(name, K, model, "lqr", sort_poles(E), info)


METHODS = ("lfc", "robust", "lqr")
"""Design methods :func:`design` dispatches to."""


def design(
    method: str,
    model: LinearModel | None = None,
    *,
    poles=None,
    count: int | None = None,
    seed: int | None = None,
    best: bool = False,
    Q=None,
    R=None,
    robust_method: str | None = None,
    allow_unstable: bool = False,
) -> list[Controller]:
    """Dispatch to a design method by name (``"lfc"``, ``"robust"``, ``"lqr"``).

    An argument the method does not use is an error, not ignored: ``poles`` with
    ``"lqr"``, ``Q``/``R`` without it, ``count``/``seed``/``best`` other than for
    ``"lfc"``, ``robust_method`` other than for ``"robust"``. Defaults: ``count=1``,
    ``seed=0``, ``robust_method="YT"``.
    """
    check.choice(method, "method", METHODS)
    uses = {
        "poles": (poles is not None, ("lfc", "robust")),
        "Q": (Q is not None, ("lqr",)),
        "R": (R is not None, ("lqr",)),
        "count": (count is not None, ("lfc",)),
        "seed": (seed is not None, ("lfc",)),
        "best": (bool(best), ("lfc",)),
        "robust_method": (robust_method is not None, ("robust",)),
    }
    for arg, (given_, methods) in uses.items():
        if given_ and method not in methods:
            how = {
                "lqr": f"it places its poles by {check.name('Q')} and {check.name('R')}",
                "lfc": "it places the poles given",
                "robust": "it places the poles given",
            }[method]
            raise DesignError(
                f"{check.name(arg)} does not apply to method '{method}' ({how}); drop it, or choose "
                + " or ".join(f"{check.name('method')} {m}" for m in methods)
            )
    if method == "lfc":
        if poles is None:
            raise DesignError(f"method 'lfc' needs {check.name('poles')}, e.g. '-5±5.5j,-2±2.5j'")
        return lfc_family(
            model,
            poles,
            count=1 if count is None else count,
            seed=0 if seed is None else seed,
            best=best,
            allow_unstable=allow_unstable,
        )
    if method == "robust":
        if poles is None:
            raise DesignError(f"method 'robust' needs {check.name('poles')}, e.g. '-5±5.5j,-2±2.5j'")
        return [
            robust(
                model,
                poles,
                method="YT" if robust_method is None else robust_method,
                allow_unstable=allow_unstable,
            )
        ]
    return [lqr(model, Q, R)]


# --------------------------------------------------------------------------- files
class _Strict(BaseModel):
    # As the aircraft file: a string or a boolean where a number belongs is an error.
    model_config = ConfigDict(extra="forbid", strict=True, allow_inf_nan=False)


class _GainEntry(_Strict):
    gain: list[list[float]]
    poles: list[str | float] | None = Field(default=None, max_length=64)
    method: str = "given"
    # The FCM a library member flies (x_a, gamma, kappa, ...), as `trustuav library build`
    # writes it; informational here, checked by trustuav.synthesis.library.load_library.
    fcm: dict | None = None

    @field_validator("gain")
    @classmethod
    def _shape(cls, g):
        if len(g) != 2 or any(len(r) != 4 for r in g):
            shape = f"{len(g)} rows of {sorted({len(r) for r in g})} numbers"
            raise ValueError(f"gain must be 2 rows of 4 numbers (inputs x states), got {shape}")
        return g

    @field_validator("method")
    @classmethod
    def _method(cls, m):
        if m not in ("given", *METHODS):
            raise ValueError(f"method must be one of 'given', 'lfc', 'robust', 'lqr', got {m!r}")
        return m


class _Reference(_Strict):
    x: list[float] = Field(min_length=4, max_length=4)
    u: list[float] = Field(min_length=2, max_length=2)

    @model_validator(mode="after")
    def _airspeed(self) -> _Reference:
        if not self.x[0] > 0:
            raise ValueError(
                f"x: the airspeed V = {self.x[0]:g} m/s must be positive (the model divides by V)"
            )
        return self


class _ControllerFile(_Strict):
    reference: _Reference | None = None
    controllers: dict[str, _GainEntry] = Field(min_length=1, max_length=MAX_CONTROLLERS)

    @field_validator("controllers")
    @classmethod
    def _names(cls, cs):
        for n in cs:
            if not n.strip() or not n.isprintable() or len(n) > 64:
                raise ValueError(f"controller names must be 1 to 64 printable characters, got {n!r}")
        return cs


_CONTROLLER_EXAMPLE = "`trustuav design --save` writes one; see the README"


def load_controllers(
    path: str | Path | None = None,
    aircraft: Aircraft | None = None,
    *,
    allow_unstable: bool = False,
) -> dict[str, Controller]:
    """Load named gains from a TOML file: an optional ``[reference]`` with ``x`` and ``u``, and
    ``[controllers.NAME]`` tables with ``gain`` (2×4) and optional ``poles`` (the format
    :func:`save_controllers` writes; the paper's gains are the same sections of
    ``data/paper-values.toml``).

    Numbers must be numbers (a string or a boolean is an error, not converted), unknown
    keys are errors, the reference point must lie in the aircraft's envelope, and poles
    must be a full set (conjugate pairs complete, one per state, none repeated more than
    rank(B) times).

    Parameters
    ----------
    path : str, Path or None
        None (or ``"paper"``) loads the paper's G1..G4.
    aircraft : Aircraft, optional
        The aircraft to linearise at the file's reference point; the default aircraft if
        omitted. The reference defaults to the paper's when the file has none.
    allow_unstable : bool
        Silence the warning for a gain that does not stabilise A − B G.

    Raises
    ------
    ControllerFileError
        One line naming the file, the key and the problem.
    """
    from .._io import read_toml

    if aircraft is not None:
        aircraft_arg(aircraft)
    check.flag(allow_unstable, "allow_unstable")
    if path is None or str(path) == "paper":
        from ..model.paper_data import paper_values

        pv = paper_values()
        raw, source = {k: pv[k] for k in ("reference", "controllers")}, "trustuav/data/paper-values.toml"
    else:
        if not isinstance(path, (str, os.PathLike)):
            raise check.wrong("path", "the path of a controller file, 'paper' or None", path)
        p = Path(path)
        if str(path) == "library" and not p.exists():  # the shipped FCM library
            p = library_path()
        hint = "pass 'paper' or the path of a TOML file written by `trustuav design --save`"
        raw, source = read_toml(p, "controller file", ControllerFileError, hint), str(p)
    try:
        f = _ControllerFile.model_validate(raw)
    except ValidationError as e:
        raise ControllerFileError(
            schema_message(f"controller file {source}", e, _CONTROLLER_EXAMPLE)
        ) from None
    ac = aircraft or Aircraft.default()
    if f.reference is None:
        from ..model.paper_data import paper_reference

        x_ref, u_ref = paper_reference()
    else:
        x_ref, u_ref = np.asarray(f.reference.x), np.asarray(f.reference.u)
        why = ac.envelope_violation(x_ref)
        if why is not None:
            raise ControllerFileError(
                f"controller file {source}: key 'reference.x' = {x_ref.tolist()} is outside the envelope of "
                f"aircraft {ac.name!r}: {why}"
            )
    model = linearize(ac, x_ref, u_ref)
    if not (np.all(np.isfinite(model.A)) and np.all(np.isfinite(model.B))):
        raise ControllerFileError(
            f"controller file {source}: the aircraft's linearisation at key 'reference' is not finite"
        )
    out = {}
    for name, entry in f.controllers.items():
        try:
            c = given(model, entry.gain, name=name, poles=entry.poles, allow_unstable=allow_unstable)
        except DesignError as e:
            raise ControllerFileError(f"controller file {source}: key 'controllers.{name}': {e}") from None
        if entry.method != "given":
            c = Controller(name, c.gain, model, entry.method, c.requested_poles, {"from": source})
        out[name] = c
    return out


def library_path() -> Path:
    """The shipped FCM library (``data/fcm-library.toml``): a controller file with the
    library's own tables, named ``library`` wherever a controller file is asked for."""
    return Path(str(resources.files("trustuav") / "data" / "fcm-library.toml"))


def paper_controllers(aircraft: Aircraft | None = None) -> dict[str, Controller]:
    """The paper's G1..G4 at the paper's reference point, on ``aircraft``'s linearisation.

    Parameters
    ----------
    aircraft : Aircraft, optional
        The default aircraft if omitted.
    """
    return load_controllers(None, aircraft)


def save_controllers(controllers: Sequence[Controller], path: str | Path, *, overwrite: bool = False) -> Path:
    """Write controllers to a TOML file that :func:`load_controllers` reads back.

    Refuses to overwrite an existing file unless ``overwrite=True``. The file is written
    atomically (a temporary file in the same folder, then renamed): a failed write leaves
    no partial file and an existing one untouched.

    Parameters
    ----------
    controllers : sequence of Controller
        All on the same reference point.
    path : str or Path
    overwrite : bool

    Raises
    ------
    OutputError
        When ``path`` exists (without ``overwrite``), is a directory or a device, lies under
        a file or in a folder that cannot be written, or the disk is full.
    """
    from .._io import atomic_write_text, check_output

    if isinstance(controllers, Controller):
        controllers = [controllers]
    if isinstance(controllers, (str, bytes, Mapping)) or not isinstance(controllers, Sequence):
        raise check.wrong("controllers", "a sequence of Controllers", controllers)
    for i, c in enumerate(controllers):
        controller_arg(c, f"controllers[{i}]")
    check.flag(overwrite, "overwrite")
    if not isinstance(path, (str, os.PathLike)):
        raise check.wrong("path", "a file path", path)
    if not controllers:
        raise ControllerFileError("no controllers to save")
    names = [c.name for c in controllers]
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise ControllerFileError(f"controller names must be unique in one file; {', '.join(dup)} repeats")
    p = check_output(path, overwrite=overwrite, arg="path")
    ref = controllers[0].model
    lines = [
        "# trustuav controllers: u = u_ref - G (x - x_ref)",
        "# states [V, alpha, theta, q], inputs [CT, delta_e]",
        "[reference]",
        f"x = [{', '.join(repr(float(v)) for v in ref.x_ref)}]",
        f"u = [{', '.join(repr(float(v)) for v in ref.u_ref)}]",
    ]
    for c in controllers:
        if not (np.array_equal(c.x_ref, ref.x_ref) and np.array_equal(c.u_ref, ref.u_ref)):
            raise ControllerFileError("all controllers in one file must share the reference point")
        rows = ", ".join("[" + ", ".join(repr(float(v)) for v in r) + "]" for r in c.gain)
        poles = c.requested_poles if c.requested_poles is not None else c.poles
        lines += [
            "",
            f"[controllers.{json.dumps(c.name)}]",
            f"gain = [{rows}]",
            "poles = [" + ", ".join(f'"{_fmt(complex(p), exact=True)}"' for p in poles) + "]",
            f'method = "{c.method}"',
            f"# kappa = {c.kappa:.6g}",
        ]
    return atomic_write_text(p, "\n".join(lines) + "\n", overwrite=overwrite, arg="path")
