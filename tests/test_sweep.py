"""Sweeps: the batched chunk kernel against the single-trajectory API, Dask, resuming, config
validation and the two commands (docs/sweeps.md).

Every sweep here has the same shapes (4 controllers, 12 pairs, 2 decision times, chunks of
4, 21 monitoring samples), so the chunk kernel compiles once for the whole file.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from numpy.testing import assert_allclose

from cli_helpers import fails, ok_json
from sweep_hooks import FailOnce
from trustuav.analysis.trust import choose_parent as trust_choose_parent
from trustuav.analysis.trust import transcription, verify_switch
from trustuav.engine._status import Verdict
from trustuav.sweep import choose_parent, parse_config, plan, run_sweep, sstt, summarize, ttt
from trustuav.sweep.config import SweepConfigError
from trustuav.sweep.criterion import qualifies, steady
from trustuav.sweep.run import SweepError

HORIZON = 10.0
TINY = f"""
t_d = [1.0, 3.0]
horizon = {HORIZON}
chunk_size = 4
samples_per_flight = 21
input_policy = "check"
[initial_conditions]
kind = "grid"
V = 21.021
alpha = {{start = -0.02, stop = 0.02, num = 3}}
theta = [0.0001]
q = [-0.1, 0.0001]
"""
# 6 initial conditions: two chunks, the second padded.


def _write(folder: Path, text: str, name: str = "sweep.toml") -> Path:
    p = folder / name
    p.write_text(text, encoding="utf-8")
    return p


@pytest.fixture(scope="module")
def folder(tmp_path_factory) -> Path:
    return tmp_path_factory.mktemp("sweep")


@pytest.fixture(scope="module")
def tiny(folder) -> Path:
    return _write(folder, TINY)


@pytest.fixture(scope="module")
def base(tiny, folder):
    """The tiny sweep, in-process."""
    res = run_sweep(tiny, folder / "base.nc", progress=False)
    assert res.complete and res.ran == res.n_chunks == 2
    assert not res.parts.exists()  # merged, then removed
    return res.dataset()


def _assert_same(a, b):
    """Same verdicts and codes, every number within 1e-12."""
    assert set(a.data_vars) == set(b.data_vars)
    for k in a.data_vars:
        x, y = a[k].values, b[k].values
        if x.dtype.kind == "f":
            assert_allclose(x, y, rtol=0, atol=1e-12, equal_nan=True, err_msg=k)
        else:
            assert np.array_equal(x, y), k
    assert a.attrs["config_hash"] == b.attrs["config_hash"]


# --------------------------------------------------------------------------- the result
def test_dataset_layout(base):
    assert dict(base.sizes) == {"sample": 6, "t_d": 2, "pair": 12, "controller": 4, "state": 4}
    assert base["pair"].values.tolist()[:3] == ["G1>G2", "G1>G3", "G1>G4"]
    assert base["parent"].values[3] == "G2" and base["child"].values[3] == "G1"
    assert base["t_d"].attrs["units"] == "s"
    assert base["verdict"].attrs["flag_meanings"].split()[:2] == ["trustable", "parent_not_reached"]
    assert "input_limit" in base["verdict"].attrs["flag_descriptions"]
    assert_allclose(base["x0"].values[:, 1], [-0.02, -0.02, 0.0, 0.0, 0.02, 0.02])
    # Every member of this set reaches t_d under every parent, and their verdicts are mixed.
    counts = np.bincount(base["verdict"].values.ravel(), minlength=6)
    assert counts[Verdict.PARENT_NOT_REACHED] == 0
    assert counts[Verdict.TRUSTABLE] > 0 and counts[Verdict.INPUT_LIMIT] > 0 and counts[Verdict.DIVERGED] > 0


def test_code_words_are_the_members_words(base):
    """The NetCDF flags, summary.json's verdict counts and the region legends read the members'
    words: a member added without words, or words kept in a table of their own, fail here."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from trustuav.engine._status import Status
    from trustuav.sweep.reporting import _fig_regions

    va, sa = base["verdict"].attrs, base["child_status"].attrs
    assert va["flag_values"].tolist() == [int(e) for e in Verdict]
    assert va["flag_meanings"].split() == [e.key for e in Verdict]
    assert va["flag_descriptions"].split("; ") == [f"{int(e)} {e.key}: {e.text}" for e in Verdict]
    assert sa["flag_meanings"].split() == [e.key for e in Status]
    assert sa["note"] == f"{Status.NOT_STARTED.key}: {Status.NOT_STARTED.text}"
    for counts in summarize(base)["pairs"].values():
        assert list(counts["verdicts"]) == [e.key for e in Verdict]
    fig = _fig_regions(base, "alpha", "q", 0, plt)
    try:
        labels = [t.get_text() for t in fig.legends[0].get_texts()]
    finally:
        plt.close(fig)
    assert labels[0].endswith(Verdict.TRUSTABLE.label)
    assert labels[2:] == [e.label for e in Verdict if e != Verdict.TRUSTABLE]


