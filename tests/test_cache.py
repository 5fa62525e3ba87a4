"""The cache directory: one key rule (versions and source), reuse across processes, the
registry (``trustuav cache info`` / ``clear``), and a failed export that says so."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
import warnings

import numpy as np
import pytest

from trustuav.cli import app
from trustuav.engine import _cache

SCRIPT = textwrap.dedent(
    """
    import sys
    import warnings

    import numpy as np

    from trustuav.engine import _aot

    jax = _aot.jax


    def scaled_sine(x, y):
        return jax.numpy.sin(x) * y


    k = _aot.kernel(scaled_sine, "test_scaled_sine")
    if sys.argv[1] == "second":  # this process must load the stored program, not export one
        def refuse(*a, **kw):
            raise AssertionError("exported again")

        jax.export.export = refuse
    with warnings.catch_warnings():
        warnings.simplefilter("error", _aot.CacheWarning)
        r = k(np.arange(3.0), 2.0)
    print(repr(float(np.asarray(r).sum())))
    for p in k.stored():
        print(p)
    """
)


def _run(script, cache, which):
    env = dict(os.environ, TRUSTUAV_CACHE_DIR=str(cache))
    res = subprocess.run(
        [sys.executable, str(script), which], env=env, capture_output=True, text=True, timeout=120
    )
    assert res.returncode == 0, res.stderr[-2000:]
    total, *stored = res.stdout.split()
    return float(total), stored


def test_a_second_process_loads_the_stored_program(tmp_path):
    script = tmp_path / "kern.py"
    script.write_text(SCRIPT, encoding="utf-8")
    cache = tmp_path / "cache"
    total, stored = _run(script, cache, "first")
    assert total == pytest.approx(2 * np.sin(np.arange(3.0)).sum())
    assert len(stored) == 1 and stored[0].startswith(str(cache / "aot" / "test_scaled_sine-"))
    before = os.stat(stored[0])
    total2, stored2 = _run(script, cache, "second")
    after = os.stat(stored[0])
    assert total2 == total and stored2 == stored
    assert (after.st_ino, after.st_mtime_ns) == (before.st_ino, before.st_mtime_ns)  # not rewritten


def test_the_key_holds_the_versions_and_the_source(monkeypatch, tmp_path):
    from trustuav.engine import _aot

    jax = _aot.jax
    monkeypatch.setenv("TRUSTUAV_CACHE_DIR", str(tmp_path))
    src = tmp_path / "code.py"
    src.write_text("a = 1\n", encoding="utf-8")
    _, tree = jax.tree.flatten((np.zeros(3),))
    key = ((), tree, (((3,), np.dtype(np.float64)),), (True,))
    path = _aot._stored_path("k", key, str(src))
    k0 = _cache.cache_key(src, extra="x")
    assert set(_cache.versions()) == {"jax", "jaxlib", "diffrax", "equinox", "optimistix", "numpy", "scipy"}

    other = dict(_cache.versions(), diffrax="0.0.1")
    monkeypatch.setattr(_cache, "versions", lambda: other)
    assert _cache.cache_key(src, extra="x") != k0
    assert _aot._stored_path("k", key, str(src)) != path
    monkeypatch.undo()
    monkeypatch.setenv("TRUSTUAV_CACHE_DIR", str(tmp_path))
    assert _aot._stored_path("k", key, str(src)) == path

    edited = tmp_path / "edited.py"  # other code computing the entry (a process reads each once)
    edited.write_text("a = 2\n", encoding="utf-8")
    assert _cache.cache_key(edited, extra="x") != k0
    assert _aot._stored_path("k", key, str(edited)) != path
    assert _cache.cache_key(src, extra="y") != k0  # and other inputs


def test_reproduce_keys_follow_the_code_that_computes_them():
    names = {"/".join(p.parts[-2:]) for p in _cache.module_files("trustuav.sweep")}
    assert {"sweep/run.py", "sweep/_kernel.py", "analysis/trust.py", "engine/_kernel.py"} <= names
    names = {"/".join(p.parts[-2:]) for p in _cache.module_files("trustuav.synthesis.library")}
    assert {"synthesis/library.py", "engine/_verify.py", "controllers/controller.py"} <= names
    assert not any(n.startswith("cli/") for n in names)


def test_cache_info_lists_and_clear_removes(monkeypatch, tmp_path, runner):
    monkeypatch.setenv("TRUSTUAV_CACHE_DIR", str(tmp_path))
    files = {
        "aot/flight_batch-0123.exported": 100,
        "aot/flight_batch-4567.exported": 50,
        "aot/child_batch-89ab.exported": 10,
        "jit_abs-ffff-cache": 30,
        "jit_abs-ffff-atime": 8,
        "results/trust-paper-1234.json": 20,
        "sweeps/paper-1234.nc": 40,
    }
    for name, size in files.items():
        (tmp_path / name).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / name).write_bytes(b"x" * size)
    (tmp_path / "notes.txt").write_text("not the cache's", encoding="utf-8")

    res = runner.invoke(app, ["cache", "info", "--json"])
    assert res.exit_code == 0, res.output
    r = json.loads(res.stdout)
    assert r["dir"] == str(tmp_path) and r["enabled"]
    s = r["sections"]
    assert (s["aot"]["files"], s["aot"]["bytes"]) == (3, 160)
    assert s["aot"]["kernels"] == {"child_batch": 1, "flight_batch": 2}
    assert (s["jax"]["files"], s["jax"]["bytes"]) == (2, 38)
    assert (s["results"]["files"], s["sweeps"]["files"]) == (1, 1)
    assert (r["files"], r["bytes"]) == (7, sum(files.values()))
    assert r["versions"]["jax"] == _cache.versions()["jax"]

    res = runner.invoke(app, ["cache", "info"])
    assert res.exit_code == 0 and "flight_batch (2)" in res.stdout

    res = runner.invoke(app, ["cache", "clear", "--json"])
    assert res.exit_code == 0, res.output
    r = json.loads(res.stdout)
    assert (r["files"], r["bytes"]) == (7, sum(files.values()))
    assert not any((tmp_path / name).exists() for name in files)
    assert (tmp_path / "notes.txt").is_file()  # only the cache's own files go
    assert json.loads(runner.invoke(app, ["cache", "info", "--json"]).stdout)["files"] == 0


def test_cache_help_imports_no_jax():
    code = (
        "import sys; from trustuav.cli import app\n"
        "try: app(['cache', '--help'])\nexcept SystemExit: pass\n"
        "assert 'jax' not in sys.modules"
    )
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert res.returncode == 0, res.stderr[-2000:]
    assert "info" in res.stdout and "clear" in res.stdout


def test_a_failing_export_warns_once_and_runs_as_jit(monkeypatch, tmp_path):
    from trustuav.engine import _aot

    jax = _aot.jax
    monkeypatch.setenv("TRUSTUAV_CACHE_DIR", str(tmp_path))
    monkeypatch.setattr(_aot, "_WARNED", set())

    def refuse(*a, **kw):
        raise NotImplementedError("no export\nfor this")

    monkeypatch.setattr(jax.export, "export", refuse)
    k = _aot.kernel(lambda x: 2.0 * x, "test_unexportable")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        a = k(np.arange(3.0))
        b = k(np.arange(4.0))  # a second program of the same kernel: no second warning
    mine = [w for w in caught if issubclass(w.category, _aot.CacheWarning)]
    assert len(mine) == 1
    msg = str(mine[0].message)
    assert "'test_unexportable'" in msg and "NotImplementedError: no export for this" in msg
    assert "\n" not in msg
    np.testing.assert_allclose(np.asarray(a), 2.0 * np.arange(3.0))
    np.testing.assert_allclose(np.asarray(b), 2.0 * np.arange(4.0))
    assert k.stored() == [] and not (tmp_path / "aot").exists()
