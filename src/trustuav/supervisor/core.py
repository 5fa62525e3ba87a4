"""The supervisor: a higher-level planner's instructions, complied with only by verified switches.

It owns the active FCM and a queue of instructions. When an instruction arrives (a decision
point) it finds the FCMs that satisfy it, ranks them by the paper's criterion (eq. 19 in the
active FCM's transient, eq. 20 at its steady state), verifies the best ones from the current
state in one batched flight (every aircraft variant too), and switches to the first that
verifies. Without one it looks for a two-hop route through an intermediate FCM; without that
it defers, re-checks every ``recheck`` seconds, and rejects after ``timeout``. It never
switches to an unverified FCM, logs every step, and never raises out of :meth:`step`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from types import SimpleNamespace

import numpy as np

from ..engine._status import Verdict
from ..errors import TrustUAVError
from ..model.aircraft import INPUT_NAMES
from .instructions import Altitude, Hold, Switch, describe, parse_instruction

__all__ = ["SETTINGS_RANGES", "Decision", "Range", "Settings", "Supervisor"]

POLICIES = ("check", "saturate")
_EPS = 1e-9

SEQUENTIAL_MAX = 8
"""Up to this many nominal verification flights run in one program, one after the other:
on two cores that is cheaper than as many programs on the thread pool, or a vmapped batch
(docs/supervisor.md, *Speed*, has the figures)."""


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
    "recheck": Range(1.0, "s", gt=0),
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
        found exactly) makes a switch untrustable; ``saturate``: the aircraft flies clipped
        commands and must still converge.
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


@dataclass
class _Request:
    id: int
    ins: object
    source: str = "planner"
    t_arrived: float | None = None
    deadline: float = math.inf
    next_check: float = math.inf
    deferred: bool = False
    route: tuple | None = None  # (intermediate, target) while a two-hop route is flown
    t_route: float = 0.0
    last_reason: str = ""


@dataclass
class Decision:
    """The outcome of one decision at (t, x), before it is applied.

    Attributes
    ----------
    outcome : str
        ``"switch"``, ``"route"`` (switch to the first hop of a two-hop route), ``"stay"``
        (the active FCM already complies), ``"none"`` (nothing verified) or ``"reject"``
        (no FCM can comply at all).
    to : str or None
    candidates : list of dict
        Ranked, with the criterion values and the verification results.
    excluded : dict of str to str
        FCMs that satisfy the instruction but cannot be used, and why.
    routes : list of dict
        Two-hop routes tried.
    reason : str
    transcription : str
        ``"TTT"`` (eq. 19) or ``"SSTT"`` (eq. 20).
    sigma_active : float
        σmax(E) of the active FCM, at x (TTT) or at its x_a (SSTT).
    goal : str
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


