"""Closed-loop simulation with controller switching (paper eq. 9)."""

from __future__ import annotations

import csv

import matplotlib.figure
import matplotlib.pyplot as plt
import numpy as np
import pytest
from numpy.testing import assert_allclose, assert_array_equal
from scipy.integrate import solve_ivp

from trustuav.analysis.simulate import closed_loop_vector_field, simulate
from trustuav.errors import ArgumentError, SimulationError, TrustUAVError

TIGHT = {"rtol": 1e-11, "atol": 1e-13}
REF = {"method": "DOP853", "rtol": 1e-11, "atol": 1e-13}


def _scipy(aircraft, controller, y0, t0, t1, t_eval, saturate=False):
    f = closed_loop_vector_field(aircraft, controller, saturate=saturate)
    sol = solve_ivp(f, (t0, t1), y0, t_eval=t_eval, **REF)
    assert sol.success
    return sol.y.T


@pytest.fixture(scope="module")
def g3(aircraft, controllers, x0):
    return simulate(aircraft, controllers["G3"], x0, 10.0, **TIGHT)


@pytest.fixture(scope="module")
def g3_g1(aircraft, controllers, x0):
    return simulate(aircraft, controllers["G3"], x0, 10.0, switches=[(controllers["G1"], 3.0)], **TIGHT)


# --------------------------------------------------------------------------- accuracy
def test_agrees_with_scipy_without_switch(g3, aircraft, controllers, x0):
    assert g3.completed
    assert g3.message == "reached t_final = 10.0 s"
    assert g3.time[0] == 0.0
    assert g3.time[-1] == 10.0
    assert_allclose(np.diff(g3.time), 0.01, atol=1e-9, rtol=0)
    ref = _scipy(aircraft, controllers["G3"], np.r_[x0, 0.0, 0.0], 0.0, 10.0, g3.time)
    ours = np.c_[g3.states, g3.position]
    assert_allclose(ours, ref, atol=1e-7, rtol=0)
    # the state actually moves: the check is not trivially about a constant
    assert np.ptp(g3.position[:, 0]) > 200
    assert np.ptp(g3.states[:, 2]) > 5e-3


def test_agrees_with_scipy_with_switch(g3_g1, aircraft, controllers, x0):
    assert g3_g1.completed
    parent = np.array([a == "G3" for a in g3_g1.active])
    child = ~parent
    t_p, t_c = g3_g1.time[parent], g3_g1.time[child]
    assert t_p[-1] == 3.0
    assert t_c[0] == 3.0
    ref_p = _scipy(aircraft, controllers["G3"], np.r_[x0, 0.0, 0.0], 0.0, 3.0, t_p)
    ref_c = _scipy(aircraft, controllers["G1"], ref_p[-1], 3.0, 10.0, t_c)
    ours = np.c_[g3_g1.states, g3_g1.position]
    assert_allclose(ours[parent], ref_p, atol=1e-7, rtol=0)
    assert_allclose(ours[child], ref_c, atol=1e-7, rtol=0)
    # and the switch changed the flight: G1 alone from 3 s would differ from G3 going on
    g3_only = _scipy(aircraft, controllers["G3"], ref_p[-1], 3.0, 10.0, t_c)
    assert np.max(np.abs(g3_only[:, 2] - ref_c[:, 2])) > 5e-3


def test_switch_sample_appears_twice(g3_g1):
    idx = np.nonzero(g3_g1.time == 3.0)[0]
    assert idx.size == 2
    i, j = idx
    assert j == i + 1
    assert (g3_g1.active[i], g3_g1.active[j]) == ("G3", "G1")
    assert_array_equal(g3_g1.states[i], g3_g1.states[j])
    assert_array_equal(g3_g1.position[i], g3_g1.position[j])
    # the inputs jump there: a different gain on the same state
    assert np.max(np.abs(g3_g1.inputs[i] - g3_g1.inputs[j])) > 1e-3
    assert g3_g1.switch_times == (3.0,)
    assert g3_g1.time.size == 1002


