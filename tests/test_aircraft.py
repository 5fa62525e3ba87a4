"""The aircraft model and its data file (docs/model.md#the-aircraft-model, §3)."""

from __future__ import annotations

import re
from importlib import resources

import numpy as np
import pytest
from numpy.testing import assert_allclose

from trustuav.errors import AircraftFileError, ArgumentError
from trustuav.model.aircraft import Aircraft, load_aircraft
from trustuav.model.paper_data import paper_reference

DEFAULT_TEXT = (resources.files("trustuav") / "data" / "langelaan-mav.toml").read_text("utf-8")


def _write(tmp_path, text: str, name: str = "aircraft.toml"):
    p = tmp_path / name
    p.write_text(text, encoding="utf-8")
    return p


def _replace_once(text: str, old: str, new: str) -> str:
    assert text.count(old) == 1, f"test setup: {old!r} is not unique in the default file"
    return text.replace(old, new)


def _spec_dynamics(ac: Aircraft, x, u) -> np.ndarray:
    """model.md#the-aircraft-model written out again in plain numpy, as an independent check of the model."""
    V, alpha, theta, q = x
    CT, de = u
    m, S, c, rho, g = ac.mass, ac.wing_area, ac.chord, ac.rho, ac.g
    qbar = 0.5 * rho * V**2
    CL = ac.CL0 + ac.CL_alpha * alpha
    CD = 0.1723 * CL**4 - 0.3161 * CL**3 + 0.2397 * CL**2 - 0.0624 * CL + 0.0194
    k = 1 + rho * S * c / (4 * m) * ac.CL_alphadot
    gamma = theta - alpha
    V_dot = qbar * S / m * (CT * np.cos(alpha) - CD + ac.CD_de * de) - g * np.sin(gamma)
    alpha_dot = (
        q - qbar * S / (m * V) * CL - rho * S * c / (4 * m) * ac.CL_q * q + g / V * np.cos(gamma)
    ) / k - qbar * S / (k * m * V) * (CT * np.sin(alpha) + ac.CL_de * de)
    q_dot = qbar * S * c / ac.Iyy * (ac.Cm0 + ac.Cm_alpha * alpha + c / (2 * V) * ac.Cm_q * q + ac.Cm_de * de)
    return np.array([V_dot, alpha_dot, q, q_dot])


# --------------------------------------------------------------------------- loading
def test_default_file_loads_with_spec_values(aircraft):
    assert aircraft.name == "langelaan-mav"
    assert aircraft.mass == 1.0
    assert aircraft.wing_area == pytest.approx(0.1004083, abs=0)
    assert aircraft.CL_alphadot == pytest.approx(-0.711697, abs=0)
    assert aircraft.Cm_de == pytest.approx(0.8076568, abs=0)
    assert aircraft.drag_polar == (0.1723, -0.3161, 0.2397, -0.0624, 0.0194)
    assert aircraft.input_lower == (0.0, -0.35)
    assert aircraft.input_upper == (np.inf, 0.35)
    assert load_aircraft(None) == aircraft


def test_user_file_with_same_schema_loads_and_changes_dynamics(tmp_path, aircraft):
    p = _write(tmp_path, _replace_once(DEFAULT_TEXT, "mass = 1.0", "mass = 2.0"))
    heavy = load_aircraft(p)
    assert heavy.mass == 2.0
    assert heavy.source == str(p)
    assert heavy != aircraft
    x, u = paper_reference()
    f1 = np.asarray(aircraft.dynamics(x, u))
    f2 = np.asarray(heavy.dynamics(x, u))
    assert not np.allclose(f1, f2)
    # At gamma = 0 the airspeed equation is (qbar S / m)(...), so doubling m halves V_dot;
    # the pitch equation has no m in it.
    assert_allclose(f2[0], f1[0] / 2, rtol=1e-12, atol=0)
    assert_allclose(f2[3], f1[3], rtol=1e-12, atol=0)
    assert_allclose(f2, _spec_dynamics(heavy, x, u), rtol=1e-12, atol=1e-15)


