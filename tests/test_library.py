"""FCM library: the spec's errors, the shipped library and its trust matrix, against
independent checks (the engine's equilibrium solve, verify_switch on the simulate path)."""

import json
import os

import numpy as np
import pytest

from trustuav.analysis.equilibria import auxiliary_equilibrium
from trustuav.analysis.trust import verify_switch
from trustuav.cli import app
from trustuav.controllers.files import load_controllers
from trustuav.errors import ControllerFileError
from trustuav.synthesis.library import (
    LibrarySpecError,
    TrustMatrix,
    build_library,
    library_path,
    library_text,
    load_library,
    load_spec,
    spec_path,
    trust_matrix,
)

SPEC = """
reference = "paper"
seed = 0
[[fcm]]
name = "hold"
gamma = 0.0
[[fcm]]
name = "up"
gamma = 0.02
"""


@pytest.fixture(scope="module")
def shipped(aircraft):
    return load_library(None, aircraft)


@pytest.fixture(scope="module")
def matrices(shipped, controllers, x0):
    td = np.arange(1.0, 20.01, 3.0)  # every 3 s (the reproduction's report uses every 1 s)
    return trust_matrix(controllers, None, x0, td), trust_matrix(shipped[0], None, x0, td)


def test_spec_unknown_key(tmp_path):
    p = tmp_path / "s.toml"
    p.write_text(SPEC + "colour = 3\n".replace("colour", "[[fcm]]\nname='x'\ngamma=0.01\ncolour"))
    with pytest.raises(LibrarySpecError, match="colour"):
        load_spec(p)
    p.write_text("polez = '-1'\n" + SPEC)
    with pytest.raises(LibrarySpecError, match="polez"):
        load_spec(p)


def test_spec_duplicate_names(tmp_path):
    p = tmp_path / "s.toml"
    p.write_text(SPEC + '[[fcm]]\nname = "up"\ngamma = 0.03\n')
    with pytest.raises(LibrarySpecError, match="'up' repeats"):
        load_spec(p)


def test_spec_impossible_gamma(tmp_path):
    p = tmp_path / "s.toml"
    p.write_text(SPEC.replace("gamma = 0.02", "gamma = 0.9"))
    with pytest.raises(LibrarySpecError, match="outside the range the synthesis accepts"):
        load_spec(p)
    p.write_text(SPEC.replace("gamma = 0.02", 'gamma = "0.02"'))
    with pytest.raises(LibrarySpecError, match="gamma"):
        load_spec(p)


SLOW = pytest.mark.skipif(not os.environ.get("TRUSTUAV_SLOW"), reason="minutes of synthesis; TRUSTUAV_SLOW=1")


@SLOW
def test_spec_infeasible_gamma_at_build(tmp_path):
    # a descent steeper than the zero-thrust glide: the build names the member and the nearest γ
    p = tmp_path / "s.toml"
    p.write_text(
        SPEC.replace("gamma = 0.02", "gamma = -0.06").replace("seed = 0", "seed = 0\nmultistart = 1")
    )
    with pytest.raises(LibrarySpecError, match=r"fcm 'up'.*nearest gamma reached is -0\.04"):
        build_library(p)


def test_shipped_spec_loads():
    s = load_spec(spec_path())
    assert [m["name"] for m in s["fcm"]] == ["hold", "climb2", "climb4", "descend2", "descend3"]


def test_shipped_library_flies_its_targets(shipped, aircraft):
    cs, fcms = shipped
    assert list(cs) == ["hold", "climb2", "climb4", "descend2", "descend3"]
    assert load_controllers("library", aircraft).keys() == cs.keys()
    for n, c in cs.items():
        f = auxiliary_equilibrium(c)  # recomputed, not read back
        t = fcms[n]
        assert abs(f.gamma - t["gamma_target"]) < 1e-4
        np.testing.assert_allclose(f.state, t["state"], atol=1e-8)
        assert f.within_limits and t["within_limits"]
        assert f.input[0] >= 0 and t["min_CT"] >= 0
        assert abs(c.kappa - t["kappa"]) < 1e-6 * t["kappa"]
        P = np.linalg.eigvals(c.A0)
        P = P[np.lexsort((P.imag, P.real))]
        np.testing.assert_allclose(P, c.requested_poles, atol=1e-8)


