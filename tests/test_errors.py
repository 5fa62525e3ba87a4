"""Every bad input is one line on stderr with exit status 2, naming the problem and the fix;
and the Python API names the bad argument. One regression test per kind of bad input."""

from __future__ import annotations

import errno
import os
import re
import sys
import warnings
from importlib import resources
from pathlib import Path

import numpy as np
import pytest

import trustuav as tu
import trustuav.analysis.simulate
import trustuav.analysis.trust
import trustuav.model.trim
from cli_helpers import fails, ok_json
from trustuav import _io
from trustuav.cli import app
from trustuav.errors import (
    AircraftFileError,
    ArgumentError,
    DesignError,
    OutputError,
    SimulationError,
    TrustUAVError,
    UnstableDesignWarning,
)

POLES = "-5±5.5j,-2±2.5j"
AIRCRAFT_TEXT = (resources.files("trustuav") / "data" / "langelaan-mav.toml").read_text("utf-8")
G3 = "gain = [[0.0054, -0.1911, -0.2758, 0.1415], [-0.9719, -1.5841, -1.2641, 0.0489]]"


def one_line(runner, args) -> str:
    """Exit 2, nothing on stdout, exactly one line on stderr starting 'error:'; that line."""
    res = runner.invoke(app, args)
    assert res.exit_code == 2, (res.output, res.exception)
    assert res.stdout == ""
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1, res.stderr
    assert lines[0].startswith("error: "), res.stderr
    assert "Traceback" not in res.stderr
    return lines[0]


def _write(tmp_path, text, name="f.toml") -> Path:
    p = tmp_path / name
    p.write_text(text, encoding="utf-8")
    return p


def _ctl(tmp_path, body: str, name="c.toml") -> Path:
    return _write(tmp_path, body, name)


@pytest.fixture
def no_flight(monkeypatch):
    """Fail the test if anything flies: errors must come before the computation."""

    def boom(*a, **k):
        raise AssertionError("the flight ran before the bad argument was reported")

    # Where every flight goes through: simulate, simulate_many and the verifications fly their
    # segments by fly_segments, after checking their arguments.
    monkeypatch.setattr(sys.modules["trustuav.analysis.simulate"], "fly_segments", boom)


# --------------------------------------------------------------------------- data files
def test_latin1_and_binary_data_files(runner, tmp_path):
    lat = tmp_path / "latin.toml"
    lat.write_bytes(b'name = "caf\xe9"\n')
    assert "is not UTF-8 text (byte 0xe9 on line 1); save it as UTF-8" in one_line(
        runner, ["trim", "--aircraft", str(lat)]
    )
    binf = tmp_path / "bin.toml"
    binf.write_bytes(b"\x00\x01\x02\xff" * 50)
    assert "is a binary file, not TOML text" in one_line(runner, ["aux", "--controllers", str(binf)])


def test_directory_and_device_are_named(runner, tmp_path):
    assert f"aircraft file {tmp_path} is a directory, not a file" in one_line(
        runner, ["trim", "--aircraft", str(tmp_path)]
    )
    if Path("/dev/null").exists():
        msg = one_line(runner, ["aux", "--controllers", "/dev/null"])
        assert "controller file /dev/null is a character device, not a data file" in msg
    under = _write(tmp_path, "x")
    msg = one_line(runner, ["trim", "--aircraft", str(under / "a.toml")])
    assert f"does not exist: {under} is a file, not a folder" in msg


def test_unreadable_controller_file(runner, tmp_path, monkeypatch):
    p = _ctl(tmp_path, f"[controllers.G]\n{G3}\n")
    real = Path.read_bytes

    def denied(self):
        if self == p:
            raise PermissionError(errno.EACCES, "Permission denied", str(self))
        return real(self)

    monkeypatch.setattr(Path, "read_bytes", denied)
    msg = one_line(runner, ["aux", "--controllers", str(p)])
    assert f"cannot read controller file {p}: permission denied" in msg


