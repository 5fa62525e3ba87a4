"""The paper's Figures 7-12 (docs/model.md#figures-7-to-12), drawn from computed results.

Pictures take results (a :class:`~trustuav.analysis.simulate.Trajectory`, a
:class:`~trustuav.analysis.monitor.Monitor`) and never compute them, so this module imports
neither (python-control's ``timeplot`` beside ``timeresp``).

One colour per FCM name in every figure and page (:func:`fcm_colour`, read by the paper's
figures, the trust map's, the supervisor's mission pictures and ``trustuav fly``'s): G1 black,
G3 blue and G4 red as in the paper's Figs. 7-10, G2 green (the paper draws it black in place of
G1; here the two can share a page), any other name a fixed colour of its own. Legends
list the controllers in name order (the order of :func:`colour_key`, which titles use) and sit
outside the plotting area; value labels are placed where they cross no curve and touch no
frame (:class:`_Placer`). Sizes are chosen so that the text stays legible with the picture
shrunk to a phone's width (about 400 px).
"""

from __future__ import annotations

import re
import textwrap
from collections.abc import Iterable, Mapping, Sequence

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.lines import Line2D

__all__ = [
    "COLOURS",
    "colour_key",
    "colour_name",
    "control_transcription",
    "fcm_colour",
    "flight_paths",
    "sigma_panels",
    "sigma_plot",
]

COLOURS = {"G1": "black", "G2": "tab:green", "G3": "tab:blue", "G4": "tab:red"}
"""The FCMs' colours by name: the paper's G1..G4 (:func:`fcm_colour` for any name)."""
LIMIT_COLOUR = "tab:orange"

_WIDTH = 5.6  # in; at 130 dpi 728 px, which a phone shows at about half size
_FIGSIZE = (_WIDTH, 3.9)
FS = 11  # axis labels and titles
TICK = 10
SMALL = 10  # value labels and legends

_WORDS = {"black": "black", "tab:blue": "blue", "tab:red": "red", "tab:orange": "orange", "tab:gray": "grey"}
_CYCLE = ["tab:purple", "tab:brown", "tab:pink", "tab:olive", "tab:cyan", "tab:orange", "tab:gray"]
"""The colours of names other than G1..G4 (chosen from the name alone, so the same on every page;
the designed library's hold, climb2, climb4, descend2 and descend3 get five different ones)."""


def _natural(name: str):
    return [int(t) if t.isdigit() else t for t in re.split(r"(\d+)", name)]


def _order(names: Iterable[str]) -> list[str]:
    return sorted(names, key=_natural)


def _colour(name: str) -> str:
    """The controller's colour as matplotlib names it: the paper's for G1..G4, a fixed one from
    the name otherwise."""
    if name in COLOURS:
        return COLOURS[name]
    return _CYCLE[sum(map(ord, name)) % len(_CYCLE)]


def fcm_colour(name: str) -> str:
    """The one colour of an FCM (a controller) named ``name``, as ``#rrggbb``: every figure and
    page that colours FCMs reads it (G3 is ``#1f77b4``, blue, everywhere)."""
    from matplotlib.colors import to_hex

    return to_hex(_colour(str(name)))


def colour_name(name: str) -> str:
    """The colour word of a controller's curves (``"blue"`` for G3)."""
    c = _colour(name)
    return _WORDS.get(c, c.removeprefix("tab:"))


def colour_key(names: Iterable[str]) -> str:
    """``"G1 black, G3 blue, G4 red"``: the key a title gives, in legend order."""
    return ", ".join(f"{n} {colour_name(n)}" for n in _order(names))


_KEY = re.compile(r"\((?:G\w* [a-z]+(?:, )?)+\)")


def _keyed(title: str, names: Iterable[str]) -> str:
    """The title with its colour key, if it has one, written from the colours really used
    and in legend order (a key typed by the caller can drift from the curves)."""
    return _KEY.sub(lambda m: f"({colour_key(names)})", title)


def _wrap(text: str, width_in: float, fontsize: float) -> str:
    per_line = max(20, int(width_in * 72 / (0.56 * fontsize)))
    return "\n".join(textwrap.wrap(text, per_line))


