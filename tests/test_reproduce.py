"""``trustuav reproduce``: the files it writes, their contract, and the numbers in them.

The reproduction runs once for the whole module (about 30 s).
"""

from __future__ import annotations

import base64
import json
import re
import shutil
from importlib import resources
from pathlib import Path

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
    "Answer",
    "Checklist against the paper",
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
    res = rp.reproduce(out, roa=False)  # the ROA section: tests/test_library_certified.py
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
        "answer.png",
        *FIGURES,
        "report.md",
        "report.html",
    )
    for f in rp.OUTPUT_FILES:
        assert (out / f).is_file(), f
        assert (out / f).stat().st_size > 1000, f
    # and the trust map's figures, in their own folder
    # (roa/ only when the regions of attraction were computed; this run leaves them out)
    dirs = [d for d in rp.EXTRA_DIRS if d != rp.ROA_DIR or res["regions_of_attraction"]["sets"]]
    assert sorted(p.name for p in out.iterdir()) == sorted([*rp.OUTPUT_FILES, *dirs])
    assert res["files"] == list(rp.OUTPUT_FILES)
    sweep_figs = res["sweep"]["figures"]
    assert len(sweep_figs) >= 3 and all(f.startswith(f"{rp.SWEEP_DIR}/") for f in sweep_figs)
    for f in sweep_figs:
        assert (out / f).stat().st_size > 1000, f
    assert (out / rp.SWEEP_DIR / "summary.json").is_file()
    assert res["figures"] == list(FIGURES)


def test_readme_lists_every_file_written(repro):
    """The README's ``out/`` table names every file of the reproduction, and no other: a
    file's row by its name (``fig07.png`` … ``fig12.png`` a range), a folder's row (``sweep/``)
    by the names in its second column."""
    out, _ = repro
    readme = (Path(__file__).resolve().parents[1] / "README.md").read_text(encoding="utf-8")
    start = readme.index("`make reproduce` writes into")
    table = readme[start : readme.index("\n\n", readme.index("| file |", start))]
    rows = re.findall(r"^\| (`.+?) \| (.+) \|$", table, re.M)
    listed = set()
    for name_col, content in rows:
        names = re.findall(r"`([^`]+)`", name_col)
        if len(names) == 1 and names[0].endswith("/"):
            listed |= {names[0] + f for f in re.findall(r"`([\w.-]+\.\w+)`", content)}
        elif "…" in name_col:
            (a, b) = (int(re.search(r"\d+", n).group()) for n in names)
            listed |= {re.sub(r"\d+", f"{i:02d}", names[0]) for i in range(a, b + 1)}
        else:
            listed |= set(names)
    written = {p.relative_to(out).as_posix() for p in out.rglob("*") if p.is_file()}
    # this run leaves the regions of attraction out (roa=False): their row names G1..G4's slices
    assert {f for f in listed if f.startswith("roa/")} == {f"roa/roa_paper_G{i}.png" for i in range(1, 5)}
    listed = {f for f in listed if not f.startswith("roa/")}
    assert listed == written, (sorted(written - listed), sorted(listed - written))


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
def _roa_figures(results) -> list:
    """The regions of attraction's slices, in the report's order."""
    sets = results["regions_of_attraction"]["sets"]
    return [e["figure"] for es in sets.values() for e in es.values() if e["figure"]]


def test_report_md(repro, results):
    out, _ = repro
    md = (out / "report.md").read_text(encoding="utf-8")
    refs = re.findall(r"!\[[^\]]*\]\(([^)]+)\)", md)
    assert refs == [
        results["answer_figure"],
        *FIGURES,
        *results["sweep"]["figures"],
        *(m["figure"] for m in results["trust_matrices"].values()),
        *_roa_figures(results),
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
        results["answer_figure"],
        *FIGURES,
        *results["sweep"]["figures"],
        *(m["figure"] for m in results["trust_matrices"].values()),
        *_roa_figures(results),
    ]
    srcs = re.findall(r"""\bsrc\s*=\s*["']([^"']*)["']""", html)
    assert len(srcs) == len(pictures)
    assert all(s.startswith("data:") for s in srcs)
    hrefs = re.findall(r"""\bhref\s*=\s*["']([^"']*)["']""", html)
    # within the page, the sweep's interactive explorer written beside it, or the full-size
    # picture of a multi-panel figure of the trust map (never the web)
    outside = [h for h in hrefs if not h.startswith(("#", "data:"))]
    assert outside[0] == results["sweep"]["explorer"], hrefs
    assert set(outside[1:]) <= set(results["sweep"]["figures"]) and any("regions_" in h for h in outside)
    assert all((out / h).is_file() for h in outside)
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


# --------------------------------------------------------------------------- the answer first
def _answer_md(md: str) -> str:
    m = re.search(r"^## Answer\n(.*?)(?=^## )", md, flags=re.M | re.S)
    assert m
    return m.group(1)


