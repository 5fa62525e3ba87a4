"""A study of any aircraft: the paper's question asked of an aircraft file of any structure.

:func:`run_study` trims the aircraft at an airspeed, designs a library of three FCMs there
(hold, climb, descend, each by :func:`~trustuav.synthesis.synthesize`, covering the others'
steady states), computes its trust matrix, flies a mission with it, and writes one page
(``report.html``) with every number computed from this aircraft. ``reproduce`` stays the
paper's case; this is the same pipeline for your aircraft.

The library's reference point is built as the paper's is (its x_e = [21.021, 0, 0, 0]): the
airspeed with α = θ = q = 0 and the level trim's input. It is not an equilibrium, so each gain
flies its own FCM, and the synthesis picks the gain whose auxiliary equilibrium flies γ*. The
climb and descent angles, when not given, are a quarter of the steepest steady climb and
descent at the airspeed (the first input at its upper and lower limit), at most 0.1 rad.
"""

from __future__ import annotations

import html
import json
import math
import os
import shutil
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .. import _checks as check
from ..errors import OutputError, TrustUAVError

__all__ = ["STUDY_FILES", "Study", "run_study"]

STUDY_FILES = (
    "aircraft.json",
    "library.toml",
    "trust-matrix.json",
    "trust-matrix.png",
    "mission.toml",
    "mission",
    "report.html",
)
"""What a study writes into its folder (``mission`` is the mission's own output folder)."""

FRACTION = 0.25
"""The climb and descent γ*, as a fraction of the steepest steady climb and descent."""

MAX_GAMMA = 0.1
"""The largest |γ*| a study picks by itself, rad."""


@dataclass(frozen=True, eq=False)
class Study:
    """What :func:`run_study` computed and wrote.

    Attributes
    ----------
    aircraft : Aircraft
    trim : OperatingPoint
    gamma_range : (float, float)
        The steepest steady descent and climb at the airspeed, rad (∓inf where the first
        input is unbounded).
    library : Library
    matrix : TrustMatrix
    mission : MissionResult
    out : Path
    """

    aircraft: object
    trim: object
    gamma_range: tuple
    library: object
    matrix: object
    mission: object
    out: Path

    def to_dict(self) -> dict:
        m = self.mission
        return {
            "aircraft": self.aircraft.name,
            "structure": self.aircraft.model.name,
            "inputs": list(self.aircraft.input_names),
            "airspeed": float(self.trim.airspeed),
            "trim": {"state": self.trim.state.tolist(), "input": self.trim.input.tolist()},
            "gamma_range": [float(g) for g in self.gamma_range],
            "library": self.library.table(),
            "trust_matrix": self.matrix.to_dict(),
            "mission": {
                "completed": bool(m.completed),
                "message": m.message,
                "switches": [e.to_dict() for e in m.events if e.kind == "switch"],
            },
            "certificates": None,
            "out": str(self.out),
        }


def _steep(aircraft, V: float, value: float):
    """The γ flown at airspeed ``V`` with the first input pinned at ``value`` (α, δe free),
    or None where the solve does not converge or needs α or δe outside their limits."""
    from .._numerics import solve_root
    from ..engine._analysis import steady_jacobian, steady_residual

    g = aircraft.model.trim_guess
    z, _, ok = solve_root(
        steady_residual, steady_jacobian, [g[0], 0.0, g[2]], (aircraft.params, V, 0.0, value, 1), tol=1e-10
    )
    if not ok:
        return None
    a_lo, a_hi = aircraft.alpha_range
    if not (a_lo <= z[0] <= a_hi and aircraft.input_lower[1] <= z[2] <= aircraft.input_upper[1]):
        return None
    return float(z[1])


