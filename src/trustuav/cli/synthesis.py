"""``synthesize``, ``synthesize-child`` and ``library build|matrix``: design for trust."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import numpy as np
import typer
from rich.markup import escape

from ..errors import TrustUAVError
from ._common import (
    AircraftOpt,
    CertificatesOpt,
    CertifyOpt,
    ControllersOpt,
    JsonOpt,
    Table,
    _aircraft,
    _certificates,
    _command,
    _controllers,
    _emit,
    _finite,
    _floats,
    _pick,
    _vec,
    app,
    out,
)
from ._progress import phases

library_app = typer.Typer(
    help="FCM libraries: build one from a spec, and its trust matrix.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)
app.add_typer(library_app, name="library")

GammaOpt = Annotated[float, typer.Option("--gamma", help="γ*, the flight-path angle to fly, rad (+ climbs).")]
PolesOpt = Annotated[
    str | None,
    typer.Option("--poles", help="Poles, e.g. '-5±5.5j,-2±2.5j' [default: the paper's G1/G2 poles]."),
]
RegionOpt = Annotated[
    str | None,
    typer.Option("--pole-region", help="Let the poles move in a box, e.g. 're=-6:-1.5,im=0.5:8'."),
]
SeedOpt = Annotated[int, typer.Option("--seed", help="Seed of the multistart, >= 0.")]
MultiOpt = Annotated[
    int, typer.Option("--multistart", help="Local searches from the best random draws (1 to 64).")
]
ObjOpt = Annotated[
    str, typer.Option("--objective", help="kappa (least κ(V)) or radius (largest Bauer–Fike radius R/κ).")
]
SaveOpt = Annotated[Path | None, typer.Option("--save", help="Write the controller to this TOML file.")]
ForceOpt = Annotated[bool, typer.Option("--force", help="Overwrite the output file if it exists.")]
X0Opt = Annotated[
    str | None,
    typer.Option(
        "--x0", help="Initial state V,alpha,theta,q [default: the paper's x0, or its offset from the trim]."
    ),
]


def _x0(text: str | None, aircraft) -> np.ndarray:
    from ..model.paper_data import default_x0

    return default_x0(aircraft) if text is None else _floats(text, 4, "--x0")


def _cover_states(cover: str, aircraft, exclude_gamma: float | None = None) -> np.ndarray:
    """Steady states of the controllers named by ``--cover``."""
    from ..analysis.equilibria import auxiliary_equilibrium
    from ..model.paper_data import is_paper_structure

    if cover == "none" or (cover in ("paper", "library") and not is_paper_structure(aircraft)):
        return np.zeros((0, 4))  # the shipped FCMs are the paper's MAV's: none to cover on another
    cs = _controllers(cover, aircraft)
    if len(cs) > 7:  # refused before their steady states are computed
        raise TrustUAVError(f"--cover gives {len(cs)} steady states; at most 7 (with x0) are covered")
    return np.array([auxiliary_equilibrium(c).state for c in cs.values()])


def _result_table(r, title: str) -> Table:
    c, f = r.controller, r.fcm
    t = Table(title=escape(title))
    t.add_column("quantity")
    t.add_column("value", justify="right")
    s0, s1 = c.aircraft.input_symbols
    rows = [
        ("γ* (rad)", f"{r.gamma_target:.6g}"),
        ("γ achieved (rad)", f"{f.gamma:.8f}"),
        ("FCM", f.fcm),
        ("x_a", _vec(f.state)),
        (f"input at x_a [{s0}, {s1}]", _vec(f.input)),
        ("climb rate (m/s)", f"{f.climb_rate:.4g}"),
        ("κ(V)", f"{c.kappa:.5g}"),
        ("Bauer–Fike radius R/κ", f"{c.bauer_fike_radius:.4g}"),
        (f"worst transient {s0}", f"{r.min_CT:.5g} (from start {r.min_CT_start}, t = {r.min_CT_time:.3g} s)"),
        ("starting states covered", str(r.starts.shape[0])),
        ("poles", ", ".join(f"{p.real:.4g}{p.imag:+.4g}j" for p in c.poles)),
        (f"gain G (rows {s0}, {s1})", "\n".join(_vec(row) for row in c.gain)),
        ("time (s)", f"{r.elapsed:.1f}"),
    ]
    for k, v in rows:
        t.add_row(k, escape(v))
    return t


# --------------------------------------------------------------------------- synthesize
@app.command()
@_command
def synthesize(
    gamma: GammaOpt,
    poles: PolesOpt = None,
    pole_region: RegionOpt = None,
    at: Annotated[
        str | None,
        typer.Option(
            "--at",
            help="Reference point: 'paper', 'trim' (at --airspeed and γ*) or a file with x, u "
            "[default: 'paper' on the paper's MAV, the level trim at the envelope's middle on another].",
        ),
    ] = None,
    airspeed: Annotated[
        float | None, typer.Option("--airspeed", help="Airspeed of --at trim, m/s [default: 21.021].")
    ] = None,
    cover: Annotated[
        str,
        typer.Option(
            "--cover",
            help="Controllers whose steady states the transients start from, beside x0: 'library', 'paper', "
            "'none' or a controller file.",
        ),
    ] = "library",
    x0: X0Opt = None,
    objective: ObjOpt = "kappa",
    multistart: MultiOpt = 3,
    seed: SeedOpt = 0,
    name: Annotated[str, typer.Option("--name", help="The controller's name.")] = "FCM",
    save: SaveOpt = None,
    force: ForceOpt = False,
    aircraft: AircraftOpt = None,
    as_json: JsonOpt = False,
):
    """Synthesise the LFC that flies γ* with both inputs within limits, at x_a and in its transients."""
    from .._io import check_output
    from ..controllers.files import save_controllers
    from ..synthesis import synthesize as synth
    from ..synthesis.fcm import _read_first

    _finite(gamma, "--gamma")
    if save is not None:
        check_output(save, overwrite=force, arg="--save")
    # What is read or parsed, checked before the progress line and any computation.
    ac = _aircraft(aircraft)
    x_start = _x0(x0, ac)
    _read_first(ac, None, at, poles, pole_region, None)
    with phases(as_json) as on_phase:
        if on_phase is not None:
            on_phase(f"the steady states of --cover {cover}", None, None)
        starts = np.vstack([x_start[None], _cover_states(cover, ac)])
        if starts.shape[0] > 8:
            raise TrustUAVError(
                f"--cover gives {starts.shape[0] - 1} steady states; at most 7 (with x0) are covered"
            )
        r = synth(
            ac,
            gamma,
            at=at,
            airspeed=airspeed,
            poles=poles,
            pole_region=pole_region,
            starts=starts,
            objective=objective,
            multistart=multistart,
            seed=seed,
            name=name,
            on_phase=on_phase,
        )
    if save is not None:
        save_controllers([r.controller], save, overwrite=force)
    if as_json:
        _emit(r.to_dict())
        return
    out.print(_result_table(r, f"FCM synthesis for γ* = {gamma:g} rad at {at}"))
    if save is not None:
        out.print(escape(f"saved to {save}"))


# --------------------------------------------------------------------------- child
def _window(text: str) -> tuple[float, float]:
    parts = text.split(":")
    if len(parts) != 2:
        raise TrustUAVError(f"--t-d-window must be LO:HI in seconds, e.g. 0:20, got {text!r}")
    try:
        return float(parts[0]), float(parts[1])
    except ValueError:
        raise TrustUAVError(f"--t-d-window must be LO:HI in seconds, e.g. 0:20, got {text!r}") from None


@app.command("synthesize-child")
@_command
def synthesize_child(
    parent: Annotated[str, typer.Option("--parent", help="The parent, by name in --controllers.")],
    gamma: GammaOpt,
    controllers: ControllersOpt = "paper",
    x0: X0Opt = None,
    t_d_window: Annotated[str, typer.Option("--t-d-window", help="Decision-time window LO:HI, s.")] = "0:20",
    t_d_step: Annotated[float, typer.Option("--t-d-step", help="Spacing of the decision times, s.")] = 1.0,
    poles: PolesOpt = None,
    pole_region: RegionOpt = None,
    objective: ObjOpt = "kappa",
    multistart: MultiOpt = 3,
    seed: SeedOpt = 0,
    name: Annotated[str, typer.Option("--name", help="The child's name.")] = "child",
    save: SaveOpt = None,
    force: ForceOpt = False,
    aircraft: AircraftOpt = None,
    as_json: JsonOpt = False,
):
    """Synthesise a child for a parent (eq. 22) trusted from the most decision times in a window.

    Without --poles or --pole-region the child's poles move in re=-6:-1, im=0.5:8."""
    from .._io import check_output
    from ..controllers.files import save_controllers
    from ..synthesis import synthesize_child as synth_child

    _finite(gamma, "--gamma")
    if save is not None:
        check_output(save, overwrite=force, arg="--save")
    ac = _aircraft(aircraft)
    cs = _controllers(controllers, ac)
    p = _pick(cs, parent)
    given = {n: c for n, c in cs.items() if n != parent}
    with phases(as_json) as on_phase:
        r = synth_child(
            p,
            gamma,
            x0=_x0(x0, ac),
            window=_window(t_d_window),
            t_d_step=t_d_step,
            poles=poles,
            pole_region=pole_region,
            objective=objective,
            multistart=multistart,
            seed=seed,
            name=name,
            given=given or None,
            on_phase=on_phase,
        )
    if save is not None:
        save_controllers([r.synthesis.controller], save, overwrite=force)
    if as_json:
        _emit(r.to_dict())
        return
    out.print(_result_table(r.synthesis, f"Child of {parent} for γ* = {gamma:g} rad (eq. 22)"))
    t = Table(
        title=escape(f"Switch {parent} → child verified, {r.t_d.size} decision times in {t_d_window} s")
    )
    t.add_column("child")
    t.add_column("fraction verified", justify="right")
    t.add_row("synthesised child (eq. 22)", f"{r.fraction:.3f}")
    t.add_row("plain synthesis at γ* (before)", f"{r.fraction_before:.3f}")
    t.add_row(escape(f"best given gain ({r.best_given[0]})"), f"{r.best_given[1]:.3f}")
    out.print(t)
    out.print(f"eq. 22: max σmax(E_child)/σmax(E_parent) along the parent's path = {r.eq22_ratio:.6f}")
    if save is not None:
        out.print(escape(f"saved to {save}"))


