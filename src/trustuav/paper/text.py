"""Figure captions and the 'what differs from the paper' notes of the reproduction report.

Every sentence is a function of ``results.json``'s content: the paper's numbers come from
``results["paper"]``, ours from the rest, and each verdict word (agree or disagree,
trustable or not, same or differs) is chosen by the verdicts it describes. The report is
therefore true for any aircraft file and any outcome, not only for the shipped one.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping

from ..model.paper_data import paper_values

DEFAULT_AIRCRAFT_SOURCE = "trustuav/data/langelaan-mav.toml"
MODEL_DOC = "docs/model.md"
"""Where the report's references point (anchors: #reproduction-tolerances, ...)."""

_RAD2DEG = 180.0 / math.pi


# --------------------------------------------------------------------------- small words
def doc(anchor: str) -> str:
    """A reference to a section of docs/model.md (as code: the report stands alone)."""
    return f"`{MODEL_DOC}#{anchor}`"


def names(ns: Iterable[str], empty: str = "none") -> str:
    """``G1``, ``G1 and G4``, ``G1, G3 and G4``; ``empty`` for none."""
    ns = list(ns)
    if not ns:
        return empty
    if len(ns) == 1:
        return ns[0]
    return ", ".join(ns[:-1]) + " and " + ns[-1]


def finite(x) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)


def num(x, fmt: str = ".3f") -> str:
    """A number, or 'n/a' where it is missing (None or NaN: a flight that ended early)."""
    return format(x, fmt) if finite(x) else "n/a"


def yes_no(flag: bool) -> str:
    return "yes" if flag else "no"


def trust_word(flag: bool) -> str:
    return "trustable" if flag else "not trustable"


def agree_word(a: bool, b: bool) -> str:
    return "agree" if bool(a) == bool(b) else "disagree"


def mode_verb(fcm: str) -> str:
    return {"ascent": "climbs", "descent": "descends"}.get(fcm, "holds its altitude")


def switch(parent: str, child: str) -> str:
    return f"{parent} → {child}"


# --------------------------------------------------------------------------- the setup
def setup(r: dict) -> dict:
    """``results["setup"]``, completed from where the numbers already are when a key is
    missing (an older results.json): x0, t_d, horizons, decision times, input limits,
    envelope, and the convergence tolerance of the verification."""
    s = dict(r.get("setup") or {})
    e = r.get("eq23", {})
    s.setdefault("t_d", e.get("t_d", r.get("paper", {}).get("eq23", {}).get("t_d")))
    if "x0" not in s:
        s["x0"] = r.get("paper", {}).get("x0") or paper_values()["simulation"]["x0"]
    if "horizon" not in s:
        hs = [c.get("verification", {}).get("horizon") for c in e.get("candidates", {}).values()]
        s["horizon"] = next((h for h in hs if finite(h)), None)
    if "fig8_decisions" not in s and "fig08" in r:
        s["fig8_decisions"] = r["fig08"]["decision_times"]
    if "converge_tol" not in s:
        import inspect

        from ..analysis.trust import verify_switch

        s["converge_tol"] = inspect.signature(verify_switch).parameters["tol"].default
    if "input_limits" not in s or "envelope" not in s:
        from ..model.aircraft import INPUT_NAMES, load_aircraft

        src = r.get("aircraft", {}).get("source", DEFAULT_AIRCRAFT_SOURCE)
        try:
            ac = load_aircraft(None if src == DEFAULT_AIRCRAFT_SOURCE else src)
        except Exception:  # the file may be gone: fall back to what results.json holds
            ac = None
        if ac is not None:
            s.setdefault(
                "input_limits",
                {n: [lo, hi] for n, lo, hi in zip(INPUT_NAMES, ac.input_lower, ac.input_upper)},
            )
            s.setdefault("envelope", {"V": list(ac.V_range), "alpha": list(ac.alpha_range)})
    return s


def _bound(x) -> float | None:
    return float(x) if finite(x) else None


_SYMBOL = {"CT": ("C_T", "", 1.0), "delta_e": ("δe", " rad", 1.0)}


