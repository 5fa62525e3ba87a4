"""``trustuav sweep-report``: figures and ``summary.json`` from a sweep's result.

- ``trustable_fraction.png``: the trustable fraction against t_d, one panel per parent, one
  line per child (solid: verified; dashed: predicted by TTT, eq. 19);
- ``confusion.png``: the paper's criterion against verification (the criterion that applies
  at t_d; TTT and SSTT alone beside it), with precision and recall;
- ``regions_<a>_<b>_td<t>.png``: 2-D slices of the initial-condition space (a grid's other
  axes fixed at their middle value; for random samples, a projection of all of them) for the
  first axis pair below and up to three t_d: the diagonal panels show each controller's own
  stability region S_G, the others the verdict of switching row → column at t_d;
- ``overlap_<a>_<b>.png`` (up to two axis pairs that the samples vary, V-α and V-q first): how
  many controllers' regions hold each x0, and how many pairs are trustable at each t_d;
- ``summary.json``: the confusion counts, precision and recall, the per-pair fractions;
- ``explorer.html``: the interactive trust explorer (:mod:`.explorer`), one offline page;
- ``index.html``: a page linking the explorer, the figures and ``summary.json``.

**The criterion is the one that applies at t_d** (trustuav.analysis.trust's rule): TTT (eq. 19), or
SSTT (eq. 20) once the parent is at steady state (‖x_p(t_d) − x_a(G_p)‖₂ < STEADY_TOL). The
verification flies the child from x_p(t_d), and eq. 19 compares σmax(E_p) at exactly that
state; eq. 20 compares σmax(E_p) at the parent's auxiliary equilibrium, which is that state
only once the parent has settled, so SSTT is the criterion only there. TTT and SSTT alone
are reported beside it. Members whose parent left the envelope before t_d are left out of
the confusion matrices (neither the criterion nor the verification is defined there) and
counted as ``excluded_parent_not_reached``.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np

from .._io import atomic_path, atomic_write_text
from ..engine._status import Verdict
from ..errors import TrustUAVError
from .criterion import confusion
from .explorer import AXES, PREFERRED_AXES, VERDICT_COLOURS, explorer_html, index_html

__all__ = [
    "RESULT_LAYOUT",
    "VERDICT_COLOURS",
    "check_result",
    "confusion",
    "open_result",
    "report",
    "summarize",
]

# One colour table and one axis table for the figures and the explorer page (.explorer).
_AXES = AXES
_PREFERRED = PREFERRED_AXES


_S, _T, _P, _K, _X = "sample", "t_d", "pair", "controller", "state"
RESULT_LAYOUT = {
    # controllers flown alone
    "x0": ((_S, _X), "f"),
    "x_a": ((_K, _X), "f"),
    "sigma_aux": ((_K,), "f"),
    "x_solo": ((_S, _T, _K, _X), "f"),
    "sigma_max": ((_S, _T, _K), "f"),
    "solo_status": ((_S, _K), "iu"),
    "solo_final_distance": ((_S, _K), "f"),
    "in_region": ((_S, _K), "b"),
    "chosen_parent": ((_S, _T), "iu"),
    # the criterion, per pair
    **{k: ((_S, _T, _P), "f") for k in ("sigma_parent", "sigma_child", "parent_distance")},
    **{k: ((_S, _T, _P), "b") for k in ("ttt", "sstt", "sstt_applies", "qualifies", "parent_is_choice")},
    # the verified switch
    **{k: ((_S, _T, _P), "iu") for k in ("verdict", "child_status", "worst_input")},
    "trustable": ((_S, _T, _P), "b"),
    **{
        k: ((_S, _T, _P), "f")
        for k in (
            "final_distance",
            "max_real_eig",
            "t_max_real_eig",
            "t_not_hurwitz",
            "worst_violation",
            "worst_time",
            "max_V_K_dot",
        )
    },
    # coordinates
    "sample": ((_S,), "iu"),
    "t_d": ((_T,), "f"),
    "pair": ((_P,), "UO"),
    "parent": ((_P,), "UO"),
    "child": ((_P,), "UO"),
    "controller": ((_K,), "UO"),
    "state": ((_X,), "UO"),
}
"""Every variable and coordinate of a sweep result (:func:`trustuav.sweep.run.build_dataset`)
that the report reads: its dims and its dtype kinds."""


def check_result(ds, source: str = "the sweep result") -> None:
    """Refuse a dataset that is not a whole sweep result, as ``trustuav sweep`` wrote it: a
    variable missing or of other dims or type, an empty dimension, pairs that name controllers
    the result does not hold, verdict codes that are not :class:`~trustuav.engine._status.Verdict`'s.
    One cut with xarray (``ds.isel(...)``, ``drop_vars``) is such a dataset."""
    from ..model.aircraft import STATE_NAMES

    fix = "give sweep-report the result as 'trustuav sweep' wrote it (not a selection of it)"
    bad = lambda why: TrustUAVError(f"{source} is not a whole trustuav sweep result: {why}; {fix}")  # noqa: E731
    for k, (dims, kinds) in RESULT_LAYOUT.items():
        if k not in ds.variables:
            raise bad(f"it has no variable '{k}'")
        v = ds.variables[k]
        if tuple(v.dims) != dims:
            raise bad(f"'{k}' has dims {tuple(v.dims)}, not {dims}")
        if v.dtype.kind not in kinds:
            raise bad(f"'{k}' holds {v.dtype} values")
    empty = [d for d in (_S, _T, _P, _K) if ds.sizes[d] == 0]
    if empty:
        raise bad(f"its dimension '{empty[0]}' is empty")
    if [str(s) for s in ds["state"].values] != list(STATE_NAMES):
        raise bad(f"its states are {[str(s) for s in ds['state'].values]}, not {list(STATE_NAMES)}")
    names = [str(c) for c in ds["controller"].values]
    for label, a, b in zip(ds["pair"].values, ds["parent"].values, ds["child"].values):
        if str(a) not in names or str(b) not in names or str(label) != f"{a}>{b}":
            raise bad(f"pair {str(label)!r} does not name two of its controllers ({', '.join(names)})")
    codes = {int(e) for e in Verdict}
    seen = set(np.unique(ds["verdict"].values).tolist())
    if not seen <= codes:
        raise bad(f"'verdict' holds codes {sorted(seen - codes)} that are no verdict")
    chosen = ds["chosen_parent"].values
    if chosen.size and (chosen.min() < -1 or chosen.max() >= len(names)):
        raise bad("'chosen_parent' indexes a controller it does not hold")


def open_result(path: str | Path):
    """Open a sweep result (NetCDF) into memory as an xarray Dataset, checked
    (:func:`check_result`)."""
    import xarray as xr

    if not isinstance(path, (str, os.PathLike)):
        from .. import _checks as check

        raise check.wrong("path", "the path of a sweep result (NetCDF)", path)
    p = Path(path)
    if not p.is_file():
        raise TrustUAVError(f"sweep result {p} does not exist; run 'trustuav sweep CONFIG --out {p}' first")
    try:
        with xr.open_dataset(p, engine="h5netcdf") as ds:
            ds = ds.load()
    except Exception as e:  # h5py and xarray raise many kinds for a damaged file
        raise TrustUAVError(
            f"{p} is not a NetCDF file trustuav can read: {type(e).__name__}: {e}; give a result of "
            "'trustuav sweep'"
        ) from None
    if "verdict" not in ds or "ttt" not in ds:
        raise TrustUAVError(f"{p} is not a trustuav sweep result (no 'verdict' and 'ttt' variables)")
    check_result(ds, str(p))
    return ds


def summarize(ds) -> dict:
    """The numbers of the report: confusion matrices, precision, recall, per-pair fractions."""
    verdict = ds["verdict"].values
    reached = verdict != Verdict.PARENT_NOT_REACHED
    trust = ds["trustable"].values.astype(bool)
    ttt = ds["ttt"].values.astype(bool)
    sstt = ds["sstt"].values.astype(bool)
    qual = ds["qualifies"].values.astype(bool)
    applies = ds["sstt_applies"].values.astype(bool)
    choice = ds["parent_is_choice"].values.astype(bool)
    t_d = ds["t_d"].values.tolist()
    pairs = {}
    for k, lab in enumerate(ds["pair"].values.tolist()):
        v = verdict[:, :, k]
        pairs[lab] = {
            "parent": str(ds["parent"].values[k]),
            "child": str(ds["child"].values[k]),
            "t_d": t_d,
            "trustable": trust[:, :, k].mean(axis=0).tolist(),
            "ttt": ttt[:, :, k].mean(axis=0).tolist(),
            "qualifies": qual[:, :, k].mean(axis=0).tolist(),
            "verdicts": {e.key: np.sum(v == e, axis=0).tolist() for e in Verdict},
        }
        if "certified" in ds:
            pairs[lab]["certified"] = ds["certified"].values[:, :, k].astype(bool).mean(axis=0).tolist()
    regions = {
        str(c): float(ds["in_region"].values[:, i].mean()) for i, c in enumerate(ds["controller"].values)
    }
    return {
        "criterion": "the criterion that applies at t_d: TTT (eq. 19), or SSTT (eq. 20) once the parent "
        "is at steady state",
        "n_samples": int(ds.sizes["sample"]),
        "n_t_d": int(ds.sizes["t_d"]),
        "n_pairs": int(ds.sizes["pair"]),
        "input_policy": str(ds.attrs.get("input_policy", "")),
        "excluded_parent_not_reached": int(np.sum(~reached)),
        "sstt_applies": int(np.sum(applies & reached)),
        "confusion": confusion(qual[reached], trust[reached]),
        "confusion_ttt": confusion(ttt[reached], trust[reached]),
        "confusion_sstt": confusion(sstt[reached], trust[reached]),
        "confusion_paper_parent": confusion(qual[reached & choice], trust[reached & choice]),
        "trustable_fraction": float(trust.mean()),
        "region_fraction": regions,
        "pairs": pairs,
        "certification": _certification(ds, trust),
    }


def _certification(ds, trust) -> dict | None:
    """How many verified switches a proof certificate of the child also certifies (None for a
    result written before certification was kept)."""
    if "certification" not in ds:
        return None
    from ..certify.switch import CertCode

    code = ds["certification"].values
    asked = not str(ds.attrs.get("certificates", "none")).startswith("none")
    n_ver, n_cert = int(trust.sum()), int(np.sum(code == int(CertCode.CERTIFIED)))
    return {
        "asked": asked,
        "verified": n_ver,
        "certified": n_cert,
        "certified_of_verified": n_cert / n_ver if n_ver else None,
        "codes": {e.key: int(np.sum(code == int(e))) for e in CertCode},
        "x_box": ds.attrs.get("x_box"),
        "certificates": ds.attrs.get("certificates"),
    }


# --------------------------------------------------------------------------- figures
def _fig_fraction(ds, summ, plt):
    parents = list(dict.fromkeys(ds["parent"].values.tolist()))
    children = ds["controller"].values.tolist()
    n = len(parents)
    cols = min(n, 2)
    rows = int(np.ceil(n / cols))
    fig, axs = plt.subplots(rows, cols, figsize=(5.2 * cols, 3.8 * rows), squeeze=False, layout="constrained")
    from ..analysis.figures import fcm_colour

    colours = {c: fcm_colour(c) for c in children}
    for ax, par in zip(axs.ravel(), parents):
        for d in summ["pairs"].values():
            if d["parent"] != par:
                continue
            c = colours[d["child"]]
            ax.plot(d["t_d"], d["trustable"], "o-", color=c, lw=2, label=f"→ {d['child']}")
            ax.plot(d["t_d"], d["qualifies"], "x--", color=c, lw=1, alpha=0.7)
        ax.set_title(f"parent {par}")
        ax.set_xlabel("decision time t_d (s)")
        ax.set_ylabel("fraction of initial conditions")
        ax.set_ylim(-0.03, 1.03)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=9, title="child (solid: trustable,\ndashed: criterion predicts)", title_fontsize=8)
    for ax in axs.ravel()[n:]:
        ax.set_visible(False)
    fig.suptitle(
        f"Trustable switches against t_d ({summ['n_samples']} initial conditions, "
        f"input policy {summ['input_policy']})"
    )
    return fig


def _fig_confusion(summ, plt):
    fig, axs = plt.subplots(1, 3, figsize=(15, 4.8), layout="constrained")
    for ax, key, name in (
        (
            axs[0],
            "confusion",
            f"the criterion that applies\n(SSTT in {summ['sstt_applies']} cases, else TTT)",
        ),
        (axs[1], "confusion_ttt", "TTT alone, eq. 19"),
        (axs[2], "confusion_sstt", "SSTT alone, eq. 20"),
    ):
        c = summ[key]
        M = np.array([[c["tp"], c["fp"]], [c["fn"], c["tn"]]])
        total = max(int(M.sum()), 1)
        ax.imshow(M, cmap="Blues", vmin=0, vmax=max(int(M.max()), 1))
        for (i, j), v in np.ndenumerate(M):
            colour = "white" if v > 0.6 * M.max() else "black"
            ax.text(
                j, i, f"{v}\n{100 * v / total:.1f} %", ha="center", va="center", fontsize=13, color=colour
            )
        ax.set_xticks([0, 1], ["verified trustable", "verified not"])
        ax.set_yticks([0, 1], ["predicted\ntrustable", "predicted\nnot"])
        f = lambda x: "n/a" if x is None else f"{x:.3f}"  # noqa: E731
        ax.set_title(f"{name}\nprecision {f(c['precision'])}, recall {f(c['recall'])}")
    fig.suptitle(
        f"Criterion against verification: {summ['n_samples']} x0 × {summ['n_t_d']} t_d × "
        f"{summ['n_pairs']} pairs "
        f"({summ['excluded_parent_not_reached']} left out: parent left the envelope before t_d)",
        fontsize=10,
    )
    return fig


def _slice_axes(ds):
    x0 = ds["x0"].values
    names = ds["state"].values.tolist()
    varying = [n for i, n in enumerate(names) if np.unique(x0[:, i]).size > 1]
    chosen = [ab for ab in _PREFERRED if ab[0] in varying and ab[1] in varying][:2]
    return chosen, names


def _slice(ds, a: str, b: str):
    """Sample indices of the 2-D slice (a, b): a grid's other axes fixed at their middle value,
    or every sample (a projection) when the samples are not a grid. Returns (idx, is_grid)."""
    x0 = ds["x0"].values
    names = ds["state"].values.tolist()
    uniq = [np.unique(x0[:, i]) for i in range(4)]
    is_grid = int(np.prod([u.size for u in uniq])) == x0.shape[0]
    if not is_grid:
        return np.arange(x0.shape[0]), False
    keep = np.ones(x0.shape[0], bool)
    for i, n in enumerate(names):
        if n in (a, b):
            continue
        mid = uniq[i][(uniq[i].size - 1) // 2]
        keep &= x0[:, i] == mid
    return np.flatnonzero(keep), True


def _edges(v: np.ndarray) -> np.ndarray:
    """Cell edges around sorted cell centres ``v``."""
    if v.size == 1:
        w = 0.5 * max(abs(float(v[0])) * 1e-3, 1e-6)
        return np.array([v[0] - w, v[0] + w])
    mid = 0.5 * (v[1:] + v[:-1])
    return np.concatenate([[2 * v[0] - mid[0]], mid, [2 * v[-1] - mid[-1]]])


def _draw(ax, x, y, values, colours, is_grid):
    """Cells coloured by ``values`` (integer codes into ``colours``) at (x, y)."""
    from matplotlib.colors import ListedColormap

    cmap = ListedColormap(colours)
    if is_grid:
        xs, ys = np.unique(x), np.unique(y)
        Z = np.full((ys.size, xs.size), np.nan)
        Z[np.searchsorted(ys, y), np.searchsorted(xs, x)] = values
        ax.pcolormesh(_edges(xs), _edges(ys), Z, cmap=cmap, vmin=-0.5, vmax=len(colours) - 0.5)
    else:
        ax.scatter(
            x, y, c=values, cmap=cmap, vmin=-0.5, vmax=len(colours) - 0.5, s=10, marker="s", linewidths=0
        )


_GRID_FS = 13
"""Text size of the region grids: the K x K panels are shrunk to the report's column (about 0.6x),
where 13 pt still reads as about 12 px; the report links the full-size picture."""


def _fig_regions(ds, a, b, ti, plt):
    from matplotlib.patches import Patch

    idx, is_grid = _slice(ds, a, b)
    names = ds["state"].values.tolist()
    ia, ib = names.index(a), names.index(b)
    (la, sa), (lb, sb) = _AXES[a], _AXES[b]
    x = ds["x0"].values[idx, ia] * sa
    y = ds["x0"].values[idx, ib] * sb
    ctrl = ds["controller"].values.tolist()
    K = len(ctrl)
    fig, axs = plt.subplots(
        K,
        K,
        figsize=(3.3 * K + 1.2, 2.9 * K + 1.4),
        squeeze=False,
        sharex=True,
        sharey=True,
        layout="constrained",
    )
    vcol = [VERDICT_COLOURS[e] for e in Verdict]
    pairs = {(str(p), str(c)): k for k, (p, c) in enumerate(zip(ds["parent"].values, ds["child"].values))}
    for r, par in enumerate(ctrl):
        for c, chi in enumerate(ctrl):
            ax = axs[r, c]
            if r == c:
                ir = ds["in_region"].values[idx, r].astype(int)
                _draw(ax, x, y, ir, ["#f2c6c6", "#2ca02c"], is_grid)
                ax.set_title(f"S_{par}: {par} alone", fontsize=_GRID_FS)
            elif (par, chi) in pairs:
                v = ds["verdict"].values[idx, ti, pairs[(par, chi)]]
                _draw(ax, x, y, v, vcol, is_grid)
                ax.set_title(f"{par} → {chi}", fontsize=_GRID_FS)
            else:
                ax.set_axis_off()
            ax.tick_params(labelsize=_GRID_FS - 2)
            if r == K - 1:
                ax.set_xlabel(la, fontsize=_GRID_FS)
            if c == 0:
                ax.set_ylabel(lb, fontsize=_GRID_FS)
    handles = [
        Patch(color="#2ca02c", label=f"converges alone / {Verdict.TRUSTABLE.label}"),
        Patch(color="#f2c6c6", label="does not converge alone"),
    ]
    handles += [Patch(color=VERDICT_COLOURS[e], label=e.label) for e in Verdict if e != Verdict.TRUSTABLE]
    fig.legend(handles=handles, loc="outside lower center", ncol=3, fontsize=_GRID_FS - 1)
    td = float(ds["t_d"].values[ti])
    how = "slice, other axes at their middle value" if is_grid else "projection of all samples"
    fig.suptitle(
        f"Initial conditions ({how}): stability regions (diagonal) and switch verdicts "
        f"at t_d = {td:g} s (row → column)",
        fontsize=_GRID_FS,
    )
    return fig


def _fig_overlap(ds, a, b, plt):
    import matplotlib as mpl

    idx, is_grid = _slice(ds, a, b)
    names = ds["state"].values.tolist()
    (la, sa), (lb, sb) = _AXES[a], _AXES[b]
    x = ds["x0"].values[idx, names.index(a)] * sa
    y = ds["x0"].values[idx, names.index(b)] * sb
    K, T, P = ds.sizes["controller"], ds.sizes["t_d"], ds.sizes["pair"]
    fig, axs = plt.subplots(
        1, T + 1, figsize=(3.9 * (T + 1), 3.7), squeeze=False, sharex=True, sharey=True, layout="constrained"
    )
    panels = [(ds["in_region"].values[idx].sum(axis=1), K, "controllers that converge alone")]
    for t in range(T):
        td = float(ds["t_d"].values[t])
        panels.append((ds["trustable"].values[idx, t].sum(axis=1), P, f"trustable pairs, t_d = {td:g} s"))
    for ax, (n, top, title) in zip(axs[0], panels):
        cmap = plt.get_cmap("viridis", top + 1)
        _draw(ax, x, y, n, [cmap(i) for i in range(top + 1)], is_grid)
        ax.set_title(title, fontsize=9)
        ax.set_xlabel(la)
        sm = mpl.cm.ScalarMappable(norm=mpl.colors.Normalize(-0.5, top + 0.5), cmap=cmap)
        ticks = range(0, top + 1, max(1, (top + 1) // 6))
        fig.colorbar(sm, ax=ax, ticks=list(ticks), shrink=0.85, pad=0.02)
    axs[0, 0].set_ylabel(lb)
    how = "slice" if is_grid else "projection"
    fig.suptitle(f"Where the stability regions overlap ({how} of the initial conditions)", fontsize=10)
    return fig


def report(ds, out_dir: str | Path, *, force: bool = False, on_phase=None) -> dict:
    """Draw the sweep's figures into ``out_dir`` and write ``summary.json`` there.

    Parameters
    ----------
    ds : xarray.Dataset or path
        A sweep result (:func:`trustuav.sweep.run_sweep`'s output).
    out_dir : path
    force : bool
        Overwrite files that exist.
    on_phase : callable, optional
        ``on_phase(phase, done, total)`` as the work moves on ("drawing figures", ``done`` of
        ``total`` figures); for a progress display, it does not change the result.

    Returns
    -------
    dict
        The summary (as in ``summary.json``), with ``"figures"``: the figures written, and
        ``"pages"``: ``explorer.html`` and ``index.html``.
    """
    if on_phase is not None and not callable(on_phase):
        from .. import _checks as check

        raise check.wrong("on_phase", "a callable on_phase(phase, done, total) or None", on_phase)
    import matplotlib

    if matplotlib.get_backend().lower() not in ("agg", "pdf", "svg", "ps", "cairo"):
        matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from .. import _checks as check

    if not hasattr(ds, "data_vars"):
        ds = open_result(ds)
    else:
        check_result(ds)
    if not isinstance(out_dir, (str, os.PathLike)):
        raise check.wrong("out_dir", "the path of a folder", out_dir)
    check.flag(force, "force")
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise TrustUAVError(f"{out} is a file; --out must name a folder")
    summ = summarize(ds)
    figs = {
        "trustable_fraction.png": lambda: _fig_fraction(ds, summ, plt),
        "confusion.png": lambda: _fig_confusion(summ, plt),
    }
    chosen, _ = _slice_axes(ds)
    T = ds.sizes["t_d"]
    tis = sorted(set(np.linspace(0, T - 1, min(T, 3)).round().astype(int).tolist()))
    for n, (a, b) in enumerate(chosen):
        for ti in tis if n == 0 else []:
            td = f"{float(ds['t_d'].values[ti]):g}".replace(".", "p")
            figs[f"regions_{a}_{b}_td{td}.png"] = lambda a=a, b=b, ti=ti: _fig_regions(ds, a, b, ti, plt)
        figs[f"overlap_{a}_{b}.png"] = lambda a=a, b=b: _fig_overlap(ds, a, b, plt)
    page = explorer_html(ds)  # built (and its size checked) before any file is written
    pages = ["explorer.html", "index.html"]
    names = [*figs, "summary.json", *pages]
    if not force:
        clash = [n for n in names if (out / n).exists()]
        if clash:
            raise TrustUAVError(f"{out / clash[0]} exists; choose another --out or pass --force to overwrite")
    out.mkdir(parents=True, exist_ok=True)
    written = []
    for k, name in enumerate(figs):
        if on_phase is not None:
            on_phase("drawing figures", k, len(figs))
        fig = figs[name]()
        try:
            with atomic_path(out / name) as tmp:  # a kill mid-write leaves no half a picture
                fig.savefig(tmp, dpi=110, format="png")
        finally:
            plt.close(fig)
        written.append(name)
    summ["figures"] = written
    summ["pages"] = pages
    text = json.dumps(summ, indent=1, allow_nan=False) + "\n"
    atomic_write_text(out / "summary.json", text, overwrite=True)
    atomic_write_text(out / "explorer.html", page, overwrite=True)
    atomic_write_text(out / "index.html", index_html(summ, written), overwrite=True)
    return summ
