"""The interactive trust explorer (``explorer.html``, docs/sweeps.md#the-explorer): its embedded
data against the dataset, its bound, the report's pages, and what a headless Chromium draws at
1400 and 420 px wide (skipped only where no Chromium is installed)."""

from __future__ import annotations

import html
import json
import re
import shutil
import subprocess
from html.parser import HTMLParser
from pathlib import Path

import numpy as np
import pytest

from test_sweep import TINY
from trustuav.engine._status import Verdict
from trustuav.errors import TrustUAVError
from trustuav.sweep import explorer_html, report, run_sweep, summarize
from trustuav.sweep.explorer import VERDICT_COLOURS, explorer_data
from trustuav.sweep.reporting import confusion


@pytest.fixture(scope="module")
def ds(tmp_path_factory):
    """The tiny sweep of tests/test_sweep.py (6 x0 × 2 t_d × 12 pairs, the same compiled chunk)."""
    folder = tmp_path_factory.mktemp("explorer")
    cfg = folder / "sweep.toml"
    cfg.write_text(TINY, encoding="utf-8")
    return run_sweep(cfg, folder / "tiny.nc", progress=False).dataset()


def _embedded(page: str) -> dict:
    m = re.search(r'<script type="application/json" id="trust-data">(.*?)</script>', page, re.S)
    assert m, "no embedded data"
    return json.loads(m.group(1))


def _pick(ds) -> tuple[int, int]:
    """The (pair, t_d) with the most distinct verdicts (then the most disagreements)."""
    v, q, tr = ds["verdict"].values, ds["qualifies"].values, ds["trustable"].values
    score = {
        (k, t): (len(set(v[:, t, k].tolist())), int(np.sum(q[:, t, k] != tr[:, t, k])))
        for k in range(ds.sizes["pair"])
        for t in range(ds.sizes["t_d"])
    }
    return max(score, key=score.get)


# --------------------------------------------------------------------------- the data
def test_embedded_data_round_trip_and_equal_the_dataset(ds):
    page = explorer_html(ds)
    data = _embedded(page)
    assert data == json.loads(json.dumps(explorer_data(ds)))  # the page holds exactly the data
    S = ds.sizes["sample"]
    assert data["kept"] == list(range(S)) and not data["subsampled"]
    assert data["t_d"] == ds["t_d"].values.tolist()
    assert [p["label"] for p in data["pairs"]] == ds["pair"].values.tolist()
    assert {v["key"]: v["colour"] for v in data["verdicts"]} == {e.key: c for e, c in VERDICT_COLOURS.items()}
    np.testing.assert_allclose(data["x0"], ds["x0"].values, rtol=1e-8)
    total = dict.fromkeys(("tp", "fp", "fn", "tn"), 0)
    for k in range(ds.sizes["pair"]):
        for t in range(ds.sizes["t_d"]):
            cell = data["cells"][k][t]
            verdict = ds["verdict"].values[:, t, k]
            assert [int(c) for c in cell["v"]] == verdict.tolist()
            assert [c == "1" for c in cell["q"]] == ds["qualifies"].values[:, t, k].tolist()
            assert [c == "1" for c in cell["s"]] == ds["sstt_applies"].values[:, t, k].tolist()
            for key, var in (("sp", "sigma_parent"), ("sc", "sigma_child")):
                got = np.array([np.nan if x is None else x for x in cell[key]])
                np.testing.assert_allclose(got, ds[var].values[:, t, k], rtol=1e-4, equal_nan=True)
            reached = verdict != Verdict.PARENT_NOT_REACHED
            want = confusion(ds["qualifies"].values[reached, t, k], ds["trustable"].values[reached, t, k])
            assert cell["confusion"] == want
            for c in total:
                total[c] += want[c]
            for r in cell["reps"]:
                s = r["sample"]
                assert r["verdict"] == verdict[s] and r["predicted"] == bool(ds["qualifies"].values[s, t, k])
                assert r["x0"] == pytest.approx(ds["x0"].values[s].tolist(), rel=1e-9)
            assert 1 <= len(cell["reps"]) <= 8
            assert len({r["verdict"] for r in cell["reps"]}) == len(set(verdict.tolist()))
    # the per-cell matrices add up to the report's
    assert total == {c: summarize(ds)["confusion"][c] for c in total}
    # offline: no external resource
    assert not re.search(r"""<(script|link|img)[^>]+(src|href)=["']?https?:""", page)
    assert "<link" not in page and "@import" not in page


