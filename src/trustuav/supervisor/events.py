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
    certified : bool or None
        On a ``check`` and a ``switch``: whether the switch is certified by a proof certificate
        (docs/supervisor.md, *Certificates first*); written right after ``verified``. None (not
        written) on the other kinds.
    reason : str
    position : list of 2 floats
        [X, h], m.
    extra : mapping
        The kind's own fields, in the order written: ``id``, ``source``, ``instruction``,
        ``goal``, ``transcription``, ``sigma_active``, ``candidates`` (each a
        :class:`~trustuav.supervisor.candidates.Candidate`), ``excluded``, ``routes`` (each a
        :class:`~trustuav.supervisor.routes.Route`), ``deadline``, ``gain``, ``reference``,
        ``fcm``, ``route`` (the FCMs after the active one), and for the first hop of a route
        through the intermediate's transient ``hop2_at`` and ``window`` (s after entering it);
        on a ``switch`` also ``guarantee`` (``"proof"`` when certified, ``"statistical"`` over
        aircraft variants, else ``"simulated"``) and ``certification`` (when certificates were
        given); on a ``check`` ``certificates`` when they were given but could not be used.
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
    certified: bool | None = None

    def __post_init__(self):
        if not isinstance(self.extra, MappingProxyType):
            object.__setattr__(self, "extra", MappingProxyType(dict(self.extra)))

    def to_dict(self) -> dict:
        d = {
            "t": self.t,
            "kind": self.kind,
            "state": plain(self.state),
            "from": self.from_,
            "to": self.to,
            "verified": self.verified,
        }
        if self.certified is not None:
            d["certified"] = self.certified
        d |= {"reason": self.reason, "position": plain(self.position)}
        return d | {k: plain(v) for k, v in self.extra.items()}
