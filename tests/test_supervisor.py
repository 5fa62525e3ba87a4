"""The supervisor (docs/supervisor.md): missions, verified switches, deferral and rejection,
the embeddable step loop, verification under uncertainty, and clear errors."""

from __future__ import annotations

import itertools
import json
import math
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


def _trajectory(out: Path):
    import csv

    with (out / "trajectory.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    t = np.array([float(r["t_s"]) for r in rows])
    x = np.array([[float(r[k]) for k in ("V_mps", "alpha_rad", "theta_rad", "q_radps")] for r in rows])
    u = np.array([[float(r["CT"]), float(r["delta_e_rad"])] for r in rows])
    return t, x, u, [r["active"] for r in rows]


# --------------------------------------------------------------------------- the paper's scenario
def test_paper_every_switch_verified_before_it_happened(paper_run):
    _out, events, summary = paper_run
    keys = {"t", "kind", "state", "from", "to", "verified", "reason"}
    for e in events:
        assert keys <= set(e), e
        assert e["kind"] in ("instruction", "check", "switch", "defer", "reject")
    switches = [(i, e) for i, e in enumerate(events) if e["kind"] == "switch"]
    assert len(switches) == 9  # two two-hop routes: G3 → G2 → G4 and G3 → G2 → G1, and G1 → G2 → G3
    assert [e["to"] for _, e in switches] == ["G2", "G3", "G2", "G4", "G3", "G2", "G1", "G2", "G3"]
    for i, e in switches:
        check = events[i - 1]
        assert check["kind"] == "check" and check["verified"] is True and check["to"] == e["to"]
        assert check["t"] == e["t"] and check["state"] == e["state"]
        assert e["verified"] is True
        c = next(c for c in check["candidates"] if c["name"] == e["to"]) if "route" not in e else None
        if c is not None:
            assert c["verified"] is True and c["tail_distance"] < 1e-4 and c["u_range"][0][0] >= 0.0
        # auditable without the library: the gain and reference travel with the switch
        assert (
            np.shape(e["gain"]) == (2, 4) and len(e["reference"]["x"]) == 4 and len(e["reference"]["u"]) == 2
        )
    # some decisions were taken in the active FCM's transient (eq. 19), others at its steady state
    kinds = {e.get("transcription") for e in events if e["kind"] == "check"}
    assert {"TTT", "SSTT"} <= kinds
    assert not summary["rejected"] and not summary["deferred"]


def test_paper_trajectory_converges_after_each_switch_with_nonnegative_thrust(paper_run, aircraft):
    from trustuav.analysis.equilibria import auxiliary_equilibrium
    from trustuav.controllers.design import paper_controllers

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


def test_paper_outputs_written(paper_run):
    out, _, summary = paper_run
    for f in (
        "events.jsonl",
        "trajectory.csv",
        "flight_path.png",
        "controls.png",
        "mission.html",
        "summary.json",
    ):
        assert (out / f).stat().st_size > 0
    page = (out / "mission.html").read_text()
    assert page.count("data:image/png;base64,") == 2 and "<table>" in page
    assert "switched 9 times" in " ".join(summary["text"])


# --------------------------------------------------------------------------- impossible
def test_impossible_request_deferred_then_rejected_and_the_uav_stays():
    from trustuav.supervisor import run_mission

    res = run_mission(_mission("impossible.toml"))
    kinds = [e["kind"] for e in res.events]
    assert kinds[0] == "instruction" and "defer" in kinds and kinds[-1] == "reject"
    assert "switch" not in kinds
    d = next(e for e in res.events if e["kind"] == "defer")
    r = res.events[-1]
    assert d["t"] == 4.0 and r["t"] == pytest.approx(14.0)  # the timeout of 10 s
    checks = [e for e in res.events if e["kind"] == "check"]
    assert len(checks) == 6 and all(c["verified"] is False for c in checks)  # t = 4, 6, ..., 14
    assert "CT below its lower limit" in r["reason"] and "CT above its upper limit 0.026" in r["reason"]
    assert set(res.active) == {"G3"}
    assert np.all(res.commands[:, 0] <= 0.026) and np.all(res.commands[:, 0] >= 0.0)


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
    from trustuav.controllers.design import paper_controllers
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
    from trustuav.controllers.design import paper_controllers
    from trustuav.supervisor import Supervisor, fcm_set, sample_variants

    cs = paper_controllers()
    nominal = fcm_set(cs)
    variants = sample_variants(nominal.params, 4, seed=3, relative={"mass": 0.02, "Cm_alpha": 0.1})
    sup = Supervisor(fcm_set(cs, variants=variants), "G3")
    names, x = ["G1", "G2", "G4"], sup.fcms["G3"].state + np.array([0.05, 0.001, 0.0, 0.01])
    first = sup._verify(names, 1.0, x, np.zeros(2), [None] * 3)
    steps = dict(sup._steps)
    assert sorted(steps) == names
    assert sorted(names, key=lambda n: -steps[n]) != names  # the second call reorders them
    again = sup._verify(names, 1.0, x, np.zeros(2), [None] * 3)
    alone = [sup._verify([n], 1.0, x, np.zeros(2), [None])[0] for n in names]
    assert again == first and alone == first


# --------------------------------------------------------------------------- uncertainty
def test_uncertain_schedule_holds_for_every_variant():
    """Fly every aircraft variant (and its gust) through the switch schedule the mission
    recorded: each stays in the envelope, and its commands within the limits."""
    from trustuav.engine._api import run_chunked, stack
    from trustuav.supervisor import run_mission
    from trustuav.supervisor._kernel import segment_batch

    m = _mission("profile-uncertain.toml", duration=50.0, uncertainty={"variants": 12})
    res = run_mission(m)
    sw = res.switches()
    assert len(sw) >= 2 and all(e["verified"] for e in sw)
    for e in sw:
        check = res.events[res.events.index(e) - 1]
        c = next(c for c in check["candidates"] if c["name"] == e["to"])
        assert c["variants"] == 12 and c["variants_failed"] == 0
    var = m.fcms.variants
    V = var.count
    sched = [(0.0, m.spec.initial_fcm)] + [(e["t"], e["to"]) for e in sw] + [(m.spec.duration, None)]
    y = np.tile(np.r_[m.x0, m.spec.position0], (V, 1))
    lo, hi = m.fcms.u_lower, m.fcms.u_upper
    for (ta, name), (tb, _) in itertools.pairwise(sched):
        g = m.fcms[name].controller.gains
        steps = max(2, math.ceil((tb - ta) / 0.5))
        for t0, t1 in itertools.pairwise(np.linspace(ta, tb, steps)):
            full = lambda v: np.full(V, float(v))  # noqa: E731
            seg = run_chunked(
                segment_batch,
                (
                    var.params,
                    stack([g] * V),
                    y,
                    full(t0),
                    full(t1),
                    full(1e-8),
                    full(1e-10),
                    np.full((V, 4), -np.inf),
                    np.full((V, 4), np.inf),
                    full(0.0),
                    var.wind,
                ),
                V,
                n_out=6,
            )
            assert np.all(seg.status == 0), (name, t0, seg.status)
            X = seg.ys[..., :4].reshape(-1, 4)
            cmd = g.u_ref - (X - g.x_ref) @ np.asarray(g.G).T
            assert np.all(cmd >= lo - 1e-12) and np.all(cmd <= hi + 1e-12), (name, t0)
            y = seg.y_stop
    assert np.all(y[:, 0] > 5.0)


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
