"""Helpers for driving ``trustuav.cli.app`` in tests (the ``runner`` fixture is in conftest)."""

import json

from trustuav.cli import app


def ok_json(runner, args) -> dict:
    """Run a command that must succeed; return its JSON output."""
    res = runner.invoke(app, args)
    assert res.exit_code == 0, (res.output, res.exception)
    return json.loads(res.stdout)


def fails(runner, args) -> str:
    """Run a command that must fail with status 2; return its stderr with line wrapping undone."""
    res = runner.invoke(app, args)
    assert res.exit_code == 2, (res.output, res.exception)
    assert res.stdout == ""
    return " ".join(res.stderr.split())