@pytest.mark.skipif(os.geteuid() == 0, reason="root reads any file")
def test_unreadable_controller_file_for_real(runner, tmp_path):
    p = _ctl(tmp_path, f"[controllers.G]\n{G3}\n")
    p.chmod(0)
    assert "permission denied" in one_line(runner, ["aux", "--controllers", str(p)])


def test_data_file_too_large(tmp_path):
    p = tmp_path / "huge.toml"
    p.write_text("drag_polar = [" + "0.1, " * 300_000 + "0.1]\n", encoding="utf-8")
    with pytest.raises(AircraftFileError, match=r"bytes, more than the 1048576 bytes \(1 MiB\)"):
        tu.load_aircraft(p)


def test_drag_polar_too_long_is_one_clear_line(tmp_path):
    text = AIRCRAFT_TEXT.replace(
        "drag_polar = [0.1723, -0.3161, 0.2397, -0.0624, 0.0194]", "drag_polar = [" + "0.1, " * 8 + "0.1]"
    )
    with pytest.raises(AircraftFileError) as e:
        tu.load_aircraft(_write(tmp_path, text))
    assert "key 'aerodynamics.drag_polar': has 9 entries, at most 8 allowed" in str(e.value)
    assert "\n" not in str(e.value)


def test_alpha_dot_factor_must_be_positive(runner, tmp_path):
    p = _write(tmp_path, AIRCRAFT_TEXT.replace("CL_alphadot = -0.711697", "CL_alphadot = -200.0"))
    msg = one_line(runner, ["trim", "--aircraft", str(p)])
    assert "makes k = 1 + rho*S*c/(4m)*CL_alphadot =" in msg
    assert "CL_alphadot must be above -4m/(rho*S*c) = -130.081" in msg


def test_schema_errors_are_one_line_with_a_count(tmp_path):
    text = AIRCRAFT_TEXT.replace("mass = 1.0", 'mass = "1"').replace("chord = 0.25", "chord = -1.0")
    with pytest.raises(AircraftFileError) as e:
        tu.load_aircraft(_write(tmp_path, text))
    msg = str(e.value)
    assert "\n" not in msg
    assert re.search(r"key 'geometry\.mass': Input should be a valid number .*; and 1 more problem$", msg)


@pytest.mark.parametrize(
    ("reference", "fragment"),
    [
        ("x = [nan, 0.0, 0.0, 0.0]", "key 'reference.x.0': Input should be a finite number"),
        ("x = [0.0, 0.0, 0.0, 0.0]", "the airspeed V = 0 m/s must be positive"),
        ("x = [50.0, 0.0, 0.0, 0.0]", "is outside the envelope of aircraft 'langelaan-mav'"),
    ],
)
def test_controller_reference_point(runner, tmp_path, reference, fragment):
    p = _ctl(tmp_path, f"[reference]\n{reference}\nu = [0.0163, 0.0]\n[controllers.G]\n{G3}\n")
    assert fragment in one_line(runner, ["aux", "--controllers", str(p)])


@pytest.mark.parametrize(
    ("entry", "fragment"),
    [
        ('gain = [["0.1", 0, 0, 0], [0, 0, 0, 0]]', "Input should be a valid number (got '0.1')"),
        ("gain = [[true, 0, 0, 0], [0, 0, 0, 0]]", "Input should be a valid number (got True)"),
        ("gain = [[1, 2, 3], [1, 2, 3]]", "gain must be 2 rows of 4 numbers"),
        (G3 + '\nmethod = "magic"', "method must be one of"),
        (G3 + '\npoles = ["-4+7.5j", "-4-7j", "-2+2.5j", "-2-2.5j"]', "got -4+7.5j without -4-7.5j"),
        (
            G3 + "\npoles = [-1, -1, -1, -2]",
            "pole -1 is repeated 3 times, but state feedback through rank(B) = 2",
        ),
        (G3 + "\npoles = [-1, -2, -3]", "need 4 poles for this 4-state model, got 3"),
        (G3 + "\npoles = [true, -2, -3, -4]", "key 'controllers.G.poles.0"),
    ],
)
def test_controller_file_entries_are_strict(runner, tmp_path, entry, fragment):
    p = _ctl(tmp_path, f"[controllers.G]\n{entry}\n")
    msg = one_line(runner, ["aux", "--controllers", str(p)])
    assert f"controller file {p}" in msg
    assert fragment in msg


