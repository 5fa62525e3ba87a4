"""Mission files: the aircraft, the FCM set, the initial state, the planner's instructions, the
limits, the uncertainty, the re-check interval and the timeout, in one TOML file; and the loop
that flies one (:func:`run_mission`): the supervisor's :meth:`~Supervisor.step` once per control
period, each period flown with the supervisor's kernel (the engine's dynamics, plus the wind).
"""

from __future__ import annotations

import math
import os
import sys
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from ..errors import TrustUAVError
from .core import POLICIES, SETTINGS_RANGES, Settings, Supervisor
from .instructions import Instruction
from .uncertainty import CORNER_PHASES, DELTA, MAX_CORNER_PHASES, MAX_VARIANTS

if sys.version_info >= (3, 11):
    pass
else:  # pragma: no cover
    pass

__all__ = ["Mission", "MissionError", "MissionResult", "load_mission", "mission_from_dict", "run_mission"]


class MissionError(TrustUAVError):
    """A mission file is missing, not TOML, or does not follow the schema."""


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, strict=True, allow_inf_nan=False)


def _pair(v, what):
    if v is None:
        return v
    if len(v) != 2 or any(math.isnan(a) for a in v) or not v[0] < v[1]:
        raise ValueError(f"{what} must be [lower, upper] with lower < upper, got {v}")
    return v


class _Limits(_Strict):
    model_config = ConfigDict(allow_inf_nan=True)
    CT: list[float] | None = None
    delta_t: list[float] | None = None
    delta_e: list[float] | None = None
    policy: str = Settings.input_policy
    V: list[float] | None = None
    alpha: list[float] | None = None
    theta: list[float] | None = None
    q: list[float] | None = None

    @model_validator(mode="after")
    def _check(self):
        for k in ("CT", "delta_t", "delta_e", "V", "alpha", "theta", "q"):
            _pair(getattr(self, k), k)
        if self.policy not in POLICIES:
            raise ValueError(f"policy must be {' or '.join(map(repr, POLICIES))}, got {self.policy!r}")
        return self


def _setting(name: str):
    """The schema's field for one of the supervisor's settings: its default and bounds from
    :data:`~trustuav.supervisor.core.SETTINGS_RANGES` (stated once, there)."""
    r = SETTINGS_RANGES[name]
    return Field(default=r.default, **r.bounds())


class _Verification(_Strict):
    horizon: float = _setting("horizon")
    samples: int = _setting("samples")
    tolerance: float = _setting("tolerance")
    rtol: float = _setting("rtol")
    atol: float = _setting("atol")
    recheck: float = _setting("recheck")
    timeout: float = _setting("timeout")
    settle: float = _setting("settle")
    max_candidates: int = _setting("max_candidates")
    two_hop: bool = Settings.two_hop


class _Wind(_Strict):
    V: float = 0.0
    alpha: float = 0.0
    gust_V: float = Field(default=0.0, ge=0)
    gust_alpha: float = Field(default=0.0, ge=0)
    gust_period: float = Field(default=5.0, gt=0)


class _Uncertainty(_Strict):
    variants: int = Field(default=1, ge=1, le=MAX_VARIANTS)  # the nominal one and variants − 1 draws
    seed: int = Field(default=0, ge=0)
    relative: dict[str, float] = Field(default_factory=dict)
    corners: bool = True  # and every corner of the box relative declares (at most 2^6)
    corner_phases: int = Field(default=CORNER_PHASES, ge=1, le=MAX_CORNER_PHASES)  # gust phases 2πj/n
    delta: float = Field(default=DELTA, gt=0, lt=1)  # the guarantee's confidence is 1 − delta
    wind: _Wind = _Wind()

    @model_validator(mode="after")
    def _fields(self):
        from .uncertainty import box_corners

        for k, r in self.relative.items():  # the names are checked against the aircraft's, once loaded
            if not 0 <= r < 1:
                raise ValueError(f"relative.{k} must be in [0, 1), got {r}")
        if self.corners:
            try:
                box_corners(self.relative)
            except TrustUAVError as e:
                raise ValueError(str(e)) from None
        return self


