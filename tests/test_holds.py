"""The shell holds on the new surfaces (issue 20, item 7): each class of bad input a user found
is one ``error:`` line naming the fix, exit status 2, before any computation or banner; every
size a user gives is bounded before it allocates; library files are checked wherever they
are loaded; a mission's output folder is replaced as a unit; failures, interrupts and kills
leave nothing a re-run would not use or remove.

No test here waits for a flight program to compile: a sweep's chunks are faked
(:mod:`fake_sweep`), and the checks under test run before any flight."""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path
from unittest import mock

import numpy as np
import pytest

from fake_sweep import no_flights
from trustuav._io import atomic_path, publish_dir, recover_dir, remove_stale, staging_dir
from trustuav.cli import app
from trustuav.controllers.files import library_path, load_controllers
from trustuav.errors import ArgumentError, ControllerFileError, OutputError, TrustUAVError
from trustuav.sweep.config import SweepConfigError, parse_config, plan
from trustuav.sweep.run import SweepError, run_sweep, scheduler_address

SRC = str(Path(__file__).resolve().parents[1] / "src")

SWEEP = """
t_d = [1.0, 3.0]
horizon = 10.0
chunk_size = 4
samples_per_flight = 5
pairs = ["G3>G1", "G3>G4"]
[initial_conditions]
kind = "grid"
V = 21.021
alpha = {start = -0.02, stop = 0.02, num = 3}
theta = [0.0001]
q = [-0.1, 0.0001]
"""
# 6 initial conditions: two chunks.


def _cfg(text: str = SWEEP, **keys) -> dict:
    from trustuav._io import tomllib

    raw = tomllib.loads(text)
    for k, v in keys.items():
        if k.startswith("ic_"):
            raw["initial_conditions"][k[3:]] = v
        else:
            raw[k] = v
    return raw


def one_error(runner, args, *, env=None) -> str:
    """Run a command that must fail: exit 2, nothing on stdout, one ``error:`` line on stderr
    and nothing else (no banner, no progress line: ``TRUSTUAV_PROGRESS_DELAY=0`` prints any
    phase at once). Returns the line."""
    res = runner.invoke(app, args, env={"TRUSTUAV_PROGRESS_DELAY": "0", **(env or {})})
    lines = [ln for ln in res.stderr.splitlines() if ln.strip()]
    assert res.exit_code == 2, (args, res.exit_code, res.stderr, res.exception)
    assert res.stdout == "", (args, res.stdout)
    assert len(lines) == 1 and lines[0].startswith("error: "), (args, res.stderr)
    return lines[0]


def _never(what: str):
    """A stand-in for a computation that a check must come before."""
    return mock.Mock(side_effect=AssertionError(f"{what} ran before the check"))


def _dead_pid() -> int:
    """The id of a process that has ended (a killed run's)."""
    p = subprocess.Popen([sys.executable, "-c", "pass"])
    p.wait()
    return p.pid


@pytest.fixture()
def sweep_file(tmp_path) -> Path:
    p = tmp_path / "sweep.toml"
    p.write_text(SWEEP, encoding="utf-8")
    return p


# --------------------------------------------------------------------------- scheduler
@pytest.mark.parametrize("address", ["tcp://host:8786", "host:8786", "tcp://[::1]:8786", "tls://10.0.0.1:1"])
def test_a_scheduler_address_that_reads_right_passes(address):
    assert scheduler_address(address) == address


@pytest.mark.parametrize(
    ("address", "why"),
    [
        ("tcp://::bad", "an IPv6 host needs brackets"),
        ("bogus://h:1", "unknown protocol 'bogus'"),
        ("tcp://h:99999", "the port '99999' is not a number from 1 to 65535"),
        ("tcp://h:abc", "the port 'abc'"),
        ("tcp://", "no host name"),
        ("", "empty"),
        ("tcp://h 1:2", "spaces"),
        ("tcp://[::1:8786", "closing bracket"),
    ],
)
def test_a_malformed_scheduler_address_is_a_sweep_error(address, why):
    with pytest.raises(SweepError, match="is not a Dask scheduler address") as e:
        scheduler_address(address)
    assert why in str(e.value) and "tcp://host:8786" in str(e.value)


