"""Whether each of the planner's instructions was met, measured on the flown trajectory
(docs/supervisor.md, *Was each instruction met?*). One rule, here: the summary, the page and
the CLI all read :func:`instruction_outcomes`.

An instruction is *in force* from its arrival to the arrival of the planner's next instruction,
or to the end of the flight. Its *steady part* is the last :data:`STEADY_FRACTION` of that
interval (for ``altitude``, of the part after the target was reached). Measured there:

=========  ==================================================================  =======
``do``     achieved, and met when                                              unit
=========  ==================================================================  =======
altitude   h at the end of the interval; met when the target was reached and   m
           h stayed within the tolerance (the instruction's ``band``, or
           :data:`ALTITUDE_TOLERANCE` when that is 0) from then to the end
gamma      γ flown over the steady part, atan(Δh / ΔX); met when within the    rad
           instruction's ``tolerance`` of the requested γ
climb,     γ flown over the steady part; met when γ > the hold tolerance       rad
descend    (climb) or γ < −it (descend)
hold       the drift rate Δh / Δt over the steady part; met when                m/s
           |ḣ| ≤ V sin(hold tolerance), the rate of a hold FCM
fcm        the FCM active at the end; met when it is one of those named        —
=========  ==================================================================  =======

A rejected instruction (timed out, superseded, refused) and one still deferred, or never
arrived, at the end is not met, with that reason; what was flown meanwhile is still measured.
Where a hold is flown by an FCM that is not a hold FCM (the set has none), the reason says so:
"no hold FCM: G3 used, descending at 0.20 m/s", the rate measured.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ._record import Record
from .instructions import describe

__all__ = ["ALTITUDE_TOLERANCE", "STEADY_FRACTION", "Outcome", "instruction_outcomes", "outcome_cells"]

STEADY_FRACTION = 0.25
"""The steady part of an instruction's interval: its last quarter."""

ALTITUDE_TOLERANCE = 0.5
"""m; an altitude instruction's tolerance when its ``band`` is 0."""

_EPS = 1e-9

_UNITS = {"altitude": "m", "gamma": "rad", "climb": "rad", "descend": "rad", "hold": "m/s", "fcm": None}


@dataclass(frozen=True)
class Outcome(Record):
    """One planner instruction, met or not, with the measured error.

    Attributes
    ----------
    index : int
        1, 2, ... in the mission file's order (the page's and the figure's #k).
    id : int or None
        The instruction's id in the event log (None when it never arrived).
    do : str
    instruction : str
        The instruction in words.
    t, t_end : float or None
        The interval it was in force (s); None when it never arrived.
    requested : float or None
        Altitude (m), γ (rad), 0 for a hold (m/s); None for climb, descend and fcm.
    achieved : float or None
        What was flown, in the same unit (see the module's table).
    error : float or None
        ``achieved − requested``.
    unit : str or None
    tolerance : float or None
        The accepted ``|error|`` (for climb and descend: the hold tolerance on γ).
    met : bool
    reason : str
        Why, in words.
    fcm : str or None
        The FCM active at the end of the interval.
    hold : str
        How a hold was flown, for ``hold`` and for ``altitude`` once reached: ``"no hold FCM:
        G3 used, descending at 0.20 m/s"``, ``"held on hold, level (+0.000 m/s)"``; else "".
    """

    index: int
    id: int | None
    do: str
    instruction: str
    t: float | None
    t_end: float | None
    requested: float | None
    achieved: float | None
    error: float | None
    unit: str | None
    tolerance: float | None
    met: bool
    reason: str
    fcm: str | None
    hold: str = ""

    def to_dict(self) -> dict:
        return {
            "index": self.index,
            "id": self.id,
            "do": self.do,
            "instruction": self.instruction,
            "t": self.t,
            "t_end": self.t_end,
            "requested": self.requested,
            "achieved": self.achieved,
            "error": self.error,
            "unit": self.unit,
            "tolerance": self.tolerance,
            "met": self.met,
            "reason": self.reason,
            "fcm": self.fcm,
            "hold": self.hold,
        }

    def text(self) -> str:
        """One line: ``"#2 reach 96 m, then hold: NOT MET (error -3.21 m): ..."``."""
        err = "" if self.error is None else f" (error {self.error:+.3g} {self.unit})"
        return f"#{self.index} {self.instruction}: {'met' if self.met else 'NOT MET'}{err}: {self.reason}"


