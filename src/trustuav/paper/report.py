"""The reproduction report: Markdown, and a self-contained HTML page with the figures embedded.

The Markdown is a list of sections, each rendered by its own function from ``results.json``'s
content (:data:`SECTIONS`). A section whose results are absent (the trust-map sweep, the trust
matrices) is left out, and the numbering and the table of contents follow.
"""

from __future__ import annotations

import base64
import html as _html
import re
from collections.abc import Callable
from pathlib import Path

import markdown

from .._version import __version__
from ..analysis.equilibria import LABEL_NOTE
from . import text as tx
from .answer import answer_caption, answer_lines, criterion_rates
from .text import CAPTIONS, DIFFERENCES

__all__ = ["SECTIONS", "html_report", "markdown_report", "roa_lines", "table1_markdown"]


def _ok(flag: bool) -> str:
    return "✓ yes" if flag else "✗ no"


def _pole(p) -> str:
    re_, im = p
    return f"{re_:.3f}{im:+.3f}j" if im else f"{re_:.3f}"


def _table(header: list[str], rows: list[list]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    lines += ["| " + " | ".join(str(c) for c in r) + " |" for r in rows]
    return "\n".join(lines)


def _pct(x) -> str:
    return f"{100 * x:.1f} %" if tx.finite(x) else "n/a"


# --------------------------------------------------------------------------- Table 1
def table1_markdown(r: dict) -> list[str]:
    """Table 1, paper against ours, as Markdown lines (also written alone as table1.md)."""
    p, cmp, tol = r["paper"], r["comparison"], r["tolerances"]
    rows = []
    names = {"V": ("V_a (m/s)", 0), "alpha": ("α_a (rad)", 1), "theta": ("θ_a (rad)", 2)}
    for n, row in r["table1"].items():
        pr, c = p["table1"].get(n), cmp["table1"].get(n)
        if pr is None or c is None:
            continue
        for k, (label, idx) in names.items():
            rows.append(
                [
                    n,
                    label,
                    f"{pr['state'][idx]:.4f}",
                    f"{row['state'][idx]:.5f}",
                    f"{c['abs_diff'][k]:.1e}",
                    f"{tol[k]:g}",
                    _ok(c["within"][k]),
                ]
            )
        rows.append(
            [
                n,
                "γ = θ−α (rad)",
                f"{pr['gamma']:.4f}",
                f"{row['gamma']:.5f}",
                f"{c['abs_diff']['gamma']:.1e}",
                f"{tol['gamma']:g}",
                _ok(c["within"]["gamma"]),
            ]
        )
    out = [_table(["G", "quantity", "paper", "ours", "\\|Δ\\|", "tolerance", "within"], rows), ""]
    rows = [
        [
            n,
            f"{row['gamma']:+.4f}",
            f"{row['climb_rate']:+.3f}",
            row["fcm"],
            row["paper_label"],
            p["table1"].get(n, {}).get("paper_label", "–"),
        ]
        for n, row in r["table1"].items()
    ]
    out += [
        _table(
            [
                "G",
                "γ (rad)",
                "climb rate ḣ (m/s)",
                "physical FCM",
                "paper's label (ours)",
                "paper's label (printed)",
            ],
            rows,
        ),
        "",
        LABEL_NOTE,
    ]
    return out


# --------------------------------------------------------------------------- sections
def _answer(r: dict) -> list[str]:
    """The answer first, in plain words and one picture (:mod:`.answer`)."""
    out = answer_lines(r, lambda anchor: _number(r, anchor))
    if r.get("answer_figure"):
        title = "The answer: the switches at t_d by verdict, and the criterion over the trust map"
        out += ["", f"![{title}]({r['answer_figure']})", "", answer_caption(r)]
    return out


def _summary(r: dict) -> list[str]:
    """The checklist against the paper: one row a check, the verdict cell short; where a check
    fails, a line below the table says where the report explains it."""
    cmp, tol = r["comparison"], r["tolerances"]
    e, pe = r["eq23"], r["paper"]["eq23"]
    lin = cmp["linearization"]
    t1_ok = all(all(v["within"].values()) for v in cmp["table1"].values())
    rel = cmp["eq23"]["rel_diff"]
    eq_ok = bool(rel) and all(cmp["eq23"]["within"].values()) and len(rel) == len(pe["sigma_max"])
    poles_in = [n for n, c in cmp["poles"].items() if c["within"]]
    poles_out = [n for n, c in cmp["poles"].items() if not c["within"]]
    rows = [
        [
            "A and B at the paper's reference point",
            f"max \\|Δ\\| = {max(lin['max_abs_diff_A'], lin['max_abs_diff_B']):.2e} ({lin['worst_entry']})",
            f"{tol['A_B']:g}",
            _ok(lin["within"]),
        ]
    ]
    notes: dict[int, tuple[str, str | None]] = {} if lin["within"] else {0: ("differences", "Aircraft data")}
    if poles_in:
        rows.append(
            [
                f"poles of {tx.names(poles_in)}",
                ", ".join(f"{n}: {cmp['poles'][n]['max_abs_diff']:.4f}" for n in poles_in),
                f"{tol['poles']:g}",
                _ok(True),
            ]
        )
    if poles_out:
        rows.append(
            [
                f"poles of {tx.names(poles_out)} (as printed)",
                ", ".join(f"{n}: {cmp['poles'][n]['max_abs_diff']:.3f}" for n in poles_out),
                f"{tol['poles']:g}",
                _ok(False),
            ]
        )
        notes[len(rows) - 1] = ("differences", "Poles of the printed gains")
    missing = [n for n in pe["sigma_max"] if n not in rel]
    same_pc = cmp["eq23"]["same_parent"] and cmp["eq23"]["same_children"]
    for k, (flag, where) in enumerate(
        [(t1_ok, ("table-1", None)), (eq_ok, ("eq-23", None)), (same_pc, ("eq-23", None))]
    ):
        if not flag:
            notes[len(rows) + k] = where
    rows += [
        [
            "Table 1, auxiliary equilibria",
            "every entry within" if t1_ok else "see §3",
            tx.doc("reproduction-tolerances"),
            _ok(t1_ok),
        ],
        [
            f"eq. 23, σmax at t_d = {e['t_d']:g} s",
            ", ".join(f"{n}: {_pct(v)}" for n, v in rel.items())
            + (f"; no value for {tx.names(missing)}" if missing else ""),
            f"{100 * tol['sigma_rel']:g} %",
            _ok(eq_ok),
        ],
        [
            "eq. 23, parent and children",
            f"parent {e['parent']}, children {tx.names(e['children'])}",
            f"paper: parent {pe['parent']}, children {tx.names(pe['children'])}",
            _ok(same_pc),
        ],
    ]
    same_v = cmp["eq23"]["same_verified"]
    all_same = bool(same_v) and all(same_v.values()) and not cmp["eq23"].get("switches_only_ours")
    rows.append(
        [
            "switches verified trustable (inputs within limits)",
            ", ".join(f"{tx.switch(e['parent'], n)}: {tx.yes_no(v)}" for n, v in e["verified"].items())
            or "none",
            "paper: "
            + ", ".join(f"{tx.switch(pe['parent'], n)}: {tx.yes_no(v)}" for n, v in pe["verified"].items()),
            _ok(all_same),
        ]
    )
    if not all_same:
        notes[len(rows) - 1] = ("differences", "Input limits and the eq. 23 verdict")
    out = [_table(["check", "result", "paper or tolerance", "same or within"], rows)]
    if notes:
        out += ["", "Where a check says ✗ no, the report explains why:", ""]
        for i, (anchor, part) in sorted(notes.items()):
            k = _number(r, anchor)
            where = f"§{k}" if k else "below"
            out.append(f"- {rows[i][0]}: [{where}](#{anchor})" + (f", *{part}*" if part else "") + ".")
    return out


def _linear_model(r: dict) -> list[str]:
    p, tol = r["paper"], r["tolerances"]
    lin = r["linearization"]
    out = [
        f"x_ref = {lin['state']}, u_ref = {lin['input']}. The model's own Jacobians (automatic "
        "differentiation) against the paper's printed A and B (4 decimals). At this point "
        f"f(x_ref, u_ref) = [{', '.join(f'{v:.5f}' for v in lin['f_ref'])}]"
        + (
            ": it is not an exact equilibrium, which is why each gain flies its own FCM."
            if any(abs(v) > 1e-12 for v in lin["f_ref"])
            else ": an exact equilibrium."
        ),
        "",
    ]
    rows = []
    for mat in ("A", "B"):
        ours, pap = lin[mat], p["linearization"][mat]
        for i, row in enumerate(ours):
            for j, v in enumerate(row):
                d = abs(v - pap[i][j])
                if pap[i][j] != 0 or abs(v) > 1e-12:
                    rows.append(
                        [f"{mat}[{i},{j}]", f"{pap[i][j]:.4f}", f"{v:.6f}", f"{d:.1e}", _ok(d <= tol["A_B"])]
                    )
    return [
        *out,
        _table(["entry", "paper", "ours", "\\|Δ\\|", "within"], rows),
        "",
        "(Entries that are zero in both are left out.)",
    ]


def _controllers(r: dict) -> list[str]:
    p, cmp = r["paper"], r["comparison"]
    rows = []
    for n, c in r["controllers"].items():
        printed = p["controllers"].get(n)
        pc = cmp["poles"].get(n)
        rows.append(
            [
                n,
                ", ".join(_pole(z) for z in printed["poles"]) if printed else "–",
                ", ".join(_pole(z) for z in c["poles"]),
                f"{pc['max_abs_diff']:.4f}" if pc else "–",
                f"{c['kappa']:.2f}",
                f"{c['bauer_fike_radius']:.4f}",
                _ok(pc["within"]) if pc else "–",
            ]
        )
    header = ["G", "paper's poles", "placed by the printed gain", "max \\|Δ\\|", "κ(V)", "R/κ", "within"]
    return [
        _table(header, rows),
        "",
        "κ(V) is the condition number of A0's unit-column eigenvector matrix; R/κ is the "
        "Bauer-Fike radius: σmax(E) below it guarantees a Hurwitz closed-loop Jacobian.",
    ]


def _table1(r: dict) -> list[str]:
    return table1_markdown(r)


def _eq23(r: dict) -> list[str]:
    """σmax(E) at t_d from x0, the parent and the children it picks (eq. 19), against the paper."""
    cmp, st = r["comparison"], tx.setup(r)
    e, pe = r["eq23"], r["paper"]["eq23"]
    x0 = st.get("x0")
    x0_text = f"x0 = [{', '.join(f'{v:.4f}' for v in x0)}]" if x0 else "x0"
    tol_pct = f"{100 * r['tolerances']['sigma_rel']:g} %"
    out = [
        f"Each controller is flown alone from the paper's {x0_text}; σmax(E) at t_d = {e['t_d']:g} s "
        "picks the parent (smallest) and the children (eq. 19).",
        "",
    ]
    names = list(dict.fromkeys([*pe["sigma_max"], *e["sigma_max"]]))
    rows = []
    for n in names:
        ps, s, rel = pe["sigma_max"].get(n), e["sigma_max"].get(n), cmp["eq23"]["rel_diff"].get(n)
        rows.append(
            [
                n,
                tx.num(ps, ".4f"),
                tx.num(s, ".4f"),
                _pct(rel),
                _ok(cmp["eq23"]["within"][n]) if n in cmp["eq23"]["within"] else "–",
            ]
        )
    same_p = "the same" if cmp["eq23"]["same_parent"] else "**differs**"
    same_c = "the same" if cmp["eq23"]["same_children"] else "**differs**"
    out += [
        _table(["G", "paper σmax", "ours σmax", "rel. Δ", f"within {tol_pct}"], rows),
        "",
        f"Parent: paper **{pe['parent']}**, ours **{e['parent']}** ({same_p}). Children by eq. 19: "
        f"paper {tx.names(pe['children'])}; ours {tx.names(e['children'])} ({same_c}). σmax of the "
        f"parent at its own auxiliary equilibrium (eq. 20) = {tx.num(e['sigma_parent_aux'], '.4f')}.",
        "",
        tx.criterion_sentence(r),
        "",
    ]
    return out + _eq23_verification(r)


def _eq23_verification(r: dict) -> list[str]:
    """The switches from the parent verified three ways (the input policies), against the paper."""
    st, e, pe = tx.setup(r), r["eq23"], r["paper"]["eq23"]
    horizon = st.get("horizon")
    crit = tx.criterion_at_td(r)
    out = [
        "Verification flies the child from the switch point x_p(t_d)"
        + (f" for {horizon:g} s" if tx.finite(horizon) else "")
        + f". Three ways of treating the input limits ({tx.limits_text(r)}):",
        "",
    ]
    vb = e["verified_by_policy"]
    same_parent = e["parent"] == pe["parent"]
    rows = []
    for n in e["verified"]:
        cand = e["candidates"][n]
        paper_v = pe["verified"].get(n) if same_parent else None
        rows.append(
            [
                tx.switch(e["parent"], n),
                _ok(cand[crit["key"]]),
                _ok(vb["ignore"][n]["verified"]) if n in vb.get("ignore", {}) else "–",
                _ok(vb["check"][n]["verified"]) if n in vb.get("check", {}) else "–",
                _ok(vb["saturate"][n]["verified"]) if n in vb.get("saturate", {}) else "–",
                tx.num(cand["max_real_eig"]),
                "–" if paper_v is None else tx.yes_no(paper_v),
            ]
        )
    out += [
        _table(
            [
                "switch",
                f"criterion at t_d: {crit['name']} ({crit['eq']})",
                "stable, paper's Def. 5 (`ignore`)",
                "inputs within limits (`check`, default)",
                "flown clipped (`saturate`)",
                "worst Re λ(A_G) at the samples",
                "paper",
            ],
            rows,
        ),
        "",
    ]
    if not same_parent:
        out += [
            f"The paper's switches start from {pe['parent']}, ours from {e['parent']}: the "
            "'paper' column has no verdict for a switch the paper does not make.",
            "",
        ]
    for pol in ("check", "saturate"):
        for n, v in vb.get(pol, {}).items():
            out.append(f"- `{pol}`, {tx.switch(e['parent'], n)}: {v['reason']}")
    return out


def _figures(r: dict) -> list[str]:
    out: list[str] = []
    for f in r["figures"]:
        cap = CAPTIONS.get(f)
        title = cap["title"] if cap else f
        out += [f"### {title}", "", f"![{title}]({f})", "", cap["text"](r) if cap else "", ""]
    return out[:-1]


def _differences(r: dict) -> list[str]:
    out: list[str] = []
    for title, text in DIFFERENCES:
        out += [f"**{title}.** " + (text(r) if callable(text) else text), ""]
    return out[:-1]


# ---- sections that render only when their results exist
def _sweep(r: dict) -> list[str]:
    """The trust-map sweep: the criterion (TTT, eq. 19) against the verification over many
    switches.

    Expected shape of ``results["sweep"]`` (every key optional but ``confusion``)::

        {"description": str, "n_switches": int,
         "confusion": {"tp": int, "fp": int, "fn": int, "tn": int},
         "precision": float | None, "recall": float | None,
         "pairs": [{"parent": str, "child": str, "n": int,
                    "trustable_fraction": float, "criterion_fraction": float}, ...],
         "figures": [file name, ...], "explorer": file name of the interactive explorer}

    Positive means trustable: the criterion predicts, the verification decides.
    """
    s = r["sweep"]
    c = s.get("confusion", {})
    tp, fp, fn, tn = (int(c.get(k, 0)) for k in ("tp", "fp", "fn", "tn"))
    total = tp + fp + fn + tn
    rates = criterion_rates(s)  # sweep.criterion.confusion, the one definition
    prec, rec = rates["precision"], rates["recall"]
    out = []
    if s.get("description"):
        out += [s["description"], ""]
    out += [
        f"{s.get('n_switches', total)} switches, each judged by the criterion (TTT, eq. 19) and by "
        "the verification (flown; positive = trustable).",
        "",
        _table(
            ["", "verified trustable", "verified not trustable"],
            [["criterion says yes", tp, fp], ["criterion says no", fn, tn]],
        ),
        "",
        f"Precision (of the criterion's yes, the share verified trustable): {_pct(prec)}. "
        f"Recall (of the trustable switches, the share the criterion finds): {_pct(rec)}."
        + ("" if total else " The sweep holds no switch."),
    ]
    pairs = s.get("pairs") or []
    if pairs:
        rows = [
            [
                tx.switch(p.get("parent", "?"), p.get("child", "?")),
                p.get("n", "–"),
                _pct(p.get("trustable_fraction")),
                _pct(p.get("criterion_fraction")),
            ]
            for p in pairs
        ]
        out += ["", _table(["switch", "switches", "verified trustable", "criterion says yes"], rows)]
    if s.get("explorer"):
        out += [
            "",
            f"[Interactive trust explorer]({s['explorer']}) (one offline page): pick a parent, a child "
            "and t_d to see the verified verdict over the initial conditions beside the criterion's "
            "prediction, σ of both, the confusion matrix and representative switches.",
        ]
    for f in s.get("figures") or []:
        out += ["", f"![trust map: {f}]({f})", "", _sweep_caption(f, rates)]
    return out


_AXIS_WORDS = {"V": "V", "alpha": "α", "theta": "θ", "q": "q"}


def _sweep_caption(f: str, rates: dict) -> str:
    """A caption for each of the trust map's figures (:mod:`trustuav.sweep.reporting` names them);
    the multi-panel ones link their full-size picture."""
    name = f.rsplit("/", 1)[-1]
    big = f" [Open the picture at full size]({f})."
    m = re.fullmatch(r"regions_([^_]+)_([^_]+)_td([\dp]+)\.png", name)
    if m:
        a, b = (_AXIS_WORDS.get(x, x) for x in m.group(1, 2))
        td = m.group(3).replace("p", ".")
        return (
            f"Initial conditions in the {a}–{b} plane. On the diagonal, each controller's own stability "
            f"region (it converges flown alone); off it, the verified verdict of switching row → column "
            f"at t_d = {td} s, coloured by verdict." + big
        )
    m = re.fullmatch(r"overlap_([^_]+)_([^_]+)\.png", name)
    if m:
        a, b = (_AXIS_WORDS.get(x, x) for x in m.group(1, 2))
        return (
            f"Initial conditions in the {a}–{b} plane: how many controllers converge alone from each, "
            "and how many ordered pairs are trustable at each t_d." + big
        )
    if name == "trustable_fraction.png":
        return (
            "The share of the initial conditions from which each switch is trustable, against t_d: one "
            "panel per parent, one line per child in its colour (solid: verified; dashed: the criterion "
            "says yes)."
        )
    if name == "confusion.png":
        return (
            "The criterion against the verification: the criterion that applies at t_d (precision "
            f"{tx.num(rates['precision'], '.3f')}, recall {tx.num(rates['recall'], '.3f')}), and TTT "
            "and SSTT alone."
        )
    return f"Trust map: {name}."


def _matrix(name: str, m: dict) -> list[str]:
    ns = m.get("names") or []
    sstt, ttt = m.get("sstt"), m.get("ttt_fraction")
    rows = []
    for i, p in enumerate(ns):
        cells = [f"**{p}**"]
        for j, _ in enumerate(ns):
            if i == j:
                cells.append("–")
                continue
            bits = []
            if sstt is not None:
                bits.append(f"SSTT {'✓' if sstt[i][j] else '✗'}")
            if ttt is not None:
                bits.append(f"TTT {_pct(ttt[i][j])}")
            cells.append(", ".join(bits) or "–")
        rows.append(cells)
    out = [f"**{name}** ({len(ns)} controllers; row = parent, column = child)", ""]
    out += [_table(["parent \\ child", *ns], rows)] if ns else ["(no controllers)"]
    if m.get("figure"):
        out += [
            "",
            f"![trust matrix, {name}]({m['figure']})",
            "",
            f"Trust matrix of the {name} set (row = parent, column = child): the colour and the number "
            "are the share of decision times at which the switch verifies; SSTT ✓ or ✗, whether it "
            "verifies from the parent's steady state.",
        ]
    return out


def _trust_matrices(r: dict) -> list[str]:
    """Expected shape of ``results["trust_matrices"]``: ``{set name: {"names": [...],
    "sstt": [[bool]], "ttt_fraction": [[float]], "figure": file (optional)}}``, e.g. sets
    ``"paper"`` and ``"library"``. ``sstt[i][j]``: the SSTT criterion (eq. 20) holds for parent
    ``names[i]`` → child ``names[j]``; ``ttt_fraction[i][j]``: the share of decision times at
    which TTT (eq. 19) holds."""
    out = [
        "For each ordered pair, flown and verified with the input limits enforced: SSTT, whether "
        "the switch verifies from the parent's auxiliary equilibrium (its steady state); TTT, the "
        "share of the decision times (the parent flown from the paper's x0) at which it verifies.",
    ]
    for name, m in r["trust_matrices"].items():
        if isinstance(m, dict):
            out += ["", *_matrix(name, m)]
    return out


def _frac(x, digits: int = 2) -> str:
    """A share as a percentage with enough digits for a small set (``< 0.0001 %`` rather than 0)."""
    if not tx.finite(x):
        return "n/a"
    if x == 0:
        return "0 %"
    if 100 * x < 10 ** (-4):
        return "< 0.0001 %"
    return f"{100 * x:.{digits}g} %" if 100 * x < 1 else f"{100 * x:.1f} %"


_ROA_METHOD_WORDS = {
    "quadratic": "*quadratic*, a proof (V = eᵀPe, its level proven by interval branch-and-bound on "
    "the full model, at most {budget:g} s each)",
    "sos": "*sos*, a proof (a polynomial V by SOS programming on a Taylor model, its level re-proved "
    "by interval branch-and-bound on the full model)",
    "statistical": "*statistical*, a set fitted to the basin and tested by the scenario bound (a state "
    "drawn from it fails with probability at most ε, at confidence 1 − δ)",
}


def roa_lines(roa: dict) -> list[str]:
    """The regions of attraction as Markdown lines: per set and FCM a table (method, guarantee,
    basin_fraction, box_fraction, seconds) and the V–α / θ–q picture. Expected shape of
    ``roa`` (``results["regions_of_attraction"]``)::

        {"input_policy": str, "samples": int, "budget_s": float, "methods": [str],
         "sets": {set: {fcm: {"certificates": [{"method", "guarantee", "basin_fraction",
                  "box_fraction", "samples", "failures", "epsilon", "delta", "seconds"}],
                  "missing": {method: reason}, "figure": file or None}}}}
    """
    n_fcm = sum(len(e) for e in roa["sets"].values())
    proofs = [
        (s, n, c) for s, es in roa["sets"].items() for n, e in es.items() for c in e["certificates"]
        if c["guarantee"] == "proof"
    ]  # fmt: skip
    failures = sum(int(c["failures"]) for _, _, c in proofs)
    out = [
        f"For each of the {n_fcm} FCMs, regions of attraction about its auxiliary equilibrium x_a with "
        f"the input limits enforced (input policy '{roa['input_policy']}'), measured against a modest "
        f"simulated basin of {roa['samples']:,} states drawn about x_a and flown (`trustuav roa` flies "
        "100,000 by default): "
        + "; ".join(_ROA_METHOD_WORDS[m].format(budget=roa["budget_s"]) for m in roa["methods"])
        + ". basin_fraction: the share of the basin's converging states that lie in the set; "
        "box_fraction: the set's share of the sampling box (a proof set about x_a is small: "
        "`trustuav trust --certify` uses such sets to certify switches whose flights enter them).",
        "",
        (f"{len(proofs)} proof sets were found" if len(proofs) != 1 else "1 proof set was found")
        + f"; of the basin's states that fell inside them, {failures} "
        "failed in flight"
        + (" (none contradicts a proof)." if failures == 0 else ": a proof is contradicted."),
    ]
    for set_name, entries in roa["sets"].items():
        for name, e in entries.items():
            rows = [
                [
                    c["method"],
                    c["guarantee"]
                    + (
                        f" (ε = {c['epsilon']:g}, δ = {c['delta']:g})"
                        if c["guarantee"] == "statistical" and tx.finite(c.get("epsilon"))
                        else ""
                    ),
                    _frac(c["basin_fraction"]),
                    _frac(c["box_fraction"]),
                    f"{c['seconds']:.1f}",
                ]
                for c in e["certificates"]
            ]
            out += ["", f"**{name}** ({set_name})", ""]
            if rows:
                out.append(_table(["method", "guarantee", "basin_fraction", "box_fraction", "seconds"], rows))
            for m, why in (e.get("missing") or {}).items():
                out += ["", f"No {m} certificate: {why}"]
            if e.get("figure"):
                best = max(
                    (c for c in e["certificates"] if c["guarantee"] == "proof"),
                    key=lambda c: c["basin_fraction"] or 0.0,
                    default=None,
                )
                proven = (
                    f"the proof set holds {_frac(best['basin_fraction'])} of the basin's converging states"
                    if best is not None
                    else "no proof set was found"
                )
                out += [
                    "",
                    f"![regions of attraction, {name}]({e['figure']})",
                    "",
                    f"{name}: V–α and θ–q slices through x_a (the other two states at x_a). Shaded: the "
                    "states of the slice that converge flown (the basin on the slice); lines: each "
                    f"certificate's boundary V = level on the slice; {proven}.",
                ]
    return out


def _roa(r: dict) -> list[str]:
    return roa_lines(r["regions_of_attraction"])


Section = tuple[str, Callable[[dict], str], Callable[[dict], list[str]], Callable[[dict], bool]]


def _always(r: dict) -> bool:
    return True


SECTIONS: list[Section] = [
    ("answer", lambda r: "Answer", _answer, _always),
    ("checklist", lambda r: "Checklist against the paper", _summary, _always),
    ("linear-model", lambda r: "Linear model at the paper's reference point", _linear_model, _always),
    ("controllers", lambda r: "Controllers: the poles they place", _controllers, _always),
    ("table-1", lambda r: "Auxiliary equilibria and flight control modes (Table 1)", _table1, _always),
    (
        "eq-23",
        lambda r: f"Transcription at t_d = {r['eq23']['t_d']:g} s (eq. 23) and verification",
        _eq23,
        _always,
    ),
    ("figures", lambda r: "Figures", _figures, lambda r: bool(r.get("figures"))),
    ("differences", lambda r: "What differs from the paper, and why", _differences, _always),
    (
        "sweep",
        lambda r: "Trust map: the criterion against the verification",
        _sweep,
        lambda r: bool(r.get("sweep")),
    ),
    ("trust-matrices", lambda r: "Trust matrices", _trust_matrices, lambda r: bool(r.get("trust_matrices"))),
    (
        "regions-of-attraction",
        lambda r: "Regions of attraction",
        _roa,
        lambda r: bool((r.get("regions_of_attraction") or {}).get("sets")),
    ),
]
"""(anchor, title(results), renderer(results) -> Markdown lines, present(results)), in order.
The answer and the checklist are unnumbered; the others are numbered in the order they appear."""

UNNUMBERED = ("answer", "checklist")


def _numbers(r: dict) -> dict[str, int | None]:
    """Each present section's number (None for the unnumbered ones)."""
    out, k = {}, 0
    for anchor, _, _, present in SECTIONS:
        if not present(r):
            continue
        if anchor not in UNNUMBERED:
            k += 1
        out[anchor] = None if anchor in UNNUMBERED else k
    return out


def _number(r: dict, anchor: str) -> int | None:
    """The number of section ``anchor`` in this report (None: absent or unnumbered)."""
    return _numbers(r).get(anchor)


def _outline(r: dict) -> list[tuple[str, str, Callable]]:
    nums = _numbers(r)
    out = []
    for anchor, title, render, _ in SECTIONS:
        if anchor not in nums:
            continue
        t = title(r)
        out.append((anchor, t if nums[anchor] is None else f"{nums[anchor]}. {t}", render))
    return out


def markdown_report(r: dict) -> str:
    """The report as Markdown, from ``results.json``'s content."""
    outline = _outline(r)
    wall = r.get("wall_time_s")
    out = [
        "# trustuav: the paper's case study, reproduced",
        "",
        "Ashokkumar, York & Gruber, *Trustable UAV for Higher Level Control Architectures*, "
        "Aerospace Science and Technology (2017). Every number below was computed by "
        f"trustuav {__version__} from the aircraft data file `{r['aircraft']['source']}`"
        + (f", in {wall:.1f} s." if tx.finite(wall) else ".")
        + " The paper's numbers are its printed values (signs restored); the model and the method "
        f"are in {tx.doc('transcription-and-trust')}.",
        "",
        "**Contents**",
        "",
        *[f"- [{t}](#{a})" for a, t, _ in outline],
        "",
    ]
    for anchor, t, render in outline:
        out += [f'<a id="{anchor}"></a>', "", f"## {t}", "", *render(r), ""]
    return "\n".join(out)


# --------------------------------------------------------------------------- HTML
_CSS = """
:root { --ink: #1d2430; --rule: #d0d7de; --accent: #2a6fb0; }
* { box-sizing: border-box; }
html { -webkit-text-size-adjust: 100%; }
body { font-family: system-ui, -apple-system, 'Segoe UI', Roboto, sans-serif; color: var(--ink);
       max-width: 1050px; margin: 2em auto; padding: 0 1.2em; line-height: 1.5;
       overflow-wrap: break-word; }
h1 { border-bottom: 3px solid var(--accent); padding-bottom: .3em; line-height: 1.25; }
h2 { margin-top: 2em; border-bottom: 1px solid var(--rule); padding-bottom: .2em; }
h3 { margin-top: 1.6em; }
a { color: var(--accent); }
nav.toc { background: #f6f8fa; border: 1px solid var(--rule); border-radius: 6px;
          padding: .6em 1.2em; }
nav.toc ul { margin: .3em 0; padding-left: 1.2em; }
section.answer { background: #f5f9ff; border: 1px solid #c9dbf0; border-radius: 6px;
                 padding: .2em 1.2em .6em; margin-top: 1.5em; }
section.answer h2 { margin-top: .6em; }
.table-wrap { overflow-x: auto; max-width: 100%; margin: 1em 0; -webkit-overflow-scrolling: touch; }
table { border-collapse: collapse; font-size: 0.9em; }
th, td { border: 1px solid var(--rule); padding: 4px 9px; text-align: left; vertical-align: top; }
th { background: #eef3f8; }
td.ok, td.bad { white-space: nowrap; }
tr:nth-child(even) td { background: #f8fafc; }
td.ok { color: #116329; font-weight: 600; }
td.bad { color: #b42318; font-weight: 600; background: #fff1f0 !important; }
figure { margin: 1em 0 2em; }
figure img { display: block; max-width: 100%; height: auto; border: 1px solid var(--rule);
             border-radius: 4px; }
figcaption { margin-top: .5em; font-size: .95em; }
code { background: #f3f4f6; padding: 0 .25em; border-radius: 3px; overflow-wrap: anywhere; }
@media (max-width: 600px) {
  body { margin: 1em auto; padding: 0 .7em; font-size: 15px; }
  h1 { font-size: 1.5em; }
  section.answer { padding: .1em .7em .4em; }
  table { font-size: .78em; }
  th, td { padding: 3px 4px; }
}
"""

_FIGURE = re.compile(
    r'<p>(<img alt="[^"]*" src="[^"]+" />)</p>(?:\n<p>((?:(?!<img |</p>).)*)</p>)?', flags=re.S
)
"""A picture paragraph and, unless it is another picture, the paragraph after it: its caption."""


def html_report(md: str, figure_dir: str | Path) -> str:
    """A self-contained HTML page of the Markdown report, with the PNGs embedded: a table of
    contents, the answer in a box, each figure a ``<figure>`` of one picture and its caption,
    each table in a ``<div class="table-wrap">`` that scrolls sideways where the table is wider
    than the column (the page itself never does)."""
    body = markdown.markdown(md, extensions=["tables"])
    fdir = Path(figure_dir)

    def embed(m: re.Match) -> str:
        path = fdir / m.group(1)
        if not path.is_file():
            return m.group(0)
        data = base64.b64encode(path.read_bytes()).decode("ascii")
        return f'src="data:image/png;base64,{data}"'

    # a figure: one picture, and its caption where a paragraph follows it (never a picture)
    body = _FIGURE.sub(
        lambda m: (
            f"<figure>{m.group(1)}"
            + (f"<figcaption>{m.group(2)}</figcaption>" if m.group(2) is not None else "")
            + "</figure>"
        ),
        body,
    )
    body = re.sub(r'src="([\w./-]+\.png)"', embed, body)
    body = re.sub(
        r"<table>.*?</table>", lambda m: f'<div class="table-wrap">{m.group(0)}</div>', body, flags=re.S
    )
    body = re.sub(r'<p><a id="([\w-]+)"></a></p>', r'<a id="\1"></a>', body)
    # the answer stands out: its heading to the next section's anchor, in one box
    body = re.sub(
        r'<a id="answer"></a>\n(.*?)(?=\n<a id="[\w-]+"></a>|\Z)',
        r'<section class="answer" id="answer">\n\1\n</section>',
        body,
        count=1,
        flags=re.S,
    )
    body = re.sub(
        r"<p><strong>Contents</strong></p>\n<ul>(.*?)</ul>",
        r'<nav class="toc" aria-label="Contents"><strong>Contents</strong><ul>\1</ul></nav>',
        body,
        count=1,
        flags=re.S,
    )
    body = body.replace("<td>✓ yes", '<td class="ok">✓ yes').replace("<td>✗ no", '<td class="bad">✗ no')
    title = _html.escape("trustuav: reproduction report")
    return (
        "<!DOCTYPE html>\n<html lang='en'><head><meta charset='utf-8'>"
        "<meta name='viewport' content='width=device-width, initial-scale=1'>"
        f"<title>{title}</title>"
        f"<style>{_CSS}</style></head><body>\n{body}\n</body></html>\n"
    )