# --------------------------------------------------------------------------- library
@library_app.command("build")
@_command
def library_build(
    spec: Annotated[
        Path, typer.Argument(help="Library spec TOML (e.g. src/trustuav/data/fcm-library-spec.toml).")
    ],
    out_path: Annotated[Path, typer.Option("--out", help="Write the library (a controller file) here.")],
    force: ForceOpt = False,
    aircraft: AircraftOpt = None,
    as_json: JsonOpt = False,
):
    """Design every FCM of a spec and write the library with each controller's FCM."""
    from .._io import check_output
    from ..synthesis.library import build_library, load_spec, save_library

    check_output(out_path, overwrite=force, arg="--out")
    sp = load_spec(spec)
    with phases(as_json) as on_phase:
        lib = build_library(sp, _aircraft(aircraft), on_phase=on_phase)
    save_library(lib, out_path, overwrite=force)
    rows = lib.table()
    if as_json:
        _emit({"members": rows, "passes": lib.passes, "consistent": lib.consistent, "elapsed_s": lib.elapsed})
        return
    t = Table(title=escape(f"FCM library from {spec} ({lib.passes} passes, {lib.elapsed:.0f} s)"))
    s0, s1 = lib.members[0].controller.aircraft.input_symbols
    for col in (
        "name",
        "γ*",
        "γ achieved",
        "FCM",
        "V_a (m/s)",
        "climb rate (m/s)",
        f"[{s0}, {s1}] at x_a",
        "κ",
        f"worst {s0}",
    ):
        t.add_column(col, justify="right")
    for r in rows:
        t.add_row(
            escape(r["name"]),
            f"{r['gamma_target']:.4g}",
            f"{r['gamma']:.6f}",
            r["fcm"],
            f"{r['state'][0]:.4f}",
            f"{r['climb_rate']:.4f}",
            _vec(r["input"]),
            f"{r['kappa']:.4g}",
            f"{r['min_CT']:.4g}",
        )
    out.print(t)
    if not lib.consistent:
        out.print(
            "[yellow]warning:[/] the last pass moved a steady state; rerun with more passes", highlight=False
        )
    out.print(escape(f"saved to {out_path}"))


