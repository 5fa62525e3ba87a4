"""The paper's Figures 7-12 (SPEC.md §6), drawn from computed results.

Colours follow the paper: in Figs. 7-10 G1 (or G2, which replaces it in Figs. 9-10) is
black, G3 blue and G4 red; in Figs. 11-12 the parent is blue and the child black.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from .monitor import Monitor
from .simulate import Trajectory

__all__ = ["COLOURS", "control_transcription", "flight_paths", "sigma_panels", "sigma_plot"]

COLOURS = {"G1": "black", "G2": "black", "G3": "tab:blue", "G4": "tab:red"}
_FIGSIZE = (7.5, 4.6)


def _colour(name: str, i: int) -> str:
    return COLOURS.get(name, f"C{i}")


def _mark_decision(ax, t_d: float) -> None:
    """A dashed vertical line at the decision time, labelled."""
    ax.axvline(t_d, color="0.45", ls="--", lw=1)
    ax.text(
        t_d, 0.98, f" t_d = {t_d:g} s", transform=ax.get_xaxis_transform(), va="top", fontsize=8, color="0.3"
    )


def _style(ax, xlabel: str, ylabel: str) -> None:
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.grid(alpha=0.3)


def sigma_plot(
    monitors: Mapping[str, Monitor],
    *,
    t_d: float | None = None,
    title: str,
    ax=None,
    legend: bool = True,
):
    """σmax(E) against time for each controller flown from one x0 (paper Figs. 7, 9)."""
    fig = None
    if ax is None:
        fig, ax = plt.subplots(figsize=_FIGSIZE, layout="constrained")
    for i, (name, m) in enumerate(monitors.items()):
        ax.plot(m.time, m.sigma_max, color=_colour(name, i), lw=1.6, label=name)
        if t_d is not None:
            k = m.at(t_d)
            ax.plot([t_d], [m.sigma_max[k]], "o", color=_colour(name, i), ms=5)
            ax.annotate(
                f"{m.sigma_max[k]:.3f}",
                (t_d, m.sigma_max[k]),
                textcoords="offset points",
                xytext=(6, 4),
                fontsize=8,
                color=_colour(name, i),
            )
    if t_d is not None:
        _mark_decision(ax, t_d)
    ax.set_yscale("log")
    _style(ax, "time t (s)", "σmax(E(x(t)))  (1/s)")
    ax.set_title(title, fontsize=10)
    if legend:
        ax.legend(title="controller", fontsize=8)
    return fig if fig is not None else ax.figure


def sigma_panels(
    panels: Mapping[str, Mapping[str, Monitor]],
    *,
    t_d: float | None,
    title: str,
):
    """One σmax(E) panel per initial condition (paper Fig. 10)."""
    n = len(panels)
    fig, axs = plt.subplots(1, n, figsize=(4.2 * n, 4.2), layout="constrained", sharey=True)
    axs = np.atleast_1d(axs)
    for ax, (label, mons) in zip(axs, panels.items()):
        sigma_plot(mons, t_d=t_d, title=label, ax=ax, legend=ax is axs[0])
    fig.suptitle(title, fontsize=11)
    return fig


def flight_paths(
    parent: Trajectory,
    children: Mapping[str, Sequence[Trajectory]],
    *,
    title: str,
):
    """Altitude against downrange: the parent, and children branching at decision points
    (paper Fig. 8)."""
    fig, ax = plt.subplots(figsize=(8.5, 4.8), layout="constrained")
    pname = parent.active[0]
    ax.plot(parent.X, parent.h, color=_colour(pname, 0), lw=2.2, label=f"parent {pname}", zorder=3)
    marked = False
    for i, (name, trajs) in enumerate(children.items()):
        first = True
        for tr in trajs:
            sl = tr.segment(name)
            ax.plot(
                tr.X[sl],
                tr.h[sl],
                color=_colour(name, i + 1),
                lw=1.2,
                ls="-" if tr.completed else ":",
                label=f"child {name}" if first else None,
            )
            first = False
            ax.plot(
                tr.X[sl][0],
                tr.h[sl][0],
                "o",
                mfc="white",
                mec="0.2",
                ms=5,
                zorder=4,
                label="decision point" if not marked else None,
            )
            marked = True
    for tr in next(iter(children.values()), []):
        k = tr.segment(tr.active[-1]).start
        ax.annotate(
            f"{tr.time[k]:g} s",
            (tr.X[k], tr.h[k]),
            textcoords="offset points",
            xytext=(-4, 8),
            fontsize=7,
            ha="right",
        )
    _style(ax, "downrange X (m)", "altitude h (m)")
    ax.set_title(title, fontsize=10)
    ax.legend(fontsize=8)
    return fig


def control_transcription(
    trajectory: Trajectory,
    *,
    input_index: int,
    t_d: float,
    limits: tuple[float, float] | None = None,
    title: str,
    ylabel: str,
    scale: float = 1.0,
):
    """One input against time, the parent blue up to the switch and the child black after
    (paper Figs. 11-12)."""
    fig, ax = plt.subplots(figsize=_FIGSIZE, layout="constrained")
    names = list(dict.fromkeys(trajectory.active))
    colours = ["tab:blue", "black"]
    for i, name in enumerate(names):
        sl = trajectory.segment(name)
        role = "parent" if i == 0 else "child"
        ax.plot(
            trajectory.time[sl],
            trajectory.inputs[sl, input_index] * scale,
            color=colours[min(i, 1)],
            lw=1.6,
            label=f"{role} {name}",
        )
    _mark_decision(ax, t_d)
    finite = [lim for lim in (limits or ()) if np.isfinite(lim)]
    for k, lim in enumerate(finite):
        ax.axhline(lim * scale, color="tab:orange", ls=":", lw=1.2, label="limit" if k == 0 else None)
    _style(ax, "time t (s)", ylabel)
    ax.set_title(title, fontsize=10)
    ax.legend(fontsize=8)
    return fig
