"""Tables a person can read at any terminal width: no number is ever cut (``20.96…``), and no
line is wider than the terminal; a table too wide for it is shown as one block per row."""

from __future__ import annotations

import re
from pathlib import Path

import pytest
from typer.testing import CliRunner

from trustuav.cli import app

ROOT = Path(__file__).resolve().parents[1]

COMMANDS = {
    "trim": ["trim", "--airspeed", "21"],
    "linearize": ["linearize"],
    "design": ["design", "--method", "lfc", "--poles", "-5±5.5j,-2±2.5j"],
    "aux": ["aux"],
    "simulate": ["simulate", "--t-final", "2"],
    "trust": ["trust", "--parent", "G3", "--children", "G1,G4", "--t-d", "3"],
    "library matrix": ["library", "matrix", "paper"],
    "cache info": ["cache", "info"],
    "mission": ["mission", str(ROOT / "missions" / "paper.toml"), "--out", "{tmp}/m"],
}


@pytest.mark.parametrize("columns", [80, 60])
@pytest.mark.parametrize("name", sorted(COMMANDS))
def test_no_number_is_cut(name, columns, tmp_path):
    args = [a.replace("{tmp}", str(tmp_path)) for a in COMMANDS[name]]
    r = CliRunner().invoke(app, args, env={"COLUMNS": str(columns)})
    assert r.exit_code == 0, r.output
    assert "…" not in r.stdout  # the tables; stderr holds the progress lines ("flying …")
    box = set("│┃─━┌┏└┗├┡")
    too_wide = [line for line in r.stdout.splitlines() if len(line) > columns and box & set(line)]
    assert too_wide == []


def test_a_wide_table_is_shown_as_blocks_with_every_value():
    """At 60 columns Table 1 no longer fits: each controller's row becomes a block of
    (column, value) lines holding the same numbers as at 150 columns."""
    wide = CliRunner().invoke(app, ["aux"], env={"COLUMNS": "150"}).stdout
    narrow = CliRunner().invoke(app, ["aux"], env={"COLUMNS": "60"}).stdout
    numbers = lambda text: sorted(re.findall(r"-?\d+\.\d+", text))  # noqa: E731
    assert numbers(narrow) == numbers(wide)
    assert narrow.count("V_a (m/s)") == 4  # one block per controller
    assert wide.count("V_a") == 1  # one header row
