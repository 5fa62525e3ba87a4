"""``trustuav study``: the paper's question asked of any aircraft file."""

from __future__ import annotations

import html
import json
import re
import shutil
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

import trustuav as tu
from cli_helpers import fails
from roa_helpers import check_proof_certificate
from trustuav.paper.study import ROA_FILES, STUDY_FILES, gamma_range, run_study

AEROSONDE = "src/trustuav/data/aerosonde.toml"
EXAMPLE_LIBRARY = Path("examples/aerosonde/library.toml")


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


@pytest.fixture
def light_study(monkeypatch):
    """``run_study`` with the synthesis, the trust matrix and the mission replaced by light
    stand-ins (the shipped Aerosonde study's library is "designed"): the study's plumbing, the
    report and its options, in a second; the real ones run in the slow tests below."""
    import trustuav.supervisor.mission as mission_mod
    import trustuav.supervisor.report as report_mod
    import trustuav.synthesis.library as lib_mod

    rows = [
        {
            "name": n,
            "gamma_target": g,
            "gamma": g,
            "gamma_error": 0.0,
            "state": [25.0, 0.05, 0.05 + g, 0.0],
            "input": [0.5, -0.1],
            "kappa": 10.0,
            "within_limits": True,
        }
        for n, g in (("hold", 0.0), ("climb", 0.05), ("descend", -0.05))
    ]
    lib = SimpleNamespace(members=rows, table=lambda: rows, passes=1, elapsed=0.0, consistent=True)
    names = [r["name"] for r in rows]
    tm = SimpleNamespace(
        names=names,
        sstt=[[True] * 3] * 3,
        to_dict=lambda: {"names": names},
        plot=lambda path, title=None: Path(path).write_bytes(b""),
    )
    monkeypatch.setattr(lib_mod, "build_library", lambda spec, ac, on_phase=None: lib)
    monkeypatch.setattr(lib_mod, "save_library", lambda lib, path: shutil.copy(EXAMPLE_LIBRARY, path))
    monkeypatch.setattr(lib_mod, "trust_matrix", lambda cs, ac, x0: tm)
    mission = SimpleNamespace(completed=True, message="flown", events=[])
    monkeypatch.setattr(mission_mod, "run_mission", lambda m, on_phase=None: mission)
    monkeypatch.setattr(report_mod, "write_outputs", lambda res, path: Path(path).mkdir())


def test_no_roa_leaves_the_certificates_out_and_the_report_says_how_to_compute_them(
    runner, tmp_path, light_study
):
    from trustuav.cli import app

    out = tmp_path / "study"
    res = runner.invoke(
        app, ["study", "--aircraft", AEROSONDE, "--airspeed", "25", "--out", str(out), "--no-roa", "--json"]
    )
    assert res.exit_code == 0, (res.output, res.exception)
    assert json.loads(res.stdout)["certificates"] is None
    assert sorted(p.name for p in out.iterdir()) == sorted(set(STUDY_FILES) - set(ROA_FILES))
    page = " ".join((out / "report.html").read_text().split())
    assert "regions of attraction were left out of this study (<code>--no-roa</code>" in page
    assert "run <code>trustuav study</code> without <code>--no-roa</code>" in page
    assert f"<code>trustuav roa --controllers {out}/library.toml --aircraft" in page
    assert "No regions of attraction were computed (the study was run with --no-roa)." in page
    assert "No region-of-attraction certificates are computed by this version" not in page


