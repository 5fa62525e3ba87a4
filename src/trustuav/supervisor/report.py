"""What a flown mission writes: the event log, the trajectory, two pictures and one page.

``events.jsonl``    one JSON object a line: every instruction, check, switch, deferral and
                    rejection (keys ``t, kind, state, from, to, verified, reason`` always; a
                    ``check`` and a ``switch`` ``certified`` too; a ``switch`` also carries
                    ``gain`` and ``reference`` ``{"x", "u"}``)
``trajectory.csv``  t, states, applied inputs, X, h, active FCM
``flight_path.png`` altitude against downrange, coloured by the active FCM, decisions marked
``controls.png``    C_T and δe against time (the paper's Figs. 11 and 12)
``mission.html``    one self-contained page: the summary, whether each instruction was met, both
                    pictures, the event table
``summary.json``    the summary's numbers, with ``instruction_outcomes`` (one per instruction,
                    :func:`~trustuav.supervisor.outcomes.instruction_outcomes`)
"""

from __future__ import annotations

import base64
import html
import io
import json
from pathlib import Path

import numpy as np

from .._numerics import json_safe
from .outcomes import instruction_outcomes, outcome_cells

__all__ = ["OUTPUT_FILES", "summary", "write_outputs"]

OUTPUT_FILES = (
    "events.jsonl",
    "trajectory.csv",
    "flight_path.png",
    "controls.png",
    "mission.html",
    "summary.json",
)

_KIND_COLOUR = {
    "instruction": "#1f4e79",
    "check": "#555",
    "switch": "#1a7f37",
    "defer": "#b35900",
    "reject": "#b00020",
}


def _colours(names):
    """Each FCM's colour: the one it has in every figure and page (the reproduction report's too)."""
    from ..analysis.figures import fcm_colour

    return {n: fcm_colour(n) for n in names}


def _order(result):
    return list(dict.fromkeys(result.active))


def _runs(active):
    out, start = [], 0
    for i in range(1, len(active) + 1):
        if i == len(active) or active[i] != active[start]:
            out.append((active[start], slice(start, i)))
            start = i
    return out