# --------------------------------------------------------------------------- design
@pytest.mark.parametrize(
    ("args", "fragment"),
    [
        (["--method", "lqr", "--q", "nan,1,1,1"], "--q must be finite numbers"),
        (["--method", "lqr", "--r", "1,inf"], "--r must be finite numbers"),
        (["--method", "lqr", "--q", "1e300,1,1,1"], "--q's largest entry must lie between 1e-12 and 1e12"),
        (["--method", "lqr", "--q", "1,2,3"], "--q needs 4 numbers (the diagonal) or 16"),
        (["--method", "lqr", "--q", "1,2,3,4,5,6,7,8,9,10,11,12,13,14,15,16"], "--q must be symmetric"),
        (["--method", "lqr", "--poles", POLES], "--poles does not apply to method 'lqr'"),
        (
            ["--method", "robust", "--poles", POLES, "--count", "3"],
            "--count does not apply to method 'robust'",
        ),
        (["--method", "lfc", "--poles", POLES, "--q", "1,1,1,1"], "--q does not apply to method 'lfc'"),
        (["--method", "magic"], "--method must be one of lfc, robust, lqr"),
        (["--poles", POLES, "--seed", "-1"], "--seed must be at least 0, got -1"),
        (["--poles", POLES, "--count", "100000"], "--count must be between 1 and 1000, got 100000"),
        (["--poles", "-1e300,-2,-3,-4"], "pole -1e+300 is farther than 1e+06 rad/s from the origin"),
        (["--poles", "-5+5.5j,-2,-3,-4"], "got -5+5.5j without -5-5.5j"),
        (["--poles", "-1,-1,-1,-2", "--method", "robust"], "repeated 3 times"),
        (["--method", "lfc"], "method 'lfc' needs --poles"),
    ],
)
def test_design_arguments(runner, args, fragment):
    assert fragment in one_line(runner, ["design", *args])


def test_lqr_takes_full_matrices(runner):
    diag = ok_json(runner, ["design", "--method", "lqr", "--q", "1,2,3,4", "--json"])
    full = "1,0,0,0, 0,2,0,0, 0,0,3,0, 0,0,0,4"
    flat = ok_json(runner, ["design", "--method", "lqr", "--q", full, "--json"])
    rows = ok_json(runner, ["design", "--method", "lqr", "--q", "1,0,0,0;0,2,0,0;0,0,3,0;0,0,0,4", "--json"])
    r = ok_json(runner, ["design", "--method", "lqr", "--q", "1,2,3,4", "--r", "1,0;0,1", "--json"])
    for d in (flat, rows, r):
        np.testing.assert_allclose(d["controllers"][0]["gain"], diag["controllers"][0]["gain"], rtol=1e-12)


def test_unstable_warning_speaks_flags_in_the_cli_and_arguments_in_python(runner):
    res = runner.invoke(app, ["design", "--poles", "1,-1,-2,-3", "--json"])
    assert res.exit_code == 0
    assert "(pass --allow-unstable to mean it)" in res.stderr
    assert "allow_unstable" not in res.stderr
    with pytest.warns(UnstableDesignWarning, match=r"pass allow_unstable=True to mean it\)"):
        tu.lfc_family(None, "1,-1,-2,-3", count=1)