def test_an_fcm_without_a_certificate_shows_why(tmp_path, light_study, monkeypatch):
    import trustuav.paper.reproduce as rep

    said = []

    def none(ac, cs):
        (name,) = cs
        return (
            {name: {"x_a": None, "certificates": [], "missing": {"quadratic": f"no basin for {name}"}}},
            {name: ([], None)},
        )

    monkeypatch.setattr(rep, "roa_entries", none)
    st = run_study(AEROSONDE, 25.0, tmp_path / "s", on_phase=lambda p, d, t: said.append(p))
    assert [p for p in said if p.startswith("region of attraction of")] == [
        f"region of attraction of {n} ({k} of 3): 20000 states flown, quadratic certificate"
        for k, n in enumerate(("hold", "climb", "descend"), 1)
    ]
    assert set(st.to_dict()["certificates"]) == {"hold", "climb", "descend"}
    assert json.loads((tmp_path / "s" / "certificates.json").read_text()) == []
    assert list((tmp_path / "s" / "roa").iterdir()) == []  # no basin, no figure
    page = (tmp_path / "s" / "report.html").read_text()
    for n in ("hold", "climb", "descend"):
        section = re.search(rf'<section id="roa-{n}">(.*?)</section>', page, re.S)[1]
        assert f"No quadratic certificate: no basin for {n}" in section and "<table>" not in section


@pytest.fixture(scope="module")
def aerosonde_study(tmp_path_factory):
    """One study of the Aerosonde at 25 m/s with its regions of attraction (three syntheses, a
    trust matrix, a mission, three basins of 20,000 flights and three quadratic proofs)."""
    out = tmp_path_factory.mktemp("aerosonde") / "study"
    return run_study(AEROSONDE, 25.0, out), out


@pytest.mark.slow  # three syntheses, a trust matrix, a mission and three proofs: about 2 to 4 minutes
def test_a_study_of_the_aerosonde_is_computed_and_says_what_it_computed(aerosonde_study):
    st, out = aerosonde_study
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


@pytest.mark.slow  # the study above, then 200 flights of 60 s inside each proven set
def test_the_studys_certificates_are_written_shown_and_hold_when_flown(aerosonde_study):
    from trustuav.controllers.files import load_controllers
    from trustuav.paper.reproduce import ROA_METHODS

    st, out = aerosonde_study
    names = ["hold", "climb", "descend"]
    entries = st.to_dict()["certificates"]
    assert list(entries) == names
    for n in names:  # the Aerosonde's three FCMs each get every method the study computes
        assert entries[n]["missing"] == {}, entries[n]["missing"]
        assert (out / "roa" / f"roa_{n}.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        assert entries[n]["figure"] == f"roa/roa_{n}.png"
    got = json.loads((out / "certificates.json").read_text())
    assert [(d["fcm"], d["method"]) for d in got] == [(n, m) for n in names for m in ROA_METHODS]
    assert got == [c.to_dict() for c in st.regions]
    page = (out / "report.html").read_text()
    assert "No region-of-attraction certificates are computed by this version" not in page
    cs = load_controllers(out / "library.toml", st.aircraft)
    for d in got:
        e = next(k for k in entries[d["fcm"]]["certificates"] if k["method"] == d["method"])
        assert e["basin_fraction"] == d["basin_fraction"] and e["level"] == d["level"]
        assert np.allclose(entries[d["fcm"]]["x_a"], d["center"])
        # the report shows the basin fraction computed, in the FCM's own section and the answer
        section = re.search(rf'<section id="roa-{d["fcm"]}">(.*?)</section>', page, re.S)[1]
        row = rf"<tr><td>{d['method']}</td><td>{d['guarantee']}</td><td>[^<]*</td><td>([0-9.]+) %</td>"
        shown = re.search(row, section)[1]
        assert float(shown) == pytest.approx(100 * d["basin_fraction"], rel=0.01, abs=0.05)
        assert f"covers {shown} % of the simulated basin" in section
        said = f"{d['fcm']}'s {d['method']} {d['guarantee']} covers {shown} % of its simulated basin"
        assert said in html.unescape(page)  # the answer's sentence
        assert 0 < d["basin_fraction"] <= 1
        if d["guarantee"] == "proof":
            assert d["failures"] == 0
            assert f"the {d['samples']:,} basin states inside it all converged" in section
            # 200 states drawn inside the proven set, flown by the engine: all converge
            cert = tu.Certificate.from_dict(d, cs[d["fcm"]])
            check_proof_certificate(cert, cs[d["fcm"]], n=200)
    assert "interval branch-and-bound on the full nonlinear model" in page
    assert "not outward-rounded" in page
