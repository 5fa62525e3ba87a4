"""The answer, first: which switches at the decision point are trustable and, for each that is
not, why; and how good the paper's criterion is over the trust map. In words (:func:`answer_lines`)
and in one picture (:func:`answer_figure`), both computed from ``results.json``'s content alone,
so they hold for any aircraft and any controllers.

The confusion counts of the trust map are read through :func:`trustuav.sweep.criterion.confusion`,
the one definition of precision and recall (also behind §7 of the report and the explorer).
"""

from __future__ import annotations

import numpy as np

from ..engine._status import Verdict
from ..sweep.criterion import confusion
from . import text as tx

__all__ = ["answer_figure", "answer_lines", "criterion_rates", "switches"]


# --------------------------------------------------------------------------- the facts
def _verdict(key: str | None, verified: bool) -> Verdict | None:
    """The verdict of a switch by its key; None for an older results.json that holds none and a
    switch that is not trustable (its reason still says why)."""
    if verified:
        return Verdict.TRUSTABLE
    try:
        return Verdict[str(key).upper()] if key else None
    except KeyError:
        return None


def switches(r: dict) -> list[dict]:
    """Every switch the run flew from a decision point, once each: eq. 23's candidates (from its
    parent), then Fig. 11's. Each: ``parent, child, t_d, verified`` (input limits as the run's
    policy), ``verdict`` (a :class:`~trustuav.engine.Verdict` or None), ``reason``,
    ``criterion`` (TTT or SSTT, the one that applies), ``says`` (its prediction), ``ignored``
    (the verdict with the input limits ignored, the paper's Definition 5; None where not flown so),
    ``worst_input`` (the input that left its limits, where one did)."""
    e = r["eq23"]
    crit = tx.criterion_at_td(r)
    ignore = e.get("verified_by_policy", {}).get("ignore", {})
    out: dict[tuple[str, str], dict] = {}
    for n, c in e.get("candidates", {}).items():
        ver = c.get("verification") or {}
        ok = bool(e.get("verified", {}).get(n, c.get("verified")))
        out[(e["parent"], n)] = {
            "parent": e["parent"],
            "child": n,
            "t_d": e["t_d"],
            "verified": ok,
            "verdict": _verdict(ver.get("verdict"), ok),
            "reason": e.get("reasons", {}).get(n, c.get("reason", "")),
            "criterion": crit["name"],
            "says": bool(c.get(crit["key"])),
            "ignored": ignore.get(n, {}).get("verified"),
            "worst_input": None if ver.get("inputs_within_limits", True) else ver.get("worst_input"),
        }
    f = r.get("fig11")
    if f and (f["parent"], f["child"]) not in out:
        ok = bool(f["verified"])
        out[(f["parent"], f["child"])] = {
            "parent": f["parent"],
            "child": f["child"],
            "t_d": f["t_d"],
            "verified": ok,
            "verdict": _verdict(f.get("verdict"), ok),
            "reason": f.get("reason", ""),
            "criterion": "TTT",
            "says": bool(f["ttt"]),
            "ignored": None,
            "worst_input": None,
        }
    return list(out.values())


def criterion_rates(sweep: dict | None) -> dict | None:
    """Precision, recall and accuracy of the criterion over the trust map, from its confusion
    counts by :func:`~trustuav.sweep.criterion.confusion`; ``"base"``: the share of its
    switches that are trustable (the precision of a criterion that says yes to every switch).
    None without a trust map."""
    if not sweep:
        return None
    c = sweep.get("confusion") or {}
    tp, fp, fn, tn = (int(c.get(k, 0)) for k in ("tp", "fp", "fn", "tn"))
    predicted = np.repeat([True, True, False, False], [tp, fp, fn, tn])
    verified = np.repeat([True, False, True, False], [tp, fp, fn, tn])
    out = confusion(predicted, verified)
    out["base"] = confusion(np.ones_like(verified), verified)["precision"]
    out["n"] = tp + fp + fn + tn
    return out


# --------------------------------------------------------------------------- the words
def names_of(items) -> str:
    return tx.names(list(items))


def _sw(s: dict, t_d) -> str:
    at = "" if s["t_d"] == t_d else f" (at t_d = {s['t_d']:g} s)"
    return f"{tx.switch(s['parent'], s['child'])}{at}"


def _why(s: dict) -> str:
    label = s["verdict"].label if s["verdict"] is not None else "not trustable"
    reason = s["reason"] or ""
    return label if not reason or reason == label else f"{label}: {reason}"