def test_cli_malformed_scheduler_before_the_config_is_read(runner, sweep_file, tmp_path):
    with mock.patch("trustuav.sweep.config.plan", _never("plan")):
        line = one_error(
            runner, ["sweep", str(sweep_file), "--out", str(tmp_path / "r.nc"), "--scheduler", "tcp://::bad"]
        )
    assert "--scheduler 'tcp://::bad' is not a Dask scheduler address" in line
    assert not (tmp_path / "r.nc.parts").exists()


@pytest.mark.parametrize(
    ("flags", "words"),
    [
        (["--workers", "0"], "--workers must be between 1 and 256, got 0"),
        (["--workers", "100000"], "--workers must be between 1 and 256"),
        (["--retries", "-1"], "--retries must be between 0 and 100, got -1"),
        (["--workers", "2", "--scheduler", "tcp://h:1"], "give --workers or --scheduler, not both"),
    ],
)
def test_cli_run_arguments_checked_before_the_banner(runner, sweep_file, tmp_path, flags, words):
    with mock.patch("trustuav.sweep.config.plan", _never("plan")):
        line = one_error(runner, ["sweep", str(sweep_file), "--out", str(tmp_path / "r.nc"), *flags])
    assert words in line


# --------------------------------------------------------------------------- seeds
def test_negative_seeds_are_schema_errors():
    uniform = {"kind": "uniform", "lower": [21.0, 0, 0, 0], "upper": [21.1, 0.01, 0.01, 0.01], "count": 2}
    with pytest.raises(
        SweepConfigError, match=r"key 'initial_conditions.seed': Input should be greater than or equal to 0"
    ):
        parse_config({"t_d": [1.0], "initial_conditions": {**uniform, "seed": -1}})
    from trustuav.supervisor.mission import MissionError, mission_from_dict

    with pytest.raises(MissionError, match=r"uncertainty.seed.*greater than or equal to 0"):
        mission_from_dict({"initial_fcm": "G3", "duration": 1.0, "uncertainty": {"seed": -1}})


def test_sample_variants_checks_its_arguments(aircraft):
    from trustuav.supervisor.uncertainty import sample_variants

    for kwargs, words in [
        ({"seed": -1}, "seed must be at least 0, got -1"),
        ({"count": "3"}, "count must be an integer"),
        ({"count": 10**6}, "count must be between 1 and 512"),
        ({"relative": {"mass": "x"}}, "must be a number"),
        ({"gust": (1.0,)}, "gust must be"),
        ({"wind_const": "calm"}, "wind_const must be"),
    ]:
        args = {"count": kwargs.pop("count", 2)}
        with pytest.raises(ArgumentError, match=words):
            sample_variants(aircraft.params, args["count"], **kwargs)


def test_cli_mission_negative_seed(runner, tmp_path):
    m = tmp_path / "m.toml"
    m.write_text('initial_fcm = "G3"\nduration = 1.0\n[uncertainty]\nseed = -1\n', encoding="utf-8")
    line = one_error(runner, ["mission", str(m), "--out", str(tmp_path / "out")])
    assert "key 'uncertainty.seed'" in line and "greater than or equal to 0" in line


# --------------------------------------------------------------------------- encodings
@pytest.mark.parametrize("data", [b"t_d = [1.0]\n# caf\xe9\n", b"\x00\x01\x02binary", bytes(range(256))])
@pytest.mark.parametrize(
    "command", ["sweep", "mission", "library matrix", "library build", "trust --controllers"]
)
def test_non_utf8_and_binary_files_are_one_line(runner, tmp_path, data, command):
    p = tmp_path / "f.toml"
    p.write_bytes(data)
    out = {"sweep": ["--out", str(tmp_path / "r.nc")], "mission": ["--out", str(tmp_path / "o")]}
    extra = {"library build": ["--out", str(tmp_path / "l.toml")], "trust --controllers": ["--parent", "G3"]}
    args = [*command.split(), str(p), *out.get(command, []), *extra.get(command, [])]
    line = one_error(runner, args)
    assert (
        "is not UTF-8 text" in line and "save it as UTF-8" in line
    ) or "is a binary file, not TOML text" in line


