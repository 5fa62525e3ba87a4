"""``trustuav study``: the paper's question asked of any aircraft file."""

from __future__ import annotations

import json
import re

import numpy as np
import pytest

import trustuav as tu
from cli_helpers import fails
from trustuav.paper.study import STUDY_FILES, gamma_range, run_study

AEROSONDE = "src/trustuav/data/aerosonde.toml"


def test_the_steepest_steady_flight_is_a_steady_flight_with_the_first_input_at_its_limit():
    """Independent: scipy's root on the aircraft's own dynamics, the throttle pinned at its limit
    and γ at the value found: α and δe exist that make V̇ = α̇ = q̇ = 0."""
    from scipy.optimize import least_squares

    ac = tu.load_aircraft(AEROSONDE)
    down, up = gamma_range(ac, 25.0)
    assert -0.3 < down < 0 < up < 0.5
    for g, dt in ((down, 0.0), (up, 1.0)):

        def f(z, g=g, dt=dt):  # three equations in two unknowns: zero only at the right γ
            x = np.array([25.0, z[0], g + z[0], 0.0])
            return np.asarray(ac.dynamics(x, [dt, z[1]]))[[0, 1, 3]]

        r = least_squares(f, [0.05, 0.1], xtol=1e-15, ftol=1e-15, gtol=1e-15)
        assert np.linalg.norm(f(r.x)) < 1e-9
        off = least_squares(lambda z, g=g: f(z, g + 0.01), r.x)
        assert np.linalg.norm(off.fun) > 1e-4  # 0.01 rad off: no steady flight at that throttle
    # the paper's MAV: CT unbounded above, so no steepest climb
    mav = tu.load_aircraft()
    d, u = gamma_range(mav, 21.021)
    assert u == np.inf and d == pytest.approx(-0.04476, abs=1e-5)


def test_study_refuses_bad_input_before_any_work(runner, tmp_path):
    (tmp_path / "full").mkdir()
    (tmp_path / "full" / "x").write_text("x")
    err = fails(
        runner, ["study", "--aircraft", AEROSONDE, "--airspeed", "25", "--out", str(tmp_path / "full")]
    )
    assert "exists and is not empty; pass --force" in err
    bad = tmp_path / "bad.toml"
    bad.write_text('name = "x"\nstructure = "nope"\n')
    err = fails(runner, ["study", "--aircraft", str(bad), "--airspeed", "25", "--out", str(tmp_path / "o")])
    assert "not a structure" in err and err.count("error:") == 1
    assert not (tmp_path / "o").exists()


@pytest.mark.slow  # three syntheses, a trust matrix and a mission: about 1 to 3 minutes
def test_a_study_of_the_aerosonde_is_computed_and_says_what_it_computed(tmp_path):
    out = tmp_path / "study"
    st = run_study(AEROSONDE, 25.0, out)
    assert sorted(p.name for p in out.iterdir()) == sorted(STUDY_FILES)
    lib = {r["name"]: r for r in st.library.table()}
    assert set(lib) == {"hold", "climb", "descend"}
    for r in lib.values():  # each FCM flies its γ*, within the limits
        assert abs(r["gamma_error"]) < 1e-6 and r["within_limits"]
    down, up = st.gamma_range
    assert lib["climb"]["gamma_target"] == pytest.approx(min(0.25 * up, 0.1))
    assert lib["descend"]["gamma_target"] == pytest.approx(max(0.25 * down, -0.1))
    tm = json.loads((out / "trust-matrix.json").read_text())
    n = len(tm["names"])
    sstt = sum(bool(tm["sstt"][i][j]) for i in range(n) for j in range(n) if i != j)
    page = (out / "report.html").read_text()
    answer = re.search(r"<strong>Answer\.</strong> (\d+) of the (\d+) switches", page)
    assert answer and (int(answer[1]), int(answer[2])) == (sstt, n * (n - 1))
    assert tm["input_names"] == ["delta_t", "delta_e"]
    summary = json.loads((out / "mission" / "summary.json").read_text())
    assert summary["completed"] is st.mission.completed
