"""Whether each instruction of a mission was met (docs/supervisor.md, *Was each instruction
met?*): measured on the flown trajectory, and said in the summary, the page and the CLI. Each
expected number is computed here from the result's arrays, not copied from a run."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

MISSIONS = Path(__file__).resolve().parent.parent / "missions"


@pytest.fixture(scope="module")
def profile():
    """missions/profile.toml on the paper's gains (about 5 s warm)."""
    from trustuav.supervisor import run_mission

    return run_mission(MISSIONS / "profile.toml")


def _arrivals(result) -> list[float]:
    return [e["t"] for e in result.events if e["kind"] == "instruction" and e.get("source") == "planner"]


def _h_before(result, t: float) -> float:
    """h at the last sample at or before ``t`` (h is continuous through a switch)."""
    return float(result.position[result.time <= t + 1e-9, 1][-1])


def _steady_rate(result, a: float, b: float) -> float:
    """The climb rate over the last quarter of [a, b], by a least-squares line through h(t)."""
    s = (result.time >= b - 0.25 * (b - a)) & (result.time <= b)
    return float(np.polyfit(result.time[s], result.position[s, 1], 1)[0])


def test_profile_96_m_leg_is_not_met_by_the_altitude_it_drifted_to(profile):
    """Instruction 2, "reach 96 m, then hold": reached, then G3 (the paper's gains have no hold
    FCM) descends until instruction 3 arrives at 95 s; not met, by h(95 s) − 96 m."""
    from trustuav.supervisor import instruction_outcomes

    outcomes = instruction_outcomes(profile)
    assert [o.do for o in outcomes] == ["altitude"] * 3
    o = outcomes[1]
    t0, t1 = _arrivals(profile)[1:3]
    assert (o.t, o.t_end) == (t0, t1) and t1 == 95.0
    h_end = _h_before(profile, t1)
    assert 92.5 < h_end < 93.0  # the drift the review measured independently
    assert o.requested == 96.0 and o.unit == "m" and o.tolerance == 0.5
    assert o.achieved == pytest.approx(h_end, abs=1e-12)
    assert o.error == pytest.approx(h_end - 96.0, abs=1e-12)
    assert o.met is False
    # reached: the first sample at or below 96 m after the instruction arrived
    h, t = profile.position[:, 1], profile.time
    t_reach = float(t[(t >= t0) & (h <= 96.0)][0])
    assert f"reached 96 m at {t_reach:.4g} s" in o.reason
    # then held on G3, descending at its measured rate, which is G3's V_a sin γ
    rate = _steady_rate(profile, t_reach, t1)
    g3 = profile.mission.fcms["G3"]
    assert g3.mode == "descent" and rate == pytest.approx(g3.climb_rate, abs=1e-3)
    assert o.hold == f"no hold FCM: G3 used, descending at {abs(rate):.2f} m/s"
    assert o.hold == "no hold FCM: G3 used, descending at 0.20 m/s"
    assert o.hold in o.reason and o.fcm == "G3"


def test_profile_every_leg_measured_to_the_next_instruction_or_the_end(profile):
    """Each target is reached, and the hold on G3 loses 0.2 m/s until the next instruction
    (#1: 10 s, #2: 16 s, #3: 9.1 s to the end): none is held within ± 0.5 m."""
    from trustuav.supervisor import instruction_outcomes

    ends = [*_arrivals(profile)[1:], float(profile.time[-1])]
    for o, target, t1 in zip(instruction_outcomes(profile), (106.0, 96.0, 102.0), ends, strict=True):
        assert o.t_end == t1
        assert o.error == pytest.approx(_h_before(profile, t1) - target, abs=1e-12)
        assert o.error < -1.0 and not o.met
        assert "no hold FCM: G3 used, descending at 0.20 m/s" in o.reason


def test_profile_summary_says_which_instruction_was_not_met(profile):
    """summary.json: the outcomes under a key of their own; the existing keys unchanged."""
    from trustuav.supervisor.outcomes import instruction_outcomes
    from trustuav.supervisor.report import summary

    s = summary(profile)
    assert s["instructions"] == 3  # the count, as before
    assert s["instructions_met"] == 0
    rows = s["instruction_outcomes"]
    assert rows == [o.to_dict() for o in instruction_outcomes(profile)]
    r = rows[1]
    assert {"index", "do", "requested", "achieved", "error", "unit", "met", "reason"} <= set(r)
    assert r["index"] == 2 and r["met"] is False
    assert r["error"] == pytest.approx(_h_before(profile, 95.0) - 96.0, abs=1e-12)
    json.dumps(rows, allow_nan=False)
    text = " ".join(s["text"])
    assert "Met, as flown: 0 of 3 instructions" in text
    assert f"#2 reach 96 m, then hold (error {r['error']:+.3g} m)" in text
    assert "No instruction was deferred or rejected." in text  # still true: it was not met, as flown


