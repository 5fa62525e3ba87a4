"""``mission``: fly a mission file under the supervisor and write its log, pictures and page."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer
from rich.markup import escape

from ._common import JsonOpt, Table, _command, _emit, app, err, out
from ._progress import phases, seconds_text


@app.command()
@_command
def mission(
    path: Annotated[Path, typer.Argument(help="Mission TOML file (see missions/).", show_default=False)],
    out_dir: Annotated[
        Path,
        typer.Option(
            "--out", help="Directory for events.jsonl, trajectory.csv, the pictures and mission.html."
        ),
    ] = Path("out/mission"),
    force: Annotated[
        bool, typer.Option("--force", help="Replace the files of an earlier run in --out.")
    ] = False,
    certificates: Annotated[
        Path | None,
        typer.Option(
            "--certificates",
            help="A certificates.json of trustuav roa (or its folder): a decision whose state is inside a "
            "candidate's proof certificate switches without flying. Replaces the file's [certificates].",
            show_default=False,
        ),
    ] = None,
    json_out: JsonOpt = False,
) -> None:
    """Fly a mission: the supervisor switches FCMs only where the switch verifies (or a proof
    certificate settles it), and logs why."""
    from .._io import check_output_dir
    from ..supervisor.mission import load_mission, run_mission
    from ..supervisor.outcomes import outcome_cells
    from ..supervisor.report import OUTPUT_FILES, write_outputs

    check_output_dir(out_dir, arg="--out")
    existing = [f for f in OUTPUT_FILES if (out_dir / f).exists()]
    if existing and not force:
        from ..errors import OutputError

        raise OutputError(f"{out_dir}/ already holds {', '.join(existing)}; pass --force to replace them")
    # every check of the file, before the progress line and the flight
    m = load_mission(path, certificates=certificates)
    with phases(json_out, counter=seconds_text) as on_phase:
        res = run_mission(m, on_phase=on_phase)
        if on_phase is not None:
            on_phase(f"writing the log, the pictures and the page to {out_dir}/", None, None)
        summ = write_outputs(res, out_dir, overwrite=force)
    if json_out:
        _emit(
            {k: v for k, v in summ.items() if k != "fcms"}
            | {"out": str(out_dir), "files": list(OUTPUT_FILES)}
        )
        return
    t = Table(title=f"mission {m.name}", show_lines=False)
    for c in ("t (s)", "event", "from", "to", "verified", "certified", "reason"):
        t.add_column(c, overflow="fold")
    for e in res.events:
        if e["kind"] == "check" and e["verified"]:
            continue  # the switch line that follows says it
        v = "" if e["verified"] is None else ("yes" if e["verified"] else "no")
        cz = e.get("certified")
        c = "" if cz is None else ("yes" if cz else "no")
        t.add_row(
            f"{e['t']:.4g}", e["kind"], str(e["from"]), str(e["to"] or ""), v, c, escape(e["reason"][:220])
        )
    out.print(t)
    outcomes = summ.get("instruction_outcomes", [])
    if outcomes:
        t = Table(title="instructions: met or not, as flown", show_lines=False)
        for c in outcome_cells(outcomes[0]):
            t.add_column(c, overflow="fold")
        for o in outcomes:
            cells = outcome_cells(o)
            cells["reason"] = cells["reason"][:220]
            t.add_row(*(escape(v) for v in cells.values()))
        out.print(t)
    for p in summ["text"]:
        out.print(escape(p), highlight=False, soft_wrap=True)
    err.print(
        f"wrote {len(OUTPUT_FILES)} files to {out_dir}/; open {out_dir / 'mission.html'}", highlight=False
    )
