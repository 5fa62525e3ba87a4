"""Transcription and trust: may the UAV switch from the parent to a child at t_d?

Paper Section 3 and Definitions 2-5, docs/model.md#transcription-and-trust.

*Criterion* (a heuristic, paper eqs. 19-20). Fly every candidate controller from the same
x0. The **parent** is the one whose σmax(E) is smallest at the decision time t_d. A child
d qualifies for a transient transcription (TTT) when

    σmax(E_p(x_p(t_d))) < σmax(E_d(x_d(t_d)))                  (eq. 19)

and for a steady-state transcription (SSTT) with x_p(t_d) replaced by the parent's
auxiliary equilibrium (eq. 20).

*Verification* (Definitions 2-5). Fly the child from x_dp = x_p(t_d). The switch is
**trustable** when the child converges to its own auxiliary equilibrium within the
horizon, A_G(x) is Hurwitz along the way, and the inputs stay within their limits. Both
are decided at every monitoring sample and at every solver step between them: the
Routh-Hurwitz margin of A_G(x) and the commands' distances to their limits are solver events,
located by root finding where they cross zero, and the flight goes on past a crossing
(``engine/_kernel._checked_flight``), so the verdict does not depend on how many samples are
kept. An excursion that begins and ends inside one solver step is not seen.
The Krasovskii derivative V̇_K is reported beside the verdict but does not decide it:
V̇_K < 0 is sufficient for stability, not necessary, and with P from ``A0ᵀP + PA0 = −I``
it turns positive for a while after the paper's own G3 → G4 switch although that switch
converges with a Hurwitz Jacobian throughout. The criterion and the verification can
disagree; both are reported.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from .. import _checks as check
from .._numerics import ShortRepr, runs
from ..controllers.controller import Controller, controller_arg
from ..engine._status import Verdict
from ..errors import ArgumentError, TrustUAVError
from ..model.aircraft import INPUT_NAMES
from ..options import DEFAULT_SOLVER, INPUT_POLICIES, SolverOptions
from .equilibria import FCM, auxiliary_equilibrium
from .monitor import Monitor, monitor, monitor_trajectory
from .simulate import Trajectory, simulate_many

__all__ = [
    "INPUT_POLICIES",
    "Candidate",
    "Transcription",
    "Verification",
    "choose_parent",
    "criterion_windows",
    "eq19",
    "eq20",
    "transcription",
    "verify_switch",
    "verify_switches",
]

STEADY_TOL = 1e-4
"""The parent is at steady state at t_d when ‖x_p(t_d) − x_a‖₂ is below this (the same
tolerance as a verified child's convergence): then SSTT (eq. 20) applies, else TTT (eq. 19)."""


@dataclass(frozen=True, eq=False, repr=False)
class Verification(ShortRepr):
    """A switch parent → child at t_d, flown and checked (Definitions 2-5).

    Attributes
    ----------
    parent, child : str
    t_d : float
    x_dp : ndarray, shape (4,)
        The switch point x_p(t_d).
    verified : bool
        Trustable.
    reason : str
        ``"trustable"``, or the first reason it is not.
    verdict : str
        That reason's :class:`~trustuav.engine.Verdict` key (``"trustable"``, ``"input_limit"``,
        ``"not_hurwitz"``, ...), for a table or a picture to sort by.
    converged : bool
    final_distance : float
        ‖x(t_d + horizon) − x_a(child)‖₂ (or at the point the run stopped).
    hurwitz : bool
        A_G(x) Hurwitz along the whole child's flight: at every monitoring sample and at every
        solver step between them (its Routh-Hurwitz margin is a solver event).
    max_real_eig : float
        Worst (largest) real part of an eigenvalue of A_G(x) at the child's monitoring samples.
    t_not_hurwitz : float or None
        The first time A_G(x) was not Hurwitz (at a sample, or located between them), s.
    krasovskii_decreasing : bool
        V̇_K < 0 wherever f ≠ 0 along the child's flight (reported, not part of the verdict).
    max_V_K_dot : float
    krasovskii_first_increase : float or None
        First time V̇_K ≥ 0, s.
    inputs_within_limits : bool
        No command outside its limits at a sample or (policy ``check``) between the samples.
    worst_input_violation : float
        The largest violation at a sample (0 when only a crossing between samples was found).
    worst_input : str or None
    worst_input_time : float or None
    input_policy : str
    trajectory : Trajectory
        Parent from x0 to t_d, then the child to t_d + horizon.
    monitor : Monitor
        Along ``trajectory``.
    certified : bool
        A proof certificate of the child covers the switch (``trustuav.certify.switch``): the
        flight verified and entered the certificate, which proves convergence for all time.
        False until certified by :func:`trustuav.certify_verifications`.
    certification : Certification or None
        Why it is or is not certified; None when no certificates were asked for.
    """

    parent: str
    child: str
    t_d: float
    x_dp: np.ndarray
    verified: bool
    reason: str
    converged: bool
    final_distance: float
    hurwitz: bool
    max_real_eig: float
    krasovskii_decreasing: bool
    max_V_K_dot: float
    krasovskii_first_increase: float | None
    inputs_within_limits: bool
    worst_input_violation: float
    worst_input: str | None
    worst_input_time: float | None
    input_policy: str
    horizon: float
    trajectory: Trajectory = field(repr=False)
    monitor: Monitor = field(repr=False)
    t_not_hurwitz: float | None = None
    verdict: str = Verdict.TRUSTABLE.key
    certified: bool = False
    certification: object = field(default=None, repr=False)

    def to_dict(self) -> dict:
        return {
            "verified": self.verified,
            "reason": self.reason,
            "verdict": self.verdict,
            "converged": self.converged,
            "final_distance": self.final_distance,
            "hurwitz": self.hurwitz,
            "max_real_eig": self.max_real_eig,
            "krasovskii_decreasing": self.krasovskii_decreasing,
            "max_V_K_dot": self.max_V_K_dot,
            "krasovskii_first_increase": self.krasovskii_first_increase,
            "inputs_within_limits": self.inputs_within_limits,
            "worst_input_violation": self.worst_input_violation,
            "worst_input": self.worst_input,
            "worst_input_time": self.worst_input_time,
            "input_policy": self.input_policy,
            "horizon": self.horizon,
            "x_dp": self.x_dp.tolist(),
            "t_not_hurwitz": self.t_not_hurwitz,
            "certified": self.certified,
            "certification": None if self.certification is None else self.certification.to_dict(),
        }


def verify_switch(
    parent: Controller,
    child: Controller,
    x0,
    t_d: float,
    *,
    horizon: float = 30.0,
    tol: float = 1e-4,
    input_policy: str = "check",
    dt: float = 0.01,
    child_fcm: FCM | None = None,
    solver_options: SolverOptions = DEFAULT_SOLVER,
) -> Verification:
    """Fly ``parent`` from ``x0``, switch to ``child`` at ``t_d`` and check the result.

    Parameters
    ----------
    parent, child : Controller
    x0 : array_like, shape (4,)
    t_d : float
        Decision time, s (> 0).
    horizon : float
        How long the child flies after the switch, s.
    tol : float
        Convergence: ‖x − x_a(child)‖₂ below this at the end of the horizon.
    input_policy : {"check", "saturate", "ignore"}
        See :data:`INPUT_POLICIES`.
    dt : float
        Output spacing of the checks along the way, s.
    child_fcm : FCM, optional
        The child's auxiliary equilibrium, if already computed.
    solver_options : SolverOptions
        The solver of the parent's and the child's flights (default :data:`DEFAULT_SOLVER`).
    """
    controller_arg(child, "child")  # named as the caller named them; the rest in verify_switches
    check.positive(t_d, "t_d", " s")
    if child_fcm is not None:
        check.instance(child_fcm, "child_fcm", FCM, "an FCM (trustuav.auxiliary_equilibrium(child)) or None")
    return verify_switches(
        parent, [child], x0, [t_d], horizon=horizon, tol=tol, input_policy=input_policy, dt=dt,
        child_fcms=None if child_fcm is None else [child_fcm], solver_options=solver_options,
    )[0]  # fmt: skip


def verify_switches(
    parent: Controller,
    children: Sequence[Controller],
    x0,
    t_d,
    *,
    horizon=30.0,
    tol: float = 1e-4,
    input_policy: str = "check",
    dt: float = 0.01,
    child_fcms: Sequence[FCM] | None = None,
    solver_options: SolverOptions = DEFAULT_SOLVER,
) -> list[Verification]:
    """:func:`verify_switch` for many switches from one ``x0``, as batches: the parent is flown
    once (its state at each decision time seeds every child there), and the children fly
    together in one engine call.

    Switch ``i`` is ``parent`` → ``children[i]`` at ``t_d[i]``: ``children`` and ``t_d`` are
    paired element by element (zipped), not crossed into a grid. ``t_d=[1.0, 6.0]`` with
    children ``[G1, G4]`` verifies two switches, G1 at 1 s and G4 at 6 s. For every child at
    every time, list each pair: children ``[G1, G1, G4, G4]`` with ``t_d=[1.0, 6.0, 1.0, 6.0]``.
    A single number ``t_d`` serves every child.

    Parameters
    ----------
    parent : Controller
    children : sequence of Controller
        Switch ``i`` goes to ``children[i]``; a child may appear more than once.
    x0 : array_like, shape (4,)
    t_d : float or sequence of float
        Decision times, s (> 0): a sequence as long as ``children``, ``t_d[i]`` the time of
        switch ``i``; or one number for every switch.
    horizon : float or sequence of float
        How long each child flies after its switch, s (paired the same way).
    tol, input_policy, dt, solver_options
        As :func:`verify_switch`.
    child_fcms : sequence of FCM, optional
        The children's auxiliary equilibria, if already computed (one per entry of ``children``).

    Returns
    -------
    list of Verification
        One per switch, in the order of ``children``.
    """
    from ..engine._verify import child_checks
    from .simulate import assemble, fly_schedule, fly_segments

    # every argument, named in any error, before any work
    controller_arg(parent, "parent")
    if isinstance(children, (str, bytes, Mapping)) or not isinstance(children, Sequence):
        raise check.wrong("children", "a sequence of Controllers", children)
    children = [controller_arg(c, f"children[{i}]") for i, c in enumerate(children)]
    B = len(children)
    check.state_arg(x0, "x0")
    t_ds = _per_switch(t_d, "t_d", B)
    horizons = _per_switch(horizon, "horizon", B)
    check.positive(tol, "tol")
    check.choice(input_policy, "input_policy", INPUT_POLICIES)
    dt = check.positive(dt, "dt", " s")
    check.instance(solver_options, "solver_options", SolverOptions, "a trustuav.SolverOptions")
    if B:
        check.samples(
            float((t_ds + horizons).max()) / dt + 1,
            f"{check.name('t_d')} + {check.name('horizon')} = {float((t_ds + horizons).max()):g} s at "
            f"{check.name('dt')} = {dt:g} s",
            f"raise {check.name('dt')}, or shorten {check.name('t_d')} or {check.name('horizon')}",
        )
    if child_fcms is not None:
        if isinstance(child_fcms, (str, bytes, Mapping)) or not isinstance(child_fcms, Sequence):
            raise check.wrong("child_fcms", "a sequence of FCMs, one per child", child_fcms)
        if len(child_fcms) != B:
            raise ArgumentError(
                f"{check.name('child_fcms')} has {len(child_fcms)} entries for {B} children",
                check.name("child_fcms"),
            )
        for i, f in enumerate(child_fcms):
            check.instance(f, f"child_fcms[{i}]", FCM, "an FCM (trustuav.auxiliary_equilibrium(child))")
    for child in children:
        if child.name == parent.name:
            raise ArgumentError(f"the child must differ from the parent; both are {parent.name}", "children")
    if B == 0:
        return []
    fcms = list(child_fcms) if child_fcms is not None else [auxiliary_equilibrium(c) for c in children]
    ac = parent.aircraft
    ends = t_ds + horizons
    grid = np.arange(0.0, float(ends.max()) + 0.5 * dt, dt)
    opts = dict(options=solver_options, saturate=input_policy == "saturate")
    opts.update(x_lo=np.full(4, -np.inf), x_hi=np.full(4, np.inf))
    # The parent once, in segments that end exactly at each decision time.
    stops = np.unique(t_ds)
    schedule = [(parent, 0.0)] + [(parent, float(t)) for t in stops[:-1]]
    y0 = np.r_[np.asarray(x0, float).reshape(4), 0.0, 0.0]
    p_pieces, p_done, p_message, p_status = fly_schedule(ac, schedule, y0, float(stops[-1]), grid, **opts)
    reached = {float(t): k for k, t in enumerate(stops[: len(p_pieces)]) if p_done or k < len(p_pieces) - 1}

    def parent_part(k: int) -> list:
        # One parent stretch: the later segments without their first sample (the segment
        # boundary, already the previous segment's last).
        out = [p_pieces[0]]
        out += [(c, t[1:], y[1:]) for c, t, y in p_pieces[1 : k + 1]]
        return out

    items, which = [], []
    for i, child in enumerate(children):
        k = reached.get(float(t_ds[i]))
        if k is not None:
            y_dp = p_pieces[k][2][-1]
            g = np.concatenate([[t_ds[i]], grid[(grid > t_ds[i]) & (grid < ends[i])], [ends[i]]])
            items.append((child, y_dp, float(t_ds[i]), float(ends[i]), g))
            which.append(i)
    checks = child_checks(input_policy == "check")
    flown = dict(zip(which, fly_segments(ac, items, checks=checks, **opts))) if items else {}
    out = []
    for i, child in enumerate(children):
        if i in flown:
            seg_t, seg_y, status, message, t_first = flown[i]
            ok = int(status) == 0
            pieces = [*parent_part(reached[float(t_ds[i])]), (child, seg_t, seg_y)]
            msg = f"reached t_final = {float(ends[i])} s" if ok else message
            traj = assemble(ac, pieces, opts["saturate"], ok, msg, status, [float(t_ds[i])])
        else:
            traj = assemble(ac, p_pieces, opts["saturate"], False, p_message, p_status, [])
            t_first = np.full(len(checks), np.inf)
        out.append(
            _verification(
                parent, child, float(t_ds[i]), float(horizons[i]), tol, input_policy, traj, fcms[i], t_first
            )
        )
    return out


def _verification(parent, child, t_d, horizon, tol, input_policy, traj, fcm, t_first) -> Verification:
    """Metrics (the engine's reduction), verdict code and reason text for one flown switch;
    ``t_first``: where the child's flight failed its checks between the samples."""
    mon = monitor_trajectory(traj)
    # the child's samples: from its first to the end (the parent never follows it)
    n = traj.time.size
    first = traj.active.index(child.name) if traj.switch_times and child.name in traj.active else n
    m = np.arange(first, n)
    x_dp = traj.states[m[0]] if m.size else traj.states[-1]
    met = _child_metrics(child, traj, mon, m, fcm.state, tol, input_policy, t_first)
    verdict = Verdict(met["verdict"])
    reason = reason_text(
        verdict, met, parent=parent.name, t_d=t_d, horizon=horizon, tol=tol, message=traj.message
    )
    return Verification(
        parent=parent.name,
        child=child.name,
        t_d=float(t_d),
        x_dp=np.asarray(x_dp),
        verified=verdict == Verdict.TRUSTABLE,
        reason=reason,
        converged=met["converged"],
        final_distance=met["final_distance"],
        hurwitz=met["hurwitz"],
        max_real_eig=met["max_real_eig"],
        krasovskii_decreasing=met["krasovskii_first_increase"] is None and m.size > 0,
        max_V_K_dot=met["max_V_K_dot"],
        krasovskii_first_increase=met["krasovskii_first_increase"],
        inputs_within_limits=met["worst_violation"] == 0.0 and met["worst_input"] is None,
        worst_input_violation=met["worst_violation"],
        worst_input=met["worst_input"],
        worst_input_time=met["worst_time"],
        input_policy=input_policy,
        horizon=float(horizon),
        trajectory=traj,
        monitor=mon,
        t_not_hurwitz=met["t_not_hurwitz"],
        verdict=verdict.key,
    )


def _child_metrics(
    child: Controller,
    traj: Trajectory,
    mon: Monitor,
    m: np.ndarray,
    x_a,
    tol: float,
    input_policy: str,
    t_first: np.ndarray,
) -> dict:
    """The engine's metric reduction (:func:`~trustuav.engine._verify.reduce_metrics`) on the
    child's samples ``m`` of ``traj`` and its monitor, as plain Python numbers."""
    from ..engine._api import capacity
    from ..engine._linalg import max_real_eig_candidates
    from ..engine._verify import reduce_batch

    parent_ok = m.size > 0
    idx = m if parent_ok else np.array([traj.time.size - 1])
    n = idx.size
    cap = capacity(n)

    def padded(rows):  # the child's samples, padded to the capacity
        out = np.zeros((cap, *rows.shape[1:]))
        out[:n] = rows
        return out[None]

    one = lambda v: np.asarray(v)[None]  # noqa: E731
    valid = np.zeros(cap, bool)
    valid[:n] = True
    out = reduce_batch(
        padded(traj.time[idx]),
        valid[None],
        # the largest Re λ(A_G) over the samples and where: exact, from a few dozen eigenvalue solves
        padded(max_real_eig_candidates(mon.jacobian[idx])),
        padded(mon.V_K_dot[idx]),
        padded(mon.f_norm[idx]),
        padded(traj.commands[idx]),
        one(child.aircraft.u_lower),
        one(child.aircraft.u_upper),
        one(traj.status),
        one(np.r_[traj.states[-1], 0.0, 0.0]),
        one(np.asarray(x_a, float)),
        one(float(tol)),
        one(input_policy == "check"),
        one(parent_ok),
        one(np.asarray(t_first, float)),
    )
    d = {k: np.asarray(v)[0] for k, v in out._asdict().items()}
    d = {k: v.item() if v.ndim == 0 else v for k, v in d.items()}
    j = int(d["worst_input"])
    d["worst_input"] = INPUT_NAMES[j] if j >= 0 else None
    for k in ("worst_time", "krasovskii_first_increase", "t_not_hurwitz"):
        d[k] = None if not np.isfinite(d[k]) else float(d[k])
    if not parent_ok:
        d.update(max_real_eig=float("nan"), hurwitz=False, max_V_K_dot=float("nan"), worst_violation=0.0)
        d.update(worst_input=None, worst_time=None, krasovskii_first_increase=None, t_not_hurwitz=None)
    for k in ("converged", "hurwitz", "worst_below"):
        d[k] = bool(d[k])
    return d


def limit_side(below) -> str:
    """Which limit an ``INPUT_LIMIT`` command left, in words: ``"below its lower"`` or
    ``"above its upper"`` (then ``" limit"``); shared by :func:`reason_text` and the
    supervisor's reasons."""
    return "below its lower" if below else "above its upper"


def hurwitz_text(t_not_hurwitz, max_real_eig, t_max_real_eig, subject: str = "A_G(x) was") -> str:
    """Why the Jacobian test failed, in words: when it first failed and, where the monitoring
    samples missed it, the largest Re λ they saw (the one copy of this sentence; the
    supervisor's reasons pass their ``subject``, "A_G(x) of G2 is")."""
    t = t_not_hurwitz if t_not_hurwitz is not None and np.isfinite(t_not_hurwitz) else t_max_real_eig
    if max_real_eig >= 0:
        return (
            f"{subject} not Hurwitz along the way, from t = {t:.4g} s "
            f"(Re λ = {max_real_eig:.3g} at t = {t_max_real_eig:.4g} s)"
        )
    return (
        f"{subject} not Hurwitz along the way, from t = {t:.4g} s, between the monitoring samples "
        f"(located at the solver's steps; at the samples the largest Re λ is {max_real_eig:.3g}, "
        f"at t = {t_max_real_eig:.4g} s)"
    )


def reason_text(
    verdict, met: dict, *, parent: str, t_d: float, horizon: float, tol: float, message: str
) -> str:
    """Words for a :class:`~trustuav.engine.Verdict` code and its metrics (the supervisor's,
    which name the FCM and the variant, are its own: ``supervisor.candidates.Verifier.reason``)."""
    if verdict == Verdict.PARENT_NOT_REACHED:
        return f"the parent {parent} did not reach t_d = {t_d} s: {message}"
    if verdict == Verdict.DIVERGED:
        return f"the child diverged: {message}"
    if verdict == Verdict.NOT_CONVERGED:
        return (
            f"the child did not converge to its auxiliary equilibrium within {horizon} s "
            f"(distance {met['final_distance']:.3g} > {tol:g})"
        )
    if verdict == Verdict.NOT_HURWITZ:
        return hurwitz_text(met.get("t_not_hurwitz"), met["max_real_eig"], met["t_max_real_eig"])
    if verdict == Verdict.INPUT_LIMIT:
        side = limit_side(met["worst_below"])
        by = (
            f"by {met['worst_violation']:.3g} at"
            if met["worst_violation"] > 0
            else "crossing it between the monitoring samples at"
        )
        return (
            f"the child commands {met['worst_input']} {side} limit, {by} "
            f"t = {met['worst_time']:.4g} s (input policy 'check'; the policy 'saturate' flies it clipped)"
        )
    return Verdict.TRUSTABLE.label


# --------------------------------------------------------------------------- criterion
def choose_parent(sigma_max: Mapping[str, float]) -> str | None:
    """The paper's parent: the controller with the smallest σmax(E) at t_d, among those with a
    defined (finite) value; ``None`` when none has one. The one copy of this rule.

    Parameters
    ----------
    sigma_max : mapping of str to float
        σmax(E) at t_d of each controller flown from x0 (NaN or None where undefined).
    """
    if not isinstance(sigma_max, Mapping):
        raise check.wrong("sigma_max", "a mapping of controller names to σmax(E)", sigma_max)
    for n, v in sigma_max.items():
        if v is not None and v == v:  # None and NaN mean undefined
            check.real(v, f"sigma_max[{n!r}]", finite=False)
    finite = {n: float(v) for n, v in sigma_max.items() if v is not None and np.isfinite(v)}
    return min(finite, key=finite.get) if finite else None


def eq19(sigma_parent, sigma_child):
    """TTT criterion (paper eq. 19): ``σmax(E_p(x_p(t_d))) < σmax(E_d(x_d(t_d)))``; False
    where either is undefined (NaN). Works on numbers and arrays."""
    return np.asarray(sigma_parent) < np.asarray(sigma_child)


def eq20(sigma_parent_aux, sigma_child):
    """SSTT criterion (paper eq. 20): eq. 19 with the parent at its auxiliary equilibrium."""
    return eq19(sigma_parent_aux, sigma_child)


# --------------------------------------------------------------------------- criterion
def criterion_windows(time, sigma_parent, sigma_child) -> list[tuple[float, float]]:
    """Time intervals where eq. 19 holds, σ_p(x_p(t)) < σ_d(x_d(t)), as ``(start, end)``."""
    t = np.asarray(time, float)
    return [(float(t[r.start]), float(t[r.stop - 1])) for r in runs(eq19(sigma_parent, sigma_child))]


@dataclass(frozen=True, eq=False, repr=False)
class Candidate(ShortRepr):
    """One child candidate at t_d: the criterion and the verification side by side."""

    name: str
    sigma_max: float
    ttt: bool
    sstt: bool
    windows: list
    verification: Verification

    criterion: str = "TTT"

    @property
    def qualifies(self) -> bool:
        """The criterion that applies at t_d (:attr:`Transcription.criterion`) says yes."""
        return self.sstt if self.criterion == "SSTT" else self.ttt

    @property
    def agree(self) -> bool:
        """The criterion that applies at t_d and the verification reach the same verdict."""
        return self.qualifies == self.verification.verified

    def to_dict(self) -> dict:
        v = self.verification
        return {
            "ttt": self.ttt,
            "sstt": self.sstt,
            "verified": v.verified,
            "certified": v.certified,
            "reason": v.reason,
            "final_distance": v.final_distance,
            "max_real_eig": v.max_real_eig,
            "sigma_max": self.sigma_max,
            "criterion_agrees": self.agree,
            "criterion": self.criterion,
            "qualifies": self.qualifies,
            "windows": [list(w) for w in self.windows],
            "verification": v.to_dict(),
        }


@dataclass(frozen=True, eq=False, repr=False)
class Transcription(ShortRepr):
    """The paper's transcription analysis at one decision point (eqs. 19-23).

    Attributes
    ----------
    parent : str
    t_d : float
    x0 : ndarray
    sigma_max : dict of str to float
        σmax(E) at t_d of each controller flown alone from x0 (eq. 23); NaN for one that
        leaves the envelope before t_d (its criterion tests are then False).
    sigma_parent_aux : float
        σmax(E_p) at the parent's auxiliary equilibrium (eq. 20).
    candidates : dict of str to Candidate
    trajectories : dict of str to Trajectory
        Each controller flown alone from x0 over [0, t_final].
    monitors : dict of str to Monitor
    fcms : dict of str to FCM
    auto : bool
        Whether the parent was chosen by the smallest σmax at t_d.
    """

    parent: str
    t_d: float
    x0: np.ndarray
    sigma_max: dict
    sigma_parent_aux: float
    candidates: dict
    trajectories: dict = field(repr=False)
    monitors: dict = field(repr=False)
    fcms: dict = field(repr=False)
    auto: bool = False
    parent_distance: float = float("nan")
    steady_tol: float = 1e-4

    @property
    def criterion(self) -> str:
        """Which criterion applies at t_d: ``"SSTT"`` (eq. 20) when the parent has reached its
        auxiliary equilibrium (‖x_p(t_d) − x_a‖₂ < ``steady_tol``), else ``"TTT"`` (eq. 19)."""
        return "SSTT" if self.parent_distance < self.steady_tol else "TTT"

    @property
    def ttt_children(self) -> list[str]:
        """Candidates that pass the TTT criterion (eq. 19): the paper's "children" of eq. 23
        (``to_dict()["children"]``), not the ``children=`` that were tested."""
        return [n for n, c in self.candidates.items() if c.ttt]

    @property
    def smallest_sigma(self) -> str | None:
        """The controller with the smallest σmax at t_d, among those that reached t_d."""
        return choose_parent(self.sigma_max)

    def to_dict(self) -> dict:
        return {
            "parent": self.parent,
            "t_d": self.t_d,
            "sigma_max": dict(self.sigma_max),
            "candidates": {n: c.to_dict() for n, c in self.candidates.items()},
            "children": self.ttt_children,
            "sigma_parent_aux": self.sigma_parent_aux,
            "smallest_sigma": self.smallest_sigma,
            "auto": self.auto,
            "x0": self.x0.tolist(),
            "criterion": self.criterion,
            "parent_distance_to_aux": self.parent_distance,
            "qualified": [n for n, c in self.candidates.items() if c.qualifies],
        }


def _per_switch(value, arg: str, n: int) -> np.ndarray:
    """One positive time per switch: a number for all, or a sequence of ``n``."""
    if isinstance(value, (str, bytes)):
        raise check.wrong(arg, f"a positive number or a sequence of {n}", value)
    if np.ndim(value) == 0:
        return np.full(n, check.positive(value, arg, " s"))
    a = check.array(value, arg, (n,), what=f"one time per child ({n})")
    for i, v in enumerate(a):
        check.positive(v, f"{arg}[{i}]", " s")
    return a


def _check_transcription(controllers, x0, t_d, parent, children, t_final, horizon, input_policy, dt) -> None:
    """:func:`transcription`'s arguments; ``t_final`` must pass ``t_d``."""
    name, setting = check.name, check.setting
    if isinstance(controllers, Mapping):
        for k, c in controllers.items():
            check.text(k, "controllers (a key)")
            controller_arg(c, f"controllers[{k!r}]")
    elif isinstance(controllers, Sequence) and not isinstance(controllers, (str, bytes)):
        for i, c in enumerate(controllers):
            controller_arg(c, f"controllers[{i}]")
    else:
        raise check.wrong(
            "controllers", "a mapping of names to Controllers, or a sequence of Controllers", controllers
        )
    if len(controllers) == 0:
        raise ArgumentError(f"no controllers given ({name('controllers')} is empty)", name("controllers"))
    check.state_arg(x0, "x0")
    t_d = check.positive(t_d, "t_d", " s")
    if parent is not None:
        check.text(parent, "parent")
    if children is not None:
        if isinstance(children, (str, bytes)) or not isinstance(children, Sequence):
            raise check.wrong("children", "a sequence of controller names (not one string)", children)
        for k in children:
            check.text(k, "children (an entry)")
        if len(children) == 0:
            raise ArgumentError(
                f"{name('children')} names no controller; give at least one, or leave it out for all",
                name("children"),
            )
        dup = sorted({k for k in children if list(children).count(k) > 1})
        if dup:
            raise ArgumentError(f"{name('children')} names {', '.join(dup)} twice", name("children"))
        if parent is not None and parent in children:
            raise ArgumentError(
                f"{name('children')} includes the parent {parent}; a controller cannot switch to itself",
                name("children"),
            )
    t_final = check.positive(t_final, "t_final", " s")
    if not t_final > t_d:
        raise ArgumentError(
            f"{name('t_final')} ({t_final:g} s) must be after {name('t_d')} ({t_d:g} s): the flights "
            f"from x0 must pass the decision time; pass {setting('t_final', f'{t_d + 10:g}')} for instance",
            name("t_final"),
        )
    horizon = check.positive(horizon, "horizon", " s")
    check.choice(input_policy, "input_policy", INPUT_POLICIES)
    dt = check.positive(dt, "dt", " s")
    check.samples(
        max(t_final, t_d + horizon) / dt + 1,
        f"a flight of {max(t_final, t_d + horizon):g} s at {name('dt')} = {dt:g} s",
        f"raise {name('dt')}, or shorten {name('t_final')}, {name('t_d')} or {name('horizon')}",
    )


def transcription(
    controllers: Mapping[str, Controller] | Sequence[Controller],
    x0,
    t_d: float,
    *,
    parent: str | None = None,
    children: Sequence[str] | None = None,
    t_final: float = 20.0,
    horizon: float = 30.0,
    input_policy: str = "check",
    dt: float = 0.01,
    solver_options: SolverOptions = DEFAULT_SOLVER,
) -> Transcription:
    """Choose the parent, test each child by eqs. 19-20, and verify each switch.

    Parameters
    ----------
    controllers : mapping or sequence of Controller
        The candidates, all flown from ``x0``.
    x0 : array_like, shape (4,)
    t_d : float
        Decision time, s.
    parent : str, optional
        The parent; by default the controller with the smallest σmax(E) at t_d.
    children : sequence of str, optional
        The child candidates; by default every controller but the parent.
    t_final : float
        Length of the flights from x0 used for σmax(t) and the criterion windows, s.
    horizon, input_policy, dt, solver_options
        As :func:`verify_switch`.
    """
    _check_transcription(controllers, x0, t_d, parent, children, t_final, horizon, input_policy, dt)
    check.instance(solver_options, "solver_options", SolverOptions, "a trustuav.SolverOptions")
    cs = dict(controllers) if isinstance(controllers, Mapping) else {c.name: c for c in controllers}
    grid = np.union1d(np.arange(0.0, t_final + 0.5 * dt, dt), [t_d])
    names = list(cs)
    if parent is not None and parent not in cs:
        raise TrustUAVError(f"parent {parent!r} is not among the controllers {names}")
    kids = [n for n in names if n != parent] if children is None else list(children)
    for k in kids:
        if k not in cs:
            raise TrustUAVError(f"child {k!r} is not among the controllers {names}")
    involved = list(dict.fromkeys(([parent] if parent else []) + kids)) if parent else names
    flown = simulate_many(
        cs[involved[0]].aircraft, [cs[n] for n in involved], [x0] * len(involved), t_final, timepts=grid,
        rtol=solver_options.rtol, atol=solver_options.atol, solver=solver_options.solver,
        max_steps=solver_options.max_steps,
    )  # fmt: skip
    trajs = dict(zip(involved, flown))
    mons = {n: monitor_trajectory(tr) for n, tr in trajs.items()}
    # A controller that leaves the envelope before t_d has no x(t_d): σ is undefined (NaN).
    sigma = {
        n: float(m.sigma_max[m.at(t_d)]) if trajs[n].t_end >= t_d else float("nan") for n, m in mons.items()
    }
    auto = parent is None
    if auto:
        parent = choose_parent(sigma)
        if parent is None:
            raise TrustUAVError(f"no controller flown from x0 reaches t_d = {t_d} s; pick another x0 or t_d")
        kids = [n for n in involved if n != parent] if children is None else [k for k in kids if k != parent]
        if not kids:
            raise ArgumentError(
                f"the parent chosen by the smallest σmax(E) at t_d = {t_d:g} s is {parent}, and no other "
                "controller is left to switch to; give more controllers, or name other "
                f"{check.name('children')}",
                check.name("children"),
            )
    if not np.isfinite(sigma[parent]):
        raise TrustUAVError(
            f"the parent {parent} flown from x0 does not reach t_d = {t_d} s "
            f"({trajs[parent].message}); pick another x0 or t_d"
        )
    fcms = {n: auxiliary_equilibrium(cs[n]) for n in involved}
    p_aux = float(monitor(cs[parent], fcms[parent].state[None, :]).sigma_max[0])
    mp = mons[parent]
    p_dist = float(np.linalg.norm(trajs[parent].states[mp.at(t_d)] - fcms[parent].state))
    applies = "SSTT" if p_dist < STEADY_TOL else "TTT"
    verifications = verify_switches(
        cs[parent],
        [cs[k] for k in kids],
        x0,
        t_d,
        horizon=horizon,
        input_policy=input_policy,
        dt=dt,
        child_fcms=[fcms[k] for k in kids],
        solver_options=solver_options,
    )
    cands = {}
    for k, v in zip(kids, verifications):
        md = mons[k]
        n_common = min(mp.time.size, md.time.size)
        cands[k] = Candidate(
            name=k,
            sigma_max=sigma[k],
            ttt=bool(eq19(sigma[parent], sigma[k])),
            sstt=bool(eq20(p_aux, sigma[k])),
            windows=criterion_windows(mp.time[:n_common], mp.sigma_max[:n_common], md.sigma_max[:n_common]),
            verification=v,
            criterion=applies,
        )
    return Transcription(
        parent=parent,
        t_d=float(t_d),
        x0=np.asarray(x0, float),
        sigma_max=sigma,
        sigma_parent_aux=p_aux,
        candidates=cands,
        trajectories=trajs,
        monitors=mons,
        fcms=fcms,
        auto=auto,
        parent_distance=p_dist,
        steady_tol=STEADY_TOL,
    )