def test_force_is_named_as_a_flag_or_an_argument(runner, tmp_path, controllers):
    p = _write(tmp_path, "keep\n", "c.toml")
    msg = one_line(runner, ["design", "--poles", POLES, "--save", str(p)])
    assert msg.endswith("exists; choose another path or pass --force")
    with pytest.raises(OutputError, match=r"pass overwrite=True$"):
        tu.save_controllers(list(controllers.values()), p)
    assert p.read_text() == "keep\n"


def test_given_takes_the_model_first_and_the_old_order_still(controllers):
    G, model = controllers["G3"].gain, controllers["G3"].model
    new = tu.given(model, G, name="X")
    with pytest.warns(DeprecationWarning, match="pass the model first"):
        old = tu.given(G, model, name="X")
    with pytest.warns(DeprecationWarning):
        default = tu.given(G, name="X")
    assert np.array_equal(new.gain, old.gain) and np.array_equal(new.gain, default.gain)
    with pytest.raises(ArgumentError, match="given needs a gain"):
        tu.given(model)


def test_controller_repr_is_short(controllers):
    r = repr(controllers["G3"])
    assert r.startswith("Controller(name='G3', method='given', poles=[")
    assert len(r) < 200
    assert "array" not in r


# --------------------------------------------------------------------------- output paths
@pytest.mark.usefixtures("no_flight")
@pytest.mark.parametrize(
    ("option", "make", "fragment"),
    [
        ("--plot", lambda d: d / "x.txt", "has '.txt'; the suffix picks the format"),
        ("--plot", lambda d: d / "noext", "has no suffix"),
        ("--csv", lambda d: d, "is a directory; give the path of a file"),
        ("--csv", lambda d: _write(d, "x", "file") / "t.csv", "is a file, not a folder"),
        ("--csv", lambda d: _write(d, "keep", "old.csv"), "exists; choose another path or pass --force"),
    ],
)
def test_simulate_output_paths_before_flying(runner, tmp_path, option, make, fragment):
    assert fragment in one_line(runner, ["simulate", "--t-final", "1", option, str(make(tmp_path))])


@pytest.mark.usefixtures("no_flight")
def test_csv_and_plot_on_one_path(runner, tmp_path):
    p = str(tmp_path / "a.png")
    assert "--csv and --plot are the same file" in one_line(runner, ["simulate", "--csv", p, "--plot", p])


def test_read_only_folder(runner, tmp_path, monkeypatch):
    def denied(*a, **k):
        raise PermissionError(errno.EACCES, "Permission denied")

    monkeypatch.setattr(_io.tempfile, "mkstemp", denied)
    msg = one_line(runner, ["design", "--poles", POLES, "--save", str(tmp_path / "c.toml")])
    assert f"the folder {tmp_path} is not writable (permission denied)" in msg


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes anywhere")
def test_read_only_folder_for_real(runner, tmp_path):
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o500)
    try:
        assert "not writable" in one_line(runner, ["design", "--poles", POLES, "--save", str(ro / "c.toml")])
    finally:
        ro.chmod(0o700)


def test_full_disk_leaves_nothing_behind(runner, tmp_path, monkeypatch):
    target = tmp_path / "c.toml"
    target.write_text("the old file\n", encoding="utf-8")
    real = Path.write_text

    def full(self, *a, **k):
        if self.parent == tmp_path and self.name.startswith(".c.toml."):
            real(self, "partial", encoding="utf-8")
            raise OSError(errno.ENOSPC, "No space left on device")
        return real(self, *a, **k)

    monkeypatch.setattr(Path, "write_text", full)
    msg = one_line(runner, ["design", "--poles", POLES, "--save", str(target), "--force"])
    assert f"cannot write {target}: the disk is full" in msg
    assert target.read_text(encoding="utf-8") == "the old file\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["c.toml"]


