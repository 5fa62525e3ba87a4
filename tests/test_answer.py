"""The report's answer first (src/trustuav/paper/answer.py), its HTML structure (one picture and
one caption a figure, every table in a scroll box) and one colour per FCM name on every page.

Fast: the answer is computed from hand-made results (the shape of results.json), the HTML from a
small Markdown page; the reports of whole reproductions are checked in tests/test_report.py and
tests/test_reproduce.py with the same :func:`figure_structure`.
"""

from __future__ import annotations

import copy
import re
import sys
from html.parser import HTMLParser
from importlib import resources
from types import SimpleNamespace

import matplotlib
import numpy as np
import pytest

matplotlib.use("Agg")

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

from trustuav.paper import answer as an
from trustuav.paper import report
from trustuav.sweep.criterion import confusion

# --------------------------------------------------------------------------- the HTML's structure
_VOID = {"area", "base", "br", "col", "embed", "hr", "img", "input", "link", "meta", "source", "track", "wbr"}


class _Structure(HTMLParser):
    """Every element closed in order; per ``<figure>``, its pictures and captions; pictures and
    captions outside a figure; figures inside a figure; tables and the box each sits in."""

    def __init__(self):
        super().__init__()
        self.stack: list[list] = []
        self.errors: list[str] = []
        self.figures: list[dict] = []
        self.tables: list[str | None] = []

    def _figure(self):
        return next((f for f in reversed(self.stack) if f[0] == "figure"), None)

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        fig = self._figure()
        if tag in ("img", "figcaption"):
            if fig is None:
                self.errors.append(f"<{tag}> outside a figure")
            else:
                fig[1][tag] += 1
        if tag == "figure" and fig is not None:
            self.errors.append("<figure> inside a figure")
        if tag == "table":
            self.tables.append(self.stack[-1][2].get("class") if self.stack else None)
        if tag not in _VOID:
            self.stack.append([tag, {"img": 0, "figcaption": 0}, a])

    def handle_startendtag(self, tag, attrs):
        self.handle_starttag(tag, attrs)
        if tag not in _VOID:
            self.handle_endtag(tag)

    def handle_endtag(self, tag):
        if tag in _VOID:
            return
        if not self.stack or self.stack[-1][0] != tag:
            self.errors.append(f"</{tag}> closes <{self.stack[-1][0] if self.stack else 'nothing'}>")
            return
        t, counts, _ = self.stack.pop()
        if t == "figure":
            self.figures.append(counts)


def figure_structure(html: str) -> _Structure:
    """Parse ``html`` (the stdlib's parser) and return what it found (see :class:`_Structure`)."""
    p = _Structure()
    p.feed(html)
    p.close()
    if p.stack:
        p.errors.append(f"never closed: {[t for t, _, _ in p.stack]}")
    return p


def assert_valid_figures_and_tables(html: str) -> None:
    s = figure_structure(html)
    assert s.errors == []
    assert s.figures and all(f == {"img": 1, "figcaption": 1} for f in s.figures), s.figures
    assert s.tables and set(s.tables) == {"table-wrap"}, s.tables


def test_the_structure_check_sees_a_nested_figure_and_a_bare_table():
    bad = figure_structure(
        "<figure><img src='a'><figcaption>x<figure><img src='b'></figure></figcaption></figure>"
        "<img src='c'><div><table></table></div><p></div>"
    )
    assert "<figure> inside a figure" in bad.errors
    assert "<img> outside a figure" in bad.errors
    assert any(e.startswith("</div> closes <p>") for e in bad.errors)
    assert bad.tables == [None]
    with pytest.raises(AssertionError):
        assert_valid_figures_and_tables(
            "<figure><img src='a'></figure><div class='table-wrap'><table></table></div>"
        )


