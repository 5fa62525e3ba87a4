"""The ``trustuav`` command line. Thin: parse, call the library, print.

Every command prints a human table by default and machine-readable JSON with ``--json``.
Errors go to stderr as one line naming the problem and the fix, with exit status 2.
One module per command group: :mod:`.analysis` (trim, linearize, design, aux),
:mod:`.flight` (simulate, trust, reproduce) and :mod:`.sweep` (sweep, sweep-report).
"""

from __future__ import annotations

from . import analysis, cache, certify, flight, mission, sweep, synthesis  # noqa: F401  (registers the commands)
from ._common import app

__all__ = ["app", "main"]


def main() -> None:  # pragma: no cover
    app()


if __name__ == "__main__":  # pragma: no cover
    main()
