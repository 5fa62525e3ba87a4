"""Model structures: the Aerosonde and a user's own model run the pipeline, compiled once per
structure, and their files fail with one line."""

from __future__ import annotations

import re

import numpy as np
import pytest

import trustuav as tu
from cli_helpers import fails
from test_engine import count_compiles
from trustuav.engine._config import jax_module
from user_structures import EXAMPLE, user_structure

jax = jax_module()

AEROSONDE = "src/trustuav/data/aerosonde.toml"


@pytest.fixture(scope="module")
def aerosonde():
    from importlib import resources

    return tu.load_aircraft(resources.files("trustuav") / "data" / "aerosonde.toml")


def _design(ac, V=25.0):
    op = tu.trim(ac, V)
    lm = tu.linearize(ac, op.state, op.input)
    cs = tu.lfc_family(lm, "-5±5.5j,-2±2.5j", count=2, seed=1, name="A")
    return op, {c.name: c for c in cs}


def _everyday(ac, cs, x0, t_d):
    a, b = list(cs.values())[:2]
    tu.simulate(ac, a, x0, t_d + 5.0, switches=[(b, t_d)])
    tu.auxiliary_equilibrium(b)
    tu.verify_switch(a, b, x0, t_d, horizon=5.0)
    tu.linearize(ac, x0, [0.6, 0.1])
    tu.trim(ac, 24.0, 0.01)


@pytest.mark.slow  # compiles every everyday kernel for the Aerosonde first: about 30 s cold
def test_the_aerosonde_is_compiled_once_and_new_data_compiles_nothing(aerosonde):
    op, cs = _design(aerosonde)
    x0 = op.state + np.array([0.0, 2e-4, 1e-4, 1e-4])
    _everyday(aerosonde, cs, x0, 2.0)  # warm: compiles what it needs for this structure
    heavier = aerosonde.replace(mass=12.0, Jy=1.2)
    _, cs_h = _design(heavier, 24.0)
    with count_compiles() as c:
        _everyday(aerosonde, cs, x0 + np.array([0.1, 1e-3, 0.0, 0.01]), 2.0)  # new x0
        _everyday(aerosonde, dict(reversed(list(cs.items()))), x0, 1.5)  # new gains, new t_d
        _everyday(heavier, cs_h, x0, 2.0)  # new parameter values, same structure
    assert c["n"] == 0, f"{c['n']} traces or compiles for calls that differ only in data"


def test_an_aerosonde_switch_matches_solve_ivp(aerosonde):
    """Independent: scipy's DOP853 at rtol 1e-12 on the Aerosonde's closed loop, two segments."""
    from scipy.integrate import solve_ivp

    from trustuav.analysis.simulate import closed_loop_vector_field

    op, cs = _design(aerosonde)
    a, b = cs["A1"], cs["A2"]
    x0 = op.state + np.array([1.0, 0.01, 0.0, 0.05])
    traj = tu.simulate(aerosonde, a, x0, 6.0, switches=[(b, 2.0)], rtol=1e-11, atol=1e-12)
    y = np.r_[x0, 0.0, 0.0]
    for c, (t0, t1) in ((a, (0.0, 2.0)), (b, (2.0, 6.0))):
        y = solve_ivp(
            closed_loop_vector_field(aerosonde, c), (t0, t1), y, method="DOP853", rtol=1e-12, atol=1e-13
        ).y[:, -1]
    np.testing.assert_allclose(traj.states[-1], y[:4], rtol=0, atol=1e-7)


def test_a_users_model_trims_linearises_and_loads_from_a_file(tmp_path):
    mod = user_structure()
    ac = tu.Aircraft.from_model(mod.model)
    assert ac.input_names == ("delta_t", "delta_e") and ac.model.name == "aerosonde-first-edition"
    op = tu.trim(ac, 25.0)
    # the residual of the user's own function, by numpy: a steady flight
    f = np.asarray(mod.dynamics({k: np.float64(v) for k, v in mod.PARAMETERS.items()}, op.state, op.input))
    assert np.linalg.norm(f) < 1e-10
    lm = tu.linearize(ac, op.state, op.input)
    h = 1e-6
    for j in range(4):  # A by central differences of the user's function
        e = np.zeros(4)
        e[j] = h
        p = {k: np.float64(v) for k, v in mod.PARAMETERS.items()}
        col = (
            np.asarray(mod.dynamics(p, op.state + e, op.input))
            - np.asarray(mod.dynamics(p, op.state - e, op.input))
        ) / (2 * h)
        np.testing.assert_allclose(lm.A[:, j], col, rtol=1e-6, atol=1e-7)
    # the same structure from an aircraft file, by import
    text = (EXAMPLE / "aerosonde1.toml").read_text(encoding="utf-8")
    (tmp_path / "a1.toml").write_text(text, encoding="utf-8")
    ac_file = tu.load_aircraft(tmp_path / "a1.toml")
    assert ac_file.model is mod.model and ac_file.mass == 14.0
    assert tu.trim(ac_file, 25.0).input[0] > op.input[0]  # heavier: more throttle


