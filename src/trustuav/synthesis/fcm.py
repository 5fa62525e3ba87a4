"""The design for one flight control mode: :func:`synthesize`, the LFC whose auxiliary
equilibrium flies γ* within the limits, with the least κ(V) or the largest Bauer–Fike radius."""

from __future__ import annotations

import time

import numpy as np

from .. import _checks as check
from ..model.aircraft import Aircraft
from ..model.linearize import LinearModel
from .reference import design_setup
from .result import Synthesis, SynthesisError, checked, result_of
from .search import (
    CT_MARGIN,
    Search,
    continuation,
    library_seeds,
    phase_arg,
    prepare_starts,
    run_search,
    search_summary,
    trim_airspeed,
    within_limits,
)

__all__ = ["synthesize"]


def synthesize(
    aircraft: Aircraft | None = None,
    gamma: float = 0.0,
    *,
    model: LinearModel | None = None,
    at=None,
    airspeed: float | None = None,
    poles=None,
    pole_region=None,
    starts=None,
    objective: str = "kappa",
    multistart: int = 3,
    refine: int = 2,
    initial=None,
    seed: int = 0,
    margin: float = CT_MARGIN,
    name: str = "FCM",
    airspeed_target: float | None = None,
    on_phase=None,
    _eq22=None,
) -> Synthesis:
    """The LFC of one pole set whose auxiliary equilibrium flies ``gamma`` within the limits.

    Among the LFC family (its free parameters w, and the poles too when ``pole_region`` is
    given), find the member whose auxiliary equilibrium x_a has γ = θ_a − α_a = ``gamma``,
    whose inputs are within the aircraft's limits at x_a and along the transients from every
    state in ``starts``, and with the least κ(V) (``objective="kappa"``) or the largest
    Bauer–Fike radius R/κ (``objective="radius"``: the largest neighbourhood, in σmax(E), in
    which A_G(x) is guaranteed Hurwitz). Gradients: the equilibrium by implicit
    differentiation, the transients by forward sensitivities through diffrax; a seeded
    multistart (``seed``, ``multistart`` draws out of a prescreen of 256) keeps it off poor
    local minima.

    Parameters
    ----------
    aircraft : Aircraft, optional
    gamma : float
        γ*, rad; positive climbs.
    model : LinearModel, optional
        The reference point's linear model; else built from ``at`` (see
        :func:`reference_point`; ``at="trim"`` trims at ``airspeed`` and γ*).
    poles : str or sequence, optional
        The poles (default the paper's −5 ± 5.5j, −2 ± 2.5j); with ``pole_region``, where
        the search starts.
    pole_region : str or ((re_lo, re_hi), (im_lo, im_hi)), optional
    starts : array_like (S, 4), optional
        States whose transients must keep the inputs within limits (default: the paper's x0).
    margin : float
        How far inside its limits each input is kept inside the optimiser.
    airspeed_target : float, optional
        Also pin V_a (then x_a is the trim at (V_a, γ*); a library's later passes use it so
        that the steady states their transients start from do not move).
    on_phase : callable, optional
        ``on_phase(phase, done, total)`` is called as the work moves on: ``phase`` in words
        ("prescreening 256 draws", "local searches at the steady state"), ``done`` of
        ``total`` steps of it (both None where the phase is not counted). For a progress
        display; it does not change the result.

    Returns
    -------
    Synthesis

    Raises
    ------
    SynthesisError
        When no member flies γ* within the limits. Where a trim sweep over the envelope shows
        that no steady flight at γ* exists within the limits (:func:`infeasibility`), before
        any search, with ``err.proof``; else after the search (random draws, the shipped
        library's members, continuation in γ*), with ``err.nearest`` the nearest γ reached and
        the words "not found by the search": a failed search proves nothing about absence.
    """
    t_start = time.perf_counter()
    g_t = check.real(gamma, "gamma")
    if not abs(g_t) < 0.5:
        raise SynthesisError(
            f"--gamma {g_t:g} rad is outside the range the synthesis accepts (|gamma| < 0.5 rad); pass a "
            "smaller flight-path angle"
        )
    check.choice(objective, "objective", ("kappa", "radius"))
    multistart = check.integer(multistart, "multistart", lo=0 if initial is not None else 1, hi=64)
    refine = check.integer(refine, "refine", lo=1, hi=16)
    seed = check.integer(seed, "seed", lo=0)
    margin = check.nonnegative(margin, "margin")
    on_phase = phase_arg(on_phase)
    _read_first(aircraft, model, at, poles, pole_region, starts)
    if on_phase is not None:
        on_phase("checking that steady flight at gamma* exists (a trim sweep)", None, None)
    proven = infeasibility(aircraft if model is None else model.aircraft, g_t)
    if proven is not None:
        raise proven
    sr, S = _problem(aircraft, model, at, airspeed, poles, pole_region, starts, g_t, objective, margin, _eq22)
    if airspeed_target is not None:
        sr.v_target = check.positive(airspeed_target, "airspeed_target")
    sr.on_phase = on_phase
    keep_all = _eq22 is not None
    found, nearest, stats = _search_with_seeds(sr, seed, multistart, refine, keep_all, initial)
    if not found:
        raise _not_found(sr, nearest, stats, name, S, objective, t_start)
    out = []
    chosen = found if keep_all else found[:1]
    for k, (_, z, _) in enumerate(chosen):
        sr.phase("checking the result with independent 30 s flights", k, len(chosen))
        r = checked(sr, z, name, g_t, S, objective, t_start, stats)
        if r is not None:
            out.append(r)
    if not out:
        raise SynthesisError(
            f"gamma = {g_t:g} rad: the optimum keeps {sr.ac.input_symbols[0]} >= {sr.lo[0]:g} at its samples "
            "but not along the "
            "independently flown transients; try another --seed"
        )
    return out if keep_all else out[0]


