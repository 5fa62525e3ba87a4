"""Routes through an intermediate FCM's transient (docs/supervisor.md, *Routes*): the old
"impossible" case (C_T ≤ 0.026, γ = 0.02) is reached by G3 → G2 → G4 with hop 2 taken in G2's
transient, and the route is checked by an independent computation — the paper's eq. 6 written
here in numpy, the controllers' gains, scipy's solve_ivp at rtol 1e-10. The new
missions/impossible.toml (C_T ≤ 0.02) is proven impossible: a brute-force check that no FCM that
flies the requested γ has its steady input within the limits. A failed search says what it
searched and that it is no proof."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

MISSIONS = Path(__file__).resolve().parent.parent / "missions"
CT_MAX = 0.026  # missions/transient-route.toml
HORIZON = 10.0


def _mission(name: str, **limits):
    from trustuav.supervisor.mission import mission_from_dict

    raw = tomllib.loads((MISSIONS / name).read_text(encoding="utf-8"))
    raw["limits"].update(limits)
    return mission_from_dict(raw, source=name, base=MISSIONS)


# ------------------------------------------------------------------ the model, independently
def _model(aircraft):
    """ẋ = f(x, u) of the paper's eq. 6, in numpy, from the aircraft's numbers."""
    a = aircraft
    m, S, c, rho, g = a.mass, a.wing_area, a.chord, a.rho, a.g
    polar = np.asarray(a.drag_polar, float)
    rate = rho * S * c / (4.0 * m)
    k = 1.0 + rate * a.CL_alphadot

    def f(x, u):
        V, al, th, q = x
        CT, de = u
        qbar = 0.5 * rho * V * V
        CL = a.CL0 + a.CL_alpha * al
        CD = np.polyval(polar, CL)
        gam = th - al
        Vd = qbar * S / m * (CT * np.cos(al) - CD + a.CD_de * de) - g * np.sin(gam)
        ad = (q - qbar * S / (m * V) * CL - rate * a.CL_q * q + g / V * np.cos(gam)) / k - qbar * S / (
            k * m * V
        ) * (CT * np.sin(al) + a.CL_de * de)
        qd = qbar * S * c / a.Iyy * (a.Cm0 + a.Cm_alpha * al + c / (2.0 * V) * a.Cm_q * q + a.Cm_de * de)
        return np.array([Vd, ad, q, qd])

    return f


def _law(c):
    G, xr, ur = np.asarray(c.gain, float), np.asarray(c.x_ref, float), np.asarray(c.u_ref, float)
    return lambda x: ur - G @ (np.asarray(x) - xr)


def _equilibrium(f, c):
    from scipy.optimize import fsolve

    law = _law(c)
    x = fsolve(lambda x: f(x, law(x)), np.asarray(c.x_ref, float), xtol=1e-13)
    assert np.abs(f(x, law(x))).max() < 1e-12
    return x


def _jacobian(f, law, x, h=1e-6):
    return np.column_stack([(f(x + e, law(x + e)) - f(x - e, law(x - e))) / (2 * h) for e in h * np.eye(4)])


def _fly_route(f, cs, x0, s, hop2=HORIZON):
    """G2 from ``x0`` for ``s`` s, then G4 for ``hop2`` s (scipy, rtol 1e-10): the samples
    (every 5 ms) ``(t, x, u, fcm name)``."""
    from scipy.integrate import solve_ivp

    T, X, U, who = [], [], [], []
    x = np.asarray(x0, float)
    for name, dt in (("G2", s), ("G4", hop2)):
        law = _law(cs[name])
        sol = solve_ivp(
            lambda t, y, law=law: f(y, law(y)), (0.0, dt), x, method="DOP853", rtol=1e-10, atol=1e-12,
            dense_output=True,
        )  # fmt: skip
        assert sol.success, sol.message
        ts = np.linspace(0.0, dt, max(int(dt / 0.005), 2) + 1)
        xs = sol.sol(ts).T
        T.append(ts + (T[-1][-1] if T else 0.0))
        X.append(xs)
        U.append(np.array([law(v) for v in xs]))
        who += [name] * len(ts)
        x = sol.y[:, -1]
    return np.concatenate(T), np.concatenate(X), np.concatenate(U), np.array(who)


@pytest.fixture(scope="module")
def model(aircraft):
    import trustuav as tu

    f = _model(aircraft)
    # the transcription is the aircraft's own eq. 6
    x, u = np.array([21.0, 0.01, 0.02, 0.05]), np.array([0.02, -0.01])
    np.testing.assert_allclose(f(x, u), np.asarray(aircraft.dynamics(x, u)), rtol=1e-12, atol=1e-14)
    return f, tu.paper_controllers(aircraft)


@pytest.fixture(scope="module")
def transient_run():
    from trustuav.supervisor import run_mission

    res = run_mission(_mission("transient-route.toml"))
    return res, [e.to_dict() for e in res.events]


# ------------------------------------------------------------------ the transient route
def test_old_impossible_case_succeeds_by_a_route_through_g2s_transient(transient_run):
    res, events = transient_run
    kinds = [e["kind"] for e in events]
    assert "defer" not in kinds and "reject" not in kinds
    switches = [e for e in events if e["kind"] == "switch"]
    assert [e["to"] for e in switches] == ["G2", "G4"] and all(e["verified"] for e in switches)
    first, second = switches
    assert first["t"] == 4.0 and first["route"] == ["G2", "G4"]
    s, (lo, hi) = first["hop2_at"], first["window"]
    # the independent model's window is 1.55–1.80 s; the supervisor's lies inside it
    assert 1.54 < lo < s < hi < 1.81 and hi - lo > 0.2
    words = f"route via G2, hop 2 at {s:.3g} s after entering G2 (verified window {lo:.3g}–{hi:.3g} s)"
    assert words in first["reason"]
    check = events[kinds.index("switch") - 1]
    assert check["kind"] == "check" and words in check["reason"]
    # what was found, and what failed before it: G2's steady state overshoots 0.026, G1 dips below 0
    routes = {(r["kind"], r["via"]): r for r in check["routes"]}
    assert routes[("steady", "G2")]["hop2_verified"] is False
    assert "CT above its upper limit 0.026" in routes[("steady", "G2")]["hop2"]
    assert "CT below its lower limit 0" in routes[("steady", "G1")]["hop1"]
    found = routes[("transient", "G2")]
    assert found["hop1_verified"] and found["hop2_verified"] and found["hop1_settles"] is True
    assert found["hop2_at"] == s and found["window"] == [lo, hi]
    # hop 2 at the planned time, verified again from the state the UAV is in
    assert second["t"] == pytest.approx(4.0 + s, abs=1e-9)
    planned = events[kinds.index("switch", kinds.index("switch") + 1) - 2]
    assert planned["kind"] == "instruction" and planned["t"] == second["t"]
    assert "the planned hop-2 time" in planned["reason"]
    assert events[kinds.index("switch", kinds.index("switch") + 1) - 1]["verified"] is True
    # the flight: C_T within [0, 0.026] throughout, settled on G4 at the end
    assert res.commands[:, 0].min() >= 0.0 and res.commands[:, 0].max() <= CT_MAX
    assert res.active[-1] == "G4"
    g4 = res.mission.fcms["G4"].state
    assert np.linalg.norm(res.states[-1] - g4) < 1e-4


def test_transient_route_checked_by_scipy_with_the_paper_model(transient_run, model):
    """The route as planned, flown by scipy on the numpy model: C_T stays within [0, 0.026],
    A_G(x) stays Hurwitz, the state converges to G4's equilibrium (found by fsolve); just outside
    the verified window C_T leaves the limits. The mission's own trajectory agrees."""
    f, cs = model
    res, events = transient_run
    first = next(e for e in events if e["kind"] == "switch")
    s, (lo, hi) = first["hop2_at"], first["window"]
    x3 = _equilibrium(f, cs["G3"])
    np.testing.assert_allclose(first["state"], x3, rtol=0, atol=1e-8)  # the UAV sat on G3's x_a
    x4 = _equilibrium(f, cs["G4"])

    t, x, u, who = _fly_route(f, cs, x3, s)
    assert 0.0151 < u[:, 0].min() and u[:, 0].max() < CT_MAX, (u[:, 0].min(), u[:, 0].max())
    assert np.abs(u[:, 1]).max() < 0.35
    tail = t >= s + 0.75 * HORIZON
    assert np.linalg.norm(x[tail] - x4, axis=1).max() < 1e-4
    for name in ("G2", "G4"):
        law = _law(cs[name])
        idx = np.flatnonzero(who == name)[::20]
        worst = max(np.linalg.eigvals(_jacobian(f, law, x[i])).real.max() for i in idx)
        assert worst < -0.5, (name, worst)
    # the window's ends verify too, and 0.05 s beyond them C_T leaves [0, 0.026]
    for edge in (lo, hi):
        ct = _fly_route(f, cs, x3, edge)[2][:, 0]
        assert 0.0 <= ct.min() and ct.max() <= CT_MAX, (edge, ct.min(), ct.max())
    for outside in (lo - 0.05, hi + 0.05):
        ct = _fly_route(f, cs, x3, outside)[2][:, 0]
        assert ct.min() < 0.0 or ct.max() > CT_MAX, outside
    # the mission flew the same route: its states on the scipy flight, within 1e-5
    k = (res.time >= 4.0) & (res.time <= 4.0 + s + HORIZON)
    ours = np.array([np.interp(res.time[k] - 4.0, t, x[:, j]) for j in range(4)]).T
    assert np.abs(res.states[k] - ours).max() < 1e-5


