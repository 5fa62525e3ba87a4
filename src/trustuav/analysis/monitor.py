"""Monitoring the closed loop along a trajectory (paper eqs. 11-18, docs/model.md#monitoring).

At each state x the closed loop ``f_G(x) = f(x, u_ref − G (x − x_ref))`` has the Jacobian
A_G(x), which differs from the nominal ``A0 = A − B G`` by the *error matrix*

    E_G(x) = A_G(x) − A0                                   (paper eq. 16)

By Bauer-Fike (paper eq. 17) every eigenvalue of A_G(x) lies within κ(V)·σmax(E) of an
eigenvalue of A0, so ``σmax(E) < R/κ(V)`` with ``R = min |Re λ(A0)|`` guarantees that
A_G(x) is Hurwitz (paper eq. 18). That test is sufficient, not necessary; the eigenvalues
themselves are reported too (Theorem 1). The Krasovskii function ``V_K = ½ fᵀ P f`` with
``A0ᵀP + P A0 = −I`` must decrease along a verified trajectory (paper eq. 13).

Everything is evaluated in one batch over the samples (``jax.vmap``).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from .. import _checks as check
from .._numerics import ShortRepr
from ..controllers.controller import Controller, controller_arg
from ..errors import ArgumentError

__all__ = ["Monitor", "error_matrix", "monitor", "monitor_trajectory"]


@dataclass(frozen=True, eq=False, repr=False)
class Monitor(ShortRepr):
    """Paper eqs. 13-18 evaluated at each sample of a trajectory.

    Attributes
    ----------
    time : ndarray, shape (N,)
    states : ndarray, shape (N, 4)
    controller : tuple of str, length N
        The controller whose closed loop is examined at each sample.
    jacobian : ndarray, shape (N, 4, 4)
        A_G(x).
    eigenvalues : ndarray of complex, shape (N, 4)
        Of A_G(x), solved on first use (:func:`trustuav.engine.eigenvalues_blocks`): the
        σmax(t) curves of the criterion never need them.
    A0 : ndarray, shape (N, 4, 4)
        The nominal closed loop A − B G of the controller examined at each sample.
    sigma_max : ndarray, shape (N,)
        σmax(E_G(x)), the 2-norm of the error matrix E_G(x) = A_G(x) − A0, computed on first
        use (:func:`trustuav.engine.sigma_blocks`): it is most of the monitoring cost, and a
        verification never reads it.
    kappa : ndarray, shape (N,)
        κ(V) of the active controller's A0.
    bauer_fike_radius : ndarray, shape (N,)
        R/κ of the active controller.
    V_K, V_K_dot : ndarray, shape (N,)
        Krasovskii function and its time derivative.
    f_norm : ndarray, shape (N,)
        ‖f_G(x)‖₂.
    """

    time: np.ndarray
    states: np.ndarray
    controller: tuple[str, ...]
    jacobian: np.ndarray
    A0: np.ndarray
    kappa: np.ndarray
    bauer_fike_radius: np.ndarray
    V_K: np.ndarray
    V_K_dot: np.ndarray
    f_norm: np.ndarray

    @cached_property
    def sigma_max(self) -> np.ndarray:
        """σmax(E_G(x)) per sample, shape (N,)."""
        from ..engine._api import sigma_blocks

        return sigma_blocks(self.jacobian - self.A0)

    @cached_property
    def eigenvalues(self) -> np.ndarray:
        """Eigenvalues of A_G(x) per sample, shape (N, 4), complex."""
        from ..engine._api import eigenvalues_blocks

        return eigenvalues_blocks(self.jacobian)

    @property
    def margin(self) -> np.ndarray:
        """R/κ − σmax(E): positive where Bauer-Fike guarantees a Hurwitz A_G(x)."""
        return self.bauer_fike_radius - self.sigma_max

    @property
    def guaranteed(self) -> np.ndarray:
        """σmax(E) < R/κ at each sample (paper eq. 18)."""
        return self.margin > 0

    @property
    def max_real_eig(self) -> np.ndarray:
        """Largest real part of the eigenvalues of A_G(x), per sample."""
        return self.eigenvalues.real.max(axis=1)

    @property
    def hurwitz(self) -> np.ndarray:
        return self.max_real_eig < 0

    @property
    def krasovskii_decreasing(self) -> np.ndarray:
        """V̇_K < 0, where f ≠ 0 (at an equilibrium both V_K and V̇_K vanish)."""
        return (self.V_K_dot < 0) | (self.f_norm < 1e-9)

    def at(self, t: float) -> int:
        """Index of the last sample at time ``t`` (a finite number, s).

        Raises
        ------
        ArgumentError
            When ``t`` is not a finite number; when it is not a sample time (an error that is
            a ``KeyError`` too).
        """
        t = check.real(t, "t")
        hits = np.nonzero(np.isclose(self.time, t, rtol=0, atol=1e-9))[0]
        if hits.size == 0:
            span = f" (samples from {self.time[0]:g} to {self.time[-1]:g} s)" if self.time.size else ""
            raise check.NotFound(f"t = {t:g} s is not a sample of this monitor{span}", check.name("t"))
        return int(hits[-1])

    def to_dict(self) -> dict:
        return {
            "t": self.time.tolist(),
            "controller": list(self.controller),
            "sigma_max": self.sigma_max.tolist(),
            "bauer_fike_radius": self.bauer_fike_radius.tolist(),
            "guaranteed": self.guaranteed.tolist(),
            "margin": self.margin.tolist(),
            "max_real_eig": self.max_real_eig.tolist(),
            "eigenvalues": [[[float(z.real), float(z.imag)] for z in row] for row in self.eigenvalues],
            "V_K": self.V_K.tolist(),
            "V_K_dot": self.V_K_dot.tolist(),
        }


def error_matrix(controller: Controller, x) -> np.ndarray:
    """E_G(x) = A_G(x) − A0 at one state (paper eq. 16).

    Parameters
    ----------
    controller : Controller
    x : array_like, shape (4,)
        ``[V, alpha, theta, q]``.
    """
    controller_arg(controller)
    x = check.state_arg(x, "x")
    J, *_ = _one(controller, x[None, :])
    return J[0] - controller.A0


def _one(controller: Controller, X: np.ndarray):
    from ..engine._api import evaluate_blocks

    ev = evaluate_blocks(controller.aircraft.params, controller.gains, X, sigma=False)
    return ev.jacobian, ev.V_K, ev.V_K_dot, ev.f_norm


def monitor(controller: Controller, states, time=None) -> Monitor:
    """Evaluate paper eqs. 13-18 for ``controller`` at each row of ``states``.

    Parameters
    ----------
    controller : Controller
    states : array_like, shape (N, 4)
    time : array_like, shape (N,), optional
        Sample times, s (default 0, 1, 2, ...).
    """
    controller_arg(controller)  # every argument, named in any error, before any work
    _check_states(states, time)
    X = np.atleast_2d(np.asarray(states, dtype=float))
    if X.shape[1] != 4:
        raise ValueError(f"states must have 4 columns [V, alpha, theta, q], got shape {X.shape}")
    t = np.arange(X.shape[0], dtype=float) if time is None else np.asarray(time, dtype=float)
    J, V, V_dot, fn = _one(controller, X)
    N = X.shape[0]
    return Monitor(
        time=t,
        states=X,
        controller=(controller.name,) * N,
        jacobian=J,
        A0=np.broadcast_to(controller.A0, (N, 4, 4)),
        kappa=np.full(N, controller.kappa),
        bauer_fike_radius=np.full(N, controller.bauer_fike_radius),
        V_K=V,
        V_K_dot=V_dot,
        f_norm=fn,
    )


def monitor_trajectory(trajectory) -> Monitor:
    """:func:`monitor` along a :class:`~trustuav.analysis.simulate.Trajectory`, each sample examined
    under the controller active there.

    Parameters
    ----------
    trajectory : Trajectory
    """
    from .simulate import Trajectory

    check.instance(trajectory, "trajectory", Trajectory, "a Trajectory (trustuav.simulate())")
    parts = []
    active = np.array(trajectory.active, dtype=object)
    for name in dict.fromkeys(trajectory.active):
        idx = np.flatnonzero(active == name)
        parts.append(
            (
                idx,
                monitor(trajectory.controllers[name], trajectory.states[idx], trajectory.time[idx]),
            )
        )
    N = trajectory.time.size
    fields = {}
    for key in (
        "jacobian",
        "A0",
        "kappa",
        "bauer_fike_radius",
        "V_K",
        "V_K_dot",
        "f_norm",
    ):
        first = getattr(parts[0][1], key)
        arr = np.empty((N, *first.shape[1:]), dtype=first.dtype)
        for idx, m in parts:
            arr[idx] = getattr(m, key)
        fields[key] = arr
    return Monitor(time=trajectory.time, states=trajectory.states, controller=trajectory.active, **fields)


def _check_states(states, time) -> None:
    """``states`` rows of [V, alpha, theta, q] with V > 0 (at most MAX_SAMPLES), and ``time``
    one time per row."""
    X = np.asarray(states) if not isinstance(states, (str, bytes)) else states
    shape = (4,) if getattr(X, "ndim", 2) == 1 else (None, 4)
    X = np.atleast_2d(check.array(states, "states", shape, what="rows of [V, alpha, theta, q]"))
    if X.shape[0] == 0:
        raise ArgumentError(f"{check.name('states')} has no rows", check.name("states"))
    check.bounded(X.shape[0], "states", check.MAX_SAMPLES, "rows")
    if np.any(X[:, 0] <= 0):
        raise ArgumentError(
            f"{check.name('states')}: every airspeed V must be positive (the model divides by V)",
            check.name("states"),
        )
    if time is not None:
        check.array(time, "time", (X.shape[0],), what="one time per row of states")
