"""``trustuav reproduce``: the files it writes, their contract, and the numbers in them.

The reproduction runs once for the whole module (about 30 s).
"""

from __future__ import annotations

import base64
import json
import re
from importlib import resources

import jsonschema
import numpy as np
import pytest
from numpy.testing import assert_allclose
from PIL import Image

from trustuav.cli import app
from trustuav.errors import TrustUAVError
from trustuav.paper import reproduce as rp

FIGURES = tuple(f"fig{i:02d}.png" for i in range(7, 13))
SECTIONS = (
    "Summary",
    "1. Linear model at the paper's reference point",
    "2. Controllers: the poles they place",
    "3. Auxiliary equilibria and flight control modes (Table 1)",
    "4. Transcription at t_d = 3 s (eq. 23) and verification",
    "5. Figures",
    "6. What differs from the paper, and why",
)
# SPEC.md §6
TOL = {"V": 0.002, "alpha": 0.0003, "theta": 0.0015, "gamma": 0.0015, "sigma_rel": 0.10}


@pytest.fixture(scope="module")
def repro(tmp_path_factory):
    out = tmp_path_factory.mktemp("reproduce")
    res = rp.reproduce(out)
    return out, res


@pytest.fixture(scope="module")
def results(repro) -> dict:
    out, _ = repro

    def no_nan(name):
        raise ValueError(f"results.json holds {name}")

    return json.loads((out / "results.json").read_text(encoding="utf-8"), parse_constant=no_nan)


@pytest.fixture(scope="module")
def schema() -> dict:
    text = (resources.files("trustuav") / "data" / "results.schema.json").read_text(encoding="utf-8")
    return json.loads(text)


def _complex(p) -> complex:
    return complex(p.replace(" ", "")) if isinstance(p, str) else complex(*p)


# --------------------------------------------------------------------------- files
def test_output_files(repro):
    out, res = repro
    assert rp.OUTPUT_FILES == (
        "results.json",
        "table1.json",
        "table1.md",
        *FIGURES,
        "report.md",
        "report.html",
    )
    for f in rp.OUTPUT_FILES:
        assert (out / f).is_file(), f
        assert (out / f).stat().st_size > 1000, f
    # and the trust map's figures, in their own folder
    assert sorted(p.name for p in out.iterdir()) == sorted([*rp.OUTPUT_FILES, *rp.EXTRA_DIRS])
    assert res["files"] == list(rp.OUTPUT_FILES)
    sweep_figs = res["sweep"]["figures"]
    assert len(sweep_figs) >= 3 and all(f.startswith(f"{rp.SWEEP_DIR}/") for f in sweep_figs)
    for f in sweep_figs:
        assert (out / f).stat().st_size > 1000, f
    assert (out / rp.SWEEP_DIR / "summary.json").is_file()
    assert res["figures"] == list(FIGURES)


def test_table1_files(repro, results):
    out, _ = repro
    t1 = json.loads((out / "table1.json").read_text(encoding="utf-8"))
    assert t1 == results["table1"]
    for row in t1.values():
        assert set(row) >= {"state", "gamma", "fcm", "paper_label", "linear_prediction"}
    md = (out / "table1.md").read_text(encoding="utf-8")
    # one row per controller and quantity, each within tolerance
    assert md.count("| G") == 16 + 4 + 2  # 16 value rows, 4 mode rows, 2 headers
    assert "✗" not in md


@pytest.mark.parametrize("name", FIGURES)
def test_figure_is_a_real_picture(repro, name):
    out, _ = repro
    with Image.open(out / name) as im:
        assert im.format == "PNG"
        w, h = im.size
        rgb = np.asarray(im.convert("RGB"))
    assert 600 <= w <= 3000
    assert 400 <= h <= 2000
    assert rgb.std() > 15  # not blank
    packed = rgb.reshape(-1, 3).astype(np.uint32) @ np.array([1 << 16, 1 << 8, 1], np.uint32)
    colours = np.unique(packed).size
    assert colours > 200  # lines, text and anti-aliasing, not a flat fill
    ink = np.any(rgb < 250, axis=2).mean()
    assert 0.02 < ink < 0.6  # something drawn on a mostly white page