def _limits_of(r: dict, inputs) -> str:
    lims = tx.setup(r).get("input_limits") or {}
    named = [tx.limit_text(n, *lims[n]) for n in dict.fromkeys(inputs) if n in lims]
    return tx.names(named, empty="the input limits")


def _paper_sentence(r: dict, sw: list[dict]) -> str | None:
    """The paper's own verdicts on the same switches, and what makes ours differ."""
    e, pe = r["eq23"], r["paper"]["eq23"]
    pv = pe.get("verified") or {}
    if not pv:
        return None
    if pe["parent"] != e["parent"]:
        return (
            f"The paper's switches ({names_of(tx.switch(pe['parent'], n) for n in pv)}) start from its "
            f"parent {pe['parent']}, ours from {e['parent']}: they are not the same switches (§4)."
        )
    ours = {s["child"]: s for s in sw if s["parent"] == e["parent"]}
    common = [n for n in pv if n in ours]
    same = [n for n in common if bool(pv[n]) == ours[n]["verified"]]
    limits_only = [n for n in common if pv[n] and not ours[n]["verified"] and ours[n]["ignored"]]
    other = [n for n in common if n not in same and n not in limits_only]
    sws = lambda ns: names_of(tx.switch(e["parent"], n) for n in ns)  # noqa: E731
    by_word: dict[bool, list[str]] = {}
    for n in pv:
        by_word.setdefault(bool(pv[n]), []).append(n)
    said = "; ".join(f"{sws(ns)} {tx.trust_word(w)}" for w, ns in by_word.items())
    out = [f"The paper reports {said}"]
    if limits_only:
        inputs = [ours[n]["worst_input"] for n in limits_only if ours[n]["worst_input"]]
        enforced = f"not once {_limits_of(r, inputs)} is enforced"
        if sorted(limits_only) == sorted(by_word.get(True, [])) and len(by_word) == 1:
            they = "it is" if len(limits_only) == 1 else "they are"
            out[0] += f": so {they} here by its own Definition 5 (the input limits ignored), but {enforced}."
        else:
            out[0] += "."
            verb = "is" if len(limits_only) == 1 else "are"
            out.append(
                f"{sws(limits_only)} {verb} trustable here by the paper's Definition 5 (the input limits "
                f"ignored), but {enforced}."
            )
    else:
        out[0] += "."
    if same:
        out.append(f"Here too for {sws(same)}.")
    for n in other:
        ign = ours[n]["ignored"]
        even = "" if ign is None else f", and {tx.trust_word(ign)} with the input limits ignored"
        out.append(f"{tx.switch(e['parent'], n)} is {tx.trust_word(ours[n]['verified'])} here{even}.")
    return " ".join(out)


def _criterion_sentence(sw: list[dict], t_d) -> str:
    out = []
    by_crit: dict[str, list[dict]] = {}
    for s in sw:
        by_crit.setdefault(s["criterion"], []).append(s)
    for crit, ss in by_crit.items():
        eq = "eq. 20" if crit == "SSTT" else "eq. 19"
        yes = [_sw(s, t_d) for s in ss if s["says"]]
        no = [_sw(s, t_d) for s in ss if not s["says"]]
        right = sum(s["says"] == s["verified"] for s in ss)
        parts = []
        if yes:
            parts.append(f"trustable for {names_of(yes)}")
        if no:
            parts.append(f"not trustable for {names_of(no)}")
        score = (
            f"right about {'none' if right == 0 else right} of {'these' if len(ss) > 1 else 'this'} "
            f"{len(ss)} switch{'es' if len(ss) != 1 else ''}"
            if right < len(ss)
            else f"right about {'every one' if len(ss) > 1 else 'it'}"
        )
        out.append(f"The paper's criterion at t_d ({crit}, {eq}) says {' and '.join(parts)}: it is {score}.")
    return " ".join(out)


