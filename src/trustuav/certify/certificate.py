"""The :class:`Certificate`: a region of attraction about x_a and what vouches for it.

The set is ``{x : V(x − center) ≤ level}``, x in SI units and radians, states
``[V, alpha, theta, q]``; a statistical certificate's set is further restricted to its
``domain`` (a box about x_a, a slab across the basin's thin direction, the half-spaces that
left a failed test's draws out, and under ``check`` the states whose commands are within the
limits), where it was fitted and tested: :func:`domain_slabs` states it once. ``to_dict`` gives
the JSON contract of
``trustuav roa --json`` (docs/certificates.md): keys may be added, never renamed.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .. import _checks as check
from .._numerics import ShortRepr, json_safe
from . import _poly

__all__ = [
    "GUARANTEES",
    "MARGIN_FACTOR",
    "METHODS",
    "Certificate",
    "inside_box",
    "save_certificates",
    "solver_margin",
]

METHODS = ("quadratic", "sos", "statistical")
"""The methods of the contract (docs/certificates.md): ``quadratic`` and ``sos`` give proofs,
``statistical`` a scenario bound."""

GUARANTEES = {"quadratic": "proof", "sos": "proof", "statistical": "statistical"}

MARGIN_FACTOR = 100.0
"""A state counts as inside a certificate, for a certified switch, when the box
``x ± MARGIN_FACTOR·(atol + rtol·|x|)`` is: 100 times the solver's local error tolerance."""

CONTRACT_KEYS = (
    "fcm",
    "center",
    "method",
    "guarantee",
    "input_policy",
    "V",
    "level",
    "box",
    "basin_fraction",
    "box_fraction",
    "epsilon",
    "delta",
    "samples",
    "failures",
    "seconds",
)
"""The keys of every certificate's JSON object (more may follow them)."""