def _grid(text: str | None):
    from ..synthesis.library import DEFAULT_TD_GRID

    if text is None:
        return np.asarray(DEFAULT_TD_GRID)
    parts = text.split(":")
    if len(parts) == 3:
        try:
            a, b, s = (float(v) for v in parts)
        except ValueError:
            raise TrustUAVError(f"--t-d must be LO:HI:STEP or comma-separated times, got {text!r}") from None
        if not (0 < a <= b and s > 0) or (b - a) / s > 400:
            raise TrustUAVError(f"--t-d {text!r} must have 0 < LO <= HI, STEP > 0 and at most 400 times")
        return np.arange(a, b + 1e-9, s)
    return _floats(text, None, "--t-d", max_count=400)


@library_app.command("matrix")
@_command
def library_matrix(
    library: Annotated[
        str, typer.Argument(help="A library or controller file, 'library' (shipped) or 'paper'.")
    ],
    x0: X0Opt = None,
    t_d: Annotated[
        str | None, typer.Option("--t-d", help="Decision times LO:HI:STEP or a list, s [default: 1:20:1].")
    ] = None,
    input_policy: Annotated[str, typer.Option("--input-policy", help="check, saturate or ignore.")] = "check",
    plot: Annotated[Path | None, typer.Option("--plot", help="Draw the matrix as a heat map (PNG).")] = None,
    certify: CertifyOpt = False,
    certificates: CertificatesOpt = None,
    force: ForceOpt = False,
    aircraft: AircraftOpt = None,
    as_json: JsonOpt = False,
):
    """Trust matrix: SSTT verdict and TTT fraction for every ordered pair (row parent, column child);
    with --certify or --certificates, which switches are certified by the child's proof certificate."""
    from .._io import PLOT_SUFFIXES, check_output
    from ..synthesis.library import matrix_arguments, trust_matrix

    if plot is not None:
        check_output(plot, overwrite=force, arg="--plot", suffixes=PLOT_SUFFIXES)
    ac = _aircraft(aircraft)
    cs = _controllers(library, ac)
    # x0 in the envelope, the decision times and the matrix's size: before the progress line
    cs, x_init, grid = matrix_arguments(cs, None, _x0(x0, ac), _grid(t_d), input_policy=input_policy)
    with phases(as_json) as on_phase:
        certs, _ = _certificates(certify, certificates, None, ac, cs, input_policy, on_phase)
        if on_phase is not None:
            n = len(cs)
            on_phase(f"flying {n * (n - 1) * (len(grid) + 1)} switches of {n} controllers", None, None)
        tm = trust_matrix(cs, None, x_init, grid, input_policy=input_policy, certificates=certs)
        if plot is not None:
            if on_phase is not None:
                on_phase("drawing the matrix", None, None)
            tm.plot(plot, overwrite=force)
    if as_json:
        _emit(tm.to_dict())
        return
    names = tm.names
    head = "SSTT (cert: certified) / TTT fraction" if tm.sstt_certified is not None else "SSTT / TTT fraction"
    t = Table(title=escape(f"Trust matrix of {library}: {head} (row parent, column child)"))
    t.add_column("parent \\ child")
    for n in names:
        t.add_column(escape(n), justify="center")
    for i, n in enumerate(names):
        cells = []
        for j in range(len(names)):
            if i == j:
                cells.append("—")
            else:
                mark = "✓" if tm.sstt[i][j] else "✗"
                if tm.sstt_certified is not None and tm.sstt_certified[i][j]:
                    mark += " cert"
                cells.append(f"{mark} {tm.ttt_fraction[i][j]:.2f}")
        t.add_row(escape(n), *cells)
    out.print(t)
    if tm.sstt_certified_count is None:
        cert_text = "certified: not asked (--certify or --certificates)"
    else:
        cert_text = (
            f"SSTT certified {tm.sstt_certified_count} of {tm.sstt_verified} verified "
            "(the flight ended inside the child's proof certificate)"
        )
    out.print(
        f"SSTT verified {tm.sstt_verified} of {tm.sstt_pairs}; "
        f"mean TTT fraction {tm.ttt_mean:.3f} over "
        f"{len(tm.t_d)} decision times ({input_policy}); " + cert_text
    )
    for n, c in (tm.certificates or {}).items():
        if "reason" in c:
            out.print(escape(f"{n}: {c['reason']}"), highlight=False, soft_wrap=True)
    bad = [n for n, f in tm.fcm.items() if not f["within_limits"]]
    if bad:
        out.print(escape(f"warning: the steady inputs of {', '.join(bad)} are outside the limits"))
    if plot is not None:
        out.print(escape(f"plot saved to {plot}"))