@pytest.mark.parametrize(
    ("old", "new", "pattern"),
    [
        pytest.param("Iyy = 0.1 ", "# Iyy = 0.1 ", r"key 'geometry\.Iyy': missing", id="missing-key"),
        pytest.param(
            "CL_alpha = ",
            "CL_alpah = ",
            r"key 'aerodynamics\.CL_alpah': not a known key; did you mean 'CL_alpha'\?",
            id="unknown-key",
        ),
        pytest.param(
            "mass = 1.0",
            'mass = "heavy"',
            r"key 'geometry\.mass': Input should be a valid number.*'heavy'",
            id="string-for-number",
        ),
        pytest.param(
            "mass = 1.0",
            "mass = -1.0",
            r"key 'geometry\.mass': Input should be greater than 0 \(got -1\.0\)",
            id="negative-mass",
        ),
        pytest.param(
            "delta_e = [-0.35, 0.35]",
            "delta_e = [0.35, -0.35]",
            r"key 'limits'.*delta_e must have lower < upper",
            id="limits-reversed",
        ),
        pytest.param(
            "CT = [0.0, inf]",
            "CT = [0.5, 0.5]",
            r"key 'limits'.*CT must have lower < upper",
            id="limits-equal",
        ),
        pytest.param(
            "V = [5.0, 40.0]",
            "V = [-5.0, 40.0]",
            r"key 'envelope'.*V's lower bound must be positive",
            id="envelope-negative-airspeed",
        ),
    ],
)
def test_malformed_file_names_file_and_key(tmp_path, old, new, pattern):
    p = _write(tmp_path, _replace_once(DEFAULT_TEXT, old, new))
    with pytest.raises(AircraftFileError, match=re.escape(str(p))) as info:
        load_aircraft(p)
    assert re.search(pattern, str(info.value)), str(info.value)


@pytest.mark.parametrize("value", ['"1.0"', "true"])
def test_number_given_as_string_or_bool_is_rejected(tmp_path, value):
    p = _write(tmp_path, _replace_once(DEFAULT_TEXT, "mass = 1.0", f"mass = {value}"))
    with pytest.raises(AircraftFileError, match=r"geometry\.mass"):
        load_aircraft(p)


def test_not_toml(tmp_path):
    p = _write(tmp_path, "name = = 'x'\n[geometry\n")
    with pytest.raises(AircraftFileError, match=re.escape(str(p)) + r" is not valid TOML"):
        load_aircraft(p)


def test_nonexistent_path(tmp_path):
    p = tmp_path / "no-such-aircraft.toml"
    with pytest.raises(AircraftFileError, match=re.escape(str(p)) + r" does not exist"):
        load_aircraft(p)


# --------------------------------------------------------------------------- dynamics
def test_dynamics_at_reference_point_matches_spec(aircraft):
    x, u = paper_reference()
    f = np.asarray(aircraft.dynamics(x, u))
    assert_allclose(f, [-0.00137, -0.01208, 0.0, 0.0], atol=1e-5, rtol=0)
    # lift exceeds weight by about 2.6 % at the reference point (docs/model.md#flight-control-modes)
    qbar = 0.5 * aircraft.rho * x[0] ** 2
    lift_over_weight = qbar * aircraft.wing_area * aircraft.CL0 / (aircraft.mass * aircraft.g)
    assert lift_over_weight == pytest.approx(1.026, abs=0.002)


def test_dynamics_equals_spec_equations_at_random_points(aircraft):
    rng = np.random.default_rng(7)
    for _ in range(20):
        x = np.array([rng.uniform(8, 40), rng.uniform(-0.3, 0.3), rng.uniform(-0.5, 0.5), rng.normal()])
        u = np.array([rng.uniform(0, 0.5), rng.uniform(-0.35, 0.35)])
        assert_allclose(
            np.asarray(aircraft.dynamics(x, u)),
            _spec_dynamics(aircraft, x, u),
            rtol=1e-12,
            atol=1e-13,
        )


@pytest.mark.parametrize("gamma", [0.1, -0.1, 0.0])
def test_kinematics_sign(gamma):
    V = 20.0
    x = np.array([V, 0.03, 0.03 + gamma, 0.0])
    X_dot, h_dot = np.asarray(Aircraft.kinematics(x))
    assert_allclose([X_dot, h_dot], [V * np.cos(gamma), V * np.sin(gamma)], rtol=1e-14, atol=1e-14)
    assert np.sign(h_dot) == np.sign(gamma)
    assert X_dot > 0