@dataclass(frozen=True, eq=False, repr=False)
class Certificate(ShortRepr):
    """A region of attraction about the auxiliary equilibrium ``center`` of controller ``fcm``.

    Attributes
    ----------
    fcm : str
    center : ndarray, shape (4,)
        x_a.
    method : {"quadratic", "sos", "statistical"}
    guarantee : {"proof", "statistical"}
        ``proof``: every state of the set converges to x_a (on the model, up to floating-point
        rounding); ``statistical``: a state drawn uniformly from the set fails with probability
        at most ``epsilon``, at confidence ``1 − delta``.
    input_policy : {"check", "ignore"}
    V_spec : dict
        ``{"kind": "quadratic", "P": 4×4}`` or ``{"kind": "polynomial", "exponents": [[i, j, k,
        l], ...], "coefficients": [...]}``, a function of ``x − center``.
    level : float
    box : ndarray, shape (4,)
        The sampling box's half-widths.
    basin_fraction : float or None
        Of the simulated basin's states, the share inside the set.
    box_fraction : float or None
        The set's share of the box's volume (Monte Carlo).
    epsilon, delta : float or None
        The statistical guarantee (None for a proof).
    samples, failures : int
        States drawn inside the set and flown, and how many did not converge: the scenario
        test (statistical), or the basin's states that fell inside the set (proof: any failure
        there would contradict the proof, and is reported, never hidden).
    seconds : float
        Time to compute the certificate (the basin's flights not included).
    domain : dict or None
        Where a statistical set holds: ``{"box": half-widths about x_a, "slab": {"normal": n,
        "range": [lo, hi]} (lo ≤ n·(x − center) ≤ hi), "cuts": [slabs of the same form, the
        half-spaces that left a failed test's draws out], "input_limits": bool}``
        (:func:`domain_slabs`; ``cuts`` may be absent: none).
    info : dict
        More: the proof's search, the basin, the test.
    """

    fcm: str
    center: np.ndarray
    method: str
    guarantee: str
    input_policy: str
    V_spec: dict
    level: float
    box: np.ndarray
    basin_fraction: float | None = None
    box_fraction: float | None = None
    epsilon: float | None = None
    delta: float | None = None
    samples: int = 0
    failures: int = 0
    seconds: float = 0.0
    domain: dict | None = None
    info: dict = field(default_factory=dict)
    _limits: tuple | None = field(default=None, repr=False)

    # ---- the set
    def V(self, x):
        """``V(x − center)`` for ``x`` of shape (4,) (a float) or (N, 4) (an array)."""
        X = check.vector(x, "x", 4, batch=True, what="[V, alpha, theta, q] (4 numbers)")
        E = np.atleast_2d(X) - self.center
        if self.V_spec["kind"] == "quadratic":
            P = np.asarray(self.V_spec["P"], float)
            v = np.einsum("ni,ij,nj->n", E, P, E)
        else:
            v = _poly.evaluate(self.V_spec["exponents"], self.V_spec["coefficients"], E)
        return float(v[0]) if np.ndim(X) == 1 else v

    def contains(self, x):
        """Whether each state is in the set: a bool for ``x`` of shape (4,), an array for (N, 4)."""
        X = check.vector(x, "x", 4, batch=True, what="[V, alpha, theta, q] (4 numbers)")
        X2 = np.atleast_2d(X)
        inside = np.atleast_1d(self.V(X2)) <= self.level
        if self.domain is not None:
            inside &= in_slabs(X2 - self.center, *domain_slabs(self.domain, self.center, self._limits))
        return bool(inside[0]) if np.ndim(X) == 1 else inside

    # ---- output
    def to_dict(self) -> dict:
        """The JSON contract (module docstring), then ``domain`` and ``info``."""
        d = {
            "fcm": self.fcm,
            "center": np.asarray(self.center).tolist(),
            "method": self.method,
            "guarantee": self.guarantee,
            "input_policy": self.input_policy,
            "V": self.V_spec,
            "level": self.level,
            "box": np.asarray(self.box).tolist(),
            "basin_fraction": self.basin_fraction,
            "box_fraction": self.box_fraction,
            "epsilon": self.epsilon,
            "delta": self.delta,
            "samples": int(self.samples),
            "failures": int(self.failures),
            "seconds": self.seconds,
            "domain": self.domain,
        }
        d.update(self.info)
        return json_safe(d)

    @classmethod
    def from_dict(cls, d: dict, controller=None) -> Certificate:
        """A certificate from :meth:`to_dict`'s output (``controller`` restores a domain's input
        limits)."""
        from collections.abc import Mapping

        if not isinstance(d, Mapping) or any(
            k not in d for k in ("fcm", "center", "method", "V", "level", "box")
        ):
            raise check.wrong("d", "a certificate's dict (Certificate.to_dict())", d)
        if controller is not None:
            from ..controllers.controller import controller_arg

            controller_arg(controller)
        info = {k: v for k, v in d.items() if k not in (*CONTRACT_KEYS, "domain")}
        return cls(
            fcm=d["fcm"],
            center=np.asarray(d["center"], float),
            method=d["method"],
            guarantee=d["guarantee"],
            input_policy=d["input_policy"],
            V_spec=d["V"],
            level=float(d["level"]),
            box=np.asarray(d["box"], float),
            basin_fraction=d.get("basin_fraction"),
            box_fraction=d.get("box_fraction"),
            epsilon=d.get("epsilon"),
            delta=d.get("delta"),
            samples=int(d.get("samples") or 0),
            failures=int(d.get("failures") or 0),
            seconds=float(d.get("seconds") or 0.0),
            domain=d.get("domain"),
            info=info,
            _limits=None if controller is None else limits_of(controller),
        )

    def plot(self, fig=None, *, slices=None):
        """The V–α and θ–q slices through x_a with this set's boundary (and the basin shaded, when
        ``slices``, from :func:`trustuav.certify.figures.slice_basins`, are given), into ``fig``
        (a matplotlib Figure) or a new one. Returns the Figure."""
        from .figures import SliceBasin, roa_figure

        if fig is not None:
            from matplotlib.figure import FigureBase

            check.instance(fig, "fig", FigureBase, "None or a matplotlib Figure")
        if slices is not None and (
            not isinstance(slices, (list, tuple))
            or len(slices) != 2
            or not all(isinstance(s, SliceBasin) for s in slices)
        ):
            raise check.wrong(
                "slices", "None or the two SliceBasins of trustuav.certify.figures.slice_basins()", slices
            )
        return roa_figure([self], slices=slices, fig=fig)


