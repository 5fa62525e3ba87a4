"""The reproduction report says what its own results.json says, for an aircraft other than
the shipped one.

One reproduction runs for the module on a second aircraft file (mass ×1.08, I_yy ×1.1, C_L0
raised, δe within ±0.3 rad, C_T at most 0.2), whose eq. 23 parent is not the paper's. The
tests parse the statements of report.md (names, numbers, verdict words, limits) and compare
them with an eq. 23 transcription computed again without the pipeline (scipy flights, the
numpy model of tests/test_monitor.py: the ``expected`` fixture), or where that is not
recomputed here, with results.json; a few more render the report's optional sections from
hand-made results.
"""

from __future__ import annotations

import copy
import json
import math
import re
from importlib import resources

import numpy as np
import pytest

from trustuav.model.aircraft import load_aircraft
from trustuav.model.paper_data import paper_values
from trustuav.paper import report
from trustuav.paper import reproduce as rp

pytestmark = pytest.mark.slow  # every test reads the module's reproduction (about 5 s warm)

WORD = r"(G\d+)"


def _variant_text() -> str:
    text = (resources.files("trustuav") / "data" / "langelaan-mav.toml").read_text(encoding="utf-8")
    for old, new in [
        ('name = "langelaan-mav"', 'name = "variant"'),
        ("mass = 1.0 ", "mass = 1.08 "),
        ("Iyy = 0.1 ", "Iyy = 0.11 "),
        ("CL0 = 0.3702761", "CL0 = 0.40"),
        ("CT = [0.0, inf]", "CT = [0.0, 0.2]"),
        ("delta_e = [-0.35, 0.35]", "delta_e = [-0.3, 0.3]"),
    ]:
        assert old in text, old
        text = text.replace(old, new)
    return text


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    d = tmp_path_factory.mktemp("variant")
    path = d / "variant.toml"
    path.write_text(_variant_text(), encoding="utf-8")
    out = d / "out"
    rp.reproduce(out, aircraft=load_aircraft(path), roa=False)  # the ROA section: make reproduce
    results = json.loads((out / "results.json").read_text(encoding="utf-8"))
    md = (out / "report.md").read_text(encoding="utf-8")
    html = (out / "report.html").read_text(encoding="utf-8")
    return results, md, html


@pytest.fixture(scope="module")
def expected(tmp_path_factory):
    """The eq. 23 transcription of the variant aircraft computed without trustuav's pipeline:
    scipy flies each controller's closed loop from x0 to t_d = 3 s (rtol 1e-10); σmax(E) comes
    from tests/test_monitor.py's numpy model (central differences, numpy's 2-norm); eq. 23 is
    applied by hand; each child is flown again by scipy from the parent's x_p(t_d) for the 30 s
    horizon and judged by each input policy (converged within 1e-4 of its equilibrium, found by
    scipy's root on the numpy model; under ``check`` its commands within the variant's limits;
    under ``saturate`` flown on the clipped inputs)."""
    from scipy.integrate import solve_ivp
    from scipy.optimize import root

    import trustuav as tu
    from test_monitor import _A0, _A_G, _f
    from trustuav.analysis.simulate import closed_loop_vector_field

    path = tmp_path_factory.mktemp("variant-expected") / "variant.toml"
    path.write_text(_variant_text(), encoding="utf-8")
    ac = load_aircraft(path)
    cs = tu.paper_controllers(ac)
    x0, t_d, horizon = tu.paper_x0(), 3.0, 30.0
    fly = dict(method="DOP853", rtol=1e-10, atol=1e-12)
    names = sorted(tu.paper_values()["eq23"]["sigma_max"])
    sigma, x_d = {}, {}
    for n in names:
        sol = solve_ivp(closed_loop_vector_field(ac, cs[n]), (0.0, t_d), np.r_[x0, 0.0, 0.0], **fly)
        assert sol.success and sol.t[-1] == t_d
        x_d[n] = sol.y[:4, -1]
        sigma[n] = float(np.linalg.norm(_A_G(cs[n], x_d[n]) - _A0(cs[n]), 2))
    parent = min(sigma, key=sigma.get)
    children = sorted(k for k in names if k != parent and sigma[parent] < sigma[k])
    lo, hi = np.array([0.0, -0.3]), np.array([0.2, 0.3])  # the variant's file
    verified = {pol: {} for pol in ("ignore", "check", "saturate")}
    for k in (n for n in names if n != parent):
        c = cs[k]
        x_a = root(lambda x, c=c: _f(c, x), c.x_ref, tol=1e-14).x
        assert np.linalg.norm(_f(c, x_a)) < 1e-10
        for pol in verified:
            f = closed_loop_vector_field(ac, c, saturate=pol == "saturate")
            sol = solve_ivp(f, (t_d, t_d + horizon), np.r_[x_d[parent], 0.0, 0.0], dense_output=True, **fly)
            x = sol.sol(np.linspace(t_d, t_d + horizon, 30_001))[:4].T
            inside = np.all(np.isfinite(x)) and bool(
                np.all((x[:, 0] > ac.V_range[0]) & (x[:, 0] < ac.V_range[1]))
                and np.all((x[:, 1] > ac.alpha_range[0]) & (x[:, 1] < ac.alpha_range[1]))
            )
            converged = sol.success and inside and float(np.linalg.norm(x[-1] - x_a)) < 1e-4
            u = c.u_ref - (x - c.x_ref) @ np.asarray(c.gain).T
            within = bool(np.all(u >= lo) and np.all(u <= hi))
            verified[pol][k] = converged and (within or pol != "check")
    return {"sigma": sigma, "parent": parent, "children": children, "verified": verified}


