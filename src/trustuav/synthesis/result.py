"""A synthesis's result, checked independently of the optimiser: the engine's Newton solve
gives the FCM it flies, and 30 s flights of the transients (:func:`transients`) the inputs
along them (:func:`result_of`); where those leave the limits between the optimiser's samples,
the search is run again with a wider margin (:func:`checked`)."""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from .. import _checks as check
from ..controllers.controller import Controller
from ..controllers.methods import lfc
from ..errors import TrustUAVError
from .search import CT_MARGIN, Search

__all__ = ["Synthesis", "SynthesisError", "checked", "controller_of", "result_of", "transients"]


class SynthesisError(TrustUAVError):
    """The search found no controller of the family flying γ* within the limits, or (with
    ``proof``) no steady flight at γ* exists within the limits at all.

    Attributes
    ----------
    nearest : float or None
        The flight-path angle nearest γ* that the search reached within the limits, rad.
    result : Synthesis or None
        The controller that flies ``nearest``.
    proof : trustuav.model.trim.SteadyFlightProof or None
        Where a trim sweep rules γ* out (:func:`trustuav.model.trim.no_steady_flight`), how; None
        where only the search failed (no proof of absence).
    """

    def __init__(self, message: str, nearest: float | None = None, result=None, proof=None):
        super().__init__(message)
        self.nearest = nearest
        self.result = result
        self.proof = proof


@dataclass(frozen=True, eq=False)
class Synthesis:
    """A synthesised LFC and the FCM it flies, checked independently of the optimiser.

    Attributes
    ----------
    controller : Controller
    fcm : FCM
        Its auxiliary equilibrium (the engine's Newton solve, not the optimiser's).
    gamma_target : float
    starts : ndarray, shape (S, 4)
        The states whose transients were covered.
    min_CT : float
        The least C_T over the covered transients (30 s each, sampled every 0.01 s).
    min_CT_start : int
        Which start gave it; ``min_CT_time`` when, s.
    delta_e_range : (float, float)
        The elevator's range over the same transients, rad.
    objective : str
    elapsed : float
        Wall time of the synthesis, s.
    search : dict
        Multistart statistics.
    """

    controller: Controller
    fcm: object
    gamma_target: float
    starts: np.ndarray
    min_CT: float
    min_CT_start: int
    min_CT_time: float
    delta_e_range: tuple
    objective: str
    elapsed: float
    search: dict = field(default_factory=dict)

    @property
    def gamma(self) -> float:
        return self.fcm.gamma

    @property
    def kappa(self) -> float:
        return self.controller.kappa

    def to_dict(self) -> dict:
        c = self.controller
        return {
            "gain": c.gain.tolist(),
            "poles": [[float(p.real), float(p.imag)] for p in c.poles],
            "kappa": c.kappa,
            "reference": {"x": c.x_ref.tolist(), "u": c.u_ref.tolist()},
            "gamma": self.fcm.gamma,
            "state": self.fcm.state.tolist(),
            "min_CT": self.min_CT,
            "name": c.name,
            "gamma_target": self.gamma_target,
            "gamma_error": self.fcm.gamma - self.gamma_target,
            "input": self.fcm.input.tolist(),
            "climb_rate": self.fcm.climb_rate,
            "fcm": self.fcm.fcm,
            "bauer_fike_radius": c.bauer_fike_radius,
            "min_CT_start": self.starts[self.min_CT_start].tolist(),
            "min_CT_time": self.min_CT_time,
            "delta_e_range": list(self.delta_e_range),
            "starts": self.starts.tolist(),
            "w": [[[z.real, z.imag] for z in wi] for wi in c.info.get("w", [])],
            "objective": self.objective,
            "elapsed_s": self.elapsed,
            "search": self.search,
        }