def save_certificates(certificates, path):
    """Write ``[c.to_dict() for c in certificates]`` as JSON to ``path`` (atomically): the
    ``certificates.json`` of ``trustuav roa`` and ``trustuav study``, the contract of
    ``trustuav roa --json``. Returns the path."""
    import json
    from pathlib import Path

    from .._io import atomic_path

    path = Path(path)
    with atomic_path(path) as tmp:
        tmp.write_text(json.dumps(json_safe([c.to_dict() for c in certificates]), indent=1), encoding="utf-8")
    return path


def solver_margin(X, rtol: float, atol: float) -> np.ndarray:
    """``MARGIN_FACTOR · (atol + rtol·|x|)`` per state component, shape of ``X``."""
    return np.abs(np.asarray(X, float)) * (MARGIN_FACTOR * float(rtol)) + MARGIN_FACTOR * float(atol)


def _interval_poly(exps, coefs, lo, hi) -> tuple[np.ndarray, np.ndarray]:
    """An enclosure of the polynomial over the boxes ``[lo, hi]`` (N, n): monomial by monomial."""
    exps = np.asarray(exps, int).reshape(-1, lo.shape[1])
    out_lo = np.zeros(lo.shape[0])
    out_hi = np.zeros(lo.shape[0])
    for e, c in zip(exps, np.asarray(coefs, float)):
        m_lo = np.ones(lo.shape[0])
        m_hi = np.ones(lo.shape[0])
        for i, k in enumerate(e):
            if k == 0:
                continue
            a, b = lo[:, i] ** k, hi[:, i] ** k
            p_lo, p_hi = np.minimum(a, b), np.maximum(a, b)
            if k % 2 == 0:
                p_lo = np.where((lo[:, i] <= 0) & (hi[:, i] >= 0), 0.0, p_lo)
            cand = np.stack([m_lo * p_lo, m_lo * p_hi, m_hi * p_lo, m_hi * p_hi])
            m_lo, m_hi = cand.min(axis=0), cand.max(axis=0)
        t = np.stack([c * m_lo, c * m_hi])
        out_lo += t.min(axis=0)
        out_hi += t.max(axis=0)
    return out_lo, out_hi


def inside_box(cert: Certificate, X, half_width, generators=None) -> np.ndarray:
    """Whether each box ``X ± half_width`` ((N, 4) or (4,), SI units) lies wholly inside the
    certificate's set: for a quadratic V, ``√V(x) + Σᵢ δᵢ √Pᵢᵢ ≤ √level`` (the triangle
    inequality of the P-norm); for a polynomial, an interval enclosure of V on the box; a
    statistical certificate's domain is tested on the box too.

    ``generators`` ((N, 4, m) or (4, m), optional): the set is the box plus the parallelotope
    ``Σⱼ sⱼ gⱼ``, ``|sⱼ| ≤ 1`` (a reachable tube's cross-section); for a quadratic V each
    generator adds ``‖gⱼ‖_P`` (the same triangle inequality, exact for each segment), and
    elsewhere the parallelotope is replaced by its bounding box ``Σⱼ |gⱼ|``."""
    X = np.atleast_2d(np.asarray(X, float))
    D = np.abs(np.asarray(half_width, float))
    if D.ndim > 1 or D.shape != X.shape[-1:]:
        D = np.broadcast_to(D, X.shape)  # one half-width per state: the shapes must agree
    Gs = None
    if generators is not None:
        Gs = np.asarray(generators, float)
        Gs = np.broadcast_to(Gs.reshape((1,) * (3 - Gs.ndim) + Gs.shape), (X.shape[0], *Gs.shape[-2:]))
    E = X - cert.center
    if cert.V_spec["kind"] == "quadratic":
        # the supervisor calls this once a decision with one state (≤ 50 µs in all): few numpy calls
        P = np.asarray(cert.V_spec["P"], float)
        v = ((E @ P) * E).sum(axis=1)
        r = np.sqrt(np.maximum(v, 0.0)) + D @ np.sqrt(np.maximum(P.diagonal(), 0.0))
        if Gs is not None:
            r = r + np.sqrt(np.maximum(np.einsum("nim,ij,njm->nm", Gs, P, Gs), 0.0)).sum(axis=1)
        ok = r * r <= cert.level
        if cert.domain is None:
            return ok
        D = np.broadcast_to(D, X.shape)
        return ok & _inside_domain(cert, X, D if Gs is None else D + np.abs(Gs).sum(axis=2))
    D = np.broadcast_to(D, X.shape)
    if Gs is not None:
        D = D + np.abs(Gs).sum(axis=2)
    _, v_hi = _interval_poly(cert.V_spec["exponents"], cert.V_spec["coefficients"], E - D, E + D)
    return (v_hi <= cert.level) & _inside_domain(cert, X, D)