# --------------------------------------------------------------------------- results and parts
@pytest.fixture(scope="module")
def result(tmp_path_factory) -> Path:
    """A whole sweep result as ``trustuav sweep`` writes it, its chunks faked."""
    out = tmp_path_factory.mktemp("result") / "r.nc"
    with no_flights():
        res = run_sweep(plan(parse_config(_cfg())), out, progress=False)
    assert res.complete
    return out


def test_a_whole_result_passes_the_check(result):
    from trustuav.sweep.reporting import open_result

    ds = open_result(result)
    assert ds.sizes["sample"] == 6 and ds.sizes["pair"] == 2


@pytest.mark.parametrize(
    ("cut", "words"),
    [
        (lambda ds: ds.isel(sample=slice(0, 0)), "its dimension 'sample' is empty"),
        (lambda ds: ds.isel(t_d=slice(0, 0)), "its dimension 't_d' is empty"),
        (lambda ds: ds.isel(pair=slice(0, 0)), "its dimension 'pair' is empty"),
        (lambda ds: ds.drop_vars("x0"), "it has no variable 'x0'"),
        (lambda ds: ds.drop_vars("sigma_max"), "it has no variable 'sigma_max'"),
        (lambda ds: ds.isel(controller=slice(0, 2)), "does not name two of its controllers"),
        (lambda ds: ds.isel(state=slice(0, 2)), "its states are ['V', 'alpha']"),
        (lambda ds: ds.assign(verdict=ds["verdict"] * 0 + 99), "codes [99] that are no verdict"),
        (lambda ds: ds.assign(trustable=ds["trustable"].astype(float)), "'trustable' holds float64 values"),
        (
            lambda ds: ds.transpose("pair", ...),
            "has dims ('pair', 'sample', 't_d'), not ('sample', 't_d', 'pair')",
        ),
    ],
)
def test_a_result_cut_with_xarray_is_one_line(runner, result, tmp_path, cut, words):
    import xarray as xr

    with xr.open_dataset(result, engine="h5netcdf") as ds:
        cut(ds.load()).to_netcdf(tmp_path / "cut.nc", engine="h5netcdf")
    with mock.patch("trustuav.sweep.reporting.summarize", _never("the report")):
        line = one_error(runner, ["sweep-report", str(tmp_path / "cut.nc"), "--out", str(tmp_path / "rep")])
    assert "is not a whole trustuav sweep result" in line and words in line
    assert "as 'trustuav sweep' wrote it" in line
    assert not (tmp_path / "rep").exists()


@pytest.mark.parametrize("data", [b"", b"PK\x03\x04 not a zip", None])
def test_a_damaged_part_is_computed_again(tmp_path, data):
    p = plan(parse_config(_cfg()))
    out = tmp_path / "r.nc"
    with no_flights():
        first = run_sweep(p, out, progress=False, max_chunks=1)
        assert first.chunks_done == 1
        part = first.parts / "chunk-00001.npz"
        if data is None:  # another chunk's part under this name
            part.write_bytes((first.parts / "chunk-00000.npz").read_bytes())
        else:
            part.write_bytes(data)
        with pytest.warns(UserWarning, match=r"chunk-00001.npz .*; it is removed and chunk 1 computed again"):
            res = run_sweep(p, out, progress=False)
    assert res.complete and res.ran == 1
    import xarray as xr

    with xr.open_dataset(out, engine="h5netcdf") as ds:
        np.testing.assert_array_equal(ds["x0"].values, p.x0)


def test_cli_a_zero_byte_part_on_resume(runner, sweep_file, tmp_path):
    out = tmp_path / "r.nc"
    with no_flights():
        run_sweep(plan(sweep_file), out, progress=False, max_chunks=1)
        (tmp_path / "r.nc.parts" / "chunk-00001.npz").write_bytes(b"")
        res = runner.invoke(app, ["sweep", str(sweep_file), "--out", str(out), "--json"])
    assert res.exit_code == 0, (res.stderr, res.exception)
    assert "warning:" in res.stderr and "is empty (0 bytes)" in res.stderr
    assert json.loads(res.stdout)["chunks_run"] == 1 and not (tmp_path / "r.nc.parts").exists()


