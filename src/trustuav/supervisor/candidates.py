"""A decision's candidates: ranked by the paper's criterion (σmax(E), eqs. 19–20) and verified
by flying them, every aircraft variant too, from the decision state (one batched call).

:class:`Verifier` owns what the verification keeps from one decision to the next (the
arguments that do not depend on the state, the steps each FCM's flights took, the variants'
own states); :class:`Verification` and :class:`Candidate` are its typed results, each with
``to_dict()`` the JSON the event log writes (docs/supervisor.md, *The event log*).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from ..engine._status import Verdict
from ..model.aircraft import INPUT_NAMES
from ..options import CHECK_SOLVER
from ._record import Record

__all__ = ["SEQUENTIAL_MAX", "Candidate", "Verification", "Verifier", "rank"]

_EPS = 1e-9

SEQUENTIAL_MAX = 8
"""Up to this many nominal verification flights run in one program, one after the other:
on two cores that is cheaper than as many programs on the thread pool, or a vmapped batch
(docs/supervisor.md, *Speed*, has the figures)."""


def as_list(a) -> list:
    return [float(v) for v in np.asarray(a, float).ravel()]


@dataclass(frozen=True)
class Verification(Record):
    """One candidate flown from the decision state (every variant, every start) and judged.

    ``max_real_eig`` is the largest real part of the eigenvalues of A_G(x) over the monitoring
    samples of every flight of the candidate (``np.linalg.eigvals`` at the sample the kernel
    finds holding it). ``variants``, ``variants_failed``, ``flights``, ``corners_failed`` (the
    failed variants that are corners of the box) and, when verified, ``guarantee`` (its words in
    numbers, :meth:`~trustuav.supervisor.uncertainty.Variants.guarantee`): under uncertainty only.

    ``certified``: the switch is certified by the candidate's proof certificate (docs/supervisor.md,
    *Certificates first*): the decision state lies inside it (then nothing was flown: ``verdict``
    is ``"certified"``, the distances and ``max_real_eig`` are None, and ``u_range`` is the
    commands' range over the whole set), or the flight verified and ended inside it. A switch
    that a flight refutes is never certified. ``certification``: the
    :class:`~trustuav.certify.switch.Certification`'s dict (why, or why not), when certificates
    were given.
    """

    verified: bool
    verdict: str
    reason: str
    final_distance: float
    tail_distance: float
    max_real_eig: float
    u_range: list
    variants: int | None = None
    variants_failed: int | None = None
    flights: int | None = None
    corners_failed: int | None = None
    guarantee: str | None = None
    certified: bool = False
    certification: dict | None = None

    def to_dict(self) -> dict:
        d = {
            "verified": self.verified,
            "certified": self.certified,
            "verdict": self.verdict,
            "reason": self.reason,
            "final_distance": self.final_distance,
            "tail_distance": self.tail_distance,
            "max_real_eig": self.max_real_eig,
            "u_range": [list(r) for r in self.u_range],
        }
        if self.variants is not None:
            d.update(variants=self.variants, variants_failed=self.variants_failed, flights=self.flights)
            d.update(corners_failed=self.corners_failed, guarantee=self.guarantee)
        if self.certification is not None:
            d["certification"] = self.certification
        return d


@dataclass(frozen=True)
class Candidate(Record):
    """One FCM that satisfies the instruction, with the criterion at the decision state, its
    rank and, for the best ``max_candidates``, its :class:`Verification` (``check``; None
    beyond them, with ``skipped`` the reason).

    In a decision that a certificate settles (docs/supervisor.md, *Certificates first*) the
    criterion is not evaluated: ``sigma``, ``criterion`` and ``criterion_holds`` are None and
    ``rank`` is the instruction's order of preference."""

    name: str
    gamma: float
    mode: str
    sigma: float | None
    criterion: str | None
    criterion_holds: bool | None
    rank: int = 0
    check: Verification | None = None
    skipped: str = ""

    @property
    def verified(self) -> bool | None:
        return None if self.check is None else self.check.verified

    @property
    def certified(self) -> bool:
        return self.check is not None and self.check.certified

    @property
    def reason(self) -> str:
        return self.skipped if self.check is None else self.check.reason

    def to_dict(self) -> dict:
        d = {
            "name": self.name,
            "gamma": self.gamma,
            "mode": self.mode,
            "sigma": self.sigma,
            "criterion": self.criterion,
            "criterion_holds": self.criterion_holds,
            "rank": self.rank,
        }
        if self.check is None:
            return d | {"verified": None, "certified": False, "reason": self.skipped}
        return d | self.check.to_dict()


def rank(fcms, cands, sig, s_active, trans, pref) -> list[Candidate]:
    """The candidates ``cands`` (σmax(E) at the state: ``sig``) in the paper's order: those for
    which the criterion holds first, then by the preference ``pref`` (closeness to a requested
    γ, the planner's order, the climb rate), then by σ."""
    rows = [
        Candidate(
            name=n,
            gamma=fcms[n].gamma,
            mode=fcms[n].mode,
            sigma=float(sc),
            criterion=trans,
            criterion_holds=bool(s_active < sc),
        )
        for n, sc in zip(cands, sig)
    ]
    rows.sort(key=lambda r: (not r.criterion_holds, pref.get(r.name, 0.0), r.sigma))
    return [replace(r, rank=i + 1) for i, r in enumerate(rows)]


class Verifier:
    """The verification of candidates for one supervisor: σmax(E) of the ranking, the batched
    flights, and what is kept between decisions (:meth:`members`, ``steps``, the variants'
    own states ``bank``).

    Parameters
    ----------
    fcms : FCMSet
    settings : Settings
        Replaced by assigning ``settings`` (what is kept is rebuilt for new settings).
    """

    def __init__(self, fcms, settings):
        self.fcms = fcms
        self.settings = settings
        self.memo: dict = {}
        self.steps: dict = {}  # the most steps a verification flight of each FCM took, last time
        self.bank: np.ndarray | None = None  # (V, 6) each variant's own state, flown along
        self.bank_t = 0.0
        self.bank_status = None

    @property
    def settings(self):
        return self._settings

    @settings.setter
    def settings(self, s):
        self._settings = s
        self.x_lo = np.asarray(s.x_lower, float)
        self.x_hi = np.asarray(s.x_upper, float)

    @property
    def saturate(self) -> bool:
        return self.settings.input_policy == "saturate"

    # ------------------------------------------------------------------ the variants' own states
    def start_bank(self, x, position, t) -> None:
        """Every variant starts in the measured state ``x`` at ``position``, time ``t``."""
        if self.bank is None:
            self.bank = np.tile(np.r_[x, position], (self.fcms.variants.count, 1))
            self.bank_t = t

    def sync_bank(self, t, gains) -> None:
        """Fly the variants' own states forward to ``t`` under the active FCM's ``gains`` (one
        batched call)."""
        from ..engine._api import run_chunked, stack
        from ._kernel import segment_batch

        var = self.fcms.variants
        if self.bank is None or t <= self.bank_t + _EPS or var.count == 1:
            return
        V = var.count
        full = lambda v: np.full(V, float(v))  # noqa: E731
        s = self.settings
        seg = run_chunked(
            segment_batch,
            (
                var.params,
                stack([gains] * V),
                self.bank,
                full(self.bank_t),
                full(t),
                full(s.rtol),
                full(s.atol),
                np.broadcast_to(self.x_lo, (V, 4)),
                np.broadcast_to(self.x_hi, (V, 4)),
                full(self.saturate),
                var.wind,
            ),
            V,
            n_out=2,
        )
        self.bank = np.asarray(seg.y_stop, float)
        self.bank_status = np.asarray(seg.status)
        self.bank_t = t

    # ------------------------------------------------------------------ the criterion
    def sigmas(self, names, states) -> np.ndarray:
        """σmax(E_G(x)) (paper eq. 16) of each FCM ``names[i]`` at ``states[i]``, one call."""
        from ..engine._api import broadcast, stack
        from ._kernel import sigma_batch

        B = len(names)
        n = -(-B // 8) * 8  # padded to a multiple of 8 (a few shapes, little wasted work)
        pad = list(range(B)) + [B - 1] * (n - B)
        params, gains = self.memoised(
            ("sigma", tuple(names)),
            lambda: (
                broadcast(self.fcms.params, n),
                stack([self.fcms[names[i]].controller.gains for i in pad]),
            ),
        )
        out = sigma_batch(params, gains, np.stack([states[i] for i in pad]))
        return np.asarray(out, float)[:B]

    # ------------------------------------------------------------------ the flights
    def memoised(self, key, build):
        """``build()``, kept under ``key`` for the next decision (until the settings change)."""
        hit = self.memo.get(key)
        if hit is None or hit[0] is not self.settings:
            if len(self.memo) > 64:
                self.memo.clear()
            hit = self.memo[key] = (self.settings, build())
        return hit[1]

    def members(self, names: tuple, track: bool):
        """The arguments of a verification call that do not depend on the state: each member's
        aircraft variant, gain, x_a, settings and wind, for candidates ``names`` (candidate-major,
        variants within). Kept for the next decision with the same candidates."""
        return self.memoised(("verify", names, track), lambda: self._build_members(names, track))

    def _variant_index(self, track: bool) -> np.ndarray:
        """Members per candidate: every variant from the measured state, then (tracking)
        variants 1..V-1 from their own states (variant 0's own state is the measured one)."""
        V0 = self.fcms.variants.count
        return np.r_[np.arange(V0), np.arange(1, V0)] if track else np.arange(V0)

    def _build_members(self, names: tuple, track: bool):
        from ..engine._api import stack

        fc, s, var = self.fcms, self.settings, self.fcms.variants
        vidx = self._variant_index(track)
        V, K = vidx.size, len(names)
        B = K * V
        member = np.tile(vidx, K)  # each member's variant
        tile = lambda a: np.asarray(a)[member]  # noqa: E731
        gains = stack([fc[n].controller.gains for n in names])
        full = lambda v: np.full(B, float(v))  # noqa: E731
        rest = (
            full(s.horizon),
            np.stack([np.asarray(fc[n].variant_states)[vidx] for n in names]).reshape(B, 4),
            full(s.tolerance),
            full(s.rtol),
            full(s.atol),
            np.broadcast_to(self.x_lo, (B, 4)),
            np.broadcast_to(self.x_hi, (B, 4)),
            full(self.saturate),
            full(not self.saturate),
            type(var.wind)(*[tile(leaf) for leaf in var.wind]),
        )
        return (
            type(var.params)(*[tile(leaf) for leaf in var.params]),
            type(gains)(*[np.repeat(np.asarray(leaf), V, axis=0) for leaf in gains]),
            rest,
        )

    def _starts(self, starts, t, x, pos, vidx, track):
        """Each member's initial state (K, V, 6) and time (K, V): the measured state (and,
        tracking, the variants' own) at ``t``, an intermediate FCM's x_a at t + horizon, or a
        given ``(t0, states (V, 4))`` (a route's hop 2 from the intermediate's transient)."""
        fc, s = self.fcms, self.settings
        V0, K, V = fc.variants.count, len(starts), vidx.size
        y0 = np.empty((K, V, 6))
        t0 = np.empty((K, V))
        for i, st in enumerate(starts):
            if st is None:
                y0[i, :, :4] = x
                if track:
                    y0[i, V0:, :4] = self.bank[1:, :4]
                t0[i] = t
            elif isinstance(st, tuple):
                t0[i] = st[0]
                y0[i, :, :4] = st[1]
            else:
                y0[i, :, :4] = np.asarray(fc[st].variant_states)[vidx]
                t0[i] = t + s.horizon
            y0[i, :, 4:] = pos
        return y0, t0

    def _fly(self, names, y0, t0, track, spans=None):
        """The batched verification call; its outputs (K, V, ...) in the order of ``names``.
        ``spans``: each flight's ``(horizon, tolerance)`` (K, 2) in place of the settings'."""
        from ..engine._api import run_chunked
        from ._kernel import verify_batch

        s = self.settings
        K, V = y0.shape[:2]
        B = K * V
        # The candidates' flights go to the thread pool in chunks, in order: the costliest
        # first (by the steps they took last time), so that the chunks finish together.
        order = sorted(range(K), key=lambda i: -self.steps.get(names[i], 0))
        p, g, rest = self.members(tuple(names[i] for i in order), track)
        if spans is not None:  # rest: (horizon, x_a, tolerance, ...), as _build_members makes it
            h, tol = (np.repeat(np.asarray(spans, float)[order, j], V) for j in (0, 1))
            rest = (h, rest[1], tol, *rest[3:])
        args = (p, g, y0[order].reshape(B, 6), t0[order].reshape(B), *rest)
        opts = dict(n_samples=s.samples, solver=CHECK_SOLVER.solver, max_steps=CHECK_SOLVER.max_steps)
        if V == 1 and B <= SEQUENTIAL_MAX:
            # a few nominal flights: one program flies them one after the other, unbatched
            out = verify_batch(*args, sequential=True, **opts)
            out = type(out)(*map(np.asarray, out))
        else:
            out = run_chunked(verify_batch, args, B, **opts)
        back = np.argsort(order)  # each name's block, in the caller's order
        out = type(out)(*[np.asarray(a).reshape(K, V, *np.shape(a)[1:])[back] for a in out])
        for i, n in enumerate(names):
            self.steps[n] = int(np.max(out.steps[i]))
        return out

    def verify(self, names, t, x, pos, starts, gains) -> list[Verification]:
        """Fly each candidate ``names[i]`` for every variant, from the current state (``starts[i]``
        None) or from the intermediate FCM's equilibrium (``starts[i]`` a name, the second hop
        of a route, at t + horizon); one batched call. ``gains``: the active FCM's (to fly the
        variants' own states to ``t``). One :class:`Verification` per name."""
        return self.verify_states(names, t, x, pos, starts, gains)[0]

    def verify_states(self, names, t, x, pos, starts, gains, spans=None):
        """:meth:`verify`, where ``starts[i]`` may also be ``(t0, states (V, 4))`` (one state per
        flight of the candidate, in the order of the flights) and ``spans[i]`` a flight's
        ``(horizon, tolerance)`` (tolerance ``inf``: converging is not asked, the flight is
        judged on the envelope, the limits and A_G(x) Hurwitz alone: a route's hop 1 up to its
        hop-2 time). Returns the Verifications and where each flight ended, (K, V, 4)."""
        V0 = self.fcms.variants.count
        track = self.settings.track_variants and V0 > 1 and self.bank is not None
        if track:
            self.sync_bank(t, gains)
        vidx = self._variant_index(track)
        y0, t0 = self._starts(starts, t, x, pos, vidx, track)
        out = self._fly(names, y0, t0, track, spans)
        # the largest Re λ of A_G(x) over each flight's samples: the kernel finds the sample
        # (bisection on the Routh-Hurwitz terms, no LAPACK call), one numpy eigenvalue call
        # after the flights gives its value (docs/supervisor.md, *Speed*)
        eig = np.linalg.eigvals(out.max_jacobian).real.max(-1)
        res = [self._result(out, eig, i, n, vidx) for i, n in enumerate(names)]
        return res, np.asarray(out.x_stop, float)

    def _result(self, out, eig, i, name, vidx) -> Verification:
        V0, V = self.fcms.variants.count, vidx.size
        verdicts = out.verdict[i]
        bad = np.flatnonzero(verdicts != Verdict.TRUSTABLE)
        j = int(bad[0]) if bad.size else 0
        many = {}
        if V0 > 1:
            failed = np.unique(vidx[bad])
            many = dict(
                variants=V0,
                variants_failed=int(failed.size),
                flights=V,
                corners_failed=int(np.count_nonzero(self.fcms.variants.is_corner()[failed])),
                guarantee=self.fcms.variants.guarantee().text if bad.size == 0 else None,
            )
        return Verification(
            verified=bool(bad.size == 0),
            verdict=Verdict(int(verdicts[j])).key,
            reason=self.reason(out, eig, i, j, name, bad.size, vidx),
            final_distance=float(np.max(out.final_distance[i])),
            tail_distance=float(np.max(out.tail_distance[i])),
            max_real_eig=float(np.max(eig[i])),
            u_range=[as_list(np.min(out.u_min[i], axis=0)), as_list(np.max(out.u_max[i], axis=0))],
            **many,
        )

    # ------------------------------------------------------------------ the words
    def reason(self, out, eig, i, j, name, n_bad, vidx) -> str:
        """Why candidate ``i`` verifies, or why its flight ``j`` (the first that fails) does not."""
        from ..analysis.trust import hurwitz_text, limit_side

        s, fc = self.settings, self.fcms
        V0, V = fc.variants.count, vidx.size
        v = Verdict(int(out.verdict[i, j]))
        vj = int(vidx[j])
        where = "from the measured state" if j < V0 else "from its own state along the schedule"
        who = ""
        if V > 1:
            failed = vidx[out.verdict[i] != Verdict.TRUSTABLE]
            at_corners = int(np.count_nonzero(fc.variants.is_corner()[failed]))
            who = f" for variant {vj} ({fc.variants.describe(vj)}) {where}; {n_bad} of {V} flights fail"
            if fc.variants.n_corners:
                who += f", {at_corners} of them at the box's corners"
        if v == Verdict.TRUSTABLE:
            lo, hi = np.min(out.u_min[i], axis=0), np.max(out.u_max[i], axis=0)
            return (
                f"converges to its x_a within {s.horizon:g} s (distance {np.max(out.tail_distance[i]):.1e} "
                f"< {s.tolerance:g}), A_G(x) Hurwitz at every solver step "
                f"(max Re λ at the samples = {np.max(eig[i]):.3g}), "
                f"{fc.aircraft.range_text(lo, hi)}"
                + ("" if V == 1 else f", all {V0} variants ({V} flights): {fc.variants.guarantee().text}")
            )
        if v == Verdict.INPUT_LIMIT:
            k = int(out.worst_input[i, j])
            inp = INPUT_NAMES[k] if k >= 0 else "an input"
            below = bool(out.worst_below[i, j])
            lim = (fc.variants.params.u_lo if below else fc.variants.params.u_hi)[vj][k]
            side = f"{limit_side(below)} limit {lim:g}"
            tw = float(out.worst_time[i, j])
            amount = float(out.worst_violation[i, j])
            return (
                f"{name} would command {inp} {side}"
                + (f" by {amount:.3g}" if amount > 0 else "")
                + f" at t = {tw:.4g} s{who} (input_policy = 'check')"
            )
        if v == Verdict.DIVERGED:
            st = int(out.status[i, j])
            why = fc.aircraft.stop_reason(st, int(out.bound[i, j]), out.x_stop[i, j], self.x_lo, self.x_hi)
            return f"under {name} the flight stops at t = {float(out.t_stop[i, j]):.4g} s: {why}{who}"
        if v == Verdict.NOT_CONVERGED:
            return (
                f"{name} does not settle within {s.tolerance:g} of its x_a in {s.horizon:g} s "
                f"(distance {float(out.tail_distance[i, j]):.3g} over the last quarter){who}"
            )
        if v == Verdict.NOT_HURWITZ:
            t_bad, t_eig = float(out.t_not_hurwitz[i, j]), float(out.t_max_real_eig[i, j])
            return hurwitz_text(t_bad, float(eig[i, j]), t_eig, f"A_G(x) of {name} is") + who
        return f"{v.key}{who}"