def _section(md: str, title_start: str) -> str:
    m = re.search(rf"^## {re.escape(title_start)}.*?(?=^## |\Z)", md, flags=re.M | re.S)
    assert m, title_start
    return m.group(0)


def _names(text: str) -> list[str]:
    return re.findall(WORD, text)


def _close(quoted: str, value: float, slack: float = 0.0) -> bool:
    """A number as printed (however many decimals) is ``value`` rounded (give or take ``slack``,
    for a value computed independently)."""
    decimals = len(quoted.split(".")[1]) if "." in quoted else 0
    return abs(float(quoted) - value) <= 0.51 * 10**-decimals + slack


SLACK = 1e-6
"""How far the numpy σmax (central differences) may be from the pipeline's (JAX's jacobian)."""


# --------------------------------------------------------------------------- the run itself
def test_variant_differs_from_the_paper(run, expected):
    """The point of this aircraft: another parent, so every comparison must say 'differs'."""
    r, _, _ = run
    pe = paper_values()["eq23"]
    assert expected["parent"] != pe["parent"]
    assert r["eq23"]["parent"] == expected["parent"]
    assert sorted(r["eq23"]["children"]) == expected["children"]
    cmp = r["comparison"]["eq23"]
    assert cmp["same_parent"] is False
    assert cmp["same_children"] is (expected["children"] == sorted(pe["children"]))
    # a switch is not the paper's when its parent is not: never 'same'
    assert not any(cmp["same_verified"].values())
    assert set(cmp["children_only_paper"]) == set(pe["children"]) - set(expected["children"])


def test_parent_and_children_named_are_computed_again(run, expected):
    _, md, _ = run
    e, pe = expected, paper_values()["eq23"]
    m = re.search(r"Parent: paper \*\*(G\d+)\*\*, ours \*\*(G\d+)\*\* \((the same|\*\*differs\*\*)\)", md)
    assert m
    assert (m[1], m[2]) == (pe["parent"], e["parent"])
    assert (m[3] == "the same") is (e["parent"] == pe["parent"])
    m = re.search(r"Children by eq\. 19: paper ([^;]+); ours (.+?) \((the same|\*\*differs\*\*)\)", md)
    assert m
    assert sorted(_names(m[1])) == sorted(pe["children"])
    assert sorted(_names(m[2])) == sorted(e["children"])
    assert (m[3] == "the same") is (sorted(e["children"]) == sorted(pe["children"]))
    fig7 = _section(md, "5. Figures").split("### Fig. 8")[0]
    m = re.search(r"so (G\d+) is the parent", fig7)
    assert m and m[1] == e["parent"]
    if e["parent"] != pe["parent"]:
        assert f"the paper's parent is {pe['parent']}" in fig7


