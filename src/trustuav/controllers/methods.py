"""Design methods: state-feedback gains on one linear model (paper eqs. 7-8, 15).

``given``
    a gain typed in, or the paper's G1..G4 (:func:`~trustuav.controllers.files.paper_controllers`).
``lfc``
    the paper's "linear functional controllers": pole placement with the eigenvector
    freedom a multi-input system leaves (docs/model.md#lfc-family, :func:`lfc`, :func:`lfc_family`).
``robust``
    scipy's robust pole placement, Tits-Yang or KNV0 (:func:`robust`).
``lqr``
    python-control's linear quadratic regulator (:func:`lqr`).

:func:`design` dispatches to one of them by name (:data:`METHODS`).
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence

import numpy as np
import scipy.linalg

from .. import _checks as check
from .._numerics import sort_poles
from ..errors import ArgumentError, DesignError, UnstableDesignWarning
from ..model.aircraft import Aircraft
from ..model.linearize import LinearModel, linear_model_arg, linearize
from .controller import Controller
from .poles import check_controllable, check_pole_set, check_poles, format_pole, parse_poles, representatives

__all__ = ["METHODS", "design", "given", "lfc", "lfc_family", "lqr", "robust"]

_SINGULAR_COND = 1e12


def _finite_gain(G: np.ndarray, what: str) -> np.ndarray:
    if not np.all(np.isfinite(G)):
        raise DesignError(
            f"the {what} gain came out non-finite: the poles or weights are too extreme for this model; "
            "choose poles nearer the open-loop ones or milder weights"
        )
    return G


def _warn_if_unstable(c: Controller, allow_unstable: bool) -> Controller:
    if not c.is_stable and not allow_unstable:
        bad = ", ".join(format_pole(p) for p in c.poles if p.real >= 0)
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


def _name(name) -> str:
    """``name``, printable text (the design functions' ``name``)."""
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
    name = _name(name)
    check.flag(allow_unstable, "allow_unstable")
    n, m = model.B.shape
    try:
        G = check.array(gain, "gain", (m, n), what=f"a {m}x{n} matrix (inputs x states)")
    except ArgumentError as e:
        raise DesignError(f"gain {name}: {e}") from None
    req = None
    if poles is not None:
        req = parse_poles(poles)
        check_pole_set(req, n, np.linalg.matrix_rank(model.B))
        req = sort_poles(req)
    return _warn_if_unstable(Controller(name, G, model, "given", req), allow_unstable)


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
    name = _name(name)
    A, B = model.A, model.B
    m = B.shape[1]
    P = check_poles(poles, A, B, allow_unstable)
    reps = representatives(P)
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
            raise DesignError(f"w for the real pole {format_pole(lam)} must be real, got {wi}")
    try:
        G = _lfc_gain(A, B, reps, w)
    except (np.linalg.LinAlgError, FloatingPointError, OverflowError):
        raise DesignError(
            f"the LFC design failed numerically for poles {', '.join(format_pole(p) for p in P)}: they are "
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
    name = _name(name)
    model = _model(model, None)
    P = check_poles(poles, model.A, model.B, allow_unstable)
    reps = representatives(P)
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
    name = _name(name)
    if not isinstance(method, str) or method not in ("YT", "KNV0"):
        raise DesignError(f"robust {check.name('method')} must be 'YT' or 'KNV0', got {method!r}")
    P = check_poles(poles, model.A, model.B, allow_unstable)
    if method == "KNV0" and np.any(P.imag != 0):
        raise DesignError("KNV0 places real poles only; use method 'YT' for complex poles")
    import scipy.signal

    try:
        res = scipy.signal.place_poles(model.A, model.B, P, method=method, maxiter=100)
    except (np.linalg.LinAlgError, ValueError, FloatingPointError) as e:
        raise DesignError(
            f"robust pole placement ({method}) failed for poles {', '.join(format_pole(p) for p in P)}: {e}"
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
    name = _name(name)
    n, m = model.B.shape
    Qm, Rm = _weight(Q, "Q", n), _weight(R, "R", m)
    if np.any(np.linalg.eigvalsh(Qm) < -1e-12 * max(1.0, float(np.max(np.abs(Qm))))):
        raise DesignError(f"{check.name('Q')} must be positive semidefinite")
    if np.any(np.linalg.eigvalsh(Rm) <= 0):
        raise DesignError(f"{check.name('R')} must be positive definite")
    check_controllable(model.A, model.B)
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
