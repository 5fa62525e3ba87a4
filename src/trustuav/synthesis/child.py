"""A child for a parent (paper eq. 22): :func:`synthesize_child`, a synthesis that also keeps
the child's error matrix below the parent's along the parent's trajectory."""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from .. import _checks as check
from ..controllers.controller import Controller, controller_arg
from ..errors import TrustUAVError
from .fcm import synthesize
from .result import Synthesis, SynthesisError, transients
from .search import N_EQ22, phase_arg

__all__ = ["CHILD_POLE_REGION", "MAX_DECISION_TIMES", "ChildSynthesis", "synthesize_child"]

EQ22_MARGIN = 0.02
"""Eq. 22 is imposed at the sampled parent states as σmax(E_child) ≤ σmax(E_parent) − this ×
max(0, σmax(E_parent) − σmax(E_open)), with E_open the error matrix at the same state without
feedback (u = u_ref): the margin is a fraction of what the parent's gain adds to the error. Near
the reference point the error is the aircraft's own nonlinearity, the same for every gain to
first order (for G3 at the paper's x0, σmax(E_open)/σmax(E_parent) = 0.9998), so a margin on the
whole error would ask a child for what no gain can give; there only :data:`EQ22_FLOOR` is asked."""
EQ22_FLOOR = 1e-5
"""The least margin of eq. 22 at a sample (relative), so that the optimiser's feasibility
tolerance cannot leave σmax(E_child) a hair above σmax(E_parent)."""
CHILD_POLE_REGION = "re=-6:-1,im=0.5:8"
"""Where a child's poles may move when neither poles nor a region are given. With the poles
fixed (4 free w less the γ* equality) eq. 22 along G3's path and γ* = +0.015 leave no feasible
member; with the poles free in this box one is found (docs/design-for-trust.md)."""
SIGMA_FLOOR = 1e-10
"""Parent states with σmax(E_parent) at or below this (the reference point itself) take no part
in eq. 22: the ratio there is 0/0."""


@dataclass(frozen=True, eq=False)
class ChildSynthesis:
    """A child for a parent (eq. 22) and the fraction of decision times it is trusted from.

    Attributes
    ----------
    synthesis : Synthesis
    parent : str
    t_d : ndarray
        The decision times of the window.
    fraction : float
        Of ``t_d`` from which the switch parent → child verifies (input limits enforced).
    fraction_before : float
        The same for the plain synthesis at γ* (x0 only, no eq. 22).
    best_given : (str, float)
        The best of the given gains as the child, and its fraction.
    eq22_ratio : float
        max σmax(E_child)/σmax(E_parent) over the parent's trajectory in the window, every
        0.01 s (eq. 22 holds when ≤ 1).
    """

    synthesis: Synthesis
    parent: str
    t_d: np.ndarray
    fraction: float
    fraction_before: float
    best_given: tuple
    eq22_ratio: float
    verified: np.ndarray

    def to_dict(self) -> dict:
        return {
            **self.synthesis.to_dict(),
            "parent": self.parent,
            "t_d": self.t_d.tolist(),
            "fraction": self.fraction,
            "fraction_before": self.fraction_before,
            "best_given": {"name": self.best_given[0], "fraction": self.best_given[1]},
            "eq22_ratio": self.eq22_ratio,
            "verified": self.verified.tolist(),
        }


def _eq22_states(t, sig_p, must=()) -> np.ndarray:
    """:data:`N_EQ22` indices into the parent's path (sampled at the sorted times ``t``) where
    eq. 22 is imposed: ``must`` first, then evenly in time, denser over the window's first tenth
    (the fast modes), and the rest where σmax(E_parent) is least (where the ratio is most
    sensitive)."""
    pick = list(dict.fromkeys(int(i) for i in must))
    near = lambda ts: np.clip(np.searchsorted(t, ts), 0, t.size - 1)  # noqa: E731
    even = near(np.linspace(t[0], t[-1], 96))
    fast = near(np.linspace(t[0], t[0] + (t[-1] - t[0]) / 10, 64))
    low = np.argsort(np.where(sig_p > SIGMA_FLOOR, sig_p, np.inf))
    for i in (*even, *fast, *low):
        if len(pick) >= N_EQ22:
            break
        if int(i) not in pick:
            pick.append(int(i))
    return np.asarray(sorted(pick))