def test_figures_differ(repro):
    out, _ = repro
    digests = {(out / f).read_bytes() for f in FIGURES}
    assert len(digests) == len(FIGURES)


# --------------------------------------------------------------------------- results.json
def test_schema_is_valid_and_results_follow_it(results, schema):
    jsonschema.Draft202012Validator.check_schema(schema)
    v = jsonschema.Draft202012Validator(schema)
    errors = sorted(v.iter_errors(results), key=lambda e: list(e.path))
    assert not errors, [f"{list(e.path)}: {e.message}" for e in errors]


def test_schema_rejects_broken_results(results, schema):
    v = jsonschema.Draft202012Validator(schema)
    broken = json.loads(json.dumps(results))
    del broken["eq23"]
    assert not v.is_valid(broken)
    broken = json.loads(json.dumps(results))
    broken["table1"]["G1"]["fcm"] = "sideways"
    assert not v.is_valid(broken)
    broken = json.loads(json.dumps(results))
    broken["figures"] = ["fig07.png"]
    assert not v.is_valid(broken)
    broken = json.loads(json.dumps(results))
    broken["linearization"]["A"][0] = [0.0, 1.0, 2.0]
    assert not v.is_valid(broken)


def test_results_file_is_what_reproduce_returned(repro, results):
    _, res = repro
    for key in ("linearization", "table1", "eq23", "paper", "comparison", "figures"):
        assert json.loads(json.dumps(res[key])) == results[key], key


def test_linearization_matches_paper(results, paper):
    lin = results["linearization"]
    assert lin["state"] == paper["reference"]["x"]
    assert lin["input"] == paper["reference"]["u"]
    assert_allclose(lin["A"], paper["linear_model"]["A"], rtol=0, atol=1.5e-4)
    assert_allclose(lin["B"], paper["linear_model"]["B"], rtol=0, atol=1.5e-4)
    assert_allclose(lin["f_ref"], [-0.00137, -0.01208, 0.0, 0.0], rtol=0, atol=1e-5)


def test_table1_within_spec_tolerances(results, paper):
    t1 = results["table1"]
    assert list(t1) == ["G1", "G2", "G3", "G4"]
    physical = {"G1": "descent", "G2": "ascent", "G3": "descent", "G4": "ascent"}
    for n, row in t1.items():
        p = paper["table1"][n]
        s, ps = row["state"], p["state"]
        assert abs(s[0] - ps[0]) <= TOL["V"], n
        assert abs(s[1] - ps[1]) <= TOL["alpha"], n
        assert abs(s[2] - ps[2]) <= TOL["theta"], n
        assert abs(row["gamma"] - p["gamma"]) <= TOL["gamma"], n
        assert row["gamma"] == pytest.approx(s[2] - s[1], abs=1e-15)
        assert s[3] == pytest.approx(0.0, abs=1e-12)
        assert row["fcm"] == physical[n]
        assert row["paper_label"] == p["paper_label"]
        assert row["residual_norm"] < 1e-10


