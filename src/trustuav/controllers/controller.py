"""The Controller: a state-feedback gain ``G`` (2×4) on one linear model, with the control law

    u = u_ref − G (x − x_ref)

and the nominal closed loop ``A0 = A − B G`` (paper eq. 15), with ``A`` and ``B`` the model's
own linearisation at ``(x_ref, u_ref)``; its poles, κ(V) and Bauer-Fike radius (eqs. 17-18).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property

import numpy as np
import scipy.linalg

from .. import _checks as check
from .._numerics import unit_eigvecs
from ..errors import ArgumentError
from ..model.aircraft import Aircraft
from ..model.linearize import LinearModel
from .poles import format_pole

__all__ = ["Controller", "controller_arg"]

_METHODS = ("given", "lfc", "robust", "lqr")
"""How a gain was designed (:attr:`Controller.method`)."""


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

    def __post_init__(self) -> None:
        # Every field checked, each error naming it: a few microseconds, once per design.
        check.text(self.name, "name")
        check.instance(self.model, "model", LinearModel, "a LinearModel (trustuav.linearize())")
        n, m = self.model.B.shape  # states, inputs
        gain = self.gain
        if not (type(gain) is np.ndarray and gain.dtype == float and gain.shape == (m, n)):
            gain = check.array(gain, "gain", (m, n), what=f"a {m}x{n} gain matrix (inputs x states)")
        elif not np.isfinite(gain).all():
            raise ArgumentError(f"gain must hold finite numbers, got {gain.tolist()}", check.name("gain"))
        object.__setattr__(self, "gain", gain)
        check.choice(self.method, "method", _METHODS)
        if self.requested_poles is not None:
            poles = check.complex_array(self.requested_poles, "requested_poles", (None,), what="1-D poles")
            object.__setattr__(self, "requested_poles", poles)
        check.instance(self.info, "info", dict, "a dict")

    def __repr__(self) -> str:
        try:
            poles = ", ".join(format_pole(complex(p)) for p in self.poles)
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
        """``u = u_ref − G (x − x_ref)``, unsaturated (rows of ``x`` give rows of ``u``).

        ``x`` is 4 finite numbers ``[V, alpha, theta, q]`` or rows of them (shape (N, 4)); an
        :class:`~trustuav.errors.ArgumentError` naming ``x`` otherwise.
        """
        return self._control(check.vector(x, "x", 4, batch=True, what="[V, alpha, theta, q] (4 numbers)"))

    def _control(self, x) -> np.ndarray:
        """:meth:`control` unchecked, for arrays trustuav built itself (they may hold the NaN
        rows of a flight that stopped)."""
        from ..engine._dynamics import control_law

        return control_law(self.gains, np.asarray(x, float))

    def to_control(self):
        """The nominal linear closed loop as a python-control ``StateSpace``.

        ``Δẋ = A0 Δx + B v`` with ``Δu = −G Δx + v``; outputs are the states.
        """
        import control

        from ..model.aircraft import STATE_NAMES

        n, m = self.model.B.shape
        return control.ss(
            self.A0,
            self.model.B,
            np.eye(n),
            np.zeros((n, m)),
            states=list(STATE_NAMES),
            inputs=[f"v_{s}" for s in self.model.aircraft.input_names],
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


def controller_arg(value, arg: str = "controller") -> Controller:
    """``value`` if it is a :class:`Controller`, else an ArgumentError naming ``arg``."""
    return check.instance(
        value, arg, Controller, "a Controller (trustuav.paper_controllers(), lfc, lqr, ...)"
    )