def test_atomic_writes(tmp_path, controllers):
    p = tu.save_controllers(list(controllers.values()), tmp_path / "sub" / "c.toml")
    assert sorted(x.name for x in p.parent.iterdir()) == ["c.toml"]
    assert oct(p.stat().st_mode & 0o777) == oct(0o666 & ~_io._umask())
    with pytest.raises(ValueError, match="boom"), _io.atomic_path(p) as tmp:
        tmp.write_text("half", encoding="utf-8")
        raise ValueError("boom")
    assert "half" not in p.read_text(encoding="utf-8")
    assert sorted(x.name for x in p.parent.iterdir()) == ["c.toml"]
    q = _io.atomic_write_text(tmp_path / "t.txt", "hello")
    assert q.read_text(encoding="utf-8") == "hello"
    with pytest.raises(OutputError, match="exists"):
        _io.atomic_write_text(q, "again")


def test_reproduce_out_checked_first(runner, tmp_path):
    f = _write(tmp_path, "x", "file")
    assert "--out" in one_line(runner, ["reproduce", "--out", str(f)])
    assert "is a file, not a folder" in one_line(runner, ["reproduce", "--out", str(f / "sub")])


# --------------------------------------------------------------------------- simulate and trust
@pytest.mark.usefixtures("no_flight")
@pytest.mark.parametrize(
    ("args", "fragment"),
    [
        (["--bound", "theta=a:b"], "--bound 'theta=a:b': LO must be a number or empty, got 'a'"),
        (["--bound", "theta=nan:0.3"], "LO must be a number or empty, not nan"),
        (["--bound", "theta=0.3:-0.3"], "LO must be below HI"),
        (["--dt", "0"], "--dt must be positive, got 0 s"),
        (["--dt", "-0.1"], "--dt must be positive, got -0.1 s"),
        (["--dt", "1e-7"], "is 1e+08 output samples, more than the 200000 allowed; raise --dt"),
        (["--t-final", "nan"], "--t-final must be a finite number, got nan"),
        (["--t-final", "inf"], "--t-final must be a finite number, got inf"),
        (["--rtol", "-1"], "--rtol must be positive"),
        (["--max-steps", "0"], "--max-steps must be between 1 and"),
        (["--x0", "nan,0,0,0"], "--x0 must be finite numbers"),
        (["--at", "20"], "--at times must lie in [0, --t-final = 10] s"),
        (["--switch", "G1@nan"], "must be finite numbers"),
    ],
)
def test_simulate_arguments(runner, args, fragment):
    assert fragment in one_line(runner, ["simulate", *args])


def test_step_budget_is_not_called_divergence(runner):
    res = runner.invoke(app, ["simulate", "--t-final", "1", "--max-steps", "20", "--json"])
    assert res.exit_code == 0
    err = " ".join(res.stderr.split())
    assert "step budget of 20 steps per segment ran out" in err
    assert "raise it with --max-steps" in err
    assert "diverging" not in err


def test_simulate_table_rows_at_round_times(runner):
    res = runner.invoke(app, ["simulate", "--switch", "G1@3.0", "--t-final", "10"])
    assert res.exit_code == 0
    times = re.findall(r"^│\s+(\d+\.\d{3}) │", res.stdout, re.M)
    assert times == [f"{t:.3f}" for t in range(11)]


@pytest.mark.usefixtures("no_flight")
@pytest.mark.parametrize(
    ("args", "fragment"),
    [
        (["--t-d", "-1"], "--t-d must be positive, got -1 s"),
        (["--t-d", "inf"], "--t-d must be a finite number, got inf"),
        (["--t-d", "1e6"], "output samples, more than the 200000 allowed; shorten --t-d, --horizon"),
        (["--horizon", "0"], "--horizon must be positive"),
        (["--t-d", "3", "--t-final", "2"], "--t-final (2 s) must be after --t-d (3 s)"),
        (["--children", ","], "--children names no controller"),
        (["--children", "G1,G1"], "--children names G1 twice"),
        (["--children", "G3"], "--children includes the parent G3"),
        (["--input-policy", "clip"], "--input-policy must be one of 'check', 'saturate', 'ignore'"),
    ],
)
def test_trust_arguments(runner, args, fragment):
    assert fragment in one_line(runner, ["trust", "--parent", "G3", *args])