def summary(result) -> dict:
    """The mission in numbers and in words, computed from the events; whether each instruction
    was met, from the trajectory (:func:`~trustuav.supervisor.outcomes.instruction_outcomes`)."""
    ev = result.events
    fc = result.mission.fcms
    ins = [e for e in ev if e["kind"] == "instruction" and e.get("source") == "planner"]
    own = [e for e in ev if e["kind"] == "instruction" and e.get("source") == "supervisor"]
    sw = [e for e in ev if e["kind"] == "switch"]
    deferred = [e for e in ev if e["kind"] == "defer"]
    rejected = [e for e in ev if e["kind"] == "reject"]
    checks = [e for e in ev if e["kind"] == "check"]
    h = result.position[:, 1]
    words = []
    m = result.mission

    def mode(n):  # the mode once when it is the FCM's name ("hold", not "hold hold"); no "-0.0000"
        g = f"{fc[n].gamma:+.4f}".replace("-0.0000", "+0.0000")
        return (n if n == fc[n].mode else f"{n} {fc[n].mode}") + f" γ = {g}"

    modes = ", ".join(mode(n) for n in fc)
    n_var = m.fcms.variants.count
    words.append(
        f"Mission '{m.name}': {len(fc)} FCMs ({modes}), "
        f"starting on {m.spec.initial_fcm} at h = {result.position[0, 1]:.1f} m; {n_var} aircraft "
        f"variant{'s' if m.fcms.variants.count > 1 else ''} in each verification."
    )
    sent = f"The planner sent {len(ins)} instruction{'s' if len(ins) != 1 else ''}"
    if own:
        sent += (
            f" and the supervisor raised {len(own)} decision point{'s' if len(own) != 1 else ''} of its own"
        )
    sent += f"; it ran {len(checks)} check{'s' if len(checks) != 1 else ''} and switched {len(sw)} time"
    sent += "s" if len(sw) != 1 else ""
    if sw:
        sent += ": " + ", ".join(f"{e['from']} → {e['to']} at {e['t']:.4g} s" for e in sw)
        sent += ". Every switch was verified from the state it happened in before it happened"
        sent += "." if n_var == 1 else f", {m.fcms.variants.guarantee().text}."
        cert = [e for e in sw if e.get("certified")]
        if cert:
            free = sum(1 for e in cert if str(e["reason"]).startswith("certified:"))
            sent += (
                f" {len(cert)} of the {len(sw)} switch{'es were' if len(sw) != 1 else ' was'} certified by "
                f"a proof certificate (convergence for all time, a proof)"
                + (f", {free} of them without a flight" if free else "")
                + "."
            )
    else:
        sent += f": the UAV stayed on {m.spec.initial_fcm} throughout."
    words.append(sent)
    if deferred:
        words.append(
            f"{len(deferred)} instruction{'s were' if len(deferred) != 1 else ' was'} deferred: "
            + "; ".join(f"instruction {e.get('id')} at {e['t']:.4g} s" for e in deferred)
            + "."
        )
    for e in rejected:
        words.append(f"Rejected at {e['t']:.4g} s (instruction {e.get('id', '?')}): {e['reason']}")
    if not rejected and not deferred:
        words.append("No instruction was deferred or rejected.")
    outcomes = instruction_outcomes(result)
    if outcomes:
        met = [o for o in outcomes if o.met]
        line = f"Met, as flown: {len(met)} of {len(outcomes)} instruction{'s' if len(outcomes) != 1 else ''}"
        missed = [o for o in outcomes if not o.met]
        if missed:
            line += "; not met: " + "; ".join(
                f"#{o.index} {o.instruction}"
                + ("" if o.error is None else f" (error {o.error:+.3g} {o.unit})")
                + (f", {o.hold}" if o.hold else "")
                for o in missed
            )
        words.append(line + ".")
    words.append(
        f"The flight {'ended' if result.completed else 'stopped'} at t = {result.time[-1]:.4g} s on "
        f"{result.active[-1]} at h = {h[-1]:.2f} m (from {h.min():.2f} to {h.max():.2f} m over the mission)"
        + ("" if result.completed else f": {result.message}")
        + "."
    )
    viol = result.mission.aircraft.input_violation(result.commands)
    lo, hi = result.mission.fcms.u_lower, result.mission.fcms.u_upper
    viol = np.clip(lo - result.commands, 0, None) + np.clip(result.commands - hi, 0, None)
    worst = float(viol.max()) if viol.size else 0.0
    words.append(
        "The commands stayed within the limits throughout."
        if worst == 0
        else f"The commands left the limits by up to {worst:.3g}"
        + (" (clipped: input policy 'saturate')." if result.supervisor.saturate else ".")
    )
    return {
        "mission": m.name,
        "completed": result.completed,
        "message": result.message,
        "t_end": float(result.time[-1]),
        "instructions": len(ins),
        "supervisor_decisions": len(own),
        "checks": len(checks),
        "switches": [
            {"t": e["t"], "from": e["from"], "to": e["to"], "certified": bool(e.get("certified"))} for e in sw
        ],
        "certified_switches": sum(bool(e.get("certified")) for e in sw),
        "deferred": [{"t": e["t"], "id": e.get("id"), "reason": e["reason"]} for e in deferred],
        "rejected": [{"t": e["t"], "id": e.get("id"), "reason": e["reason"]} for e in rejected],
        "altitude": {"start": float(h[0]), "end": float(h[-1]), "min": float(h.min()), "max": float(h.max())},
        "worst_input_violation": worst,
        "final_fcm": result.active[-1],
        "variants": m.fcms.variants.count,
        "guarantee": m.fcms.variants.guarantee().to_dict() if n_var > 1 else None,
        "fcms": fc.to_dict(),
        "hold": {"fcm": fc.hold, "note": fc.hold_note},
        "text": words,
        "instruction_outcomes": [o.to_dict() for o in outcomes],
        "instructions_met": sum(o.met for o in outcomes),
    }


