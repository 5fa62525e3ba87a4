"""The supervisor (docs/supervisor.md): missions, verified switches, deferral and rejection,
the embeddable step loop, verification under uncertainty, and clear errors."""

from __future__ import annotations

import itertools
import json
import math
import re
import sys
from pathlib import Path

import numpy as np
import pytest

from trustuav.errors import TrustUAVError

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

ROOT = Path(__file__).resolve().parent.parent
MISSIONS = ROOT / "missions"


def _raw(name: str) -> dict:
    return tomllib.loads((MISSIONS / name).read_text(encoding="utf-8"))


def _mission(name: str, **changes):
    from trustuav.supervisor.mission import mission_from_dict

    raw = _raw(name)
    for k, v in changes.items():
        if isinstance(v, dict):
            raw.setdefault(k, {}).update(v)
        else:
            raw[k] = v
    if isinstance(changes.get("duration"), float):  # a shorter mission keeps the instructions that fit
        raw["instructions"] = [i for i in raw["instructions"] if i.get("at", 0.0) < raw["duration"]]
    return mission_from_dict(raw, source=name, base=MISSIONS)


@pytest.fixture(scope="module")
def paper_run(tmp_path_factory, runner):
    from trustuav.cli import app
    from trustuav.supervisor.report import read_events

    out = tmp_path_factory.mktemp("paper")
    res = runner.invoke(app, ["mission", str(MISSIONS / "paper.toml"), "--out", str(out), "--json"])
    assert res.exit_code == 0, res.output
    summary = json.loads(res.stdout)
    return out, read_events(out / "events.jsonl"), summary


