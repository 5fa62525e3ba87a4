"""``trim``, ``linearize``, ``design`` and ``aux``: trim, linear model, controllers, FCMs."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer
from rich.markup import escape

from ..errors import TrustUAVError
from ._common import (
    AircraftOpt,
    ControllersOpt,
    JsonOpt,
    Table,
    _aircraft,
    _command,
    _controllers,
    _emit,
    _finite,
    _matrix,
    _vec,
    app,
    err,
    out,
)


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
    from ..model.trim import trim as trim_fn

    _finite(airspeed, "--airspeed")
    _finite(gamma, "--gamma")
    ac = _aircraft(aircraft)
    op = trim_fn(ac, airspeed, gamma)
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
        ("V", "alpha", "theta", "q", *ac.input_names),
        [*op.state, *op.input],
        ("m/s", "rad", "rad", "rad/s", *("" if u == "-" else u for u in ac.model.input_units)),
    ):
        t.add_row(f"{name} ({unit})" if unit else name, f"{v:.7g}")
    t.add_row("residual ‖f‖", f"{op.residual_norm:.2e}")
    out.print(t)


# --------------------------------------------------------------------------- linearize
@app.command()
@_command
def linearize(
    at: Annotated[
        str | None,
        typer.Option(
            "--at",
            help="'paper' (the paper's reference point) or 'trim'; default: the paper's point on the "
            "paper's MAV, the level trim at the envelope's middle airspeed on another aircraft.",
        ),
    ] = None,
    airspeed: Annotated[
        float | None,
        typer.Option(
            "--airspeed", help="Airspeed for --at trim, m/s (default: 21.021, or the envelope's middle)."
        ),
    ] = None,
    gamma: Annotated[
        float | None, typer.Option("--gamma", help="Flight-path angle for --at trim, rad (default: 0).")
    ] = None,
    aircraft: AircraftOpt = None,
    as_json: JsonOpt = False,
):
    """Linearise the aircraft (A, B) at the paper's reference point or at a trim."""
    from ..model.linearize import linearize as lin
    from ..model.paper_data import default_airspeed, default_point, require_paper_structure
    from ..model.trim import trim as trim_fn

    if at is not None and at not in ("paper", "trim"):
        raise TrustUAVError(f"--at must be 'paper' or 'trim', got {at!r}")
    if at != "trim" and (airspeed is not None or gamma is not None):
        raise TrustUAVError(
            "--airspeed and --gamma apply to --at trim only; --at paper is the paper's fixed point"
        )
    airspeed = None if airspeed is None else _finite(airspeed, "--airspeed")
    gamma = 0.0 if gamma is None else _finite(gamma, "--gamma")
    ac = _aircraft(aircraft)
    if at == "trim":
        op = trim_fn(ac, default_airspeed(ac) if airspeed is None else airspeed, gamma)
        x, u = op.state, op.input
    else:
        if at == "paper":
            require_paper_structure(
                ac, "--at paper (the paper's reference point)", "use --at trim [--airspeed V]"
            )
        x, u, _ = default_point(ac)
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
    for col in ("", "V", "alpha", "theta", "q", "", *ac.input_names):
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
    count: Annotated[
        int | None,
        typer.Option("--count", help="lfc: how many family members to draw (1 to 1000; default 1)."),
    ] = None,
    seed: Annotated[
        int | None, typer.Option("--seed", help="lfc: random seed of the draw, >= 0 (default 0).")
    ] = None,
    best: Annotated[
        bool, typer.Option("--best", help="lfc: keep only the member with the smallest κ.")
    ] = False,
    robust_method: Annotated[
        str | None, typer.Option("--robust-method", help="robust: YT or KNV0 (default: YT).")
    ] = None,
    q: Annotated[
        str | None,
        typer.Option(
            "--q",
            help="lqr: Q, 4 numbers (the diagonal), 16 (row by row) or 4 rows split by ';' (default: I).",
        ),
    ] = None,
    r: Annotated[
        str | None,
        typer.Option(
            "--r",
            help="lqr: R, 2 numbers (the diagonal), 4 (row by row) or 2 rows split by ';' (default: I).",
        ),
    ] = None,
    allow_unstable: Annotated[
        bool,
        typer.Option("--allow-unstable", help="Accept poles outside the open left half plane."),
    ] = False,
    save: Annotated[
        Path | None, typer.Option("--save", help="Write the controllers to this TOML file.")
    ] = None,
    force: Annotated[bool, typer.Option("--force", help="Overwrite --save's file if it exists.")] = False,
    at: Annotated[
        str | None,
        typer.Option(
            "--at",
            help="Reference point: 'paper', 'trim' (at --airspeed, --gamma) or a file with x and u; "
            "default: 'paper' on the paper's MAV, the level trim at the envelope's middle on another.",
        ),
    ] = None,
    airspeed: Annotated[
        float | None, typer.Option("--airspeed", help="Airspeed of --at trim, m/s [default: 21.021].")
    ] = None,
    gamma: Annotated[
        float | None, typer.Option("--gamma", help="Flight-path angle of --at trim, rad [default: 0].")
    ] = None,
    aircraft: AircraftOpt = None,
    as_json: JsonOpt = False,
):
    """Design state-feedback controllers on the model's own linearisation at a reference point.

    At the paper's point (default) each gain flies its own FCM; at an exact trim (--at trim)
    every gain's auxiliary equilibrium is that trim (the gain-scheduled design)."""
    from .._io import check_output
    from ..controllers.files import save_controllers
    from ..controllers.methods import METHODS
    from ..controllers.methods import design as design_fn

    if method not in METHODS:
        raise TrustUAVError(f"--method must be one of {', '.join(METHODS)}, got {method!r}")
    if save is not None:
        check_output(save, overwrite=force, arg="--save")
    Q = None if q is None else _matrix(q, 4, "--q")
    R = None if r is None else _matrix(r, 2, "--r")
    from ..synthesis import reference_model

    model = reference_model(_aircraft(aircraft), at, airspeed=airspeed, gamma=gamma)
    cs = design_fn(
        method,
        model,
        poles=poles,
        count=count,
        seed=seed,
        best=best,
        Q=Q,
        R=R,
        robust_method=robust_method,
        allow_unstable=allow_unstable,
    )
    if save is not None:
        save_controllers(cs, save, overwrite=force)
    if as_json:
        _emit({"controllers": [{"name": c.name, **c.summary()} for c in cs]})
        return
    t = Table(title=escape(f"{method} design" + (f", poles {poles}" if poles else "")))
    s0, s1 = cs[0].aircraft.input_symbols if cs else ("CT", "δe")
    for col in ("name", f"gain G (rows {s0}, {s1})", "poles placed", "κ(V)", "R/κ"):
        t.add_column(col)
    for c in cs:
        g = "\n".join(_vec(row) for row in c.gain)
        p = ", ".join(f"{z.real:.4g}{z.imag:+.4g}j" for z in c.poles)
        t.add_row(escape(c.name), g, p, f"{c.kappa:.4g}", f"{c.bauer_fike_radius:.4g}")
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
    from ..analysis.equilibria import LABEL_NOTE, auxiliary_equilibrium

    _finite(hold_tolerance, "--hold-tol")
    if not hold_tolerance >= 0:
        raise TrustUAVError(f"--hold-tol must be zero or positive, got {hold_tolerance:g} rad")
    ac = _aircraft(aircraft)
    cs = _controllers(controllers, ac)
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
        "inputs",
    ):
        t.add_column(col, justify="right")
    for n, f in fcms.items():
        t.add_row(
            escape(n),
            f"{f.state[0]:.4f}",
            f"{f.state[1]:.5f}",
            f"{f.state[2]:.5f}",
            f"{f.gamma:.5f}",
            f.fcm,
            f.paper_label,
            _vec(f.linear_prediction),
            "within limits" if f.within_limits else "[red]OUTSIDE LIMITS[/]",
        )
    out.print(t)
    out.print(LABEL_NOTE)
    for n, f in fcms.items():
        if not f.within_limits:
            bad = ", ".join(
                f"{k} = {v:.5g} (outside by {d:.3g})"
                for k, v, d in zip(ac.input_names, f.input, f.input_violation)
                if d > 0
            )
            err.print(
                "[yellow]warning:[/] "
                + escape(
                    f"{n}: the FCM needs {bad}, outside the aircraft's input limits: it cannot be flown"
                ),
                highlight=False,
                soft_wrap=True,
            )
