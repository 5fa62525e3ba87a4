"""``simulate``, ``trust`` and ``reproduce``: flights, switches and the paper's case study."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Annotated

import numpy as np
import typer
from rich.markup import escape

from ..errors import TrustUAVError
from ..options import DEFAULT_SOLVER
from ._common import (
    AircraftOpt,
    CertificatesOpt,
    CertifyOpt,
    ControllersOpt,
    JsonOpt,
    Table,
    XBoxOpt,
    _aircraft,
    _certificates,
    _command,
    _controllers,
    _emit,
    _finite,
    _floats,
    _pick,
    _positive,
    app,
    err,
    out,
)

DEFAULT_MAX_STEPS = DEFAULT_SOLVER.max_steps
"""The step budget per segment of :func:`trustuav.simulate`'s default."""
TRUST_DT = 0.01
"""The output spacing of :func:`trustuav.transcription`'s flights (its default ``dt``)."""


def _bound(b: str, names) -> tuple[int, float, float]:
    """``NAME=LO:HI`` (either side may be empty: no bound) as ``(index, lo, hi)``."""
    name, sep, rng = b.partition("=")
    lo_s, sep2, hi_s = rng.partition(":")
    name = name.strip()
    if not (sep and sep2) or name not in names:
        raise TrustUAVError(f"--bound must be NAME=LO:HI with NAME one of {', '.join(names)}, got {b!r}")
    vals = []
    for side, text, empty in (("LO", lo_s, -np.inf), ("HI", hi_s, np.inf)):
        if not text.strip():
            vals.append(empty)
            continue
        try:
            v = float(text)
        except ValueError:
            raise TrustUAVError(f"--bound {b!r}: {side} must be a number or empty, got {text!r}") from None
        if np.isnan(v):
            raise TrustUAVError(f"--bound {b!r}: {side} must be a number or empty, not nan")
        vals.append(v)
    if not vals[0] < vals[1]:
        raise TrustUAVError(f"--bound {b!r}: LO must be below HI")
    return names.index(name), vals[0], vals[1]


def _rows_at_round_times(time: np.ndarray, rows: int = 11) -> list[int]:
    """About ``rows`` sample indices at round times (0, 1, 2, ... or 0, 2, 4, ...) and the last."""
    t0, t1 = float(time[0]), float(time[-1])
    span = t1 - t0
    if span <= 0:
        return [0]
    raw = span / (rows - 1)
    mag = 10 ** np.floor(np.log10(raw))
    step = next(m * mag for m in (1, 2, 2.5, 5, 10) if m * mag >= raw - 1e-12 * mag)
    targets = np.arange(np.ceil(t0 / step - 1e-9) * step, t1 + 1e-9 * step, step)
    idx = []
    for tt in [*targets, t1]:
        # the last sample at the time nearest the target (the child's, at a switch time)
        k = int(np.argmin(np.abs(time - tt)))
        hits = np.flatnonzero(np.isclose(time, time[k], rtol=0, atol=1e-12))
        idx.append(int(hits[-1]))
    return sorted(set(idx))