def limit_text(name: str, lo, hi, *, degrees: bool = False) -> str:
    """``C_T ≥ 0``, ``0 ≤ C_T ≤ 0.2``, ``|δe| ≤ 0.3 rad``, ``δe unlimited``."""
    sym, unit, _ = _SYMBOL.get(name, (name, "", 1.0))
    lo, hi = _bound(lo), _bound(hi)
    if lo is None and hi is None:
        return f"{sym} unlimited"
    if lo is not None and hi is not None and lo == -hi:
        deg = f" (±{hi * _RAD2DEG:.0f}°)" if degrees and unit == " rad" else ""
        return f"|{sym}| ≤ {hi:g}{unit}{deg}"
    if hi is None:
        return f"{sym} ≥ {lo:g}{unit}"
    if lo is None:
        return f"{sym} ≤ {hi:g}{unit}"
    return f"{lo:g} ≤ {sym} ≤ {hi:g}{unit}"


def limits_text(r: dict) -> str:
    lims = setup(r).get("input_limits")
    if not lims:
        return "the aircraft file's input limits"
    return ", ".join(limit_text(n, *b) for n, b in lims.items())


# --------------------------------------------------------------------------- criterion windows
def windows(ws, *, end: float | None = None) -> str:
    """Time windows where an inequality holds, e.g. ``[0.07, 10] s``.

    A window of one sample (``[0.01, 0.01]``) is where two curves cross between samples; it
    is not a time interval, so it is listed apart as an isolated sample.
    """
    ws = [tuple(w) for w in (ws or [])]
    spans = [w for w in ws if w[1] > w[0]]
    points = [w[0] for w in ws if w[1] <= w[0]]
    if not ws:
        return "at no sample"
    text = ", ".join(f"[{a:g}, {b:g}] s" for a, b in spans) if spans else ""
    if points:
        pts = ", ".join(f"{t:g}" for t in points)
        iso = f"the isolated sample{'s' if len(points) > 1 else ''} t = {pts} s (a crossing of the curves)"
        text = f"{text} and {iso}" if text else f"only {iso}"
    return text


def _last_window_reaches(ws, end: float | None) -> float | None:
    """Start of the window that runs to the end of the flight, if any."""
    if not ws or end is None:
        return None
    a, b = ws[-1]
    return a if abs(b - end) < 1e-9 and b > a else None


# --------------------------------------------------------------------------- which criterion
def criterion_at_td(r: dict) -> dict:
    """Which transcription criterion applies at t_d: TTT (eq. 19) while the parent is in its
    transient, SSTT (eq. 20) once it sits at its auxiliary equilibrium (within the
    verification's convergence tolerance)."""
    e = r["eq23"]
    s = setup(r)
    tol = s.get("converge_tol")
    xa = r["table1"].get(e["parent"], {}).get("state")
    xdp = next(
        (c["verification"].get("x_dp") for c in e.get("candidates", {}).values() if c.get("verification")),
        None,
    )
    dist = None
    if xa is not None and xdp is not None and all(finite(v) for v in xdp):
        dist = math.sqrt(sum((a - b) ** 2 for a, b in zip(xa, xdp)))
    steady = dist is not None and tol is not None and dist <= tol
    # trust.py names the criterion that applies (same rule); its word wins where present
    said = {c.get("criterion") for c in e.get("candidates", {}).values()} - {None}
    if len(said) == 1:
        steady = said.pop() == "SSTT"
    return {"name": "SSTT" if steady else "TTT", "eq": "eq. 20" if steady else "eq. 19",
            "key": "sstt" if steady else "ttt", "distance": dist, "tol": tol, "steady": steady}  # fmt: skip


