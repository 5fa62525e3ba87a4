"""Shared pieces of the command line: the app, the consoles, common options, error handling.

Every failure is one line on stderr, ``error: ...``, with exit status 2: a library error
(:class:`~trustuav.errors.TrustUAVError`), a file that cannot be read or written, and a
usage error (an unknown option, a value of the wrong type). Messages name flags, never the
Python arguments behind them (:data:`FLAGS`). Anything else is a bug: one line saying so,
exit status 1 (``TRUSTUAV_DEBUG=1`` shows the traceback).
"""

from __future__ import annotations

import json
import math
import os
import sys
import warnings
from functools import wraps
from pathlib import Path
from typing import Annotated

import numpy as np
import typer
from rich.console import Console
from rich.markup import escape
from rich.table import Table as _RichTable
from typer.core import TyperGroup

from .. import _checks as check
from .._numerics import json_safe
from ..errors import TrustUAVError

# click's exception classes, wherever this typer keeps click (its own copy since 0.17).
_ClickException = next(c for c in typer.BadParameter.__mro__ if c.__name__ == "ClickException")

FLAGS = {
    "airspeed": "--airspeed",
    "allow_unstable": "--allow-unstable",
    "atol": "--atol",
    "best": "--best",
    "children": "--children",
    "controllers": "--controllers",
    "count": "--count",
    "dt": "--dt",
    "gamma": "--gamma",
    "hold_tolerance": "--hold-tol",
    "horizon": "--horizon",
    "input_policy": "--input-policy",
    "max_steps": "--max-steps",
    "method": "--method",
    "out": "--out",
    "overwrite": "--force",
    "parent": "--parent",
    "poles": "--poles",
    "Q": "--q",
    "R": "--r",
    "retries": "--retries",
    "robust_method": "--robust-method",
    "rtol": "--rtol",
    "scheduler": "--scheduler",
    "seed": "--seed",
    "state_bounds": "--bound",
    "switches": "--switch",
    "t0": "the start time",
    "t_d": "--t-d",
    "t_final": "--t-final",
    "timepts": "--at",
    "workers": "--workers",
    "x0": "--x0",
}
"""Library argument → command-line flag, for messages (see :func:`trustuav._spelling.cli_flags`)."""


def _one_line(text: str) -> str:
    return " ".join(str(text).split())


class _Group(TyperGroup):
    """The app's group: usage errors as one line, flags without a ``<bool>`` type in help."""

    def main(self, args=None, prog_name=None, complete_var=None, standalone_mode=True, **extra):
        try:
            rv = super().main(
                args=args, prog_name=prog_name, complete_var=complete_var, standalone_mode=False, **extra
            )
        except _ClickException as e:
            if not standalone_mode:
                raise
            if type(e).__name__ == "NoArgsIsHelpError":  # bare `trustuav`: the help, as click does
                typer.echo(e.format_message(), err=True)
                sys.exit(e.exit_code)
            msg = _one_line(e.format_message())
            ctx = getattr(e, "ctx", None)
            if ctx is not None:
                msg += f"; see '{ctx.command_path} --help'"
            err.print("[bold red]error:[/] " + escape(msg), highlight=False, soft_wrap=True)
            sys.exit(2 if e.exit_code == 1 else e.exit_code)
        except typer.Abort:
            if not standalone_mode:
                raise
            err.print("[bold red]error:[/] aborted", highlight=False, soft_wrap=True)
            sys.exit(1)
        if not standalone_mode:
            return rv
        sys.exit(rv if isinstance(rv, int) else 0)

    def get_command(self, ctx, cmd_name):
        cmd = super().get_command(ctx, cmd_name)
        if cmd is not None:
            _quiet_flags(cmd, ctx)
        return cmd

    def get_params(self, ctx):
        _quiet_flags(self, ctx)
        return super().get_params(ctx)


def _quiet_flags(cmd, ctx) -> None:
    """A flag takes no value: show no ``<bool>`` type for it in the help."""
    params = list(cmd.params)
    help_opt = cmd.get_help_option(ctx)
    if help_opt is not None:
        params.append(help_opt)
    for p in params:
        if getattr(p, "is_flag", False) and getattr(p, "metavar", None) is None:
            p.metavar = ""


app = typer.Typer(
    cls=_Group,
    help="Trustable controller switching between UAV flight control modes (Ashokkumar, York & Gruber 2017).",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)
# Piped output is not squeezed into 80 columns: tables stay readable in a log or a file; a
# COLUMNS the user sets wins (read when each command starts). No emoji codes: a controller
# named ":x:" stays ":x:".
PIPED_WIDTH = 150