def _progress():
    """A progress display on stderr: step, bar, count, elapsed time."""
    from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

    return Progress(
        TextColumn("[bold]{task.description}"),
        BarColumn(),
        TextColumn("{task.completed}/{task.total}"),
        TimeElapsedColumn(),
        console=err,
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
    rtol: Annotated[
        float, typer.Option("--rtol", help="Relative tolerance of the solver.")
    ] = DEFAULT_SOLVER.rtol,
    atol: Annotated[
        float, typer.Option("--atol", help="Absolute tolerance of the solver.")
    ] = DEFAULT_SOLVER.atol,
    max_steps: Annotated[
        int,
        typer.Option("--max-steps", help="Step budget of the solver per segment (between switches)."),
    ] = DEFAULT_MAX_STEPS,
    csv: Annotated[Path | None, typer.Option("--csv", help="Write the trajectory to this CSV file.")] = None,
    plot: Annotated[
        Path | None,
        typer.Option(
            "--plot", help="Save a plot of the trajectory; the suffix picks the format (.png, .pdf, .svg)."
        ),
    ] = None,
    force: Annotated[bool, typer.Option("--force", help="Overwrite --csv/--plot files that exist.")] = False,
    controllers: ControllersOpt = "paper",
    aircraft: AircraftOpt = None,
    as_json: JsonOpt = False,
):
    """Fly the nonlinear closed loop, optionally switching controllers at decision times."""
    from .._io import PLOT_SUFFIXES, atomic_path, check_output
    from ..analysis.simulate import simulate as sim
    from ..engine._status import Status
    from ..model.aircraft import STATE_NAMES
    from ..model.paper_data import default_x0

    # The output paths and what only the command line has (--at, --switch, --bound) are checked
    # here, before anything flies; the solver's options, --t-final and --dt by simulate itself,
    # also before it flies, in the flags' words (cli_flags).
    _positive(t_final, "--t-final", " s")  # --at and --switch are read against it below
    if csv is not None:
        check_output(csv, overwrite=force, arg="--csv")
    if plot is not None:
        check_output(plot, overwrite=force, arg="--plot", suffixes=PLOT_SUFFIXES)
    if csv is not None and plot is not None and csv.resolve() == plot.resolve():
        raise TrustUAVError(f"--csv and --plot are the same file {csv}; give two paths")
    lo, hi = np.full(4, -np.inf), np.full(4, np.inf)
    for b in bound or []:
        i, lo[i], hi[i] = _bound(b, STATE_NAMES)
    x_init = None if x0 is None else _floats(x0, 4, "--x0")
    at_times = None if at is None else _floats(at, None, "--at")
    if at_times is not None:
        if at_times.size == 0:
            raise TrustUAVError("--at names no time; give times like 5,10")
        if np.any(at_times < 0) or np.any(at_times > t_final):
            raise TrustUAVError(f"--at times must lie in [0, --t-final = {t_final:g}] s, got {at}")
    switch_specs = []
    for s in switch or []:
        name, sep, t = s.partition("@")
        if not sep:
            raise TrustUAVError(f"--switch must be CHILD@T_D like G1@3.0, got {s!r}")
        t_d = float(_floats(t, 1, f"--switch {s!r}: the time")[0])
        if not 0 < t_d < t_final:
            raise TrustUAVError(
                f"--switch {s!r}: the switch time must be after 0 and before --t-final = {t_final:g} s"
            )
        switch_specs.append((name.strip(), t_d))
    ac = _aircraft(aircraft)
    cs = _controllers(controllers, ac)
    x_init = default_x0(ac) if x_init is None else x_init
    parent = _pick(cs, controller)
    switches = [(_pick(cs, name), t_d) for name, t_d in switch_specs]
    traj = sim(
        ac,
        parent,
        x_init,
        t_final,
        switches=switches,
        dt=dt,
        extra_times=at_times,
        saturate=saturate,
        rtol=rtol,
        atol=atol,
        state_bounds=(lo, hi) if bound else None,
        max_steps=max_steps,
    )
    if csv is not None:
        with atomic_path(csv) as tmp:
            traj.to_csv(tmp, overwrite=True)
    if plot is not None:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig = traj.plot()
        try:
            with atomic_path(plot) as tmp:
                fig.savefig(tmp, dpi=120, format=plot.suffix.lstrip(".").lower())
        finally:
            plt.close(fig)
    why = traj.message
    if traj.status == Status.STEP_LIMIT:
        why = (
            f"the solver's step budget of {max_steps} steps per segment ran out at t = {traj.t_end:.4g} s, "
            "before --t-final; raise it with --max-steps, or loosen --rtol/--atol"
        )
    if not traj.completed:
        err.print("[yellow]stopped early:[/] " + escape(why), highlight=False, soft_wrap=True)
    if not traj.input_report.within_limits:
        ir = traj.input_report
        clipped = " (commanded; flown clipped to the limits, --saturate)" if ir.saturated else ""
        err.print(
            f"[yellow]inputs outside limits{clipped}:[/] worst {ir.worst_input} by {ir.worst_violation:.4g} "
            f"at t = {ir.worst_time:.4g} s",
            highlight=False,
            soft_wrap=True,
        )
    shown = traj.sample(at_times) if at_times is not None else traj
    if as_json:
        _emit(shown.to_dict())
        return
    t = Table(title=escape(f"Closed loop {' → '.join(dict.fromkeys(traj.active))}: {why}"))
    for col in (
        "t (s)",
        "V (m/s)",
        "α (rad)",
        "θ (rad)",
        "q (rad/s)",
        ac.input_symbols[0],
        f"{ac.input_symbols[1]} (rad)",
        "X (m)",
        "h (m)",
        "active",
    ):
        t.add_column(col, justify="right")
    idx = range(shown.time.size) if at_times is not None else _rows_at_round_times(shown.time)
    for i in idx:
        t.add_row(
            f"{shown.time[i]:.3f}",
            *[f"{v:.6g}" for v in shown.states[i]],
            *[f"{v:.5g}" for v in shown.inputs[i]],
            f"{shown.X[i]:.2f}",
            f"{shown.h[i]:.3f}",
            escape(shown.active[i]),
        )
    out.print(t)
    for p in (csv, plot):
        if p is not None:
            out.print(escape(f"wrote {p}"), highlight=False)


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
        float | None,
        typer.Option(
            "--t-final",
            help="Length of the flights from x0 for the criterion windows, s; after --t-d "
            "(default: 20, or --t-d + 10 when that is later).",
        ),
    ] = None,
    input_policy: Annotated[
        str,
        typer.Option(
            "--input-policy",
            help="check (limits decide), saturate (fly clipped) or ignore (paper's Definition 5).",
        ),
    ] = "check",
    controllers: ControllersOpt = "paper",
    aircraft: AircraftOpt = None,
    certify: CertifyOpt = False,
    certificates: CertificatesOpt = None,
    x_box: XBoxOpt = None,
    as_json: JsonOpt = False,
):
    """Is the switch parent → child at t_d trustable? Criterion (eqs. 19-20), verification, and
    (--certify) certification by the child's proof certificate."""
    from ..analysis.trust import transcription
    from ..model.paper_data import default_x0

    if parent is None and not auto:
        raise TrustUAVError(
            "give --parent NAME, or --auto to choose the parent by the smallest σmax(E) at t_d"
        )
    if parent is not None and auto:
        raise TrustUAVError("--parent and --auto exclude each other")
    # t_d, the horizon, t_final after t_d, the sample count, the input policy and the children
    # are checked by transcription itself, before it flies, in the flags' words (cli_flags).
    from .. import _checks as check

    if t_final is None:
        t_final = max(20.0, t_d + 10.0)
    longest = max(t_final, t_d + horizon)  # trust has no --dt: say so in the flags it has
    if math.isfinite(longest):  # a non-finite time is transcription's to refuse
        check.samples(
            longest / TRUST_DT + 1,
            f"a flight of {longest:g} s at trust's {TRUST_DT:g} s spacing",
            "shorten --t-d, --horizon or --t-final",
        )
    kids = None if children is None else [k.strip() for k in children.split(",") if k.strip()]
    if kids is not None and not kids:
        raise TrustUAVError(
            f"--children names no controller (got {children!r}); give names like G1,G4, or leave it out"
        )
    x_init = None if x0 is None else _floats(x0, 4, "--x0")
    ac = _aircraft(aircraft)
    cs = _controllers(controllers, ac)
    x_init = default_x0(ac) if x_init is None else x_init
    for n in ([parent] if parent else []) + (kids or []):
        _pick(cs, n)
    if auto and kids is not None:
        # --auto --children A,B,C: the parent is chosen among the named controllers.
        if len(kids) < 2:
            raise TrustUAVError(
                f"--auto --children chooses the parent among the controllers it names, and {kids[0]} alone "
                "leaves no child; name at least two (e.g. --children G1,G4), or leave --children out"
            )
        pool, kids = {n: cs[n] for n in kids}, None
    else:
        pool = cs if kids is None else {n: cs[n] for n in [parent, *kids]}
    from ._progress import phases

    with phases(as_json) as on_phase:
        certs, box = _certificates(certify, certificates, x_box, ac, pool, input_policy, on_phase)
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
        if certs is not None:
            from ..certify.switch import certify_transcription

            if on_phase is not None:
                on_phase("certifying the switches", None, None)
            tr = certify_transcription(tr, pool, certs, x_box=box)
    if as_json:
        _emit(tr.to_dict())
        return
    t = Table(title=f"σmax(E) at t_d = {t_d} s, each controller flown from x0")
    t.add_column("controller")
    t.add_column("σmax(E)", justify="right")
    t.add_column("role")
    for n, sv in tr.sigma_max.items():
        t.add_row(
            escape(n),
            f"{sv:.4f}",
            "parent" if n == tr.parent else ("child candidate" if n in tr.candidates else ""),
        )
    out.print(t)
    applies = tr.criterion
    eq = (
        "eq. 20, the parent is at steady state"
        if applies == "SSTT"
        else "eq. 19, the parent is in its transient"
    )
    out.print(
        escape(
            f"At t_d = {t_d} s the {applies} criterion applies "
            f"({eq}: ‖x_p(t_d) − x_a‖ = {tr.parent_distance:.2g}); ← marks its column below."
        ),
        highlight=False,
        soft_wrap=True,
    )
    t = Table(title=escape(f"Switch {tr.parent} → child at t_d = {t_d} s (input policy: {input_policy})"))
    mark = {"TTT": " ←" if applies == "TTT" else "", "SSTT": " ←" if applies == "SSTT" else ""}
    for col in (
        "child",
        f"TTT eq.19{mark['TTT']}",
        f"SSTT eq.20{mark['SSTT']}",
        "verified",
        "certified",
        "max Re λ(A_G) at the samples",
        "final distance",
    ):
        t.add_column(col)
    for n, c in tr.candidates.items():
        v = c.verification
        yes = lambda b: "[green]yes[/]" if b else "[red]no[/]"  # noqa: E731
        t.add_row(
            escape(n),
            yes(c.ttt),
            yes(c.sstt),
            yes(v.verified),
            "-" if v.certification is None else yes(v.certified),
            f"{v.max_real_eig:.3g}",
            f"{v.final_distance:.2e}",
        )
    out.print(t)
    for n, c in tr.candidates.items():
        out.print(escape(f"{n}: {c.verification.reason}"), highlight=False, soft_wrap=True)
        if c.verification.certification is not None:
            out.print(escape(f"{n}: {c.verification.certification.reason}"), highlight=False, soft_wrap=True)
    for n, c in tr.candidates.items():
        if not c.agree:
            out.print(
                f"[yellow]{escape(n)}: the {applies} criterion says {'yes' if c.qualifies else 'no'} but "
                f"verification says {'yes' if c.verification.verified else 'no'}[/]: "
                + escape(c.verification.reason),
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
    roa: Annotated[
        bool,
        typer.Option(
            "--roa/--no-roa",
            help="Regions of attraction of G1..G4 in the report (quadratic proofs: about a minute cold).",
        ),
    ] = True,
):
    """Reproduce the paper's case study: Table 1, eq. 23, Figures 7-12 and a report."""
    from .._io import check_output_dir
    from ..paper.reproduce import reproduce as run

    check_output_dir(out_dir, arg="--out")
    from ..paper.reproduce import OUTPUT_FILES

    existing = [f for f in OUTPUT_FILES if (out_dir / f).exists()]
    if existing and not force:
        raise TrustUAVError(
            f"{out_dir}/ already holds {', '.join(existing)}; pass --force to replace them, "
            "or choose another --out"
        )
    import time

    t_start = time.perf_counter()
    with _progress() as prog:
        task = prog.add_task("reproduce", total=1)

        def on_step(i: int, n: int, what: str) -> None:
            prog.update(task, total=n, completed=i, description=escape(what))

        res = run(out_dir, aircraft=_aircraft(aircraft), overwrite=True, on_step=on_step, roa=roa)
        prog.update(task, completed=prog.tasks[0].total, description="done")
    out.print(
        escape(
            f"wrote {sum(1 for p in out_dir.rglob('*') if p.is_file())} files to {out_dir}/ in "
            f"{time.perf_counter() - t_start:.1f} s (computing {res['wall_time_s']:.1f} s); "
            f"open {out_dir / 'report.html'}"
        )
    )