def criterion_sentence(r: dict) -> str:
    e = r["eq23"]
    c = criterion_at_td(r)
    t_d = e["t_d"]
    if c["distance"] is None:
        where = f"The parent {e['parent']}'s state at t_d = {t_d:g} s is not known (no child was flown)"
    else:
        rel = "within" if c["steady"] else "more than"
        state = "at its steady state" if c["steady"] else "still in its transient"
        where = (
            f"At t_d = {t_d:g} s the parent {e['parent']} is {c['distance']:.2g} from its auxiliary "
            f"equilibrium ({rel} the {c['tol']:g} the verification takes for converged): it is {state}"
        )
    other = "ttt" if c["key"] == "sstt" else "sstt"
    cands = e.get("candidates", {})
    differ = [n for n, v in cands.items() if bool(v.get(c["key"])) != bool(v.get(other))]
    tail = (
        "The other criterion gives the same answer for "
        + ("every child candidate." if len(cands) > 1 else f"{names(cands)}.")
        if not differ
        else f"The other criterion ({other.upper()}) answers differently for {names(differ)}."
    )
    return f"{where}, so {c['name']} ({c['eq']}) is the criterion that applies. {tail}"


# --------------------------------------------------------------------------- captions
def _colour(name: str) -> str:
    from ..analysis.figures import colour_name

    return colour_name(name)


def _sigma_list(s: Mapping[str, float]) -> str:
    return ", ".join(f"{n} {num(s[n])}" for n in sorted(s))


def _fig07(r: dict) -> str:
    e, st = r["eq23"], setup(r)
    s, w = e["sigma_max"], r["fig07"]["windows"]
    parent, t_d = e["parent"], e["t_d"]
    pe = r["paper"]["eq23"]
    end = st.get("t_sigma")
    kids = [n for n in s if n != parent]
    out = [
        "σmax of the error matrix E(x) = A_G(x) − A0 along each controller's own flight from x0 "
        f"({', '.join(f'{n} {_colour(n)}' for n in sorted(s))}); the y axis is logarithmic."
    ]
    x0, xr = st.get("x0"), r["linearization"]["state"]
    if x0 is not None:
        d = math.sqrt(sum((a - b) ** 2 for a, b in zip(x0, xr)))
        out.append(f"x0 lies {d:.2g} from x_ref, where E = 0 exactly.")
    out.append(
        f"At t_d = {t_d:g} s (dashed): {_sigma_list(s)} (paper: "
        + ", ".join(f"{n} {v:.4f}" for n, v in pe["sigma_max"].items())
        + f"). The smallest is {parent}'s, so {parent} is the parent"
        + (", as in the paper" if parent == pe["parent"] else f"; the paper's parent is {pe['parent']}")
        + f". Eq. 19 makes {names(e['children'])} "
        + ("its child" if len(e["children"]) == 1 else "its children")
        + ("." if sorted(e["children"]) == sorted(pe["children"]) else f" (paper: {names(pe['children'])}).")
    )
    for k in kids:
        out.append(f"Eq. 19 holds for {switch(parent, k)} over {windows(w.get(f'{parent}<{k}'))}.")
    flips = []
    for i, a in enumerate(kids):
        for b in kids[i + 1 :]:
            ab, ba = w.get(f"{a}<{b}") or [], w.get(f"{b}<{a}") or []
            if ab and ba:
                late = (
                    b
                    if _last_window_reaches(ba, end) is not None
                    else a
                    if _last_window_reaches(ab, end) is not None
                    else None
                )
                flips.append((a, b))
                txt = (
                    f"The order of {a} and {b} changes: {a} lies below {b} over {windows(ab)}, "
                    f"{b} below {a} over {windows(ba)}"
                )
                if late is not None:
                    first = late if late == b else a
                    other = a if first == b else b
                    since = _last_window_reaches(ba if late == b else ab, end)
                    txt += f"; from {since:g} s to the end, {first} stays below {other}"
                out.append(txt + ".")
    pf = r["paper"].get("fig07", {}).get("order_flips")
    if pf and len(pf) == 2:
        a, b = pf
        seen = bool(w.get(f"{a}<{b}")) and bool(w.get(f"{b}<{a}"))
        out.append(
            f"The paper observes that the order of {names(pf)} flips; "
            + ("so it does here." if seen else "here it does not.")
        )
    return " ".join(out)