_REASON = {
    "did not reach": Verdict.PARENT_NOT_REACHED,
    "diverged": Verdict.DIVERGED,
    "did not converge": Verdict.NOT_CONVERGED,
    "not Hurwitz": Verdict.NOT_HURWITZ,
    "commands": Verdict.INPUT_LIMIT,
    "trustable": Verdict.TRUSTABLE,
}


def _code(v) -> int:
    return next(int(c) for key, c in _REASON.items() if key in v.reason)


@pytest.mark.parametrize("sample", [0, 5])
def test_matches_verify_switch(base, controllers, sample):
    """Each batched switch equals trustuav.verify_switch flown alone: the same verdict, and the
    same final distance (the sweep interpolates x_p(t_d) from the parent's one flight)."""
    x0 = base["x0"].values[sample]
    for ti, t_d in enumerate(base["t_d"].values):
        for k, pair in enumerate(base["pair"].values):
            d = base.isel(sample=sample, t_d=ti, pair=k)
            v = verify_switch(
                controllers[d.parent.item()], controllers[d.child.item()], x0, float(t_d), horizon=HORIZON
            )
            where = f"{pair} at t_d = {t_d}"
            assert int(d.verdict) == _code(v), where
            assert abs(float(d.final_distance) - v.final_distance) < 1e-8 * (1 + v.final_distance), where
            # The sweep monitors 21 samples, verify_switch every 0.01 s: the sampled maxima are
            # at most the finer ones (plus a little curvature), and close to them.
            assert float(d.max_real_eig) <= v.max_real_eig + 1e-3, where
            assert float(d.worst_violation) <= v.worst_input_violation + 1e-4, where
            if v.worst_input_violation > 0.01:
                assert float(d.worst_violation) > 0.8 * v.worst_input_violation, where


def test_matches_transcription(base, controllers):
    """σmax at t_d, the parent choice, TTT and SSTT equal trustuav.transcription's."""
    sample, ti = 2, 1
    x0 = base["x0"].values[sample]
    t_d = float(base["t_d"].values[ti])
    tr = transcription(controllers, x0, t_d, horizon=HORIZON)
    sig = base["sigma_max"].isel(sample=sample, t_d=ti)
    for name, s in tr.sigma_max.items():
        assert_allclose(float(sig.sel(controller=name)), s, rtol=1e-9)
    names = base["controller"].values.tolist()
    assert names[int(base["chosen_parent"].values[sample, ti])] == tr.parent
    assert_allclose(float(base["sigma_aux"].sel(controller=tr.parent)), tr.sigma_parent_aux, rtol=1e-12)
    for child, cand in tr.candidates.items():
        d = base.isel(sample=sample, t_d=ti).sel(pair=f"{tr.parent}>{child}")
        assert bool(d.ttt) == cand.ttt and bool(d.sstt) == cand.sstt
        assert ("SSTT" if bool(d.sstt_applies) else "TTT") == tr.criterion
        assert bool(d.qualifies) == cand.qualifies
        assert_allclose(float(d.parent_distance), tr.parent_distance, rtol=1e-6)
        assert bool(d.parent_is_choice)
        assert bool(d.trustable) == cand.verification.verified
        assert_allclose(float(d.sigma_child), cand.sigma_max, rtol=1e-9)


def test_criterion_arrays():
    sigma = np.array([[0.5, 0.1, np.nan], [np.nan, np.nan, np.nan], [0.2, 0.2, 0.3]])
    assert choose_parent(sigma).tolist() == [1, -1, 0]  # NaN ignored; none; first on a tie
    for row in sigma:  # the array form agrees with trust.choose_parent
        one = trust_choose_parent(dict(zip("abc", row)))
        assert (one is None and choose_parent(row) == -1) or "abc"[int(choose_parent(row))] == one
    assert qualifies([True, True], [False, False], steady([1e-3, 1e-5])).tolist() == [True, False]
    assert ttt([0.1, np.nan, 0.1], [0.5, 0.5, np.nan]).tolist() == [True, False, False]
    assert sstt(0.2, [0.1, 0.3]).tolist() == [False, True]


def test_chunk_program_is_kept_for_the_next_process(base):
    """The chunk program is an engine kernel: after a sweep its traced program is in the cache
    directory under its key, so a new process (a Dask worker, the next ``trustuav sweep``)
    loads it rather than tracing it."""
    from trustuav.engine import cache_dir
    from trustuav.sweep._kernel import _chunk

    assert _chunk.__name__ == "sweep_chunk"
    if cache_dir() is None:
        pytest.skip("the compilation cache is switched off")
    stored = _chunk.stored()  # the files of the programs this process used, by their keys
    assert stored and all(f.stat().st_size > 10_000 for f in stored)


