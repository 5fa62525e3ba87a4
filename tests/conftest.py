"""Numerics set once for the whole suite: float64 on (as trustuav's engine sets it), a headless
matplotlib backend, and the shared fixtures of the paper's setup."""

import matplotlib

matplotlib.use("Agg")

import numpy as np
import pytest

from trustuav.controllers.design import paper_controllers
from trustuav.engine._config import jax_module
from trustuav.model.aircraft import Aircraft
from trustuav.model.paper_data import paper_values, paper_x0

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