def test_library_fcm_table_unknown_key(tmp_path, shipped):
    text = library_path().read_text().replace("climb_rate =", "climbrate =", 1)
    p = tmp_path / "lib.toml"
    p.write_text(text)
    with pytest.raises(ControllerFileError, match="climbrate"):
        load_library(p)
    p.write_text(
        text.replace("climbrate =", "climb_rate =").replace('[controllers."hold"]', '[controllers.""]')
    )
    with pytest.raises(ControllerFileError):
        load_library(p)


def test_paper_trust_matrix(matrices, controllers, x0):
    paper, _ = matrices
    assert paper.names == ["G1", "G2", "G3", "G4"]
    assert paper.sstt[0][0] is None and paper.ttt_fraction[2][2] is None
    assert paper.sstt_verified == 9 and paper.sstt_pairs == 12
    fails = {(a, b) for i, a in enumerate(paper.names) for j, b in enumerate(paper.names)
             if i != j and not paper.sstt[i][j]}  # fmt: skip
    assert fails == {("G1", "G3"), ("G3", "G1"), ("G3", "G4")}
    # independent: verify_switch (simulate + monitor) from G3's steady state and from x0 at t_d = 3
    xa3 = auxiliary_equilibrium(controllers["G3"]).state
    assert not verify_switch(controllers["G3"], controllers["G1"], xa3, 0.5).verified
    assert verify_switch(controllers["G3"], controllers["G2"], xa3, 0.5).verified
    i3, i2 = 2, 1
    v = verify_switch(controllers["G3"], controllers["G2"], x0, 3.0).verified
    assert v == (paper.ttt_fraction[i3][i2] == 1.0) or 0 < paper.ttt_fraction[i3][i2] < 1


BEFORE = {
    "names": ["G1", "G2", "G3", "G4"],
    "sstt": [
        [None, True, False, True],
        [True, None, True, True],
        [False, True, None, False],
        [True, True, True, None],
    ],
    "ttt_fraction": [
        [None, 1.0, 0.0, 1.0],
        [1.0, None, 1.0, 1.0],
        [0.0, 1.0, None, 0.0],
        [1.0, 1.0, 0.8571428571428571, None],
    ],
    "t_d": [1.0, 4.0, 7.0, 10.0, 13.0, 16.0, 19.0],
    "x0": [21.021, 0.0002, 0.0001, 0.0001],
    "input_policy": "check",
    "sstt_verified": 9,
    "sstt_pairs": 12,
    "ttt_mean": 0.7380952380952381,
    "fcm": {
        "G1": {
            "gamma": -0.023209609803137275,
            "input": [0.007774021712575362, -0.0008962494055775845],
            "within_limits": True,
        },
        "G2": {
            "gamma": 0.01211533924369923,
            "input": [0.020527025019357492, -0.0011148122605361146],
            "within_limits": True,
        },
        "G3": {
            "gamma": -0.009506162143278053,
            "input": [0.012720866851379015, -0.0011646360341636994],
            "within_limits": True,
        },
        "G4": {
            "gamma": 0.01946253549504546,
            "input": [0.023150972073427104, -0.001196529808186568],
            "within_limits": True,
        },
    },
}
"""``trust_matrix(paper_controllers(), None, x0, every 3 s)`` as the dict it returned before
:class:`TrustMatrix` (the JSON of ``trustuav library matrix --json``)."""