def _read_first(aircraft, model, at, poles, pole_region, starts) -> None:
    """What is read or parsed without a computation, checked before the trim sweep: the
    reference-point file (``at``), the poles, the pole region and the starting states; a bad
    one is an error before any work (the search's setup checks them all again)."""
    from ..controllers.poles import parse_poles
    from .reference import parse_pole_region, reference_point

    if model is None and not (isinstance(at, str) and at in ("paper", "trim")):
        reference_point(aircraft or Aircraft.default(), at)
    if poles is not None:
        parse_poles(poles)
    if pole_region is not None:
        parse_pole_region(pole_region)
    if starts is not None:
        prepare_starts(starts, None)


def _problem(aircraft, model, at, airspeed, poles, pole_region, starts, g_t, objective, margin, eq22):
    """The search's problem: the reference point's model, the poles (and their region), the
    starting states of the transients (default: the paper's x0) and eq. 22's parent states.
    Returns ``(search, starts)``."""
    from ..model.paper_data import default_x0

    model, P, region = design_setup(
        aircraft,
        model,
        at,
        airspeed,
        g_t if isinstance(at, str) and at == "trim" else None,
        poles,
        pole_region,
    )
    S = prepare_starts(starts, default_x0(model.aircraft))
    Xp, sig_p, m22 = (None, None, None) if eq22 is None else eq22
    return Search(model, P, region is not None, region, g_t, S, Xp, sig_p, objective, margin, m22), S


def infeasibility(aircraft: Aircraft | None, gamma: float) -> SynthesisError | None:
    """The error for a γ* at which no steady flight exists within the input limits at any
    airspeed of the envelope (:func:`trustuav.model.trim.no_steady_flight`, a trim sweep), or
    None. The one place the synthesis commands (``synthesize``, ``synthesize-child``,
    ``library build``) decide that a γ* is impossible rather than not found."""
    from ..model.trim import no_steady_flight

    ac = aircraft or Aircraft.default()
    proof = no_steady_flight(ac, gamma)
    if proof is None:
        return None
    return SynthesisError(
        f"gamma = {float(gamma):g} rad: {proof.message}. Choose a shallower gamma, or an aircraft with wider "
        "limits or envelope (--aircraft)",
        proof=proof,
    )