def _outcomes(events) -> list[tuple]:
    """Per planner instruction: (number, t, text, outcome words, colour)."""
    out = []
    by_id: dict = {}
    for e in events:
        if e["kind"] == "instruction" and e.get("source") == "planner":
            by_id[e.get("id")] = len(out)
            txt = e["reason"].split(" from the planner")[0].strip("'")
            out.append([len(out) + 1, e["t"], txt, [], "#1f4e79"])
    for e in events:
        i = by_id.get(e.get("id"))
        if i is None:
            continue
        if e["kind"] == "switch":
            out[i][3].append(f"{e['from']} → {e['to']} at {e['t']:.4g} s")
        elif e["kind"] == "check" and e["verified"] and e["to"] == e["from"]:
            out[i][3].append(f"already on {e['to']}")
        elif e["kind"] == "defer":
            out[i][3].append(f"deferred at {e['t']:.4g} s")
            out[i][4] = "#b35900"
        elif e["kind"] == "reject":
            out[i][3].append(f"REJECTED at {e['t']:.4g} s: {e['reason'].split(': ', 1)[-1][:90]}")
            out[i][4] = "#b00020"
    return [tuple(o) for o in out]


def flight_path_figure(result):
    import matplotlib.pyplot as plt
    from matplotlib.lines import Line2D

    names = list(result.mission.fcms)
    col = _colours(names)
    ev = result.events
    outcomes = _outcomes(ev)
    n_lines = max(len(outcomes), 1)
    fig = plt.figure(figsize=(11, 5.0 + 0.24 * n_lines), layout="constrained")
    ax, tx = fig.subplots(2, 1, height_ratios=[5.0, 0.24 * n_lines + 0.2])
    X, h = result.position[:, 0], result.position[:, 1]
    seen = set()
    for n, sl in _runs(result.active):
        m = result.mission.fcms[n]
        lab = None if n in seen else f"{n} ({m.mode}, γ = {m.gamma:+.4f})"
        seen.add(n)
        ax.plot(X[sl], h[sl], color=col[n], lw=2.2, label=lab)
    y_span = max(h.max() - h.min(), 1.0)
    k = 0
    for e in ev:
        if e.get("position") is None:
            continue
        px, ph = e["position"]
        kind = e["kind"]
        if kind == "instruction" and e.get("source") == "planner":
            k += 1
            ax.plot(px, ph, "v", color="#1f4e79", ms=9, zorder=5)
            ax.annotate(
                f"#{k}",
                (px, ph),
                xytext=(-4, 9),
                textcoords="offset points",
                fontsize=9,
                color="#1f4e79",
                fontweight="bold",
                ha="center",
            )
        elif kind == "instruction":
            ax.plot(px, ph, "d", color="#1f4e79", ms=6, zorder=5)
        elif kind == "switch":
            ax.plot(px, ph, "o", mfc="white", mec=col.get(e["to"], "k"), mew=2, ms=8, zorder=6)
        elif kind == "defer":
            ax.plot(px, ph, "s", color="#b35900", ms=9, zorder=6)
            ax.annotate(
                "deferred",
                (px, ph),
                xytext=(6, -16),
                textcoords="offset points",
                fontsize=8,
                color="#b35900",
                fontweight="bold",
            )
        elif kind == "reject" and e.get("id") is not None:
            ax.plot(px, ph, "X", color="#b00020", ms=11, zorder=7)
            ax.annotate(
                "rejected",
                (px, ph),
                xytext=(6, -28),
                textcoords="offset points",
                fontsize=8,
                color="#b00020",
                fontweight="bold",
            )
    handles, _ = ax.get_legend_handles_labels()
    handles += [
        Line2D([], [], ls="", marker="v", color="#1f4e79", label="planner's instruction #k"),
        Line2D([], [], ls="", marker="d", color="#1f4e79", label="supervisor's own decision point"),
        Line2D([], [], ls="", marker="o", mfc="white", mec="k", mew=2, label="verified switch"),
    ]
    if any(e["kind"] == "defer" for e in ev):
        handles.append(Line2D([], [], ls="", marker="s", color="#b35900", label="deferred"))
    if any(e["kind"] == "reject" and e.get("id") is not None for e in ev):
        handles.append(Line2D([], [], ls="", marker="X", color="#b00020", label="rejected"))
    ax.legend(handles=handles, fontsize=8, loc="best", framealpha=0.9)
    ax.set_ylim(h.min() - 0.12 * y_span, h.max() + 0.25 * y_span)
    ax.set_xlabel("downrange X (m)")
    ax.set_ylabel("altitude h (m)")
    ax.grid(alpha=0.3)
    ax.set_title(f"{result.mission.name}: flight path, coloured by the active FCM")
    tx.axis("off")
    for i, (num, t, txt, res, c) in enumerate(outcomes):
        line = f"#{num}  {t:.4g} s  {txt}:  " + ("; ".join(res) if res else "no decision yet")
        tx.text(
            0.0,
            1.0 - (i + 0.5) / n_lines,
            line[:160],
            transform=tx.transAxes,
            fontsize=8.5,
            color=c,
            va="center",
            family="DejaVu Sans",
        )
    return fig


