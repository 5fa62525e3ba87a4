"""The docs' third structure (examples/aerosonde-first-edition/aerosonde1.py), importable by
the tests as a user's module would be: its folder on ``sys.path``."""

import importlib
import sys
from pathlib import Path

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "aerosonde-first-edition"


def user_structure():
    """The module ``aerosonde1`` (its ``model``, ``dynamics``, ``PARAMETERS``, ``UNITS``)."""
    if str(EXAMPLE) not in sys.path:
        sys.path.insert(0, str(EXAMPLE))
    return importlib.import_module("aerosonde1")