def _inside_domain(cert: Certificate, X, D) -> np.ndarray:
    """Whether each box ``X ± D`` lies inside the certificate's ``domain`` (all True without one)."""
    if cert.domain is None:
        return np.ones(X.shape[0], bool)
    A, lo, hi = domain_slabs(cert.domain, cert.center, cert._limits)
    W, w = (X - cert.center) @ A.T, D @ np.abs(A).T
    return np.all((W - w >= lo) & (W + w <= hi), axis=1)


def in_slabs(E, A, lo, hi) -> np.ndarray:
    """Which rows of ``E`` lie in every slab ``lo ≤ A e ≤ hi``."""
    W = E @ A.T
    return np.all((W >= lo) & (W <= hi), axis=1)


def domain_slabs(domain: dict, center, limits=None) -> tuple:
    """A statistical set's ``domain`` as slabs ``lo ≤ A (x − center) ≤ hi`` (rows of ``A``): the
    box's four, the thin slab's, one for each cut a failed test made, and (``input_limits``, with
    ``limits`` = ``(A, x0, lo, hi)`` of :func:`limits_of` or :func:`command_slabs` about ``x0``)
    one for each command (an infinite end stays infinite). The one statement of what a domain
    is, for :meth:`Certificate.contains`, :func:`inside_box` and the statistical sampler."""
    box = np.asarray(domain["box"], float)
    rows, lo, hi = [np.eye(4)], [-box], [box]
    for s in ([domain["slab"]] if domain.get("slab") is not None else []) + list(domain.get("cuts") or []):
        rows.append(np.asarray(s["normal"], float).reshape(1, 4))
        lo.append([float(s["range"][0])])
        hi.append([float(s["range"][1])])
    if domain.get("input_limits") and limits is not None:
        A, x0, l_u, h_u = limits
        off = A @ (np.asarray(center, float) - np.asarray(x0, float))  # to A (x − center)
        rows.append(A)
        lo.append(l_u - off)
        hi.append(h_u - off)
    return np.concatenate(rows), np.concatenate(lo), np.concatenate(hi)


def command_slabs(aircraft, controller, about=None) -> tuple:
    """The commands' limits as slabs ``lo ≤ A (x − about) ≤ hi``, one row of ``A`` (m, 4) per
    command: the commands are affine in the state, ``u = u_ref − G (x − x_ref)``, so
    ``A = −G`` and the bounds are the limits less the commands at ``about`` (default ``x_ref``).
    An infinite limit stays infinite. The one statement of that rule, for the certificates'
    domains, the statistical fit and sampler, and the SOS program's margins."""
    G = np.asarray(controller.gain, float).reshape(-1, 4)
    x0 = np.asarray(controller.x_ref if about is None else about, float)
    u0 = controller.control(x0)
    return -G, np.asarray(aircraft.u_lower, float) - u0, np.asarray(aircraft.u_upper, float) - u0


def limits_of(controller) -> tuple:
    """``(A, x0, lo, hi)``: the commands' limits as slabs ``lo ≤ A (x − x0) ≤ hi``
    (:func:`command_slabs` about ``x0 = x_ref``), what a domain's input-limit test needs."""
    A, lo, hi = command_slabs(controller.aircraft, controller)
    return A, np.asarray(controller.x_ref, float), lo, hi