def controls_figure(result):
    import matplotlib.pyplot as plt

    names = list(result.mission.fcms)
    col = _colours(names)
    fig, axs = plt.subplots(2, 1, figsize=(11, 6.4), sharex=True, layout="constrained")
    t = result.time
    lo, hi = result.mission.fcms.u_lower, result.mission.fcms.u_upper
    ac = getattr(result.mission, "aircraft", None)
    sym = ("C_T", "δe") if ac is None else ac.input_symbols
    series = [
        (result.commands[:, 0], sym[0], 1.0, 0, 0.004),
        (
            np.degrees(result.commands[:, 1]),
            f"{sym[1]} (deg)",
            180 / np.pi,
            1,
            0.5,
        ),
    ]
    seen = set()
    for ax, (y, lab, scale, j, floor) in zip(axs, series):
        for n, sl in _runs(result.active):
            ax.plot(t[sl], y[sl], color=col[n], lw=1.8, label=None if (n, j) in seen else n)
            seen.add((n, j))
        for b in (lo[j], hi[j]):
            span = max(y.max() - y.min(), 1e-9)
            if np.isfinite(b) and y.min() - 1.5 * span <= b * scale <= y.max() + 1.5 * span:
                ax.axhline(b * scale, color="#b00020", ls="--", lw=1)
                ax.annotate(
                    "limit",
                    (t[0], b * scale),
                    xytext=(2, 2),
                    textcoords="offset points",
                    fontsize=7,
                    color="#b00020",
                )
        off = [
            f"{b * scale:g}"
            for b in (lo[j], hi[j])
            if np.isfinite(b)
            and not (
                y.min() - 1.5 * max(y.max() - y.min(), 1e-9)
                <= b * scale
                <= y.max() + 1.5 * max(y.max() - y.min(), 1e-9)
            )
        ]
        ax.set_ylabel(lab + (f"\n(limit {', '.join(off)} off scale)" if off else ""))
        pad = max(0.1 * (y.max() - y.min()), floor)
        shown = [b * scale for b in (lo[j], hi[j]) if np.isfinite(b) and f"{b * scale:g}" not in off]
        ax.set_ylim(min([y.min() - pad, *shown]) - 0.1 * pad, max([y.max() + pad, *shown]) + 0.1 * pad)
        ax.ticklabel_format(axis="y", useOffset=False)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8, loc="upper right")
    pending = {}
    for e in result.events:
        if e["kind"] == "switch":
            for ax in axs:
                ax.axvline(e["t"], color="0.5", ls=":", lw=1)
        elif e["kind"] == "defer":
            pending[e.get("id")] = e["t"]
        elif e["kind"] in ("reject", "switch") and e.get("id") in pending:
            t0 = pending.pop(e.get("id"))
            for ax in axs:
                ax.axvspan(t0, e["t"], color="#b35900", alpha=0.12, lw=0)
            if e["kind"] == "reject":
                axs[0].annotate(
                    "rejected",
                    (e["t"], axs[0].get_ylim()[1]),
                    xytext=(2, -12),
                    textcoords="offset points",
                    fontsize=8,
                    color="#b00020",
                    fontweight="bold",
                )
    for t0 in pending.values():
        for ax in axs:
            ax.axvspan(t0, t[-1], color="#b35900", alpha=0.12, lw=0)
    axs[-1].set_xlabel("t (s)")
    fig.suptitle(
        f"{result.mission.name}: control transcription (dotted: verified switches; shaded: deferred)"
    )
    return fig