def test_trust_matrix_to_dict_is_the_dict_of_before(matrices):
    paper, _ = matrices
    assert isinstance(paper, TrustMatrix)
    d = paper.to_dict()
    # the keys of before in the same order, then the keys added since (a contract adds, never renames)
    added = ["input_names", "sstt_certified", "sstt_certified_code", "ttt_certified_fraction"]
    added += ["sstt_certified_count", "certificates"]
    assert list(d)[: len(BEFORE)] == list(BEFORE) and list(d)[len(BEFORE) :] == added
    assert d["input_names"] == ["CT", "delta_e"]
    assert all(d[k] is None for k in added[1:])  # no certificates asked for: not asked
    assert {k: v for k, v in d.items() if k not in ("fcm", *added)} == {
        k: v for k, v in BEFORE.items() if k != "fcm"
    }
    assert list(d["fcm"]) == list(BEFORE["fcm"])
    for n, f in BEFORE["fcm"].items():
        assert list(d["fcm"][n]) == list(f) and d["fcm"][n]["within_limits"] is f["within_limits"]
        assert d["fcm"][n]["gamma"] == pytest.approx(f["gamma"], rel=1e-9, abs=1e-15)
        assert d["fcm"][n]["input"] == pytest.approx(f["input"], rel=1e-9, abs=1e-15)
    assert TrustMatrix.from_dict(json.loads(json.dumps(d))).to_dict() == d
    assert TrustMatrix.from_dict(BEFORE).input_names == ["CT", "delta_e"]  # a JSON of before reads
    d["names"].append("changed")  # a copy: the result itself is not changed
    assert paper.names == BEFORE["names"]


def test_trust_matrix_to_xarray_holds_the_same_numbers(matrices):
    paper, _ = matrices
    ds = paper.to_xarray()
    assert dict(ds.sizes) == {"parent": 4, "child": 4, "t_d": 7, "state": 4, "controller": 4, "input": 2}
    assert ds.parent.values.tolist() == ds.child.values.tolist() == paper.names
    for i, a in enumerate(paper.names):
        for j, b in enumerate(paper.names):
            s, t = ds.sstt.sel(parent=a, child=b).item(), ds.ttt_fraction.sel(parent=a, child=b).item()
            if i == j:
                assert np.isnan(s) and np.isnan(t)
            else:
                assert s == float(paper.sstt[i][j]) and t == paper.ttt_fraction[i][j]
        assert ds.gamma.sel(controller=a).item() == paper.fcm[a]["gamma"]
        assert ds.u_a.sel(controller=a).values.tolist() == paper.fcm[a]["input"]
        assert ds.within_limits.sel(controller=a).item() == paper.fcm[a]["within_limits"]
    assert ds.t_d.values.tolist() == paper.t_d and ds.x0.values.tolist() == paper.x0
    assert ds.attrs == {
        "input_policy": paper.input_policy,
        "sstt_verified": paper.sstt_verified,
        "sstt_pairs": paper.sstt_pairs,
        "ttt_mean": paper.ttt_mean,
        "sstt_certified_count": "not asked",
    }
    assert float(ds.ttt_fraction.mean()) == pytest.approx(paper.ttt_mean, rel=1e-12)


def test_trust_matrix_plots_into_axes_and_files(matrices, tmp_path):
    import matplotlib.pyplot as plt

    paper, _ = matrices
    fig, ax = plt.subplots()
    assert paper.plot(ax) is ax
    assert len(ax.texts) == 16 and ax.get_xlabel() == "child"
    plt.close(fig)
    assert paper.plot(tmp_path / "m.png").stat().st_size > 1000


def test_library_trust_matrix_beats_the_paper(matrices):
    paper, lib = matrices
    n = len(lib.names)
    assert lib.sstt_verified == lib.sstt_pairs == n * (n - 1)
    assert lib.ttt_mean > paper.ttt_mean


def test_cli_matrix_json_and_plot(runner, tmp_path):
    png = tmp_path / "m.png"
    r = runner.invoke(app, ["library", "matrix", "paper", "--t-d", "2:4:2", "--json", "--plot", str(png)])
    assert r.exit_code == 0, r.stderr
    d = json.loads(r.stdout)
    assert d["names"] == ["G1", "G2", "G3", "G4"]
    assert np.shape(d["sstt"]) == (4, 4) and d["sstt"][1][1] is None
    assert all(v is None or 0 <= v <= 1 for row in d["ttt_fraction"] for v in row)
    assert png.stat().st_size > 1000