def test_names_are_not_markup(runner, tmp_path):
    p = _ctl(tmp_path, f'[controllers."[bold red]G[/]"]\n{G3}\n[controllers.":smile:"]\n{G3}\n')
    res = runner.invoke(app, ["aux", "--controllers", str(p)])
    assert res.exit_code == 0, res.output
    assert "[bold red]G[/]" in res.stdout
    assert ":smile:" in res.stdout


@pytest.mark.parametrize(
    ("args", "fragment"),
    [
        (["aux", "--hold-tol", "-1"], "--hold-tol must be zero or positive"),
        (["aux", "--hold-tol", "nan"], "--hold-tol must be a finite number"),
        (["trim", "--airspeed", "nan"], "--airspeed must be a finite number"),
        (["linearize", "--airspeed", "30"], "--airspeed and --gamma apply to --at trim only"),
    ],
)
def test_other_numbers(runner, args, fragment):
    assert fragment in one_line(runner, args)


# --------------------------------------------------------------------------- the CLI itself
@pytest.mark.parametrize(
    ("args", "fragment"),
    [
        (["simulate", "--foo"], "No such option: --foo"),
        (["simulate", "--t-final", "abc"], "Invalid value for '--t-final'"),
        (["design", "--count", "1.5"], "Invalid value for '--count'"),
        (["nocommand"], "No such command 'nocommand'"),
    ],
)
def test_usage_errors_are_one_line(runner, args, fragment):
    msg = one_line(runner, args)
    assert fragment in msg
    assert "╭" not in msg


def test_version(runner):
    res = runner.invoke(app, ["--version"])
    assert res.exit_code == 0
    assert res.stdout.strip() == f"trustuav {tu.__version__}"


@pytest.mark.parametrize("cmd", [[], ["design"], ["simulate"], ["trust"]])
def test_help_shows_no_bool_type(runner, cmd):
    res = runner.invoke(app, [*cmd, "--help"])
    assert res.exit_code == 0
    assert "<bool>" not in res.stdout
    assert "--help" in res.stdout


def test_unexpected_errors_are_one_line_with_status_1(runner, monkeypatch):
    def bug(*a, **k):
        raise ZeroDivisionError("oops")

    monkeypatch.setattr(sys.modules["trustuav.model.trim"], "trim", bug)
    res = runner.invoke(app, ["trim"])
    assert res.exit_code == 1
    assert res.stderr.strip().count("\n") == 0
    assert "internal error: ZeroDivisionError: oops (a bug in trustuav" in res.stderr