def gamma_range(aircraft, V: float) -> tuple[float, float]:
    """The steepest steady descent and climb at airspeed ``V``: the γ with the first input at
    its lower and at its upper limit (−inf/+inf where that limit is infinite or no such steady
    flight exists within α's and the elevator's limits)."""
    lo, hi = aircraft.input_lower[0], aircraft.input_upper[0]
    down = _steep(aircraft, V, lo) if math.isfinite(lo) else None
    up = _steep(aircraft, V, hi) if math.isfinite(hi) else None
    return (-math.inf if down is None else down, math.inf if up is None else up)


def _pick(rng, climb, descend) -> tuple[float, float]:
    down, up = rng
    c = min(FRACTION * up, MAX_GAMMA) if climb is None else check.real(climb, "climb")
    d = max(FRACTION * down, -MAX_GAMMA) if descend is None else check.real(descend, "descend")
    if not c > 0:
        raise TrustUAVError(f"the climb angle must be positive, got {c:g} rad")
    if not d < 0:
        raise TrustUAVError(f"the descent angle must be negative, got {d:g} rad")
    return c, d


def _mission_text(name: str, aircraft_path: str, duration: float) -> str:
    return f"""# Written by trustuav study: hold, climb, hold, descend, hold with the study's library.
name = "{name}"
description = "the study's library flown through a climb and a descent"
aircraft = {json.dumps(aircraft_path)}
controllers = "library.toml"
initial_fcm = "hold"
position0 = [0.0, 100.0]
duration = {duration:g}
control_period = 0.1

[verification]
horizon = 10.0
recheck = 1.0
timeout = 10.0

[[instructions]]
at = 2.0
do = "climb"

[[instructions]]
at = 20.0
do = "hold"

[[instructions]]
at = 35.0
do = "descend"

[[instructions]]
at = 55.0
do = "hold"
"""


