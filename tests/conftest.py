"""Numerics set once for the whole suite: float64 on (as trustuav's engine sets it), a headless
matplotlib backend, a cache directory of the suite's own, and the shared fixtures of the
paper's setup."""

import hashlib
import os
import tempfile
from pathlib import Path

from trustuav.engine._config import cache_dir


def _suite_cache() -> str:
    """The suite's cache directory, never the user's: ``$TRUSTUAV_TEST_CACHE_DIR`` when set, else
    ``<repo>/.pytest_cache/trustuav-cache`` (ignored by git with ``.pytest_cache/``; pytest's
    ``--cache-clear`` leaves it), else, in a read-only checkout,
    ``$TMPDIR/trustuav-test-cache-<hash of the repo path>``. It is stable per checkout so that a
    second run of the suite starts warm (a cold one compiles everything, minutes on 2 cores);
    ``trustuav cache clear`` with ``TRUSTUAV_CACHE_DIR`` set to it empties it."""
    if os.environ.get("TRUSTUAV_TEST_CACHE_DIR"):
        return os.environ["TRUSTUAV_TEST_CACHE_DIR"]
    repo = Path(__file__).resolve().parents[1]
    d = repo / ".pytest_cache" / "trustuav-cache"
    try:
        d.mkdir(parents=True, exist_ok=True)
        if os.access(d, os.W_OK):
            return str(d)
    except OSError:
        pass
    tag = hashlib.sha256(str(repo).encode()).hexdigest()[:12]
    return str(Path(tempfile.gettempdir()) / f"trustuav-test-cache-{tag}")


# Set before trustuav computes anything (this conftest is imported before any test module, and
# before pytest-xdist starts its workers, which inherit the variable; a worker importing this
# file again finds the same directory). A cache switched off (TRUSTUAV_CACHE_DIR=off) stays off.
if "TRUSTUAV_CACHE_DIR" not in os.environ or cache_dir() is not None:
    os.environ["TRUSTUAV_CACHE_DIR"] = _suite_cache()

# pytest-xdist's workers start with COLUMNS=80 and LINES=24 in their environment; the CLI reads
# COLUMNS as the terminal's width, so each test that needs a width sets it (tests/test_tables.py).
os.environ.pop("COLUMNS", None)
os.environ.pop("LINES", None)

import matplotlib  # noqa: E402

matplotlib.use("Agg")

import numpy as np  # noqa: E402
import pytest  # noqa: E402

from trustuav.controllers.files import paper_controllers  # noqa: E402
from trustuav.engine._config import jax_module  # noqa: E402
from trustuav.model.aircraft import Aircraft  # noqa: E402
from trustuav.model.paper_data import paper_values, paper_x0  # noqa: E402

jax_module()  # float64 on, as the engine sets it on first use


@pytest.fixture(scope="session")
def aircraft() -> Aircraft:
    return Aircraft.default()


@pytest.fixture(scope="session")
def paper() -> dict:
    return paper_values()


@pytest.fixture(scope="session")
def controllers(aircraft):
    return paper_controllers(aircraft)


@pytest.fixture(scope="session")
def x0() -> np.ndarray:
    return paper_x0()


@pytest.fixture(scope="session")
def runner():
    from typer.testing import CliRunner

    try:
        return CliRunner(mix_stderr=False)
    except TypeError:  # click >= 8.2 keeps stderr apart on its own
        return CliRunner()