def test_eq23(results, paper):
    e, p = results["eq23"], paper["eq23"]
    assert e["t_d"] == p["t_d"] == 3.0
    assert e["parent"] == p["parent"] == "G3"
    assert sorted(e["children"]) == sorted(p["children"]) == ["G1", "G4"]
    assert set(e["sigma_max"]) == set(p["sigma_max"])
    for n, s in p["sigma_max"].items():
        assert e["sigma_max"][n] == pytest.approx(s, rel=TOL["sigma_rel"]), n
    assert e["input_policy"] == "check"
    assert e["verified"] == {"G1": False, "G4": False}
    vb = e["verified_by_policy"]
    assert {n: v["verified"] for n, v in vb["ignore"].items()} == {"G1": True, "G4": True}
    assert {n: v["verified"] for n, v in vb["saturate"].items()} == {"G1": False, "G4": True}
    assert {n: v["verified"] for n, v in vb["check"].items()} == {"G1": False, "G4": False}
    assert "diverged" in vb["saturate"]["G1"]["reason"]
    for n in ("G1", "G4"):
        assert "CT below its lower limit" in e["reasons"][n]
        assert e["candidates"][n]["ttt"] is True
        assert e["candidates"][n]["final_distance"] < 1e-6
        assert e["candidates"][n]["max_real_eig"] < 0
    assert e["sstt"] == {"G1": True, "G4": True}
    assert e["sigma_parent_aux"] == pytest.approx(0.1737, abs=2e-4)


def test_other_figure_results(results):
    f11 = results["fig11"]
    assert (f11["parent"], f11["child"], f11["t_d"]) == ("G3", "G2", 3.0)
    assert f11["verified"] is True
    assert f11["ttt"] is False
    assert f11["CT_min"] > 0
    for label, v in results["fig10"].items():
        assert all(v["converged"].values()), label
        assert v["x0"] == rp.FIG10_INITIAL_CONDITIONS[label]
    assert results["fig09"]["smallest_sigma_at_t_d"] == "G2"
    f8 = results["fig08"]
    assert f8["parent"] == "G3"
    assert f8["decision_times"] == [1.0, 3.0, 6.0, 10.0, 15.0]
    assert set(f8["verdicts"]) == {"G1", "G4"}
    assert f8["all_converged"] is True
    for label, v in results["fig10"].items():
        assert v["steady_state_order"] == ["G2", "G3", "G4"], label
    w = results["fig07"]["windows"]
    assert any(a <= 3.0 <= b for a, b in w["G3<G1"])
    assert any(a <= 3.0 <= b for a, b in w["G3<G4"])


def test_paper_section_holds_the_printed_values(results, paper):
    p = results["paper"]
    assert p["linearization"]["A"] == paper["linear_model"]["A"]
    assert p["linearization"]["B"] == paper["linear_model"]["B"]
    assert set(p["controllers"]) == set(paper["controllers"])
    for n, c in paper["controllers"].items():
        assert p["controllers"][n]["gain"] == c["gain"], n
        assert [_complex(z) for z in p["controllers"][n]["poles"]] == [_complex(z) for z in c["poles"]]
    for n, row in paper["table1"].items():
        assert p["table1"][n]["state"] == row["state"], n
        assert p["table1"][n]["gamma"] == row["gamma"], n
        assert p["table1"][n]["paper_label"] == row["paper_label"], n
    pe = paper["eq23"]
    assert p["eq23"]["t_d"] == pe["t_d"]
    assert p["eq23"]["sigma_max"] == pe["sigma_max"]
    assert p["eq23"]["parent"] == pe["parent"]
    assert p["eq23"]["children"] == pe["children"]
    assert p["eq23"]["verified"] == {"G1": True, "G4": True}