def run_study(
    aircraft_path,
    airspeed: float,
    out,
    *,
    climb: float | None = None,
    descend: float | None = None,
    force: bool = False,
    on_phase=None,
) -> Study:
    """Trim, design, trust matrix, mission and report for the aircraft file ``aircraft_path``.

    Parameters
    ----------
    aircraft_path : str or Path
        An aircraft TOML file of any structure.
    airspeed : float
        Where the library is designed (m/s): see the module's docstring for its reference point.
    out : str or Path
        The study's folder; written as a unit (built beside it, then renamed into place).
    climb, descend : float, optional
        γ* of the climb and the descent FCMs, rad; default a quarter of the steepest steady
        climb and descent at ``airspeed``, at most 0.1 rad.
    force : bool
        Replace an existing folder.
    on_phase : callable, optional
        ``on_phase(phase, done, total)`` as the work moves on.

    Returns
    -------
    Study
    """
    from .._io import remove_stale, staging_dir
    from ..model.aircraft import load_aircraft
    from ..model.trim import trim
    from ..supervisor.mission import load_mission, run_mission
    from ..supervisor.report import write_outputs
    from ..synthesis.library import build_library, save_library, trust_matrix

    say = on_phase or (lambda phase, done, total: None)
    check.real(airspeed, "airspeed")
    force = check.flag(force, "force")
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise OutputError(f"--out {out} is a file; give a folder")
    if out.exists() and any(out.iterdir()) and not force:
        raise OutputError(f"--out {out}/ exists and is not empty; pass --force to replace it")
    src = Path(aircraft_path).resolve()
    ac = load_aircraft(src)
    op = trim(ac, float(airspeed), 0.0)
    rng = gamma_range(ac, float(airspeed))
    g_climb, g_descend = _pick(rng, climb, descend)
    offset = np.array([0.0, 2e-4, 1e-4, 1e-4])  # the paper's x0 - x_ref
    spec = {
        # the paper's construction (its x_e = [21.021, 0, 0, 0]): the airspeed with α = θ = q = 0
        # and the level trim's input, not an equilibrium, so each gain flies its own FCM
        "reference": {"x": [float(airspeed), 0.0, 0.0, 0.0], "u": op.input.tolist()},
        "poles": None,
        "pole_region": None,
        "objective": "kappa",
        "seed": 0,
        "multistart": 3,
        "passes": 2,
        "x0": (op.state + offset).tolist(),
        "fcm": [
            {"name": "hold", "gamma": 0.0, "poles": None, "pole_region": None},
            {"name": "climb", "gamma": g_climb, "poles": None, "pole_region": None},
            {"name": "descend", "gamma": g_descend, "poles": None, "pole_region": None},
        ],
        "source": f"trustuav study of {src.name}",
    }
    parent = out.resolve().parent
    parent.mkdir(parents=True, exist_ok=True)
    remove_stale(parent, f".{out.name}.study-")
    stage = staging_dir(f".{out.name}.study-", parent)
    try:
        (stage / "aircraft.json").write_text(
            json.dumps(
                {
                    "name": ac.name,
                    "structure": ac.model.name,
                    "values": {k: (list(v) if isinstance(v, tuple) else v) for k, v in ac.values.items()},
                    "input_names": list(ac.input_names),
                    "input_lower": list(ac.input_lower),
                    "input_upper": list(ac.input_upper),
                    "V_range": list(ac.V_range),
                    "alpha_range": list(ac.alpha_range),
                    "source": os.path.relpath(src, out.resolve()),
                },
                allow_nan=True,
                indent=1,
            ),
            encoding="utf-8",
        )
        lib = build_library(spec, ac, on_phase=on_phase)
        save_library(lib, stage / "library.toml")
        say(f"the trust matrix of the {len(lib.members)} FCMs", None, None)
        from ..controllers.files import load_controllers

        cs = load_controllers(stage / "library.toml", ac)
        tm = trust_matrix(cs, None, op.state + offset)
        (stage / "trust-matrix.json").write_text(json.dumps(tm.to_dict(), indent=1), encoding="utf-8")
        tm.plot(stage / "trust-matrix.png", title=f"{ac.name}: trust matrix at V = {float(airspeed):g} m/s")
        # the aircraft relative to the study's folder (the stage is its sibling: the same path works)
        rel = os.path.relpath(src, out.resolve())
        (stage / "mission.toml").write_text(_mission_text(f"{ac.name}-study", rel, 75.0), encoding="utf-8")
        say("flying the mission", None, None)
        m = load_mission(stage / "mission.toml")
        res = run_mission(m, on_phase=on_phase)
        write_outputs(res, stage / "mission")
        study = Study(ac, op, rng, lib, tm, res, out)
        picked = (
            "given"
            if climb is not None and descend is not None
            else f"{FRACTION:g} of the steepest steady climb and descent, "
            f"at most {MAX_GAMMA:g} rad, where not given"
        )
        (stage / "report.html").write_text(_page(study, g_climb, g_descend, picked), encoding="utf-8")
        if out.exists():
            shutil.rmtree(out)
        os.replace(stage, out)
    except BaseException:
        shutil.rmtree(stage, ignore_errors=True)
        raise
    return study


def _row(cells) -> str:
    return "<tr>" + "".join(f"<td>{html.escape(str(c))}</td>" for c in cells) + "</tr>"


