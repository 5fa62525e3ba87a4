"""Instructions a higher-level planner sends, and when they arrive.

An instruction names what the UAV should do (``do``) and, optionally, when it arrives: at a
fixed time (``at``) or when a condition holds (``when``). Without either it arrives at the
supervisor's next :meth:`~trustuav.supervisor.Supervisor.step`. Instructions are issued in
the order given: one with a trigger waits until every instruction before it has arrived.

=========  =============================================================  ===================
``do``     meaning                                                        keys
=========  =============================================================  ===================
climb      any ascent FCM (γ > 0)
descend    any descent FCM (γ < 0)
hold       a hold FCM (|γ| < hold tolerance); without one, the FCM with
           the smallest |γ|, said so in the log
gamma      an FCM with γ within ``tolerance`` of ``gamma`` (rad)          gamma, tolerance
altitude   climb or descend to ``altitude`` (m), then hold on arrival     altitude
fcm        one of the named FCMs, in the planner's order of preference    fcm (a name or list)
=========  =============================================================  ===================

``when`` takes one condition: ``altitude_above``, ``altitude_below`` (m), ``since_switch``
(s since the last switch, or since the start) or ``since_previous`` (s since the previous
instruction arrived). An instruction with ``when`` is armed only once the instructions before
it are done (met, or rejected; an altitude target is met on arrival); one with ``at`` arrives
at its time whatever is going on, and supersedes what is still pending.

``altitude`` with ``fastest = true`` (the default): when the active FCM already flies the
right way, FCMs that climb (or descend) faster are verified first, and the UAV stays on the
active one when none of them verifies.
"""

from __future__ import annotations

from typing import Annotated, Literal

from pydantic import BaseModel, ConfigDict, Field, TypeAdapter, ValidationError, model_validator

from ..errors import TrustUAVError

__all__ = [
    "KINDS",
    "Altitude",
    "Climb",
    "Descend",
    "Gamma",
    "Hold",
    "Instruction",
    "Switch",
    "When",
    "describe",
    "parse_instruction",
]

KINDS = ("climb", "descend", "hold", "gamma", "altitude", "fcm")


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, strict=True, allow_inf_nan=False)


class When(_Strict):
    """Exactly one condition; the instruction arrives at the first step where it holds."""

    altitude_above: float | None = None
    altitude_below: float | None = None
    since_switch: float | None = Field(default=None, ge=0)
    since_previous: float | None = Field(default=None, ge=0)

    @model_validator(mode="after")
    def _one(self) -> When:
        set_ = [k for k, v in self.__dict__.items() if v is not None]
        if len(set_) != 1:
            raise ValueError(
                "takes exactly one of altitude_above, altitude_below, since_switch, since_previous; "
                f"got {', '.join(set_) if set_ else 'none'}"
            )
        return self

    @property
    def condition(self) -> tuple[str, float]:
        return next((k, float(v)) for k, v in self.__dict__.items() if v is not None)

    def text(self) -> str:
        k, v = self.condition
        return {
            "altitude_above": f"when h ≥ {v:g} m",
            "altitude_below": f"when h ≤ {v:g} m",
            "since_switch": f"{v:g} s after the last switch",
            "since_previous": f"{v:g} s after the previous instruction",
        }[k]


class _Base(_Strict):
    at: float | None = Field(default=None, ge=0, description="arrival time, s")
    when: When | None = None
    note: str = ""

    @model_validator(mode="after")
    def _trigger(self):
        if self.at is not None and self.when is not None:
            raise ValueError("give 'at' or 'when', not both")
        return self


class Climb(_Base):
    do: Literal["climb"] = "climb"


class Descend(_Base):
    do: Literal["descend"] = "descend"


class Hold(_Base):
    do: Literal["hold"] = "hold"


class Gamma(_Base):
    do: Literal["gamma"] = "gamma"
    gamma: float = Field(ge=-0.5, le=0.5, description="flight-path angle, rad")
    tolerance: float = Field(default=0.005, gt=0, le=0.5, description="accepted |γ − gamma|, rad")


class Altitude(_Base):
    do: Literal["altitude"] = "altitude"
    altitude: float = Field(description="target altitude, m")
    band: float = Field(default=0.5, ge=0, description="already there when |h − altitude| ≤ band, m")
    fastest: bool = Field(default=True, description="try FCMs faster than the active one first")


class Switch(_Base):
    do: Literal["fcm"] = "fcm"
    fcm: str | list[str] = Field(description="an FCM name, or names in order of preference")

    @property
    def names(self) -> list[str]:
        return [self.fcm] if isinstance(self.fcm, str) else list(self.fcm)

    @model_validator(mode="after")
    def _names(self) -> Switch:
        if not self.names:
            raise ValueError("fcm needs at least one name")
        return self


Instruction = Annotated[Climb | Descend | Hold | Gamma | Altitude | Switch, Field(discriminator="do")]
_ADAPTER = TypeAdapter(Instruction)


def parse_instruction(obj) -> Climb | Descend | Hold | Gamma | Altitude | Switch:
    """An instruction from a model, a dict (``{"do": "gamma", "gamma": 0.02}``) or a short
    string: ``"climb"``, ``"descend"``, ``"hold"``, ``"gamma 0.02"``, ``"altitude 120"``,
    ``"fcm G4"``.

    Raises
    ------
    TrustUAVError
        One line naming the problem.
    """
    if isinstance(obj, (Climb, Descend, Hold, Gamma, Altitude, Switch)):
        return obj
    if isinstance(obj, str):
        parts = obj.split()
        if not parts or parts[0] not in KINDS:
            raise TrustUAVError(f"instruction {obj!r}: expected one of {', '.join(KINDS)} (then its value)")
        kind, rest = parts[0], parts[1:]
        key = {"gamma": "gamma", "altitude": "altitude", "fcm": "fcm"}.get(kind)
        d: dict = {"do": kind}
        if key is None:
            if rest:
                raise TrustUAVError(f"instruction {obj!r}: {kind} takes no value")
        else:
            if not rest:
                raise TrustUAVError(
                    f"instruction {obj!r}: {kind} needs a value, e.g. '{kind} {_EXAMPLE[kind]}'"
                )
            if kind == "fcm":
                d["fcm"] = rest if len(rest) > 1 else rest[0]
            else:
                try:
                    d[key] = float(rest[0])
                except ValueError:
                    raise TrustUAVError(f"instruction {obj!r}: {rest[0]!r} is not a number") from None
                if len(rest) > 1:
                    raise TrustUAVError(f"instruction {obj!r}: one value only")
        obj = d
    if not isinstance(obj, dict):
        raise TrustUAVError(
            f"an instruction is a dict, a string or an instruction model, got {type(obj).__name__}"
        )
    try:
        return _ADAPTER.validate_python(obj)
    except ValidationError as e:
        from ..model.aircraft import schema_message

        raise TrustUAVError(schema_message("instruction", e, "docs/supervisor.md")) from None


_EXAMPLE = {"gamma": "0.02", "altitude": "120", "fcm": "G4"}


def describe(ins) -> str:
    """The instruction in words: ``"climb at γ = 0.02 ± 0.005 rad"``."""
    if ins.do == "gamma":
        return f"fly at γ = {ins.gamma:g} ± {ins.tolerance:g} rad"
    if ins.do == "altitude":
        return f"reach {ins.altitude:g} m, then hold"
    if ins.do == "fcm":
        return "switch to " + " or ".join(ins.names)
    return ins.do
