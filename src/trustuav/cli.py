"""The ``trustuav`` command line. Thin: parse, call the library, print.

Every command prints a human table by default and machine-readable JSON with ``--json``.
Errors go to stderr as one line naming the problem and the fix, with exit status 2.
"""

from __future__ import annotations

import json
import sys
import warnings
from functools import wraps
from pathlib import Path
from typing import Annotated

import numpy as np
import typer
from rich.console import Console
from rich.markup import escape
from rich.table import Table

from ._numerics import json_safe
from .errors import TrustUAVError

app = typer.Typer(
    help="Trustable controller switching between UAV flight control modes (Ashokkumar, York & Gruber 2017).",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)
# Piped output is not squeezed into 80 columns: tables stay readable in a log or a file.
out = Console(width=None if sys.stdout.isatty() else 150)
err = Console(stderr=True, width=None if sys.stderr.isatty() else 150)

AircraftOpt = Annotated[
    Path | None,
    typer.Option("--aircraft", help="Aircraft TOML file (default: the shipped langelaan-mav.toml)."),
]
JsonOpt = Annotated[bool, typer.Option("--json", help="Print JSON instead of a table.")]
ControllersOpt = Annotated[
    str, typer.Option("--controllers", help="'paper' (G1..G4) or a controller TOML file.")
]


def _floats(text: str, n: int | None, what: str) -> np.ndarray:
    try:
        vals = np.array([float(v) for v in text.replace(";", ",").split(",") if v.strip()])
    except ValueError:
        raise TrustUAVError(f"{what} must be comma-separated numbers, got {text!r}") from None
    if n is not None and vals.size != n:
        raise TrustUAVError(f"{what} needs {n} numbers, got {vals.size} in {text!r}")
    return vals


def _emit(obj) -> None:
    sys.stdout.write(json.dumps(json_safe(obj), indent=2, allow_nan=False) + "\n")


def _command(fn):
    """Turn library errors into one clear line on stderr and exit status 2."""

    @wraps(fn)
    def run(*args, **kwargs):
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            try:
                result = fn(*args, **kwargs)
            except TrustUAVError as e:
                err.print("[bold red]error:[/] " + escape(str(e)), highlight=False, soft_wrap=True)
                raise typer.Exit(2) from None
            finally:
                for w in caught:
                    if issubclass(w.category, UserWarning) and "trustuav" in str(w.filename):
                        err.print(
                            "[yellow]warning:[/] " + escape(str(w.message)),
                            highlight=False,
                            soft_wrap=True,
                        )
        return result

    return run


def _aircraft(path: Path | None):
    from .aircraft import load_aircraft

    return load_aircraft(path)


def _controllers(spec: str, aircraft):
    from .design import load_controllers

    return load_controllers(None if spec == "paper" else Path(spec), aircraft)


def _pick(controllers: dict, name: str):
    if name not in controllers:
        raise TrustUAVError(f"no controller named {name!r}; known: {', '.join(controllers)}")
    return controllers[name]


def _vec(v) -> str:
    return "[" + ", ".join(f"{x:.6g}" for x in v) + "]"


# --------------------------------------------------------------------------- trim
@app.command()
@_command
def trim(
    airspeed: Annotated[float, typer.Option("--airspeed", help="True airspeed, m/s.")] = 21.021,
    gamma: Annotated[float, typer.Option("--gamma", help="Flight-path angle, rad (+ climbs).")] = 0.0,
    aircraft: AircraftOpt = None,
    as_json: JsonOpt = False,
):
    """Trim for steady flight at an airspeed and flight-path angle."""
    from .trim import trim as trim_fn

    op = trim_fn(_aircraft(aircraft), airspeed, gamma)
    if as_json:
        _emit(
            {
                "state": op.state.tolist(),
                "input": op.input.tolist(),
                "residual_norm": op.residual_norm,
            }
        )
        return
    t = Table(title=f"Trim at V = {airspeed} m/s, γ = {gamma} rad")
    t.add_column("quantity")
    t.add_column("value", justify="right")
    for name, v, unit in zip(
        ("V", "alpha", "theta", "q", "CT", "delta_e"),
        [*op.state, *op.input],
        ("m/s", "rad", "rad", "rad/s", "", "rad"),
    ):
        t.add_row(f"{name} ({unit})" if unit else name, f"{v:.7g}")
    t.add_row("residual ‖f‖", f"{op.residual_norm:.2e}")
    out.print(t)


# --------------------------------------------------------------------------- linearize
@app.command()
@_command
def linearize(
    at: Annotated[
        str, typer.Option("--at", help="'paper' (the paper's reference point) or 'trim'.")
    ] = "paper",
    airspeed: Annotated[float, typer.Option("--airspeed", help="Airspeed for --at trim, m/s.")] = 21.021,
    gamma: Annotated[float, typer.Option("--gamma", help="Flight-path angle for --at trim, rad.")] = 0.0,
    aircraft: AircraftOpt = None,
    as_json: JsonOpt = False,
):
    """Linearise the aircraft (A, B) at the paper's reference point or at a trim."""
    from .linearize import linearize as lin
    from .paper import paper_reference
    from .trim import trim as trim_fn

    ac = _aircraft(aircraft)
    if at == "paper":
        x, u = paper_reference()
    elif at == "trim":
        op = trim_fn(ac, airspeed, gamma)
        x, u = op.state, op.input
    else:
        raise TrustUAVError(f"--at must be 'paper' or 'trim', got {at!r}")
    m = lin(ac, x, u)
    if as_json:
        _emit(
            {
                "A": m.A.tolist(),
                "B": m.B.tolist(),
                "state": m.x_ref.tolist(),
                "input": m.u_ref.tolist(),
                "f_ref": m.f_ref.tolist(),
            }
        )
        return
    t = Table(title=f"Linear model at x = {_vec(m.x_ref)}, u = {_vec(m.u_ref)}")
    for col in ("", "V", "alpha", "theta", "q", "", "CT", "delta_e"):
        t.add_column(col, justify="right")
    for i, name in enumerate(("V̇", "α̇", "θ̇", "q̇")):
        t.add_row(name, *[f"{v:.4f}" for v in m.A[i]], "", *[f"{v:.4f}" for v in m.B[i]])
    out.print(t)
    out.print(f"f(x, u) at this point = {_vec(m.f_ref)} (zero only at an exact equilibrium)")