def _fig08(r: dict) -> str:
    f8, t1 = r["fig08"], r["table1"]
    parent = f8["parent"]
    kids = list(f8["verdicts"])
    modes = [
        f"{k} ({_colour(k)}) {mode_verb(t1[k]['fcm'])} at γ = {t1[k]['gamma']:+.4f} rad"
        for k in kids
        if k in t1
    ]
    rows = []
    for k, by_t in f8["verdicts"].items():
        ok = [t for t, v in by_t.items() if v["verified"]]
        bad = [(t, v) for t, v in by_t.items() if not v["verified"]]
        what = "every decision point" if len(ok) == len(by_t) else (f"{', '.join(ok)} s" if ok else "none")
        line = f"{k}: {what}"
        if bad:
            t, v = bad[0]
            line += f" (at {t} s: {v['reason']})"
        rows.append(line)
    return (
        f"Altitude against downrange. The parent {parent} ({_colour(parent)}) flies from x0 and "
        f"{mode_verb(t1[parent]['fcm'])} at γ = {t1[parent]['gamma']:+.4f} rad; at each decision point "
        f"({', '.join(f'{t:g}' for t in f8['decision_times'])} s, white circles) a child takes over: "
        f"{'; '.join(modes)}. "
        + (
            "Every child flight stays in the envelope to the end (solid lines). "
            if f8["all_converged"]
            else "Dotted lines are flights that left the envelope and stopped. "
        )
        + "The children are flown with their commands unclipped, as in the paper. Decision points "
        f"verified trustable with the input limits ({limits_text(r)}) enforced: {'; '.join(rows)}."
    )


def _fig09_parent(r: dict) -> str:
    f9 = r["fig09"]
    if "parent" in f9:
        return f9["parent"]
    wkey = next((k for k in f9 if k.startswith("windows_") and k.endswith("_parent")), None)
    inside = set(f9.get(wkey, {})) if wkey else set()
    rest = [n for n in f9["sigma_max_at_t_d"] if n not in inside]
    return rest[0] if len(rest) == 1 else r["paper"].get("fig09", {}).get("parent", "")


def _fig09_windows(r: dict) -> dict:
    f9 = r["fig09"]
    if "windows" in f9:
        return f9["windows"]
    wkey = next((k for k in f9 if k.startswith("windows_") and k.endswith("_parent")), None)
    return f9.get(wkey, {}) if wkey else {}


def _fig09(r: dict) -> str:
    f9, t_d = r["fig09"], r["eq23"]["t_d"]
    s, w = f9["sigma_max_at_t_d"], _fig09_windows(r)
    p9 = _fig09_parent(r)
    smallest = f9["smallest_sigma_at_t_d"]
    out = [
        f"As Fig. 7 for {names(sorted(s))} ({', '.join(f'{n} {_colour(n)}' for n in sorted(s))}). "
        f"At t_d = {t_d:g} s: {_sigma_list(s)}."
    ]
    for k, ws in w.items():
        out.append(f"With {p9} as the parent, eq. 19 holds for {switch(p9, k)} over {windows(ws)}.")
    if smallest == p9:
        out.append(f"{p9} has the smallest σmax at t_d, so it is the parent by the paper's rule too.")
    else:
        out.append(
            f"{smallest}, not {p9}, has the smallest σmax at t_d, so by the paper's own rule "
            f"{smallest} would be the parent of this set (see §6)."
        )
    return " ".join(out)


def _fig10(r: dict) -> str:
    f10, t_d = r["fig10"], r["eq23"]["t_d"]
    ctrl = sorted({n for v in f10.values() for n in v["converged"]})
    parts, failed = [], []
    for label, v in f10.items():
        bad = [n for n, ok in v["converged"].items() if not ok]
        failed += [(label, n) for n in bad]
        parts.append(
            f"{label} = {v['x0']}: σmax at {t_d:g} s {_sigma_list(v['sigma_max_at_t_d'])}, smallest "
            f"{v['smallest_sigma']}" + (f"; {names(bad)} did not converge" if bad else "")
        )
    conv = (
        f"all of {names(ctrl)} converge from each, so each lies in their stability regions"
        if not failed
        else "not every controller converges from each: " + "; ".join(f"{n} from {lab}" for lab, n in failed)
    )
    smallest = {v["smallest_sigma"] for v in f10.values()}
    orders = {" < ".join(v["steady_state_order"]) for v in f10.values()}
    rule = (
        f"The controller with the smallest σmax at t_d is {smallest.pop()} from every one of them"
        if len(smallest) == 1
        else f"Which controller has the smallest σmax at t_d depends on x0 ({names(sorted(smallest))})"
    )
    steady = (
        f"the steady-state order ({orders.pop()}) is the same from every x0, as it is set by the "
        "auxiliary equilibria"
        if len(orders) == 1
        else f"even the steady-state order changes ({'; '.join(sorted(orders))})"
    )
    return (
        "As Fig. 9 from three other initial conditions (the paper gives none; these are trustuav's "
        f"choice, and {conv}). {rule}; {steady}. " + "; ".join(parts) + "."
    )