# --------------------------------------------------------------------------- the Python API
def _api_cases(ac, cs, x0, model):
    G3, G1 = cs["G3"], cs["G1"]
    return [
        ("simulate", lambda: tu.simulate("ac", G3, x0, 1.0), SimulationError, "aircraft must be an Aircraft"),
        (
            "simulate",
            lambda: tu.simulate(ac, None, x0, 1.0),
            SimulationError,
            "controller must be a Controller",
        ),
        ("simulate", lambda: tu.simulate(ac, G3, "abc", 1.0), SimulationError, "x0 must be"),
        (
            "simulate",
            lambda: tu.simulate(ac, G3, [np.nan, 0, 0, 0], 1.0),
            SimulationError,
            "x0 must hold finite",
        ),
        ("simulate", lambda: tu.simulate(ac, G3, x0, "1"), SimulationError, "t_final must be a number"),
        ("simulate", lambda: tu.simulate(ac, G3, x0, np.inf), SimulationError, "t_final must be a finite"),
        ("simulate", lambda: tu.simulate(ac, G3, x0, 1.0, dt=0), SimulationError, "dt must be positive"),
        ("simulate", lambda: tu.simulate(ac, G3, x0, 1.0, dt=1e-9), SimulationError, "output samples"),
        ("simulate", lambda: tu.simulate(ac, G3, x0, 1.0, switches=[G1]), SimulationError, r"switches\[0\]"),
        (
            "simulate",
            lambda: tu.simulate(ac, G3, x0, 1.0, state_bounds=([0] * 3, [1] * 4)),
            SimulationError,
            r"state_bounds\[0\]",
        ),
        ("simulate", lambda: tu.simulate(ac, G3, x0, 1.0, timepts=[[0, 1]]), SimulationError, "timepts"),
        ("simulate", lambda: tu.simulate(ac, G3, x0, 1.0, saturate="yes"), SimulationError, "saturate"),
        ("simulate", lambda: tu.simulate(ac, G3, x0, 1.0, max_steps=1.5), SimulationError, "max_steps"),
        ("verify_switch", lambda: tu.verify_switch(G3, G1, x0, True), ArgumentError, "t_d must be a number"),
        (
            "verify_switch",
            lambda: tu.verify_switch(G3, "G1", x0, 3.0),
            ArgumentError,
            "child must be a Controller",
        ),
        ("verify_switch", lambda: tu.verify_switch(G3, G1, x0, 3.0, horizon=-1), ArgumentError, "horizon"),
        ("verify_switch", lambda: tu.verify_switch(G3, G1, x0, 1e7), ArgumentError, "output samples"),
        (
            "transcription",
            lambda: tu.transcription(cs, x0, 3.0, t_final=2),
            ArgumentError,
            r"t_final \(2 s\) must be after t_d \(3 s\).*t_final=13",
        ),
        (
            "transcription",
            lambda: tu.transcription(cs, x0, 3.0, children="G1"),
            ArgumentError,
            "not one string",
        ),
        (
            "transcription",
            lambda: tu.transcription(cs, x0, 3.0, children=[]),
            ArgumentError,
            "names no controller",
        ),
        ("transcription", lambda: tu.transcription(["G1"], x0, 3.0), ArgumentError, r"controllers\[0\]"),
        ("transcription", lambda: tu.transcription(cs, "x0", 3.0), ArgumentError, "x0 must be"),
        ("given", lambda: tu.given(model, [1, 2]), DesignError, r"gain G: gain must be a 2x4 matrix"),
        ("given", lambda: tu.given(model, G3.gain, name=3), ArgumentError, "name must be a string"),
        ("given", lambda: tu.given("m", G3.gain), ArgumentError, "model must be a LinearModel"),
        ("lfc", lambda: tu.lfc(model, POLES, "ab"), DesignError, "w must be a sequence"),
        ("lfc", lambda: tu.lfc(model, POLES, [[np.nan, 1], [1, 1]]), DesignError, "w must be finite"),
        ("lfc", lambda: tu.lfc(model, True, []), DesignError, "poles must be text"),
        (
            "lfc_family",
            lambda: tu.lfc_family(model, POLES, count=2.5),
            ArgumentError,
            "count must be an integer",
        ),
        (
            "lfc_family",
            lambda: tu.lfc_family(model, POLES, seed=-1),
            ArgumentError,
            "seed must be at least 0",
        ),
        ("lqr", lambda: tu.lqr(model, "abc"), DesignError, "Q must be 4 numbers"),
        ("lqr", lambda: tu.lqr("m"), ArgumentError, "model must be a LinearModel"),
        ("lqr", lambda: tu.lqr(model, None, [[1, 2], [3, 4]]), DesignError, "R must be symmetric"),
        ("robust", lambda: tu.robust(model, None), DesignError, "needs poles"),
        ("robust", lambda: tu.robust(model, [1, 2, 3, 4j]), DesignError, "conjugate pairs"),
        (
            "save_controllers",
            lambda: tu.save_controllers("x", "x.toml"),
            ArgumentError,
            "controllers must be",
        ),
        ("load_aircraft", lambda: tu.load_aircraft(123), ArgumentError, "path must be"),
        ("load_controllers", lambda: tu.load_controllers(1.5), ArgumentError, "path must be"),
    ]