class _Certificates(_Strict):
    """``[certificates]``: the FCMs' proof certificates, checked first at every decision
    (docs/supervisor.md, *Certificates first*): ``path`` (a ``certificates.json`` of ``trustuav
    roa``, or its folder; relative to the mission file) or ``compute = true``
    (:func:`trustuav.proof_certificates` for every usable FCM, cached on disk; ``budget`` s and
    ``samples`` basin states each), not both."""

    path: str | None = None
    compute: bool = False
    budget: float = Field(default=60.0, gt=0, le=3600)
    samples: int = Field(default=10_000, ge=100, le=1_000_000)

    @model_validator(mode="after")
    def _one(self):
        if (self.path is not None) == self.compute:
            raise ValueError(
                'give either path = "DIR/certificates.json" (of trustuav roa) or compute = true, not '
                + ("both" if self.compute else "neither")
            )
        return self


MAX_PERIODS = 100_000
"""The most control periods a mission flies (each a compiled call): 3600 s at 0.036 s."""


class MissionFile(_Strict):
    """Schema of a mission file (docs/supervisor.md#mission-files)."""

    name: str = ""
    description: str = ""
    aircraft: str = "default"
    controllers: str = "paper"
    initial_fcm: str
    x0: list[float] | None = Field(default=None, min_length=4, max_length=4)
    position0: list[float] = Field(default=[0.0, 100.0], min_length=2, max_length=2)
    duration: float = Field(gt=0, le=3600)
    control_period: float = Field(default=0.1, ge=1e-3, le=10)
    limits: _Limits = _Limits()
    verification: _Verification = _Verification()
    uncertainty: _Uncertainty = _Uncertainty()
    certificates: _Certificates | None = None
    instructions: list[Instruction] = Field(default_factory=list, max_length=1000)

    @model_validator(mode="after")
    def _times(self):
        periods = self.duration / self.control_period
        if periods > MAX_PERIODS:
            raise ValueError(
                f"duration / control_period = {periods:.3g} control periods, above the limit of "
                f"{MAX_PERIODS:,}; lengthen control_period or shorten duration"
            )
        last = -math.inf
        for i, ins in enumerate(self.instructions):
            if ins.at is not None:
                if ins.at < last:
                    raise ValueError(
                        f"instructions[{i}].at = {ins.at:g} s comes before instructions[{i - 1}]'s "
                        f"{last:g} s; timed instructions must be in time order"
                    )
                if ins.at >= self.duration:
                    raise ValueError(
                        f"instructions[{i}].at = {ins.at:g} s is not before duration = {self.duration:g} s"
                    )
                last = ins.at
        return self


@dataclass(frozen=True, eq=False)
class Mission:
    """A loaded mission: the file's content with the aircraft, FCMs and supervisor settings built."""

    spec: MissionFile
    source: str
    aircraft: object = field(repr=False)
    fcms: object = field(repr=False)
    settings: Settings
    x0: np.ndarray
    certificates: object = field(default=None, repr=False)
    """The FCMs' certificates (a list or mapping, as
    :func:`~trustuav.certify.switch.certificate_for` takes them), or None."""

    @property
    def name(self) -> str:
        return self.spec.name or Path(self.source).stem

    def supervisor(self, **kwargs) -> Supervisor:
        """A fresh supervisor for this mission, its instructions queued."""
        kwargs.setdefault("certificates", self.certificates)
        sup = Supervisor(
            self.fcms, self.spec.initial_fcm, settings=self.settings, position0=self.spec.position0, **kwargs
        )
        for ins in self.spec.instructions:
            sup.request(ins)
        return sup

    def wind(self):
        """The wind the flown aircraft meets (variant 0's), unbatched."""
        return self.fcms.variants.one(0)[1]


def _resolve(spec: str, base: Path, what: str) -> Path:
    p = Path(spec).expanduser()
    if not p.is_absolute():
        p = base / p
    if not p.exists():
        raise MissionError(
            f"{what} {spec!r} not found (looked for {p}; relative paths start at the mission's folder)"
        )
    return p