class _Flight:
    """The flown trajectory, read at times and over windows."""

    def __init__(self, result):
        self.t = np.asarray(result.time, float)
        self.X = np.asarray(result.position[:, 0], float)
        self.h = np.asarray(result.position[:, 1], float)
        self.V = np.asarray(result.states[:, 0], float)
        self.active = result.active

    def index(self, t: float) -> int:
        """The last sample at or before ``t`` (a switch's duplicate time: the new FCM's)."""
        return max(int(np.searchsorted(self.t, t + _EPS, side="right")) - 1, 0)

    def index_end(self, t: float) -> int:
        """The sample that ends an interval at ``t``: at a switch, the old FCM's last."""
        j = int(np.searchsorted(self.t, t - _EPS, side="left"))
        return j if j < self.t.size and abs(self.t[j] - t) <= _EPS else max(j - 1, 0)

    def h_at(self, t: float) -> float:
        return float(self.h[self.index(t)])

    def fcm_at(self, t: float) -> str:
        """The FCM flying up to ``t``."""
        return self.active[self.index_end(t)]

    def window(self, a: float, b: float) -> slice:
        i = int(np.searchsorted(self.t, a - _EPS, side="left"))
        return slice(i, self.index(b) + 1)

    def steady(self, a: float, b: float) -> tuple[float, float]:
        return b - STEADY_FRACTION * (b - a), b

    def gamma(self, a: float, b: float) -> float | None:
        """The flight-path angle flown over [a, b]: atan(Δh / ΔX) (rad)."""
        i, j = self.index(a), self.index(b)
        if self.t[j] - self.t[i] <= _EPS:
            return None
        return math.atan2(self.h[j] - self.h[i], self.X[j] - self.X[i])

    def rate(self, a: float, b: float) -> float | None:
        """The mean climb rate over [a, b]: Δh / Δt (m/s)."""
        i, j = self.index(a), self.index(b)
        dt = self.t[j] - self.t[i]
        return None if dt <= _EPS else float((self.h[j] - self.h[i]) / dt)

    def speed(self, a: float, b: float) -> float:
        return float(np.mean(self.V[self.window(a, b)]))


def _moving(rate: float) -> str:
    if abs(rate) < 5e-3:
        return f"level ({rate:+.3f} m/s)"
    return f"{'climbing' if rate > 0 else 'descending'} at {abs(rate):.2f} m/s"


def _hold_words(fcms, name: str, rate: float | None) -> str:
    """How a hold was flown: on a hold FCM, or "no hold FCM: G3 used, descending at 0.20 m/s"."""
    how = "" if rate is None else ", " + _moving(rate)
    if fcms[name].mode == "hold":
        return f"held on {name}{how}"
    if not any(fcms[n].usable and fcms[n].mode == "hold" for n in fcms):
        return f"no hold FCM: {name} used{how}"
    return f"{name} ({fcms[name].mode}) flown instead of a hold FCM{how}"


def _status(events, rid) -> tuple[str | None, float | None]:
    """Why instruction ``rid`` cannot have been met, whatever was flown, and when: its
    rejection (timed out, superseded, refused) or its deferral still pending at the end;
    ``(None, None)`` when neither."""
    mine = [e for e in events if e.get("id") == rid and e["kind"] in ("reject", "defer", "switch", "check")]
    rej = next((e for e in mine if e["kind"] == "reject"), None)
    if rej is not None:
        return f"rejected at {rej['t']:.4g} s: {rej['reason']}", rej["t"]
    last = mine[-1] if mine else None
    if last is not None and (
        last["kind"] == "defer" or (last["kind"] == "check" and last["verified"] is False)
    ):
        d = next((e for e in mine if e["kind"] == "defer"), last)
        return f"deferred at {d['t']:.4g} s and still pending at the end of the flight", d["t"]
    return None, None


def _measure(ins, fl: _Flight, fcms, t0: float, t1: float):
    """(requested, achieved, tolerance, met, words, hold words) of one instruction in force
    over [t0, t1]."""
    do = ins.do
    if do == "altitude":
        tol = ins.band if ins.band > 0 else ALTITUDE_TOLERANCE
        target = ins.altitude
        h0, h1 = fl.h_at(t0), fl.h_at(t1)
        w = fl.window(t0, t1)
        h, t = fl.h[w], fl.t[w]
        if abs(h0 - target) <= ins.band:
            k = 0
        else:
            d = 1.0 if target > h0 else -1.0
            hit = np.flatnonzero(d * (h - target) >= 0)
            k = int(hit[0]) if hit.size else None
        if k is None:
            near = float(h[np.argmin(np.abs(h - target))])
            return (
                target,
                h1,
                tol,
                False,
                f"{target:g} m not reached: closest {near:.2f} m, {h1:.2f} m at {t1:.4g} s",
                "",
            )
        t_reach = float(t[k])
        dev = h[k:] - target
        worst = float(dev[np.argmax(np.abs(dev))])
        held = abs(worst) <= tol
        a, b = fl.steady(t_reach, t1)
        how = _hold_words(fcms, fl.fcm_at(t1), fl.rate(a, b))
        words = f"reached {target:g} m at {t_reach:.4g} s; {how}"
        if t1 - t_reach > _EPS:
            words += f"; {h1:.2f} m at {t1:.4g} s"
            if abs(worst - (h1 - target)) > 1e-6:
                words += f" (at worst {worst:+.2f} m off)"
            words += f", {'within' if held else 'outside'} ± {tol:g} m"
        return target, h1, tol, held, words, how
    a, b = fl.steady(t0, t1)
    if do == "hold":
        rate = fl.rate(a, b)
        if rate is None:
            return 0.0, None, None, False, f"in force for {t1 - t0:.3g} s, too short to measure", ""
        tol = fl.speed(a, b) * math.sin(fcms.hold_tolerance)
        ok = abs(rate) <= tol
        how = _hold_words(fcms, fl.fcm_at(t1), rate)
        words = f"{how} over {a:.4g}–{b:.4g} s ({'within' if ok else 'beyond'} ± {tol:.2g} m/s)"
        return 0.0, rate, tol, ok, words, how
    if do in ("gamma", "climb", "descend"):
        g = fl.gamma(a, b)
        if g is None:
            return None, None, None, False, f"in force for {t1 - t0:.3g} s, too short to measure", ""
        on = f"γ = {g:+.4f} rad flown over {a:.4g}–{b:.4g} s on {fl.fcm_at(t1)}"
        if do == "gamma":
            ok = abs(g - ins.gamma) <= ins.tolerance
            words = f"{on}, {'within' if ok else 'outside'} ± {ins.tolerance:g} rad"
            return ins.gamma, g, ins.tolerance, ok, words, ""
        tol = fcms.hold_tolerance
        ok = g > tol if do == "climb" else g < -tol
        return (
            None,
            g,
            tol,
            ok,
            f"{on} ({'a' if ok else 'not a'} {'climb' if do == 'climb' else 'descent'})",
            "",
        )
    name = fl.fcm_at(t1)  # fcm
    ok = name in ins.names
    return None, None, None, ok, f"{name} active at {t1:.4g} s", ""