def test_sigma_values_quoted_are_computed_again(run, expected):
    r, md, _ = run
    e, pe = {"sigma_max": expected["sigma"], "t_d": 3.0}, paper_values()["eq23"]
    rows = dict(
        (m[1], (m[2], m[3]))
        for m in re.finditer(r"^\| (G\d+) \| ([\d.]+|n/a) \| ([\d.]+|n/a) \| [\d.]+ % \|", md, re.M)
    )
    assert set(rows) == set(pe["sigma_max"]) | set(e["sigma_max"])
    for n, (paper_q, ours_q) in rows.items():
        assert _close(paper_q, pe["sigma_max"][n]), n
        assert _close(ours_q, e["sigma_max"][n], SLACK), (n, ours_q, e["sigma_max"][n])
    fig7 = _section(md, "5. Figures").split("### Fig. 8")[0]
    m = re.search(r"At t_d = ([\d.]+) s \(dashed\): (.*?) \(paper: (.*?)\)", fig7)
    assert m and float(m[1]) == e["t_d"]
    ours = dict(re.findall(r"(G\d+) (\d+\.\d+)", m[2]))
    paper = dict(re.findall(r"(G\d+) (\d+\.\d+)", m[3]))
    assert set(ours) == set(e["sigma_max"]) and set(paper) == set(pe["sigma_max"])
    assert all(_close(v, e["sigma_max"][n], SLACK) for n, v in ours.items()), (ours, e["sigma_max"])
    assert all(_close(v, pe["sigma_max"][n]) for n, v in paper.items())
    fig9 = _section(md, "5. Figures").split("### Fig. 9")[1].split("### Fig. 10")[0]
    said = re.search(r"At t_d = [\d.]+ s: ((?:G\d+ (?:\d+\.\d+|n/a)(?:, )?)+)", fig9)[1]
    quoted = dict(re.findall(r"(G\d+) (\d+\.\d+)", said))
    s9 = r["fig09"]["sigma_max_at_t_d"]
    assert set(quoted) == set(s9)
    assert all(_close(v, s9[n]) for n, v in quoted.items())


def test_verdict_words_follow_the_verdicts(run, expected):
    r, md, _ = run
    e, f11 = r["eq23"], r["fig11"]
    want = expected["verified"]
    assert e["parent"] == expected["parent"]
    # the summary row: one verdict per switch, ours and the paper's
    row = re.search(r"^\| switches verified trustable.*$", md, re.M)[0]
    pairs = re.findall(r"(G\d+) → (G\d+): (yes|no)", row.split("|")[2])
    assert {c: v == "yes" for p, c, v in pairs} == want["check"]
    assert pairs and all(p == e["parent"] for p, _, _ in pairs)
    # Fig. 11: the criterion's word, the verification's word, agree or disagree
    fig11 = _section(md, "5. Figures").split("### Fig. 11")[1].split("### Fig. 12")[0]
    m = re.search(
        r"The criterion \(eq\. 19\) says (yes|no) .*?the verification says (trustable|not trustable): "
        r"here the criterion and the verification (agree|disagree)",
        fig11,
    )
    assert m
    assert (m[1] == "yes") is f11["ttt"]
    assert (m[2] == "trustable") is f11["verified"]
    assert (m[3] == "agree") is (f11["ttt"] == f11["verified"])
    # §6: the default verdict, true or false for each switch
    m = re.search(r"so `verified` in results\.json is (.*?);", md)
    assert m
    said = m[1]
    vals = set(want["check"].values())
    if len(vals) == 1:
        assert said.startswith("true" if vals.pop() else "false")
    else:
        t, f = re.fullmatch(r"true for (.*) and false for (.*)", said).groups()
        assert sorted(_names(t)) == sorted(n for n, v in want["check"].items() if v)
        assert sorted(_names(f)) == sorted(n for n, v in want["check"].items() if not v)
    # the §4 table: one row per switch, the policy verdicts as in results.json
    for n in want["check"]:
        cells = re.search(rf"^\| {e['parent']} → {n} \|(.*)$", md, re.M)[1].split("|")
        marks = [c.strip().startswith("✓") for c in cells[:4]]
        crit = r"TTT" if "criterion at t_d: TTT" in md else "SSTT"
        if crit == "TTT":  # eq. 19 by hand
            assert marks[0] is (n in expected["children"])
        else:
            assert marks[0] is e["candidates"][n]["sstt"]
        assert marks[1:] == [want["ignore"][n], want["check"][n], want["saturate"][n]], n