def test_comparison_flags_follow_the_numbers(results):
    cmp, tol, p = results["comparison"], results["tolerances"], results["paper"]
    assert tol["sigma_rel"] == TOL["sigma_rel"]
    for k in ("V", "alpha", "theta", "gamma"):
        assert tol[k] == TOL[k]
    lin = cmp["linearization"]
    dA = np.abs(np.array(results["linearization"]["A"]) - np.array(p["linearization"]["A"]))
    dB = np.abs(np.array(results["linearization"]["B"]) - np.array(p["linearization"]["B"]))
    assert lin["max_abs_diff_A"] == pytest.approx(dA.max(), abs=1e-15)
    assert lin["max_abs_diff_B"] == pytest.approx(dB.max(), abs=1e-15)
    assert lin["within"] is bool(max(dA.max(), dB.max()) <= tol["A_B"]) is True
    assert lin["worst_entry"] == "A[0,0]"
    for n, c in cmp["poles"].items():
        ours = np.array([complex(*z) for z in results["controllers"][n]["poles"]])
        printed = [complex(*z) for z in p["controllers"][n]["poles"]]
        d = max(np.min(np.abs(ours - z)) for z in printed)
        assert c["max_abs_diff"] == pytest.approx(d, abs=1e-12), n
        assert c["within"] is bool(d <= tol["poles"]), n
    assert [cmp["poles"][n]["within"] for n in ("G1", "G2", "G3", "G4")] == [True, True, True, False]
    idx = {"V": 0, "alpha": 1, "theta": 2}
    for n, c in cmp["table1"].items():
        ours, pr = results["table1"][n], p["table1"][n]
        for k, i in idx.items():
            assert c["abs_diff"][k] == pytest.approx(abs(ours["state"][i] - pr["state"][i]), abs=1e-15)
        assert c["abs_diff"]["gamma"] == pytest.approx(abs(ours["gamma"] - pr["gamma"]), abs=1e-15)
        for k, d in c["abs_diff"].items():
            assert c["within"][k] is bool(d <= tol[k]) is True, (n, k)
        assert c["paper_label_same"] is (ours["paper_label"] == pr["paper_label"]) is True
    e, pe = results["eq23"], p["eq23"]
    for n, s in pe["sigma_max"].items():
        rel = abs(e["sigma_max"][n] - s) / s
        assert cmp["eq23"]["rel_diff"][n] == pytest.approx(rel, abs=1e-15), n
        assert cmp["eq23"]["within"][n] is bool(rel <= tol["sigma_rel"]) is True, n
    assert cmp["eq23"]["same_parent"] is (e["parent"] == pe["parent"]) is True
    assert cmp["eq23"]["same_children"] is True
    assert cmp["eq23"]["same_verified"] == {n: e["verified"][n] == pe["verified"][n] for n in pe["verified"]}
    assert cmp["eq23"]["same_verified"] == {"G1": False, "G4": False}


# --------------------------------------------------------------------------- report
def test_report_md(repro, results):
    out, _ = repro
    md = (out / "report.md").read_text(encoding="utf-8")
    refs = re.findall(r"!\[[^\]]*\]\(([^)]+)\)", md)
    assert refs == [
        *FIGURES,
        *results["sweep"]["figures"],
        *(m["figure"] for m in results["trust_matrices"].values()),
    ]
    for f in refs:
        assert (out / f).is_file()
    for title in SECTIONS:
        assert f"## {title}" in md, title
    for f in FIGURES:
        n = int(f[3:5])
        assert f"### Fig. {n}:" in md
    # tables, and the numbers computed in this run
    assert md.count("|---|") >= 6
    for n, s in results["eq23"]["sigma_max"].items():
        assert f"| {n} | {results['paper']['eq23']['sigma_max'][n]:.4f} | {s:.4f} |" in md
    assert f"Parent: paper **G3**, ours **{results['eq23']['parent']}**" in md


def test_report_html_is_self_contained(repro, results):
    out, _ = repro
    html = (out / "report.html").read_text(encoding="utf-8")
    assert html.startswith("<!DOCTYPE html>")
    pictures = [
        *FIGURES,
        *results["sweep"]["figures"],
        *(m["figure"] for m in results["trust_matrices"].values()),
    ]
    srcs = re.findall(r"""\bsrc\s*=\s*["']([^"']*)["']""", html)
    assert len(srcs) == len(pictures)
    assert all(s.startswith("data:") for s in srcs)
    hrefs = re.findall(r"""\bhref\s*=\s*["']([^"']*)["']""", html)
    # within the page, or the sweep's interactive explorer written beside it (never the web)
    outside = [h for h in hrefs if not h.startswith(("#", "data:"))]
    assert outside == [results["sweep"]["explorer"]], hrefs
    assert (out / outside[0]).is_file()
    assert "<link" not in html
    assert "url(" not in html
    assert "<script" not in html
    assert html.count("data:image/png;base64,") == len(pictures)
    # the embedded pictures are the figure files, in order
    blobs = re.findall(r'src="data:image/png;base64,([A-Za-z0-9+/=]+)"', html)
    assert [base64.b64decode(b) for b in blobs] == [(out / f).read_bytes() for f in pictures]
    assert html.count("<table>") >= 6
    assert "|---|" not in html  # every Markdown table was rendered
    for title in SECTIONS:
        assert f"<h2>{title}</h2>" in html.replace("&#x27;", "'").replace("&rsquo;", "'"), title
    assert "<h1>trustuav: the paper" in html
    assert f"<td>{results['eq23']['sigma_max']['G3']:.4f}</td>" in html


