"""Trim: steady flight at an airspeed and flight-path angle (docs/model.md#flight-control-modes)."""

from __future__ import annotations

import numpy as np
import pytest
from numpy.testing import assert_allclose

from trustuav.errors import TrimError
from trustuav.model.trim import trim


def _residual(aircraft, op) -> float:
    return float(np.linalg.norm(np.asarray(aircraft.dynamics(op.state, op.input))))


def test_level_trim_at_reference_speed_matches_spec(aircraft):
    op = trim(aircraft, 21.021)
    assert op.residual_norm < 1e-10
    assert _residual(aircraft, op) < 1e-10
    V, alpha, theta, q = op.state
    CT, de = op.input
    assert V == 21.021
    assert q == 0.0
    assert_allclose([alpha, theta], [-0.0017469, -0.0017469], atol=2e-7, rtol=0)
    assert_allclose(CT, 0.0161590, atol=2e-7, rtol=0)
    assert_allclose(de, -0.0010948, atol=2e-7, rtol=0)
    assert op.airspeed == 21.021
    assert op.gamma == 0.0


def test_climb_trim_gives_requested_gamma(aircraft):
    op = trim(aircraft, 21.021, 0.05)
    assert op.residual_norm < 1e-10
    assert _residual(aircraft, op) < 1e-10
    assert_allclose(op.state[2] - op.state[1], 0.05, atol=1e-12, rtol=0)
    # climbing needs more thrust than level flight
    assert op.input[0] > trim(aircraft, 21.021).input[0]


@pytest.mark.parametrize(
    ("V", "gamma"),
    [
        (10.0, 0.0),
        (15.0, -0.02),
        (21.021, 0.1),
        (25.0, 0.2),
        (30.0, -0.03),
        (40.0, 0.0),
        (8.0, 0.2),
    ],
)
def test_trim_succeeds(aircraft, V, gamma):
    op = trim(aircraft, V, gamma)
    assert op.residual_norm < 1e-10
    assert _residual(aircraft, op) < 1e-10
    assert op.state[0] == V
    assert op.state[3] == 0.0
    assert_allclose(op.state[2] - op.state[1], gamma, atol=1e-12, rtol=0)
    assert np.all(op.input >= aircraft.u_lower)
    assert np.all(op.input <= aircraft.u_upper)
    assert aircraft.alpha_range[0] <= op.state[1] <= aircraft.alpha_range[1]


def test_descent_too_steep_names_steepest_gamma(aircraft):
    with pytest.raises(TrimError, match=r"needs CT = -[0-9.]+.*too steep") as info:
        trim(aircraft, 21.021, -0.05)
    err = info.value
    msg = str(err)
    assert "steepest descent reachable at CT = 0.0" in msg
    gamma_min = err.nearest["gamma"]
    assert f"gamma = {gamma_min:.5f} rad" in msg
    assert -0.05 < gamma_min < 0.0
    assert err.nearest["CT"] == 0.0
    # just inside the limit trim succeeds, with almost no thrust
    op = trim(aircraft, 21.021, gamma_min + 1e-4)
    assert op.residual_norm < 1e-10
    assert 0.0 <= op.input[0] < 1e-4
    # the nearest point itself is a zero-thrust steady glide
    x = np.array([21.021, err.nearest["alpha"], gamma_min + err.nearest["alpha"], 0.0])
    u = np.array([0.0, err.nearest["delta_e"]])
    assert np.linalg.norm(np.asarray(aircraft.dynamics(x, u))) < 1e-10
    # and just beyond it trim fails again
    with pytest.raises(TrimError, match="too steep"):
        trim(aircraft, 21.021, gamma_min - 1e-4)


@pytest.mark.parametrize("V", [50.0, 4.0, -1.0])
def test_airspeed_outside_envelope(aircraft, V):
    with pytest.raises(TrimError, match=r"airspeed .* outside the aircraft's envelope \[5\.0, 40\.0\]"):
        trim(aircraft, V)


def test_too_slow_needs_alpha_outside_envelope(aircraft):
    with pytest.raises(TrimError, match=r"needs alpha = .* outside \[-0\.3, 0\.3\] rad; fly faster"):
        trim(aircraft, 8.0, 0.0)


def test_vertical_gamma_rejected(aircraft):
    with pytest.raises(TrimError, match=r"flight-path angle must be in \(-pi/2, pi/2\)"):
        trim(aircraft, 21.0, 2.0)