def test_embedded_data_are_bounded(ds):
    T, P = ds.sizes["t_d"], ds.sizes["pair"]
    data = explorer_data(ds, max_cells=3 * T * P)
    assert data["subsampled"] and len(data["kept"]) == len(data["x0"]) == 3
    assert all(len(c["v"]) == 3 for row in data["cells"] for c in row)
    # the confusion matrix still counts every sample
    assert data["cells"][0][0]["confusion"] == explorer_data(ds)["cells"][0][0]["confusion"]
    page = explorer_html(ds, max_cells=3 * T * P)
    assert 'id="subsampled"' in page and "random subsample of 3" in page
    assert len(explorer_data(ds, max_samples=2)["kept"]) == 2
    with pytest.raises(TrustUAVError, match="more than the 10 cells"):
        explorer_data(ds, max_cells=10)


def test_report_writes_the_explorer_and_an_index(ds, tmp_path):
    summ = report(ds, tmp_path / "rep")
    rep = tmp_path / "rep"
    assert summ["pages"] == ["explorer.html", "index.html"]
    assert _embedded((rep / "explorer.html").read_text(encoding="utf-8")) == json.loads(
        json.dumps(explorer_data(ds))
    )
    index = (rep / "index.html").read_text(encoding="utf-8")
    for name in [*summ["figures"], "explorer.html", "summary.json"]:
        assert f'href="{name}"' in index, name
    with pytest.raises(TrustUAVError, match="exists"):
        report(ds, rep)


def test_the_paper_report_links_the_explorer():
    from trustuav.paper.report import _sweep

    base = {"confusion": {"tp": 1, "fp": 0, "fn": 0, "tn": 1}}
    assert not any("explorer" in line for line in _sweep({"sweep": base}))
    lines = _sweep({"sweep": {**base, "explorer": "sweep/explorer.html"}})
    assert any("[Interactive trust explorer](sweep/explorer.html)" in line for line in lines)


# --------------------------------------------------------------------------- in a browser
BROWSER = shutil.which("chromium") or shutil.which("chromium-browser") or shutil.which("google-chrome")


class _Dom(HTMLParser):
    """Every element with its attributes and the id of the <svg> / <table> it lies in."""

    def __init__(self):
        super().__init__()
        self.elements: list[tuple[str, dict, str | None]] = []
        self.stack: list[str | None] = []
        self.text: dict[str, str] = {}
        self._open: list[tuple[str, str]] = []

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        where = self.stack[-1] if self.stack else None
        self.elements.append((tag, a, where))
        if tag in ("svg", "table"):
            self.stack.append(a.get("id"))
        if a.get("id"):
            self._open.append((tag, a["id"]))
            self.text.setdefault(a["id"], "")

    def handle_endtag(self, tag):
        if tag in ("svg", "table") and self.stack:
            self.stack.pop()
        if self._open and self._open[-1][0] == tag:
            self._open.pop()

    def handle_data(self, data):
        for _, i in self._open:
            self.text[i] += data

    def find(self, tag=None, within=None, **attrs):
        return [
            a
            for t, a, w in self.elements
            if (tag is None or t == tag)
            and (within is None or w == within)
            and all(a.get(k.replace("_", "-")) == v for k, v in attrs.items())
        ]


def _render(page: Path, width: int, fragment: str, tmp: Path) -> tuple[dict, _Dom]:
    """Load ``page#fragment`` in an iframe ``width`` CSS px wide (headless Chromium's window is
    at least 500 px wide, an iframe is the viewport asked for) and return the page's <body>
    attributes and its DOM as the script left it."""
    wrap = page.parent / f"wrap-{width}.html"
    wrap.write_text(
        "<!DOCTYPE html><html><body style='margin:0'>"
        f"<iframe id='f' src='{page.name}#{fragment}' style='width:{width}px;height:900px;border:0'></iframe>"
        "<pre id='inner'></pre><script>document.getElementById('f').addEventListener('load', function () {"
        "var d = this.contentDocument; document.getElementById('inner').textContent = "
        "d ? d.documentElement.outerHTML : 'NO ACCESS'; });</script></body></html>",
        encoding="utf-8",
    )
    cmd = [
        BROWSER,
        "--headless",
        "--disable-gpu",
        "--no-sandbox",
        "--allow-file-access-from-files",
        f"--user-data-dir={tmp / f'profile-{width}'}",
        f"--window-size={width + 100},900",
        "--virtual-time-budget=5000",
        "--dump-dom",
        wrap.as_uri(),
    ]
    res = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    m = re.search(r'<pre id="inner">(.*?)</pre>', res.stdout, re.S)
    assert m and "NO ACCESS" not in m.group(1), res.stderr[-2000:]
    inner = html.unescape(m.group(1))
    dom = _Dom()
    dom.feed(inner)
    body = dom.find("body")
    assert body, inner[:500]
    return body[0], dom