@pytest.mark.slow
def test_paper_gamma_met_and_hold_not_met():
    """missions/paper.toml: "fly at γ = 0.02 ± 0.002" is met — the γ flown over the last
    quarter of its interval, θ − α averaged over the samples, is within 0.002 — and "hold" is
    not: G3 descends at 0.20 m/s, beyond the hold FCM's 21 mm/s."""
    from trustuav.supervisor import instruction_outcomes, run_mission

    res = run_mission(MISSIONS / "paper.toml")
    out = instruction_outcomes(res)
    arr = _arrivals(res)
    o = out[2]
    assert o.do == "gamma" and (o.t, o.t_end) == (arr[2], arr[3])
    a, b = o.t_end - 0.25 * (o.t_end - o.t), o.t_end
    s = (res.time >= a) & (res.time <= b)
    gamma = res.states[s, 2] - res.states[s, 1]
    assert np.ptp(gamma) < 1e-4  # steady
    assert o.achieved == pytest.approx(float(np.mean(gamma)), abs=1e-5)
    assert o.error == pytest.approx(o.achieved - 0.02, abs=1e-15)
    assert abs(o.error) <= 0.002 and o.met is True
    assert o.hold == ""
    climbs = [x for x in out if x.do in ("climb", "descend")]
    assert climbs and all(
        x.met and math.copysign(1, x.achieved) == (1 if x.do == "climb" else -1) for x in climbs
    )
    hold = out[5]
    assert hold.do == "hold" and hold.unit == "m/s" and hold.requested == 0.0
    rate = _steady_rate(res, hold.t, hold.t_end)
    assert hold.achieved == pytest.approx(rate, abs=1e-4) and hold.error == hold.achieved
    a, b = hold.t_end - 0.25 * (hold.t_end - hold.t), hold.t_end
    v = float(np.mean(res.states[(res.time >= a) & (res.time <= b), 0]))
    assert hold.tolerance == pytest.approx(v * math.sin(1e-3), rel=1e-3)
    assert not hold.met and hold.hold == "no hold FCM: G3 used, descending at 0.20 m/s"


def test_rejected_instruction_is_not_met_with_the_reason():
    """missions/impossible.toml: the steep climb is rejected and the UAV stays on G3; not met,
    "rejected at t s: <the log's reason>", with the γ G3 flew meanwhile as the measured error."""
    from trustuav.supervisor import instruction_outcomes, run_mission

    res = run_mission(MISSIONS / "impossible.toml")
    (o,) = instruction_outcomes(res)
    rej = next(e for e in res.events if e["kind"] == "reject" and e.get("id") == o.id)
    assert o.met is False and o.reason.startswith(f"rejected at {rej['t']:.4g} s: {rej['reason']}")
    assert set(res.active) == {"G3"}
    assert o.achieved == pytest.approx(res.mission.fcms["G3"].gamma, abs=1e-6)
    assert o.error == pytest.approx(o.achieved - 0.02, abs=1e-15)


def test_instruction_that_never_arrives_is_not_met():
    """A ``when`` whose condition never holds: not met, never arrived, nothing measured."""
    from trustuav.supervisor import instruction_outcomes, run_mission
    from trustuav.supervisor.mission import mission_from_dict

    raw = {
        "initial_fcm": "G3",
        "duration": 3.0,
        "instructions": [{"do": "climb", "when": {"altitude_above": 500.0}}],
    }
    res = run_mission(mission_from_dict(raw))
    (o,) = instruction_outcomes(res)
    assert o.met is False and o.id is None and o.achieved is None
    assert o.reason == "never arrived: its condition (when h ≥ 500 m) did not hold before the end"


@pytest.mark.slow
def test_cli_prints_the_table_and_the_page_has_it(tmp_path, runner):
    """`trustuav mission`: the printed table, summary.json and mission.html say the same."""
    from trustuav.cli import app

    out = tmp_path / "profile"
    res = runner.invoke(
        app, ["mission", str(MISSIONS / "profile.toml"), "--out", str(out)], env={"COLUMNS": "200"}
    )
    assert res.exit_code == 0, res.output
    assert "instructions: met or not, as flown" in res.stdout
    s = json.loads((out / "summary.json").read_text())
    r = s["instruction_outcomes"][1]
    assert f"{r['achieved']:.2f} m" in res.stdout and f"{r['error']:+.3g} m" in res.stdout
    assert "no hold FCM: G3 used, descending at 0.20 m/s" in res.stdout
    page = (out / "mission.html").read_text()
    assert "Instructions: met or not, as flown" in page
    assert page.count('<span class="no">no</span>') >= 3
    assert f"{r['achieved']:.2f} m" in page and "no hold FCM: G3 used, descending at 0.20 m/s" in page