def test_active_labels_and_segments(g3_g1):
    active = np.array(g3_g1.active)
    assert set(active) == {"G3", "G1"}
    assert np.all(active[g3_g1.time < 3.0] == "G3")
    assert np.all(active[g3_g1.time > 3.0] == "G1")
    s = g3_g1.segment("G1")
    assert g3_g1.time[s][0] == 3.0
    assert g3_g1.time[s][-1] == 10.0
    with pytest.raises(KeyError, match="G4"):
        g3_g1.segment("G4")
    # an unknown name lists the names; the error is the project's own (and a KeyError as before)
    with pytest.raises(ArgumentError, match=r"'G4' is not active .*; name must be one of 'G3', 'G1'$"):
        g3_g1.segment("G4")
    with pytest.raises(ArgumentError, match=r"^name must be a string, got int 3"):
        g3_g1.segment(3)


def test_commands_follow_control_law(g3_g1, controllers):
    for k in (0, 150, 300, 301, 700, -1):
        c = controllers[g3_g1.active[k]]
        expected = c.u_ref - c.gain @ (g3_g1.states[k] - c.x_ref)
        assert_allclose(g3_g1.commands[k], expected, rtol=0, atol=1e-15)
    assert_array_equal(g3_g1.inputs, g3_g1.commands)


# --------------------------------------------------------------------------- inputs
def test_input_violation_is_flagged(g3_g1, g3):
    ir = g3_g1.input_report
    assert not ir.within_limits
    assert ir.worst_input == "CT"
    assert 0.018 <= ir.worst_violation <= 0.026
    assert 3.0 < ir.worst_time < 4.0
    assert not ir.saturated
    assert np.min(g3_g1.inputs[:, 0]) == pytest.approx(-ir.worst_violation, abs=1e-15)
    assert g3.input_report.within_limits
    assert g3.input_report.worst_violation == 0.0
    assert g3.input_report.worst_input is None


def test_saturation_clips_inputs(aircraft, controllers, x0):
    tr = simulate(
        aircraft,
        controllers["G3"],
        x0,
        3.5,
        switches=[(controllers["G1"], 3.0)],
        saturate=True,
        **TIGHT,
    )
    assert tr.input_report.saturated
    assert np.all(tr.inputs >= aircraft.u_lower)
    assert np.all(tr.inputs <= aircraft.u_upper)
    assert_array_equal(tr.inputs, np.clip(tr.commands, aircraft.u_lower, aircraft.u_upper))
    assert np.min(tr.commands[:, 0]) < 0  # the commands were outside, the inputs are not
    assert np.min(tr.inputs[:, 0]) == 0.0
    # the flight uses the clipped inputs: compare with scipy on the saturated vector field
    parent = np.array([a == "G3" for a in tr.active])
    ref_p = _scipy(aircraft, controllers["G3"], np.r_[x0, 0.0, 0.0], 0.0, 3.0, tr.time[parent], True)
    ref_c = _scipy(aircraft, controllers["G1"], ref_p[-1], 3.0, 3.5, tr.time[~parent], True)
    ours = np.c_[tr.states, tr.position]
    assert_allclose(ours[parent], ref_p, atol=1e-7, rtol=0)
    assert_allclose(ours[~parent], ref_c, atol=1e-6, rtol=0)


# --------------------------------------------------------------------------- stopping
def test_far_initial_condition_stops_at_envelope(aircraft, controllers):
    tr = simulate(aircraft, controllers["G3"], [30.0, 0.2, 0.0, 0.0], 10.0)
    assert not tr.completed
    assert "angle of attack" in tr.message
    assert "left the envelope" in tr.message
    assert tr.t_end < 10.0
    assert np.all(np.isfinite(tr.states))
    assert np.all(np.isfinite(tr.time))
    assert np.all(np.isfinite(tr.inputs))
    assert tr.time.size == tr.states.shape[0] == len(tr.active)
    assert np.all(np.diff(tr.time) > 0)


def test_state_bound_stops_run(aircraft, controllers, x0):
    lo = [-np.inf, -np.inf, -0.01, -np.inf]
    hi = [np.inf] * 4
    tr = simulate(
        aircraft,
        controllers["G3"],
        x0,
        10.0,
        switches=[(controllers["G1"], 3.0)],
        state_bounds=(lo, hi),
    )
    assert not tr.completed
    assert "theta" in tr.message
    assert "fell below the bound -0.01" in tr.message
    assert tr.t_end < 3.0
    assert tr.active[-1] == "G3"
    assert np.all(np.isfinite(tr.states))
    # the run ends at the crossing: the last sample sits on the bound, none beyond it
    assert tr.states[-1, 2] == pytest.approx(-0.01, abs=1e-8)
    assert np.all(tr.states[:, 2] >= -0.01 - 1e-8)