def _trust_map_sentence(r: dict, ref: str) -> str:
    s = r.get("sweep")
    rates = criterion_rates(s)
    if rates is None:
        return (
            "This run computed no trust map (many initial conditions and decision times), so the "
            "criterion is judged at the decision point only."
        )
    if not rates["n"]:
        return "The trust map holds no switch, so it says nothing about the criterion."
    summ = s.get("summary") or {}
    what = (
        f"{summ['n_samples']} initial conditions × {summ['n_t_d']} decision times × "
        f"{summ['n_pairs']} ordered pairs, less those whose parent left the envelope before t_d"
        if all(k in summ for k in ("n_samples", "n_t_d", "n_pairs"))
        else ""
    )
    about = "; ".join(x for x in (ref, what) if x)
    p, rec, base = rates["precision"], rates["recall"], rates["base"]
    out = [f"Over the trust map's {rates['n']} switches" + (f" ({about})" if about else "") + ":"]
    if p is None:
        out.append("the criterion never says trustable.")
    else:
        out.append(
            f"when the criterion says trustable it is right {100 * p:.1f} % of the time (precision {p:.2f})"
        )
    if rec is None:
        out[-1] += "; no switch is trustable."
    else:
        out[-1] += f"; of the switches that are trustable it finds {100 * rec:.1f} % (recall {rec:.2f})."
    if p is not None and base is not None:
        rel = (
            "about as often as"
            if abs(p - base) < 0.005
            else "less often than"
            if p < base
            else "more often than"
        )
        out.append(
            f"{100 * base:.1f} % of these switches are trustable, so its yes is right {rel} a random "
            "yes would be."
        )
    return " ".join(out)


def answer_lines(r: dict, section_number=None) -> list[str]:
    """The answer in plain words, as Markdown lines: the switches at t_d by verdict (why not, for
    each that is not), the paper's verdicts beside ours, the criterion at t_d and over the trust
    map. ``section_number(anchor)`` gives the number of a section (§ references)."""
    e = r["eq23"]
    t_d = e["t_d"]
    sw = switches(r)
    ok = [s for s in sw if s["verified"]]
    bad = [s for s in sw if not s["verified"]]
    policy = tx.setup(r).get("input_policy", e.get("input_policy", "check"))
    limits = (
        f"with the input limits enforced ({tx.limits_text(r)})"
        if policy == "check"
        else f"under the input policy `{policy}` ({tx.limits_text(r)})"
    )
    verdicts = sorted({s["verdict"].label for s in bad if s["verdict"] is not None})
    why = f" ({', '.join(verdicts)})" if verdicts else ""
    if not sw:
        short = f"**In short:** no switch was flown at t_d = {t_d:g} s."
    elif not bad:
        every = names_of(_sw(s, t_d) for s in ok)
        short = f"**In short:** every switch flown at t_d = {t_d:g} s is trustable: {every}."
    elif not ok:
        none = names_of(_sw(s, t_d) for s in bad)
        short = f"**In short:** no switch flown at t_d = {t_d:g} s is trustable: {none}{why}."
    else:
        short = (
            f"**In short:** at t_d = {t_d:g} s, {names_of(_sw(s, t_d) for s in ok)} "
            f"{'is' if len(ok) == 1 else 'are'} trustable; {names_of(_sw(s, t_d) for s in bad)} "
            f"{'is' if len(bad) == 1 else 'are'} not{why}."
        )
    rates = criterion_rates(r.get("sweep"))
    if rates and rates["n"] and rates["precision"] is not None and rates["recall"] is not None:
        short += (
            f" Over the trust map the paper's criterion has precision {rates['precision']:.2f} and "
            f"recall {rates['recall']:.2f}."
        )
    lines = [
        short,
        "",
        f"Each switch is flown from the decision point (the parent from the paper's x0 to t_d, the "
        f"child from there on) {limits}:",
        "",
        f"- **Trustable:** {names_of(_sw(s, t_d) for s in ok) if ok else 'none'}.",
    ]
    if bad:
        lines.append("- **Not trustable:**")
        lines += [f"    - {_sw(s, t_d)}: {_why(s)}." for s in bad]
    paper = _paper_sentence(r, sw)
    if paper:
        lines.append(f"- {paper}")
    if sw:
        lines.append(f"- {_criterion_sentence(sw, t_d)}")
    k = section_number("sweep") if section_number else None
    lines.append(f"- {_trust_map_sentence(r, f'§{k}' if k else '')}")
    return lines


def answer_caption(r: dict) -> str:
    """The caption of :func:`answer_figure`."""
    t_d = r["eq23"]["t_d"]
    crit = {s["criterion"] for s in switches(r)}
    out = (
        f"Top: each switch flown at t_d = {t_d:g} s (row = parent, column = child), coloured by its "
        f"verdict and labelled with it; below the verdict, what the criterion ({tx.names(sorted(crit))}) "
        "predicted, and whether that is right."
    )
    rates = criterion_rates(r.get("sweep"))
    if rates and rates["n"]:
        out += (
            " Bottom: the criterion over the trust map: precision, recall and, dashed, the share of "
            "the switches that are trustable (what a yes said at random would score)."
        )
    return out + " FCM names are in their colours of every figure."


