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

With ``roa`` (the default) each FCM's region of attraction about its x_a is computed as
``reproduce`` computes the paper's (:func:`~trustuav.paper.reproduce.roa_entries`: a simulated
basin, a quadratic proof, the V–α / θ–q slices), drawn into ``roa/roa_<fcm>.png`` and written to
``certificates.json`` (the contract of ``trustuav roa --json``).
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
from .report import _frac

__all__ = ["ROA_FILES", "STUDY_FILES", "Study", "run_study"]

STUDY_FILES = (
    "aircraft.json",
    "library.toml",
    "trust-matrix.json",
    "trust-matrix.png",
    "mission.toml",
    "mission",
    "report.html",
    "certificates.json",
    "roa",
)
"""What a study writes into its folder (``mission`` is the mission's own output folder; ``roa``
holds ``roa_<fcm>.png`` per FCM)."""

ROA_FILES = ("certificates.json", "roa")
"""The files of :data:`STUDY_FILES` that only a study with ``roa`` writes."""

ROA_DIR = "roa"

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
    certificates : dict or None
        Per FCM, what :func:`~trustuav.paper.reproduce.roa_entries` returns for it (``x_a``,
        ``certificates``: each certificate's summary, ``missing``: method → reason) and
        ``figure`` (the PNG's path in the folder, or None); None when the study left them out.
    regions : tuple of Certificate
        The certificates themselves, in certificates.json's order (empty without ``roa``).
    """

    aircraft: object
    trim: object
    gamma_range: tuple
    library: object
    matrix: object
    mission: object
    out: Path
    certificates: dict | None = None
    regions: tuple = ()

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
            "certificates": self.certificates,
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
    roa: bool = True,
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
    roa : bool
        Compute each FCM's region of attraction (a simulated basin of
        :data:`~trustuav.paper.reproduce.ROA_SAMPLES` states and a quadratic proof, input
        limits enforced): ``roa/roa_<fcm>.png`` and ``certificates.json``. Minutes more, cold.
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
    roa = check.flag(roa, "roa")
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
        entries, regions = _regions(ac, cs, stage, say) if roa else (None, ())
        study = Study(ac, op, rng, lib, tm, res, out, entries, regions)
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


def _regions(ac, cs: dict, stage: Path, say) -> tuple[dict, tuple]:
    """Each FCM's region of attraction as ``reproduce`` computes the paper's
    (:func:`~trustuav.paper.reproduce.roa_entries`), one FCM at a time so that the progress says
    which; the figures into ``roa/`` and the certificates into ``certificates.json``."""
    from ..certify.certificate import save_certificates
    from .reproduce import ROA_METHODS, ROA_SAMPLES, roa_entries, save_roa_figure

    entries, regions = {}, []
    (stage / ROA_DIR).mkdir()
    for k, (name, c) in enumerate(cs.items()):
        say(
            f"region of attraction of {name} ({k + 1} of {len(cs)}): {ROA_SAMPLES} states flown, "
            f"{' and '.join(ROA_METHODS)} certificate",
            k,
            len(cs),
        )
        got, art = roa_entries(ac, {name: c})
        e = got[name]
        certs, slices = art[name]
        e["figure"] = None
        if slices is not None:
            e["figure"] = f"{ROA_DIR}/roa_{name}.png"
            save_roa_figure(
                certs,
                slices,
                stage / e["figure"],
                title=f"{ac.name}, {name}: basin ({ROA_SAMPLES} states) and certificates, input policy "
                f"'{certs[0].input_policy if certs else 'check'}'",
            )
        entries[name] = e
        regions.extend(certs)
    save_certificates(regions, stage / "certificates.json")
    return entries, tuple(regions)


def _row(cells) -> str:
    return "<tr>" + "".join(f"<td>{html.escape(str(c))}</td>" for c in cells) + "</tr>"


def _g(x, fmt: str = ".2g") -> str:
    return "–" if x is None else f"{x:{fmt}}"


GUARANTEE_TEXT = {
    "proof": "<strong>proof</strong>: every state of the set converges to x_a on the model. V̇ &lt; 0 "
    "on the sublevel set {{x : V(x − x_a) ≤ level}} (a Lyapunov sublevel set) is proven by interval "
    "branch-and-bound on the full nonlinear model{limits}; the arithmetic is float64 rounded to "
    "nearest, not outward-rounded, so the proof holds up to floating-point rounding.",
    "statistical": "<strong>statistical</strong>: a set fitted to the simulated basin; a state drawn "
    "uniformly from it fails to converge with probability P(failure) ≤ ε, at confidence 1 − δ, "
    "from the N states drawn inside it and flown (the scenario bound). Not a proof.",
}
"""What each guarantee means, as the report says it."""


def _regions_answer(st: Study) -> str:
    """The answer's sentence on the regions of attraction, from the numbers."""
    if st.certificates is None:
        return "No regions of attraction were computed (the study was run with --no-roa)."
    parts = []
    for name, e in st.certificates.items():
        got = [
            f"{k['method']} {k['guarantee']} covers {_frac(k['basin_fraction'])} of its simulated basin"
            for k in e["certificates"]
        ]
        parts.append(f"{name}'s {', '.join(got)}" if got else f"{name} has no certificate")
    return "Regions of attraction: " + "; ".join(parts) + "."


def _here(path) -> str:
    """``path`` as the command line that ran the study can give it again (relative to the working
    directory, where it can be)."""
    try:
        return os.path.relpath(path)
    except ValueError:
        return str(path)


def _roa_section(st: Study) -> str:
    """The report's section on the certificates: per FCM the figure, a table and what it says."""
    from ..certify.certificate import METHODS
    from .reproduce import ROA_METHODS

    esc = html.escape
    if st.certificates is None:
        return f"""<p>The regions of attraction were left out of this study (<code>--no-roa</code>,
<code>run_study(..., roa=False)</code>): every verdict above is a simulation from one state, not a
proof. To compute them, run <code>trustuav study</code> without <code>--no-roa</code>, or
<code>trustuav roa --controllers {esc(str(st.out))}/library.toml --aircraft {esc(_here(st.aircraft.source))}
--out {esc(str(st.out))}/roa</code>.</p>"""
    by_fcm: dict = {}
    for k in st.regions:
        by_fcm.setdefault(k.fcm, []).append(k)
    kinds = sorted({k["guarantee"] for e in st.certificates.values() for k in e["certificates"]})
    policies = sorted({k.input_policy for k in st.regions})
    limits = (
        ", together with the set lying in the envelope with every command within its limits "
        "(input policy 'check': the loop proven is the one flown, unsaturated)"
        if policies == ["check"]
        else ""
    )
    meaning = "".join(
        f"<li>{GUARANTEE_TEXT[g].format(limits=limits)}</li>" for g in kinds if g in GUARANTEE_TEXT
    )
    not_here = [m for m in METHODS if m not in ROA_METHODS]
    methods = ", ".join(ROA_METHODS) + (
        f" (not computed here: {', '.join(not_here)}; <code>trustuav roa --controllers "
        f"{esc(str(st.out))}/library.toml --aircraft {esc(_here(st.aircraft.source))} --method all "
        f"--out {esc(str(st.out))}/roa-all</code> adds them)"
        if not_here
        else ""
    )
    first = next((b for ks in by_fcm.values() for b in [ks[0].info.get("basin")] if b), None)
    basin = (
        f"{first['samples']:,} states drawn uniformly in the box x_a ± "
        f"[{', '.join(f'{w:g}' for w in first['box'])}] (V, α, θ, q in m/s, rad, rad, rad/s) and "
        f"flown {first['t_final']:g} s, input policy '{first['input_policy']}' (a state counts as "
        f"converged only if it ends with ‖x − x_a‖₂ ≤ {first['tol']:g}"
        + (" and its commands stayed within the limits)" if first["input_policy"] == "check" else ")")
        if first
        else "states drawn about x_a and flown"
    )
    parts = [
        f"""<p>For each FCM, the simulated basin is {esc(basin)}: shaded in the figures, on the
V–α and θ–q planes through x_a. Each certificate is a set {{x : V(x − x_a) ≤ level}} about x_a,
drawn as its boundary; its <em>basin fraction</em> is the share of the simulated basin's converged
states that lie inside it, its <em>box fraction</em> the share of the box's volume. Methods
computed: {methods}. What each guarantee means:</p>
<ul>{meaning or "<li>no certificate was computed</li>"}</ul>
<p>The trust matrix's verdicts and the mission above are simulations of the model, each from one
state: they are not covered by these guarantees.</p>"""
    ]
    for name, e in st.certificates.items():
        rows, says = [], []
        for k in e["certificates"]:
            rows.append(
                _row(
                    [
                        k["method"],
                        k["guarantee"],
                        f"{k['level']:.4g}",
                        _frac(k["basin_fraction"]),
                        _frac(k["box_fraction"]),
                        f"{k['samples']:,}",
                        f"{k['failures']:,}",
                        _g(k["epsilon"]),
                        _g(k["delta"]),
                        f"{k['seconds']:.1f}",
                    ]
                )
            )
            cover = (
                f"The {k['method']} {k['guarantee']} covers {_frac(k['basin_fraction'])} of the simulated "
                f"basin and {_frac(k['box_fraction'])} of the box"
            )
            if k["guarantee"] == "proof":
                tail = (
                    f"; the {k['samples']:,} basin states inside it all converged."
                    if k["failures"] == 0
                    else f"; {k['failures']:,} of the {k['samples']:,} basin states inside it did "
                    "not converge, which contradicts the proof (reported, not hidden)."
                )
            else:
                tail = (
                    f"; of {k['samples']:,} states drawn inside it and flown, {k['failures']:,} failed: "
                    f"P(failure) ≤ {_g(k['epsilon'])} at confidence 1 − {_g(k['delta'])}."
                )
            says.append(cover + tail)
        for m, why in e["missing"].items():
            says.append(f"No {m} certificate: {why}")
        xa = (
            "x_a not computed"
            if e["x_a"] is None
            else "x_a = [" + ", ".join(f"{v:.5g}" for v in e["x_a"]) + "] (V, α, θ, q)"
        )
        fig = (
            f'<figure><img src="{esc(e["figure"])}" alt="region of attraction of {esc(name)}">'
            f"<figcaption>{esc(name)}: the simulated basin (shaded) and each certificate's boundary, "
            "V–α and θ–q through x_a.</figcaption></figure>"
            if e.get("figure")
            else ""
        )
        table = (
            '<div class="wrap"><table><tr><th>method</th><th>guarantee</th><th>level</th>'
            "<th>basin fraction</th><th>box fraction</th><th>states flown inside</th><th>failures</th>"
            f"<th>ε</th><th>δ</th><th>s</th></tr>{''.join(rows)}</table></div>"
            if rows
            else ""
        )
        parts.append(
            f'<section id="roa-{esc(name)}"><h3>{esc(name)}</h3><p>{esc(xa)}. '
            + " ".join(esc(t) for t in says)
            + f"</p>{fig}{table}</section>"
        )
    return "\n".join(parts)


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
        f"{len(switches)} switch{'es' if len(switches) != 1 else ''}: {m.message}. " + _regions_answer(st)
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
<h2 id="certificates">Regions of attraction (certificates)</h2>
{_roa_section(st)}
<p><small>Written by trustuav study from {html.escape(str(ac.source))}.</small></p>
</body></html>
"""