def load_mission(path, *, certificates=None) -> Mission:
    """Read and check a mission file; every problem is a :class:`MissionError` before anything flies.

    Checks: TOML and the schema (unknown keys, wrong types, strict numbers), timed instructions
    in time order and before the end, every FCM named (``initial_fcm``, ``do = "fcm"``) in the
    set, ``x0`` in the envelope, and the initial FCM usable.

    ``certificates``: proof certificates in place of the file's ``[certificates]`` table (the
    path of a ``certificates.json`` of ``trustuav roa`` or its folder, relative to the working
    directory, or a mapping or list of Certificates).
    """
    from .. import _checks as check
    from .._io import read_toml

    if not isinstance(path, (str, os.PathLike)):
        raise check.wrong("path", "the path of a mission file (TOML)", path)
    p = Path(path)
    raw = read_toml(p, "mission file", MissionError, "pass the path of a mission TOML file (see missions/)")
    source = str(p)
    return mission_from_dict(raw, source=source, base=p.resolve().parent, certificates=certificates)


def mission_from_dict(raw: dict, *, source: str = "<mission>", base=".", certificates=None) -> Mission:
    """A mission from the parsed content of a mission file (relative paths start at ``base``);
    the same checks as :func:`load_mission` (``certificates`` as there)."""
    from ..controllers.files import load_controllers
    from ..model.aircraft import load_aircraft, schema_message
    from .fcms import fcm_set
    from .uncertainty import sample_variants, uncertain_fields

    try:
        spec = MissionFile.model_validate(raw)
    except ValidationError as e:
        raise MissionError(schema_message(f"mission file {source}", e, "missions/paper.toml")) from None
    base = Path(base)
    try:
        ac = load_aircraft(None if spec.aircraft == "default" else _resolve(spec.aircraft, base, "aircraft"))
        if spec.controllers == "paper":
            cs = load_controllers(None, ac)
        elif spec.controllers == "library":  # the shipped, designed FCM library
            cs = load_controllers("library", ac)
        else:
            cs = load_controllers(_resolve(spec.controllers, base, "controller file"), ac)
    except MissionError:
        raise
    except TrustUAVError as e:
        raise MissionError(f"mission file {source}: {e}") from None
    names = list(cs)
    if spec.initial_fcm not in cs:
        raise MissionError(
            f"mission file {source}: key 'initial_fcm': unknown FCM {spec.initial_fcm!r}; "
            f"the set has {', '.join(names)}"
        )
    for i, ins in enumerate(spec.instructions):
        if ins.do == "fcm":
            bad = [n for n in ins.names if n not in cs]
            if bad:
                raise MissionError(
                    f"mission file {source}: key 'instructions.{i}.fcm': unknown FCM "
                    f"{', '.join(map(repr, bad))}; "
                    f"the set has {', '.join(names)}"
                )
    lim = spec.limits
    first = ac.input_names[0]
    for k in ("CT", "delta_t"):  # the thrust input by the structure's name for it
        if getattr(lim, k) is not None and k != first:
            raise MissionError(
                f"mission file {source}: key 'limits.{k}': aircraft {ac.name!r} has no input {k}; "
                f"its inputs are {', '.join(ac.input_names)}"
            )
    lim_first = getattr(lim, first, None) if first in ("CT", "delta_t") else None
    pairs = (
        lim_first or [ac.input_lower[0], ac.input_upper[0]],
        lim.delta_e or [ac.input_lower[1], ac.input_upper[1]],
    )
    lo = np.array([pairs[0][0], pairs[1][0]], float)
    hi = np.array([pairs[0][1], pairs[1][1]], float)
    params = ac.params._replace(u_lo=lo, u_hi=hi)
    u = spec.uncertainty
    allowed = uncertain_fields(params)
    bad = [k for k in u.relative if k not in allowed]
    if bad:
        raise MissionError(
            f"mission file {source}: key 'uncertainty.relative.{bad[0]}': {bad[0]!r} is not a parameter "
            f"of aircraft {ac.name!r} (structure {ac.model.name}); use {', '.join(allowed)}"
        )
    variants = sample_variants(
        params,
        u.variants,
        seed=u.seed,
        relative=u.relative,
        wind_const=(u.wind.V, u.wind.alpha),
        gust=(u.wind.gust_V, u.wind.gust_alpha),
        gust_period=u.wind.gust_period,
        corners=u.corners,
        corner_phases=u.corner_phases,
        delta=u.delta,
    )
    fcms = fcm_set(cs, ac, u_lower=lo, u_upper=hi, variants=variants)
    if fcms[spec.initial_fcm].problem:
        raise MissionError(
            f"mission file {source}: the initial FCM {spec.initial_fcm} cannot be flown: "
            f"{fcms[spec.initial_fcm].problem}"
        )
    x0 = np.asarray(spec.x0, float) if spec.x0 is not None else fcms[spec.initial_fcm].state.copy()
    why = ac.envelope_violation(x0)
    if why is not None:
        raise MissionError(f"mission file {source}: key 'x0' = {x0.tolist()} is outside the envelope: {why}")
    xl = [(getattr(lim, k) or [-math.inf, math.inf])[0] for k in ("V", "alpha", "theta", "q")]
    xu = [(getattr(lim, k) or [-math.inf, math.inf])[1] for k in ("V", "alpha", "theta", "q")]
    if np.any(x0 < xl) or np.any(x0 > xu):
        raise MissionError(f"mission file {source}: key 'x0' = {x0.tolist()} is outside the state limits")
    v = spec.verification
    settings = Settings(
        **{k: getattr(v, k) for k in SETTINGS_RANGES},
        input_policy=lim.policy,
        two_hop=v.two_hop,
        x_lower=tuple(xl),
        x_upper=tuple(xu),
    )
    certs = _certificates(spec, source, base, ac, cs, fcms, lim.policy, certificates)
    return Mission(spec, source, ac, fcms, settings, x0, certs)


