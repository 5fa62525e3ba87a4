"""How the caller spells an argument: ``t_final`` from Python, ``--t-final`` from the command line.

The command line runs the library inside :func:`cli_flags`, which maps each argument to its
flag, so that one check speaks the caller's language. Messages name an argument through
:func:`name`, a fix through :func:`fix` and a setting through :func:`setting`.
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping
from contextlib import contextmanager
from contextvars import ContextVar

__all__ = ["cli_flags", "fix", "name", "setting"]

_FLAGS: ContextVar[Mapping[str, str] | None] = ContextVar("trustuav_cli_flags", default=None)


@contextmanager
def cli_flags(flags: Mapping[str, str]) -> Iterator[None]:
    """Within this block, messages name arguments by their command-line flags."""
    token = _FLAGS.set(flags)
    try:
        yield
    finally:
        _FLAGS.reset(token)


def name(arg: str) -> str:
    """How the caller spells argument ``arg``: its flag under the command line, else ``arg``."""
    flags = _FLAGS.get()
    return flags.get(arg, arg) if flags else arg


def fix(arg: str, value: str = "True") -> str:
    """How the caller asks for ``arg = value``: ``--force`` on the command line,
    ``overwrite=True`` in Python."""
    flags = _FLAGS.get()
    if flags and arg in flags:
        return flags[arg]
    return f"{arg}={value}"


def setting(arg: str, value) -> str:
    """How the caller sets ``arg`` to ``value``: ``--t-final 13`` or ``t_final=13``."""
    flags = _FLAGS.get()
    if flags and arg in flags:
        return f"{flags[arg]} {value}"
    return f"{arg}={value}"
