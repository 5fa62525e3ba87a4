"""Routes: when no direct switch verifies, a route through intermediate FCMs (hold FCMs first,
then by σmax(E) at the state), searched in three stages, each only when the ones before it
find nothing:

1. **two hops from the intermediate's equilibrium**: hop 1 from the decision state, verified
   in full (it converges to the intermediate's x_a within the limits), hop 2 from that x_a
   (one batched call);
2. **two hops through the intermediate's transient**: hop 2 taken ``s`` seconds after entering
   the intermediate, ``s`` on a grid of :data:`GRID` times ``k · horizon / GRID`` (k = 1..GRID).
   Hop 1 is then verified *up to s*: the intermediate's flight from the decision state over
   ``[t, t + s]`` stays in the envelope and the state bounds, within the input limits (the
   crossing found at the solver step) and A_G(x) Hurwitz at every solver step; it need not converge,
   since it is left at ``s``. Hop 2 is verified in full from the state that flight reaches at
   ``s``. So the route as planned — the intermediate up to ``s``, then the target — is one
   flight within the limits that converges to the target. Hop 1 of every intermediate up to
   every grid time is one batched call, hop 2 from every one of those states one more (fixed
   sizes: GRID flights an intermediate, GRID a pair); the widest window of verified grid times
   is refined (:data:`REFINE` times across it, two more calls), and hop 2 is planned at the
   middle of the widest refined window. Whether the intermediate also verifies in full on its
   own is recorded (``hop1_settles``): then staying on it is safe should hop 2 not verify again
   at its time;
3. **three hops from the equilibria**, ``active → m1 → m2 → target`` (at most
   :data:`THREE_HOPS`): hop 1 as in stage 1, the middle hop from m1's x_a (one batched call),
   hop 3 the stage-1 hop 2 from m2's x_a.

The supervisor flies hop 1 and decides again from the state it is in — at the planned time
(stage 2), or once the intermediate has settled (stages 1 and 3) — so every hop is verified
once more from the actual state before it is taken. A search that finds nothing is not a proof
that no safe way exists: :func:`failure_text` says exactly what was searched.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from ._record import Record

__all__ = ["GRID", "REFINE", "THREE_HOPS", "Route", "failure_text", "find_route"]

INTERMEDIATES = 3
"""Intermediate FCMs tried, at most (hold FCMs first, then by σmax(E) at the state)."""
TARGETS = 2
"""The best-ranked candidates a route is tried to, at most."""
GRID = 64
"""Hop-2 times tried in an intermediate's transient: ``k · horizon / GRID``, k = 1..GRID (two
chunks of 32 flights per intermediate, and per intermediate and target)."""
REFINE = 32
"""Hop-2 times of the refined grid, evenly inside the widest verified window's neighbours."""
THREE_HOPS = 6
"""Three-hop routes tried, at most."""

KINDS = ("steady", "transient", "three-hop")