def test_a_failed_search_says_what_it_searched_and_that_it_is_no_proof():
    """C_T ≤ 0.0245: no route of the search verifies; the reason lists the intermediates, the
    hop-2 grid (count, spacing) and the three-hop routes tried, and says it is not a proof."""
    m = _mission("transient-route.toml", CT=[0.0, 0.0245])
    sup = m.supervisor()
    d = sup.decide({"do": "gamma", "gamma": 0.02, "tolerance": 0.002}, 4.0, np.r_[m.x0, 0.0, 100.0])
    assert d.outcome == "none"
    r = d.reason
    assert "Searched: two-hop routes via G2, G1 to G4 with hop 2 from the intermediate's equilibrium" in r
    assert "at 64 times 0.156 s apart (0.156–10 s after entering it)" in r
    assert "2 three-hop routes from the equilibria (G3 → G2 → G1 → G4: hop 2 (G1)" in r
    assert "G3 → G1 → G2 → G4: hop 1 (G1)" in r
    assert "This search is not a proof that the request is impossible" in r
    kinds = [x.kind for x in d.routes]
    assert kinds == ["steady", "steady", "transient", "transient", "three-hop", "three-hop"]
    assert not any(x.verified for x in d.routes)
    for x in d.routes:  # the log's keys: the old ones kept, new ones added
        assert {"via", "to", "hop1_verified", "hop1", "hop2_verified", "hop2"} <= set(x.to_dict())
        assert {"kind", "hop2_at", "window", "via2", "hop3_verified", "hop3"} <= set(x.to_dict())