def test_a_users_model_is_compiled_once_per_structure():
    mod = user_structure()
    ac = tu.Aircraft.from_model(mod.model)
    tu.trim(ac, 25.0)
    with count_compiles() as c:
        tu.trim(ac.replace(mass=15.0), 26.0, 0.02)
        tu.trim(tu.Aircraft.from_model(mod.model, {"k_motor": 85.0}), 25.0)
    assert c["n"] == 0


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (("mass = 11.0", "mass = -11.0"), r"key 'parameters.mass': Input should be greater than 0"),
        (("mass = 11.0", "mas = 11.0"), r"key 'parameters.mas': not a known key; did you mean 'mass'\?"),
        (
            ('structure = "aerosonde"', 'structure = "aerosond"'),
            r"not a structure; use 'langelaan' or 'aerosonde'",
        ),
        (
            ('structure = "aerosonde"', 'structure = "no_such_module_xyz:model"'),
            r"importing no_such_module_xyz failed",
        ),
        (("delta_t = [0.0, 1.0]", "delta_t = [1.0, 0.0]"), r"delta_t must have lower < upper"),
        (("delta_t = [0.0, 1.0]", "CT = [0.0, 1.0]"), r"key 'limits.CT': not a known key"),
    ],
)
def test_a_bad_aerosonde_file_is_one_line_exit_2(runner, tmp_path, edit, message):
    from importlib import resources

    text = (resources.files("trustuav") / "data" / "aerosonde.toml").read_text(encoding="utf-8")
    assert edit[0] in text
    p = tmp_path / "bad.toml"
    p.write_text(text.replace(edit[0], edit[1], 1), encoding="utf-8")
    with pytest.raises(tu.AircraftFileError, match=message):
        tu.load_aircraft(p)
    err = fails(runner, ["trim", "--aircraft", str(p), "--airspeed", "25"])
    assert re.search(message, err) and err.count("error:") == 1, err


def test_paper_things_are_refused_on_another_structure(runner, aerosonde):
    with pytest.raises(
        tu.ArgumentError, match=r"the paper's set of gains G1..G4 is defined for the paper's MAV"
    ):
        tu.paper_controllers(aerosonde)
    assert "--at paper (the paper's reference point)" in fails(
        runner, ["linearize", "--aircraft", AEROSONDE, "--at", "paper"]
    )
    assert "design controllers for it" in fails(runner, ["aux", "--aircraft", AEROSONDE])


def test_the_cli_prints_the_structures_input_names(tmp_path):
    from typer.testing import CliRunner

    from trustuav.cli import app

    r = CliRunner().invoke(app, ["trim", "--aircraft", AEROSONDE, "--airspeed", "25"], env={"COLUMNS": "100"})
    assert r.exit_code == 0, r.output
    assert "delta_t" in r.output and "CT" not in r.output
    row = next(ln for ln in r.output.splitlines() if "delta_t" in ln)
    assert abs(float(row.split()[-2]) - tu.trim(tu.load_aircraft(AEROSONDE), 25.0).input[0]) < 1e-6


@pytest.mark.slow  # compiles the verification kernels for a third structure: about a minute
def test_a_users_structure_end_to_end_design_and_a_verified_switch():
    """The third structure through design, equilibria and a verified switch, the switch's end
    checked against scipy's DOP853 on the user's own function."""
    from scipy.integrate import solve_ivp

    from trustuav.analysis.simulate import closed_loop_vector_field

    mod = user_structure()
    ac = tu.Aircraft.from_model(mod.model)
    op, cs = _design(ac)
    a, b = cs["A1"], cs["A2"]
    x0 = op.state + np.array([0.5, 0.005, 0.0, 0.02])
    v = tu.verify_switch(a, b, x0, 2.0, horizon=15.0)
    y = np.r_[x0, 0.0, 0.0]
    for c, (t0, t1) in ((a, (0.0, 2.0)), (b, (2.0, 17.0))):
        f = closed_loop_vector_field(ac, c)
        y = solve_ivp(f, (t0, t1), y, method="DOP853", rtol=1e-12, atol=1e-13).y[:, -1]
    x_a = tu.auxiliary_equilibrium(b).state
    assert v.verified, v.reason
    assert abs(v.final_distance - np.linalg.norm(y[:4] - x_a)) < 1e-6


@pytest.mark.slow  # the mission's FCM set over its variants: about 10 s cold
def test_an_aerosonde_mission_takes_its_own_parameters_as_uncertain(tmp_path):
    from trustuav.supervisor.mission import MissionError, load_mission

    study = EXAMPLE.parent / "aerosonde"
    text = (study / "mission.toml").read_text(encoding="utf-8")
    text = text.replace('controllers = "library.toml"', f'controllers = "{study / "library.toml"}"')
    text = text.replace('"../../src/trustuav/data/aerosonde.toml"', f'"{study.parents[1] / AEROSONDE}"')
    good = tmp_path / "good.toml"
    good.write_text(
        text + "\n[uncertainty]\nvariants = 4\nrelative = { Jy = 0.1, C_m_alpha = 0.05 }\n", "utf-8"
    )
    m = load_mission(good)
    v = m.fcms.variants
    assert v.n_corners == 4  # 2^2 corners of the declared box, beside the nominal and the draws
    jy = np.asarray(v.params.Jy)
    assert np.isclose(jy.min(), 1.135 * 0.9) and np.isclose(jy.max(), 1.135 * 1.1)  # the box's corners
    bad = tmp_path / "bad.toml"
    bad.write_text(text + "\n[uncertainty]\nvariants = 4\nrelative = { Iyy = 0.1 }\n", "utf-8")
    with pytest.raises(
        MissionError, match=r"'Iyy' is not a parameter of aircraft 'aerosonde' .*use mass, Jy"
    ):
        load_mission(bad)