def _eq22_ratio(controller: Controller, X, sig_p) -> np.ndarray:
    """σmax(E_child)/σmax(E_parent) at each row of ``X`` (0 where σmax(E_parent) ≤
    :data:`SIGMA_FLOOR`)."""
    from ..engine._api import evaluate_blocks

    sig_c = evaluate_blocks(controller.aircraft.params, controller.gains, X).sigma_max
    m = sig_p > SIGMA_FLOOR
    return np.where(m, sig_c / np.where(m, sig_p, 1.0), 0.0)


def _open_loop_sigma(controller: Controller, X) -> np.ndarray:
    """σmax(E) at each row of ``X`` with the feedback taken out (u = u_ref, G = 0): the error
    matrix that the aircraft's own nonlinearity gives, which no gain changes to first order."""
    from ..engine._api import evaluate_blocks

    g = controller.gains
    open_loop = g._replace(G=np.zeros_like(g.G), A0=np.asarray(controller.model.A, float))
    return evaluate_blocks(controller.aircraft.params, open_loop, X).sigma_max


MAX_DECISION_TIMES = 400
"""Most decision times of a child's window (each a verified switch per candidate)."""
PATH_DT = 0.01
"""The parent's path through the window is sampled every this many seconds."""


def _td_grid(window, step) -> np.ndarray:
    if isinstance(window, (str, bytes)) or np.ndim(window) != 1 or np.size(window) != 2:
        raise check.wrong("window", "(LO, HI) in seconds", window)
    t0, t1 = (check.real(v, "window") for v in window)
    if not (0 <= t0 < t1):
        raise TrustUAVError(f"--t-d-window must be LO:HI with 0 <= LO < HI, got {t0:g}:{t1:g}")
    step = check.positive(step, "t_d_step")
    # counted before the grid is built: a step of 1e-9 s is refused, not allocated
    n = (t1 - t0 + 1e-9) / step + 1  # a float: 20 s / 1e-320 s is inf, not an overflow
    if not n <= MAX_DECISION_TIMES + 2:
        raise TrustUAVError(
            f"the window {t0:g}:{t1:g} s at a step of {step:g} s gives {n:.3g} decision times, more than the "
            f"{MAX_DECISION_TIMES} allowed; widen --t-d-step or narrow --t-d-window"
        )
    check.samples(
        t1 / PATH_DT + 1,
        f"the parent's path to the end of the window, {t1:g} s every {PATH_DT:g} s,",
        "narrow --t-d-window",
    )
    grid = np.arange(t0, t1 + 1e-9, step)
    grid = grid[grid > 0]
    if grid.size == 0 or grid.size > MAX_DECISION_TIMES:
        raise TrustUAVError(
            f"the window {t0:g}:{t1:g} s at a step of {step:g} s gives {grid.size} decision times; "
            f"give 1 to {MAX_DECISION_TIMES} (widen --t-d-step or the window)"
        )
    return grid