@pytest.mark.slow
def test_transient_route_under_uncertainty_holds_for_every_variant():
    """The same route over aircraft variants (C_Lα, C_mα ± 1 %): hop 1 up to the hop-2 time and
    hop 2 from each variant's own state there verify for every variant; the verified window is
    the nominal one's, narrowed."""
    from trustuav.supervisor import run_mission
    from trustuav.supervisor.mission import mission_from_dict

    raw = tomllib.loads((MISSIONS / "transient-route.toml").read_text(encoding="utf-8"))
    raw["uncertainty"] = {"variants": 8, "seed": 2017, "relative": {"CL_alpha": 0.01, "Cm_alpha": 0.01}}
    raw["duration"] = 12.0
    res = run_mission(mission_from_dict(raw, source="transient-route.toml", base=MISSIONS))
    events = [e.to_dict() for e in res.events]
    switches = [e for e in events if e["kind"] == "switch"]
    assert [e["to"] for e in switches] == ["G2", "G4"]
    lo, hi = switches[0]["window"]
    assert 1.55 < lo < switches[0]["hop2_at"] < hi < 1.80
    assert switches[1]["t"] == pytest.approx(4.0 + switches[0]["hop2_at"], abs=1e-9)
    assert res.commands[:, 0].min() >= 0.0 and res.commands[:, 0].max() <= CT_MAX


# ------------------------------------------------------------------ the proven rejection
def test_impossible_mission_has_no_fcm_with_its_steady_input_within_the_limits(model):
    """Brute force, without the supervisor: every paper FCM's equilibrium by fsolve on the numpy
    model; those that fly γ = 0.02 ± 0.002 all need a steady C_T above 0.02 (G4: 0.0232)."""
    f, cs = model
    raw = tomllib.loads((MISSIONS / "impossible.toml").read_text(encoding="utf-8"))
    (ct_lo, ct_hi), (de_lo, de_hi) = raw["limits"]["CT"], raw["limits"]["delta_e"]
    ins = raw["instructions"][0]
    comply = {}
    for name, c in cs.items():
        x = _equilibrium(f, c)
        if abs((x[2] - x[1]) - ins["gamma"]) <= ins["tolerance"]:
            comply[name] = _law(c)(x)
    assert list(comply) == ["G4"]
    for u in comply.values():
        assert not (ct_lo <= u[0] <= ct_hi and de_lo <= u[1] <= de_hi)
    assert comply["G4"][0] == pytest.approx(0.02315, abs=1e-5)


def test_impossible_is_rejected_as_a_proof_and_a_failed_search_is_not():
    m = _mission("impossible.toml")
    d = m.supervisor().decide({"do": "gamma", "gamma": 0.02, "tolerance": 0.002}, 4.0, m.x0)
    assert d.outcome == "reject" and not d.routes
    assert d.reason == (
        "proven impossible with this FCM set: no FCM flies γ = 0.02 ± 0.002 rad with CT within [0, 0.02] "
        "and δe within [-0.35, 0.35]: the steady CT of G4 is 0.02315, above its upper limit 0.02. An FCM "
        "complies only by settling at its x_a, where it needs that steady input for ever, so no switch and "
        "no route can make one comply"
    )