def test_cli_parts_of_another_config_before_the_banner(runner, sweep_file, tmp_path):
    parts = tmp_path / "r.nc.parts"
    parts.mkdir()
    (parts / "sweep.json").write_text(json.dumps({"format": 1, "config_hash": "0" * 64}), encoding="utf-8")
    line = one_error(runner, ["sweep", str(sweep_file), "--out", str(tmp_path / "r.nc")])
    assert "holds the parts of a sweep with another configuration" in line and "--force" in line


# --------------------------------------------------------------------------- sizes
@pytest.mark.parametrize(
    ("raw", "words"),
    [
        (
            _cfg(
                initial_conditions={
                    "kind": "uniform",
                    "lower": [21.0, 0, 0, 0],
                    "upper": [21.1, 0, 0, 0],
                    "count": 10**12,
                }
            ),
            "key 'initial_conditions.count': Input should be less than or equal to 10000000",
        ),
        (
            _cfg(
                ic_V={"start": 21.0, "stop": 21.1, "num": 10**6},
                ic_alpha={"start": 0.0, "stop": 0.01, "num": 10**6},
            ),
            "key 'initial_conditions.V.num': Input should be less than or equal to 100000",
        ),
        (
            _cfg(
                ic_V={"start": 21.0, "stop": 21.1, "num": 10**5},
                ic_alpha={"start": 0.0, "stop": 0.01, "num": 10**5},
            ),
            "20,000,000,000 initial conditions x 2 decision times = 40,000,000,000 switches, more than the "
            "10,000,000 one sweep may fly",
        ),
        (
            _cfg(
                initial_conditions={
                    "kind": "normal",
                    "mean": [21.02, 0, 0, 0],
                    "std": [0.01, 0, 0, 0],
                    "count": 4_000_000,
                }
            ),
            "4,000,000 initial conditions x 2 decision times x 2 pairs = 16,000,000 switches",
        ),
        (_cfg(max_steps=10**12), "key 'max_steps': Input should be less than or equal to 10000000"),
        (_cfg(horizon=1e9), "key 'horizon': Input should be less than or equal to 3600"),
        (
            _cfg(chunk_size=100_000, samples_per_flight=100_000, ic_q=list(np.linspace(-0.1, 0.1, 20_000))),
            "more than the 10,000,000 allowed; lower chunk_size or samples_per_flight",
        ),
    ],
)
def test_sweep_sizes_are_bounded_before_they_allocate(raw, words):
    t = time.monotonic()
    with pytest.raises(SweepConfigError) as e:
        plan(parse_config(raw))
    assert words in str(e.value), str(e.value)
    assert time.monotonic() - t < 60  # no hang (a cold start compiles the model first)


def test_cli_huge_sweep_is_one_line_fast(runner, tmp_path):
    p = tmp_path / "big.toml"
    p.write_text(SWEEP.replace("theta = [0.0001]", "theta = {start = 0, stop = 0.01, num = 100000}")
                 .replace("num = 3", "num = 100000"), encoding="utf-8")  # fmt: skip
    t = time.monotonic()
    line = one_error(runner, ["sweep", str(p), "--out", str(tmp_path / "r.nc")])
    assert "more than the 10,000,000 one sweep may fly" in line
    assert time.monotonic() - t < 60  # no hang, nothing built (a cold start compiles the model)


def test_child_window_and_step_are_bounded(controllers):
    from trustuav.synthesis import synthesize_child

    g3 = controllers["G3"]
    for kwargs, words in [
        ({"t_d_step": 1e-9}, "gives 2e+10 decision times, more than the 400 allowed"),
        ({"t_d_step": 1e-320}, "gives inf decision times, more than the 400 allowed"),
        ({"window": (0.0, 1e9), "t_d_step": 1e7}, "more than the 200000 allowed; narrow --t-d-window"),
    ]:
        with pytest.raises(TrustUAVError, match=re.escape(words)):
            synthesize_child(g3, 0.01, **kwargs)
    with pytest.raises(ArgumentError, match="window must be"):
        synthesize_child(g3, 0.01, window="0:20")


def test_transients_are_bounded(controllers, x0):
    from trustuav.synthesis import transients

    with pytest.raises(ArgumentError, match="more than the 200000 allowed"):
        transients(controllers["G3"], x0[None], horizon=1e9)


def test_cli_child_step_bounded(runner):
    line = one_error(runner, ["synthesize-child", "--parent", "G3", "--gamma", "0.01", "--t-d-step", "1e-9"])
    assert "more than the 400 allowed; widen --t-d-step or narrow --t-d-window" in line


