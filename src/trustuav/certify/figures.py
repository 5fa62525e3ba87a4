"""Pictures of certificates: the V–α and θ–q slices through x_a, the basin shaded and each
certificate's boundary drawn.

The basin on a slice is flown, not read from the 4-D samples: a coarse grid over the box finds
where it is, a finer grid over that window (padded) draws it (:func:`slice_basins`, cached).
"""

from __future__ import annotations

import json
from dataclasses import dataclass

import numpy as np

__all__ = ["SLICES", "SliceBasin", "roa_figure", "slice_basins"]

SLICES = ((0, 1), (2, 3))
"""The slices drawn: V–α and θ–q (state indices), the other two states at x_a."""

_NAMES = ("V (m/s)", "α (deg)", "θ (deg)", "q (deg/s)")
_SCALE = (1.0, 180.0 / np.pi, 180.0 / np.pi, 180.0 / np.pi)
_STYLE = {"quadratic": ("tab:blue", "-"), "sos": ("tab:green", "--"), "statistical": ("tab:red", "-.")}


@dataclass(frozen=True)
class SliceBasin:
    """The basin on one slice: ``axes`` (i, j), the grids ``a`` (along i) and ``b`` (along j), and
    ``inside`` (len(b), len(a)) under ``input_policy``."""

    axes: tuple
    a: np.ndarray
    b: np.ndarray
    inside: np.ndarray
    input_policy: str


def _grid_flights(aircraft, controller, center, i, j, a, b, check_inputs):
    from .basin import fly_states

    A, B = np.meshgrid(a, b)
    X = np.tile(center, (A.size, 1))
    X[:, i], X[:, j] = A.ravel(), B.ravel()
    conv, within, _ = fly_states(aircraft, controller, X)
    return (within if check_inputs else conv).reshape(A.shape)


def slice_basins(aircraft, controller, center, box, input_policy, *, coarse=41, fine=121, cache=True):
    """The basin on each of :data:`SLICES` (module docstring); cached like the basin."""
    from .._io import atomic_path
    from ..engine._cache import cache_key, module_files, section_dir
    from ..errors import OutputError

    box = np.asarray(box, float)
    key = cache_key(
        *module_files("trustuav.certify.figures"),
        extra=json.dumps(
            {
                "params": [np.asarray(p, float).tolist() for p in aircraft.params],
                "gain": controller.gain.tolist(),
                "x_ref": controller.x_ref.tolist(),
                "u_ref": controller.u_ref.tolist(),
                "box": box.tolist(),
                "policy": input_policy,
                "coarse": coarse,
                "fine": fine,
            },
            sort_keys=True,
        ),
    )
    d = section_dir("roa") if cache else None
    path = None if d is None else d / f"slices-{key}.npz"
    check_inputs = input_policy == "check"
    if path is not None and path.is_file():
        try:
            with np.load(path) as z:
                return [
                    SliceBasin(ax, z[f"a{k}"], z[f"b{k}"], z[f"in{k}"], input_policy)
                    for k, ax in enumerate(SLICES)
                ]
        except (OSError, ValueError, KeyError):
            pass
    out = []
    for i, j in SLICES:
        a = center[i] + np.linspace(-1, 1, coarse) * box[i]
        b = center[j] + np.linspace(-1, 1, coarse) * box[j]
        G = _grid_flights(aircraft, controller, center, i, j, a, b, check_inputs)
        if G.any():
            ia, ib = np.nonzero(G.any(axis=0))[0], np.nonzero(G.any(axis=1))[0]
            da, db = a[1] - a[0], b[1] - b[0]
            lo_a, hi_a = max(a[0], a[ia.min()] - 2 * da), min(a[-1], a[ia.max()] + 2 * da)
            lo_b, hi_b = max(b[0], b[ib.min()] - 2 * db), min(b[-1], b[ib.max()] + 2 * db)
        else:
            w = 0.05
            lo_a, hi_a = center[i] - w * box[i], center[i] + w * box[i]
            lo_b, hi_b = center[j] - w * box[j], center[j] + w * box[j]
        a, b = np.linspace(lo_a, hi_a, fine), np.linspace(lo_b, hi_b, fine)
        out.append(
            SliceBasin(
                (i, j),
                a,
                b,
                _grid_flights(aircraft, controller, center, i, j, a, b, check_inputs),
                input_policy,
            )
        )
    if path is not None:
        try:
            with atomic_path(path) as tmp, open(tmp, "wb") as fh:
                np.savez_compressed(
                    fh,
                    **{
                        f"{p}{k}": getattr(s, n)
                        for k, s in enumerate(out)
                        for p, n in (("a", "a"), ("b", "b"), ("in", "inside"))
                    },
                )
        except OutputError:
            pass
    return out