def instruction_outcomes(result) -> list[Outcome]:
    """Whether each of the planner's instructions in a flown mission was met, measured on the
    trajectory (the module's rule).

    Parameters
    ----------
    result : MissionResult
        A flown mission (:func:`~trustuav.supervisor.run_mission`).

    Returns
    -------
    list of Outcome
        One per instruction of the mission file, in its order.
    """
    spec = result.mission.spec.instructions
    fcms = result.mission.fcms
    events = result.events
    fl = _Flight(result)
    t_flight_end = float(fl.t[-1])
    arrivals = [e for e in events if e["kind"] == "instruction" and e.get("source") == "planner"]
    out = []
    for k, ins in enumerate(spec):
        base = dict(index=k + 1, do=ins.do, instruction=describe(ins), unit=_UNITS[ins.do])
        if k >= len(arrivals):
            why = (
                f"never arrived: its condition ({ins.when.text()}) did not hold before the end"
                if ins.when is not None
                else "never arrived before the end of the flight"
            )
            out.append(
                Outcome(
                    **base,
                    id=None,
                    t=None,
                    t_end=None,
                    requested=_requested(ins),
                    achieved=None,
                    error=None,
                    tolerance=None,
                    met=False,
                    reason=why,
                    fcm=None,
                )
            )
            continue
        ev = arrivals[k]
        t0 = float(ev["t"])
        t1 = float(arrivals[k + 1]["t"]) if k + 1 < len(arrivals) else t_flight_end
        requested, achieved, tol, met, words, hold = _measure(ins, fl, fcms, t0, t1)
        status, _ = _status(events, ev.get("id"))
        if status is not None:
            met, words = False, f"{status} (flown meanwhile: {words})"
        elif k + 1 == len(arrivals) and not result.completed:
            words += f"; {result.message}"
        error = None if requested is None or achieved is None else achieved - requested
        out.append(
            Outcome(
                **base,
                id=ev.get("id"),
                t=t0,
                t_end=t1,
                requested=requested,
                achieved=achieved,
                error=error,
                tolerance=tol,
                met=bool(met),
                reason=words,
                fcm=fl.fcm_at(t1),
                hold=hold,
            )
        )
    return out


def _requested(ins) -> float | None:
    return {
        "altitude": getattr(ins, "altitude", None),
        "gamma": getattr(ins, "gamma", None),
        "hold": 0.0,
    }.get(ins.do)


def outcome_cells(o) -> dict:
    """An outcome (an :class:`Outcome` or its dict in ``summary.json``) as the cells of a table
    row, in words and units: ``#``, ``instruction``, ``requested``, ``achieved``, ``error``,
    ``met``, ``reason`` (the page's and the CLI's table)."""
    unit = o["unit"]

    def num(v, fmt):
        return "" if v is None else f"{v:{fmt}} {unit}"

    fmt = {"m": ".2f", "rad": "+.4f", "m/s": "+.3f"}.get(unit, "g")
    requested = {"climb": "γ > 0", "descend": "γ < 0"}.get(o["do"])
    if requested is None:
        requested = (
            o["instruction"].removeprefix("switch to ") if o["do"] == "fcm" else num(o["requested"], "g")
        )
    if o["tolerance"] is not None and o["do"] not in ("climb", "descend"):
        requested += f" ± {o['tolerance']:.2g} {unit}"
    achieved = (o["fcm"] or "") if o["do"] == "fcm" else num(o["achieved"], fmt)
    return {
        "#": str(o["index"]),
        "t (s)": "" if o["t"] is None else f"{o['t']:.4g}–{o['t_end']:.4g}",
        "instruction": o["instruction"],
        "requested": requested,
        "achieved": achieved,
        "error": num(o["error"], "+.3g"),
        "met": "yes" if o["met"] else "no",
        "reason": o["reason"],
    }