def _width(stream) -> int | None:
    columns = os.environ.get("COLUMNS", "")
    if columns.isdigit() and int(columns) > 0:
        return int(columns)
    return None if stream.isatty() else PIPED_WIDTH


out = Console(width=_width(sys.stdout), emoji=False)
err = Console(stderr=True, width=_width(sys.stderr), emoji=False)


class Table(_RichTable):
    """rich's Table that never cuts a number: where its rows do not fit the terminal's width
    they are shown one below the other, a block of ``column  value`` lines per row, and a cell
    still too wide folds onto further lines (never ``20.96…``)."""

    def add_column(self, *args, **kwargs) -> None:
        kwargs.setdefault("overflow", "fold")
        super().add_column(*args, **kwargs)

    def __rich_console__(self, console, options):
        natural = self.__rich_measure__(console, options).maximum
        if natural <= options.max_width or len(self.columns) <= 2:
            yield from super().__rich_console__(console, options)
            return
        yield self._vertical()

    def _vertical(self) -> _RichTable:
        """The same rows as blocks of (column, value) lines, one block per row."""
        v = _RichTable(title=self.title, show_header=False, expand=False)
        v.add_column(overflow="fold", style="bold")
        v.add_column(overflow="fold")
        columns = [(str(c.header).replace("\n", " "), c._cells) for c in self.columns]
        for i in range(self.row_count):
            for k, (header, cells) in enumerate(columns):
                v.add_row(header, cells[i], end_section=k == len(columns) - 1)
        return v


def _version(value: bool) -> None:
    if value:
        from .._version import __version__

        typer.echo(f"trustuav {__version__}")
        raise typer.Exit(0)


@app.callback()
def _main(
    version: Annotated[
        bool,
        typer.Option("--version", help="Print the version and exit.", is_eager=True, callback=_version),
    ] = False,
) -> None:
    """Trustable controller switching between UAV flight control modes (Ashokkumar, York & Gruber 2017)."""


AircraftOpt = Annotated[
    Path | None,
    typer.Option("--aircraft", help="Aircraft TOML file (default: the shipped langelaan-mav.toml)."),
]
JsonOpt = Annotated[bool, typer.Option("--json", help="Print JSON instead of a table.")]
ControllersOpt = Annotated[
    str, typer.Option("--controllers", help="'paper' (G1..G4) or a controller TOML file.")
]
CertifyOpt = Annotated[
    bool,
    typer.Option(
        "--certify",
        help="Also certify each verified switch by a quadratic proof certificate of its child "
        "(trustuav roa's method; computed, or read from the cache: about a minute per controller "
        "the first time).",
    ),
]
CertificatesOpt = Annotated[
    Path | None,
    typer.Option(
        "--certificates",
        help="Certify by the certificates in this certificates.json of trustuav roa (or its folder) "
        "instead of computing them.",
    ),
]
XBoxOpt = Annotated[
    str | None,
    typer.Option(
        "--x-box",
        help="dV,dalpha,dtheta,dq (m/s, rad, rad, rad/s): certify from a measurement box about the "
        "switch state, by the child's reachable tube (needs --certify or --certificates).",
    ),
]


# --------------------------------------------------------------------------- parsing
def _floats(text: str, n: int | None, what: str, *, max_count: int = check.MAX_SAMPLES) -> np.ndarray:
    """Comma-separated finite numbers (``;`` separates too), ``n`` of them if given."""
    parts = [v for v in text.replace(";", ",").split(",") if v.strip()]
    if len(parts) > max_count:
        raise TrustUAVError(f"{what} takes at most {max_count} numbers, got {len(parts)}")
    try:
        vals = np.array([float(v) for v in parts], dtype=float)
    except ValueError:
        raise TrustUAVError(f"{what} must be comma-separated numbers, got {text!r}") from None
    if n is not None and vals.size != n:
        raise TrustUAVError(f"{what} needs {n} numbers, got {vals.size} in {text!r}")
    if not np.all(np.isfinite(vals)):
        raise TrustUAVError(f"{what} must be finite numbers, got {text!r}")
    return vals


def _matrix(text: str, k: int, what: str) -> np.ndarray:
    """A k×k weight: k numbers (the diagonal), k*k numbers (row by row), or k rows split by ``;``."""
    rows = [r for r in text.split(";") if r.strip()]
    if len(rows) > 1:
        if len(rows) != k:
            raise TrustUAVError(f"{what} needs {k} rows separated by ';', got {len(rows)} in {text!r}")
        return np.vstack([_floats(r, k, f"each row of {what}") for r in rows])
    vals = _floats(text, None, what, max_count=k * k)
    if vals.size == k:
        return vals
    if vals.size == k * k:
        return vals.reshape(k, k)
    raise TrustUAVError(
        f"{what} needs {k} numbers (the diagonal) or {k * k} (the matrix, row by row), got {vals.size}"
    )


