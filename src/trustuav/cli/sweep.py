"""``sweep`` and ``sweep-report``: the criterion against verification over many initial conditions."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer
from rich.markup import escape

from ._common import (
    CertificatesOpt,
    CertifyOpt,
    JsonOpt,
    Table,
    XBoxOpt,
    _certificates,
    _command,
    _emit,
    app,
    err,
    out,
)
from ._progress import phases


@app.command("sweep")
@_command
def sweep(
    config: Annotated[Path, typer.Argument(help="Sweep configuration (TOML); see docs/sweeps.md.")],
    out_file: Annotated[Path, typer.Option("--out", help="Result file (NetCDF, .nc).")],
    workers: Annotated[
        int | None, typer.Option("--workers", help="Start a local Dask cluster of N worker processes.")
    ] = None,
    scheduler: Annotated[
        str | None, typer.Option("--scheduler", help="Use an existing Dask scheduler, e.g. tcp://host:8786.")
    ] = None,
    retries: Annotated[
        int, typer.Option("--retries", help="Retries of a chunk whose task or worker failed.")
    ] = 3,
    force: Annotated[
        bool, typer.Option("--force", help="Overwrite --out, and discard the parts of another configuration.")
    ] = False,
    progress: Annotated[
        bool, typer.Option("--progress/--no-progress", help="Progress bar on stderr (none under --json).")
    ] = True,
    certify: CertifyOpt = False,
    certificates: CertificatesOpt = None,
    x_box: XBoxOpt = None,
    as_json: JsonOpt = False,
):
    """Fly every switch from every initial condition at every t_d: eqs. 19-20 beside the verdict (NetCDF).

    Finished chunks are kept in OUT.parts/ as they complete: an interrupted sweep resumes when the
    same command runs again. A changed config is refused rather than mixed in."""
    from ..sweep.config import plan
    from ..sweep.run import check_run, check_store, run_sweep

    progress = progress and not as_json
    # Every argument, the config and the part folder are checked before the banner: a bad one is
    # one error line, and nothing has been computed or printed.
    check_run(out_file, workers=workers, scheduler=scheduler, force=force, retries=retries)
    p = plan(config)
    check_store(out_file.with_name(out_file.name + ".parts"), p, force=force)
    with phases(not progress) as on_phase:
        certs, box = _certificates(
            certify, certificates, x_box, p.aircraft, p.controllers, p.config.input_policy, on_phase
        )
    where = (
        "in-process" if workers is None and scheduler is None else (scheduler or f"{workers} local workers")
    )
    if progress:
        err.print(
            escape(
                f"sweep {config}: {p.x0.shape[0]} initial conditions x {p.t_d.size} t_d x "
                f"{len(p.pairs)} pairs = {p.n_trajectories} switches in {p.n_chunks} chunks, {where}"
            ),
            highlight=False,
        )
    try:
        res = run_sweep(
            p,
            out_file,
            workers=workers,
            scheduler=scheduler,
            force=force,
            progress=progress,
            retries=retries,
            certificates=certs,
            x_box=box,
        )
    except KeyboardInterrupt:
        err.print(
            escape(
                f"interrupted; the finished chunks are in {out_file}.parts/: run the same command to resume"
            ),
            highlight=False,
        )
        raise typer.Exit(130) from None
    ds = res.dataset()
    frac = ds["trustable"].mean("sample")
    n_ver, n_cert = int(ds["trustable"].sum()), int(ds["certified"].sum()) if "certified" in ds else 0
    asked = certs is not None
    if as_json:
        _emit(
            {
                "out": str(res.out),
                "seconds": res.seconds,
                "chunks": res.n_chunks,
                "chunks_run": res.ran,
                "n_samples": int(ds.sizes["sample"]),
                "t_d": ds["t_d"].values.tolist(),
                "trustable_fraction": {str(k): frac.sel(pair=k).values.tolist() for k in ds["pair"].values},
                "verified": n_ver,
                "certified": n_cert if asked else None,
                "certified_of_verified": (n_cert / n_ver if n_ver else None) if asked else None,
                "x_box": None if box is None else box.tolist(),
            }
        )
        return
    t = Table(title=f"trustable fraction of {ds.sizes['sample']} initial conditions")
    t.add_column("pair")
    for td in ds["t_d"].values:
        t.add_column(f"t_d = {td:g} s", justify="right")
    for k in ds["pair"].values:
        t.add_row(str(k), *(f"{v:.3f}" for v in frac.sel(pair=k).values))
    out.print(t)
    if asked:
        where = "" if box is None else f" from the box ±[{', '.join(f'{b:g}' for b in box)}]"
        share = f" ({100 * n_cert / n_ver:.1f} %)" if n_ver else ""
        out.print(
            escape(
                f"certified{where}: {n_cert} of the {n_ver} verified switches{share} (proof certificates)"
            ),
            highlight=False,
        )
    resumed = res.n_chunks - res.ran
    out.print(
        escape(
            f"wrote {res.out} ({res.n_chunks} chunks, {resumed} resumed) in {res.seconds:.1f} s; "
            f"next: trustuav sweep-report {res.out} --out DIR"
        )
    )


@app.command("sweep-report")
@_command
def sweep_report(
    result: Annotated[Path, typer.Argument(help="A sweep result (NetCDF) from 'trustuav sweep'.")],
    out_dir: Annotated[
        Path,
        typer.Option("--out", help="Folder for the figures, summary.json, explorer.html and index.html."),
    ],
    force: Annotated[bool, typer.Option("--force", help="Overwrite files that exist in --out.")] = False,
    as_json: JsonOpt = False,
):
    """Figures and summary.json of a sweep: the paper's criterion (eqs. 19-20) against verification.

    Trustable fraction against t_d per pair, the confusion matrix with precision and recall,
    2-D slices of the initial conditions coloured by verdict, explorer.html (an interactive,
    offline page: pick parent, child and t_d) and index.html linking them."""
    from .._io import check_output_dir
    from ..sweep.reporting import open_result, report

    check_output_dir(out_dir, arg="--out")
    ds = open_result(result)  # read and checked whole before the progress line
    with phases(as_json) as on_phase:
        summ = report(ds, out_dir, force=force, on_phase=on_phase)
    if as_json:
        _emit(summ)
        return
    c = summ["confusion"]
    f = lambda x: "n/a" if x is None else f"{x:.3f}"  # noqa: E731
    t = Table(title="the paper's criterion (TTT, or SSTT at steady state) against verification")
    for col in ("", "verified trustable", "verified not"):
        t.add_column(col, justify="right")
    t.add_row("predicted trustable", str(c["tp"]), str(c["fp"]))
    t.add_row("predicted not", str(c["fn"]), str(c["tn"]))
    out.print(t)
    out.print(
        escape(
            f"precision {f(c['precision'])}, recall {f(c['recall'])} "
            f"({summ['excluded_parent_not_reached']} left out: the parent left the envelope before t_d); "
            f"wrote {len(summ['figures'])} figures, summary.json, explorer.html and index.html to {out_dir}/"
        )
    )
    out.print(
        escape(f"explorer: {out_dir / 'explorer.html'} (one offline page: open it in a browser)"),
        highlight=False,
    )
