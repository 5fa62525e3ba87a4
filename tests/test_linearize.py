"""Linearisation by automatic differentiation (paper eq. 7, docs/model.md#linear-model-and-gains)."""

from __future__ import annotations

import control
import numpy as np
import pytest
from numpy.testing import assert_allclose

from trustuav.model.linearize import LinearModel, linearize
from trustuav.model.paper_data import paper_reference
from trustuav.model.trim import trim


def _central_difference(aircraft, x, u, h=1e-6):
    """Independent Jacobians of ``aircraft.dynamics`` by central differences."""
    f = lambda x, u: np.asarray(aircraft.dynamics(x, u), dtype=float)  # noqa: E731
    A = np.empty((4, 4))
    B = np.empty((4, 2))
    for j in range(4):
        e = np.zeros(4)
        e[j] = h
        A[:, j] = (f(x + e, u) - f(x - e, u)) / (2 * h)
    for j in range(2):
        e = np.zeros(2)
        e[j] = h
        B[:, j] = (f(x, u + e) - f(x, u - e)) / (2 * h)
    return A, B


@pytest.fixture(scope="module")
def paper_model(aircraft) -> LinearModel:
    return linearize(aircraft, *paper_reference())


def test_paper_point_reproduces_published_A_and_B(paper_model, paper):
    assert_allclose(paper_model.A, np.array(paper["linear_model"]["A"]), atol=1.5e-4, rtol=0)
    assert_allclose(paper_model.B, np.array(paper["linear_model"]["B"]), atol=1.5e-4, rtol=0)


def test_paper_point_fields(paper_model, aircraft):
    x, u = paper_reference()
    assert paper_model.A.shape == (4, 4)
    assert paper_model.B.shape == (4, 2)
    assert_allclose(paper_model.x_ref, x, rtol=0, atol=0)
    assert_allclose(paper_model.u_ref, u, rtol=0, atol=0)
    assert_allclose(paper_model.f_ref, np.asarray(aircraft.dynamics(x, u)), rtol=0, atol=1e-15)
    # the reference point is not an equilibrium (docs/model.md#flight-control-modes)
    assert_allclose(paper_model.f_ref, [-0.00137, -0.01208, 0, 0], atol=1e-5, rtol=0)
    assert paper_model.aircraft is aircraft


@pytest.mark.parametrize(
    ("x", "u"),
    [
        ([15.0, 0.05, 0.1, 0.2], [0.05, 0.02]),
        ([32.0, -0.08, -0.2, -0.4], [0.01, -0.1]),
        ([21.021, 0.0, 0.0, 0.0], [0.0163, 0.0]),
    ],
)
def test_jacobian_matches_central_differences(aircraft, x, u):
    x = np.asarray(x, float)
    u = np.asarray(u, float)
    m = linearize(aircraft, x, u)
    A_fd, B_fd = _central_difference(aircraft, x, u)
    assert_allclose(m.A, A_fd, atol=1e-6, rtol=1e-7)
    assert_allclose(m.B, B_fd, atol=1e-6, rtol=1e-7)


def test_linearize_at_trim_has_zero_f(aircraft):
    op = trim(aircraft, 25.0, 0.03)
    m = linearize(aircraft, op.state, op.input)
    assert np.linalg.norm(m.f_ref) < 1e-10
    A_fd, B_fd = _central_difference(aircraft, op.state, op.input)
    assert_allclose(m.A, A_fd, atol=1e-6, rtol=1e-7)
    assert_allclose(m.B, B_fd, atol=1e-6, rtol=1e-7)


def test_to_control_statespace(paper_model):
    sys = paper_model.to_control()
    assert isinstance(sys, control.StateSpace)
    assert_allclose(sys.A, paper_model.A, rtol=0, atol=0)
    assert_allclose(sys.B, paper_model.B, rtol=0, atol=0)
    assert_allclose(sys.C, np.eye(4), rtol=0, atol=0)
    assert_allclose(sys.D, np.zeros((4, 2)), rtol=0, atol=0)
    assert sys.state_labels == ["V", "alpha", "theta", "q"]
    assert sys.input_labels == ["CT", "delta_e"]
    assert_allclose(
        np.sort_complex(sys.poles()), np.sort_complex(np.linalg.eigvals(paper_model.A)), atol=1e-10
    )