def _certificates(spec, source, base, ac, cs, fcms, policy, given):
    """The mission's certificates: ``given`` (the caller's), else the file's ``[certificates]``."""
    from .certified import certificates_arg

    try:
        if given is not None:
            return certificates_arg(given, cs)
        t = spec.certificates
        if t is None:
            return None
        if t.path is not None:
            return certificates_arg(_resolve(t.path, base, "certificates"), cs)
        from ..certify.switch import proof_certificates

        usable = {n: cs[n] for n in cs if not fcms[n].problem}
        return proof_certificates(ac, usable, input_policy=policy, budget=t.budget, samples=t.samples)
    except MissionError:
        raise
    except TrustUAVError as e:
        raise MissionError(f"mission file {source}: key 'certificates': {e}") from None


# --------------------------------------------------------------------------- flying it
@dataclass(frozen=True, eq=False)
class MissionResult:
    """A flown mission.

    Attributes
    ----------
    mission : Mission
    time : ndarray (N,)
        A switch time appears twice (the old FCM's last sample, the new one's first).
    states : ndarray (N, 4)
    inputs : ndarray (N, 2)
        As applied (clipped under ``saturate``).
    commands : ndarray (N, 2)
        Before clipping.
    position : ndarray (N, 2)
        ``[X, h]``.
    active : tuple of str
    events : list of Event
        The supervisor's log (:class:`~trustuav.supervisor.events.Event`, each reading as its
        JSON object; ``to_dict()`` is that object).
    completed : bool
    message : str
    supervisor : Supervisor
    """

    mission: Mission
    time: np.ndarray
    states: np.ndarray
    inputs: np.ndarray
    commands: np.ndarray
    position: np.ndarray
    active: tuple
    events: list
    completed: bool
    message: str
    supervisor: Supervisor = field(repr=False)

    def switches(self) -> list:
        return [e for e in self.events if e["kind"] == "switch"]


def fly_period(params, gains, y, t0, t1, *, rtol, atol, x_lo, x_hi, saturate, wind, n_out=3, batched=False):
    """One control period ``[t0, t1]`` under ``gains``, with ``wind``: ``(ts, ys, status, bound,
    t_stop, y_stop)`` as numpy, samples past a stop removed. With ``batched``, ``params``,
    ``gains`` and ``wind`` already carry a batch axis of one (a loop builds them once)."""
    from ..engine._api import broadcast
    from ._kernel import segment_batch

    if not batched:
        params, gains, wind = broadcast(params, 1), broadcast(gains, 1), broadcast(wind, 1)
    one = lambda a: np.asarray(a, float)[None]  # noqa: E731
    seg = segment_batch(
        params,
        gains,
        one(y),
        one(t0),
        one(t1),
        one(rtol),
        one(atol),
        one(x_lo),
        one(x_hi),
        one(float(saturate)),
        wind,
        n_out=n_out,
    )
    ts, ys = np.asarray(seg.ts)[0], np.asarray(seg.ys)[0]
    keep = np.isfinite(ts) & np.all(np.isfinite(ys), axis=1)
    return (
        ts[keep],
        ys[keep],
        int(np.asarray(seg.status)[0]),
        int(np.asarray(seg.bound)[0]),
        float(np.asarray(seg.t_stop)[0]),
        np.asarray(seg.y_stop)[0],
    )