@dataclass(frozen=True)
class Route(Record):
    """A route tried: ``active → via → to`` (or ``active → via → via2 → to``), each hop's
    verdict and reason.

    ``kind``: ``"steady"`` (hop 2 from ``via``'s equilibrium), ``"transient"`` (hop 2
    ``hop2_at`` seconds after entering ``via``, verified at every refined time of ``window``;
    ``hop1`` is then ``via``'s flight up to ``hop2_at``) or ``"three-hop"`` (``hop2``:
    ``via → via2`` from ``via``'s x_a, ``hop3``: ``via2 → to`` from ``via2``'s x_a).
    ``hop1_settles``: ``via`` alone verifies in full from the decision state."""

    via: str
    to: str
    hop1_verified: bool
    hop1: str
    hop2_verified: bool
    hop2: str
    kind: str = "steady"
    hop2_at: float | None = None
    window: tuple | None = None
    via2: str | None = None
    hop3_verified: bool | None = None
    hop3: str | None = None
    hop1_settles: bool | None = None

    @property
    def verified(self) -> bool:
        return self.hop1_verified and self.hop2_verified and self.hop3_verified is not False

    @property
    def path(self) -> tuple:
        """The FCMs after the active one: ``(via, to)`` or ``(via, via2, to)``."""
        return (self.via, self.to) if self.via2 is None else (self.via, self.via2, self.to)

    @property
    def failure(self) -> str:
        """The first hop that does not verify, and why ("" when all do)."""
        if not self.hop1_verified:
            return f"hop 1 ({self.via}): {self.hop1}"
        if not self.hop2_verified:
            return f"hop 2 ({self.via2 or self.to}): {self.hop2}"
        return f"hop 3 ({self.to}): {self.hop3}" if self.hop3_verified is False else ""

    def describe(self, active: str) -> str:
        """The route in words: "route G3 → G2 → G4", and for a transient route "route via G2, hop 2
        at 1.63 s after entering G2 (verified window 1.55–1.80 s)"."""
        text = "route " + " → ".join((active, *self.path))
        if self.kind == "transient" and self.hop2_at is not None:
            lo, hi = self.window
            text = (
                f"route via {self.via}, hop 2 at {self.hop2_at:.3g} s after entering {self.via} "
                f"(verified window {lo:.3g}–{hi:.3g} s): {' → '.join((active, *self.path))}"
            )
        return text

    def to_dict(self) -> dict:
        return {
            "via": self.via,
            "to": self.to,
            "hop1_verified": self.hop1_verified,
            "hop1": self.hop1,
            "hop2_verified": self.hop2_verified,
            "hop2": self.hop2,
            "kind": self.kind,
            "hop2_at": self.hop2_at,
            "window": None if self.window is None else [float(v) for v in self.window],
            "via2": self.via2,
            "hop3_verified": self.hop3_verified,
            "hop3": self.hop3,
            "hop1_settles": self.hop1_settles,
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
    """Try routes from ``active`` to the best two of the verified candidates ``top`` (names):
    the three stages of this module's docstring, each only when the ones before find nothing.
    Returns ``(found, tried)``: the first :class:`Route` that verifies hop by hop, in the order
    of the stages, then of the targets, then of the intermediates (None when none), and every
    route tried."""
    targets = list(top)[:TARGETS]
    inter = _intermediates(fcms, active, targets, set(holds), verifier, x) if targets else []
    if not inter:
        return None, []
    pairs = [(m, c) for m in inter for c in targets]
    names = list(inter) + [c for _, c in pairs]
    starts = [None] * len(inter) + [m for m, _ in pairs]
    res = verifier.verify(names, t, x, pos, starts, gains)
    hop1 = dict(zip(inter, res[: len(inter)]))
    steady = {
        (m, c): Route(
            m, c, hop1[m].verified, hop1[m].reason, r2.verified, r2.reason, hop1_settles=hop1[m].verified
        )
        for (m, c), r2 in zip(pairs, res[len(inter) :])
    }
    tried = list(steady.values())
    found = _first(steady, targets, inter)
    if found is None:
        transient = _transient(inter, targets, hop1, verifier, t, x, pos, gains)
        tried += list(transient.values())
        found = _first(transient, targets, inter)
    if found is None:
        three = _three_hops(inter, targets, hop1, steady, verifier, t, x, pos, gains)
        tried += three
        found = next((r for r in three if r.verified), None)
    return found, tried


def _first(routes, targets, inter):
    return next((routes[(m, c)] for c in targets for m in inter if routes[(m, c)].verified), None)


# ---------------------------------------------------------------------- stage 2: the transient
def _up_to(verifier, inter, times, t, x, pos, gains):
    """Hop 1 of each intermediate up to each of ``times`` (n_inter, n) after ``t`` from the
    decision state, one call, converging not asked: ``(verified (n_inter, n), where each flight
    ended (n_inter, n, V, 4), the Verifications (n_inter, n))``."""
    times = np.asarray(times, float)
    n = times.shape[1]
    names = [m for m in inter for _ in range(n)]
    spans = np.c_[times.ravel(), np.full(times.size, np.inf)]
    res, xs = verifier.verify_states(names, t, x, pos, [None] * len(names), gains, spans)
    ok = np.array([r.verified for r in res]).reshape(len(inter), n)
    return ok, xs.reshape(len(inter), n, *xs.shape[1:]), [res[i * n : (i + 1) * n] for i in range(len(inter))]


def _hop2_from(verifier, pairs, times, xs, t, x, pos, gains):
    """Hop 2 of each pair ``(i_inter, target)`` from its intermediate's states ``xs[i_inter]``
    at ``t + times[i_inter]``, one call: ``(verified (n_pairs, n), the Verifications)``."""
    n = times.shape[1]
    names = [c for _, c in pairs for _ in range(n)]
    starts = [(t + times[i, k], xs[i, k]) for i, _ in pairs for k in range(n)]
    res, _ = verifier.verify_states(names, t, x, pos, starts, gains)
    ok = np.array([r.verified for r in res]).reshape(len(pairs), n)
    return ok, [res[j * n : (j + 1) * n] for j in range(len(pairs))]


def _widest(ok) -> tuple | None:
    """The first longest run of True in ``ok``: ``(first, last)`` indices, or None."""
    best, start = None, None
    for k, v in enumerate([*list(ok), False]):
        if v and start is None:
            start = k
        elif not v and start is not None:
            if best is None or k - start > best[1] - best[0] + 1:
                best = (start, k - 1)
            start = None
    return best


def _u_text(ac, r1, r2) -> str:
    lo = np.minimum(r1.u_range[0], r2.u_range[0])
    hi = np.maximum(r1.u_range[1], r2.u_range[1])
    return ac.range_text(lo, hi)


def _transient(inter, targets, hop1, verifier, t, x, pos, gains) -> dict:
    """Stage 2: one :class:`Route` of kind ``"transient"`` per (intermediate, target)."""
    h = verifier.settings.horizon
    grid = h * np.arange(1, GRID + 1) / GRID
    ok1, xs, r1 = _up_to(verifier, inter, np.tile(grid, (len(inter), 1)), t, x, pos, gains)
    live = [i for i in range(len(inter)) if ok1[i].any()]
    pairs = [(i, c) for i in live for c in targets]
    ok2, r2 = (
        _hop2_from(verifier, pairs, np.tile(grid, (len(inter), 1)), xs, t, x, pos, gains)
        if pairs
        else ([], [])
    )
    at = {(inter[i], c): j for j, (i, c) in enumerate(pairs)}
    out = {}
    for i, m in enumerate(inter):
        settles = hop1[m].verified
        for c in targets:
            j = at.get((m, c))
            if j is None:
                why = f"{m} fails before the first hop-2 time {grid[0]:.3g} s: {r1[i][0].reason}"
                out[(m, c)] = Route(
                    m, c, False, why, False, "not flown", kind="transient", hop1_settles=settles
                )
                continue
            run = _widest(ok1[i] & ok2[j])
            if run is None:
                out[(m, c)] = Route(
                    m,
                    c,
                    bool(ok1[i].any()),
                    _hop1_failures(m, grid, ok1[i], r1[i]),
                    False,
                    _hop2_failures(m, grid, ok1[i], ok2[j], r2[j]),
                    kind="transient",
                    hop1_settles=settles,
                )
                continue
            k = (run[0] + run[1]) // 2
            out[(m, c)] = _verified(
                verifier.fcms.aircraft,
                m,
                c,
                grid[k],
                (grid[run[0]], grid[run[1]]),
                r1[i][k],
                r2[j][k],
                settles,
                hop1[m],
            )
    first = _first(out, targets, inter)
    if first is not None:
        i = inter.index(first.via)
        run = _widest(ok1[i] & ok2[at[(first.via, first.to)]])
        out[(first.via, first.to)] = _refine(verifier, first, grid, run, hop1, t, x, pos, gains) or first
    return out


def _refine(verifier, route, grid, run, hop1, t, x, pos, gains):
    """The route ``route`` again on :data:`REFINE` hop-2 times evenly inside the grid times
    around the verified run ``run`` (two calls); None when none of them verifies."""
    a, b = run
    lo = grid[a - 1] if a > 0 else 0.0
    hi = grid[b + 1] if b + 1 < len(grid) else grid[-1]
    fine = lo + (hi - lo) * np.arange(1, REFINE + 1) / (REFINE + 1)
    ok1, xs, r1 = _up_to(verifier, [route.via], fine[None], t, x, pos, gains)
    ok2, r2 = _hop2_from(verifier, [(0, route.to)], fine[None], xs, t, x, pos, gains)
    run2 = _widest(ok1[0] & ok2[0])
    if run2 is None:
        return None
    k = (run2[0] + run2[1]) // 2
    m = route.via
    return _verified(
        verifier.fcms.aircraft,
        m,
        route.to,
        fine[k],
        (fine[run2[0]], fine[run2[1]]),
        r1[0][k],
        r2[0][k],
        hop1[m].verified,
        hop1[m],
    )


def _verified(ac, m, c, s, window, r1, r2, settles, full) -> Route:
    """A verified transient route: hop 1 up to ``s`` (``r1``), hop 2 from there (``r2``)."""
    alone = (
        f"on its own {m} verifies in full too (a safe fallback should hop 2 not verify again at {s:.3g} s)"
        if settles
        else f"on its own {m} does not verify in full ({full.reason}): it is flown only up to hop 2"
    )
    why1 = (
        f"{m} from the decision state up to {s:.3g} s: within the envelope and the limits, A_G(x) Hurwitz "
        f"(max Re λ at the samples = {r1.max_real_eig:.3g}), "
        f"{ac.range_text(r1.u_range[0], r1.u_range[1]).split(', ')[0]}; {alone}"
    )
    why2 = (
        f"from {m}'s state {s:.3g} s after entering it: {r2.reason}; "
        f"the route as flown: {_u_text(ac, r1, r2)}"
    )
    return Route(
        m,
        c,
        True,
        why1,
        True,
        why2,
        kind="transient",
        hop2_at=float(s),
        window=(float(window[0]), float(window[1])),
        hop1_settles=settles,
    )


def _hop1_failures(m, grid, ok1, r1) -> str:
    bad = np.flatnonzero(~ok1)
    if bad.size == 0:
        return f"{m} verifies up to every hop-2 time"
    k = int(bad[0])
    n = int(ok1.sum())
    return f"{m} verifies up to {n} of the {len(grid)} hop-2 times; up to {grid[k]:.3g} s: {r1[k].reason}"


def _hop2_failures(m, grid, ok1, ok2, r2) -> str:
    """Why hop 2 verifies from none of the grid times hop 1 reaches: each verdict, how often,
    and its first reason."""
    tried = np.flatnonzero(ok1)
    by = {}
    for k in tried:
        by.setdefault(r2[k].verdict, []).append(int(k))
    parts = [
        f"{v} from {len(ks)} of them (first at {grid[ks[0]]:.3g} s: {r2[ks[0]].reason})"
        for v, ks in by.items()
    ]
    return (
        f"from {m}'s flight at the {tried.size} times hop 1 reaches, hop 2 verifies from none: "
        + "; ".join(parts)
    )


# ---------------------------------------------------------------------- stage 3: three hops
def _three_hops(inter, targets, hop1, steady, verifier, t, x, pos, gains) -> list:
    """Stage 3: ``active → m1 → m2 → c`` from the equilibria, at most :data:`THREE_HOPS`."""
    combos = [(m1, m2, c) for c in targets for m1 in inter for m2 in inter if m2 != m1][:THREE_HOPS]
    if not combos:
        return []
    res = verifier.verify([m2 for _, m2, _ in combos], t, x, pos, [m1 for m1, _, _ in combos], gains)
    out = []
    for (m1, m2, c), r in zip(combos, res):
        last = steady[(m2, c)]
        out.append(
            replace(
                steady[(m1, c)],
                hop2_verified=r.verified,
                hop2=r.reason,
                kind="three-hop",
                via2=m2,
                hop3_verified=last.hop2_verified,
                hop3=last.hop2,
            )
        )
    return out


# ---------------------------------------------------------------------- the words
def failure_text(tried, horizon: float, active: str) -> str:
    """What was searched and why no route of ``tried`` verifies, in words ("" when none was
    tried); a failed search, not a proof."""
    if not tried:
        return ""
    steady = [r for r in tried if r.kind == "steady"]
    transient = [r for r in tried if r.kind == "transient"]
    three = [r for r in tried if r.kind == "three-hop"]
    vias = list(dict.fromkeys(r.via for r in steady))
    tos = list(dict.fromkeys(r.to for r in steady))
    each = lambda rs: "; ".join(f"via {r.via} to {r.to}: {r.failure}" for r in rs)  # noqa: E731
    parts = [
        f"two-hop routes via {', '.join(vias)} to {', '.join(tos)} with hop 2 from the intermediate's "
        f"equilibrium ({each(steady)})"
    ]
    if transient:
        step = horizon / GRID
        parts.append(
            f"with hop 2 during the intermediate's transient, at {GRID} times {step:.3g} s apart "
            f"({step:.3g}–{horizon:g} s after entering it) ({each(transient)})"
        )
    if three:
        parts.append(
            f"{len(three)} three-hop route{'s' if len(three) > 1 else ''} from the equilibria ("
            + "; ".join(f"{' → '.join((active, *r.path))}: {r.failure}" for r in three)
            + ")"
        )
    return (
        "; no route verifies either. Searched: "
        + "; ".join(parts)
        + ". This search is not a proof that the request is impossible: routes and hop times outside it "
        "were not tried"
    )