# --------------------------------------------------------------------------- study
@app.command()
@_command
def study(
    aircraft: Annotated[Path, typer.Option("--aircraft", help="The aircraft TOML file (any structure).")],
    airspeed: Annotated[float, typer.Option("--airspeed", help="Airspeed the library is designed at, m/s.")],
    out_dir: Annotated[Path, typer.Option("--out", help="The study's folder (written as a unit).")],
    climb: Annotated[
        float | None,
        typer.Option(
            "--climb",
            help="γ* of the climb FCM, rad (default: 1/4 of the steepest steady climb, at most 0.1).",
        ),
    ] = None,
    descend: Annotated[
        float | None,
        typer.Option(
            "--descend",
            help="γ* of the descent FCM, rad (default: 1/4 of the steepest steady descent, at least −0.1).",
        ),
    ] = None,
    force: Annotated[bool, typer.Option("--force", help="Replace an existing --out folder.")] = False,
    roa: Annotated[
        bool,
        typer.Option(
            "--roa/--no-roa",
            help="Regions of attraction of the three FCMs in the report, roa/ and certificates.json "
            "(quadratic proofs: minutes more cold).",
        ),
    ] = True,
    as_json: JsonOpt = False,
):
    """Study any aircraft: trim, a designed FCM library (hold, climb, descend), its trust matrix,
    a mission, each FCM's region of attraction, and one report.html."""
    from .._io import check_output_dir
    from ..paper.study import run_study
    from ._progress import phases

    _finite(airspeed, "--airspeed")
    check_output_dir(out_dir, arg="--out")
    if out_dir.exists() and any(out_dir.iterdir()) and not force:
        raise TrustUAVError(f"--out {out_dir}/ exists and is not empty; pass --force to replace it")
    _aircraft(aircraft)  # the file checked before anything is designed
    with phases(as_json) as on_phase:
        st = run_study(
            aircraft,
            airspeed,
            out_dir,
            climb=climb,
            descend=descend,
            force=force,
            roa=roa,
            on_phase=on_phase,
        )
    if as_json:
        _emit(st.to_dict())
        return
    m = st.matrix
    n = len(m.names)
    sstt = sum(bool(m.sstt[i][j]) for i in range(n) for j in range(n) if i != j)
    out.print(
        escape(
            f"{st.aircraft.name} ({st.aircraft.model.name}) at V = {airspeed:g} m/s: "
            f"{len(st.library.members)} FCMs designed, {sstt} of {n * (n - 1)} switches trustable "
            f"from steady state; mission {'completed' if st.mission.completed else 'not completed'}; "
            + (
                "regions of attraction left out (--no-roa). "
                if st.certificates is None
                else f"{sum(k.guarantee == 'proof' for k in st.regions)} proof certificates "
                f"(certificates.json). "
            )
            + f"Open {out_dir / 'report.html'}"
        )
    )
