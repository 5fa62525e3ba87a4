"""Numerics set once for the whole suite: float64 on (trustuav's import does it), a headless
matplotlib backend, and the shared fixtures of the paper's setup."""

import matplotlib

matplotlib.use("Agg")

import numpy as np
import pytest

import trustuav  # noqa: F401  (turns jax float64 on)
from trustuav.aircraft import Aircraft
from trustuav.design import paper_controllers
from trustuav.paper import paper_values, paper_x0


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