# --------------------------------------------------------------------------- design
@app.command()
@_command
def design(
    poles: Annotated[
        str | None,
        typer.Option("--poles", help="Closed-loop poles, e.g. '-5+5.5j,-5-5.5j,-2±2.5j'."),
    ] = None,
    method: Annotated[str, typer.Option("--method", help="lfc, robust or lqr.")] = "lfc",
    count: Annotated[int, typer.Option("--count", help="lfc: how many family members to draw.")] = 1,
    seed: Annotated[int, typer.Option("--seed", help="lfc: random seed of the draw.")] = 0,
    best: Annotated[
        bool, typer.Option("--best", help="lfc: keep only the member with the smallest κ.")
    ] = False,
    robust_method: Annotated[str, typer.Option("--robust-method", help="robust: YT or KNV0.")] = "YT",
    q: Annotated[str | None, typer.Option("--q", help="lqr: diagonal of Q, 4 numbers.")] = None,
    r: Annotated[str | None, typer.Option("--r", help="lqr: diagonal of R, 2 numbers.")] = None,
    allow_unstable: Annotated[
        bool,
        typer.Option("--allow-unstable", help="Accept poles outside the open left half plane."),
    ] = False,
    save: Annotated[
        Path | None, typer.Option("--save", help="Write the controllers to this TOML file.")
    ] = None,
    force: Annotated[bool, typer.Option("--force", help="Overwrite --save's file if it exists.")] = False,
    aircraft: AircraftOpt = None,
    as_json: JsonOpt = False,
):
    """Design state-feedback controllers on the model's own linearisation at the paper's point."""
    from .design import design as design_fn
    from .design import save_controllers
    from .linearize import linearize as lin
    from .paper import paper_reference

    model = lin(_aircraft(aircraft), *paper_reference())
    cs = design_fn(
        method,
        model,
        poles=poles,
        count=count,
        seed=seed,
        best=best,
        Q=None if q is None else _floats(q, 4, "--q"),
        R=None if r is None else _floats(r, 2, "--r"),
        robust_method=robust_method,
        allow_unstable=allow_unstable,
    )
    if save is not None:
        save_controllers(cs, save, overwrite=force)
    if as_json:
        _emit({"controllers": [{"name": c.name, **c.summary()} for c in cs]})
        return
    t = Table(title=f"{method} design" + (f", poles {poles}" if poles else ""))
    for col in ("name", "gain G (rows CT, δe)", "poles placed", "κ(V)", "R/κ"):
        t.add_column(col)
    for c in cs:
        g = "\n".join(_vec(row) for row in c.gain)
        p = ", ".join(f"{z.real:.4g}{z.imag:+.4g}j" for z in c.poles)
        t.add_row(c.name, g, p, f"{c.kappa:.4g}", f"{c.bauer_fike_radius:.4g}")
    out.print(t)
    if save is not None:
        out.print(escape(f"saved to {save}"))


# --------------------------------------------------------------------------- aux
@app.command()
@_command
def aux(
    controllers: ControllersOpt = "paper",
    hold_tolerance: Annotated[
        float, typer.Option("--hold-tol", help="|γ| below this (rad) is a hold.")
    ] = 1e-3,
    aircraft: AircraftOpt = None,
    as_json: JsonOpt = False,
):
    """Auxiliary equilibria and flight control modes of each controller (paper Table 1)."""
    from .equilibria import LABEL_NOTE, auxiliary_equilibrium

    cs = _controllers(controllers, _aircraft(aircraft))
    fcms = {n: auxiliary_equilibrium(c, hold_tolerance=hold_tolerance) for n, c in cs.items()}
    if as_json:
        _emit({n: f.to_dict() for n, f in fcms.items()})
        return
    t = Table(title="Auxiliary equilibria x_a(G) (paper Table 1)")
    for col in (
        "G",
        "V_a (m/s)",
        "α_a (rad)",
        "θ_a (rad)",
        "γ (rad)",
        "FCM",
        "paper's label",
        "linear prediction",
    ):
        t.add_column(col, justify="right")
    for n, f in fcms.items():
        t.add_row(
            n,
            f"{f.state[0]:.4f}",
            f"{f.state[1]:.5f}",
            f"{f.state[2]:.5f}",
            f"{f.gamma:.5f}",
            f.fcm,
            f.paper_label,
            _vec(f.linear_prediction),
        )
    out.print(t)
    out.print(LABEL_NOTE)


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
    from .aircraft import STATE_NAMES
    from .paper import paper_x0
    from .simulate import simulate as sim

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
    from .paper import paper_x0
    from .trust import transcription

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
    from .reproduce import reproduce as run

    res = run(out_dir, aircraft=_aircraft(aircraft), overwrite=force, console=err)
    out.print(
        f"wrote {len(res['files'])} files to {out_dir}/ in {res['wall_time_s']:.1f} s; "
        f"open {out_dir / 'report.html'}"
    )


def main() -> None:  # pragma: no cover
    app()


if __name__ == "__main__":  # pragma: no cover
    main()