def _page(st: Study, g_climb: float, g_descend: float, picked: str) -> str:
    """The study's report: every sentence from the numbers computed for this aircraft."""
    ac, op, tm, m = st.aircraft, st.trim, st.matrix, st.mission
    n0, n1 = ac.input_symbols
    names = list(tm.names)
    down, up = st.gamma_range
    sstt = [(p, c) for i, p in enumerate(names) for j, c in enumerate(names) if i != j and tm.sstt[i][j]]
    pairs = len(names) * (len(names) - 1)
    switches = [e for e in m.events if e.kind == "switch"]
    answer = (
        f"{len(sstt)} of the {pairs} switches between the library's FCMs are trustable from each "
        f"other's steady state (SSTT): {', '.join(f'{p} → {c}' for p, c in sstt) or 'none'}. "
        f"The mission {'completed' if m.completed else 'did not complete'} with "
        f"{len(switches)} switch{'es' if len(switches) != 1 else ''}: {m.message}."
    )
    lib_rows = "".join(
        _row(
            [
                r["name"],
                f"{r['gamma_target']:+.4f}",
                f"{r['gamma']:+.5f}",
                f"{r['state'][0]:.3f}",
                f"{r['input'][0]:.4f}",
                f"{r['input'][1]:+.4f}",
                f"{r['kappa']:.1f}",
                "yes" if r["within_limits"] else "no",
            ]
        )
        for r in st.library.table()
    )
    reach = (
        f"steepest steady descent γ = {down:+.4f} rad ({n0} at its lower limit {ac.input_lower[0]:g})"
        if math.isfinite(down)
        else "no steepest descent (the first input is unbounded below)"
    ) + (
        f", steepest climb γ = {up:+.4f} rad ({n0} at its upper limit {ac.input_upper[0]:g})"
        if math.isfinite(up)
        else ", no steepest climb (the first input is unbounded above)"
    )
    return f"""<!doctype html><html lang="en"><head><meta charset="utf-8">
<meta name="viewport" content="width=device-width, initial-scale=1">
<title>trustuav study: {html.escape(ac.name)}</title>
<style>body{{font-family:system-ui,sans-serif;max-width:60rem;margin:1rem auto;padding:0 1rem;line-height:1.45}}
.wrap{{overflow-x:auto}}table{{border-collapse:collapse}}td,th{{border:1px solid #ccc;padding:.2rem .5rem;text-align:right}}
img{{max-width:100%;height:auto}}</style></head><body>
<h1>Study of {html.escape(ac.name)} (structure {html.escape(ac.model.name)})</h1>
<p><strong>Answer.</strong> {html.escape(answer)}</p>
<h2>Trim</h2>
<p>Level flight at V = {op.airspeed:g} m/s: α = {op.state[1]:.5f} rad, {html.escape(n0)} = {op.input[0]:.5f},
{html.escape(n1)} = {op.input[1]:+.5f} rad (residual {op.residual_norm:.1e}). {html.escape(reach[:1].upper() + reach[1:])}.
The library flies γ* = {g_climb:+.4f} and {g_descend:+.4f} rad
({html.escape(picked)}).</p>
<h2>FCM library</h2>
<p>Designed by synthesis at the trim ({st.library.passes} passes, {st.library.elapsed:.0f} s;
{"every member covers the others' steady states" if st.library.consistent else "not every member covers the others' steady states"}).</p>
<div class="wrap"><table><tr><th>FCM</th><th>γ*</th><th>γ at x_a</th><th>V_a (m/s)</th><th>{html.escape(n0)} at x_a</th>
<th>{html.escape(n1)} at x_a</th><th>κ(V)</th><th>inputs within limits</th></tr>{lib_rows}</table></div>
<h2>Trust matrix</h2>
<figure><img src="trust-matrix.png" alt="trust matrix"><figcaption>SSTT verdict and the fraction of
decision times verified (TTT) for every ordered pair, row the parent, column the child, flown from
x0 = the trim state nudged by the paper's offset.</figcaption></figure>
<h2>Mission</h2>
<figure><img src="mission/flight_path.png" alt="flight path"><figcaption>The mission's flight path
(mission/mission.html has its events).</figcaption></figure>
<figure><img src="mission/controls.png" alt="controls"><figcaption>{html.escape(n0)} and {html.escape(n1)}
against time.</figcaption></figure>
<h2>Certificates</h2>
<p>No region-of-attraction certificates are computed by this version: every verdict above is a
simulation from one state (see the trust matrix's guarantee), not a proof.</p>
<p><small>Written by trustuav study from {html.escape(str(ac.source))}.</small></p>
</body></html>
"""