def test_html_gives_each_picture_its_own_figure_and_caption(tmp_path):
    """Two pictures in a row, each with a caption, then a picture followed by the next part's
    bold heading (which must stay a paragraph): the report's §7 and §8 had them swallowed."""
    md = "\n".join(
        [
            "## Part",
            "",
            "![one](a.png)",
            "",
            "Caption of one.",
            "",
            "![two](b.png)",
            "",
            "Caption of two, with a [link](b.png).",
            "",
            "| x | y |",
            "|---|---|",
            "| 1 | 2 |",
        ]
    )
    html = report.html_report(md, tmp_path)
    assert_valid_figures_and_tables(html)
    caps = re.findall(r"<figcaption>(.*?)</figcaption>", html, re.S)
    assert caps == ["Caption of one.", 'Caption of two, with a <a href="b.png">link</a>.']
    md2 = "![one](a.png)\n\n![two](b.png)\n\n**next part** (row = parent)\n"
    html2 = report.html_report(md2, tmp_path)
    s = figure_structure(html2)
    assert s.errors == [] and [f["img"] for f in s.figures] == [1, 1]
    assert "<figcaption><strong>next part" in html2  # the paragraph after the last picture
    assert html2.count("<figcaption>") == 1


def test_css_keeps_the_page_from_scrolling_sideways():
    css = report._CSS
    assert re.search(r"\.table-wrap \{[^}]*overflow-x: auto", css)
    assert re.search(r"figure img \{[^}]*max-width: 100%", css)
    # only the verdict cells refuse to wrap (the rest wrap to fit the column)
    assert re.findall(r"([^{}\n]+)\{[^}]*white-space: nowrap", css) == ["td.ok, td.bad "]


# --------------------------------------------------------------------------- the answer
def _results() -> dict:
    """Hand-made results: parent G3 at t_d = 3 s, children G1 and G4 (eq. 23, both failing on
    thrust, trustable with the limits ignored, as the paper says), G3 → G2 (Fig. 11) trustable."""
    lim = "the child commands CT below its lower limit, by 0.02 at t = 3.1 s"

    def cand(verified, reason, verdict, ttt):
        return {
            "ttt": ttt,
            "sstt": False,
            "verified": verified,
            "reason": reason,
            "criterion": "TTT",
            "verification": {
                "verdict": verdict,
                "x_dp": [21.0, 0.0, 0.0, 0.0],
                "inputs_within_limits": verdict != "input_limit",
                "worst_input": "CT" if verdict == "input_limit" else None,
            },
        }

    return {
        "eq23": {
            "t_d": 3.0,
            "parent": "G3",
            "children": ["G1", "G4"],
            "verified": {"G1": False, "G4": False},
            "reasons": {"G1": lim, "G4": lim},
            "candidates": {
                "G1": cand(False, lim, "input_limit", True),
                "G4": cand(False, lim, "input_limit", True),
            },
            "verified_by_policy": {
                "ignore": {n: {"verified": True, "reason": "trustable"} for n in ("G1", "G4")},
                "check": {n: {"verified": False, "reason": lim} for n in ("G1", "G4")},
            },
            "input_policy": "check",
        },
        "fig11": {
            "parent": "G3",
            "child": "G2",
            "t_d": 3.0,
            "verified": True,
            "reason": "trustable",
            "verdict": "trustable",
            "ttt": False,
        },
        "table1": {"G3": {"state": [21.1, 0.0, 0.0, 0.0]}},
        "paper": {"eq23": {"parent": "G3", "verified": {"G1": True, "G4": True}}},
        "setup": {
            "x0": [21.021, 0.0, 0.0, 0.0],
            "input_limits": {"CT": [0.0, None], "delta_e": [-0.35, 0.35]},
            "converge_tol": 1e-4,
            "input_policy": "check",
            "horizon": 30.0,
        },
        "sweep": {
            "confusion": {"tp": 12, "fp": 8, "fn": 4, "tn": 16},
            "summary": {"n_samples": 5, "n_t_d": 2, "n_pairs": 4},
        },
    }


def _bullet(lines: list[str], start: str) -> str:
    hits = [x for x in lines if x.startswith(start)]
    assert len(hits) == 1, (start, lines)
    return hits[0]


