"""``explorer.html``: one self-contained, offline page to explore a sweep's trust map.

:func:`explorer_html` turns a sweep result into a single HTML file: the data as embedded JSON,
plain JavaScript and inline SVG (no library, no server, no network). Pick a parent, a child
and t_d and the page draws

- the initial conditions over two state axes (a grid's other axes at one value each, or a
  projection of every sample), coloured by the **verified** verdict, and beside it what the
  **criterion** predicts (the one that applies at t_d: TTT, eq. 19, or SSTT, eq. 20, once the
  parent is at steady state; a square where SSTT applied);
- σmax(E_p) against σmax(E_d) over the samples (the two sides of eq. 19);
- the confusion matrix of the criterion against verification for the selection, with
  precision and recall;
- a few representative switches with their numbers (x0, verdict, child status, final
  distance, the first non-Hurwitz time, the worst input and when): a sweep stores no time
  histories, so none is drawn.

Nothing is decided in the page: the verdicts, the criterion's prediction (``qualifies``),
which criterion applied (``sstt_applies``), σ and the confusion counts are the dataset's, and
the counts are computed here with the report's definition (members whose parent did not reach
t_d left out). The embedded data are bounded (:data:`MAX_CELLS` sample × t_d × pair cells): a
larger sweep is drawn from a random subsample of its initial conditions (the page says so);
the confusion matrix still counts every sample.

:data:`VERDICT_COLOURS` is the one colour table of the verdicts, for the report's figures and
this page alike.
"""

from __future__ import annotations

import html as _html
import json
from collections.abc import Sequence

import numpy as np

from ..engine._status import Status, Verdict
from ..errors import TrustUAVError
from ..model.aircraft import INPUT_NAMES
from .criterion import confusion

__all__ = ["MAX_CELLS", "MAX_SAMPLES", "VERDICT_COLOURS", "explorer_data", "explorer_html", "index_html"]

VERDICT_COLOURS = {
    Verdict.TRUSTABLE: "#2ca02c",
    Verdict.PARENT_NOT_REACHED: "#d0d0d0",
    Verdict.DIVERGED: "#d62728",
    Verdict.NOT_CONVERGED: "#ff7f0e",
    Verdict.NOT_HURWITZ: "#9467bd",
    Verdict.INPUT_LIMIT: "#1f77b4",
}
PREDICTED_NOT_COLOUR = "#7f7f7f"
"""The criterion says no (the criterion says yes: ``VERDICT_COLOURS[Verdict.TRUSTABLE]``)."""

AXES = {
    "V": ("V (m/s)", 1.0),
    "alpha": ("α (deg)", 180 / np.pi),
    "theta": ("θ (deg)", 180 / np.pi),
    "q": ("q (deg/s)", 180 / np.pi),
}
"""Each state's axis label and the factor from the dataset's units (rad) to the label's."""
PREFERRED_AXES = [
    ("V", "alpha"),
    ("V", "q"),
    ("alpha", "q"),
    ("alpha", "theta"),
    ("V", "theta"),
    ("theta", "q"),
]
"""The axis pairs to show first, where the samples vary along both."""

MAX_CELLS = 60_000
"""At most this many sample × t_d × pair cells are embedded (a page of about 1.7 MB)."""
MAX_SAMPLES = 4_000
"""At most this many initial conditions are drawn (SVG markers per panel)."""
MAX_REPRESENTATIVES = 8


# --------------------------------------------------------------------------- data
def _round(a, sig: int = 5) -> list:
    """Finite numbers to ``sig`` significant digits; NaN and ±inf as ``None`` (JSON null)."""
    a = np.asarray(a, float).ravel()
    return [float(f"{v:.{sig}g}") if np.isfinite(v) else None for v in a.tolist()]


def _one(v, sig: int = 6):
    v = float(v)
    return float(f"{v:.{sig}g}") if np.isfinite(v) else None


def _bits(a) -> str:
    return "".join("1" if b else "0" for b in np.asarray(a, bool).ravel().tolist())