def _input_range(f: dict, name: str):
    rng = f.get("input_range", {}).get(name)
    if rng:
        return rng
    lo, hi = f.get(f"{name}_min"), f.get(f"{name}_max")
    return [lo, hi] if finite(lo) or finite(hi) else None


def _child_equilibrium_input(r: dict, child: str) -> list[float] | None:
    """u_a = u_ref − G (x_a − x_ref): the command the child settles at."""
    try:
        g = r["controllers"][child]["gain"]
        xa = r["table1"][child]["state"]
        xr, ur = r["linearization"]["state"], r["linearization"]["input"]
    except KeyError:
        return None
    return [u - sum(gij * (a - b) for gij, a, b in zip(row, xa, xr)) for u, row in zip(ur, g)]


def _fig11_common(r: dict) -> tuple[dict, str]:
    f = r["fig11"]
    return f, f"{switch(f['parent'], f['child'])} at t_d = {f['t_d']:g} s"


def _fig11(r: dict) -> str:
    f, sw = _fig11_common(r)
    lim = setup(r).get("input_limits", {}).get("CT", [None, None])
    lo, hi = _bound(lim[0]), _bound(lim[1])
    s9 = r["fig09"]["sigma_max_at_t_d"]
    out = [
        f"Thrust coefficient for {sw}: parent {f['parent']} ({_colour(f['parent'])}) up to t_d, child "
        f"{f['child']} ({_colour(f['child'])}) after; orange dotted lines are the thrust limits "
        f"({limit_text('CT', lo, hi)}) that fall in the plotted range."
    ]
    cmin = f.get("CT_min")
    if finite(cmin) and lo is not None:
        rel = "stays above" if cmin >= lo else "goes below"
        out.append(
            f"min C_T = {cmin:.4f}: the thrust {rel} its lower limit {lo:g} (the paper requires C_T ≥ 0)."
        )
    rng = _input_range(f, "CT")
    if rng and finite(rng[1]) and hi is not None:
        out.append(f"max C_T = {rng[1]:.4f}, {'within' if rng[1] <= hi else 'above'} the upper limit {hi:g}.")
    out.append(f"Verification: {f['reason']}.")
    sp, sc = s9.get(f["parent"]), s9.get(f["child"])
    because = (
        f"{f['child']}'s σmax at t_d ({num(sc)}) is {'above' if f['ttt'] else 'not above'} "
        f"{f['parent']}'s ({num(sp)})"
    )
    out.append(
        f"The criterion (eq. 19) says {yes_no(f['ttt'])} for this switch, because {because}; the "
        f"verification says {trust_word(f['verified'])}: here the criterion and the verification "
        f"{agree_word(f['ttt'], f['verified'])}."
    )
    return " ".join(out)