def test_state_bound_stop_is_located_at_the_crossing(aircraft, controllers, x0):
    lo = [-np.inf, -np.inf, -0.01, -np.inf]
    tr = simulate(aircraft, controllers["G3"], x0, 10.0, state_bounds=(lo, [np.inf] * 4))
    assert not tr.completed
    assert np.all(tr.states[:-1, 2] >= -0.01)
    assert tr.states[-1, 2] == pytest.approx(-0.01, abs=1e-6)


@pytest.mark.parametrize(
    ("switch_times", "t_final", "pattern"),
    [
        ([12.0], 10.0, r"switch at t = 12\.0 s is not before t_final = 10\.0 s"),
        ([10.0], 10.0, "not before t_final"),
        ([5.0, 4.0], 10.0, r"switch to G4 at t = 4\.0 s is not after the previous one \(5\.0 s\)"),
        ([5.0, 5.0], 10.0, "not after the previous one"),
        ([0.0], 10.0, "not after the previous one"),
    ],
)
def test_bad_schedule(aircraft, controllers, x0, switch_times, t_final, pattern):
    children = [controllers["G1"], controllers["G4"]]
    switches = list(zip(children[: len(switch_times)], switch_times, strict=True))
    with pytest.raises(SimulationError, match=pattern):
        simulate(aircraft, controllers["G3"], x0, t_final, switches=switches)


@pytest.mark.parametrize(
    ("x_init", "pattern"),
    [
        ([50.0, 0.0, 0.0, 0.0], "outside the envelope: airspeed"),
        ([21.0, 0.4, 0.0, 0.0], "outside the envelope: angle of attack"),
        ([21.0, 0.0, 0.0], r"x0 must be \[V, alpha, theta, q\] \(4 numbers\), got 3"),
    ],
)
def test_bad_initial_condition(aircraft, controllers, x_init, pattern):
    with pytest.raises(SimulationError, match=pattern):
        simulate(aircraft, controllers["G3"], x_init, 10.0)


def test_other_bad_arguments(aircraft, controllers, x0):
    with pytest.raises(SimulationError, match="must be after t0"):
        simulate(aircraft, controllers["G3"], x0, 0.0)
    with pytest.raises(SimulationError, match="solver must be one of"):
        simulate(aircraft, controllers["G3"], x0, 1.0, solver="euler")
    with pytest.raises(SimulationError, match="outside the state bounds"):
        simulate(aircraft, controllers["G3"], x0, 1.0, state_bounds=([22, -1, -1, -1], [30, 1, 1, 1]))


# --------------------------------------------------------------------------- outputs
def test_to_csv_round_trip_and_no_overwrite(g3_g1, tmp_path):
    p = g3_g1.to_csv(tmp_path / "out" / "traj.csv")
    with p.open(newline="", encoding="utf-8") as fh:
        rows = list(csv.reader(fh))
    header, body = rows[0], rows[1:]
    assert header[0] == "t_s"
    assert header[-1] == "active"
    assert len(body) == g3_g1.time.size
    data = np.array([[float(v) for v in r[:-1]] for r in body])
    assert_array_equal(data[:, 0], g3_g1.time)
    assert_array_equal(data[:, 1:5], g3_g1.states)
    assert_array_equal(data[:, 5:7], g3_g1.inputs)
    assert_array_equal(data[:, 7:9], g3_g1.position)
    assert tuple(r[-1] for r in body) == g3_g1.active
    loaded = np.genfromtxt(p, delimiter=",", skip_header=1, usecols=range(9))
    assert_array_equal(loaded[:, 1:5], g3_g1.states)
    before = p.read_bytes()
    with pytest.raises(TrustUAVError, match="exists; choose another path"):
        g3_g1.to_csv(p)
    assert p.read_bytes() == before
    g3_g1.to_csv(p, overwrite=True)
    assert p.read_bytes() == before
    with pytest.raises(ArgumentError, match=r"^overwrite must be True or False, got int 1"):
        g3_g1.to_csv(p, overwrite=1)
    with pytest.raises(ArgumentError, match=r"^path must be the path of a CSV file"):
        g3_g1.to_csv(b"t.csv")