def _finite(value: float, flag: str) -> float:
    if not math.isfinite(value):
        raise TrustUAVError(f"{flag} must be a finite number, got {value}")
    return value


def _positive(value: float, flag: str, unit: str = "") -> float:
    _finite(value, flag)
    if not value > 0:
        raise TrustUAVError(f"{flag} must be positive, got {value:g}{unit}")
    return value


# --------------------------------------------------------------------------- output
def _emit(obj) -> None:
    sys.stdout.write(json.dumps(json_safe(obj), indent=2, allow_nan=False) + "\n")


def _error(message: str) -> typer.Exit:
    err.print("[bold red]error:[/] " + escape(_one_line(message)), highlight=False, soft_wrap=True)
    return typer.Exit(2)


def _command(fn):
    """Turn library errors into one clear line on stderr and exit status 2."""

    @wraps(fn)
    def run(*args, **kwargs):
        out.width, err.width = _width(sys.stdout), _width(sys.stderr)  # COLUMNS, as it is now
        with warnings.catch_warnings(record=True) as caught, check.cli_flags(FLAGS):
            warnings.simplefilter("always")
            try:
                result = fn(*args, **kwargs)
            except (typer.Exit, typer.Abort, _ClickException):
                raise
            except TrustUAVError as e:
                raise _error(str(e)) from None
            except OSError as e:  # a file the library could not read or write
                where = f"{e.filename}: " if getattr(e, "filename", None) else ""
                raise _error(f"{where}{e.strerror or e}") from None
            except Exception as e:
                if os.environ.get("TRUSTUAV_DEBUG"):
                    raise
                err.print(
                    "[bold red]internal error:[/] "
                    + escape(_one_line(f"{type(e).__name__}: {e}"))
                    + " (a bug in trustuav: please report it with the command line; "
                    "TRUSTUAV_DEBUG=1 shows the traceback)",
                    highlight=False,
                    soft_wrap=True,
                )
                raise typer.Exit(1) from None
            finally:
                for w in caught:
                    if issubclass(w.category, UserWarning) and "trustuav" in str(w.filename):
                        err.print(
                            "[yellow]warning:[/] " + escape(_one_line(str(w.message))),
                            highlight=False,
                            soft_wrap=True,
                        )
        return result

    return run


# --------------------------------------------------------------------------- inputs
def _aircraft(path: Path | None):
    from ..model.aircraft import load_aircraft

    return load_aircraft(path)


def _controllers(spec: str, aircraft):
    from ..controllers.files import load_controllers

    return load_controllers(None if spec == "paper" else Path(spec), aircraft)


def _certificates(certify: bool, path: Path | None, x_box: str | None, aircraft, controllers: dict,
                  input_policy: str, on_phase=None):  # fmt: skip
    """``(certificates, x_box)`` for ``--certify`` / ``--certificates`` / ``--x-box``: None when
    neither flag was given; the reasons of controllers without a proof are printed as notes."""
    box = None
    if x_box is not None:
        box = _floats(x_box, 4, "--x-box")
        if np.any(box < 0):
            raise TrustUAVError(f"--x-box takes 4 half-widths >= 0 (dV,dalpha,dtheta,dq), got {x_box!r}")
    if certify and path is not None:
        raise TrustUAVError("--certify and --certificates exclude each other: compute them, or read them")
    if not certify and path is None:
        if box is not None:
            raise TrustUAVError(
                "--x-box certifies by the children's certificates: add --certify or --certificates"
            )
        return None, None
    from ..certify.switch import load_certificates, proof_certificates

    if path is not None:
        return load_certificates(path, controllers), box

    def progress(name, k, n):
        if on_phase is not None:
            on_phase(f"proof certificate of {name} ({k + 1}/{n})", None, None)

    got = proof_certificates(aircraft, controllers, input_policy=input_policy, on_progress=progress)
    for name, v in got.items():
        if isinstance(v, str):
            err.print("[yellow]note:[/] " + escape(f"{name}: no proof certificate ({v})"), highlight=False)
    return got, box  # the reasons ride along: certificate_for takes Certificates only


def _pick(controllers: dict, name: str):
    if name not in controllers:
        raise TrustUAVError(f"no controller named {name!r}; known: {', '.join(controllers)}")
    return controllers[name]


def _vec(v) -> str:
    return "[" + ", ".join(f"{x:.6g}" for x in v) + "]"