def test_envelope_and_input_violation(aircraft):
    assert aircraft.envelope_violation([21.0, 0.0, 0.0, 0.0]) is None
    assert "airspeed" in aircraft.envelope_violation([41.0, 0.0, 0.0, 0.0])
    assert "angle of attack" in aircraft.envelope_violation([21.0, 0.31, 0.0, 0.0])
    assert "not finite" in aircraft.envelope_violation([np.nan, 0.0, 0.0, 0.0])
    assert_allclose(aircraft.input_violation([-0.02, 0.4]), [0.02, 0.05], atol=1e-15)
    assert_allclose(aircraft.input_violation([0.3, -0.1]), [0.0, 0.0], atol=0)
    # a batch of inputs gives a batch of violations
    assert_allclose(aircraft.input_violation([[-0.02, 0.4], [0.3, -0.1]]), [[0.02, 0.05], [0, 0]], atol=1e-15)


def test_the_methods_refuse_bad_states_and_inputs_naming_them(aircraft):
    x, u = paper_reference()
    with pytest.raises(ArgumentError, match=r"^x must hold finite numbers, got NaN"):
        aircraft.dynamics([21.0, np.nan, 0.0, 0.0], u)
    with pytest.raises(ArgumentError, match=r"^x: the airspeed V = 0 m/s must be positive"):
        aircraft.dynamics([0.0, 0.0, 0.0, 0.0], u)
    with pytest.raises(ArgumentError, match=r"^u must be \[CT, delta_e\] \(2 numbers\) of shape \(2,\)"):
        aircraft.dynamics(x, [0.1, 0.0, 0.0])
    with pytest.raises(ArgumentError, match=r"^u must hold finite numbers, got inf"):
        aircraft.input_violation([[0.1, 0.0], [np.inf, 0.0]])
    with pytest.raises(ArgumentError, match=r"^x must be .* of shape \(4,\), got shape \(2, 4\)"):
        aircraft.envelope_violation(np.zeros((2, 4)))
    with pytest.raises(ArgumentError, match=r"^x must hold finite numbers"):
        Aircraft.kinematics([21.0, 0.0, np.inf, 0.0])
    # the state may go non-finite: that is a reason a flight stopped, not a bad argument
    assert aircraft.stop_reason(6, -1, [np.nan] * 4) == "the state is not finite"
    with pytest.raises(ArgumentError, match=r"^status must be an engine Status code"):
        aircraft.stop_reason(99, -1, x)
    with pytest.raises(ArgumentError, match=r"^x_lo is needed"):
        aircraft.stop_reason(5, 6, x)


def test_dynamics_still_differentiate_and_batch_under_jax(aircraft):
    """Under jit, grad and vmap the checks look at shapes only: the dynamics stay jax.numpy."""
    import jax
    import jax.numpy as jnp

    x, u = (np.asarray(v, float) for v in paper_reference())
    J = jax.jacfwd(lambda z: aircraft.dynamics(z, u))(jnp.asarray(x))
    assert J.shape == (4, 4) and np.all(np.isfinite(np.asarray(J)))
    assert jax.vmap(lambda z: aircraft.dynamics(z, u))(jnp.tile(x, (3, 1))).shape == (3, 4)
    assert_allclose(np.asarray(jax.jit(Aircraft.kinematics)(x)), np.asarray(Aircraft.kinematics(x)))
    with pytest.raises(ArgumentError, match=r"^x must be .* of shape \(4,\)"):
        jax.jit(lambda z: aircraft.dynamics(z, u))(jnp.zeros(3))


def test_an_aircraft_built_by_hand_is_checked(aircraft):
    heavy = aircraft.replace(mass=1, drag_polar=[0.1, 0.02])
    assert heavy.mass == 1.0 and type(heavy.mass) is float and heavy.drag_polar == (0.1, 0.02)
    assert aircraft.replace(name="other") == aircraft  # the name is prose
    with pytest.raises(ArgumentError, match=r"^mass must be positive, got -1"):
        aircraft.replace(mass=-1.0)
    with pytest.raises(ArgumentError, match=r"^V_range's lower bound must be positive"):
        aircraft.replace(V_range=(0.0, 30.0))
    with pytest.raises(ArgumentError, match=r"^input_lower must be below input_upper"):
        aircraft.replace(input_lower=(0.0, 0.5))
    with pytest.raises(ArgumentError, match=r"^drag_polar must hold 1 to 8 coefficients, got 9"):
        aircraft.replace(drag_polar=[0.0] * 9)
    with pytest.raises(ArgumentError, match=r"^CL_alphadot = .* makes k"):
        aircraft.replace(CL_alphadot=-1e6)
