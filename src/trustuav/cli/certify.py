"""``roa``: regions of attraction with proofs (or statistical guarantees) about each FCM's x_a."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer
from rich.markup import escape

from ..errors import TrustUAVError
from ._common import (
    AircraftOpt,
    JsonOpt,
    Table,
    _aircraft,
    _command,
    _controllers,
    _emit,
    _pick,
    app,
    err,
    out,
)
from ._progress import phases

ROA_METHODS = ("quadratic", "sos", "statistical", "all")
ALL = ("quadratic", "sos", "statistical")
"""What ``--method all`` computes: every method."""


def _files(names, policy) -> list[str]:
    return ["certificates.json", *[f"roa_{n}_{policy}.png" for n in names]]


@app.command()
@_command
def roa(
    out_dir: Annotated[Path, typer.Option("--out", help="Directory for certificates.json and the slices.")],
    controllers: Annotated[
        str,
        typer.Option(
            "--controllers",
            help="'paper' (G1..G4), 'library' (the shipped FCM library) or a controller TOML file.",
        ),
    ] = "paper",
    fcm: Annotated[
        str | None, typer.Option("--fcm", help="Only this controller (default: every one).")
    ] = None,
    method: Annotated[
        str,
        typer.Option(
            "--method",
            help="quadratic (a proof: V = eᵀPe, level proven by interval branch-and-bound on the full "
            "model), sos (a proof: a quartic V by SOS programming on a Taylor model, its level re-proved "
            "on the full model), statistical (a fitted set, scenario bound), or all (the three).",
        ),
    ] = "all",
    input_policy: Annotated[
        str,
        typer.Option(
            "--input-policy", help="check: the commands must stay within their limits too; ignore: not."
        ),
    ] = "check",
    samples: Annotated[
        int, typer.Option("--samples", help="States flown for the simulated basin (per FCM).")
    ] = 100_000,
    seed: Annotated[int, typer.Option("--seed", help="Seed of the basin's draws.")] = 0,
    aircraft: AircraftOpt = None,
    force: Annotated[bool, typer.Option("--force", help="Overwrite earlier results in --out.")] = False,
    as_json: JsonOpt = False,
):
    """Regions of attraction about each FCM's x_a: proven (quadratic, sos) or statistical sets, measured
    against the simulated basin; certificates.json and the V–α / θ–q slices go to --out."""
    from .._io import check_output_dir

    if method not in ROA_METHODS:
        raise TrustUAVError(f"--method must be one of {', '.join(ROA_METHODS)}, got {method!r}")
    if input_policy not in ("check", "ignore"):
        raise TrustUAVError(f"--input-policy must be check or ignore, got {input_policy!r}")
    if samples < 100:
        raise TrustUAVError(f"--samples must be at least 100, got {samples}")
    if seed < 0:
        raise TrustUAVError(f"--seed must be zero or positive, got {seed}")
    check_output_dir(out_dir, arg="--out")
    ac = _aircraft(aircraft)
    cs = _controllers(controllers, ac)
    if fcm is not None:
        cs = {fcm: _pick(cs, fcm)}
    existing = [f for f in _files(cs, input_policy) if (out_dir / f).exists()]
    if existing and not force:
        raise TrustUAVError(
            f"{out_dir}/ already holds {', '.join(existing)}; pass --force to replace them, "
            "or choose another --out"
        )
    methods = ALL if method == "all" else (method,)

    from .._io import atomic_path
    from ..certify.basin import simulate_basin
    from ..certify.certificate import save_certificates
    from ..certify.figures import roa_figure, slice_basins
    from ..certify.roa import region_of_attraction

    certs, missing = [], []
    with phases(as_json) as on_phase:
        for k, (name, c) in enumerate(cs.items()):
            say = (lambda text: on_phase(text, None, None)) if on_phase else (lambda text: None)
            say(f"{name} ({k + 1}/{len(cs)}): flying the basin, {samples} states")
            basin = simulate_basin(ac, c, samples=samples, input_policy=input_policy, seed=seed)
            mine = []
            for m in methods:
                say(f"{name} ({k + 1}/{len(cs)}): {m} certificate")
                try:
                    mine.append(
                        region_of_attraction(
                            ac,
                            c,
                            method=m,
                            input_policy=input_policy,
                            samples=samples,
                            seed=seed,
                            basin=basin,
                        )
                    )
                except TrustUAVError as e:
                    if m not in ("statistical", "sos") or method != "all":
                        raise
                    missing.append(str(e))  # a basin too small to fit: said, and the others go on
            say(f"{name} ({k + 1}/{len(cs)}): the slices")
            slices = slice_basins(ac, c, basin.center, basin.box, input_policy)
            fig = roa_figure(mine, slices=slices)
            out_dir.mkdir(parents=True, exist_ok=True)
            import matplotlib.pyplot as plt

            with atomic_path(out_dir / f"roa_{name}_{input_policy}.png") as tmp:
                fig.savefig(tmp, dpi=110)
            plt.close(fig)
            certs.extend(mine)
    dicts = [c.to_dict() for c in certs]
    save_certificates(certs, out_dir / "certificates.json")
    bad = [c for c in certs if c.guarantee == "proof" and c.failures]
    for text in missing:
        err.print("[yellow]note:[/] " + escape(text), highlight=False, soft_wrap=True)
    if as_json:
        _emit(dicts)
        if bad:
            raise typer.Exit(1)
        return
    t = Table(title=f"Regions of attraction, input policy '{input_policy}' ({out_dir}/certificates.json)")
    for col in ("FCM", "method", "guarantee", "basin %", "box %", "flown inside", "failures", "ε", "s"):
        t.add_column(col, justify="left" if col in ("FCM", "method", "guarantee") else "right")
    for c in certs:
        t.add_row(
            c.fcm,
            c.method,
            c.guarantee,
            "-" if c.basin_fraction is None else f"{100 * c.basin_fraction:.2f}",
            "-" if c.box_fraction is None else f"{100 * c.box_fraction:.4f}",
            str(c.samples),
            str(c.failures),
            "-" if c.epsilon is None else f"{c.epsilon:.2g}",
            f"{c.seconds:.1f}",
        )
    out.print(t)
    n_proof = sum(c.guarantee == "proof" for c in certs)
    out.print(
        f"states inside the proof sets that failed in the basin's flights: {sum(c.failures for c in bad)} "
        f"(of {sum(c.samples for c in certs if c.guarantee == 'proof')} flown, {n_proof} proof sets)"
    )
    if bad:
        out.print(
            "[bold red]a proof set holds a state that failed: "
            + ", ".join(f"{c.fcm} {c.method}" for c in bad)
        )
        raise typer.Exit(1)