def test_answer_names_each_switch_by_its_verdict_and_says_why_not():
    lines = an.answer_lines(_results(), lambda a: 7)
    assert lines[0].startswith(
        "**In short:** at t_d = 3 s, G3 → G2 is trustable; G3 → G1 and G3 → G4 are not (input limit)."
    )
    assert _bullet(lines, "- **Trustable:**") == "- **Trustable:** G3 → G2."
    why = [x.strip() for x in lines if x.startswith("    - ")]
    lim = "the child commands CT below its lower limit, by 0.02 at t = 3.1 s"
    assert why == [f"- G3 → {n}: input limit: {lim}." for n in ("G1", "G4")]
    assert "with the input limits enforced (C_T ≥ 0, |δe| ≤ 0.35 rad)" in " ".join(lines)
    paper = _bullet(lines, "- The paper reports")
    assert "G3 → G1 and G3 → G4 trustable" in paper and "but not once C_T ≥ 0 is enforced" in paper
    crit = _bullet(lines, "- The paper's criterion at t_d (TTT, eq. 19)")
    assert "trustable for G3 → G1 and G3 → G4 and not trustable for G3 → G2" in crit
    assert crit.endswith("it is right about none of these 3 switches.")


def test_answer_words_follow_the_verdicts():
    """Flip the results and the words flip: the sentences are computed, not written."""
    r = _results()
    r["eq23"]["verified"]["G4"] = True
    r["eq23"]["candidates"]["G4"]["verification"].update(verdict="trustable", inputs_within_limits=True)
    r["eq23"]["reasons"]["G4"] = "trustable"
    r["fig11"].update(verified=False, verdict="not_hurwitz", reason="A_G(x) was not Hurwitz along the way")
    lines = an.answer_lines(r)
    assert _bullet(lines, "- **Trustable:**") == "- **Trustable:** G3 → G4."
    why = [x.strip() for x in lines if x.startswith("    - ")]
    assert why[-1] == "- G3 → G2: not hurwitz: A_G(x) was not Hurwitz along the way."
    assert "(input limit, not hurwitz)" in lines[0]
    assert "Here too for G3 → G4." in _bullet(lines, "- The paper reports")
    crit = _bullet(lines, "- The paper's criterion")
    assert crit.endswith("it is right about 2 of these 3 switches.")  # G3 → G4 and G3 → G2
    # a run whose parent is not the paper's compares no switch with the paper's
    r2 = copy.deepcopy(r)
    r2["paper"]["eq23"]["parent"] = "G1"
    assert "they are not the same switches" in _bullet(an.answer_lines(r2), "- The paper's switches")
    # every switch trustable, or none
    r3 = copy.deepcopy(_results())
    for c in r3["eq23"]["candidates"].values():
        c["verification"]["verdict"] = "diverged"
    r3["fig11"].update(verified=False, verdict="diverged", reason="the child diverged")
    assert an.answer_lines(r3)[0].startswith("**In short:** no switch flown at t_d = 3 s is trustable")
    assert "(diverged)" in an.answer_lines(r3)[0]


def test_answer_reads_the_one_confusion_definition():
    r = _results()
    rates = an.criterion_rates(r["sweep"])
    c = r["sweep"]["confusion"]
    pred = [True] * c["tp"] + [True] * c["fp"] + [False] * c["fn"] + [False] * c["tn"]
    ver = [True] * c["tp"] + [False] * c["fp"] + [True] * c["fn"] + [False] * c["tn"]
    ref = confusion(pred, ver)
    assert {k: rates[k] for k in ref} == ref
    assert (rates["precision"], rates["recall"]) == (0.6, 0.75)  # 12 / 20, 12 / 16
    assert rates["base"] == pytest.approx(16 / 40) and rates["n"] == 40
    tm = _bullet(an.answer_lines(r, lambda a: 7), "- Over the trust map")
    assert tm.startswith(
        "- Over the trust map's 40 switches (§7; 5 initial conditions × 2 decision times × 4"
    )
    assert "right 60.0 % of the time (precision 0.60)" in tm and "it finds 75.0 % (recall 0.75)" in tm
    assert tm.endswith(
        "40.0 % of these switches are trustable, so its yes is right more often than a random yes would be."
    )
    assert "precision 0.60 and recall 0.75" in an.answer_lines(r)[0]
    # the same numbers in §7
    sweep = "\n".join(report._sweep(r))
    assert "trustable): 60.0 %" in sweep and "finds): 75.0 %" in sweep
    # no trust map: said so, no numbers
    r["sweep"] = None
    lines = an.answer_lines(r)
    assert "This run computed no trust map" in _bullet(lines, "- This run")
    assert "precision" not in lines[0]


