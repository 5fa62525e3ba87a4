"""Shared pieces of the command line: the app, the consoles, common options, error handling."""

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

from .._numerics import json_safe
from ..errors import TrustUAVError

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
    from ..aircraft import load_aircraft

    return load_aircraft(path)


def _controllers(spec: str, aircraft):
    from ..design import load_controllers

    return load_controllers(None if spec == "paper" else Path(spec), aircraft)


def _pick(controllers: dict, name: str):
    if name not in controllers:
        raise TrustUAVError(f"no controller named {name!r}; known: {', '.join(controllers)}")
    return controllers[name]


def _vec(v) -> str:
    return "[" + ", ".join(f"{x:.6g}" for x in v) + "]"