def _style(ax, xlabel: str, ylabel: str) -> None:
    ax.set_xlabel(xlabel, fontsize=FS)
    ax.set_ylabel(ylabel, fontsize=FS)
    ax.tick_params(labelsize=TICK)
    ax.grid(alpha=0.3)


def _columns(labels: Sequence[str]) -> int:
    """Legend columns: one row while it fits the figure's width, else two rows or more."""
    n = len(labels)
    if sum(len(lab) + 6 for lab in labels) <= 62:
        return max(1, n)
    return max(1, min(3, -(-n // 2)))


def _legend_below(fig, handles, labels, ncols: int | None = None) -> None:
    cols = ncols or _columns(labels)
    # matplotlib fills a legend column by column; order it so that it reads row by row
    n, rows = len(labels), -(-len(labels) // cols)
    order = [r * cols + c for c in range(cols) for r in range(rows) if r * cols + c < n]
    fig.legend(
        [handles[i] for i in order],
        [labels[i] for i in order],
        loc="outside lower center",
        ncols=cols,
        fontsize=SMALL,
        frameon=False,
        handlelength=1.8,
        columnspacing=1.2,
    )


# --------------------------------------------------------------------------- label placement
class _Placer:
    """Places text labels next to anchor points where they cover no curve, no other label,
    and stay clear of the axes' frame.

    Works in display coordinates after one draw of the figure (so the layout is final).
    Every line of the axes is sampled densely; a candidate position is scored by the number
    of samples under the label's box (with a margin), the overlap with labels already placed,
    and how far it pokes out of the frame; the best candidate wins.
    """

    MARGIN = 4.0  # px around a label
    FRAME = 4.0  # px kept clear of the frame

    def __init__(self, ax):
        self.ax = ax
        fig = ax.figure
        fig.canvas.draw()
        self.renderer = fig.canvas.get_renderer()
        self.px = fig.dpi / 72.0
        self.points, self.curves = self._samples(), self._samples(guides=False)
        self.taken: list[tuple[float, float, float, float]] = []

    def _samples(self, guides: bool = True) -> np.ndarray:
        """Dense samples of every line; ``guides=False`` leaves out guide lines (the t_d line)."""
        out = [np.empty((0, 2))]
        for ln in self.ax.get_lines():
            if not guides and ln.get_gid() == "guide":
                continue
            xy = np.asarray(ln.get_xydata(), float)
            if xy.size == 0:
                continue
            xy = ln.get_transform().transform(xy)
            xy = xy[np.all(np.isfinite(xy), axis=1)]
            if len(xy) >= 2:
                seg = xy[1:] - xy[:-1]
                n = np.clip(np.ceil(np.hypot(seg[:, 0], seg[:, 1]) / 1.5).astype(int), 1, 4000)
                start = np.repeat(np.cumsum(n) - n, n)
                frac = (np.arange(n.sum()) - start) / np.repeat(n, n)
                idx = np.repeat(np.arange(len(seg)), n)
                xy = np.vstack([xy[idx] + seg[idx] * frac[:, None], xy[-1:]])
            out.append(xy)
        return np.vstack(out)

    def _size(self, text: str, fontsize: float) -> tuple[float, float]:
        t = self.ax.text(0, 0, text, fontsize=fontsize, transform=None)
        bb = t.get_window_extent(self.renderer)
        t.remove()
        return bb.width, bb.height

    def _box(self, anchor, off, w, h):
        x, y = anchor[0] + off[0] * self.px, anchor[1] + off[1] * self.px
        x0 = x if off[0] > 0 else x - w if off[0] < 0 else x - w / 2
        y0 = y if off[1] > 0 else y - h if off[1] < 0 else y - h / 2
        return x0, y0, x0 + w, y0 + h

    def _hits(self, box, m: float, p: np.ndarray) -> int:
        x0, y0, x1, y1 = box[0] - m, box[1] - m, box[2] + m, box[3] + m
        return int(np.count_nonzero((p[:, 0] >= x0) & (p[:, 0] <= x1) & (p[:, 1] >= y0) & (p[:, 1] <= y1)))

    def _crowding(self, box, reach: float = 20.0) -> float:
        """How much curve runs close to the box (within ``reach`` px), nearer counting more:
        a label should sit in clear space, not merely off the curves."""
        p = self.curves
        if not len(p):
            return 0.0
        dx = np.maximum(np.maximum(box[0] - p[:, 0], p[:, 0] - box[2]), 0.0)
        dy = np.maximum(np.maximum(box[1] - p[:, 1], p[:, 1] - box[3]), 0.0)
        d = np.sqrt(dx * dx + dy * dy)
        return 0.01 * float(np.clip(1.0 - d / reach, 0.0, None).sum())

    def _score(self, box) -> float:
        m = self.MARGIN
        # curves under the box, then (weakly) curves close to it: prefer clear space
        score = self._hits(box, m, self.points) + self._crowding(box)
        x0, y0, x1, y1 = box[0] - m, box[1] - m, box[2] + m, box[3] + m
        for a in self.taken:
            dx = min(x1, a[2]) - max(x0, a[0])
            dy = min(y1, a[3]) - max(y0, a[1])
            if dx > 0 and dy > 0:
                score += dx * dy
        bb, f = self.ax.bbox, self.FRAME
        out = (
            max(0.0, bb.x0 + f - box[0])
            + max(0.0, box[2] - (bb.x1 - f))
            + max(0.0, bb.y0 + f - box[1])
            + max(0.0, box[3] - (bb.y1 - f))
        )
        return score + 50.0 * out

    def add(self, xy, text: str, *, colour: str, offsets: Sequence[tuple[float, float]], xycoords="data",
            fontsize: float = SMALL):  # fmt: skip
        tr = self.ax.transData if xycoords == "data" else xycoords
        anchor = tr.transform(xy)
        w, h = self._size(text, fontsize)
        best = min(
            enumerate(offsets),
            # the first candidates are the natural places: a slight preference for them
            key=lambda io: self._score(self._box(anchor, io[1], w, h)) + 0.02 * io[0],
        )[1]
        self.taken.append(self._box(anchor, best, w, h))
        ha = "left" if best[0] > 0 else "right" if best[0] < 0 else "center"
        va = "bottom" if best[1] > 0 else "top" if best[1] < 0 else "center"
        return self.ax.annotate(
            text,
            xy,
            xycoords=xycoords,
            textcoords="offset points",
            xytext=best,
            ha=ha,
            va=va,
            fontsize=fontsize,
            color=colour,
        )


_AROUND = [(6, 5), (6, -5), (-6, 5), (-6, -5), (0, 8), (0, -8), (10, 12), (10, -12), (-10, 12),
           (-10, -12), (16, 0), (-16, 0), (14, 20), (14, -20), (-14, 20), (-14, -20)]  # fmt: skip


def _decision_line(ax, t_d: float) -> None:
    ax.axvline(t_d, color="0.45", ls="--", lw=1, gid="guide")


def _decision_label(placer: _Placer, t_d: float) -> None:
    """'t_d = 3 s' beside the dashed line, near the top, where no curve passes."""
    offs = [(s * 6, -y) for y in (4, 16, 28, 40, 52, 64) for s in (1, -1)]
    placer.add(
        (t_d, 1.0), f"t_d = {t_d:g} s", colour="0.3", offsets=offs, xycoords=placer.ax.get_xaxis_transform()
    )


# --------------------------------------------------------------------------- Figs. 7, 9, 10
def _sigma_lines(ax, monitors: Mapping, t_d: float | None) -> list:
    """Draw each controller's σmax(E) in name order; returns the value labels to place."""
    todo = []
    for name in _order(monitors):
        m = monitors[name]
        c = _colour(name)
        ax.plot(m.time, m.sigma_max, color=c, lw=1.6, label=name)
        if t_d is not None and len(m.time) and m.time[-1] >= t_d:
            k = m.at(t_d)
            y = float(m.sigma_max[k])
            if np.isfinite(y) and y > 0:
                ax.plot([t_d], [y], "o", color=c, ms=5)
                todo.append(((t_d, y), f"{y:.3f}", c))
    ax.set_yscale("log")
    if t_d is not None:
        _decision_line(ax, t_d)
    return todo


def _place_sigma_labels(ax, todo, t_d) -> None:
    placer = _Placer(ax)
    if t_d is not None:
        _decision_label(placer, t_d)
    for xy, text, c in sorted(todo, key=lambda item: -item[0][1]):
        placer.add(xy, text, colour=c, offsets=_AROUND)


def sigma_plot(
    monitors: Mapping,
    *,
    t_d: float | None = None,
    title: str,
    ax=None,
    legend: bool = True,
):
    """σmax(E) against time for each controller flown from one x0 (paper Figs. 7, 9)."""
    own = ax is None
    if own:
        fig, ax = plt.subplots(figsize=_FIGSIZE, layout="constrained")
    fig = ax.figure
    todo = _sigma_lines(ax, monitors, t_d)
    _style(ax, "time t (s)", "σmax(E(x(t)))  (1/s)")
    ax.set_title(_wrap(_keyed(title, monitors), _WIDTH, FS), fontsize=FS)
    if legend and own:
        h, lab = ax.get_legend_handles_labels()
        _legend_below(fig, h, lab)
    elif legend:
        ax.legend(fontsize=SMALL)
    _place_sigma_labels(ax, todo, t_d)
    return fig


def sigma_panels(
    panels: Mapping[str, Mapping],
    *,
    t_d: float | None,
    title: str,
):
    """One σmax(E) panel per initial condition (paper Fig. 10), stacked, one legend below."""
    n = max(1, len(panels))
    fig, axs = plt.subplots(n, 1, figsize=(_WIDTH, 1.0 + 2.55 * n), layout="constrained", sharex=True)
    axs = np.atleast_1d(axs)
    todos = []
    for ax, (label, mons) in zip(axs, panels.items()):
        todos.append(_sigma_lines(ax, mons, t_d))
        ax.set_ylabel("σmax(E)  (1/s)", fontsize=FS)
        ax.tick_params(labelsize=TICK)
        ax.grid(alpha=0.3)
        ax.set_title(label, fontsize=SMALL, loc="left")
    axs[-1].set_xlabel("time t (s)", fontsize=FS)
    fig.suptitle(_wrap(title, _WIDTH, FS), fontsize=FS)
    h, lab = axs[0].get_legend_handles_labels()
    _legend_below(fig, h, lab)
    for ax, todo in zip(axs, todos):
        _place_sigma_labels(ax, todo, t_d)
    return fig


# --------------------------------------------------------------------------- Fig. 8
def flight_paths(
    parent,
    children: Mapping[str, Sequence],
    *,
    title: str,
):
    """Altitude against downrange: the parent, and children branching at decision points
    (paper Fig. 8). Legend: the parent, the children in name order, the decision points."""
    fig, ax = plt.subplots(figsize=(_WIDTH, 4.3), layout="constrained")
    pname = parent.active[0]
    handles = [ax.plot(parent.X, parent.h, color=_colour(pname), lw=2.2, zorder=3)[0]]
    labels = [f"parent {pname}"]
    points = []
    for name in _order(children):
        c = _colour(name)
        for tr in children[name]:
            sl = tr.segment(name)
            ax.plot(tr.X[sl], tr.h[sl], color=c, lw=1.2, ls="-" if tr.completed else ":")
            points.append((float(tr.X[sl][0]), float(tr.h[sl][0]), float(tr.time[sl][0])))
        handles.append(Line2D([], [], color=c, lw=1.2))
        labels.append(f"child {name}")
    if points:
        uniq = sorted({(round(t, 9), x, h) for x, h, t in points})
        ax.plot([x for _, x, _ in uniq], [h for _, _, h in uniq], "o", mfc="white", mec="0.2", ms=5, zorder=4)
        handles.append(Line2D([], [], ls="", marker="o", mfc="white", mec="0.2", ms=5))
        labels.append("decision point")
    _style(ax, "downrange X (m)", "altitude h (m)")
    ax.set_title(_wrap(title, _WIDTH, FS), fontsize=FS)
    _legend_below(fig, handles, labels)
    if points:
        placer = _Placer(ax)
        offs = [(0, 9), (-7, 7), (7, 7), (0, -9), (-7, -7), (7, -7), (0, 16), (0, -16), (-12, 0), (12, 0)]
        for t, x, h in uniq:
            placer.add((x, h), f"{t:g} s", colour="0.2", offsets=offs)
    return fig


# --------------------------------------------------------------------------- Figs. 11, 12
def control_transcription(
    trajectory,
    *,
    input_index: int,
    t_d: float,
    limits: tuple[float, float] | None = None,
    title: str,
    ylabel: str,
    scale: float = 1.0,
):
    """One input against time, the parent up to the switch and the child after, each in its
    FCM's colour (paper Figs. 11-12; the paper draws them blue and black). A finite limit is
    drawn where it falls near the plotted range; one far outside it is named in the legend
    instead, so the curve keeps its resolution."""
    fig, ax = plt.subplots(figsize=_FIGSIZE, layout="constrained")
    names = list(dict.fromkeys(trajectory.active))
    u = np.asarray(trajectory.inputs[:, input_index], float) * scale
    for i, name in enumerate(names):
        sl = trajectory.segment(name)
        role = "parent" if i == 0 else "child"
        ax.plot(trajectory.time[sl], u[sl], color=_colour(name), lw=1.6, label=f"{role} {name}")
    _decision_line(ax, t_d)
    lo, hi = float(np.nanmin(u)), float(np.nanmax(u))
    span = max(hi - lo, 1e-9)
    handles, labels = ax.get_legend_handles_labels()
    for k, lim in enumerate(limits or ()):
        if lim is None or not np.isfinite(lim):
            continue
        which = "lower" if k == 0 else "upper"
        v = lim * scale
        if lo - 1.5 * span <= v <= hi + 1.5 * span:
            ax.axhline(v, color=LIMIT_COLOUR, ls=":", lw=1.4)
            handles.append(Line2D([], [], color=LIMIT_COLOUR, ls=":", lw=1.4))
            labels.append(f"{which} limit {v:g}")
        else:
            handles.append(Line2D([], [], ls=""))
            labels.append(f"{which} limit {v:g} (off scale)")
    _style(ax, "time t (s)", ylabel)
    ax.set_title(_wrap(title, _WIDTH, FS), fontsize=FS)
    _legend_below(fig, handles, labels)
    _decision_label(_Placer(ax), t_d)
    return fig


def trajectory_figure(traj, fig=None):
    """A :class:`~trustuav.analysis.simulate.Trajectory`'s states, inputs and flight path against time,
    the active controller coloured. Returns the matplotlib ``Figure``.

    Parameters
    ----------
    traj : Trajectory
    fig : matplotlib Figure, optional
        Drawn into when given.
    """
    if fig is None:
        fig = plt.figure(figsize=(11, 8), layout="constrained")
    axs = fig.subplots(4, 2, sharex=False).ravel()
    labels = [
        ("V (m/s)", traj.states[:, 0]),
        ("α (deg)", np.degrees(traj.states[:, 1])),
        ("θ (deg)", np.degrees(traj.states[:, 2])),
        ("q (deg/s)", np.degrees(traj.states[:, 3])),
        ("C_T", traj.inputs[:, 0]),
        ("δe (deg)", np.degrees(traj.inputs[:, 1])),
        ("γ (deg)", np.degrees(traj.gamma)),
    ]
    names = list(dict.fromkeys(traj.active))
    colours = {n: fcm_colour(n) for n in names}
    for ax, (lab, y) in zip(axs, labels):
        for n in names:
            sl = traj._runs(n)
            for s in sl:
                ax.plot(traj.time[s], y[s], color=colours[n], label=n)
        for ts in traj.switch_times:
            ax.axvline(ts, color="0.6", ls=":", lw=1)
        ax.set_ylabel(lab)
        ax.set_xlabel("t (s)")
        ax.grid(alpha=0.3)
    ax = axs[-1]
    for n in names:
        for s in traj._runs(n):
            ax.plot(traj.X[s], traj.h[s], color=colours[n], label=n)
    ax.set_xlabel("downrange X (m)")
    ax.set_ylabel("altitude h (m)")
    ax.grid(alpha=0.3)
    handles, labs = axs[0].get_legend_handles_labels()
    uniq = dict(zip(labs, handles))
    axs[0].legend(uniq.values(), uniq.keys(), fontsize=8)
    title = " → ".join(names)
    if not traj.completed:
        title += f"  (stopped at t = {traj.t_end:.3g} s: {traj.message})"
    fig.suptitle(title)
    return fig