# --------------------------------------------------------------------------- Dask, resuming
@pytest.mark.slow
def test_dask_cluster_with_a_dying_worker_equals_in_process(tiny, folder, base):
    """Two local worker processes; the first try of chunk 0 kills its worker, the first try of
    chunk 1 raises: both are retried, and the result equals the in-process one."""
    marks = folder / "marks"
    marks.mkdir()
    hook = FailOnce(marks, {0: "die", 1: "raise"})
    res = run_sweep(tiny, folder / "dask.nc", workers=2, progress=False, retries=2, hook=hook)
    assert res.complete and res.ran == 2
    assert sorted(p.name for p in marks.iterdir()) == ["failed-0", "failed-1"]
    _assert_same(res.dataset(), base)


def test_interrupted_sweep_resumes_and_equals(tiny, folder, base):
    out = folder / "resume.nc"
    first = run_sweep(tiny, out, progress=False, max_chunks=1)
    assert not first.complete and first.chunks_done == 1 and not out.exists()
    assert sorted(p.name for p in first.parts.iterdir()) == ["chunk-00000.npz", "sweep.json"]
    # A changed configuration is refused, not mixed in.
    other = _write(folder, TINY.replace("t_d = [1.0, 3.0]", "t_d = [1.0, 2.0]"), "other.toml")
    with pytest.raises(SweepError, match="holds the parts of a sweep with another configuration"):
        run_sweep(other, out, progress=False)
    again = run_sweep(tiny, out, progress=False)
    assert again.complete and again.ran == 1
    _assert_same(again.dataset(), base)
    with pytest.raises(SweepError, match="exists; choose another --out or pass --force"):
        run_sweep(tiny, out, progress=False)