def test_paper_logged_max_re_eig_is_the_largest_over_the_flight(paper_run):
    """The figure a verified switch logs as "max Re λ" (and as its candidate's
    ``max_real_eig``) is the largest real part of the eigenvalues of A_G(x) over the monitoring
    samples of the candidate's flight: numpy's eigenvalues at each sample of the same flight
    (tu.simulate, tighter tolerances), not those at the sample nearest instability alone."""
    import trustuav as tu

    _out, events, _ = paper_run
    i, sw = next((i, e) for i, e in enumerate(events) if e["kind"] == "switch")  # G3 → G2 at 1 s
    cand = next(c for c in events[i - 1]["candidates"] if c["name"] == sw["to"])
    printed = float(re.search(r"max Re λ at the samples = (-?[0-9.e+-]+)\)", sw["reason"]).group(1))
    raw = _raw("paper.toml")
    horizon, samples = raw["verification"]["horizon"], raw["verification"]["samples"]
    c = tu.paper_controllers()[sw["to"]]
    t0 = sw["t"]
    ts = t0 + horizon * np.linspace(0.0, 1.0, samples)
    tr = tu.simulate(c.aircraft, c, sw["state"], t0 + horizon, t0=t0, timepts=ts, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(tr.time, ts, rtol=0, atol=1e-9)
    J = tu.monitor(c, tr.states).jacobian
    per_sample = np.linalg.eigvals(J).real.max(axis=1)
    np.testing.assert_allclose(cand["max_real_eig"], per_sample.max(), rtol=1e-5)
    assert printed == float(f"{per_sample.max():.3g}")
    # here the sample nearest instability (the smallest Routh-Hurwitz margin, scaled as the
    # kernel scales it) is not the one with the largest Re λ: Re λ there (−2.50, the figure
    # logged before) is well below the maximum (−1.70)
    from trustuav.engine._linalg import charpoly4, routh_hurwitz

    a = charpoly4(J)
    b1, b3, b4, d2, d3 = routh_hurwitz(a)
    r = np.maximum(np.abs(a[0]), 1e-12)
    margin = np.min(np.stack([b1 / r, b3 / r**3, b4 / r**4, d2 / r**3, d3 / r**6]), axis=0)
    assert per_sample[np.argmin(margin)] < per_sample.max() - 0.5


def _trajectory(out: Path):
    import csv

    with (out / "trajectory.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    t = np.array([float(r["t_s"]) for r in rows])
    x = np.array([[float(r[k]) for k in ("V_mps", "alpha_rad", "theta_rad", "q_radps")] for r in rows])
    u = np.array([[float(r["CT"]), float(r["delta_e_rad"])] for r in rows])
    return t, x, u, [r["active"] for r in rows]


# --------------------------------------------------------------------------- the paper's scenario
def _fly(rhs, y0, t0, t1):
    """scipy's own flight of a closed-loop right-hand side (rtol 1e-10), dense."""
    from scipy.integrate import solve_ivp

    sol = solve_ivp(rhs, (t0, t1), y0, method="DOP853", rtol=1e-10, atol=1e-12, dense_output=True)
    assert sol.success, sol.message
    return sol


@pytest.mark.slow
def test_paper_every_switch_verified_before_it_happened(paper_run, aircraft):
    """Each direct switch is checked again without the supervisor: scipy flies the child's closed
    loop from the recorded switch state for the 10 s horizon; it must settle on the child's
    auxiliary equilibrium (within 1e-4 over the last quarter) with 0 ≤ C_T and |δe| ≤ 0.35."""
    from trustuav import paper_controllers
    from trustuav.analysis.equilibria import auxiliary_equilibrium
    from trustuav.analysis.simulate import closed_loop_vector_field

    _out, events, summary = paper_run
    cs = paper_controllers(aircraft)
    for e in events:
        assert e["kind"] in ("instruction", "check", "switch", "defer", "reject")
    switches = [(i, e) for i, e in enumerate(events) if e["kind"] == "switch"]
    # two two-hop routes: G3 → G2 → G4 and G3 → G2 → G1, and G1 → G2 → G3
    assert [e["to"] for _, e in switches] == ["G2", "G3", "G2", "G4", "G3", "G2", "G1", "G2", "G3"]
    direct = 0
    for i, e in switches:
        check = events[i - 1]
        assert check["kind"] == "check" and check["t"] == e["t"] and check["to"] == e["to"]
        c = cs[e["to"]]
        # auditable without the library: the gain and reference that travel are the child's
        np.testing.assert_array_equal(e["gain"], c.gain)
        np.testing.assert_array_equal(e["reference"]["x"], c.x_ref)
        np.testing.assert_array_equal(e["reference"]["u"], c.u_ref)
        if "route" in e:  # the first hop of a route is verified with its second hop
            continue
        direct += 1
        sol = _fly(closed_loop_vector_field(aircraft, c), np.r_[e["state"], 0.0, 0.0], 0.0, 10.0)
        ts = np.linspace(0.0, 10.0, 2001)
        x = sol.sol(ts)[:4].T
        u = c.u_ref - (x - c.x_ref) @ np.asarray(c.gain).T
        assert u[:, 0].min() >= 0.0 and np.abs(u[:, 1]).max() <= 0.35, (e["t"], e["to"])
        tail = np.linalg.norm(x[ts >= 7.5] - auxiliary_equilibrium(c).state, axis=1).max()
        assert tail < 1e-4, (e["t"], e["to"], tail)
    assert direct >= 5
    # some decisions were taken in the active FCM's transient (eq. 19), others at its steady state
    kinds = {e.get("transcription") for e in events if e["kind"] == "check"}
    assert {"TTT", "SSTT"} <= kinds
    assert not summary["rejected"] and not summary["deferred"]


@pytest.mark.slow
def test_paper_trajectory_converges_after_each_switch_with_nonnegative_thrust(paper_run, aircraft):
    from trustuav.analysis.equilibria import auxiliary_equilibrium
    from trustuav.controllers.files import paper_controllers

    out, events, _ = paper_run
    t, x, u, active = _trajectory(out)
    assert np.all(u[:, 0] >= 0.0)  # C_T ≥ 0 all along
    cs = paper_controllers(aircraft)
    x_a = {n: auxiliary_equilibrium(c).state for n, c in cs.items()}
    sw = [e for e in events if e["kind"] == "switch"]
    ends = [e["t"] for e in sw[1:]] + [t[-1]]
    for e, t_end in zip(sw, ends):
        seg = (t >= e["t"]) & (t <= t_end) & np.array([a == e["to"] for a in active])
        d = np.linalg.norm(x[seg] - x_a[e["to"]], axis=1)
        assert d[-1] < d[0] or d[0] < 1e-3, (e["to"], d[0], d[-1])
        if t_end - e["t"] >= 10.0:  # flown for a whole verification horizon: settled
            assert d[-1] < 1e-4, (e["to"], e["t"], d[-1])


@pytest.mark.slow
def test_paper_outputs_written(paper_run):
    """The page embeds exactly the two figures written beside it, each a PNG."""
    import base64

    out, _, summary = paper_run
    page = (out / "mission.html").read_text()
    embedded = re.findall(r"data:image/png;base64,([A-Za-z0-9+/=]+)", page)
    files = [(out / f).read_bytes() for f in ("flight_path.png", "controls.png")]
    assert all(b.startswith(b"\x89PNG\r\n\x1a\n") for b in files)
    assert sorted(base64.b64decode(b) for b in embedded) == sorted(files)
    assert "switched 9 times" in " ".join(summary["text"])


# --------------------------------------------------------------------------- impossible
def test_impossible_request_rejected_at_once_with_the_proof_and_the_uav_stays():
    """missions/impossible.toml: C_T ≤ 0.02 and the only FCM that flies γ = 0.02, G4, needs a
    steady C_T of 0.0232. The rejection is immediate and worded as a proof, with the numbers (the
    old case, C_T ≤ 0.026, now succeeds by a transient route: tests/test_routes_transient.py)."""
    from trustuav.supervisor import run_mission

    res = run_mission(_mission("impossible.toml"))
    kinds = [e["kind"] for e in res.events]
    assert kinds == ["instruction", "reject"]
    r = res.events[-1]
    assert r["t"] == 4.0
    assert r["reason"].startswith("proven impossible with this FCM set: no FCM flies γ = 0.02 ± 0.002 rad")
    assert "CT within [0, 0.02]" in r["reason"] and "the steady CT of G4 is 0.02315" in r["reason"]
    assert "not a proof" not in r["reason"]
    assert set(res.active) == {"G3"}
    assert np.all(res.commands[:, 0] <= 0.02) and np.all(res.commands[:, 0] >= 0.0)


def test_profile_with_the_designed_library_holds_each_leg():
    """missions/profile-library.toml: every switch verified before it happened, every leg
    reached and held (the library has a true hold FCM), and C_T never below 0."""
    from trustuav.supervisor import run_mission

    res = run_mission(_mission("profile-library.toml"))
    switches = [e for e in res.events if e["kind"] == "switch"]
    assert len(switches) >= 6 and all(e["verified"] is True for e in switches)
    assert not any(e["kind"] in ("defer", "reject") for e in res.events)
    h, t = res.position[:, 1], res.time
    for target, (a, b) in ((106.0, (15.0, 19.0)), (96.0, (60.0, 94.0)), (102.0, (120.0, 140.0))):
        leg = (t >= a) & (t <= b)
        assert np.all(np.abs(h[leg] - target) < 1.0), (target, h[leg].min(), h[leg].max())
        assert np.ptp(h[leg]) < 0.1  # held: the hold FCM flies level
    assert np.all(res.commands[:, 0] >= 0.0)


# --------------------------------------------------------------------------- embedding
def test_step_by_hand_matches_the_mission_runner():
    """Another simulator's loop: scipy's solve_ivp flies each control period under the active
    FCM's law, ``Supervisor.step`` decides at every period; same trajectory as run_mission."""
    from scipy.integrate import solve_ivp

    from trustuav.analysis.simulate import closed_loop_vector_field
    from trustuav.supervisor import run_mission

    m = _mission("paper.toml", duration=20.0)
    ref = run_mission(m)
    sup = m.supervisor()
    rhs = {n: closed_loop_vector_field(m.aircraft, m.fcms[n].controller) for n in m.fcms}
    T, t_end = m.spec.control_period, m.spec.duration
    t, y, k = 0.0, np.r_[m.x0, m.spec.position0], 0
    got_t, got_y = [], []
    while t < t_end - 1e-9:
        u = sup.step(t, y)
        assert u.shape == (2,) and np.allclose(u, sup.control(y))
        k += 1
        t1 = min(k * T, t_end, sup.next_deadline(t))
        if t1 < k * T - 1e-9:
            k -= 1
        sol = solve_ivp(rhs[sup.active], (t, t1), y, method="DOP853", rtol=1e-11, atol=1e-12)
        t, y = t1, sol.y[:, -1]
        got_t.append(t)
        got_y.append(y)
    got_t, got_y = np.array(got_t), np.array(got_y)
    sw_ref = [(e["t"], e["to"]) for e in ref.events if e["kind"] == "switch"]
    sw_hand = [(e["t"], e["to"]) for e in sup.events if e["kind"] == "switch"]
    assert sw_hand == sw_ref and len(sw_ref) == 4
    # the runner's samples at the same times (a switch time has two: take the later one)
    idx = [int(np.flatnonzero(np.isclose(ref.time, tt, atol=1e-9))[-1]) for tt in got_t]
    err = np.abs(ref.states[idx] - got_y[:, :4]).max()
    assert err < 1e-5, err
    assert np.abs(ref.position[idx] - got_y[:, 4:]).max() < 1e-4


def test_step_rejects_a_nan_state_without_raising():
    from trustuav.controllers.files import paper_controllers
    from trustuav.supervisor import Supervisor, fcm_set

    sup = Supervisor(fcm_set(paper_controllers()), "G3")
    sup.request("climb")
    u = sup.step(0.5, [np.nan, 0.0, 0.0, 0.0])
    assert np.all(np.isfinite(u)) and sup.active == "G3"
    assert sup.events[-1]["kind"] == "reject" and "not finite" in sup.events[-1]["reason"]
    # an unknown FCM at run time is a reject too, and the loop goes on
    assert sup.request("fcm G9")["kind"] == "reject"
    u = sup.step(1.0, sup.fcms["G3"].state)  # the climb arrives now
    assert sup.active == "G2" and np.all(np.isfinite(u))


def test_verification_does_not_depend_on_the_order_flights_are_scheduled():
    """The supervisor sends the costliest candidates' flights to the thread pool first (by the
    steps they took last time); the results, in the caller's order, are the same as the first
    time, when nothing was known, and as each candidate verified alone."""
    from trustuav.controllers.files import paper_controllers
    from trustuav.supervisor import Supervisor, fcm_set, sample_variants

    cs = paper_controllers()
    nominal = fcm_set(cs)
    variants = sample_variants(nominal.params, 4, seed=3, relative={"mass": 0.02, "Cm_alpha": 0.1})
    sup = Supervisor(fcm_set(cs, variants=variants), "G3")
    names, x = ["G1", "G2", "G4"], sup.fcms["G3"].state + np.array([0.05, 0.001, 0.0, 0.01])
    ver, g = sup._verifier, sup.controller.gains
    first = ver.verify(names, 1.0, x, np.zeros(2), [None] * 3, g)
    steps = dict(ver.steps)
    assert sorted(steps) == names
    assert sorted(names, key=lambda n: -steps[n]) != names  # the second call reorders them
    again = ver.verify(names, 1.0, x, np.zeros(2), [None] * 3, g)
    alone = [ver.verify([n], 1.0, x, np.zeros(2), [None], g)[0] for n in names]
    assert again == first and alone == first


@pytest.mark.slow
def test_supervisor_and_engine_verify_through_one_reduction():
    """One verification (engine/_verify.reduce_flight): the supervisor's kernel with the
    engine's options (the final distance only, no stop at an input limit) gives the engine's
    verdict and distance for the same switch; its own options (the last quarter of the
    horizon) refuse a flight that is within tol at the end but not over the last quarter."""
    import trustuav as tu
    from trustuav.engine import Verdict
    from trustuav.engine._verify import child_batch
    from trustuav.supervisor import Supervisor, fcm_set
    from trustuav.supervisor._kernel import verify_batch

    cs = tu.paper_controllers()
    sup = Supervisor(fcm_set(cs), "G3")
    s = sup.settings
    # the paper mission's first switch, G3 → G2 at t_d = 1 s, by the public function
    v = tu.verify_switch(cs["G3"], cs["G2"], tu.paper_x0(), 1.0, horizon=s.horizon, tol=s.tolerance)
    assert v.verified
    p, g, rest = sup._verifier.members(("G2",), False)
    y0 = np.r_[v.x_dp, 0.0, 0.0][None]
    t0 = np.array([1.0])
    args = (p, g, y0, t0, *rest)
    as_engine = verify_batch(*args, n_samples=s.samples, tail_fraction=0.0, input_stops=False)
    own = verify_batch(*args, n_samples=s.samples)
    # the engine's own kernel on the same flight: the same verdict and the same distance
    horizon, x_a, tol, rtol, atol, x_lo, x_hi, saturate, check = rest[:9]
    eng = child_batch(
        p, g, y0, t0, horizon, x_a, tol, rtol, atol, x_lo, x_hi, saturate, check > 0, np.array([True]),
        n_samples=s.samples,
    )  # fmt: skip
    assert int(as_engine.verdict[0]) == int(eng.verdict[0]) == int(own.verdict[0]) == Verdict.TRUSTABLE
    # (the flights are the engine's and the supervisor's solves, each within rtol = 1e-7: the
    # distances, about 1e-9 here, agree to the solvers' error)
    np.testing.assert_array_equal(as_engine.tail_distance, as_engine.final_distance)
    np.testing.assert_allclose(as_engine.final_distance, eng.final_distance, rtol=0, atol=1e-9)
    np.testing.assert_allclose(as_engine.final_distance[0], v.final_distance, rtol=0, atol=1e-9)
    np.testing.assert_allclose(as_engine.x_stop, eng.x_stop, rtol=0, atol=1e-8)
    # a tol between the final distance and the largest over the last quarter
    final, tail = float(own.final_distance[0]), float(own.tail_distance[0])
    assert final < tail
    tight = (*rest[:2], np.full(1, math.sqrt(final * tail)), *rest[3:])
    args = (p, g, y0, t0, *tight)
    assert int(verify_batch(*args, n_samples=s.samples, tail_fraction=0.0)[0][0]) == Verdict.TRUSTABLE
    assert int(verify_batch(*args, n_samples=s.samples)[0][0]) == Verdict.NOT_CONVERGED


def test_settings_and_the_mission_schema_share_one_table_of_ranges():
    """Each of the supervisor's ranges and defaults is stated once (SETTINGS_RANGES): the
    mission schema's defaults and bounds are read from it, and Settings checks itself with it."""
    from trustuav.supervisor import Settings
    from trustuav.supervisor.core import SETTINGS_RANGES
    from trustuav.supervisor.mission import MissionError, _Verification

    schema = _Verification()
    for k, r in SETTINGS_RANGES.items():
        assert getattr(schema, k) == getattr(Settings(), k) == r.default
    assert schema.two_hop is Settings().two_hop
    bad_values = {"horizon": 601.0, "samples": 1, "rtol": 1.0, "timeout": -1.0, "max_candidates": 65}
    for k, bad in bad_values.items():
        with pytest.raises(TrustUAVError, match=f"^{k} must be "):
            Settings(**{k: bad})
        with pytest.raises(MissionError, match=f"verification.{k}"):
            _mission("paper.toml", verification={k: bad})


# --------------------------------------------------------------------------- uncertainty
@pytest.mark.slow
def test_uncertain_schedule_holds_for_every_variant(aircraft):
    """Fly every aircraft variant (and its gust) through the switch schedule the mission
    recorded, with scipy on each variant's own right-hand side written again in numpy
    (tests/test_monitor.py's model with the variant's scaled parameters, plus its wind on V̇
    and α̇): each stays in the envelope, its commands within the
    limits; and the nominal variant's flight is the trajectory the mission recorded."""

    from test_monitor import _dynamics as numpy_dynamics
    from trustuav.supervisor import run_mission

    m = _mission("profile-uncertain.toml", duration=50.0, uncertainty={"variants": 12, "corner_phases": 1})
    res = run_mission(m)
    sw = res.switches()
    var = m.fcms.variants
    # the nominal aircraft, the 2³ corners of the declared box, 11 random draws
    assert var.n_corners == 8 and var.count == 12 + 8
    assert len(sw) >= 1 and all(e["verified"] for e in sw)
    for e in sw:
        check = res.events[res.events.index(e) - 1]
        c = next(c for c in check["candidates"] if c["name"] == e["to"])
        assert c["variants"] == var.count and c["variants_failed"] == 0
    w = var.wind
    const, amp, omega, phase = (np.asarray(a, float) for a in (w.const, w.amp, w.omega, w.phase))
    sched = [(0.0, m.spec.initial_fcm)] + [(e["t"], e["to"]) for e in sw] + [(m.spec.duration, None)]
    lo, hi = m.fcms.u_lower, m.fcms.u_upper
    assert m.aircraft.V_range == aircraft.V_range and m.aircraft.alpha_range == aircraft.alpha_range
    (V_lo, V_hi), (a_lo, a_hi) = aircraft.V_range, aircraft.alpha_range
    for v in range(var.count):
        ac = m.aircraft.replace(**{k: getattr(m.aircraft, k) * s[v] for k, s in var.scales.items()})
        y = np.r_[m.x0, m.spec.position0]
        for (ta, name), (tb, _) in itertools.pairwise(sched):
            c = m.fcms[name].controller
            G, xr, ur = np.asarray(c.gain), np.asarray(c.x_ref), np.asarray(c.u_ref)

            def rhs(t, y, ac=ac, G=G, xr=xr, ur=ur, v=v):
                x = y[:4]
                d = const[v] + amp[v] * np.sin(omega[v] * t + phase[v])
                V, alpha, theta = x[0], x[1], x[2]
                kin = [V * math.cos(theta - alpha), V * math.sin(theta - alpha)]
                return np.r_[numpy_dynamics(ac, x, ur - G @ (x - xr)) + np.r_[d, 0.0, 0.0], kin]

            sol = _fly(rhs, y, ta, tb)
            ts = np.linspace(ta, tb, max(3, math.ceil((tb - ta) / 0.05)))
            X = sol.sol(ts)[:4].T
            assert np.all((X[:, 0] > V_lo) & (X[:, 0] < V_hi)), (v, name, ta)
            assert np.all((X[:, 1] > a_lo) & (X[:, 1] < a_hi)), (v, name, ta)
            cmd = c.u_ref - (X - c.x_ref) @ np.asarray(c.gain).T
            assert np.all(cmd >= lo - 1e-12) and np.all(cmd <= hi + 1e-12), (v, name, ta)
            if v == 0:  # the flown aircraft meets the nominal variant's wind
                seg = (res.time >= ta) & (res.time <= tb) & np.array([a == name for a in res.active])
                err = np.abs(res.states[seg] - sol.sol(res.time[seg])[:4].T).max()
                assert err < 1e-5, (name, ta, err)
            y = sol.y[:, -1]


# --------------------------------------------------------------------------- errors before anything runs
@pytest.mark.parametrize(
    "change, words",
    [
        ({"colour": "red"}, "key 'colour': not a known key"),
        ({"verification": {"horizn": 5.0}}, "key 'verification.horizn': not a known key"),
        ({"instructions": [{"at": 1.0, "do": "fcm", "fcm": "G9"}]}, "unknown FCM 'G9'"),
        ({"initial_fcm": "G7"}, "key 'initial_fcm': unknown FCM 'G7'"),
        (
            {"instructions": [{"at": 5.0, "do": "climb"}, {"at": 2.0, "do": "descend"}]},
            "instructions[1].at = 2 s comes before",
        ),
        ({"duration": "60"}, "key 'duration': Input should be a valid number (got '60')"),
        ({"instructions": [{"at": 1.0, "do": "gamma"}]}, "gamma.gamma': missing"),
        # sizes bounded before any flight (stated in the message)
        ({"control_period": 1e-9}, "key 'control_period': Input should be greater than or equal to 0.001"),
        (
            {"duration": 3600.0, "control_period": 0.001},
            "3.6e+06 control periods, above the limit of 100,000",
        ),
        (
            {"verification": {"recheck": 1e-9}},
            "key 'verification.recheck': Input should be greater than or equal to 0.01",
        ),
    ],
)
def test_bad_mission_files_are_clear_errors(change, words):
    from trustuav.supervisor.mission import MissionError

    with pytest.raises(MissionError) as e:
        _mission("paper.toml", **change)
    assert isinstance(e.value, TrustUAVError)
    assert words in str(e.value), str(e.value)


def test_cli_bad_mission_is_one_line_exit_2(tmp_path, runner):
    from trustuav.cli import app

    bad = tmp_path / "bad.toml"
    bad.write_text(
        (MISSIONS / "impossible.toml").read_text() + '\n[[instructions]]\nat = 5.0\ndo = "fcm"\nfcm = "G9"\n'
    )
    res = runner.invoke(app, ["mission", str(bad), "--out", str(tmp_path / "o")])
    assert res.exit_code == 2
    lines = [ln for ln in res.stderr.splitlines() if ln.strip()]
    assert (
        len(lines) == 1
        and lines[0].startswith("error:")
        and "key 'instructions.1.fcm': unknown FCM 'G9'" in lines[0]
    )
    assert not (tmp_path / "o").exists()