def test_trust_matrix_size_is_bounded(controllers):
    from trustuav.synthesis.library import trust_matrix

    many = {f"C{i}": controllers["G1"] for i in range(20)}
    with mock.patch("trustuav.synthesis.library._steady", _never("a flight")):
        with pytest.raises(TrustUAVError, match=r"flies 152,380 switches, more than the 100,000 allowed"):
            trust_matrix(many, t_d_grid=np.arange(1.0, 401.0))
        with pytest.raises(ArgumentError, match="t_d_grid must be"):
            trust_matrix(controllers, t_d_grid=[[1.0, 2.0], [3.0]])


# --------------------------------------------------------------------------- library files
def _library(tmp_path, old: str, new: str) -> Path:
    text = library_path().read_text(encoding="utf-8")
    assert old in text
    p = tmp_path / "lib.toml"
    p.write_text(text.replace(old, new, 1), encoding="utf-8")
    return p


@pytest.mark.parametrize(
    ("old", "new", "words"),
    [
        (
            "gamma_target =",
            "gama_target =",
            "key 'controllers.hold.fcm.gama_target' is unknown (check its spelling)",
        ),
        (
            "within_limits = true",
            'within_limits = "yes"',
            "key 'controllers.hold.fcm.within_limits' must be true or false",
        ),
        ("kappa = ", "kappa = nan #", "key 'controllers.hold.fcm.kappa' must be a number"),
    ],
)
def test_a_library_typo_is_refused_by_every_loader(runner, tmp_path, old, new, words):
    lib = _library(tmp_path, old, new)
    with pytest.raises(ControllerFileError, match=words.replace("(", r"\(").replace(")", r"\)")):
        load_controllers(lib)
    mission = tmp_path / "m.toml"
    mission.write_text(f'controllers = "{lib}"\ninitial_fcm = "hold"\nduration = 1.0\n', encoding="utf-8")
    for args in (
        ["library", "matrix", str(lib), "--t-d", "1"],
        ["mission", str(mission), "--out", str(tmp_path / "out")],
        ["trust", "--controllers", str(lib), "--parent", "hold"],
        ["aux", "--controllers", str(lib)],
    ):
        assert words in one_error(runner, args), args


# --------------------------------------------------------------------------- envelope
@pytest.mark.parametrize("x0", ["41,0,0,0", "21,0.4,0,0"])
def test_library_matrix_x0_outside_the_envelope(runner, x0):
    with (
        mock.patch("trustuav.synthesis.library._steady", _never("a flight")),
        mock.patch("trustuav.synthesis.library._switches", _never("a flight")),
    ):
        line = one_error(runner, ["library", "matrix", "paper", "--x0", x0, "--t-d", "1"])
    assert (
        "--x0 = " in line
        and "is outside the envelope of aircraft" in line
        and "give an initial state inside it" in line
    )


def test_trust_matrix_x0_outside_the_envelope_is_an_argument_error(controllers):
    from trustuav.synthesis.library import trust_matrix

    with pytest.raises(ArgumentError, match=r"x0 = \[41.0, 0.0, 0.0, 0.0\] is outside the envelope"):
        trust_matrix(controllers, x0=[41.0, 0.0, 0.0, 0.0])


# --------------------------------------------------------------------------- outputs first
def test_outputs_are_checked_before_the_computation(runner, sweep_file, result, tmp_path):
    with mock.patch("trustuav.synthesis.library.trust_matrix", _never("the matrix")):
        line = one_error(runner, ["library", "matrix", "paper", "--plot", str(tmp_path / "x.txt")])
    assert "--plot" in line and "has '.txt'; the suffix picks the format" in line
    folder = tmp_path / "d.nc"
    folder.mkdir()
    with mock.patch("trustuav.sweep.config.plan", _never("plan")):
        assert "is a directory; give the path of a file" in one_error(
            runner, ["sweep", str(sweep_file), "--out", str(folder), "--force"]
        )
        assert "has '.txt'" in one_error(runner, ["sweep", str(sweep_file), "--out", str(tmp_path / "r.txt")])
        (tmp_path / "r.nc.parts").write_text("x", encoding="utf-8")
        assert "is a file, not the sweep's part folder" in one_error(
            runner, ["sweep", str(sweep_file), "--out", str(tmp_path / "r.nc")]
        )
    afile = tmp_path / "afile"
    afile.write_text("x", encoding="utf-8")
    with mock.patch("trustuav.sweep.reporting.open_result", _never("reading the result")):
        assert "is a file, not a directory" in one_error(
            runner, ["sweep-report", str(result), "--out", str(afile)]
        )
    from trustuav.synthesis.library import plot_trust_matrix

    with pytest.raises(OutputError, match="the suffix picks the format"):
        plot_trust_matrix({"names": [], "sstt": [], "ttt_fraction": []}, tmp_path / "m.txt")