def _kept(n: int, cells_per_sample: int, max_cells: int, max_samples: int) -> np.ndarray:
    """The sample positions embedded: all of them, or a sorted random subsample (seed 0)."""
    if cells_per_sample > max_cells:
        raise TrustUAVError(
            f"the sweep has {cells_per_sample} (t_d, pair) combinations, more than the "
            f"{max_cells} cells the explorer embeds; use the report's figures"
        )
    m = min(n, max_samples, max(1, max_cells // cells_per_sample))
    if m >= n:
        return np.arange(n)
    return np.sort(np.random.default_rng(0).choice(n, size=m, replace=False))


def _representatives(x0n, verdict, qual, reached, trust) -> list[tuple[int, str]]:
    """A few (position, why) of one (pair, t_d): for each verdict present, the sample nearest
    that group's median in normalised x0; then a false positive and a false negative."""
    groups: list[tuple[str, np.ndarray]] = []
    for e in Verdict:
        groups.append((f"typical {e.label}", verdict == e))
    groups.append(("criterion yes, not trustable", qual & ~trust & reached))
    groups.append(("criterion no, trustable", ~qual & trust & reached))
    out: list[tuple[int, str]] = []
    for why, mask in groups:
        idx = np.flatnonzero(mask)
        if idx.size == 0:
            continue
        med = np.median(x0n[idx], axis=0)
        best = int(idx[np.argmin(np.sum((x0n[idx] - med) ** 2, axis=1))])
        taken = [i for i, _ in out]
        if best in taken:
            if why.startswith("criterion"):  # the typical one is also the example: say so
                k = taken.index(best)
                out[k] = (best, f"{out[k][1]}; {why}")
            continue
        out.append((best, why))
    return out[:MAX_REPRESENTATIVES]


def _axis_choice(x0: np.ndarray, names: list[str]) -> list[str]:
    varying = [n for i, n in enumerate(names) if np.unique(x0[:, i]).size > 1]
    for a, b in PREFERRED_AXES:
        if a in varying and b in varying:
            return [a, b]
    rest = [n for n in names if n not in varying]
    return (varying + rest)[:2]


def explorer_data(ds, *, max_cells: int = MAX_CELLS, max_samples: int = MAX_SAMPLES) -> dict:
    """The page's embedded data (JSON-ready) from a sweep result ``ds``.

    ``cells[k][t]`` holds, for pair ``k`` and decision time ``t``, over the embedded samples
    (``kept``): ``v`` the verdict codes (one digit each), ``q`` the dataset's ``qualifies``
    and ``s`` its ``sstt_applies`` (``"1"``/``"0"``), ``sp``/``sc`` ``sigma_parent`` and
    ``sigma_child`` (5 significant digits, null for NaN); ``confusion`` over **every** sample,
    and ``reps`` the representative switches.
    """
    names = [str(s) for s in ds["state"].values.tolist()]
    # the inputs' names as the sweep wrote them (the structure's: "CT delta_e" on the paper's MAV)
    meanings = (
        str(ds["worst_input"].attrs.get("flag_meanings", "none CT delta_e")) if "worst_input" in ds else ""
    )
    inputs = meanings.split()[1:] or list(INPUT_NAMES)
    x0 = np.asarray(ds["x0"].values, float)
    S, T, P = ds.sizes["sample"], ds.sizes["t_d"], ds.sizes["pair"]
    kept = _kept(S, T * P, max_cells, max_samples)
    verdict = np.asarray(ds["verdict"].values)
    trust = np.asarray(ds["trustable"].values, bool)
    qual = np.asarray(ds["qualifies"].values, bool)
    applies = np.asarray(ds["sstt_applies"].values, bool)
    reached = verdict != Verdict.PARENT_NOT_REACHED
    sp = np.asarray(ds["sigma_parent"].values, float)
    sc = np.asarray(ds["sigma_child"].values, float)
    metrics = {
        k: np.asarray(ds[k].values)
        for k in (
            "child_status",
            "final_distance",
            "max_real_eig",
            "t_not_hurwitz",
            "worst_violation",
            "worst_input",
            "worst_time",
            "parent_distance",
        )
        if k in ds
    }
    xk = x0[kept]
    span = np.ptp(xk, axis=0)
    x0n = (xk - xk.min(axis=0)) / np.where(span > 0, span, 1.0)
    uniq = [np.unique(x0[:, i]) for i in range(x0.shape[1])]
    is_grid = int(np.prod([u.size for u in uniq])) == S
    t_d = [float(t) for t in ds["t_d"].values.tolist()]
    parents = [str(p) for p in ds["parent"].values.tolist()]
    children = [str(c) for c in ds["child"].values.tolist()]
    cells = []
    for k in range(P):
        row = []
        for t in range(T):
            v = verdict[kept, t, k]
            reps = []
            for i, why in _representatives(x0n, v, qual[kept, t, k], reached[kept, t, k], trust[kept, t, k]):
                s = int(kept[i])
                rep = {
                    "i": i,
                    "sample": int(ds["sample"].values[s]),
                    "why": why,
                    "x0": [float(f"{x:.10g}") for x in x0[s].tolist()],
                    "verdict": int(verdict[s, t, k]),
                    "criterion": "SSTT" if applies[s, t, k] else "TTT",
                    "predicted": bool(qual[s, t, k]),
                }
                for name, arr in metrics.items():
                    val = arr[s, t, k]
                    if name == "child_status":
                        rep[name] = Status(int(val)).key
                    elif name == "worst_input":
                        rep[name] = inputs[int(val)] if 0 <= int(val) < len(inputs) else None
                    else:
                        rep[name] = _one(val)
                reps.append(rep)
            r = reached[:, t, k]
            row.append(
                {
                    "v": "".join(str(int(c)) for c in v.tolist()),
                    "q": _bits(qual[kept, t, k]),
                    "s": _bits(applies[kept, t, k]),
                    "sp": _round(sp[kept, t, k]),
                    "sc": _round(sc[kept, t, k]),
                    "confusion": confusion(qual[:, t, k][r], trust[:, t, k][r]),
                    "excluded": int(np.sum(~r)),
                    "sstt_applies": int(np.sum(applies[:, t, k] & r)),
                    "reps": reps,
                }
            )
        cells.append(row)
    ctrl = [str(c) for c in ds["controller"].values.tolist()]
    return {
        "format": 1,
        "title": str(ds.attrs.get("title", "trustuav sweep")),
        "source_config": str(ds.attrs.get("source_config", "")),
        "input_policy": str(ds.attrs.get("input_policy", "")),
        "horizon": _one(ds.attrs.get("horizon_s", np.nan)),
        "trustuav_version": str(ds.attrs.get("trustuav_version", "")),
        "n_samples": int(S),
        "kept": kept.tolist(),
        "subsampled": bool(kept.size < S),
        "max_cells": int(max_cells),
        "max_samples": int(max_samples),
        "is_grid": bool(is_grid),
        "state": names,
        "axes": {n: {"label": AXES.get(n, (n, 1.0))[0], "scale": AXES.get(n, (n, 1.0))[1]} for n in names},
        "default_axes": _axis_choice(x0, names),
        "x0": [[float(f"{x:.8g}") for x in row] for row in xk.tolist()],
        "controllers": ctrl,
        "sigma_aux": _round(ds["sigma_aux"].values) if "sigma_aux" in ds else [None] * len(ctrl),
        "t_d": t_d,
        "pairs": [
            {"label": str(lab), "parent": p, "child": c}
            for lab, p, c in zip(ds["pair"].values.tolist(), parents, children)
        ],
        "verdicts": [
            {"code": int(e), "key": e.key, "label": e.label, "text": e.text, "colour": VERDICT_COLOURS[e]}
            for e in Verdict
        ],
        "predicted_colours": {"yes": VERDICT_COLOURS[Verdict.TRUSTABLE], "no": PREDICTED_NOT_COLOUR},
        "cells": cells,
    }


# --------------------------------------------------------------------------- page
_CSS = """
*{box-sizing:border-box}
html{-webkit-text-size-adjust:100%}
body{font:14px/1.45 system-ui,-apple-system,"Segoe UI",sans-serif;color:#222;margin:0 auto;
  padding:12px;max-width:1400px;overflow-wrap:anywhere}
h1{font-size:1.3em;margin:.2em 0 .4em}
h2{font-size:1.05em;margin:.1em 0 .4em}
p{margin:.3em 0}
.note{color:#555;font-size:.92em}
.warn{background:#fff4d6;border:1px solid #e0c060;border-radius:4px;padding:4px 8px}
.controls{display:flex;flex-wrap:wrap;gap:8px 18px;align-items:end;margin:8px 0 10px;
  padding:8px;background:#f5f6f8;border-radius:6px}
.controls label{display:flex;flex-direction:column;font-size:.85em;color:#444;min-width:0}
.controls select{font-size:1rem;padding:3px 4px;max-width:100%}
.grid{display:grid;grid-template-columns:repeat(auto-fit,minmax(min(100%,400px),1fr));gap:12px}
.panel{border:1px solid #d8dbe0;border-radius:6px;padding:8px;min-width:0;background:#fff}
.panel.wide{grid-column:1/-1}
svg.plot{width:100%;height:auto;display:block;max-width:100%}
svg text{font:12px system-ui,sans-serif;fill:#333}
.scroll{overflow-x:auto;max-width:100%}
table{border-collapse:collapse;font-size:.92em}
th,td{border:1px solid #d8dbe0;padding:3px 6px;text-align:right;white-space:nowrap}
th{background:#f0f2f5}
td.l,th.l{text-align:left}
table.cm td.tp,table.cm td.tn{background:#e4f3e4}
table.cm td.fp,table.cm td.fn{background:#fbe6e6}
.legend{display:flex;flex-wrap:wrap;gap:4px 14px;font-size:.9em;margin:4px 0}
.sw{display:inline-block;width:.9em;height:.9em;border-radius:50%;vertical-align:-.1em;margin-right:4px;
  border:1px solid #0003}
.sq{border-radius:1px}
code{font-size:.88em;background:#f3f3f3;padding:0 3px;border-radius:3px}
"""

_JS = r"""
(function () {
"use strict";
var D = JSON.parse(document.getElementById("trust-data").textContent);
var NS = "http://www.w3.org/2000/svg";
var $ = function (id) { return document.getElementById(id); };
var VC = {}; D.verdicts.forEach(function (v) { VC[v.code] = v; });
var NOT_REACHED = D.verdicts.filter(function (v) { return v.key === "parent_not_reached"; })[0].code;

function el(tag, attrs, text) {
  var e = document.createElementNS(NS, tag);
  for (var k in attrs) e.setAttribute(k, attrs[k]);
  if (text !== undefined) e.textContent = text;
  return e;
}
function h(tag, attrs, text) {
  var e = document.createElement(tag);
  for (var k in attrs) e.setAttribute(k, attrs[k]);
  if (text !== undefined) e.textContent = text;
  return e;
}
function fmt(v, p) {
  if (v === null || v === undefined || !isFinite(v)) return "–";
  var s = Number(v).toPrecision(p || 4);
  if (s.indexOf("e") < 0 && s.indexOf(".") >= 0) s = s.replace(/0+$/, "").replace(/\.$/, "");
  return s;
}
function pct(v) { return v === null || v === undefined ? "n/a" : (100 * v).toFixed(1) + " %"; }
function tdText(t) { return fmt(t, 6) + " s"; }
function options(sel, items, value) {
  sel.innerHTML = "";
  items.forEach(function (it) {
    var o = h("option", {value: it[0]}, it[1]);
    if (String(it[0]) === String(value)) o.selected = true;
    sel.appendChild(o);
  });
  if (sel.selectedIndex < 0) sel.selectedIndex = 0;
}

var parents = [];
D.pairs.forEach(function (p) { if (parents.indexOf(p.parent) < 0) parents.push(p.parent); });
function childrenOf(par) {
  return D.pairs.filter(function (p) { return p.parent === par; }).map(function (p) { return p.child; });
}
function pairIndex(par, chi) {
  for (var k = 0; k < D.pairs.length; k++) if (D.pairs[k].parent === par &&
      D.pairs[k].child === chi) return k;
  return -1;
}
function nearestTd(v) {
  var best = 0;
  for (var t = 0; t < D.t_d.length; t++) if (Math.abs(D.t_d[t] - v) < Math.abs(D.t_d[best] - v)) best = t;
  return best;
}
var X = D.x0;
var uniq = D.state.map(function (_, i) {
  var u = []; X.forEach(function (r) { if (u.indexOf(r[i]) < 0) u.push(r[i]); });
  return u.sort(function (a, b) { return a - b; });
});

var state = {parent: parents[0], child: null, t: 0, ax: D.default_axes[0], ay: D.default_axes[1], fix: {}};
(function readHash() {
  var q = new URLSearchParams(location.hash.replace(/^#/, "") || location.search.replace(/^\?/, ""));
  if (q.get("parent") && parents.indexOf(q.get("parent")) >= 0) state.parent = q.get("parent");
  if (q.get("child")) state.child = q.get("child");
  if (q.get("pair")) {
    D.pairs.forEach(function (p) { if (p.label === q.get("pair")) { state.parent = p.parent;
        state.child = p.child; } });
  }
  if (q.get("td") !== null && isFinite(parseFloat(q.get("td")))) state.t = nearestTd(parseFloat(q.get("td")));
  if (q.get("x") && D.state.indexOf(q.get("x")) >= 0) state.ax = q.get("x");
  if (q.get("y") && D.state.indexOf(q.get("y")) >= 0) state.ay = q.get("y");
})();
D.state.forEach(function (n, i) {
  // a grid's other axes at their middle value (as the report's slices); random samples: all
  state.fix[n] = D.is_grid && !D.subsampled &&
      uniq[i].length > 1 ? String(uniq[i][Math.floor((uniq[i].length - 1) / 2)]) : "all";
});

function label(n) { return D.axes[n] ? D.axes[n].label : n; }
function buildControls() {
  options($("sel-parent"), parents.map(function (p) { return [p, p]; }), state.parent);
  var ch = childrenOf(state.parent);
  if (ch.indexOf(state.child) < 0) state.child = ch[0];
  options($("sel-child"), ch.map(function (c) { return [c, c]; }), state.child);
  options($("sel-td"), D.t_d.map(function (t, i) { return [i, tdText(t)]; }), state.t);
  var axes = D.state.map(function (n) { return [n, label(n)]; });
  options($("sel-x"), axes, state.ax);
  options($("sel-y"), axes, state.ay);
  var box = $("slices"); box.innerHTML = "";
  D.state.forEach(function (n, i) {
    if (n === state.ax || n === state.ay || uniq[i].length < 2) return;
    var lab = h("label", {}, label(n) + " at");
    var s = h("select", {"data-axis": n, id: "sel-fix-" + n});
    var items = [["all", "all (projection)"]];
    if (uniq[i].length <= 60) uniq[i].forEach(function (u) { items.push([String(u), fmt(u * D.axes[n].scale,
        4)]); });
    options(s, items, state.fix[n]);
    s.addEventListener("change", function () { state.fix[n] = s.value; render(); });
    lab.appendChild(s); box.appendChild(lab);
  });
}
function writeHash() {
  var s = "parent=" + encodeURIComponent(state.parent) + "&child=" + encodeURIComponent(state.child) +
    "&td=" + D.t_d[state.t];
  if (history.replaceState) history.replaceState(null, "", "#" + s);
}

function visible() {
  var out = [];
  for (var i = 0; i < X.length; i++) {
    var ok = true;
    for (var j = 0; j < D.state.length; j++) {
      var n = D.state[j];
      if (n === state.ax || n === state.ay) continue;
      if (state.fix[n] !== "all" && String(X[i][j]) !== state.fix[n]) { ok = false; break; }
    }
    if (ok) out.push(i);
  }
  return out;
}

function frame(svg, W, H, m, xr, yr, xl, yl) {
  var sx = function (v) { return m.l + (v - xr[0]) / (xr[1] - xr[0]) * (W - m.l - m.r); };
  var sy = function (v) { return H - m.b - (v - yr[0]) / (yr[1] - yr[0]) * (H - m.t - m.b); };
  svg.appendChild(el("rect", {x: m.l, y: m.t, width: W - m.l - m.r, height: H - m.t - m.b, fill: "#fafbfc",
      stroke: "#aaa"}));
  ticks(xr).forEach(function (v) {
    svg.appendChild(el("line", {x1: sx(v), y1: H - m.b, x2: sx(v), y2: H - m.b + 4, stroke: "#888"}));
    svg.appendChild(el("text", {x: sx(v), y: H - m.b + 15, "text-anchor": "middle"}, tickText(v, xr)));
  });
  ticks(yr).forEach(function (v) {
    svg.appendChild(el("line", {x1: m.l - 4, y1: sy(v), x2: m.l, y2: sy(v), stroke: "#888"}));
    svg.appendChild(el("text", {x: m.l - 6, y: sy(v) + 4, "text-anchor": "end"}, tickText(v, yr)));
  });
  svg.appendChild(el("text", {x: (m.l + W - m.r) / 2, y: H - 4, "text-anchor": "middle"}, xl));
  svg.appendChild(el("text", {x: 12, y: (m.t + H - m.b) / 2, "text-anchor": "middle",
    transform: "rotate(-90 12 " + (m.t + H - m.b) / 2 + ")"}, yl));
  return [sx, sy];
}
function tickStep(r) {
  var raw = (r[1] - r[0]) / 4, p = Math.pow(10, Math.floor(Math.log10(raw))), f = raw / p;
  return (f < 1.5 ? 1 : f < 3 ? 2 : f < 7 ? 5 : 10) * p;
}
function tickText(v, r) {  // as many decimals as the step needs
  var d = Math.max(0, Math.min(12, -Math.floor(Math.log10(tickStep(r)) + 1e-9)));
  return Math.abs(v) >= 1e5 || (v !== 0 && Math.abs(v) < 1e-4) ? Number(v).toExponential(2) : v.toFixed(d);
}
function ticks(r) {
  var step = tickStep(r), out = [];
  for (var v = Math.ceil(r[0] / step) * step; v <= r[1] + 1e-9 * step;
      v += step) out.push(Math.abs(v) < 1e-9 * step ? 0 : v);
  return out;
}
function range(vals) {
  var lo = Infinity, hi = -Infinity;
  vals.forEach(function (v) { if (v !== null && isFinite(v)) { lo = Math.min(lo, v); hi = Math.max(hi, v);
      } });
  if (!isFinite(lo)) { lo = 0; hi = 1; }
  if (hi - lo < 1e-12 * Math.max(1, Math.abs(hi))) { var w = Math.max(Math.abs(hi) * 0.01, 1e-6); lo -= w;
      hi += w; }
  var pad = 0.06 * (hi - lo);
  return [lo - pad, hi + pad];
}

function scatter(id, idx, cell, kind, reps) {
  var svg = $(id); svg.innerHTML = "";
  var W = 440, H = 360, m = {l: 58, r: 16, t: 10, b: 40};
  svg.setAttribute("viewBox", "0 0 " + W + " " + H);
  var ia = D.state.indexOf(state.ax), ib = D.state.indexOf(state.ay);
  var fa = D.axes[state.ax].scale, fb = D.axes[state.ay].scale;
  var xs = idx.map(function (i) { return X[i][ia] * fa; }),
      ys = idx.map(function (i) { return X[i][ib] * fb; });
  var s = frame(svg, W, H, m, range(xs), range(ys), label(state.ax), label(state.ay));
  var r = Math.max(2.5, Math.min(7, 90 / Math.sqrt(Math.max(idx.length, 1))));
  var g = el("g", {"class": "points"});
  var repAt = {}; reps.forEach(function (p, k) { repAt[p.i] = k + 1; });
  idx.forEach(function (i, n) {
    var code = +cell.v[i], yes = cell.q[i] === "1", sstt = cell.s[i] === "1";
    var x = s[0](xs[n]), y = s[1](ys[n]), mk;
    var tip = "sample " + D.kept[i] + ": " + VC[code].label + "; criterion (" + (sstt ? "SSTT" : "TTT") +
        ") says " +
      (yes ? "yes" : "no");
    if (kind === "verified") {
      mk = el("circle", {cx: x, cy: y, r: r, fill: VC[code].colour, "data-code": code, "data-i": i,
          "class": "pt"});
    } else {
      var fill = yes ? D.predicted_colours.yes : D.predicted_colours.no;
      var wrong = code !== NOT_REACHED && yes !== (code === 0);
      var a = {fill: fill, "data-predicted": yes ? 1 : 0, "data-i": i, "class": "pt" +
          (wrong ? " wrong" : "")};
      if (wrong) { a.stroke = "#000"; a["stroke-width"] = 1.6; }
      if (sstt) { a.x = x - r; a.y = y - r; a.width = 2 * r; a.height = 2 * r; mk = el("rect", a); }
      else { a.cx = x; a.cy = y; a.r = r; mk = el("circle", a); }
      if (wrong) tip += " (verification disagrees)";
    }
    mk.appendChild(el("title", {}, tip));
    g.appendChild(mk);
    if (repAt[i]) {
      g.appendChild(el("circle", {cx: x, cy: y, r: r + 3, fill: "none", stroke: "#000", "stroke-width": 1.2,
          "class": "rep"}));
      g.appendChild(el("text", {x: x + r + 3, y: y - r - 1, "class": "rep-label"}, String(repAt[i])));
    }
  });
  svg.appendChild(g);
  return idx.length;
}

function sigmaPlot(idx, cell, k) {
  var svg = $("plot-sigma"); svg.innerHTML = "";
  var W = 440, H = 360, m = {l: 58, r: 16, t: 10, b: 40};
  svg.setAttribute("viewBox", "0 0 " + W + " " + H);
  var pts = idx.filter(function (i) { return cell.sp[i] !== null && cell.sc[i] !== null; });
  var aux = D.sigma_aux[D.controllers.indexOf(D.pairs[k].parent)];
  var all = pts.map(function (i) { return cell.sc[i]; }).concat(pts.map(function (i) { return cell.sp[i]; }));
  var rr = range(all.concat(aux === null ? [] : [aux]));
  var s = frame(svg, W, H, m, rr, rr, "σmax(E_d) of the child " + D.pairs[k].child + " (1/s)",
    "σmax(E_p) of the parent " + D.pairs[k].parent + " (1/s)");
  svg.appendChild(el("line", {x1: s[0](rr[0]), y1: s[1](rr[0]), x2: s[0](rr[1]), y2: s[1](rr[1]),
      stroke: "#555", "stroke-dasharray": "4 3"}));
  svg.appendChild(el("text", {x: s[0](rr[1]) - 4, y: s[1](rr[1]) + 14, "text-anchor": "end"},
      "σ_p = σ_d (TTT: below)"));
  if (aux !== null) {
    svg.appendChild(el("line", {x1: s[0](rr[0]), y1: s[1](aux), x2: s[0](rr[1]), y2: s[1](aux),
        stroke: "#1f77b4", "stroke-dasharray": "2 3"}));
    svg.appendChild(el("text", {x: s[0](rr[0]) + 4, y: s[1](aux) - 4, fill: "#1f77b4"},
        "σmax(E_p(x_a)), eq. 20"));
  }
  var g = el("g", {"class": "points"});
  pts.forEach(function (i) {
    var code = +cell.v[i];
    var c = el("circle", {cx: s[0](cell.sc[i]), cy: s[1](cell.sp[i]), r: 3.2, fill: VC[code].colour,
        "fill-opacity": 0.85, "data-code": code, "class": "pt"});
    c.appendChild(el("title", {}, "sample " + D.kept[i] + ": σ_p " + fmt(cell.sp[i]) + ", σ_d " +
        fmt(cell.sc[i]) + ", " + VC[code].label));
    g.appendChild(c);
  });
  svg.appendChild(g);
  $("sigma-note").textContent = (idx.length - pts.length) ?
    (idx.length - pts.length) + " of the " + idx.length +
        " samples shown have no σ (a controller left the envelope before t_d)." : "";
  return pts.length;
}

function confusionTable(c, cell) {
  var t = $("cm");
  t.innerHTML = "";
  var head = h("tr"); ["", "verified trustable",
      "verified not"].forEach(function (x) { head.appendChild(h("th", {"class": x ? "" : "l"}, x)); });
  t.appendChild(head);
  [["criterion says yes", "tp", "fp"], ["criterion says no", "fn", "tn"]].forEach(function (row) {
    var tr = h("tr"); tr.appendChild(h("th", {"class": "l"}, row[0]));
    [row[1], row[2]].forEach(function (k) { tr.appendChild(h("td", {id: "cm-" + k, "class": k,
        "data-count": c[k]}, String(c[k]))); });
    t.appendChild(tr);
  });
  $("cm-stats").textContent = "precision " + pct(c.precision) +
      " (of the criterion's yes, the share verified trustable), recall " +
    pct(c.recall) + " (of the trustable switches, the share the criterion finds), accuracy " +
        pct(c.accuracy) + ". " +
    "SSTT applied in " + cell.sstt_applies + ", TTT in the rest; " + cell.excluded +
    " left out (the parent left the envelope before t_d)." + (D.subsampled ? " Counts over all " +
        D.n_samples + " samples." : "");
}

function verdictLegend(idx, cell) {
  var box = $("legend"); box.innerHTML = "";
  var counts = {}; idx.forEach(function (i) { counts[cell.v[i]] = (counts[cell.v[i]] || 0) + 1; });
  D.verdicts.forEach(function (v) {
    var s = h("span", {"class": "item", "data-code": v.code, "data-count": counts[v.code] || 0,
        title: v.text});
    var sw = h("span", {"class": "sw"}); sw.style.background = v.colour;
    s.appendChild(sw); s.appendChild(document.createTextNode(v.label + " (" + (counts[v.code] || 0) + ")"));
    box.appendChild(s);
  });
}

function repsTable(cell, k) {
  var t = $("reps"); t.innerHTML = "";
  var cols = ["#", "why", "sample", label("V"), label("alpha"), label("theta"), label("q"), "verdict",
      "criterion",
    "child status", "final distance", "max Re λ (1/s)", "not Hurwitz at (s)", "worst violation",
        "worst input",
    "worst at (s)", "to fly it"];
  var tr = h("tr"); cols.forEach(function (c, j) { tr.appendChild(h("th", {"class": j === 1 ||
      j === 16 ? "l" : ""}, c)); });
  t.appendChild(tr);
  var p = D.pairs[k];
  cell.reps.forEach(function (r, n) {
    var tr = h("tr", {"data-sample": r.sample});
    var x = r.x0;
    var cmd = "trustuav trust --parent " + p.parent + " --children " + p.child + " --t-d " + D.t_d[state.t] +
      " --x0 " + x.join(",") + (D.horizon ? " --horizon " + D.horizon : "") +
          (D.input_policy ? " --input-policy " + D.input_policy : "");
    var cells = [n + 1, r.why, r.sample, fmt(x[0] * D.axes[D.state[0]].scale, 5),
        fmt(x[1] * D.axes[D.state[1]].scale, 4),
      fmt(x[2] * D.axes[D.state[2]].scale, 4), fmt(x[3] * D.axes[D.state[3]].scale, 4), VC[r.verdict].label,
      r.criterion + ": " + (r.predicted ? "yes" : "no"), r.child_status || "–", fmt(r.final_distance, 3),
      fmt(r.max_real_eig, 3), fmt(r.t_not_hurwitz, 4), fmt(r.worst_violation, 3), r.worst_input || "–",
          fmt(r.worst_time, 4)];
    cells.forEach(function (v, j) {
      var td = h("td", {"class": j === 1 ? "l" : ""}, String(v));
      if (j === 7) { var sw = h("span", {"class": "sw"}); sw.style.background = VC[r.verdict].colour;
          td.insertBefore(sw, td.firstChild); }
      tr.appendChild(td);
    });
    var td = h("td", {"class": "l"}); td.appendChild(h("code", {}, cmd)); tr.appendChild(td);
    t.appendChild(tr);
  });
}

function measure() {
  var vw = document.documentElement.clientWidth, widest = 0, over = 0, what = "";
  var all = document.body.querySelectorAll("*");
  for (var n = 0; n < all.length; n++) {
    var e = all[n];
    if (e.parentElement && e.parentElement.closest(".scroll")) continue;  // scrolls inside its box
    if (e.closest("svg") && e.tagName.toLowerCase() !== "svg") continue;   // the svg's own box counts
    var b = e.getBoundingClientRect();
    if (b.width === 0 && b.height === 0) continue;
    if (b.right > widest) widest = b.right;
    if (b.right > vw + 0.5 || b.left < -0.5) { over++; if (!what) what = e.tagName.toLowerCase() +
        (e.id ? "#" + e.id : ""); }
  }
  var bd = document.body.dataset;
  bd.viewport = vw; bd.widest = Math.ceil(widest); bd.overflow = over; bd.overflowFirst = what;
  bd.scrollWidth = document.documentElement.scrollWidth;
}

function render() {
  var k = pairIndex(state.parent, state.child);
  var cell = D.cells[k][state.t];
  var idx = visible();
  var reps = cell.reps;
  var nv = scatter("plot-verified", idx, cell, "verified", reps);
  scatter("plot-predicted", idx, cell, "predicted", reps);
  var ns = sigmaPlot(idx, cell, k);
  confusionTable(cell.confusion, cell);
  verdictLegend(idx, cell);
  repsTable(cell, k);
  var p = D.pairs[k];
  $("selection").textContent = p.parent + " → " + p.child + " at t_d = " + tdText(D.t_d[state.t]) + ": " +
      idx.length +
    " of the " + X.length + " embedded initial conditions shown" +
    (idx.length < X.length ? " (the others lie off the chosen values of the other axes)" : "") + ".";
  writeHash();
  var bd = document.body.dataset;
  bd.pair = p.label; bd.td = D.t_d[state.t]; bd.shown = nv; bd.sigmaShown = ns;
  measure();
  bd.rendered = "1";
}

["sel-parent", "sel-child", "sel-td", "sel-x", "sel-y"].forEach(function (id) {
  $(id).addEventListener("change", function () {
    var v = $(id).value;
    if (id === "sel-parent") state.parent = v;
    if (id === "sel-child") state.child = v;
    if (id === "sel-td") state.t = +v;
    if (id === "sel-x") state.ax = v;
    if (id === "sel-y") state.ay = v;
    buildControls(); render();
  });
});
window.addEventListener("resize", measure);
buildControls();
render();
})();
"""


def _embed_json(data: dict) -> str:
    text = json.dumps(data, separators=(",", ":"), allow_nan=False, ensure_ascii=False)
    return text.replace("</", "<\\/").replace("<!--", "<\\!--")


def explorer_html(ds, *, max_cells: int = MAX_CELLS, max_samples: int = MAX_SAMPLES) -> str:
    """The interactive trust explorer of sweep result ``ds``: one self-contained HTML page
    (data, script and style inline; it works offline from a file).

    The selection can be given in the address: ``explorer.html#parent=G3&child=G1&td=3``.
    More than ``max_cells`` sample × t_d × pair cells (or ``max_samples`` samples) are drawn
    from a random subsample of the initial conditions, and the page says so.

    Parameters
    ----------
    ds : xarray.Dataset
        A sweep result (:func:`trustuav.sweep.run_sweep`'s dataset, or
        :func:`trustuav.sweep.open_result`).
    max_cells : int
        Embed at most this many sample × t_d × pair cells.
    max_samples : int
        Draw at most this many initial conditions.

    Returns
    -------
    str
        The page.
    """
    data = explorer_data(ds, max_cells=max_cells, max_samples=max_samples)
    esc = _html.escape
    S, n = data["n_samples"], len(data["kept"])
    src = f" from <code>{esc(data['source_config'])}</code>" if data["source_config"] else ""
    sub = (
        f'<p class="warn" id="subsampled">This sweep has {S} initial conditions; the page draws a random '
        f"subsample of {n} (seed 0) to stay under {data['max_cells']} embedded cells and "
        f"{data['max_samples']} markers a panel. The confusion matrix counts all {S}.</p>"
        if data["subsampled"]
        else ""
    )
    legend_pred = (
        f'<span><span class="sw" style="background:{data["predicted_colours"]["yes"]}"></span>'
        "criterion says yes</span>"
        f'<span><span class="sw" style="background:{data["predicted_colours"]["no"]}"></span>'
        "criterion says no</span>"
        '<span><span class="sw" style="background:#fff"></span>circle: TTT (eq. 19)</span>'
        '<span><span class="sw sq" style="background:#fff"></span>square: SSTT (eq. 20)</span>'
        '<span><span class="sw" style="background:#fff;border:2px solid #000"></span>black outline: '
        "the verification disagrees</span>"
    )
    n_td, n_pairs = len(data["t_d"]), len(data["pairs"])
    policy, version = esc(data["input_policy"]), esc(data["trustuav_version"])
    horizon = data["horizon"]
    body = f"""
<h1>Trust explorer: the criterion against verification</h1>
<p class="note">{S} initial conditions × {n_td} decision times × {n_pairs} pairs{src};
input policy <code>{policy}</code>, horizon {horizon} s; trustuav {version}. The verdicts are the verified
ones (the child flown from the parent's state at t_d); the criterion is the one that applies at t_d: TTT
(eq. 19), or SSTT (eq. 20) once the parent is at steady state. Pick a switch:</p>
{sub}
<form class="controls" id="controls" onsubmit="return false">
<label>parent<select id="sel-parent"></select></label>
<label>child<select id="sel-child"></select></label>
<label>t_d<select id="sel-td"></select></label>
<label>x axis<select id="sel-x"></select></label>
<label>y axis<select id="sel-y"></select></label>
<span id="slices" class="controls" style="margin:0;padding:0"></span>
</form>
<p id="selection"></p>
<div class="grid">
<section class="panel"><h2>Verified verdict</h2><div class="legend" id="legend"></div>
<svg class="plot" id="plot-verified" role="img"
 aria-label="initial conditions coloured by the verified verdict"></svg></section>
<section class="panel"><h2>The criterion predicts</h2><div class="legend">{legend_pred}</div>
<svg class="plot" id="plot-predicted" role="img"
 aria-label="initial conditions coloured by the criterion's prediction"></svg></section>
<section class="panel"><h2>σmax(E) of parent and child at t_d</h2>
<p class="note">The two sides of eq. 19, coloured by the verified verdict. TTT says yes below the diagonal;
SSTT compares the parent's σ at its auxiliary equilibrium (the blue line) instead.</p>
<svg class="plot" id="plot-sigma" role="img"
 aria-label="sigma of the parent against sigma of the child"></svg>
<p class="note" id="sigma-note"></p></section>
<section class="panel"><h2>Confusion matrix</h2>
<div class="scroll"><table class="cm" id="cm"></table></div><p id="cm-stats"></p></section>
<section class="panel wide"><h2>Representative switches</h2>
<p class="note">A sweep keeps no time histories, so none is drawn: these are the numbers of a few switches of
the selection (numbered as ringed in the plots), and the command that flies one.</p>
<div class="scroll"><table id="reps"></table></div></section>
</div>
"""
    return (
        "<!DOCTYPE html>\n<html lang='en'><head><meta charset='utf-8'>"
        "<meta name='viewport' content='width=device-width, initial-scale=1'>"
        "<title>trustuav: trust explorer</title>"
        f"<style>{_CSS}</style></head><body>\n{body}\n"
        f'<script type="application/json" id="trust-data">{_embed_json(data)}</script>\n'
        f"<script>{_JS}</script>\n</body></html>\n"
    )


def index_html(summary: dict, figures: Sequence[str]) -> str:
    """A small index page of a sweep report folder: the explorer, ``summary.json`` and each
    figure (linked, not embedded)."""
    esc = _html.escape
    c = summary.get("confusion", {})
    f = lambda x: "n/a" if x is None else f"{100 * x:.1f} %"  # noqa: E731
    figs = "".join(
        f'<figure><a href="{esc(n)}"><img src="{esc(n)}" alt="{esc(n)}" loading="lazy"></a>'
        f"<figcaption>{esc(n)}</figcaption></figure>"
        for n in figures
    )
    return (
        "<!DOCTYPE html>\n<html lang='en'><head><meta charset='utf-8'>"
        "<meta name='viewport' content='width=device-width, initial-scale=1'>"
        "<title>trustuav: sweep report</title><style>"
        "body{font:15px/1.5 system-ui,sans-serif;max-width:1100px;margin:0 auto;padding:12px;color:#222}"
        "img{max-width:100%;height:auto;border:1px solid #ddd}figure{margin:16px 0}"
        "figcaption{font-size:.9em;color:#555}"
        "</style></head><body>\n<h1>Sweep report</h1>\n"
        f"<p>{summary.get('n_samples', '?')} initial conditions × {summary.get('n_t_d', '?')} t_d × "
        f"{summary.get('n_pairs', '?')} pairs; the criterion against verification: precision "
        f"{f(c.get('precision'))}, recall {f(c.get('recall'))} "
        f"({summary.get('excluded_parent_not_reached', 0)} left out: the parent left the envelope "
        "before t_d).</p>\n"
        f'<ul><li><strong><a href="explorer.html">Interactive trust explorer</a></strong>: pick a parent, a '
        "child and t_d</li>"
        '<li><a href="summary.json">summary.json</a>: the numbers</li></ul>\n'
        f"{figs}\n</body></html>\n"
    )