@pytest.mark.skipif(BROWSER is None, reason="no Chromium installed (apt-get install chromium)")
@pytest.mark.parametrize("width", [1400, 420])
def test_explorer_in_a_browser(ds, tmp_path, width):
    k, t = _pick(ds)
    pair = str(ds["pair"].values[k])
    parent, child = str(ds["parent"].values[k]), str(ds["child"].values[k])
    td = float(ds["t_d"].values[t])
    page = tmp_path / "explorer.html"
    page.write_text(explorer_html(ds), encoding="utf-8")
    body, dom = _render(page, width, f"parent={parent}&child={child}&td={td:g}", tmp_path)

    assert body.get("data-rendered") == "1", body
    assert body["data-pair"] == pair and float(body["data-td"]) == td
    # the selectors show the selection
    sel = {a["id"]: a for a in dom.find("select")}
    assert set(sel) >= {"sel-parent", "sel-child", "sel-td", "sel-x", "sel-y"}
    assert dom.text["selection"].startswith(f"{parent} → {child} at t_d = {td:g} s: {ds.sizes['sample']} of")

    verdict = ds["verdict"].values[:, t, k]
    qual = ds["qualifies"].values[:, t, k]
    applies = ds["sstt_applies"].values[:, t, k]
    trust = ds["trustable"].values[:, t, k]
    S = ds.sizes["sample"]
    # verified panel: one circle per sample, coloured by its verdict
    pts = dom.find("circle", within="plot-verified", **{"class": "pt"})
    assert len(pts) == S == int(body["data-shown"])
    for e in Verdict:
        n = sum(p["fill"] == VERDICT_COLOURS[e] for p in pts)
        assert n == int(np.sum(verdict == e)), e.key
    # prediction panel: green where the criterion says yes, a square where SSTT applied,
    # outlined where the verification disagrees
    pred = [a for tag, a, w in dom.elements if w == "plot-predicted" and a.get("class", "").startswith("pt")]
    assert len(pred) == S
    assert sum(a["data-predicted"] == "1" for a in pred) == int(qual.sum())
    assert sum(a["fill"] == VERDICT_COLOURS[Verdict.TRUSTABLE] for a in pred) == int(qual.sum())
    assert len(dom.find("rect", within="plot-predicted", **{"class": "pt"})) + len(
        dom.find("rect", within="plot-predicted", **{"class": "pt wrong"})
    ) == int(applies.sum())
    reached = verdict != Verdict.PARENT_NOT_REACHED
    assert sum("wrong" in a["class"] for a in pred) == int(np.sum((qual != trust) & reached))
    # σ panel: every sample with both σ
    both = np.isfinite(ds["sigma_parent"].values[:, t, k]) & np.isfinite(ds["sigma_child"].values[:, t, k])
    assert len(dom.find("circle", within="plot-sigma", **{"class": "pt"})) == int(both.sum())
    # the confusion matrix: the Python counts
    want = confusion(qual[reached], trust[reached])
    for c in ("tp", "fp", "fn", "tn"):
        assert dom.text[f"cm-{c}"].strip() == str(want[c]), c
    stats = dom.text["cm-stats"]
    if want["precision"] is not None:
        assert f"precision {100 * want['precision']:.1f} %" in stats
    if want["recall"] is not None:
        assert f"recall {100 * want['recall']:.1f} %" in stats
    # the representative switches: one row each, each the dataset's sample
    rows = dom.find("tr", within="reps")
    reps = explorer_data(ds)["cells"][k][t]["reps"]
    assert [int(r["data-sample"]) for r in rows if "data-sample" in r] == [r["sample"] for r in reps]
    # nothing wider than the viewport (wide tables scroll inside their box)
    vw = int(body["data-viewport"])
    assert vw <= width
    assert int(body["data-overflow"]) == 0, body.get("data-overflow-first")
    assert int(body["data-widest"]) <= vw and int(body["data-scroll-width"]) <= vw