def test_krasovskii_statement_follows_the_results(run):
    r, md, _ = run
    e = r["eq23"]
    rising = {n: c["verification"]["krasovskii_first_increase"] for n, c in e["candidates"].items()}
    said = _section(md, "6.").split("**The Krasovskii function.**")[1].split("**")[0]
    if all(t is None for t in rising.values()):
        assert "stays negative" in said
    else:
        quoted = dict(re.findall(r"G\d+ → (G\d+) switch \(first at t = ([\d.]+) s\)", said))
        assert {n: t is not None for n, t in rising.items()} == {n: n in quoted for n in rising}
        assert all(_close(v, rising[n]) for n, v in quoted.items())


def test_limits_x0_and_horizon_quoted_are_the_run(run):
    r, md, _ = run
    st = r["setup"]
    lo, hi = st["input_limits"]["CT"]
    de = st["input_limits"]["delta_e"]
    assert (lo, hi) == (0.0, 0.2) and de == [-0.3, 0.3]  # the variant's file
    m = re.search(r"Three ways of treating the input limits \((.*?)\):", md)
    assert m
    assert m[1] == f"{lo:g} ≤ C_T ≤ {hi:g}, |δe| ≤ {de[1]:g} rad"
    assert "0.35" not in md  # the shipped aircraft's elevator limit is nowhere
    m = re.search(r"from the switch point x_p\(t_d\) for ([\d.]+) s", md)
    assert m and float(m[1]) == st["horizon"]
    m = re.search(r"from the paper's x0 = \[([^\]]+)\]", md)
    assert m and [float(v) for v in m[1].split(",")] == pytest.approx(st["x0"], abs=5e-5)
    fig12 = _section(md, "5. Figures").split("### Fig. 12")[1]
    assert f"|δe| ≤ {de[1]:g} rad" in fig12
    assert "SPEC" not in md


def test_the_criterion_that_applies_is_named_once(run):
    r, md, _ = run
    e = r["eq23"]
    x_dp = next(iter(e["candidates"].values()))["verification"]["x_dp"]
    x_a = r["table1"][e["parent"]]["state"]
    dist = math.dist(x_dp, x_a)
    m = re.search(
        r"the parent (G\d+) is ([\d.e-]+) from its auxiliary equilibrium.*?so (TTT|SSTT) \(eq\. (19|20)\)", md
    )
    assert m and m[1] == e["parent"]
    assert _close(m[2], dist) or float(m[2]) == pytest.approx(dist, rel=0.05)
    applies = "SSTT" if dist <= 1e-4 else "TTT"
    assert m[3] == applies and m[4] == ("20" if applies == "SSTT" else "19")
    # the table shows the criterion that applies, not both
    assert f"| criterion at t_d: {applies}" in md
    assert "| TTT (eq. 19) | SSTT (eq. 20) |" not in md


def test_no_one_sample_windows_are_quoted_as_intervals(run):
    _, md, _ = run
    assert not re.search(r"\[([\d.]+), \1\] s", md)


def test_html_has_contents_figures_and_scrolling_tables(run):
    r, _, html = run
    assert '<nav class="toc"' in html
    ids = set(re.findall(r'\bid="([\w-]+)"', html))
    links = re.findall(r'href="#([\w-]+)"', html)
    assert links and set(links) <= ids
    # the paper's figures, the answer's picture and the regions of attraction's slices, each one
    # picture with its caption
    roa = [e for es in r["regions_of_attraction"]["sets"].values() for e in es.values() if e["figure"]]
    assert html.count("<figure>") == len(r["figures"]) + 1 + len(roa) == html.count("<figcaption>")
    assert html.count("<table>") == html.count('<div class="table-wrap"><table>')
    assert "overflow-x: auto" in html
    from test_answer import assert_valid_figures_and_tables

    assert_valid_figures_and_tables(html)
    for f in re.findall(r"<figure>.*?</figure>", html, flags=re.S):
        assert 'src="data:image/png;base64,' in f