@pytest.mark.slow
def test_ctrl_c_stops_a_cli_sweep_with_status_130_and_it_resumes_equal(folder):
    """Ctrl-C in ``trustuav sweep`` (a real SIGINT to a real process): exit status 130, the
    finished chunks kept and named, and the same command finishes the sweep, equal to one
    run straight through. (On the 10⁵ sweep, a Ctrl-C that reached the wait for the chunks in
    flight used to abort the process, status 134, about one time in three; that needs a chunk
    inside XLA at the time, which this tiny sweep's chunks, a few ms of XLA, seldom are.)"""
    import os
    import signal
    import subprocess
    import sys
    import time

    text = TINY.replace("theta = [0.0001]", "theta = [0.0001, 0.0002, 0.0003, 0.0004]")  # 6 chunks
    config = _write(folder, text, "ctrl-c.toml")
    out = folder / "ctrl-c.nc"
    code = (
        "import signal, sys, time\n"
        # as at a terminal: a test run started in the background inherits SIGINT ignored
        "signal.signal(signal.SIGINT, signal.default_int_handler)\n"
        "import trustuav.sweep.run as R\n"
        "run = R.chunk_task\n"
        "def slow(*a, **k):\n"
        "    r = run(*a, **k)\n"
        "    time.sleep(0.4)\n"
        "    return r\n"
        "R.chunk_task = slow\n"
        "from trustuav.cli import app\n"
        f"sys.argv = ['trustuav', 'sweep', {str(config)!r}, '--out', {str(out)!r}]\n"
        "app()\n"
    )
    proc = subprocess.Popen([sys.executable, "-c", code], stderr=subprocess.PIPE, text=True)
    parts = folder / "ctrl-c.nc.parts"
    deadline = time.monotonic() + 120
    while not any(parts.glob("chunk-*.npz")) and time.monotonic() < deadline and proc.poll() is None:
        time.sleep(0.05)
    os.kill(proc.pid, signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    assert f"interrupted; the finished chunks are in {parts}/: run the same command to resume" in err
    kept = len(list(parts.glob("chunk-*.npz")))
    assert 1 <= kept < 6 and not out.exists()
    again = run_sweep(config, out, progress=False)
    assert again.complete and again.ran == 6 - kept
    _assert_same(again.dataset(), run_sweep(config, folder / "ctrl-c-straight.nc", progress=False).dataset())


# --------------------------------------------------------------------------- validation
@pytest.mark.parametrize(
    ("text", "message"),
    [
        (
            TINY + "colour = 'red'\n",
            "key 'initial_conditions.colour' is not a known key (check its spelling)",
        ),
        ("speed = 3\n" + TINY, "key 'speed' is not a known key (check its spelling)"),
        (
            TINY.replace("num = 3", "num = 0"),
            "the initial-condition grid is empty: axis 'alpha' has no values",
        ),
        (TINY.replace("theta = [0.0001]", "theta = []"), "axis 'theta' has no values"),
        (
            'pairs = ["G3>G1", "G3>G9"]\n' + TINY,
            "pair 'G3>G9' names an unknown controller 'G9'; known: G1, G2, G3, G4",
        ),
        ('pairs = ["G3>G3"]\n' + TINY, "pair 'G3>G3' switches G3 to itself"),
        (TINY.replace("[1.0, 3.0]", "[1.0, 12.0]"), "t_d = 12 s is outside (0, horizon = 10 s]"),
        (TINY.replace("[1.0, 3.0]", "[0.0, 3.0]"), "t_d = 0 s is outside (0, horizon = 10 s]"),
        (TINY.replace("[1.0, 3.0]", '["1", 3.0]'), "key 't_d.0': Input should be a valid number"),
        (
            TINY.replace('kind = "grid"', 'kind = "sobol"'),
            "'initial_conditions.kind' must be 'grid', 'uniform' or 'normal'",
        ),
        (TINY.replace("V = 21.021", "V = 50.0"), "is outside the envelope"),
    ],
)
def test_bad_config_is_one_clear_error(text, message):
    with pytest.raises(SweepConfigError) as e:
        plan(parse_config(_toml(text)))
    assert message in str(e.value)
    assert "\n" not in str(e.value)


def _toml(text: str) -> dict:
    from trustuav._io import tomllib

    return tomllib.loads(text)


def test_bad_config_via_cli_before_any_work(runner, folder):
    cfg = _write(folder, TINY.replace("[1.0, 3.0]", "[1.0, 12.0]"), "bad.toml")
    msg = fails(runner, ["sweep", str(cfg), "--out", str(folder / "bad.nc")])
    assert msg.startswith("error: sweep config") and "t_d = 12 s is outside (0, horizon = 10 s]" in msg
    assert not (folder / "bad.nc").exists() and not (folder / "bad.nc.parts").exists()


def test_uniform_and_normal_samples_are_seeded():
    base = {"t_d": [1.0]}
    u = {"kind": "uniform", "lower": [21.0, -0.01, -0.01, -0.1], "upper": [21.1, 0.01, 0.01, 0.1], "count": 5}
    n = {
        "kind": "normal",
        "mean": [21.021, 0, 0, 0],
        "std": [0.05, 0.005, 0.005, 0.05],
        "count": 5,
        "seed": 3,
    }
    a = parse_config({**base, "initial_conditions": u}).initial_conditions.samples()
    b = parse_config({**base, "initial_conditions": u}).initial_conditions.samples()
    assert a.shape == (5, 4) and np.array_equal(a, b)
    assert np.all((a >= u["lower"]) & (a <= u["upper"]))
    c = parse_config({**base, "initial_conditions": n}).initial_conditions.samples()
    assert c.shape == (5, 4) and abs(c[:, 0].mean() - 21.021) < 0.1


# --------------------------------------------------------------------------- commands
@pytest.mark.slow
def test_cli_sweep_and_report(runner, tiny, folder, base):
    out = folder / "cli.nc"
    res = ok_json(runner, ["sweep", str(tiny), "--out", str(out), "--no-progress", "--json"])
    assert res["chunks"] == 2 and res["n_samples"] == 6 and res["t_d"] == [1.0, 3.0]
    frac = base["trustable"].mean("sample")
    assert_allclose(res["trustable_fraction"]["G3>G2"], frac.sel(pair="G3>G2").values)
    msg = fails(runner, ["sweep", str(tiny), "--out", str(out)])
    assert "exists; choose another --out or pass --force" in msg

    rep = folder / "report"
    summ = ok_json(runner, ["sweep-report", str(out), "--out", str(rep), "--json"])
    c = summ["confusion"]
    total = 6 * 2 * 12 - summ["excluded_parent_not_reached"]
    assert c["tp"] + c["fp"] + c["fn"] + c["tn"] == total
    qual = base["qualifies"].values
    tru = base["trustable"].values
    assert c["tp"] == int(np.sum(qual & tru)) and c["fn"] == int(np.sum(~qual & tru))
    assert summ["confusion_ttt"]["tp"] == int(np.sum(base["ttt"].values & tru))
    assert_allclose(c["precision"], c["tp"] / (c["tp"] + c["fp"]))
    assert_allclose(summ["pairs"]["G3>G2"]["trustable"], frac.sel(pair="G3>G2").values)
    assert json.loads((rep / "summary.json").read_text())["confusion"] == c
    for name in summ["figures"]:
        assert (rep / name).stat().st_size > 10_000, name
    assert {"trustable_fraction.png", "confusion.png", "regions_alpha_q_td1.png"} <= set(summ["figures"])
    msg = fails(runner, ["sweep-report", str(out), "--out", str(rep)])
    assert "exists; choose another --out or pass --force" in msg
    assert summarize(base)["confusion"] == c  # the Python API, from a Dataset