def test_synthesize_reads_its_files_before_the_banner(runner, tmp_path):
    p = tmp_path / "point.toml"
    p.write_bytes(b"\x00\x01")
    with mock.patch("trustuav.synthesis.fcm.infeasibility", _never("the trim sweep")):
        line = one_error(runner, ["synthesize", "--gamma", "0.01", "--at", str(p)])
        assert "reference-point file" in line and "is a binary file" in line
        line = one_error(runner, ["synthesize", "--gamma", "0.01", "--pole-region", "re=1:2"])
        assert "--pole-region needs re=LO:HI and im=LO:HI" in line


# --------------------------------------------------------------------------- folders and temp files
def _set(folder: Path) -> dict:
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir())}


def test_publish_swaps_the_folder_and_an_interrupt_keeps_the_old_set(tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    (out / "a.txt").write_text("old a", encoding="utf-8")
    (out / "b.txt").write_text("old b", encoding="utf-8")
    staging = staging_dir(".out.new-", tmp_path)
    (staging / "a.txt").write_text("new a", encoding="utf-8")
    (staging / "b.txt").write_text("new b", encoding="utf-8")
    real = Path.rename
    calls = []

    def rename(self, target):  # the interrupt lands between the two renames
        calls.append(self)
        if len(calls) == 2:
            raise KeyboardInterrupt
        return real(self, target)

    with mock.patch.object(Path, "rename", rename), pytest.raises(KeyboardInterrupt):
        publish_dir(staging, out, {"a.txt", "b.txt"})
    assert _set(out) == {"a.txt": b"old a", "b.txt": b"old b"}
    publish_dir(staging, out, {"a.txt", "b.txt"})
    assert _set(out) == {"a.txt": b"new a", "b.txt": b"new b"}
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]