def _fig12(r: dict) -> str:
    f, sw = _fig11_common(r)
    lim = setup(r).get("input_limits", {}).get("delta_e")
    out = [
        f"Elevator deflection for the same switch, {sw}, parent {f['parent']} ({_colour(f['parent'])}), "
        f"child {f['child']} ({_colour(f['child'])}), in degrees. A switch changes the gain acting on "
        "the same state, so the command can jump at t_d."
    ]
    ua = _child_equilibrium_input(r, f["child"])
    if ua is not None and f.get("verified"):
        out.append(
            f"The child converges (the switch verifies), so the elevator settles at the child's "
            f"equilibrium command u_ref − G(x_a − x_ref) = {ua[1]:.4g} rad ({ua[1] * _RAD2DEG:.3g}°)."
        )
    rng = _input_range(f, "delta_e")
    if lim:
        lo, hi = _bound(lim[0]), _bound(lim[1])
        text = f"The elevator limit is {limit_text('delta_e', lo, hi, degrees=True)}"
        if rng and finite(rng[0]) and finite(rng[1]):
            inside = (lo is None or rng[0] >= lo) and (hi is None or rng[1] <= hi)
            text += f"; the command spans [{rng[0]:.4g}, {rng[1]:.4g}] rad, " + (
                "inside it" if inside else "outside it"
            )
        out.append(text + ".")
    return " ".join(out)


CAPTIONS = {
    "fig07.png": {"title": "Fig. 7: transcription criterion for the eq. 23 set", "text": _fig07},
    "fig08.png": {"title": "Fig. 8: child FCMs branching from the parent", "text": _fig08},
    "fig09.png": {"title": "Fig. 9: controller options", "text": _fig09},
    "fig10.png": {
        "title": "Fig. 10: initial conditions influencing transcriptions",
        "text": _fig10,
    },
    "fig11.png": {"title": "Fig. 11: control transcription, thrust coefficient", "text": _fig11},
    "fig12.png": {"title": "Fig. 12: control transcription, elevator", "text": _fig12},
}


# --------------------------------------------------------------------------- differences
def _shipped(r: dict) -> bool:
    return r.get("aircraft", {}).get("source") == DEFAULT_AIRCRAFT_SOURCE


def _data(r: dict) -> str:
    lin = r["comparison"]["linearization"]
    rel = r["comparison"]["eq23"]["rel_diff"]
    dev = max(lin["max_abs_diff_A"], lin["max_abs_diff_B"])
    fit = (
        f"matches the printed A and B within {lin['tolerance']:g} (largest deviation {dev:.1e}, in "
        f"{lin['worst_entry']})"
        if lin["within"]
        else f"differs from the printed A and B by up to {dev:.1e} (in {lin['worst_entry']}), more than "
        f"the {lin['tolerance']:g} tolerance"
    )
    head = (
        "The paper's source data (Langelaan's MAV) are not at hand. The shipped aircraft file was "
        "reconstructed so that its linearisation at the paper's reference point matches the printed "
        "A and B; mass, chord and I_yy were chosen, and only the products that enter A and B are "
        f"pinned down ({doc('parameter-reconstruction')}). In this run the linearisation {fit}."
        if _shipped(r)
        else f"This run uses the aircraft file `{r['aircraft']['source']}`, not the shipped "
        f"reconstruction. Its linearisation at the paper's reference point {fit}."
    )
    if rel:
        worst = max(rel, key=rel.get)
        head += (
            f" The largest eq. 23 difference: σmax of {worst} is {100 * rel[worst]:.1f} % off the paper's"
            + (
                " (the residual differences come from the reconstruction and from the paper's "
                "4-decimal rounding of the gains and of A and B)."
                if lin["within"]
                else "."
            )
        )
    return head


def _poles_note(r: dict) -> str:
    cmp, p = r["comparison"]["poles"], r["paper"]["controllers"]
    tol = r["tolerances"]["poles"]
    off = [n for n, c in cmp.items() if not c["within"]]
    if not off:
        return f"Every printed gain places its printed poles within {tol:g}."

    def upper(ps):
        return ", ".join(f"{re_:.2f}{im:+.2f}j" if im else f"{re_:.2f}" for re_, im in ps if im >= 0)

    parts = [
        f"{n} as printed places {upper(r['controllers'][n]['poles'])} (and conjugates), not the printed "
        f"{upper(p[n]['poles'])}: a mismatch of {cmp[n]['max_abs_diff']:.2f}"
        for n in off
    ]
    lin_ok = r["comparison"]["linearization"]["within"]
    return (
        "; ".join(parts)
        + f" (tolerance {tol:g}). trustuav flies the gains as printed and reports the poles they place. "
        + (
            "Our A and B match the printed ones, so the mismatch is in the paper's numbers."
            if lin_ok
            else "Our A and B differ from the printed ones, which moves the poles too."
        )
    )