def synthesize_child(
    parent: Controller,
    gamma: float,
    *,
    x0=None,
    window=(0.0, 20.0),
    t_d_step: float = 1.0,
    poles=None,
    pole_region=None,
    objective: str = "kappa",
    multistart: int = 6,
    refine: int = 3,
    seed: int = 0,
    horizon: float = 30.0,
    name: str = "child",
    given: dict | None = None,
    on_phase=None,
) -> ChildSynthesis:
    """A child LFC for ``parent`` (paper eq. 22) that flies ``gamma``.

    Besides γ* and the input limits (at x_a and along the transients from the parent's
    states in the window), the child's error matrix stays below the parent's along the
    parent's trajectory: σmax(E_child(x_p(t))) ≤ σmax(E_parent(x_p(t))) for t in ``window``.
    Of the feasible optima of the multistart, the one whose switch verifies (input limits
    enforced) from the largest fraction of decision times in the window is kept.

    ``given`` (default: the paper's G1..G4) are the gains the fraction is compared with.
    With neither ``poles`` nor ``pole_region`` the poles move in :data:`CHILD_POLE_REGION`,
    starting from the paper's G1/G2 poles.

    ``on_phase(phase, done, total)``, when given, is called as the work moves on (``phase`` in
    words, ``done`` of ``total`` steps of it or both None), as in
    :func:`~trustuav.synthesis.synthesize`; it does not change the result.
    """
    from ..controllers.files import paper_controllers
    from ..engine._api import evaluate_blocks
    from ..model.paper_data import default_x0, is_paper_structure
    from .library import switch_verdicts

    controller_arg(parent, "parent")
    x0 = default_x0(parent.aircraft) if x0 is None else check.state_arg(x0, "x0")
    t_ds = _td_grid(window, t_d_step)
    on_phase = phase_arg(on_phase)
    say = on_phase or (lambda phase, done, total: None)
    if poles is None and pole_region is None:
        pole_region = CHILD_POLE_REGION
    say(f"flying the parent {parent.name} through the window", None, None)
    X, tw, Xw = _parent_path(parent, x0, window)
    sig_dense = evaluate_blocks(parent.aircraft.params, parent.gains, Xw).sigma_max
    starts = _decision_starts(x0, X, t_ds)
    t_start = time.perf_counter()
    design = dict(
        model=parent.model,
        poles=poles,
        pole_region=pole_region,
        starts=starts,
        objective=objective,
        multistart=multistart,
        refine=refine,
        seed=seed,
        name=name,
    )
    kept = _keeping_eq22(parent, gamma, tw, Xw, sig_dense, design, on_phase)
    best = None
    for k, (r, q) in enumerate(kept):
        say(f"verifying the candidates' switches from {t_ds.size} decision times", k, len(kept))
        ver = switch_verdicts(parent, r.controller, x0, t_ds, horizon=horizon)
        key = (float(np.mean(ver)), -r.kappa)
        if best is None or key > best[0]:
            best = (key, r, ver, q)
    _, res, ver, ratio = best
    elapsed = time.perf_counter() - t_start
    res = Synthesis(**{**res.__dict__, "elapsed": elapsed})
    ratio = ratio if (sig_dense > SIGMA_FLOOR).any() else float("nan")
    plain = synthesize(
        parent.aircraft,
        gamma,
        model=parent.model,
        poles=poles,
        pole_region=pole_region,
        seed=seed,
        on_phase=_within_phase(on_phase, "the plain synthesis, for comparison"),
    )
    say(f"verifying the plain synthesis's switches from {t_ds.size} decision times", None, None)
    frac_before = float(np.mean(switch_verdicts(parent, plain.controller, x0, t_ds, horizon=horizon)))
    if given is None:  # the paper's gains, where they belong to the aircraft
        givens = paper_controllers(parent.aircraft) if is_paper_structure(parent.aircraft) else {}
    else:
        givens = dict(given)
    say("verifying the given gains as children", None, None)
    return ChildSynthesis(
        synthesis=res,
        parent=parent.name,
        t_d=t_ds,
        fraction=float(np.mean(ver)),
        fraction_before=frac_before,
        best_given=_best_given(parent, givens, x0, t_ds, horizon),
        eq22_ratio=ratio,
        verified=np.asarray(ver, bool),
    )


