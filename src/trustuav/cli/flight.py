"""``simulate``, ``trust`` and ``reproduce``: flights, switches and the paper's case study."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import numpy as np
import typer
from rich.markup import escape
from rich.table import Table

from ..errors import TrustUAVError
from ._common import (
    AircraftOpt,
    ControllersOpt,
    JsonOpt,
    _aircraft,
    _command,
    _controllers,
    _emit,
    _floats,
    _pick,
    app,
    err,
    out,
)


# --------------------------------------------------------------------------- simulate
@app.command()
@_command
def simulate(
    controller: Annotated[str, typer.Option("--controller", help="The controller flying from t = 0.")] = "G3",
    switch: Annotated[
        list[str] | None, typer.Option("--switch", help="CHILD@T_D, e.g. G1@3.0; repeatable.")
    ] = None,
    x0: Annotated[str | None, typer.Option("--x0", help="V,alpha,theta,q (default: the paper's x0).")] = None,
    t_final: Annotated[float, typer.Option("--t-final", help="End time, s.")] = 10.0,
    dt: Annotated[float, typer.Option("--dt", help="Output spacing, s.")] = 0.01,
    at: Annotated[str | None, typer.Option("--at", help="Report only these times, e.g. 5,10.")] = None,
    saturate: Annotated[
        bool, typer.Option("--saturate", help="Clip inputs to the aircraft's limits.")
    ] = False,
    bound: Annotated[
        list[str] | None,
        typer.Option("--bound", help="Stop the run outside NAME=LO:HI, e.g. theta=-0.3:0.3; repeatable."),
    ] = None,
    rtol: Annotated[float, typer.Option("--rtol", help="Relative tolerance of the solver.")] = 1e-9,
    atol: Annotated[float, typer.Option("--atol", help="Absolute tolerance of the solver.")] = 1e-11,
    csv: Annotated[Path | None, typer.Option("--csv", help="Write the trajectory to this CSV file.")] = None,
    plot: Annotated[Path | None, typer.Option("--plot", help="Save a plot of the trajectory (PNG).")] = None,
    force: Annotated[bool, typer.Option("--force", help="Overwrite --csv/--plot files that exist.")] = False,
    controllers: ControllersOpt = "paper",
    aircraft: AircraftOpt = None,
    as_json: JsonOpt = False,
):
    """Fly the nonlinear closed loop, optionally switching controllers at decision times."""
    from ..aircraft import STATE_NAMES
    from ..paper import paper_x0
    from ..simulate import simulate as sim

    for p in (csv, plot):
        if p is not None and p.exists() and not force:
            raise TrustUAVError(f"{p} exists; choose another path or pass --force")
    lo, hi = np.full(4, -np.inf), np.full(4, np.inf)
    for b in bound or []:
        name, sep, rng = b.partition("=")
        lo_s, sep2, hi_s = rng.partition(":")
        if not (sep and sep2) or name not in STATE_NAMES:
            raise TrustUAVError(
                f"--bound must be NAME=LO:HI with NAME one of {', '.join(STATE_NAMES)}, got {b!r}"
            )
        i = STATE_NAMES.index(name)
        lo[i] = float(lo_s) if lo_s else -np.inf
        hi[i] = float(hi_s) if hi_s else np.inf
    ac = _aircraft(aircraft)
    cs = _controllers(controllers, ac)
    parent = _pick(cs, controller)
    switches = []
    for s in switch or []:
        name, sep, t = s.partition("@")
        if not sep:
            raise TrustUAVError(f"--switch must be CHILD@T_D like G1@3.0, got {s!r}")
        switches.append((_pick(cs, name), float(_floats(t, 1, "--switch time")[0])))
    x_init = paper_x0() if x0 is None else _floats(x0, 4, "--x0")
    at_times = None if at is None else _floats(at, None, "--at")
    grid = np.arange(0.0, t_final + 0.5 * dt, dt)
    if at_times is not None:
        grid = np.union1d(grid, at_times)
    traj = sim(
        ac,
        parent,
        x_init,
        t_final,
        switches=switches,
        timepts=grid,
        saturate=saturate,
        rtol=rtol,
        atol=atol,
        state_bounds=(lo, hi) if bound else None,
    )
    if csv is not None:
        traj.to_csv(csv, overwrite=force)
    if plot is not None:
        import matplotlib

        matplotlib.use("Agg")
        traj.plot().savefig(plot, dpi=120)
    if not traj.completed:
        err.print("[yellow]stopped early:[/] " + escape(traj.message), highlight=False, soft_wrap=True)
    if not traj.input_report.within_limits:
        ir = traj.input_report
        err.print(
            f"[yellow]inputs outside limits:[/] worst {ir.worst_input} by {ir.worst_violation:.4g} "
            f"at t = {ir.worst_time:.4g} s",
            highlight=False,
            soft_wrap=True,
        )
    shown = traj.sample(at_times) if at_times is not None else traj
    if as_json:
        _emit(shown.to_dict())
        return
    t = Table(title=escape(f"Closed loop {' → '.join(dict.fromkeys(traj.active))}: {traj.message}"))
    for col in (
        "t (s)",
        "V (m/s)",
        "α (rad)",
        "θ (rad)",
        "q (rad/s)",
        "CT",
        "δe (rad)",
        "X (m)",
        "h (m)",
        "active",
    ):
        t.add_column(col, justify="right")
    idx = (
        range(shown.time.size)
        if at_times is not None
        else np.unique(np.linspace(0, shown.time.size - 1, 11).astype(int))
    )
    for i in idx:
        t.add_row(
            f"{shown.time[i]:.3f}",
            *[f"{v:.6g}" for v in shown.states[i]],
            *[f"{v:.5g}" for v in shown.inputs[i]],
            f"{shown.X[i]:.2f}",
            f"{shown.h[i]:.3f}",
            shown.active[i],
        )
    out.print(t)
    for p in (csv, plot):
        if p is not None:
            out.print(escape(f"wrote {p}"))


# --------------------------------------------------------------------------- trust
@app.command()
@_command
def trust(
    parent: Annotated[
        str | None, typer.Option("--parent", help="The parent controller (flying at t_d).")
    ] = None,
    children: Annotated[
        str | None,
        typer.Option(
            "--children",
            help="Child candidates, e.g. G1,G4 (default: all others); "
            "with --auto, the set the parent is chosen from.",
        ),
    ] = None,
    auto: Annotated[bool, typer.Option("--auto", help="Choose the parent: smallest σmax(E) at t_d.")] = False,
    t_d: Annotated[float, typer.Option("--t-d", help="Decision time, s.")] = 3.0,
    x0: Annotated[str | None, typer.Option("--x0", help="V,alpha,theta,q (default: the paper's x0).")] = None,
    horizon: Annotated[
        float, typer.Option("--horizon", help="How long the child flies after t_d, s.")
    ] = 30.0,
    t_final: Annotated[
        float,
        typer.Option("--t-final", help="Length of the flights from x0 for the criterion windows, s."),
    ] = 20.0,
    input_policy: Annotated[
        str,
        typer.Option(
            "--input-policy",
            help="check (limits decide), saturate (fly clipped) or ignore (paper's Definition 5).",
        ),
    ] = "check",
    controllers: ControllersOpt = "paper",
    aircraft: AircraftOpt = None,
    as_json: JsonOpt = False,
):
    """Is the switch parent → child at t_d trustable? Criterion (eqs. 19-20) and verification."""
    from ..paper import paper_x0
    from ..trust import transcription

    if parent is None and not auto:
        raise TrustUAVError(
            "give --parent NAME, or --auto to choose the parent by the smallest σmax(E) at t_d"
        )
    if parent is not None and auto:
        raise TrustUAVError("--parent and --auto exclude each other")
    ac = _aircraft(aircraft)
    cs = _controllers(controllers, ac)
    kids = None if children is None else [k.strip() for k in children.split(",") if k.strip()]
    for n in ([parent] if parent else []) + (kids or []):
        _pick(cs, n)
    if auto and kids is not None:
        # --auto --children A,B,C: the parent is chosen among the named controllers.
        pool, kids = {n: cs[n] for n in kids}, None
    else:
        pool = cs if kids is None else {n: cs[n] for n in [parent, *kids]}
    x_init = paper_x0() if x0 is None else _floats(x0, 4, "--x0")
    tr = transcription(
        pool,
        x_init,
        t_d,
        parent=parent,
        children=kids,
        horizon=horizon,
        t_final=t_final,
        input_policy=input_policy,
    )
    if as_json:
        _emit(tr.to_dict())
        return
    t = Table(title=f"σmax(E) at t_d = {t_d} s, each controller flown from x0")
    t.add_column("controller")
    t.add_column("σmax(E)", justify="right")
    t.add_column("role")
    for n, sv in tr.sigma_max.items():
        t.add_row(
            n,
            f"{sv:.4f}",
            "parent" if n == tr.parent else ("child candidate" if n in tr.candidates else ""),
        )
    out.print(t)
    t = Table(title=f"Switch {tr.parent} → child at t_d = {t_d} s (input policy: {input_policy})")
    for col in ("child", "TTT eq.19", "SSTT eq.20", "verified", "max Re λ(A_G)", "final distance"):
        t.add_column(col)
    for n, c in tr.candidates.items():
        v = c.verification
        yes = lambda b: "[green]yes[/]" if b else "[red]no[/]"  # noqa: E731
        t.add_row(
            n,
            yes(c.ttt),
            yes(c.sstt),
            yes(v.verified),
            f"{v.max_real_eig:.3g}",
            f"{v.final_distance:.2e}",
        )
    out.print(t)
    for n, c in tr.candidates.items():
        out.print(f"{n}: " + escape(c.verification.reason), highlight=False, soft_wrap=True)
    for n, c in tr.candidates.items():
        if not c.agree:
            out.print(
                f"[yellow]{n}: the criterion says {'yes' if c.ttt else 'no'} but verification says "
                f"{'yes' if c.verification.verified else 'no'}[/]: " + escape(c.verification.reason),
                soft_wrap=True,
            )


# --------------------------------------------------------------------------- reproduce
@app.command()
@_command
def reproduce(
    out_dir: Annotated[
        Path, typer.Option("--out", help="Directory for results.json, figures and the report.")
    ] = Path("out"),
    force: Annotated[
        bool, typer.Option("--force", help="Overwrite an earlier reproduction in --out.")
    ] = False,
    aircraft: AircraftOpt = None,
):
    """Reproduce the paper's case study: Table 1, eq. 23, Figures 7-12 and a report."""
    from ..reproduce import reproduce as run

    res = run(out_dir, aircraft=_aircraft(aircraft), overwrite=force, console=err)
    out.print(
        f"wrote {len(res['files'])} files to {out_dir}/ in {res['wall_time_s']:.1f} s; "
        f"open {out_dir / 'report.html'}"
    )