def test_answer_comes_first_with_its_picture(tmp_path):
    r = _results()
    fig = an.answer_figure(r)
    # the grid: one parent row, the children in name order, each name in its FCM's colour
    ax = fig.axes[0]
    assert [t.get_text() for t in ax.get_xticklabels()] == ["→ G1", "→ G2", "→ G4"]
    assert [matplotlib.colors.to_hex(t.get_color()) for t in ax.get_xticklabels()] == [
        an_colour(n) for n in ("G1", "G2", "G4")
    ]
    words = [t.get_text() for t in ax.texts]
    assert words.count("input limit") == 2 and words.count("trustable") == 1
    assert len(fig.axes) == 2  # and the trust map's precision and recall
    bars = [p.get_width() for p in fig.axes[1].patches]
    assert bars == pytest.approx([0.6, 0.75])
    fig.savefig(tmp_path / "answer.png")
    matplotlib.pyplot.close(fig)
    r["answer_figure"] = "answer.png"
    md = "\n".join(report._answer(r))
    assert "![The answer" in md and md.index("**In short:**") < md.index("![The answer")
    # the outline: the answer first, then the checklist, both unnumbered
    names = [a for a, *_ in report.SECTIONS]
    assert names[:2] == ["answer", "checklist"]
    assert set(report.UNNUMBERED) == {"answer", "checklist"}


def an_colour(name: str) -> str:
    from trustuav.analysis.figures import fcm_colour

    return fcm_colour(name)


# --------------------------------------------------------------------------- one colour per FCM
def test_g3_has_one_colour_in_the_report_and_on_a_mission_page():
    from trustuav.analysis import figures
    from trustuav.supervisor.report import controls_figure, flight_path_figure

    t = np.linspace(0.0, 10.0, 50)
    monitors = {
        n: SimpleNamespace(time=t, sigma_max=np.exp(-t) * (k + 1)) for k, n in enumerate(["G1", "G3", "G4"])
    }
    fig = figures.sigma_plot(monitors, title="Fig. 7 (G1 black, G3 blue, G4 red)")
    report_colour = {
        ln.get_label(): matplotlib.colors.to_hex(ln.get_color()) for ln in fig.axes[0].get_lines()
    }
    matplotlib.pyplot.close(fig)

    class _Fcms(dict):  # the mission's FCMs: by name, with the input limits
        u_lower = np.array([0.0, -0.35])
        u_upper = np.array([np.inf, 0.35])

    n = 40
    fcms = _Fcms(
        G2=SimpleNamespace(mode="ascent", gamma=0.0125), G3=SimpleNamespace(mode="descent", gamma=-0.0065)
    )
    result = SimpleNamespace(
        mission=SimpleNamespace(name="m", fcms=fcms),
        active=["G2"] * (n // 2) + ["G3"] * (n // 2),
        position=np.column_stack([np.linspace(0, 100, n), np.linspace(100, 101, n)]),
        time=np.linspace(0, 4, n),
        commands=np.column_stack([np.full(n, 0.016), np.zeros(n)]),
        events=[],
    )
    page = {}
    for make in (flight_path_figure, controls_figure):
        fig = make(result)
        for ax in fig.axes:
            for ln in ax.get_lines():
                lab = ln.get_label().split(" ")[0]
                if lab in fcms:
                    page.setdefault(lab, set()).add(matplotlib.colors.to_hex(ln.get_color()))
        matplotlib.pyplot.close(fig)
    assert report_colour["G3"] == page["G3"].pop() == figures.fcm_colour("G3") == "#1f77b4"
    assert page["G2"] == {figures.fcm_colour("G2")}
    assert figures.colour_name("G3") == "blue"


def test_every_fcm_name_has_its_own_colour():
    from trustuav.analysis.figures import colour_name, fcm_colour

    paper = ["G1", "G2", "G3", "G4"]
    text = (resources.files("trustuav") / "data" / "fcm-library.toml").read_text(encoding="utf-8")
    library = list(tomllib.loads(text)["controllers"])
    assert len(library) >= 5
    colours = [fcm_colour(n) for n in paper + library]
    assert len(set(colours)) == len(colours)
    assert [fcm_colour(n) for n in paper] == [fcm_colour(n) for n in paper]  # from the name alone
    assert [colour_name(n) for n in paper] == ["black", "green", "blue", "red"]
    assert all(re.fullmatch(r"#[0-9a-f]{6}", c) for c in colours)