def test_cli_aux_flags_fcm_outside_limits(runner, tmp_path):
    # an LFC with the paper's poles (lfc_family, seed 3) whose FCM, a stable descent at
    # γ = -0.0706, needs C_T = -0.0093: aux says so, and the library's members are all within
    p = tmp_path / "neg.toml"
    p.write_text(
        "[controllers.steep]\n"
        "gain = [[-4.9065, 4.1349, -0.7769, -1.0056], [13.2993, -10.616, 1.116, 2.5971]]\n"
    )
    r = runner.invoke(app, ["aux", "--controllers", str(p), "--json"])
    assert r.exit_code == 0, r.stderr
    d = json.loads(r.stdout)["steep"]
    assert d["stable"] is True and d["within_limits"] is False
    assert d["input"][0] < -0.009 and d["input_violation"][0] == pytest.approx(-d["input"][0])
    r = runner.invoke(app, ["aux", "--controllers", str(p)])
    assert "outside the aircraft's input limits" in r.stderr
    r = runner.invoke(app, ["aux", "--controllers", "library", "--json"])
    assert r.exit_code == 0, r.stderr
    assert all(v["within_limits"] for v in json.loads(r.stdout).values())


@pytest.mark.skipif(
    not os.environ.get("TRUSTUAV_SLOW"), reason="a full library build takes minutes; TRUSTUAV_SLOW=1"
)
def test_build_reproduces_the_shipped_library(shipped, tmp_path):
    lib = build_library(spec_path())
    cs, fcms = shipped
    for m in lib.members:
        t = fcms[m.controller.name]
        assert abs(m.fcm.gamma - t["gamma"]) < 1e-6
        assert abs(m.controller.kappa - t["kappa"]) < 1e-3 * t["kappa"]
        np.testing.assert_allclose(m.controller.gain, cs[m.controller.name].gain, rtol=1e-4, atol=1e-6)
    assert library_text(lib).count("[controllers.") == 2 * len(fcms)


def test_library_text_reads_back_exactly(shipped, tmp_path):
    """library_text (tomli_w) from the shipped library's members: load_library reads every
    gain, pole and fcm number back as written."""
    from types import SimpleNamespace

    cs, fcms = shipped
    members = [
        SimpleNamespace(
            controller=c,
            fcm=auxiliary_equilibrium(c),
            gamma_target=fcms[n]["gamma_target"],
            min_CT=fcms[n]["min_CT"],
            search={"z": np.asarray(fcms[n]["free_parameters"])},
        )
        for n, c in cs.items()
    ]
    lib = SimpleNamespace(members=members, spec={"source": "spec.toml"})
    text = library_text(lib)
    assert (
        text.startswith("# trustuav FCM library")
        and "built by `trustuav library build` from spec.toml" in text
    )
    assert text.count("[controllers.") == 2 * len(cs)
    p = tmp_path / "lib.toml"
    p.write_text(text, encoding="utf-8")
    cs2, fcms2 = load_library(p)
    assert list(cs2) == list(cs)
    for n, c in cs.items():
        assert np.array_equal(cs2[n].gain, c.gain)
        assert np.array_equal(cs2[n].requested_poles, c.requested_poles)
        f, f2 = members[list(cs).index(n)].fcm, fcms2[n]
        assert f2["state"] == f.state.tolist() and f2["input"] == f.input.tolist()
        assert f2["gamma"] == f.gamma and f2["kappa"] == c.kappa and f2["mode"] == f.fcm
        assert f2["free_parameters"] == fcms[n]["free_parameters"]
        assert f2["poles"] == [[float(z.real), float(z.imag)] for z in c.poles]
    assert library_text(SimpleNamespace(members=members, spec={"source": "spec.toml"})) == text