def _parent_path(parent: Controller, x0, window):
    """The parent flown from ``x0``: ``(X, tw, Xw)``, its path every 0.01 s from t = 0 (X,
    shape (1, N, 4)) and the window's times and states ``tw``, ``Xw``: every 0.01 s, and every
    0.001 s over the first second, where the fast modes turn the ratio of eq. 22 within a few
    milliseconds."""
    t0, t1 = float(window[0]), float(window[1])
    t, X, _, status = transients(parent, x0[None], horizon=t1, dt=PATH_DT)
    if int(status[0]) != 0:
        raise TrustUAVError(f"the parent {parent.name} flown from x0 leaves the envelope before t = {t1:g} s")
    t_f, X_f, _, _ = transients(parent, x0[None], horizon=min(1.0, t1), dt=0.001)
    fine = (t_f >= t0) & (np.round(t_f / 0.01, 6) % 1 != 0)
    tw = np.r_[t[t >= t0], t_f[fine]]
    order = np.argsort(tw, kind="stable")
    tw, Xw = tw[order], np.vstack([X[0][t >= t0], X_f[0][fine]])[order]
    return X, tw, Xw


def _decision_starts(x0, X, t_ds) -> np.ndarray:
    """The transients' starting states: x0 and up to 7 of the parent's states at the decision
    times, spread evenly along the path (in state space, each state scaled by its range)."""
    Xd = np.array([X[0][round(td / 0.01)] for td in t_ds])
    scale = np.maximum(np.ptp(Xd, axis=0), 1e-9)
    arc = np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(Xd / scale, axis=0), axis=1))]
    idx = sorted({int(np.argmin(np.abs(arc - s))) for s in np.linspace(0, arc[-1], 7)})
    return np.vstack([x0[None], Xd[idx]])


def _within_phase(on_phase, what: str):
    """``on_phase`` for a synthesis inside this one: its phases prefixed with ``what``."""
    if on_phase is None:
        return None
    return lambda phase, done, total: on_phase(f"{what}: {phase}", done, total)


def _keeping_eq22(parent: Controller, gamma, tw, Xw, sig_dense, design: dict, on_phase=None) -> list:
    """The syntheses (``design`` their arguments) that keep eq. 22 at :data:`N_EQ22` sampled
    parent states and, checked after, on the whole dense path ``Xw``: ``[(Synthesis, max
    ratio)]``. Where none does, it is imposed again where the best candidate broke it (3 tries)."""
    sig_open = _open_loop_sigma(parent, Xw)
    pick = _eq22_states(tw, sig_dense)
    m = sig_dense > SIGMA_FLOOR
    for attempt in range(3):
        sig_p = np.where(m[pick], sig_dense[pick], 0.0)
        gain_part = np.clip(1.0 - sig_open[pick] / np.where(sig_p > 0, sig_p, 1.0), 0.0, 1.0)
        m22 = np.maximum(EQ22_FLOOR, EQ22_MARGIN * gain_part)
        what = "the child with eq. 22" + ("" if attempt == 0 else f" (try {attempt + 1} of 3)")
        results = synthesize(
            parent.aircraft,
            gamma,
            **design,
            on_phase=_within_phase(on_phase, what),
            _eq22=(Xw[pick], sig_p, m22),
        )
        # eq. 22 between the samples, on the whole dense path
        ratios = [_eq22_ratio(r.controller, Xw, sig_dense) for r in results]
        kept = [(r, float(q.max())) for r, q in zip(results, ratios) if q.max() <= 1.0]
        if kept:
            return kept
        # impose it where the best candidate broke it, in place of evenly spaced samples
        worst = np.flatnonzero(ratios[0] > 1.0)
        pick = _eq22_states(tw, sig_dense, must=worst[np.argsort(-ratios[0][worst])][: N_EQ22 // 4])
    raise SynthesisError(
        f"a child flying gamma = {float(gamma):g} rad keeps eq. 22 at the sampled parent states but "
        "not between them (every 0.001 s over the first second, 0.01 s after); try another --seed "
        "or a wider --pole-region"
    )


def _best_given(parent: Controller, givens: dict, x0, t_ds, horizon) -> tuple:
    """The given gain (other than the parent) trusted as the child from the largest fraction of
    ``t_ds``, and that fraction."""
    from .library import switch_verdicts

    best_given = (None, float("nan"))
    for n, c in givens.items():
        if n == parent.name:
            continue
        f = float(np.mean(switch_verdicts(parent, c, x0, t_ds, horizon=horizon)))
        if best_given[0] is None or f > best_given[1]:
            best_given = (n, f)
    return best_given