def _labels(r: dict) -> str:
    t1, p1 = r["table1"], r["paper"]["table1"]
    by_label: dict = {}
    for n, row in p1.items():
        by_label.setdefault(row["paper_label"], []).append(n)
    by_mode: dict = {}
    for n, row in t1.items():
        by_mode.setdefault(row["fcm"], []).append(n)
    same = [n for n, c in r["comparison"]["table1"].items() if c["paper_label_same"]]
    diff = [n for n, c in r["comparison"]["table1"].items() if not c["paper_label_same"]]
    labels = "; ".join(f"'{lab}' for {names(ns)}" for lab, ns in by_label.items())
    modes = "; ".join(f"{names(ns)} {'descend' if m == 'descent' else 'climb' if m == 'ascent' else 'hold'}"
                      for m, ns in by_mode.items())  # fmt: skip
    return (
        f"The paper's Table 1 labels: {labels}. It names a mode by the sign of dZ_i/dX_i = "
        "−tan(θ−α) with Z_i pointing down, so its 'Ascent' is a loss of altitude "
        f"({doc('paper-labels-and-physical-modes')}). Physically, in this run: {modes}. The paper's "
        f"rule applied to our γ gives the printed label for {names(same)}"
        + (f" and another for {names(diff)}" if diff else "")
        + ". trustuav reports both: `fcm` is the physical mode, `paper_label` the paper's word."
    )


def _thrust(r: dict) -> str:
    e, pe = r["eq23"], r["paper"]["eq23"]
    vb = e["verified_by_policy"]
    parent = e["parent"]
    same_parent = parent == pe["parent"]
    pv = pe["verified"]
    ign = {n: v["verified"] for n, v in vb.get("ignore", {}).items()}
    out = [
        "The paper reports the eq. 23 switches "
        + ", ".join(f"{switch(pe['parent'], n)} {trust_word(v)}" for n, v in pv.items())
        + " (its Definition 5: the child converges, the Jacobian stays Hurwitz)."
    ]
    if same_parent:
        common = [n for n in pv if n in ign]
        agree = [n for n in common if ign[n] == pv[n]]
        dis = [n for n in common if ign[n] != pv[n]]
        read = ", ".join(f"{switch(parent, n)} {trust_word(ign[n])}" for n in ign)
        verdict = (
            "we agree on every switch"
            if not dis
            else f"we disagree on {names([switch(parent, n) for n in dis])}"
        )
        if agree and dis:
            verdict += f" and agree on {names([switch(parent, n) for n in agree])}"
        out.append(f"In that sense (input policy `ignore`) ours are {read}: {verdict}.")
    else:
        out.append(
            f"Our parent is {parent}, not {pe['parent']}, so our switches are not the paper's; in "
            "the paper's sense (input policy `ignore`) ours are "
            + ", ".join(f"{switch(parent, n)} {trust_word(v)}" for n, v in ign.items())
            + "."
        )
    cands = e.get("candidates", {})
    outside = [n for n, c in cands.items() if not c.get("verification", {}).get("inputs_within_limits", True)]
    if outside:
        out.append(
            f"With the input limits ({limits_text(r)}) enforced: "
            + "; ".join(
                f"{switch(parent, n)}: {vb['check'][n]['reason']}"
                for n in outside
                if n in vb.get("check", {})
            )
            + ". Flown with the commands clipped to the limits (`saturate`): "
            + "; ".join(f"{switch(parent, n)}: {v['reason']}" for n, v in vb.get("saturate", {}).items())
            + ". The paper says of its examples that 'it is difficult to impose control input constraints'."
        )
    else:
        out.append(f"Every child's commands stay within the input limits ({limits_text(r)}).")
    ver = e["verified"]
    vals = set(ver.values())
    which = (
        f"{'true' if vals.pop() else 'false'} for {'both' if len(ver) == 2 else 'every switch'}"
        if len(vals) == 1
        else "true for "
        + names([n for n, v in ver.items() if v])
        + " and false for "
        + names([n for n, v in ver.items() if not v])
    )
    out.append(
        "trustuav's default verdict enforces the limits (`check`), so `verified` in results.json is "
        f"{which}; `verified_by_policy` holds all three readings ({doc('input-policies')})."
    )
    return " ".join(out)