def _png(fig) -> bytes:
    import matplotlib.pyplot as plt

    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110)
    plt.close(fig)
    return buf.getvalue()


_CSS = """
body{font-family:system-ui,-apple-system,Segoe UI,Roboto,sans-serif;margin:0;padding:0 1rem 2rem;
color:#1b1b1b;
line-height:1.45;max-width:1300px;margin:auto}
h1{font-size:1.5rem;margin:1rem 0 .3rem}h2{font-size:1.15rem;margin:1.4rem 0 .5rem}
.sub{color:#555;margin:0 0 1rem}
.summary{background:#f4f7fb;border-left:4px solid #1f4e79;padding:.6rem 1rem;border-radius:4px}
.summary p{margin:.35rem 0}
img{width:100%;height:auto;border:1px solid #ddd;border-radius:4px;background:#fff}
.wrap{overflow-x:auto;-webkit-overflow-scrolling:touch;border:1px solid #ddd;border-radius:4px}
table{border-collapse:collapse;width:100%;font-size:.85rem}
th,td{padding:.35rem .5rem;border-bottom:1px solid #eee;text-align:left;vertical-align:top}
th{background:#fafafa;position:sticky;top:0}
td.reason{min-width:18rem;max-width:48rem}
.k{font-weight:600;white-space:nowrap}
.yes{color:#1a7f37;font-weight:600}.no{color:#b00020;font-weight:600}
@media (max-width:600px){body{padding:0 .5rem 1rem}h1{font-size:1.2rem}
.wrap{overflow-x:visible;border:0}table,tbody,tr,td{display:block;width:auto}thead{display:none}
tr{border:1px solid #ddd;border-radius:4px;margin:0 0 .5rem;padding:.3rem .4rem}
td{border:0;padding:.1rem 0;min-width:0}td.reason{min-width:0;max-width:none}
td[data-label]:before{content:attr(data-label) ": ";color:#777;font-weight:400}
td.empty{display:none}}
"""


def mission_html(result, summ: dict, png_path: bytes, png_controls: bytes) -> str:
    e = html.escape
    rows = []
    for ev in result.events:
        v = ev["verified"]
        vtxt = "" if v is None else ('<span class="yes">yes</span>' if v else '<span class="no">no</span>')
        cz = ev.get("certified")
        ctxt = "" if cz is None else ('<span class="yes">yes</span>' if cz else "no")
        col = _KIND_COLOUR.get(ev["kind"], "#333")
        h = ev["position"][1] if ev.get("position") else None
        cells = [
            ("t (s)", f"{ev['t']:.4g}", ""),
            ("kind", f"<span style='color:{col}'>{e(ev['kind'])}</span>", "k"),
            ("#", e(str(ev.get("id", ""))), ""),
            ("from", e(str(ev["from"])), ""),
            ("to", e(str(ev["to"] or "")), ""),
            ("verified", vtxt, ""),
            ("certified", ctxt, ""),
            ("h (m)", "" if h is None else f"{h:.2f}", ""),
            ("reason", e(ev["reason"]), "reason"),
        ]
        tds = "".join(
            f"<td data-label='{lab}' class='{cls}{'' if val else ' empty'}'>{val}</td>"
            for lab, val, cls in cells
        )
        rows.append(f"<tr>{tds}</tr>")
    met_rows = []
    for o in summ.get("instruction_outcomes", []):
        c = outcome_cells(o)
        c["met"] = f'<span class="{"yes" if o["met"] else "no"}">{c["met"]}</span>'
        tds = "".join(
            f"<td data-label='{lab}' class='{'reason' if lab == 'reason' else ''}{'' if val else ' empty'}'>"
            f"{val if lab == 'met' else e(val)}</td>"
            for lab, val in c.items()
        )
        met_rows.append(f"<tr>{tds}</tr>")
    met_table = (
        '<h2>Instructions: met or not, as flown</h2>\n<div class="wrap"><table><thead><tr>'
        + "".join(f"<th>{e(k)}</th>" for k in outcome_cells(summ["instruction_outcomes"][0]))
        + "</tr></thead><tbody>\n"
        + "".join(met_rows)
        + "\n</tbody></table></div>"
        if met_rows
        else ""
    )
    b64 = lambda b: base64.b64encode(b).decode("ascii")  # noqa: E731
    paras = "".join(f"<p>{e(p)}</p>" for p in summ["text"])
    m = result.mission
    return f"""<!doctype html>
<html lang="en"><head><meta charset="utf-8">
<meta name="viewport" content="width=device-width, initial-scale=1">
<title>trustuav mission: {e(m.name)}</title><style>{_CSS}</style></head><body>
<h1>Mission {e(m.name)}</h1>
<p class="sub">{e(m.spec.description)} — {e(m.source)}</p>
<div class="summary">{paras}</div>
{met_table}
<h2>Flight path</h2>
<img alt="altitude against downrange, coloured by the active FCM" src="data:image/png;base64,{b64(png_path)}">
<h2>Controls</h2>
<img alt="thrust coefficient and elevator against time" src="data:image/png;base64,{b64(png_controls)}">
<h2>Event timeline</h2>
<div class="wrap"><table><thead><tr><th>t (s)</th><th>kind</th><th>#</th><th>from</th><th>to</th>
<th>verified</th><th>certified</th><th>h (m)</th><th>reason</th></tr></thead><tbody>
{"".join(rows)}
</tbody></table></div>
<p class="sub">events.jsonl holds every event with its state, candidates and criterion values;
trajectory.csv the flight. Written by trustuav.</p>
</body></html>
"""