# --------------------------------------------------------------------------- the picture
def answer_figure(r: dict):
    """One picture of the answer: the switches at t_d as a parent × child grid coloured by verdict
    (the criterion's prediction in each cell) and, where a trust map was computed, the criterion's
    precision and recall over it against the share of trustable switches."""
    import matplotlib.pyplot as plt
    from matplotlib.colors import to_rgb

    from ..analysis.figures import _WIDTH, FS, SMALL, TICK, _order, fcm_colour
    from ..sweep.explorer import VERDICT_COLOURS

    sw = switches(r)
    t_d = r["eq23"]["t_d"]
    parents = _order({s["parent"] for s in sw})
    children = _order({s["child"] for s in sw})
    rates = criterion_rates(r.get("sweep"))
    has_map = bool(rates and rates["n"])
    heights = [1.2 + 0.95 * max(1, len(parents))] + ([2.0] if has_map else [])
    fig = plt.figure(figsize=(_WIDTH, sum(heights) + 0.5), layout="constrained")
    axs = fig.subplots(len(heights), 1, height_ratios=heights, squeeze=False)[:, 0]
    ax = axs[0]
    cell = {(s["parent"], s["child"]): s for s in sw}
    for i, p in enumerate(parents):
        for j, c in enumerate(children):
            s = cell.get((p, c))
            if s is None:
                ax.add_patch(plt.Rectangle((j - 0.5, i - 0.5), 1, 1, color="#f4f4f4"))
                ax.text(j, i, "—", ha="center", va="center", color="0.5", fontsize=SMALL)
                continue
            v = s["verdict"]
            colour = VERDICT_COLOURS[v] if v is not None else "#999999"
            ax.add_patch(plt.Rectangle((j - 0.5, i - 0.5), 1, 1, color=colour, ec="white", lw=2))
            ink = "white" if sum(to_rgb(colour)) < 1.9 else "black"
            word = v.label if v is not None else tx.trust_word(s["verified"])
            mark = "right" if s["says"] == s["verified"] else "wrong"
            ax.text(j, i - 0.12, word, ha="center", va="center", color=ink, fontsize=FS, weight="bold")
            sep = "\n" if len(children) > 3 else " "  # narrow cells: two lines
            said = f"{s['criterion']} says{sep}{tx.yes_no(s['says'])}: {mark}"
            ax.text(j, i + 0.22, said, ha="center", va="center", color=ink, fontsize=SMALL)
    ax.set_xlim(-0.5, len(children) - 0.5)
    ax.set_ylim(len(parents) - 0.5, -0.5)
    ax.set_xticks(range(len(children)), [f"→ {c}" for c in children])
    ax.set_yticks(range(len(parents)), parents)
    ax.xaxis.tick_top()
    for lab, n in [*zip(ax.get_xticklabels(), children), *zip(ax.get_yticklabels(), parents)]:
        lab.set_color(fcm_colour(n))
        lab.set_fontweight("bold")
    ax.tick_params(length=0, labelsize=FS)
    for side in ax.spines.values():
        side.set_visible(False)
    ax.set_title(f"Switches at t_d = {t_d:g} s: verdict, and the criterion's prediction", fontsize=FS)
    if has_map:
        ax = axs[1]
        bars = [("precision", rates["precision"]), ("recall", rates["recall"])]
        ys = np.arange(len(bars))
        vals = [np.nan if v is None else v for _, v in bars]
        ax.barh(ys, vals, color=["#4c72b0", "#8172b2"], height=0.6)
        for y, v in zip(ys, vals):
            if np.isfinite(v):
                inside = v >= 0.2
                ax.text(
                    v - 0.02 if inside else v + 0.02, y, f"{v:.2f}", va="center",
                    ha="right" if inside else "left", fontsize=FS, color="white" if inside else "black",
                    weight="bold",
                )  # fmt: skip
        if rates["base"] is not None:
            ax.axvline(rates["base"], color="0.2", ls="--", lw=1.4)
            ax.set_xlabel(
                f"dashed: the share of the switches that are trustable, {rates['base']:.2f}\n"
                "(the precision of a yes said at random)",
                fontsize=SMALL,
            )
        ax.set_yticks(ys, [b for b, _ in bars])
        ax.set_ylim(len(bars) - 0.4, -0.6)
        ax.set_xlim(0, 1)
        ax.tick_params(labelsize=TICK)
        ax.grid(axis="x", alpha=0.3)
        ax.set_title(f"The paper's criterion over the trust map ({rates['n']} switches)", fontsize=FS)
    return fig