def test_sample(g3_g1):
    s = g3_g1.sample([1.0, 3.0, 5.0, 10.0])
    assert_allclose(s.time, [1.0, 3.0, 5.0, 10.0], atol=1e-12, rtol=0)
    assert s.active == ("G3", "G1", "G1", "G1")
    for k, t in enumerate([1.0, 5.0, 10.0]):
        i = int(np.argmin(np.abs(g3_g1.time - t)))
        assert_array_equal(s.states[[0, 2, 3][k]], g3_g1.states[i])
    # at the switch the child's sample is taken
    j = np.nonzero(g3_g1.time == 3.0)[0][-1]
    assert_array_equal(s.inputs[1], g3_g1.inputs[j])
    with pytest.raises(SimulationError, match="not an output time"):
        g3_g1.sample([1.005])
    with pytest.raises(SimulationError, match="ended at 10"):
        g3_g1.sample([11.0])
    with pytest.raises(SimulationError, match=r"^times must hold finite numbers, got NaN") as e:
        g3_g1.sample([1.0, np.nan])
    assert isinstance(e.value, ArgumentError)
    assert g3_g1.sample([]).time.size == 0


def test_timepts(aircraft, controllers, x0):
    ts = [0.0, 2.5, 5.0, 7.5, 10.0]
    tr = simulate(aircraft, controllers["G3"], x0, 10.0, timepts=ts, **TIGHT)
    assert_array_equal(tr.time, ts)
    assert tr.active == ("G3",) * 5
    ref = _scipy(aircraft, controllers["G3"], np.r_[x0, 0.0, 0.0], 0.0, 10.0, ts)
    assert_allclose(np.c_[tr.states, tr.position], ref, atol=1e-7, rtol=0)


def test_to_dict_values(g3_g1, aircraft, controllers, x0):
    """The dict of two samples holds scipy's flight there and the control law's commands."""
    d = g3_g1.sample([5.0, 10.0]).to_dict()
    assert d["t"] == [5.0, 10.0]
    y3 = _scipy(aircraft, controllers["G3"], np.r_[x0, 0.0, 0.0], 0.0, 3.0, [3.0])[-1]
    ref = _scipy(aircraft, controllers["G1"], y3, 3.0, 10.0, [5.0, 10.0])
    assert_allclose(d["x"], ref[:, :4], atol=1e-7, rtol=0)
    assert_allclose(np.c_[d["X"], d["h"]], ref[:, 4:], atol=1e-7, rtol=0)
    G1 = controllers["G1"]
    assert_allclose(d["u"], G1.u_ref - (ref[:, :4] - G1.x_ref) @ G1.gain.T, atol=1e-7, rtol=0)
    assert d["active"] == ["G1", "G1"]
    assert d["inputs_within_limits"] is False  # G1's C_T dips below 0 after the switch


def test_plot_draws_the_trajectory(g3_g1):
    """Seven panels draw V, α, θ, q (degrees), C_T, δe (degrees) and γ = θ − α (degrees) against
    time, one line per FCM run in time order; the eighth draws the path h against X."""
    from trustuav.analysis.figures import fcm_colour

    fig = g3_g1.plot()
    try:
        assert isinstance(fig, matplotlib.figure.Figure)
        assert len(fig.axes) == 8
        assert "G3 → G1" in fig._suptitle.get_text()
        x, u = g3_g1.states, g3_g1.inputs
        deg = np.degrees
        panels = [
            x[:, 0],
            deg(x[:, 1]),
            deg(x[:, 2]),
            deg(x[:, 3]),
            u[:, 0],
            deg(u[:, 1]),
            deg(x[:, 2] - x[:, 1]),
        ]
        for k, (ax, want) in enumerate(zip(fig.axes, panels, strict=False)):
            *lines, switch = ax.get_lines()
            # G3's run, then G1's, each in its FCM's one colour (the report's and the mission pages')
            assert [ln.get_color() for ln in lines] == [fcm_colour("G3"), fcm_colour("G1")], k
            assert_array_equal(switch.get_xdata(), [3.0, 3.0])  # the switch marked
            assert_array_equal(np.concatenate([ln.get_xdata() for ln in lines]), g3_g1.time)
            assert_allclose(np.concatenate([ln.get_ydata() for ln in lines]), want, rtol=1e-15, atol=0)
        path = fig.axes[7].get_lines()
        assert_array_equal(np.concatenate([ln.get_xdata() for ln in path]), g3_g1.position[:, 0])
        assert_array_equal(np.concatenate([ln.get_ydata() for ln in path]), g3_g1.position[:, 1])
    finally:
        plt.close(fig)
