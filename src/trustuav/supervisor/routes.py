"""Two-hop routes: when no direct switch verifies, a route through an intermediate FCM (hold
FCMs first): hop 1 from the decision state, hop 2 from the intermediate's equilibrium, both
verified in one batched call (:meth:`~trustuav.supervisor.candidates.Verifier.verify`)."""

from __future__ import annotations

from dataclasses import dataclass

from ._record import Record

__all__ = ["Route", "failure_text", "find_route"]

INTERMEDIATES = 3
"""Intermediate FCMs tried, at most (hold FCMs first, then by σmax(E) at the state)."""
TARGETS = 2
"""The best-ranked candidates a route is tried to, at most."""


@dataclass(frozen=True)
class Route(Record):
    """A two-hop route tried: ``active → via → to``, each hop's verdict and reason."""

    via: str
    to: str
    hop1_verified: bool
    hop1: str
    hop2_verified: bool
    hop2: str

    @property
    def verified(self) -> bool:
        return self.hop1_verified and self.hop2_verified

    def to_dict(self) -> dict:
        return {
            "via": self.via,
            "to": self.to,
            "hop1_verified": self.hop1_verified,
            "hop1": self.hop1,
            "hop2_verified": self.hop2_verified,
            "hop2": self.hop2,
        }


def _intermediates(fcms, active, targets, holds, verifier, x) -> list[str]:
    """The usable, robust FCMs a route may go through: hold FCMs first, then by σmax(E) at x."""
    inter = [n for n in fcms if n != active and n not in targets and not fcms[n].problem and fcms[n].robust]
    if not inter:
        return []
    sig = verifier.sigmas(inter, [x] * len(inter))
    order = sorted(range(len(inter)), key=lambda i: (inter[i] not in holds, sig[i]))
    return [inter[i] for i in order][:INTERMEDIATES]


def find_route(fcms, active, top, holds, verifier, t, x, pos, gains):
    """Try routes from ``active`` through an intermediate FCM to the best two of the verified
    candidates ``top`` (names), in one batched verification. Returns ``(found, tried)``: the
    first route that verifies hop by hop, ``(via, to)``, in the order of the targets, then of the
    intermediates (None when none), and every :class:`Route` tried."""
    targets = list(top)[:TARGETS]
    inter = _intermediates(fcms, active, targets, set(holds), verifier, x) if targets else []
    if not inter:
        return None, []
    pairs = [(m, c) for m in inter for c in targets]
    names = list(inter) + [c for _, c in pairs]
    starts = [None] * len(inter) + [m for m, _ in pairs]
    res = verifier.verify(names, t, x, pos, starts, gains)
    hop1 = dict(zip(inter, res[: len(inter)]))
    tried = [
        Route(m, c, hop1[m].verified, hop1[m].reason, r2.verified, r2.reason)
        for (m, c), r2 in zip(pairs, res[len(inter) :])
    ]
    by_pair = {(r.via, r.to): r for r in tried}
    found = next(((m, c) for c in targets for m in inter if by_pair[(m, c)].verified), None)
    return found, tried


def failure_text(tried) -> str:
    """Why no route of ``tried`` verifies, in words ("" when none was tried)."""
    if not tried:
        return ""
    return (
        "; no two-hop route verifies either ("
        + "; ".join(f"via {r.via} to {r.to}: {r.hop1 if not r.hop1_verified else r.hop2}" for r in tried)
        + ")"
    )
