"""The supervisor's settings: how it verifies and waits, each number's range and default
stated once (:data:`SETTINGS_RANGES`), read by :class:`Settings` and by the mission schema."""

from __future__ import annotations

import math
from dataclasses import dataclass

from ..errors import TrustUAVError

__all__ = ["POLICIES", "SETTINGS_RANGES", "Range", "Settings"]

POLICIES = ("check", "saturate")


@dataclass(frozen=True)
class Range:
    """A setting's default and the numbers it accepts: finite, ``> gt``, ``≥ ge``, ``< lt``,
    ``≤ le`` (those given), an integer where ``integer``; ``unit`` for messages. The
    :class:`Settings` dataclass checks itself with it, and the mission schema's pydantic
    ``Field`` bounds and defaults are read from it (:meth:`bounds`)."""

    default: float | int
    unit: str = ""
    gt: float | None = None
    ge: float | None = None
    lt: float | None = None
    le: float | None = None
    integer: bool = False

    def bounds(self) -> dict:
        """The bounds as pydantic ``Field`` keywords."""
        return {k: getattr(self, k) for k in ("gt", "ge", "lt", "le") if getattr(self, k) is not None}

    def describe(self) -> str:
        """``"a positive number"``, ``"a number ≥ 0"``, ``"an integer in [2, 2001]"``, ..."""
        if self.integer and self.ge is not None and self.le is not None:
            text = f"an integer in [{self.ge:g}, {self.le:g}]"
        else:
            text = "a positive number" if self.gt == 0 else "a number"
            if self.gt not in (None, 0):
                text += f" > {self.gt:g}"
            if self.ge is not None:
                text += f" ≥ {self.ge:g}"
            if self.lt is not None:
                text += f" < {self.lt:g}"
            if self.le is not None:
                text += f" ≤ {self.le:g}"
        return text + (f" ({self.unit})" if self.unit else "")

    def check(self, name: str, v) -> None:
        """Raise :class:`TrustUAVError` unless ``v`` is in the range."""
        kind = int if self.integer else (int, float)
        ok = isinstance(v, kind) and not isinstance(v, bool) and math.isfinite(v)
        ok = ok and (self.gt is None or v > self.gt) and (self.ge is None or v >= self.ge)
        ok = ok and (self.lt is None or v < self.lt) and (self.le is None or v <= self.le)
        if not ok:
            raise TrustUAVError(f"{name} must be {self.describe()}, got {v!r}")


SETTINGS_RANGES = {
    "horizon": Range(10.0, "s", gt=0, le=600),
    "samples": Range(26, ge=2, le=2001, integer=True),
    "tolerance": Range(1e-4, gt=0),
    "rtol": Range(1e-7, gt=0, lt=1),
    "atol": Range(1e-9, gt=0, lt=1),
    "recheck": Range(1.0, "s", ge=0.01),
    "timeout": Range(10.0, "s", ge=0),
    "settle": Range(1e-3, gt=0),
    "max_candidates": Range(4, ge=1, le=64, integer=True),
}
"""The supervisor's numeric settings, each range and default stated once: :class:`Settings`
and the ``[verification]`` table of a mission file (:mod:`trustuav.supervisor.mission`)."""
_R = SETTINGS_RANGES


@dataclass(frozen=True)
class Settings:
    """How the supervisor verifies and waits.

    Attributes
    ----------
    horizon : float
        Each candidate is flown this long from the decision state, s.
    samples : int
        Monitoring samples per verification flight (A_G(x) Hurwitz, inputs).
    tolerance : float
        Converged: ‖x − x_a‖₂ below this over the last quarter of the horizon.
    rtol, atol : float
        Solver tolerances of the verification and of the flown aircraft.
    input_policy : {"check", "saturate"}
        ``check``: a command outside the limits (anywhere along the flight: the crossing is
        found at the solver step that crosses it) makes a switch untrustable; ``saturate``:
        the aircraft flies clipped commands and must still converge.
    recheck, timeout : float
        A deferred instruction is re-checked every ``recheck`` s and rejected ``timeout`` s
        after it arrived.
    settle : float
        The active FCM is at steady state (eq. 20, SSTT) when ‖x − x_a‖₂ is below this;
        otherwise in its transient (eq. 19, TTT).
    max_candidates : int
        How many ranked candidates one decision verifies (one batched call).
    two_hop : bool
        Look for a route through an intermediate FCM when no direct switch verifies.
    track_variants : bool
        Under uncertainty, also verify each variant from the state *it* would be in, had it
        flown the schedule so far (the supervisor keeps that bank of states, flying it forward
        at each decision), besides from the measured state: the schedule then holds for every
        variant, not only for the aircraft that flew it.
    x_lower, x_upper : tuple of 4 floats
        State bounds on [V, α, θ, q] for verification and flight (±inf: none; the
        aircraft's envelope always applies).
    """

    horizon: float = _R["horizon"].default
    samples: int = _R["samples"].default
    tolerance: float = _R["tolerance"].default
    rtol: float = _R["rtol"].default
    atol: float = _R["atol"].default
    input_policy: str = "check"
    recheck: float = _R["recheck"].default
    timeout: float = _R["timeout"].default
    settle: float = _R["settle"].default
    max_candidates: int = _R["max_candidates"].default
    two_hop: bool = True
    track_variants: bool = True
    x_lower: tuple = (-math.inf,) * 4
    x_upper: tuple = (math.inf,) * 4

    def __post_init__(self):
        if self.input_policy not in POLICIES:
            raise TrustUAVError(f"input_policy must be one of {POLICIES}, got {self.input_policy!r}")
        for k, r in SETTINGS_RANGES.items():
            r.check(k, getattr(self, k))
