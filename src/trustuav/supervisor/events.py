"""The supervisor's event log, one typed :class:`Event` a step (docs/supervisor.md, *The event
log*, a public contract): ``to_dict()`` is the JSON object a line of ``events.jsonl``."""

from __future__ import annotations

from dataclasses import dataclass, field
from types import MappingProxyType

from ._record import Record, plain

__all__ = ["KINDS", "Event"]

KINDS = ("instruction", "check", "switch", "defer", "reject")


@dataclass(frozen=True)
class Event(Record):
    """One event.

    Attributes
    ----------
    t : float
    kind : str
        One of :data:`KINDS`.
    state : list of 4 floats or None
        [V, α, θ, q]; None for a refused step.
    from_ : str
        The active FCM (``"from"`` in the JSON).
    to : str or None
        The FCM switched or about to be switched to.
    verified : bool or None
        None for an instruction.
    reason : str
    position : list of 2 floats
        [X, h], m.
    extra : mapping
        The kind's own fields, in the order written: ``id``, ``source``, ``instruction``,
        ``goal``, ``transcription``, ``sigma_active``, ``candidates`` (each a
        :class:`~trustuav.supervisor.candidates.Candidate`), ``excluded``, ``routes`` (each a
        :class:`~trustuav.supervisor.routes.Route`), ``deadline``, ``gain``, ``reference``,
        ``fcm``, ``route`` (the FCMs after the active one), and for the first hop of a route
        through the intermediate's transient ``hop2_at`` and ``window`` (s after entering it).
    """

    t: float
    kind: str
    state: list | None
    from_: str
    to: str | None
    verified: bool | None
    reason: str
    position: list
    extra: MappingProxyType = field(default_factory=lambda: MappingProxyType({}))

    def __post_init__(self):
        if not isinstance(self.extra, MappingProxyType):
            object.__setattr__(self, "extra", MappingProxyType(dict(self.extra)))

    def to_dict(self) -> dict:
        return {
            "t": self.t,
            "kind": self.kind,
            "state": plain(self.state),
            "from": self.from_,
            "to": self.to,
            "verified": self.verified,
            "reason": self.reason,
            "position": plain(self.position),
        } | {k: plain(v) for k, v in self.extra.items()}