def test_the_answer_comes_first_and_is_computed_again(run, expected):
    """The answer names the switches of the independent verification (scipy) by their verdicts:
    the variant's parent is not the paper's, and no trust map is computed for it."""
    r, md, _ = run
    e = r["eq23"]
    assert re.findall(r"^## (.*)$", md, flags=re.M)[:2] == ["Answer", "Checklist against the paper"]
    ans = _section(md, "Answer")
    want = {f"{e['parent']} → {n}": v for n, v in expected["verified"]["check"].items()}
    f11 = r["fig11"]
    want.setdefault(f"{f11['parent']} → {f11['child']}", f11["verified"])
    m = re.search(r"^- \*\*Trustable:\*\* (.*)\.$", ans, flags=re.M)
    said = [] if m[1] == "none" else m[1].replace(" and ", ", ").split(", ")
    assert sorted(said) == sorted(k for k, v in want.items() if v)
    why = dict(re.findall(r"^    - (G\d+ → G\d+): (.*)\.$", ans, flags=re.M))
    assert set(why) == {k for k, v in want.items() if not v}
    for k, text in why.items():
        child = k.split(" → ")[1]
        reason = e["reasons"][child] if k.startswith(f"{e['parent']} →") else f11["reason"]
        assert text.endswith(f": {reason}"), (k, text)
    pe = paper_values()["eq23"]
    assert f"start from its parent {pe['parent']}, ours from {e['parent']}" in ans
    assert "This run computed no trust map" in ans and "precision" not in ans


# --------------------------------------------------------------------------- optional sections
def test_sweep_and_trust_matrices_render_only_when_present(run):
    r, md, _ = run
    assert "Trust map" not in md and "Trust matrices" not in md
    r2 = copy.deepcopy(r)
    r2["sweep"] = {
        "n_switches": 40,
        "confusion": {"tp": 12, "fp": 8, "fn": 4, "tn": 16},
        "pairs": [
            {"parent": "G3", "child": "G1", "n": 20, "trustable_fraction": 0.25, "criterion_fraction": 0.9}
        ],
    }
    r2["trust_matrices"] = {
        "paper": {
            "names": ["G1", "G3"],
            "sstt": [[False, False], [True, False]],
            "ttt_fraction": [[0, 0.1], [0.75, 0]],
        }
    }
    md2 = report.markdown_report(r2)
    sweep = _section(md2, "7. Trust map")
    assert "| criterion says yes | 12 | 8 |" in sweep
    assert "| criterion says no | 4 | 16 |" in sweep
    assert "Precision (of the criterion's yes, the share verified trustable): 60.0 %" in sweep  # 12 / 20
    assert "Recall (of the trustable switches, the share the criterion finds): 75.0 %" in sweep  # 12 / 16
    assert "| G3 → G1 | 20 | 25.0 % | 90.0 % |" in sweep
    mats = _section(md2, "8. Trust matrices")
    assert "| **G3** | SSTT ✓, TTT 75.0 % | – |" in mats
    assert "| **G1** | – | SSTT ✗, TTT 10.0 % |" in mats
    assert "- [7. Trust map: the criterion against the verification](#sweep)" in md2
    # an empty sweep says so instead of dividing by zero
    r2["sweep"] = {"confusion": {}}
    assert "The sweep holds no switch." in report.markdown_report(r2)


def test_compare_survives_missing_names(run):
    r, _, _ = run
    r2 = copy.deepcopy(r)
    del r2["eq23"]["sigma_max"]["G1"]
    r2["eq23"]["verified"] = {"G2": True}
    cmp = rp._compare(r2, r2["paper"])["eq23"]
    assert "G1" not in cmp["rel_diff"] and "G1" not in cmp["within"]
    assert cmp["same_verified"] == {n: False for n in r2["paper"]["eq23"]["verified"]}
    assert f"{r2['eq23']['parent']}→G2" in cmp["switches_only_ours"]
