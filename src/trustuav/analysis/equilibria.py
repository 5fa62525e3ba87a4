"""Auxiliary equilibria and flight control modes (paper eq. 10, Table 1, Definition 4).

The paper's reference point is not an exact equilibrium of the nonlinear model, so each
gain G settles where its own closed loop balances, ``f(x_a, u_ref − G (x_a − x_ref)) = 0``:
its *auxiliary equilibrium* x_a(G). The flight-path angle γ = θ_a − α_a there makes the
gain's *flight control mode* (FCM): an ascent, a descent or a hold (docs/model.md#flight-control-modes).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .. import _checks as check
from .._numerics import ShortRepr
from ..controllers.controller import Controller, controller_arg
from ..errors import EquilibriumError

__all__ = ["FCM", "LABEL_NOTE", "auxiliary_equilibrium", "classify_fcm"]

HOLD_TOLERANCE = 1e-3
"""|γ| below this (rad, about 0.06°) is an altitude hold."""

LABEL_NOTE = (
    "The paper labels an FCM by the sign of dZ_i/dX_i = -tan(theta - alpha), with Z_i the NED "
    "down coordinate, and calls a positive slope an 'Ascent'. A positive dZ_i/dX_i is a loss "
    "of altitude, so the paper's 'Ascent' is physically a descent (gamma < 0) and its "
    "'Descent' a climb (gamma > 0). trustuav's fcm field is the physical mode; paper_label "
    "is the paper's word."
)


def classify_fcm(gamma: float, tol: float = HOLD_TOLERANCE) -> tuple[str, str]:
    """``(physical mode, paper's label)`` for flight-path angle ``gamma`` (rad).

    The physical mode is ``"ascent"`` for γ > tol, ``"descent"`` for γ < −tol, else
    ``"hold"``. The paper's label follows dZ_i/dX_i = −tan γ (see :data:`LABEL_NOTE`).

    Parameters
    ----------
    gamma : float
        Flight-path angle θ − α at the auxiliary equilibrium, rad.
    tol : float
        |γ| below this (rad) is a hold.
    """
    gamma = check.real(gamma, "gamma")
    tol = check.nonnegative(tol, "tol", " rad")
    if gamma > tol:
        return "ascent", "Descent"
    if gamma < -tol:
        return "descent", "Ascent"
    return "hold", "Hold"


@dataclass(frozen=True, eq=False, repr=False)
class FCM(ShortRepr):
    """A flight control mode: a controller and the auxiliary equilibrium it flies to.

    Attributes
    ----------
    controller : Controller
    state : ndarray, shape (4,)
        x_a, the exact solution of paper eq. 10.
    input : ndarray, shape (2,)
        ``u_ref − G (x_a − x_ref)``, the steady inputs.
    linear_prediction : ndarray, shape (4,)
        ``x_ref − A0⁻¹ f(x_ref, u_ref)``, the first-order estimate, for comparison.
    residual_norm : float
        ‖f_G(x_a)‖₂.
    gamma : float
        θ_a − α_a, rad; positive climbs.
    fcm : str
        ``"ascent"``, ``"descent"`` or ``"hold"`` (physical).
    paper_label : str
        The paper's label (``"Ascent"``/``"Descent"``/``"Hold"``), from dZ_i/dX_i.
    eigenvalues : ndarray of complex
        Of A_G(x_a); all in the open left half plane when x_a is asymptotically stable.
    """

    controller: Controller
    state: np.ndarray
    input: np.ndarray
    linear_prediction: np.ndarray
    residual_norm: float
    gamma: float
    fcm: str
    paper_label: str
    eigenvalues: np.ndarray

    @property
    def name(self) -> str:
        return self.controller.name

    @property
    def stable(self) -> bool:
        return bool(np.all(self.eigenvalues.real < 0))

    @property
    def climb_rate(self) -> float:
        """ḣ = V sin γ at x_a, m/s."""
        return float(self.state[0] * np.sin(self.gamma))

    @property
    def input_violation(self) -> np.ndarray:
        """How far each steady input ``[CT, delta_e]`` is outside the aircraft's limits (0 inside)."""
        return np.asarray(self.controller.aircraft.input_violation(self.input), float)

    @property
    def within_limits(self) -> bool:
        """Whether the steady inputs at x_a are within the aircraft's limits: an FCM that needs,
        say, C_T < 0 cannot be flown."""
        return bool(np.all(self.input_violation == 0))

    def to_dict(self) -> dict:
        return {
            "state": self.state.tolist(),
            "gamma": self.gamma,
            "fcm": self.fcm,
            "paper_label": self.paper_label,
            "linear_prediction": self.linear_prediction.tolist(),
            "input": self.input.tolist(),
            "residual_norm": self.residual_norm,
            "climb_rate": self.climb_rate,
            "stable": self.stable,
            "within_limits": self.within_limits,
            "input_violation": self.input_violation.tolist(),
        }


def auxiliary_equilibrium(
    controller: Controller, *, hold_tolerance: float = HOLD_TOLERANCE, tol: float = 1e-10
) -> FCM:
    """Solve paper eq. 10 for x_a(G) exactly, from the linear prediction.

    Parameters
    ----------
    controller : Controller
    hold_tolerance : float
        |γ| (rad) below which the FCM is a hold.
    tol : float
        Largest acceptable residual.

    Raises
    ------
    EquilibriumError
        When the solve does not converge, or lands outside the aircraft's envelope.
    """
    controller_arg(controller)  # every argument, named in any error, before any work
    check.nonnegative(hold_tolerance, "hold_tolerance", " rad")
    check.positive(tol, "tol")
    c = controller
    ac = c.aircraft
    try:
        lin = c.x_ref - np.linalg.solve(c.A0, c.model.f_ref)
    except np.linalg.LinAlgError:
        raise EquilibriumError(
            f"A - B G of {c.name} is singular: the closed loop has no isolated equilibrium"
        ) from None
    from ..engine._analysis import equilibrium_batch
    from ..engine._api import broadcast

    x_a, res, J = equilibrium_batch(
        broadcast(ac.params, 1), broadcast(c.gains, 1), lin[None], np.full(1, 1e-13), np.full(1, 1e-14)
    )
    x_a, res, J = np.array(x_a)[0], float(np.asarray(res)[0]), np.asarray(J)[0]
    if not (np.isfinite(res) and res < tol):
        raise EquilibriumError(
            f"no auxiliary equilibrium found for {c.name} near the linear prediction "
            f"{np.round(lin, 6).tolist()} (residual {res:.3g})"
        )
    why = ac.envelope_violation(x_a)
    if why is not None:
        raise EquilibriumError(f"the auxiliary equilibrium of {c.name} is outside the envelope: {why}")
    gamma = float(x_a[2] - x_a[1])
    fcm, label = classify_fcm(gamma, hold_tolerance)
    eig = np.linalg.eigvals(J)
    return FCM(c, x_a, c.control(x_a), lin, res, gamma, fcm, label, eig)