def test_publish_leaves_other_files_alone(tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    (out / "notes.txt").write_text("mine", encoding="utf-8")
    (out / "a.txt").write_text("old", encoding="utf-8")
    staging = staging_dir(".out.new-", tmp_path)
    (staging / "a.txt").write_text("new", encoding="utf-8")
    publish_dir(staging, out, {"a.txt"})
    assert _set(out) == {"a.txt": b"new", "notes.txt": b"mine"}
    assert not staging.exists()


def test_publish_into_the_working_folder_keeps_that_folder(tmp_path, monkeypatch):
    out = tmp_path / "out"
    out.mkdir()
    (out / "a.txt").write_text("old", encoding="utf-8")
    monkeypatch.chdir(out)
    inode = out.stat().st_ino
    staging = staging_dir(".out.new-", tmp_path)
    (staging / "a.txt").write_text("new", encoding="utf-8")
    publish_dir(staging, ".", {"a.txt"})  # `--out .`: replaced file by file, not renamed away
    assert out.stat().st_ino == inode and Path.cwd() == out
    assert _set(out) == {"a.txt": b"new"} and not staging.exists()


_KILLED = """
import os, signal, sys
from pathlib import Path
from unittest import mock
sys.path.insert(0, {src!r})
from trustuav._io import atomic_path, publish_dir, staging_dir
where, how = Path(sys.argv[1]), sys.argv[2]
if how == "file":
    with atomic_path(where / "x.csv") as tmp:
        tmp.write_text("half", encoding="utf-8")
        os.kill(os.getpid(), signal.SIGKILL)
if how == "staging":
    d = staging_dir(".out.new-", where)
    (d / "a.txt").write_text("half", encoding="utf-8")
    os.kill(os.getpid(), signal.SIGKILL)
if how == "between":
    d = staging_dir(".out.new-", where)
    (d / "a.txt").write_text("new", encoding="utf-8")
    real = Path.rename
    def rename(self, target, n=[]):
        n.append(1)
        if len(n) == 2:
            os.kill(os.getpid(), signal.SIGKILL)
        return real(self, target)
    with mock.patch.object(Path, "rename", rename):
        publish_dir(d, where / "out", {{"a.txt"}})
"""


def _killed(tmp_path, how: str) -> None:
    code = _KILLED.format(src=SRC)
    res = subprocess.run([sys.executable, "-c", code, str(tmp_path), how], capture_output=True, timeout=60)
    assert res.returncode == -signal.SIGKILL, res.stderr.decode()


def test_sigkill_leftovers_are_removed_or_put_back_by_the_next_run(tmp_path):
    _killed(tmp_path, "file")
    left = [p.name for p in tmp_path.iterdir()]
    assert len(left) == 1 and left[0].startswith(".x.csv.") and left[0].endswith(".tmp.csv")
    with atomic_path(tmp_path / "x.csv") as tmp:
        tmp.write_text("whole", encoding="utf-8")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["x.csv"]

    out = tmp_path / "out"
    out.mkdir()
    (out / "a.txt").write_text("old", encoding="utf-8")
    _killed(tmp_path, "staging")
    assert any(p.name.startswith(".out.new-") for p in tmp_path.iterdir())
    recover_dir(out)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out", "x.csv"]

    _killed(tmp_path, "between")  # killed with the old set aside and the new one not in place
    assert not out.exists()
    recover_dir(out)
    assert _set(out) == {"a.txt": b"old"}
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out", "x.csv"]


def test_a_running_process_keeps_its_files(tmp_path):
    mine = tmp_path / f".x.csv.{os.getpid()}-abcdefgh.tmp.csv"
    dead = tmp_path / f".x.csv.{_dead_pid()}-abcdefgh.tmp.csv"
    other = tmp_path / ".y.csv.1-abcdefgh.tmp.csv"  # pid 1 runs: never removed
    for p in (mine, dead, other):
        p.write_text("x", encoding="utf-8")
    assert remove_stale(tmp_path, ".x.csv.", ".tmp.csv") == [dead]
    assert mine.exists() and other.exists() and not dead.exists()


def test_the_part_store_removes_a_killed_runs_temporary_parts(tmp_path):
    p = plan(parse_config(_cfg()))
    out = tmp_path / "r.nc"
    with no_flights():
        run_sweep(p, out, progress=False, max_chunks=1)
        stale = tmp_path / "r.nc.parts" / f".chunk-00001.npz.{_dead_pid()}-abcdefgh.tmp.npz"
        stale.write_bytes(b"half")
        res = run_sweep(p, out, progress=False, max_chunks=0)
    assert not stale.exists() and not res.complete and res.chunks_done == 1


# --------------------------------------------------------------------------- a mission's folder
MISSION = """
controllers = "paper"
initial_fcm = "G3"
duration = 0.3
control_period = 0.1
[verification]
horizon = 2.0
samples = 5
"""


@pytest.fixture(scope="module")
def flown():
    from trustuav._io import tomllib
    from trustuav.supervisor.mission import mission_from_dict, run_mission

    return run_mission(mission_from_dict(tomllib.loads(MISSION)))


def test_a_missions_folder_is_replaced_as_a_unit(flown, tmp_path):
    from trustuav.supervisor.report import OUTPUT_FILES, write_outputs

    out = tmp_path / "mission"
    write_outputs(flown, out)
    before = _set(out)
    assert sorted(before) == sorted(OUTPUT_FILES)
    for fail in (KeyboardInterrupt(), RuntimeError("a bug")):
        with (
            mock.patch("trustuav.supervisor.report.mission_html", mock.Mock(side_effect=fail)),
            pytest.raises(type(fail)),
        ):
            write_outputs(flown, out, overwrite=True)
        assert _set(out) == before  # the old set, whole
        assert sorted(p.name for p in tmp_path.iterdir()) == ["mission"]  # no staging folder
    stale = staging_dir(".mission.new-", tmp_path)
    os.rename(stale, tmp_path / f".mission.new-{_dead_pid()}-abcdefgh")
    write_outputs(flown, out, overwrite=True)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["mission"]
    assert sorted(_set(out)) == sorted(OUTPUT_FILES)


def test_cli_mission_loads_before_the_progress_line(runner, tmp_path):
    m = tmp_path / "m.toml"
    m.write_text(
        textwrap.dedent(MISSION).replace('initial_fcm = "G3"', 'initial_fcm = "G9"'), encoding="utf-8"
    )
    with mock.patch("trustuav.supervisor.mission.run_mission", _never("the flight")):
        line = one_error(runner, ["mission", str(m), "--out", str(tmp_path / "out")])
    assert "unknown FCM 'G9'" in line


# --------------------------------------------------------------------------- the Python API
def _api_cases(cs, tmp):
    from trustuav.supervisor.mission import load_mission, run_mission
    from trustuav.sweep.reporting import open_result, report
    from trustuav.synthesis import synthesize, transients
    from trustuav.synthesis.library import (
        TrustMatrix,
        build_library,
        load_library,
        load_spec,
        plot_trust_matrix,
        switch_verdicts,
        trust_matrix,
    )

    g1, g3, x = cs["G1"], cs["G3"], [21.021, 0.0, 0.0, 0.0]
    cfg = tmp / "s.toml"
    cfg.write_text(SWEEP, encoding="utf-8")
    return {
        "plan(123)": (lambda: plan(123), "config must be a SweepConfig or the path"),
        "run_sweep(cfg, 123)": (lambda: run_sweep(cfg, 123), "out must be the path of the result file"),
        "run_sweep(max_chunks='a')": (
            lambda: run_sweep(cfg, tmp / "r.nc", max_chunks="a"),
            "max_chunks must be an integer",
        ),
        "open_result(123)": (lambda: open_result(123), "path must be the path of a sweep result"),
        "report(123, 'x')": (lambda: report(123, tmp / "x"), "path must be the path of a sweep result"),
        "load_mission(123)": (lambda: load_mission(123), "path must be the path of a mission file"),
        "run_mission(123)": (lambda: run_mission(123), "path must be the path of a mission file"),
        "switch_verdicts(x0='a')": (lambda: switch_verdicts(g3, g1, "a", 1.0), "x0 must be"),
        "switch_verdicts(t_d='b')": (lambda: switch_verdicts(g3, g1, x, "b"), "t_d must be decision times"),
        "switch_verdicts(t_d ragged)": (
            lambda: switch_verdicts(g3, g1, x, [[1.0], [2.0, 3.0]]),
            "t_d must be decision times",
        ),
        "switch_verdicts(1, 2)": (lambda: switch_verdicts(1, 2, x, 1.0), "parent must be a Controller"),
        "trust_matrix(123)": (lambda: trust_matrix(123), "controllers must be a dict of name to Controller"),
        "trust_matrix([1, 2])": (lambda: trust_matrix([1, 2]), r"controllers\[0\] must be a Controller"),
        "load_spec(123)": (lambda: load_spec(123), "path must be the path of a library spec"),
        "build_library(123)": (lambda: build_library(123), "spec must be a spec"),
        "TrustMatrix.from_dict(123)": (lambda: TrustMatrix.from_dict(123), "d must be a dict"),
        "plot_trust_matrix(123)": (
            lambda: plot_trust_matrix(123, tmp / "m.png"),
            "matrix must be a TrustMatrix",
        ),
        "load_library(123)": (lambda: load_library(123), "path must be the path of a library file"),
        "transients(starts='abc')": (lambda: transients(g3, "abc"), "starts must be"),
        "transients(starts=[[1, 2]])": (lambda: transients(g3, [[1.0, 2.0]]), r"starts must be .* of shape"),
        "synthesize(starts='a')": (lambda: synthesize(None, 0.01, starts="a"), "starts must be"),
    }


def test_the_python_api_raises_argument_errors_not_numpy_ones(controllers, tmp_path):
    """Each call gave a bare TypeError, ValueError or AttributeError from numpy or Python."""
    for name, (call, words) in _api_cases(controllers, tmp_path).items():
        with pytest.raises(ArgumentError, match=words):
            call()
        assert not (tmp_path / "r.nc.parts").exists(), name