def test_report_opens_with_the_answer(repro, results):
    """The first section says which switches at t_d are trustable and, for each that is not,
    why, in the words and numbers of results.json; the criterion's precision and recall are the
    trust map's (its summary, computed by sweep.criterion.confusion)."""
    from trustuav.engine import Verdict

    out, _ = repro
    md = (out / "report.md").read_text(encoding="utf-8")
    assert re.findall(r"^## (.*)$", md, flags=re.M)[:2] == ["Answer", "Checklist against the paper"]
    ans = _answer_md(md)
    e, f11 = results["eq23"], results["fig11"]
    flown = {
        f"{e['parent']} → {n}": (e["verified"][n], c["verification"]) for n, c in e["candidates"].items()
    }
    flown[f"{f11['parent']} → {f11['child']}"] = (f11["verified"], {"verdict": f11["verdict"]})
    ok = re.search(r"^- \*\*Trustable:\*\* (.*)\.$", ans, flags=re.M)[1]
    assert sorted(ok.split(" and ")) == sorted(s for s, (v, _) in flown.items() if v)
    why = dict(re.findall(r"^    - (G\d+ → G\d+): (.*)\.$", ans, flags=re.M))
    assert set(why) == {s for s, (v, _) in flown.items() if not v}
    for s, text in why.items():
        label = Verdict[flown[s][1]["verdict"].upper()].label
        child = s.split(" → ")[1]
        assert text == f"{label}: {e['reasons'][child]}", s
    # the shipped aircraft: G3 → G2 verifies, the paper's G3 → G1 and G3 → G4 cross C_T ≥ 0
    assert ok == "G3 → G2" and set(why) == {"G3 → G1", "G3 → G4"}
    assert all(t.startswith("input limit: the child commands CT below its lower limit") for t in why.values())
    assert "but not once C_T ≥ 0 is enforced" in ans
    tm = results["sweep"]
    head = ans.strip().splitlines()[0]
    assert f"precision {tm['precision']:.2f} and recall {tm['recall']:.2f}" in head
    assert f"(precision {tm['precision']:.2f})" in ans and f"(recall {tm['recall']:.2f})" in ans
    assert re.search(rf"^!\[The answer: [^\]]+\]\({results['answer_figure']}\)$", ans, flags=re.M)
    img = Image.open(out / results["answer_figure"])
    assert img.size[0] >= 600 and img.size[1] >= 400


def test_report_html_figures_and_tables_are_well_formed(repro):
    """Every figure one picture and one caption, none inside another's caption; every table in
    its scroll box; the answer in its own box before the checklist."""
    from test_answer import assert_valid_figures_and_tables

    out, _ = repro
    html = (out / "report.html").read_text(encoding="utf-8")
    assert_valid_figures_and_tables(html)
    assert html.index('<section class="answer" id="answer">') < html.index('<a id="checklist">')
    assert re.findall(r"<h2>(.*?)</h2>", html)[0] == "Answer"


BROWSER = shutil.which("chromium") or shutil.which("chromium-browser") or shutil.which("google-chrome")

_MEASURE = r"""
document.getElementById('f').addEventListener('load', function () {
  var d = this.contentDocument, w = this.contentWindow, root = d.documentElement;
  var out = {viewport: root.clientWidth, scrollWidth: root.scrollWidth, tables: [], outside: []};
  d.querySelectorAll('table').forEach(function (t) {
    var box = t.parentElement, r = box.getBoundingClientRect();
    out.tables.push({box: box.className, width: t.getBoundingClientRect().width, boxWidth: box.clientWidth,
                     boxRight: r.right, overflowX: w.getComputedStyle(box).overflowX,
                     head: t.querySelector('th').textContent});
  });
  d.querySelectorAll('body *').forEach(function (e) {
    if (e.getBoundingClientRect().right > root.clientWidth + 0.5 && !e.closest('.table-wrap'))
      out.outside.push(e.tagName + '.' + e.className);
  });
  out.figures = Array.prototype.map.call(d.querySelectorAll('figure img'), function (i) {
    return i.getBoundingClientRect().right; });
  document.getElementById('inner').textContent = JSON.stringify(out);
});
"""


def _measure(page: Path, width: int, tmp: Path) -> dict:
    """Load ``page`` in an iframe ``width`` CSS px wide in headless Chromium (its window is at least
    500 px wide; an iframe is the viewport asked for) and measure its tables."""
    import html as _html
    import subprocess

    wrap = page.parent / f".measure-{width}.html"
    wrap.write_text(
        "<!DOCTYPE html><html><body style='margin:0'>"
        f"<iframe id='f' src='{page.name}' style='width:{width}px;height:900px;border:0'></iframe>"
        f"<pre id='inner'></pre><script>{_MEASURE}</script></body></html>",
        encoding="utf-8",
    )
    cmd = [BROWSER, "--headless", "--disable-gpu", "--no-sandbox", "--allow-file-access-from-files",
           f"--user-data-dir={tmp / f'profile-{width}'}", f"--window-size={width + 100},900",
           "--virtual-time-budget=5000", "--dump-dom", wrap.as_uri()]  # fmt: skip
    try:
        res = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    finally:
        wrap.unlink()
    m = re.search(r'<pre id="inner">(.*?)</pre>', res.stdout, re.S)
    assert m and m.group(1), res.stderr[-2000:]
    return json.loads(_html.unescape(m.group(1)))


@pytest.mark.skipif(BROWSER is None, reason="no Chromium installed (apt-get install chromium)")
@pytest.mark.parametrize("width", [1400, 420])
def test_report_tables_fit_their_column_in_a_browser(repro, tmp_path, width):
    """At 1400 px no table is wider than its column; at 420 px the page never scrolls sideways
    (a table wider than the column scrolls inside its box); no picture runs past the page."""
    out, _ = repro
    got = _measure(out / "report.html", width, tmp_path)
    vw = got["viewport"]
    assert width - 20 <= vw <= width
    assert got["scrollWidth"] <= vw, got["outside"][:10]
    assert got["outside"] == []
    assert len(got["tables"]) >= 10
    for t in got["tables"]:
        assert t["box"] == "table-wrap" and t["overflowX"] == "auto", t
        assert t["boxRight"] <= vw, t
        if width >= 1400:
            assert t["width"] <= t["boxWidth"] + 0.5, t
    assert got["figures"] and max(got["figures"]) <= vw
    if width >= 1400:  # the checklist's verdict column whole, not cut at '✗ no (see'
        assert got["tables"][0]["head"] == "check"