def _search_with_seeds(sr: Search, seed: int, multistart: int, refine: int, keep_all: bool, initial):
    """:func:`run_search`, and where it finds nothing from random draws, again from the shipped
    library's members nearest γ*, then by continuation in γ* (:func:`continuation`) from the
    nearest γ reached and from the library member nearest γ* within the limits, in γ* alone and
    then with V_a pinned toward the trim sweep's airspeed.
    Returns ``(found, nearest, stats)`` as :func:`run_search`."""
    g_t = sr.gamma_t
    found, nearest, stats = run_search(
        sr, seed=seed, multistart=multistart, refine=refine, keep_all=keep_all, initial=initial
    )
    from ..model.paper_data import is_paper_structure

    # the shipped library's members are designs for the paper's MAV: seeds on its structure only
    paper = is_paper_structure(sr.ac)
    seeds = library_seeds(g_t, sr) if not found and initial is None and paper else None
    lib_within = []
    if seeds is not None:
        # A search that found nothing is no proof of absence: start again from the shipped
        # library's members nearest γ* (their free parameters), as continuation in γ* would;
        # the random draws were tried already (the same seed would draw them again).
        sr.phase("searching again from the shipped library's members nearest gamma*")
        found, near2, stats2 = run_search(
            sr, seed=seed, multistart=0, refine=refine, keep_all=keep_all, initial=seeds
        )
        stats = {**stats2, "library_seeds": int(seeds.shape[0]), "first_pass": stats}
        if near2 is not None and (nearest is None or abs(near2[0] - g_t) < abs(nearest[0] - g_t)):
            nearest = near2
    if not found and initial is None:
        # continuation in γ*, each success the next seed: from the nearest γ reached, then from
        # the library member nearest γ* that is within the limits here (κ-optimal at its own γ,
        # not at the limits' edge as the nearest γ reached is)
        if seeds is not None:
            lib_within = within_limits(sr, seeds)[:1]
        starts = [nearest[:2]] if nearest is not None else []
        starts += [(g, z) for g, z in lib_within if all(abs(g - h) > 1e-6 for h, _ in starts)]
        if starts:
            found, reached, st = continuation(sr, starts)
            stats = {**stats, **st}
            if reached is not None and (nearest is None or abs(reached[0] - g_t) < abs(nearest[0] - g_t)):
                nearest = reached
        # then in γ* and V_a together, toward the trim sweep's airspeed for γ* (V_a pinned along
        # the way): a steep descent needs a faster x_a than the κ-optimal path keeps
        V_star = trim_airspeed(sr) if not found and starts and sr.v_target is None else None
        if V_star is not None:
            found, reached, st = continuation(sr, starts, airspeed=V_star)
            stats = {**stats, "airspeed_continuation": st}
            if reached is not None and (nearest is None or abs(reached[0] - g_t) < abs(nearest[0] - g_t)):
                nearest = reached
    return found, nearest, stats


def _not_found(sr: Search, nearest, stats, name, S, objective, t_start) -> SynthesisError:
    """The error for a search that found no member flying γ* within the limits, with the
    nearest γ reached (checked as a result is) where there is one."""
    g_t = sr.gamma_t
    where = (
        "the paper's reference point"
        if np.allclose(sr.model.x_ref, [21.021, 0, 0, 0])
        else "this reference point"
    )
    summary = search_summary(stats)
    eq22 = " and eq. 22 along the parent's path" if sr.has_eq22 else ""
    if nearest is None:
        return SynthesisError(
            f"no controller flying gamma = {g_t:g} rad from {where} with its inputs within the limits{eq22} "
            f"was found by the search ({summary}), nor any within the limits at all; this is no "
            "proof that none exists: try other poles, --pole-region or another --seed"
        )
    res = result_of(sr, nearest[1], name, g_t, S, objective, t_start, stats)
    return SynthesisError(
        f"gamma = {g_t:g} rad with the inputs within the limits "
        f"({sr.ac.input_symbols[0]} >= {sr.lo[0]:g} at x_a and "
        f"along the transients from {S.shape[0]} starting state(s)){eq22} was not found by the search from "
        f"{where} ({summary}); the nearest gamma reached is {res.gamma:.5f} rad (kappa "
        f"{res.kappa:.4g}). This is no proof that none exists (nor does a trim sweep of the envelope's "
        "airspeeds rule steady flight at this gamma out): try another --seed, widen "
        "--pole-region, or design at a trim (--at trim)",
        nearest=res.gamma,
        result=res,
    )