def write_outputs(result, out_dir, *, overwrite: bool = False) -> dict:
    """Write :data:`OUTPUT_FILES` into ``out_dir`` as a unit; refuses to replace existing ones
    without ``overwrite``. Returns the summary.

    The files are written into a staging folder beside ``out_dir`` and then moved into place
    together (:func:`trustuav._io.publish_dir`, as ``trustuav reproduce`` does): an interrupt
    or a failure leaves the earlier run's set as it was, never a mix of old and new files,
    and no staging folder (one a killed run left is removed by the next run)."""
    import shutil

    from .._io import check_output_dir, publish_dir, recover_dir, staging_dir
    from ..analysis.simulate import write_csv
    from ..errors import OutputError

    out = check_output_dir(out_dir, arg="out")
    existing = [f for f in OUTPUT_FILES if (out / f).exists()]
    if existing and not overwrite:
        raise OutputError(f"{out}/ already holds {', '.join(existing)}; pass overwrite=True to replace them")
    summ = summary(result)
    real = out.resolve()  # "." and "a/.." have a name here; a link, its target's folder
    parent = real.parent
    staging = None
    try:
        parent.mkdir(parents=True, exist_ok=True)
        recover_dir(real)
        staging = staging_dir(f".{real.name}.new-", parent)
        with (staging / "events.jsonl").open("w", encoding="utf-8") as fh:
            for ev in result.events:
                fh.write(json.dumps(json_safe(ev.to_dict()), allow_nan=False) + "\n")
        r = result
        write_csv(staging / "trajectory.csv", r.time, r.states, r.inputs, r.position, r.active)
        p1 = _png(flight_path_figure(result))
        p2 = _png(controls_figure(result))
        (staging / "flight_path.png").write_bytes(p1)
        (staging / "controls.png").write_bytes(p2)
        (staging / "mission.html").write_text(mission_html(result, summ, p1, p2), encoding="utf-8")
        (staging / "summary.json").write_text(
            json.dumps(json_safe(summ), indent=2, allow_nan=False) + "\n", encoding="utf-8"
        )
        publish_dir(staging, out, OUTPUT_FILES, last="summary.json")
    except OSError as e:
        raise OutputError(f"cannot write the mission's files into {out}: {e.strerror or e}") from None
    finally:
        if staging is not None and staging.exists():
            shutil.rmtree(staging, ignore_errors=True)
    return summ


def read_events(path) -> list[dict]:
    """The events of an ``events.jsonl``."""
    return [json.loads(line) for line in Path(path).read_text(encoding="utf-8").splitlines() if line.strip()]