def transients(controller: Controller, starts, *, horizon: float = 30.0, dt: float = 0.01):
    """Fly ``controller`` alone from each row of ``starts`` (S, 4) for ``horizon`` s, with the
    engine's batched kernel. Returns ``(t (N,), X (S, N, 4), U (S, N, 2), status (S,))``."""
    from ..engine._api import broadcast, capacity, run_chunked
    from ..engine._kernel import flight_batch

    X0 = np.atleast_2d(check.vector(starts, "starts", 4, batch=True, what="[V, alpha, theta, q]"))
    S = X0.shape[0]
    horizon, dt = check.positive(horizon, "horizon"), check.positive(dt, "dt")
    check.samples(horizon / dt + 1, f"a flight of {horizon:g} s every {dt:g} s", "lengthen dt or shorten it")
    n = round(horizon / dt) + 1
    t = np.linspace(0.0, horizon, n)
    pad = np.full(capacity(n), horizon)
    pad[:n] = t
    ac = controller.aircraft
    full = lambda v: np.full(S, float(v))  # noqa: E731
    args = (
        broadcast(ac.params, S),
        broadcast(controller.gains, S),
        np.hstack([X0, np.zeros((S, 2))]),
        full(0.0),
        full(horizon),
        np.broadcast_to(pad, (S, pad.size)),
        full(1e-9),
        full(1e-11),
        np.full((S, 4), -np.inf),
        np.full((S, 4), np.inf),
        full(0.0),
    )
    fl = run_chunked(flight_batch, args, S, solver="tsit5", max_steps=200_000)
    X = fl.ys[:, :n, :4]
    U = controller._control(X.reshape(-1, 4)).reshape(S, n, 2)
    return t, X, U, fl.status


def controller_of(sr: Search, z, name: str, method_info: dict) -> Controller:
    """The LFC at the search's free parameters ``z``, with ``method_info`` in its info."""
    poles, w = sr.poles_w(z)
    c = lfc(sr.model, poles, w, name=name)
    c.info.update(method_info)
    return c


def result_of(sr, z, name, gamma_t, starts, objective, t_start, stats, *, horizon=30.0) -> Synthesis:
    """The result at ``z``, checked independently of the optimiser: the FCM by the engine's
    Newton solve, and the least C_T and δe's range along ``horizon`` s flights from ``starts``."""
    from ..analysis.equilibria import auxiliary_equilibrium

    c = controller_of(sr, z, name, {"synthesis": {"gamma_target": gamma_t, "objective": objective}})
    stats = {**stats, "z": np.asarray(z, float).tolist()}
    fcm = auxiliary_equilibrium(c)
    t, _, U, _ = transients(c, starts, horizon=horizon)
    ct = U[:, :, 0]
    i, k = np.unravel_index(np.nanargmin(ct), ct.shape)
    return Synthesis(
        controller=c,
        fcm=fcm,
        gamma_target=float(gamma_t),
        starts=np.asarray(starts, float),
        min_CT=float(ct[i, k]),
        min_CT_start=int(i),
        min_CT_time=float(t[k]),
        delta_e_range=(float(np.nanmin(U[:, :, 1])), float(np.nanmax(U[:, :, 1]))),
        objective=objective,
        elapsed=time.perf_counter() - t_start,
        search=stats,
    )


def checked(sr, z, name, g_t, S, objective, t_start, stats):
    """:func:`result_of`, and where the independent 30 s flights find an input outside its limits
    between the optimiser's samples, the search again with the margin widened by the deficit."""
    margin0 = sr.margin
    try:
        for _ in range(3):
            r = result_of(sr, z, name, g_t, S, objective, t_start, stats)
            deficit = max(sr.lo[0] - r.min_CT, sr.lo[1] - r.delta_e_range[0], r.delta_e_range[1] - sr.hi[1])
            if deficit <= 0:
                return r
            sr.margin += deficit + CT_MARGIN
            z, v = sr.run(z, flights=True)
            if not sr.feasible(v, True):
                return None
        return None
    finally:
        sr.margin = margin0