def roa_figure(certificates, *, slices=None, fig=None, title=None):
    """Two panels, V–α and θ–q through the first certificate's x_a: the basin (``slices``)
    shaded, each certificate's boundary ``V = level`` drawn (its slice through x_a). Returns
    the Figure."""
    import matplotlib.pyplot as plt
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    certs = list(certificates)
    if fig is None:
        fig = plt.figure(figsize=(10.5, 4.4), layout="constrained")
    axs = fig.subplots(1, 2)
    center = np.asarray(certs[0].center, float) if certs else np.zeros(4)
    handles = []
    for k, (i, j) in enumerate(SLICES):
        ax = axs[k]
        sb = slices[k] if slices is not None else None
        if sb is not None:
            a, b = sb.a, sb.b
        else:
            ext = _extent(certs, i, j)
            a = np.linspace(center[i] - ext[0], center[i] + ext[0], 241)
            b = np.linspace(center[j] - ext[1], center[j] + ext[1], 241)
        A, B = np.meshgrid(a, b)
        sa, sbs = _SCALE[i], _SCALE[j]
        if sb is not None:
            ax.contourf(A * sa, B * sbs, sb.inside.astype(float), levels=[0.5, 1.5], colors=["#cfe3f5"])
            ax.contour(
                A * sa, B * sbs, sb.inside.astype(float), levels=[0.5], colors=["#7aa6cc"], linewidths=0.8
            )
        for c in certs:
            X = np.tile(np.asarray(c.center, float), (A.size, 1))
            X[:, i], X[:, j] = A.ravel(), B.ravel()
            inside = c.contains(X)
            colour, ls = _STYLE.get(c.method, ("black", "-"))
            if inside.any():
                # the boundary V = level (smooth), and where a domain cuts the set, the domain's edge
                v = np.asarray(c.V(X), float) - c.level
                scale = np.max(np.abs(v[inside])) + 1e-300
                v = np.where(inside, v, np.maximum(v, scale * 1e-3)).reshape(A.shape)
                ax.contour(A * sa, B * sbs, v, levels=[0.0], colors=[colour], linestyles=[ls], linewidths=1.6)
        ax.plot(center[i] * sa, center[j] * sbs, "k+", ms=8)
        ax.set_xlabel(_NAMES[i])
        ax.set_ylabel(_NAMES[j])
        ax.grid(alpha=0.3)
    if slices is not None:
        handles.append(
            Patch(facecolor="#cfe3f5", edgecolor="#7aa6cc", label=f"basin ({slices[0].input_policy})")
        )
    for c in certs:
        colour, ls = _STYLE.get(c.method, ("black", "-"))
        frac = "" if c.basin_fraction is None else f", {100 * c.basin_fraction:.1f} % of basin"
        handles.append(Line2D([], [], color=colour, ls=ls, label=f"{c.method} ({c.guarantee}{frac})"))
    if handles:
        fig.legend(handles=handles, loc="outside lower center", ncols=min(3, len(handles)), fontsize=9)
    if title is None and certs:
        title = f"{certs[0].fcm}: regions of attraction, input policy '{certs[0].input_policy}'"
    if title:
        fig.suptitle(title, fontsize=11)
    return fig


def _extent(certs, i, j):
    ext = np.array([1e-3, 1e-3])
    for c in certs:
        if c.V_spec["kind"] == "quadratic":
            Pinv = np.linalg.inv(np.asarray(c.V_spec["P"], float))
            h = np.sqrt(max(c.level, 0.0) * np.diag(Pinv))
            ext = np.maximum(ext, 1.3 * h[[i, j]])
        else:
            ext = np.maximum(ext, np.asarray(c.box, float)[[i, j]])
    return ext