def run_mission(mission: Mission | str | Path, *, on_event=None, on_phase=None) -> MissionResult:
    """Fly a mission: :meth:`Supervisor.step` at every control period (and exactly at each
    timed instruction and re-check), each period flown with the active FCM's continuous
    control law on the nominal aircraft in the declared wind.

    ``on_event(event)`` is called with each event the supervisor logs; ``on_phase(phase, done,
    total)`` as the flight moves on: "compiling the flight program" before the first period,
    then "flying the mission" with ``done`` the simulated time t and ``total`` the mission's
    duration, in seconds. Neither changes the result."""
    from ..engine._dynamics import control_law
    from ..engine._status import Status

    if on_phase is not None and not callable(on_phase):
        from .. import _checks as check

        raise check.wrong("on_phase", "a callable on_phase(phase, done, total) or None", on_phase)
    m = mission if isinstance(mission, Mission) else load_mission(mission)
    sup = m.supervisor(on_event=on_event)
    s = m.settings
    from ..engine._api import broadcast

    params, wind = broadcast(m.fcms.params, 1), broadcast(m.wind(), 1)
    gains1 = {n: broadcast(m.fcms[n].controller.gains, 1) for n in m.fcms}
    x_lo, x_hi = np.asarray(s.x_lower, float), np.asarray(s.x_upper, float)
    T, t_end = m.spec.control_period, m.spec.duration
    y = np.r_[m.x0, m.spec.position0]
    t = 0.0
    T_rows, Y_rows, A_rows = [], [], []
    completed, message = True, f"reached the end of the mission at t = {t_end:g} s"
    prev_active, last_end = None, None
    k = 0
    if on_phase is not None:
        on_phase("compiling the flight program (cached for later runs)", None, None)
    while t < t_end - 1e-9:
        if on_phase is not None and t > 0:
            on_phase("flying the mission", t, t_end)
        sup.step(t, y)
        name = sup.active
        if prev_active is not None and name != prev_active and last_end is not None:
            T_rows.append(last_end[0])
            Y_rows.append(last_end[1])
            A_rows.append(prev_active)
        k += 1
        t1 = min(k * T, t_end)  # the period grid, not drifting
        t1 = min(t1, sup.next_deadline(t))
        if t1 <= t + 1e-9:
            t1 = min(t + T, t_end)
        ts, ys, status, bound, t_stop, y_stop = fly_period(
            params,
            gains1[name],
            y,
            t,
            t1,
            rtol=s.rtol,
            atol=s.atol,
            x_lo=x_lo,
            x_hi=x_hi,
            saturate=sup.saturate,
            wind=wind,
            batched=True,
        )
        if abs(t1 - k * T) > 1e-9 and t1 < k * T:
            k -= 1  # a period cut at a deadline: the next one finishes it
        T_rows += list(ts[:-1])
        Y_rows += list(ys[:-1])
        A_rows += [name] * (len(ts) - 1)
        if status != Status.OK:
            completed = False
            why = m.aircraft.stop_reason(status, bound, y_stop[:4], x_lo, x_hi)
            message = f"the flight stopped at t = {t_stop:.4g} s under {name}: {why}"
            T_rows.append(t_stop)
            Y_rows.append(y_stop)
            A_rows.append(name)
            break
        last_end = (ts[-1], ys[-1])
        prev_active = name
        t, y = float(ts[-1]), ys[-1]
    else:
        if on_phase is not None:
            on_phase("flying the mission", t_end, t_end)
        sup.step(t, y)  # decisions due at the very end are logged
        T_rows.append(t)
        Y_rows.append(y)
        A_rows.append(sup.active)
    time = np.asarray(T_rows, float)
    Y = np.asarray(Y_rows, float)
    states = Y[:, :4]
    commands = np.empty((time.size, 2))
    for n in set(A_rows):
        rows = np.array([a == n for a in A_rows])
        commands[rows] = control_law(m.fcms[n].controller.gains, states[rows])
    inputs = np.clip(commands, m.fcms.u_lower, m.fcms.u_upper) if sup.saturate else commands.copy()
    return MissionResult(
        m, time, states, inputs, commands, Y[:, 4:6], tuple(A_rows), sup.events, completed, message, sup
    )