@pytest.fixture(scope="module")
def api(aircraft, controllers, x0):
    model = tu.linearize(aircraft, *tu.paper_reference())
    return _api_cases(aircraft, controllers, x0, model)


@pytest.mark.parametrize("i", range(38))
def test_python_api_names_the_argument(api, i):
    _, call, cls, pattern = api[i]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        with pytest.raises(cls, match=pattern) as e:
            call()
    assert isinstance(e.value, TrustUAVError)


@pytest.mark.parametrize(
    ("call", "pattern"),
    [
        (lambda: tu.trim("ac", 21.0), "aircraft must be an Aircraft"),
        (lambda: tu.linearize(None, [21, 0, 0, 0], [0, 0]), "aircraft must be"),
        (lambda: tu.monitor(None, np.zeros((2, 4))), "controller must be"),
        (lambda: tu.auxiliary_equilibrium(None), "controller must be"),
    ],
)
def test_checks_at_the_top_of_each_function_refuse_a_wrong_type(call, pattern):
    with pytest.raises(ArgumentError, match=pattern):
        call()


def test_checks_at_the_top_of_each_function_refuse_a_bad_value(aircraft, controllers):
    with pytest.raises(ArgumentError, match="airspeed must be a finite number"):
        tu.trim(aircraft, np.nan)
    with pytest.raises(ArgumentError, match=r"x: the airspeed V = 0 m/s must be positive"):
        tu.linearize(aircraft, [0, 0, 0, 0], [0, 0])
    with pytest.raises(ArgumentError, match="states must hold finite numbers"):
        tu.monitor(controllers["G3"], [[np.nan, 0, 0, 0]])
    with pytest.raises(ArgumentError, match="hold_tolerance must be zero or positive"):
        tu.auxiliary_equilibrium(controllers["G3"], hold_tolerance=-1.0)


@pytest.mark.parametrize(
    "call",
    [
        lambda ac, c: tu.trim(ac, "fast"),
        lambda ac, c: tu.linearize(ac, [21.0, 0.0], [0.0, 0.0]),
        lambda ac, c: tu.monitor(c, "states"),
        lambda ac, c: tu.auxiliary_equilibrium(c, hold_tolerance=float("nan")),
    ],
    ids=["trim", "linearize", "monitor", "auxiliary_equilibrium"],
)
def test_analysis_functions_raise_argument_errors(aircraft, controllers, call):
    with pytest.raises(ArgumentError):
        call(aircraft, controllers["G3"])


def test_error_helper_still_matches(runner):
    # cli_helpers.fails is the suite's older helper; it agrees with one_line.
    assert fails(runner, ["simulate", "--dt", "0"]).startswith("error: --dt must be positive")


def test_nul_in_a_path(runner):
    assert "has a NUL character in its name" in one_line(runner, ["aux", "--controllers=x\x00y"])
    with pytest.raises(OutputError, match="NUL character"):
        _io.check_output("a\x00b.csv")
    with pytest.raises(OutputError, match="NUL character"):
        _io.check_output_dir("a\x00b")


def test_unencodable_character_in_a_path(runner):
    """A lone surrogate (no UTF-8 bytes, so no file can have it; found by the fuzz test) is one
    clear error, not an internal one."""
    msg = "has a character ('\\ud800') the file system cannot encode in its name"
    assert msg in one_line(runner, ["aux", "--controllers=x\ud800y"])
    with pytest.raises(OutputError, match="cannot encode"):
        _io.check_output("a\ud800b.csv")
    with pytest.raises(OutputError, match="cannot encode"):
        _io.check_output_dir("a\ud800b")