def _krasovskii(r: dict) -> str:
    e = r["eq23"]
    c = e.get("candidates", {})
    parent = e["parent"]
    bad = {n: v["verification"]["krasovskii_first_increase"] for n, v in c.items()
           if v["verification"].get("krasovskii_first_increase") is not None}  # fmt: skip
    ref = doc("krasovskii-function")
    if not bad:
        return (
            f"With P from A0ᵀP + PA0 = −I, V̇_K stays negative along every eq. 23 switch "
            f"({names([switch(parent, n) for n in c])}). trustuav reports it beside the verdict ({ref})."
        )
    fine = [n for n in bad if c[n]["verification"].get("converged") and c[n]["verification"].get("hurwitz")]
    rest = [n for n in bad if n not in fine]
    out = [
        "With P from A0ᵀP + PA0 = −I, V̇_K turns positive after the "
        + ", ".join(f"{switch(parent, n)} switch (first at t = {t:.3g} s)" for n, t in bad.items())
        + "."
    ]
    if fine:
        above = [n for n in fine if finite(c[n].get("sigma_max"))
                 and c[n]["sigma_max"] > r["controllers"][n]["bauer_fike_radius"]]  # fmt: skip
        out.append(
            f"Yet {names([switch(parent, n) for n in fine])} "
            + ("converges" if len(fine) == 1 else "converge")
            + " with a Hurwitz Jacobian throughout: V̇_K < 0 is sufficient for stability, not necessary"
            + (
                " (P is built for A0, and σmax(E) at t_d exceeds the Bauer-Fike radius R/κ for "
                f"{names(above)})"
                if above
                else ""
            )
            + "."
        )
    if rest:
        out.append(f"{names([switch(parent, n) for n in rest])} also fails the verification.")
    out.append(f"trustuav reports it (`krasovskii_decreasing`) beside the verdict rather than in it ({ref}).")
    return " ".join(out)


def _fig09_parent_section(r: dict) -> str:
    f9, t_d = r["fig09"], r["eq23"]["t_d"]
    s = f9["sigma_max_at_t_d"]
    p9 = _fig09_parent(r)
    paper_p = r["paper"].get("fig09", {}).get("parent")
    smallest = f9["smallest_sigma_at_t_d"]
    f11 = r.get("fig11", {})
    out = []
    if paper_p:
        out.append(
            f"The paper keeps {paper_p} as the parent of {names(sorted(s))} (the Fig. 7 conclusions "
            "carry over, it says) and prints no σmax values for this figure."
        )
    if smallest == p9:
        out.append(f"Here too {p9} has the smallest σmax at t_d = {t_d:g} s ({num(s.get(p9))}).")
    else:
        out.append(
            f"Here {smallest}'s σmax at t_d = {t_d:g} s ({num(s.get(smallest))}) is below {p9}'s "
            f"({num(s.get(p9))}), so the paper's rule would make {smallest} the parent."
        )
    if f11 and f11.get("parent") == p9:
        out.append(
            f"With {p9} kept as the parent, the criterion says {yes_no(f11['ttt'])} for "
            f"{switch(p9, f11['child'])} and the verification {trust_word(f11['verified'])} (Fig. 11): they "
            f"{agree_word(f11['ttt'], f11['verified'])}."
        )
    return " ".join(out)


DIFFERENCES = [
    ("Aircraft data", _data),
    ("Poles of the printed gains", _poles_note),
    ("Ascent and descent labels", _labels),
    ("Input limits and the eq. 23 verdict", _thrust),
    ("The Krasovskii function", _krasovskii),
    ("Parent of the Fig. 9 set", _fig09_parent_section),
]
"""(title, text(results)) for §6 of the report."""