# --------------------------------------------------------------------------- refusing to overwrite
def test_refuses_to_overwrite(repro):
    out, _ = repro
    before = {f: (out / f).stat().st_mtime_ns for f in rp.OUTPUT_FILES}
    with pytest.raises(TrustUAVError) as e:
        rp.reproduce(out)
    msg = str(e.value)
    for f in rp.OUTPUT_FILES:
        assert f in msg, f
    assert "overwrite=True" in msg  # the library speaks in arguments, the CLI in flags
    assert "--force" not in msg
    assert {f: (out / f).stat().st_mtime_ns for f in rp.OUTPUT_FILES} == before


def test_refuses_when_one_output_file_exists(tmp_path):
    (tmp_path / "fig08.png").write_bytes(b"keep")
    with pytest.raises(TrustUAVError, match=r"already holds fig08\.png;"):
        rp.reproduce(tmp_path)
    assert (tmp_path / "fig08.png").read_bytes() == b"keep"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["fig08.png"]


def test_cli_reproduce_refuses_existing_results(runner, tmp_path):
    (tmp_path / "results.json").write_text("{}", encoding="utf-8")
    res = runner.invoke(app, ["reproduce", "--out", str(tmp_path)])
    assert res.exit_code == 2, (res.output, res.exception)
    msg = " ".join(res.stderr.split())
    assert msg.startswith("error:")
    assert "already holds results.json" in msg
    assert "--force" in msg
    assert (tmp_path / "results.json").read_text(encoding="utf-8") == "{}"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["results.json"]


def test_trust_matrices(results):
    """The issue's measurement, independently: from each paper gain's steady state, the switches
    G1 → G3, G3 → G1 and G3 → G4 command C_T < 0 and the other 9 verify; the designed library
    verifies all 20 of its steady-state switches."""
    m = results["trust_matrices"]
    names = m["paper"]["names"]
    failed = {
        (p, c)
        for i, p in enumerate(names)
        for j, c in enumerate(names)
        if i != j and not m["paper"]["sstt"][i][j]
    }
    assert failed == {("G1", "G3"), ("G3", "G1"), ("G3", "G4")}
    lib = m["library"]
    n = len(lib["names"])
    assert all(lib["sstt"][i][j] for i in range(n) for j in range(n) if i != j)
    assert all(lib["sstt"][i][i] is None and lib["ttt_fraction"][i][i] is None for i in range(n))
    assert lib["ttt_mean"] > m["paper"]["ttt_mean"]


def test_the_output_folder_has_the_mode_mkdir_gives(repro):
    """The reproduction is built in a staging folder and renamed into place: it keeps the mode
    a folder made by mkdir gets under this umask (tempfile's 0700 would shut others out)."""
    import os

    from trustuav._io import staging_dir

    out, _ = repro
    mask = os.umask(0)
    os.umask(mask)
    assert out.stat().st_mode & 0o777 == 0o777 & ~mask
    d = staging_dir(".x-", out.parent)
    try:
        assert d.stat().st_mode & 0o777 == 0o777 & ~mask
    finally:
        d.rmdir()