def _as_list(a) -> list:
    return [float(v) for v in np.asarray(a, float).ravel()]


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
        Called with each event dict as it is logged.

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
    ):
        from .fcms import FCMSet, fcm_set

        if not isinstance(fcms, FCMSet):
            fcms = fcm_set(fcms)
        if initial not in fcms:
            raise TrustUAVError(f"initial FCM {initial!r} is not in the set ({', '.join(fcms)})")
        if fcms[initial].problem:
            raise TrustUAVError(f"initial FCM {initial} cannot be flown: {fcms[initial].problem}")
        self.fcms = fcms
        self.settings = settings or Settings()
        self.active = initial
        self.t = float(t0)
        self.position = np.asarray(position0, float).copy()
        self.last_switch_t = float(t0)
        self.last_arrival_t = float(t0)
        self.events: list[dict] = []
        self.on_event = on_event
        self.queue: list[_Request] = []
        self.pending: _Request | None = None
        self.target: dict | None = None
        self._ids = 0
        self._x_prev: np.ndarray | None = None
        self._bank: np.ndarray | None = None  # (V, 6) each variant's own state, flown along
        self._bank_t = float(t0)
        s = self.settings
        self._x_lo = np.asarray(s.x_lower, float)
        self._x_hi = np.asarray(s.x_upper, float)
        self._memo: dict = {}
        self._steps: dict = {}  # the most steps a verification flight of each FCM took, last time

    # ------------------------------------------------------------------ public loop API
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
        if self._bank is None:
            self._bank = np.tile(np.r_[x, self.position], (self.fcms.variants.count, 1))
            self._bank_t = t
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
        # 3. the second hop of a route, once the intermediate FCM has settled
        p = self.pending
        if p is not None and p.route is not None:
            m = p.route[0]
            settled = np.linalg.norm(x - self.fcms[m].variant_states[0]) < self.settings.settle
            if settled or t - p.t_route >= self.settings.horizon - _EPS:
                p.route = None
                p.deadline = t + self.settings.timeout
                self._log(
                    "instruction",
                    None,
                    None,
                    f"second hop: {m} has {'settled' if settled else 'flown'} "
                    f"{t - p.t_route:.3g} s; deciding '{describe(p.ins)}' again",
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
            goal=d.goal,
            transcription=d.transcription,
            sigma_active=d.sigma_active,
            candidates=d.candidates,
            excluded=d.excluded,
        )
        if d.routes:
            extra["routes"] = d.routes
        if d.outcome == "reject":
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
        why = f"verified from the current state: {self._cand(d, name)['reason']}"
        if d.outcome == "route":
            why = f"first hop of the route {old} → {d.route[0]} → {d.route[1]}; " + why
        self._log(
            "switch",
            name,
            True,
            why,
            x=x,
            from_=old,
            id=req.id,
            gain=c.gain.tolist(),
            reference={"x": _as_list(c.x_ref), "u": _as_list(c.u_ref)},
            fcm={"state": _as_list(m.state), "input": _as_list(m.input), "gamma": m.gamma, "mode": m.mode},
            **extra,
        )

    @staticmethod
    def _cand(d, name):
        for c in d.candidates:
            if c["name"] == name:
                return c
        for r in d.routes:
            if r["via"] == name:
                return {"reason": r["hop1"]}
        return {"reason": ""}

    # ------------------------------------------------------------------ the evaluation
    def _goal(self, ins, h, request=None):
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
        s = self.settings
        h = float(pos[1])
        goal, names, pref, note, direction = self._goal(ins, h, request)
        if isinstance(ins, Altitude) and request is not None and direction != 0:
            self.target = {"altitude": ins.altitude, "direction": direction, "id": request.id}
        unknown = [n for n in names if n not in fc]
        if unknown:
            return Decision(
                "reject", None, f"unknown FCM {', '.join(unknown)}; the set has {', '.join(fc)}", goal=goal
            )
        prefix = (note + "; ") if note else ""
        complies = self.active in names
        if complies and isinstance(ins, Altitude) and ins.fastest and direction != 0:
            rate = abs(fc[self.active].climb_rate)
            names = [
                n for n in names if abs(fc[n].climb_rate) > rate + 1e-9 and not fc[n].problem and fc[n].robust
            ]
            pref = {n: -abs(fc[n].climb_rate) for n in names}
        elif isinstance(ins, Altitude) and direction != 0:
            pref = {n: -abs(fc[n].climb_rate) for n in names}
        m_act = fc[self.active]
        stay_text = f"{self.active} already complies ({m_act.mode}, γ = {m_act.gamma:+.4f} rad): no switch"
        if complies and (self.active in names or not names):
            return Decision("stay", self.active, prefix + stay_text, goal=goal)
        excluded = {}
        for n in names:
            m = fc[n]
            if m.problem:
                excluded[n] = m.problem
            elif not m.robust:
                excluded[n] = "not robust under the uncertainty: " + m.robust_problem
        cands = [n for n in names if n not in excluded]
        if not cands:
            if not names:
                near = ""
                if ins.do == "gamma":
                    best = min(fc, key=lambda n: abs(fc[n].gamma - ins.gamma))
                    near = f"; the nearest is {best} at γ = {fc[best].gamma:+.4f} rad"
                why = f"no FCM in the set flies '{goal}'{near}"
            else:
                why = "every FCM that would comply is unusable: " + "; ".join(
                    f"{k}: {v}" for k, v in excluded.items()
                )
            return Decision("reject", None, prefix + why, excluded=excluded, goal=goal)
        # the criterion: σmax(E) of the active FCM and of each candidate at the current state
        am = fc[self.active]
        settled = float(np.linalg.norm(x - am.variant_states[0])) < s.settle
        trans = "SSTT" if settled else "TTT"
        sig = self._sigmas([self.active, self.active, *cands], [x, am.state] + [x] * len(cands))
        s_active = float(sig[1] if settled else sig[0])
        rows = []
        for n, sc in zip(cands, sig[2:]):
            m = fc[n]
            rows.append(
                {
                    "name": n,
                    "gamma": m.gamma,
                    "mode": m.mode,
                    "sigma": float(sc),
                    "criterion": trans,
                    "criterion_holds": bool(s_active < sc),
                }
            )
        rows.sort(key=lambda r: (not r["criterion_holds"], pref.get(r["name"], 0.0), r["sigma"]))
        for i, r in enumerate(rows):
            r["rank"] = i + 1
        top = rows[: s.max_candidates]
        res = self._verify([r["name"] for r in top], t, x, pos, [None] * len(top))
        for r, v in zip(top, res):
            r.update(v)
        for r in rows[s.max_candidates :]:
            r.update(verified=None, reason=f"not verified: ranked {r['rank']}, beyond max_candidates")
        base = dict(candidates=rows, excluded=excluded, transcription=trans, sigma_active=s_active, goal=goal)
        ok = [r for r in top if r["verified"]]
        if ok:
            r = ok[0]
            why = prefix + (
                f"{r['name']} verified ({trans}: σ_active = {s_active:.4g} "
                f"{'<' if r['criterion_holds'] else '≥'} σ_{r['name']} = {r['sigma']:.4g})"
            )
            return Decision("switch", r["name"], why, **base)
        fails = "; ".join(f"{r['name']}: {r['reason']}" for r in top)
        if complies:
            why = prefix + f"faster FCMs do not verify ({fails}); {stay_text}"
            return Decision("stay", self.active, why, **base)
        if s.two_hop:
            route, tried = self._route(top, t, x, pos)
            base["routes"] = tried
            if route is not None:
                why = prefix + (
                    f"no direct switch verifies ({fails}); route {self.active} → {route[0]} → {route[1]} "
                    "verified hop by hop"
                )
                return Decision("route", route[0], why, route=route, **base)
            if tried:
                fails += (
                    "; no two-hop route verifies either ("
                    + "; ".join(
                        f"via {r['via']} to {r['to']}: {r['hop1'] if not r['hop1_verified'] else r['hop2']}"
                        for r in tried
                    )
                    + ")"
                )
        return Decision("none", None, prefix + "no candidate verifies: " + fails, **base)

    def _route(self, top, t, x, pos):
        fc = self.fcms
        targets = [r["name"] for r in top][:2]
        inter = [
            n for n in fc if n != self.active and n not in targets and not fc[n].problem and fc[n].robust
        ]
        if not inter or not targets:
            return None, []
        holds = set(self._hold_names())
        sig = self._sigmas(inter, [x] * len(inter))
        order = sorted(range(len(inter)), key=lambda i: (inter[i] not in holds, sig[i]))
        inter = [inter[i] for i in order][:3]
        names = list(inter)
        starts = [None] * len(inter)
        pairs = []
        for m in inter:
            for c in targets:
                names.append(c)
                starts.append(m)
                pairs.append((m, c))
        res = self._verify(names, t, x, pos, starts)
        hop1 = dict(zip(inter, res[: len(inter)]))
        tried, found = [], None
        for (m, c), r2 in zip(pairs, res[len(inter) :]):
            r1 = hop1[m]
            tried.append(
                {
                    "via": m,
                    "to": c,
                    "hop1_verified": r1["verified"],
                    "hop1": r1["reason"],
                    "hop2_verified": r2["verified"],
                    "hop2": r2["reason"],
                }
            )
        for c in targets:
            for m in inter:
                r = next(r for r in tried if r["via"] == m and r["to"] == c)
                if found is None and r["hop1_verified"] and r["hop2_verified"]:
                    found = (m, c)
        return found, tried

    def _sync_bank(self, t):
        """Fly the variants' own states forward to ``t`` under the active FCM (one batched call)."""
        from ..engine._api import run_chunked, stack
        from ._kernel import segment_batch

        var = self.fcms.variants
        if self._bank is None or t <= self._bank_t + _EPS or var.count == 1:
            return
        V = var.count
        full = lambda v: np.full(V, float(v))  # noqa: E731
        seg = run_chunked(
            segment_batch,
            (
                var.params,
                stack([self.controller.gains] * V),
                self._bank,
                full(self._bank_t),
                full(t),
                full(self.settings.rtol),
                full(self.settings.atol),
                np.broadcast_to(self._x_lo, (V, 4)),
                np.broadcast_to(self._x_hi, (V, 4)),
                full(self.saturate),
                var.wind,
            ),
            V,
            n_out=2,
        )
        self._bank = np.asarray(seg.y_stop, float)
        self._bank_status = np.asarray(seg.status)
        self._bank_t = t

    def _sigmas(self, names, states):
        from ..engine._api import broadcast, stack
        from ._kernel import sigma_batch

        B = len(names)
        n = -(-B // 8) * 8  # padded to a multiple of 8 (a few shapes, little wasted work)
        pad = list(range(B)) + [B - 1] * (n - B)
        params, gains = self._memoised(
            ("sigma", tuple(names)),
            lambda: (
                broadcast(self.fcms.params, n),
                stack([self.fcms[names[i]].controller.gains for i in pad]),
            ),
        )
        out = sigma_batch(params, gains, np.stack([states[i] for i in pad]))
        return np.asarray(out, float)[:B]

    def _memoised(self, key, build):
        """``build()``, kept under ``key`` for the next decision (until the settings change)."""
        hit = self._memo.get(key)
        if hit is None or hit[0] is not self.settings:
            if len(self._memo) > 64:
                self._memo.clear()
            hit = self._memo[key] = (self.settings, build())
        return hit[1]

    def _members(self, names: tuple, track: bool):
        """The arguments of a verification call that do not depend on the state: each member's
        aircraft variant, gain, x_a, settings and wind, for candidates ``names`` (candidate-major,
        variants within). Kept for the next decision with the same candidates."""
        return self._memoised(("verify", names, track), lambda: self._build_members(names, track))

    def _build_members(self, names: tuple, track: bool):
        from ..engine._api import stack

        fc, s, var = self.fcms, self.settings, self.fcms.variants
        V0 = var.count
        vidx = np.r_[np.arange(V0), np.arange(1, V0)] if track else np.arange(V0)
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
            np.broadcast_to(self._x_lo, (B, 4)),
            np.broadcast_to(self._x_hi, (B, 4)),
            full(self.saturate),
            full(not self.saturate),
            type(var.wind)(*[tile(leaf) for leaf in var.wind]),
        )
        return (
            type(var.params)(*[tile(leaf) for leaf in var.params]),
            type(gains)(*[np.repeat(np.asarray(leaf), V, axis=0) for leaf in gains]),
            rest,
        )

    def _verify(self, names, t, x, pos, starts):
        """Fly each candidate ``names[i]`` for every variant, from the current state (``starts[i]``
        None) or from the intermediate FCM's equilibrium (``starts[i]`` a name, the second hop
        of a route, at t + horizon); one batched call. Returns one result dict per name."""
        from ..engine._api import run_chunked
        from ._kernel import verify_batch

        fc = self.fcms
        s = self.settings
        var = fc.variants
        V0 = var.count
        track = s.track_variants and V0 > 1 and self._bank is not None
        if track:
            self._sync_bank(t)
        # members per candidate: every variant from the measured state, then (tracking) variants
        # 1..V-1 from their own states (variant 0's own state is the measured one)
        vidx = np.r_[np.arange(V0), np.arange(1, V0)] if track else np.arange(V0)
        V = vidx.size
        K = len(names)
        B = K * V
        pick = lambda a: np.asarray(a)[vidx]  # noqa: E731
        y0 = np.empty((K, V, 6))
        t0 = np.empty((K, V))
        for i, st in enumerate(starts):
            if st is None:
                y0[i, :, :4] = x
                if track:
                    y0[i, V0:, :4] = self._bank[1:, :4]
                t0[i] = t
            else:
                y0[i, :, :4] = pick(fc[st].variant_states)
                t0[i] = t + s.horizon
            y0[i, :, 4:] = pos
        # The candidates' flights go to the thread pool in chunks, in order: the costliest
        # first (by the steps they took last time), so that the chunks finish together.
        order = sorted(range(K), key=lambda i: -self._steps.get(names[i], 0))
        p, g, rest = self._members(tuple(names[i] for i in order), track)
        args = (p, g, y0[order].reshape(B, 6), t0[order].reshape(B), *rest)
        opts = dict(n_samples=s.samples, solver="tsit5", max_steps=20_000)
        if V == 1 and B <= SEQUENTIAL_MAX:
            # a few nominal flights: one program flies them one after the other, unbatched
            out = verify_batch(*args, sequential=True, **opts)
            out = type(out)(*map(np.asarray, out))
        else:
            out = run_chunked(verify_batch, args, B, **opts)
        back = np.argsort(order)  # each name's block, in the caller's order
        out = type(out)(*[np.asarray(a).reshape(K, V, *np.shape(a)[1:])[back] for a in out])
        for i, n in enumerate(names):
            self._steps[n] = int(np.max(out.steps[i]))
        # the worst Re λ of A_G(x) over each flight, at the sample the kernel found nearest
        # instability (Routh-Hurwitz), from numpy's eigenvalue solve (one call, cheaper than
        # the pruned search of max_real_eig_candidates; docs/supervisor.md, *Speed*)
        out = SimpleNamespace(
            **out._asdict(), max_real_eig=np.linalg.eigvals(out.worst_jacobian).real.max(-1)
        )
        results = []
        for i, n in enumerate(names):
            verdicts = out.verdict[i]
            bad = np.flatnonzero(verdicts != Verdict.TRUSTABLE)
            j = int(bad[0]) if bad.size else 0
            r = {
                "verified": bool(bad.size == 0),
                "verdict": Verdict(int(verdicts[j])).key,
                "reason": self._reason(out, i, j, n, V, bad.size, vidx, V0),
                "final_distance": float(np.max(out.final_distance[i])),
                "tail_distance": float(np.max(out.tail_distance[i])),
                "max_real_eig": float(np.max(out.max_real_eig[i])),
                "u_range": [_as_list(np.min(out.u_min[i], axis=0)), _as_list(np.max(out.u_max[i], axis=0))],
            }
            if V0 > 1:
                r["variants"] = V0
                r["variants_failed"] = int(np.unique(vidx[bad]).size)
                r["flights"] = V
            results.append(r)
        return results

    def _reason(self, out, i, j, name, V, n_bad, vidx, V0) -> str:
        from ..analysis.trust import limit_side

        s = self.settings
        fc = self.fcms
        v = Verdict(int(out.verdict[i, j]))
        vj = int(vidx[j])
        where = "from the measured state" if j < V0 else "from its own state along the schedule"
        who = (
            ""
            if V == 1
            else (f" for variant {vj} ({fc.variants.describe(vj)}) {where}; {n_bad} of {V} flights fail")
        )
        if v == Verdict.TRUSTABLE:
            lo, hi = np.min(out.u_min[i], axis=0), np.max(out.u_max[i], axis=0)
            return (
                f"converges to its x_a within {s.horizon:g} s (distance {np.max(out.tail_distance[i]):.1e} "
                f"< {s.tolerance:g}), A_G(x) Hurwitz (max Re λ = {np.max(out.max_real_eig[i]):.3g}), "
                f"CT in [{lo[0]:.4f}, {hi[0]:.4f}], δe in [{lo[1]:.4f}, {hi[1]:.4f}] rad"
                + ("" if V == 1 else f", all {V0} variants ({V} flights)")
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
            why = fc.aircraft.stop_reason(st, int(out.bound[i, j]), out.x_stop[i, j], self._x_lo, self._x_hi)
            return f"under {name} the flight stops at t = {float(out.t_stop[i, j]):.4g} s: {why}{who}"
        if v == Verdict.NOT_CONVERGED:
            return (
                f"{name} does not settle within {s.tolerance:g} of its x_a in {s.horizon:g} s "
                f"(distance {float(out.tail_distance[i, j]):.3g} over the last quarter){who}"
            )
        if v == Verdict.NOT_HURWITZ:
            return (
                f"A_G(x) of {name} is not Hurwitz along the way (Re λ = {float(out.max_real_eig[i, j]):.3g})"
                + who
            )
        return f"{v.key}{who}"

    # ------------------------------------------------------------------ the log
    def _fallback(self) -> np.ndarray:
        u = self.mode.input
        return np.clip(u, self.fcms.u_lower, self.fcms.u_upper)

    def _log(self, kind, to, verified, reason, *, x=None, state="x", from_=None, **extra) -> dict:
        if state is None:
            st = None
        else:
            st = (
                _as_list(x)
                if x is not None
                else (_as_list(self._x_prev) if self._x_prev is not None else None)
            )
        ev = {
            "t": self.t,
            "kind": kind,
            "state": st,
            "from": from_ if from_ is not None else self.active,
            "to": to,
            "verified": verified,
            "reason": reason,
            "position": _as_list(self.position),
        }
        ev.update({k: v for k, v in extra.items() if v is not None})
        self.events.append(ev)
        if self.on_event is not None:
            try:
                self.on_event(ev)
            except Exception:
                pass
        return ev
