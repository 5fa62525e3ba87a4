"""The supervisor: a higher-level planner's instructions, complied with only by verified switches.

It owns the active FCM and a queue of instructions. When an instruction arrives (a decision
point) it finds the FCMs that satisfy it, ranks them by the paper's criterion (eq. 19 in the
active FCM's transient, eq. 20 at its steady state), verifies the best ones from the current
state in one batched flight (every aircraft variant too), and switches to the first that
verifies. Without one it looks for a route through intermediate FCMs; without that
it defers, re-checks every ``recheck`` seconds, and rejects after ``timeout``. It never
switches to an unverified FCM, logs every step, and never raises out of :meth:`step`.

Given proof certificates it checks them first: a state inside a candidate's proof certificate
(by the margin) switches to it without flying (docs/supervisor.md, *Certificates first*).

This module is the state machine; the candidates' ranking and verification are
:mod:`~trustuav.supervisor.candidates`, the two-hop routes :mod:`~trustuav.supervisor.routes`,
the certificates :mod:`~trustuav.supervisor.certified`, the event records
:mod:`~trustuav.supervisor.events`, the settings :mod:`~trustuav.supervisor.settings`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from ..errors import TrustUAVError
from .candidates import SEQUENTIAL_MAX, Candidate, Verifier, as_list, rank
from .certified import (
    Certificates,
    Usable,
    certificates_arg,
    certified_check,
    flight_certifications,
    inside_box,
    solver_margin,
)
from .events import Event
from .instructions import Altitude, Hold, Switch, describe, parse_instruction
from .routes import failure_text, find_route
from .settings import POLICIES, SETTINGS_RANGES, Range, Settings

__all__ = ["POLICIES", "SEQUENTIAL_MAX", "SETTINGS_RANGES", "Decision", "Range", "Settings", "Supervisor"]

_EPS = 1e-9


@dataclass
class _Request:
    id: int
    ins: object
    source: str = "planner"
    t_arrived: float | None = None
    deadline: float = math.inf
    next_check: float = math.inf
    deferred: bool = False
    route: tuple | None = None  # (intermediate, ..., target) while a route is flown
    t_route: float = 0.0
    hop2_at: float | None = None  # a transient route: hop 2 this long after entering the intermediate
    window: tuple | None = None  # its verified window of hop-2 times
    last_reason: str = ""


@dataclass
class Decision:
    """The outcome of one decision at (t, x), before it is applied.

    Attributes
    ----------
    outcome : str
        ``"switch"``, ``"route"`` (switch to the first hop of a route, ``plan``), ``"stay"``
        (the active FCM already complies), ``"none"`` (nothing verified) or ``"reject"``
        (no FCM can comply at all).
    to : str or None
    candidates : list of Candidate
        Ranked, with the criterion values and the verification results
        (:class:`~trustuav.supervisor.candidates.Candidate`; each reads as its JSON too).
    excluded : dict of str to str
        FCMs that satisfy the instruction but cannot be used, and why.
    routes : list of Route
        Routes tried (:class:`~trustuav.supervisor.routes.Route`).
    reason : str
    transcription : str
        ``"TTT"`` (eq. 19) or ``"SSTT"`` (eq. 20).
    sigma_active : float
        σmax(E) of the active FCM, at x (TTT) or at its x_a (SSTT).
    goal : str
    route : tuple of str or None
        The FCMs after the active one, for ``"route"``.
    plan : Route or None
        The route found, for ``"route"`` (``plan.hop2_at``: hop 2 that long after entering
        the intermediate, for a route through its transient).
    certified : bool
        The switch is certified by the candidate's proof certificate.
    flown : bool
        False for a switch a certificate settled without a flight (then ``transcription`` and
        ``sigma_active`` are None: the criterion was not evaluated).
    certification : dict or None
        The switched-to candidate's certification (certificates given).
    certificates_note : str or None
        Why the certificates given could not be used at all (an uncertain FCM set).
    """

    outcome: str
    to: str | None
    reason: str
    candidates: list = field(default_factory=list)
    excluded: dict = field(default_factory=dict)
    routes: list = field(default_factory=list)
    transcription: str | None = None
    sigma_active: float | None = None
    goal: str = ""
    route: tuple | None = None
    plan: object = None  # the Route found (its hop-2 time, for a route through a transient)
    certified: bool = False
    flown: bool = True
    certification: dict | None = None
    certificates_note: str | None = None


class Supervisor:
    """Run-time assurance for controller switching (docs/supervisor.md).

    Parameters
    ----------
    fcms : FCMSet
        From :func:`~trustuav.supervisor.fcm_set` (a mapping name → Controller is turned
        into one, nominal, with the aircraft's limits).
    initial : str
        The active FCM at the start.
    settings : Settings, optional
    t0 : float
        Start time, s.
    position0 : (float, float)
        ``[X, h]`` at the start, m.
    on_event : callable, optional
        Called with each :class:`~trustuav.supervisor.events.Event` as it is logged (it reads
        as the JSON object, ``event["kind"]``; ``event.to_dict()`` is that object).
    certificates : mapping, sequence or path, optional
        Proof certificates of the FCMs, checked first at every decision (docs/supervisor.md,
        *Certificates first*): a mapping of names to a Certificate or a list of them (as
        :func:`trustuav.proof_certificates` returns, reasons included), a sequence of
        Certificates, or the path of a ``certificates.json`` of ``trustuav roa``. Only a
        proof certificate that holds under the input policy counts
        (:func:`~trustuav.certify.switch.certificate_for`), and only on a nominal FCM set.

    Use inside any loop, one control period at a time::

        sup.request("climb")                # or {"do": "gamma", "gamma": 0.02, "at": 5.0}
        u = sup.step(t, x)                  # decisions due at t, then u of the active FCM
    """

    def __init__(
        self,
        fcms,
        initial: str,
        *,
        settings: Settings | None = None,
        t0: float = 0.0,
        position0=(0.0, 0.0),
        on_event=None,
        certificates=None,
    ):
        from .fcms import FCMSet, fcm_set

        if not isinstance(fcms, FCMSet):
            fcms = fcm_set(fcms)
        if initial not in fcms:
            raise TrustUAVError(f"initial FCM {initial!r} is not in the set ({', '.join(fcms)})")
        if fcms[initial].problem:
            raise TrustUAVError(f"initial FCM {initial} cannot be flown: {fcms[initial].problem}")
        self.fcms = fcms
        self._verifier = Verifier(fcms, settings or Settings())
        given = certificates_arg(certificates, {n: fcms[n].controller for n in fcms})
        self.certificates = None if given is None else Certificates(given, fcms)
        self.active = initial
        self.t = float(t0)
        self.position = np.asarray(position0, float).copy()
        self.last_switch_t = float(t0)
        self.last_arrival_t = float(t0)
        self.events: list[Event] = []
        self.on_event = on_event
        self.queue: list[_Request] = []
        self.pending: _Request | None = None
        self.target: dict | None = None
        self._ids = 0
        self._x_prev: np.ndarray | None = None
        self._rows_memo: tuple = (None, {})

    # ------------------------------------------------------------------ public loop API
    @property
    def settings(self) -> Settings:
        return self._verifier.settings

    @settings.setter
    def settings(self, s: Settings):
        self._verifier.settings = s

    @property
    def mode(self):
        """The active :class:`~trustuav.supervisor.fcms.Mode`."""
        return self.fcms[self.active]

    @property
    def controller(self):
        """The active FCM's :class:`~trustuav.Controller`."""
        return self.mode.controller

    @property
    def saturate(self) -> bool:
        return self.settings.input_policy == "saturate"

    def control(self, x) -> np.ndarray:
        """``u`` of the active FCM at ``x`` (clipped to the limits under ``saturate``); no decisions."""
        from ..engine._dynamics import control_law

        u = control_law(self.controller.gains, np.asarray(x, float)[:4])
        return np.clip(u, self.fcms.u_lower, self.fcms.u_upper) if self.saturate else np.asarray(u)

    def request(self, instruction) -> dict | None:
        """Queue an instruction (model, dict or string, see
        :func:`~trustuav.supervisor.parse_instruction`). It arrives at the first :meth:`step`
        where its trigger holds (at once without one), after those queued before it.

        Never raises: a malformed instruction or an unknown FCM name is logged as a
        ``reject`` event, which is returned.
        """
        self._ids += 1
        try:
            ins = parse_instruction(instruction)
            if isinstance(ins, Switch):
                unknown = [n for n in ins.names if n not in self.fcms]
                if unknown:
                    raise TrustUAVError(
                        f"unknown FCM {', '.join(map(repr, unknown))}; the set has {', '.join(self.fcms)}"
                    )
        except Exception as e:
            return self._log("reject", None, False, f"request refused: {e}", id=self._ids)
        self.queue.append(_Request(self._ids, ins))
        return None

    def step(self, t: float, x, position=None) -> np.ndarray:
        """Make the decisions due at time ``t`` in state ``x`` and return ``u`` of the active FCM.

        Parameters
        ----------
        t : float
            s, non-decreasing from call to call.
        x : array_like, shape (4,) or (6,)
            ``[V, α, θ, q]``, or with ``[X, h]`` appended.
        position : (float, float), optional
            ``[X, h]`` (m). Without it (and with a 4-state ``x``) the supervisor integrates
            ḣ = V sin(θ − α) and Ẋ = V cos(θ − α) itself between calls.

        A non-finite or malformed state (or time) is logged as a ``reject`` event; no decision
        is made and the active FCM's steady input is returned.
        """
        try:
            t = float(t)
            y = np.asarray(x, float).ravel()
            if y.size not in (4, 6):
                raise TrustUAVError(f"the state must have 4 or 6 numbers, got {y.size}")
            if y.size == 6:
                position, y = y[4:], y[:4]
            if not (math.isfinite(t) and np.all(np.isfinite(y))):
                raise TrustUAVError(f"the state {np.round(y, 6).tolist()} at t = {t} is not finite")
            if position is not None:
                pos = np.asarray(position, float).ravel()
                if pos.size != 2 or not np.all(np.isfinite(pos)):
                    raise TrustUAVError(f"position must be 2 finite numbers [X, h], got {pos.tolist()}")
            if t < self.t - _EPS:
                raise TrustUAVError(f"time went backwards: t = {t} after {self.t}")
        except Exception as e:
            self._log(
                "reject", None, False, f"step refused, no decision made, {self.active} kept: {e}", state=None
            )
            return self._fallback()
        self._advance(t, y, position)
        try:
            self._decisions(t, y)
        except Exception as e:
            self._log("reject", None, False, f"internal error, {self.active} kept: {type(e).__name__}: {e}")
            self.pending = None
        return self.control(y)

    def next_deadline(self, t: float) -> float:
        """The next time (> ``t``) at which a timed instruction or a re-check is due (``inf``
        when none): a loop that steps there decides exactly on time."""
        times = []
        if self.queue and self.queue[0].ins.at is not None:
            times.append(self.queue[0].ins.at)
        if self.pending is not None and self.pending.route is None:
            times.append(self.pending.next_check)
        elif self.pending is not None and self.pending.hop2_at is not None:
            times.append(self.pending.t_route + self.pending.hop2_at)  # a planned second hop
        times = [v for v in times if v > t + _EPS]
        return min(times) if times else math.inf

    # ------------------------------------------------------------------ decisions
    def decide(self, instruction, t: float, x) -> Decision:
        """The decision the supervisor would make for ``instruction`` at ``(t, x)``, without
        applying it (for planners and benchmarks). Raises on a bad instruction or state."""
        ins = parse_instruction(instruction)
        x = np.asarray(x, float).ravel()
        pos = x[4:6] if x.size == 6 else self.position
        return self._evaluate(ins, float(t), x[:4], pos)

    def _advance(self, t, x, position):
        if position is not None:
            self.position = np.asarray(position, float).ravel().copy()
        elif self._x_prev is not None and t > self.t:
            rates = lambda z: z[0] * np.array([np.cos(z[2] - z[1]), np.sin(z[2] - z[1])])  # noqa: E731
            self.position = self.position + 0.5 * (t - self.t) * (rates(self._x_prev) + rates(x))
        self._verifier.start_bank(x, self.position, t)
        self._x_prev = x.copy()
        self.t = t

    def _decisions(self, t, x):
        # 1. instructions that arrive now, in order
        while self.queue and self._triggered(self.queue[0], t):
            req = self.queue.pop(0)
            self.last_arrival_t = t
            self._arrive(req, t, x)
        # 2. arrival at a target altitude: the supervisor's own decision point
        tg = self.target
        if tg is not None and tg["direction"] != 0:
            h = self.position[1]
            if (tg["direction"] > 0 and h >= tg["altitude"]) or (tg["direction"] < 0 and h <= tg["altitude"]):
                self.target = None
                ins = Hold(note=f"arrived at {tg['altitude']:g} m")
                self._ids += 1
                req = _Request(self._ids, ins, source="supervisor")
                self._arrive(
                    req,
                    t,
                    x,
                    reason=f"reached the target altitude {tg['altitude']:g} m "
                    f"(h = {h:.2f} m, instruction {tg['id']}): hold",
                )
        # 3. the second hop of a route: at its planned time (a route through the intermediate's
        # transient), or once the intermediate FCM has settled
        p = self.pending
        if p is not None and p.route is not None:
            m = p.route[0]
            settled = np.linalg.norm(x - self.fcms[m].variant_states[0]) < self.settings.settle
            if p.hop2_at is not None:
                due = t >= p.t_route + p.hop2_at - _EPS
                how = (
                    f"{m} has flown {t - p.t_route:.3g} s, the planned hop-2 time (verified window "
                    f"{p.window[0]:.3g}–{p.window[1]:.3g} s)"
                )
            else:
                due = settled or t - p.t_route >= self.settings.horizon - _EPS
                how = f"{m} has {'settled' if settled else 'flown'} {t - p.t_route:.3g} s"
            if due:
                p.route, p.hop2_at, p.window = None, None, None
                p.deadline = t + self.settings.timeout
                self._log(
                    "instruction",
                    None,
                    None,
                    f"second hop: {how}; deciding '{describe(p.ins)}' again from the state it is in",
                    x=x,
                    id=p.id,
                    source="supervisor",
                    instruction=p.ins.model_dump(),
                )
                self._run(p, t, x)
        # 4. re-checks of a deferred instruction
        p = self.pending
        if p is not None and p.route is None and p.deferred and t >= p.next_check - _EPS:
            self._run(p, t, x, recheck=True)

    def _triggered(self, req, t) -> bool:
        ins = req.ins
        if ins.at is not None:
            return t >= ins.at - _EPS
        if ins.when is None:
            return True
        if self.pending is not None or self.target is not None:
            return False  # armed once the instructions before it are done
        k, v = ins.when.condition
        h = self.position[1]
        if k == "altitude_above":
            return h >= v
        if k == "altitude_below":
            return h <= v
        if k == "since_switch":
            return t - self.last_switch_t >= v - _EPS
        return t - self.last_arrival_t >= v - _EPS

    def _arrive(self, req, t, x, reason=None):
        req.t_arrived = t
        old = self.pending
        notes = []
        if old is not None:
            self._log(
                "reject",
                None,
                False,
                f"superseded by instruction {req.id} ('{describe(req.ins)}') before it could be met",
                x=x,
                id=old.id,
            )
            self.pending = None
        if self.target is not None and req.source == "planner":
            notes.append(f"drops the target altitude {self.target['altitude']:g} m")
            self.target = None
        text = reason or (
            f"'{describe(req.ins)}' from the planner" + (f" ({req.ins.note})" if req.ins.note else "")
        )
        if notes:
            text += "; " + "; ".join(notes)
        self._log(
            "instruction",
            None,
            None,
            text,
            x=x,
            id=req.id,
            source=req.source,
            instruction=req.ins.model_dump(),
        )
        req.deadline = t + self.settings.timeout
        self._run(req, t, x)

    def _run(self, req, t, x, recheck=False):
        """Decide for ``req`` at (t, x) and apply the decision; any error rejects it."""
        try:
            d = self._evaluate(req.ins, t, x, self.position, request=req)
        except Exception as e:
            self._log(
                "reject",
                None,
                False,
                f"decision failed, {self.active} kept: {type(e).__name__}: {e}",
                x=x,
                id=req.id,
            )
            if self.pending is req:
                self.pending = None
            return
        extra = dict(
            id=req.id,
            certified=d.certified,
            goal=d.goal,
            transcription=d.transcription,
            sigma_active=d.sigma_active,
            candidates=d.candidates,
            excluded=d.excluded,
        )
        if d.routes:
            extra["routes"] = d.routes
        if d.certificates_note:
            extra["certificates"] = f"certificates not used: {d.certificates_note}"
        if d.outcome == "reject":
            extra.pop("certified")
            self._log("reject", None, False, d.reason, x=x, **extra)
            self._clear(req)
            return
        if d.outcome == "stay":
            self._log("check", self.active, True, d.reason, x=x, **extra)
            self._clear(req, keep_target=True)
            return
        if d.outcome in ("switch", "route"):
            self._log("check", d.to, True, d.reason, x=x, **extra)
            self._switch(d.to, t, x, req, d)
            if d.outcome == "route":
                req.route, req.t_route, req.deferred = d.route, t, False
                req.hop2_at = None if d.plan is None else d.plan.hop2_at
                req.window = None if d.plan is None else d.plan.window
                self.pending = req
            else:
                self._clear(req, keep_target=True)
            return
        # nothing verified
        self._log("check", None, False, d.reason, x=x, **extra)
        req.last_reason = d.reason
        if t >= req.deadline - _EPS:
            waited = t - req.t_arrived
            self._log(
                "reject",
                None,
                False,
                f"not met after {waited:.3g} s (timeout {self.settings.timeout:g} s), "
                f"{self.active} kept: {d.reason}",
                x=x,
                id=req.id,
            )
            self._clear(req)
            return
        req.next_check = t + self.settings.recheck
        if not req.deferred:
            req.deferred = True
            self._log(
                "defer",
                None,
                False,
                f"deferred, {self.active} kept; re-check every "
                f"{self.settings.recheck:g} s until t = {req.deadline:.4g} s: {d.reason}",
                x=x,
                id=req.id,
                deadline=req.deadline,
            )
        self.pending = req

    def _clear(self, req, keep_target=False):
        if self.pending is req:
            self.pending = None
        if not keep_target and self.target is not None and self.target.get("id") == req.id:
            self.target = None

    def _switch(self, name, t, x, req, d):
        old = self.active
        m = self.fcms[name]
        c = m.controller
        self.active = name
        self.last_switch_t = t
        extra = {}
        if d.route is not None:
            extra["route"] = list(d.route)
            if d.plan is not None and d.plan.hop2_at is not None:
                extra.update(hop2_at=d.plan.hop2_at, window=list(d.plan.window))
        if not d.flown:
            why = f"certified: x is inside {self._cert_words(name)}; switched without flying: "
            why += self._reason_for(d, name)
        else:
            why = f"verified from the current state: {self._reason_for(d, name)}"
            if d.certified:
                why += "; " + d.certification["reason"]
        if d.outcome == "route":
            route = d.plan.describe(old) if d.plan else "route " + " → ".join((old, *d.route))
            why = f"first hop of the {route}; " + why
        if d.certified:
            extra["guarantee"] = "proof"
        else:
            extra["guarantee"] = "statistical" if self.fcms.variants.count > 1 else "simulated"
        if d.certification is not None and d.outcome == "switch":
            extra["certification"] = d.certification
        self._log(
            "switch",
            name,
            True,
            why,
            x=x,
            from_=old,
            certified=d.certified,
            id=req.id,
            gain=c.gain.tolist(),
            reference={"x": as_list(c.x_ref), "u": as_list(c.u_ref)},
            fcm={"state": as_list(m.state), "input": as_list(m.input), "gamma": m.gamma, "mode": m.mode},
            **extra,
        )

    def _cert_words(self, name) -> str:
        u = self.certificates.table(self.settings).get(name)
        return u.words if isinstance(u, Usable) else f"{name}'s proof certificate"

    @staticmethod
    def _reason_for(d, name) -> str:
        """Why ``name`` verified in decision ``d`` (a candidate, or a route's first hop)."""
        for c in d.candidates:
            if c.name == name:
                return c.reason
        if d.plan is not None and d.plan.via == name:
            return d.plan.hop1
        for r in d.routes:
            if r.via == name:
                return r.hop1
        return ""

    # ------------------------------------------------------------------ the evaluation
    def _goal(self, ins, h):
        """(goal words, candidate names in preference order, preference values, note)."""
        fc = self.fcms
        usable = [n for n in fc if not fc[n].problem]
        note = ""
        if isinstance(ins, Altitude):
            if abs(h - ins.altitude) <= ins.band:
                names, goal = self._hold_names(), f"hold (already at {ins.altitude:g} m ± {ins.band:g})"
                note = fc.hold_note
                self.target = None
                return goal, names, {}, note, 0
            up = h < ins.altitude
            goal = f"{'climb' if up else 'descend'} to {ins.altitude:g} m (h = {h:.2f} m)"
            names = [n for n in fc if fc[n].mode == ("ascent" if up else "descent")]
            return goal, names, {}, note, 1 if up else -1
        if ins.do == "climb":
            return "climb", [n for n in fc if fc[n].mode == "ascent"], {}, note, 0
        if ins.do == "descend":
            return "descend", [n for n in fc if fc[n].mode == "descent"], {}, note, 0
        if ins.do == "hold":
            return "hold", self._hold_names(), {}, fc.hold_note, 0
        if ins.do == "gamma":
            names = [n for n in usable if abs(fc[n].gamma - ins.gamma) <= ins.tolerance + 1e-12]
            names += [n for n in fc if fc[n].problem and abs(fc[n].gamma - ins.gamma) <= ins.tolerance]
            pref = {n: abs(fc[n].gamma - ins.gamma) for n in fc}
            return f"γ = {ins.gamma:g} ± {ins.tolerance:g} rad", names, pref, note, 0
        # fcm
        names = ins.names
        return "fcm " + " or ".join(names), names, {n: i for i, n in enumerate(names)}, note, 0

    def _hold_names(self):
        fc = self.fcms
        holds = [n for n in fc if fc[n].mode == "hold"]
        if holds:
            return sorted(holds, key=lambda n: abs(fc[n].gamma))
        return [fc.hold] if fc.hold else []

    def _evaluate(self, ins, t, x, pos, request=None) -> Decision:
        fc = self.fcms
        goal, names, pref, note, direction = self._goal(ins, float(pos[1]))
        if isinstance(ins, Altitude) and request is not None and direction != 0:
            self.target = {"altitude": ins.altitude, "direction": direction, "id": request.id}
        unknown = [n for n in names if n not in fc]
        if unknown:
            return Decision(
                "reject", None, f"unknown FCM {', '.join(unknown)}; the set has {', '.join(fc)}", goal=goal
            )
        prefix = (note + "; ") if note else ""
        complies = self.active in names
        if isinstance(ins, Altitude) and direction != 0:
            if complies and ins.fastest:  # only the FCMs that climb or descend faster
                rate = abs(fc[self.active].climb_rate)
                names = [
                    n
                    for n in names
                    if abs(fc[n].climb_rate) > rate + 1e-9 and not fc[n].problem and fc[n].robust
                ]
            pref = {n: -abs(fc[n].climb_rate) for n in names}
        m_act = fc[self.active]
        stay_text = f"{self.active} already complies ({m_act.mode}, γ = {m_act.gamma:+.4f} rad): no switch"
        if complies and (self.active in names or not names):
            return Decision("stay", self.active, prefix + stay_text, goal=goal)
        excluded = self._excluded(names)
        cands = [n for n in names if n not in excluded]
        if not cands:
            why = self._nothing_complies(ins, goal, names, excluded)
            return Decision("reject", None, prefix + why, excluded=excluded, goal=goal)
        d = self._certified_first(cands, pref, t, x, prefix, excluded, goal)
        if d is not None:
            return d
        rows, base = self._rank_and_verify(cands, pref, t, x, pos)
        base.update(excluded=excluded, goal=goal)
        if self.certificates is not None:
            base["certificates_note"] = self.certificates.uncovered
        return self._choose(rows, base, t, x, pos, prefix, stay_text if complies else None)

    def _certified_first(self, cands, pref, t, x, prefix, excluded, goal) -> Decision | None:
        """The decision a proof certificate settles, before any flight: the candidates in the
        instruction's order of preference (the σmax ranking is a compiled call, not evaluated
        here), the first whose certificate holds x by the margin; None when none does."""
        certs = self.certificates
        if certs is None or certs.uncovered is not None:
            return None
        s = self.settings
        table = certs.table(s)
        order = sorted(cands, key=lambda n: pref.get(n, 0.0)) if pref else list(cands)
        margin = solver_margin(x, s.rtol, s.atol)
        k, hit = -1, None
        for i, n in enumerate(order):
            u = table.get(n)
            if isinstance(u, Usable) and inside_box(u.certificate, x, margin)[0]:
                k, hit = i, u
                break
        if hit is None:
            return None
        fc = self.fcms
        check = certified_check(hit, x, t, fc)
        rows = list(self._skipped_rows(table, tuple(order), k))
        rows[k] = self._unflown_row(hit.name, k + 1, check=check)
        why = prefix + f"certified: x is inside {hit.words}; switched without flying"
        return Decision(
            "switch",
            hit.name,
            why,
            candidates=rows,
            excluded=excluded,
            goal=goal,
            certified=True,
            flown=False,
            certification=check.certification,
        )

    def _skipped_rows(self, table, order: tuple, k: int) -> tuple:
        """The rows of a decision that ``order[k]``'s certificate settles, the candidates not flown
        (row ``k`` is None: the caller fills it), memoised on the certificates' table (the same
        frozen rows for every such decision)."""
        if self._rows_memo[0] is not table:
            self._rows_memo = (table, {})
        memo = self._rows_memo[1]
        rows = memo.get((order, k))
        if rows is not None:
            return rows
        hit = order[k]
        out = []
        for i, n in enumerate(order):
            u = table.get(n)
            if i < k:
                why = u if isinstance(u, str) else f"x is not inside {u.words} by the margin"
                skipped = f"not verified: not certified ({why}); {hit}'s certificate decided"
            else:
                skipped = f"not verified: {hit}, preferred to it, is certified"
            out.append(None if i == k else self._unflown_row(n, i + 1, skipped=skipped))
        memo[(order, k)] = rows = tuple(out)
        return rows

    def _unflown_row(self, name: str, rank: int, check=None, skipped: str = "") -> Candidate:
        """A candidate's row in a decision a certificate settles: no σ, no criterion."""
        m = self.fcms[name]
        return Candidate(
            name=name,
            gamma=m.gamma,
            mode=m.mode,
            sigma=None,
            criterion=None,
            criterion_holds=None,
            rank=rank,
            check=check,
            skipped=skipped,
        )

    def _excluded(self, names) -> dict:
        """The FCMs of ``names`` that cannot be used, and why."""
        fc = self.fcms
        excluded = {}
        for n in names:
            m = fc[n]
            if m.problem:
                excluded[n] = m.problem
            elif not m.robust:
                excluded[n] = "not robust under the uncertainty: " + m.robust_problem
        return excluded

    def _nothing_complies(self, ins, goal, names, excluded) -> str:
        fc = self.fcms
        proof = self._steady_input_proof(goal, names)
        if proof:
            return proof
        if names:
            return "every FCM that would comply is unusable: " + "; ".join(
                f"{k}: {v}" for k, v in excluded.items()
            )
        near = ""
        if ins.do == "gamma":
            best = min(fc, key=lambda n: abs(fc[n].gamma - ins.gamma))
            near = f"; the nearest is {best} at γ = {fc[best].gamma:+.4f} rad"
        return f"no FCM in the set flies '{goal}'{near}"

    def _steady_input_proof(self, goal, names) -> str | None:
        """The proof that no FCM of ``names`` (all those that would comply) can comply within the
        limits: each has a stable equilibrium in the envelope whose steady input is outside a
        limit, and complying means settling there, on that input for ever. None when one of
        them is unusable for another reason."""
        from ..analysis.trust import limit_side

        fc = self.fcms
        lo, hi = np.asarray(fc.u_lower, float), np.asarray(fc.u_upper, float)
        words = []
        for n in names:
            m = fc[n]
            u = np.asarray(m.input, float)
            if not (m.stable and np.all(np.isfinite(u)) and fc.aircraft.envelope_violation(m.state) is None):
                return None
            out = [(j, bool(u[j] < lo[j])) for j in range(2) if u[j] < lo[j] or u[j] > hi[j]]
            if not out:
                return None
            words += [
                f"the steady {_names(fc.aircraft)[j]} of {n} is {u[j]:.4g}, "
                f"{limit_side(below)} limit {(lo if below else hi)[j]:g}"
                for j, below in out
            ]
        if not words:
            return None
        limits = " and ".join(f"{k} within [{lo[j]:g}, {hi[j]:g}]" for j, k in enumerate(_names(fc.aircraft)))
        return (
            f"proven impossible with this FCM set: no FCM flies {goal} with {limits}: "
            + "; ".join(words)
            + ". An FCM complies only by settling at its x_a, where it needs that steady input for ever, "
            "so no switch and no route can make one comply"
        )

    def _rank_and_verify(self, cands, pref, t, x, pos):
        """The candidates ranked by the criterion at x (σmax(E) of the active FCM and of each
        candidate) and the best ``max_candidates`` verified: ``(rows, the decision's fields)``."""
        fc, s, ver = self.fcms, self.settings, self._verifier
        am = fc[self.active]
        settled = float(np.linalg.norm(x - am.variant_states[0])) < s.settle
        trans = "SSTT" if settled else "TTT"
        sig = ver.sigmas([self.active, self.active, *cands], [x, am.state] + [x] * len(cands))
        s_active = float(sig[1] if settled else sig[0])
        rows = rank(fc, cands, sig[2:], s_active, trans, pref)
        k = s.max_candidates
        names = [r.name for r in rows[:k]]
        res, x_stop = ver.verify_states(names, t, x, pos, [None] * len(names), self.controller.gains)
        res = flight_certifications(self.certificates, s, names, res, x_stop)
        rows = [replace(r, check=v) for r, v in zip(rows, res)] + [
            replace(r, skipped=f"not verified: ranked {r.rank}, beyond max_candidates") for r in rows[k:]
        ]
        return rows, dict(candidates=rows, transcription=trans, sigma_active=s_active)

    def _choose(self, rows, base, t, x, pos, prefix, stay_text) -> Decision:
        """The decision from the verified candidates: the first that verifies, else stay (when
        the active FCM complies: ``stay_text``), else a two-hop route, else none."""
        top = rows[: self.settings.max_candidates]
        trans, s_active = base["transcription"], base["sigma_active"]
        ok = [r for r in top if r.verified]
        if ok:
            r = ok[0]
            why = prefix + (
                f"{r.name} verified ({trans}: σ_active = {s_active:.4g} "
                f"{'<' if r.criterion_holds else '≥'} σ_{r.name} = {r.sigma:.4g})"
            )
            cz = r.check.certification
            if r.certified:
                why += "; " + cz["reason"]
            return Decision("switch", r.name, why, certified=r.certified, certification=cz, **base)
        fails = "; ".join(f"{r.name}: {r.reason}" for r in top)
        if stay_text is not None:
            why = prefix + f"faster FCMs do not verify ({fails}); {stay_text}"
            return Decision("stay", self.active, why, **base)
        if self.settings.two_hop:
            route, tried = find_route(
                self.fcms,
                self.active,
                [r.name for r in top],
                self._hold_names(),
                self._verifier,
                t,
                x,
                pos,
                self.controller.gains,
            )
            base["routes"] = tried
            if route is not None:
                text = route.describe(self.active)
                why = prefix + f"no direct switch verifies ({fails}); {text} verified hop by hop"
                return Decision("route", route.via, why, route=route.path, plan=route, **base)
            fails += failure_text(tried, self.settings.horizon, self.active)
        return Decision("none", None, prefix + "no candidate verifies: " + fails, **base)

    # ------------------------------------------------------------------ the log
    def _fallback(self) -> np.ndarray:
        u = self.mode.input
        return np.clip(u, self.fcms.u_lower, self.fcms.u_upper)

    def _log(
        self, kind, to, verified, reason, *, x=None, state="x", from_=None, certified=None, **extra
    ) -> Event:
        st = x if x is not None else self._x_prev
        st = None if state is None or st is None else as_list(st)
        ev = Event(
            t=self.t,
            kind=kind,
            state=st,
            from_=from_ if from_ is not None else self.active,
            to=to,
            verified=verified,
            reason=reason,
            position=as_list(self.position),
            extra={k: v for k, v in extra.items() if v is not None},
            certified=certified,
        )
        self.events.append(ev)
        if self.on_event is not None:
            try:
                self.on_event(ev)
            except Exception:
                pass
        return ev


def _names(ac) -> tuple:
    """The inputs as the supervisor's reasons print them: ``CT``, ``δe`` on the paper's MAV."""
    return ("CT", "δe") if ac.model.name == "langelaan" else ac.input_symbols
