"""Progress of the long commands: the library's ``on_phase(phase, done, total)`` callbacks, and
the command line's display of them on stderr (one plain line per phase where stderr is not a
terminal, as under CliRunner; a rich line on a terminal; nothing under ``--json``)."""

from __future__ import annotations

import io
import json
import time
from pathlib import Path

import pytest
from rich.console import Console

from trustuav.cli import app
from trustuav.cli._progress import Phases, count_text, seconds_text
from trustuav.errors import TrustUAVError

SHORT_MISSION = """
name = "short"
controllers = "paper"
initial_fcm = "G3"
duration = 3.0
control_period = 0.1

[verification]
horizon = 10.0
samples = 26

[[instructions]]
at = 1.0
do = "climb"
"""

# the shapes of tests/test_sweep.py's TINY sweep: its chunk program compiles once for both files
TINY_SWEEP = """
t_d = [1.0, 3.0]
horizon = 10.0
chunk_size = 4
samples_per_flight = 21
input_policy = "check"
[initial_conditions]
kind = "grid"
V = 21.021
alpha = {start = -0.02, stop = 0.02, num = 3}
theta = [0.0001]
q = [-0.1, 0.0001]
"""


class Recorder:
    """An ``on_phase`` that keeps every call."""

    def __init__(self):
        self.calls: list[tuple] = []

    def __call__(self, phase, done, total):
        assert isinstance(phase, str) and phase
        self.calls.append((phase, done, total))

    def phases(self) -> list[str]:
        return list(dict.fromkeys(p for p, _, _ in self.calls))


def _counts_are_sane(calls) -> None:
    for phase, done, total in calls:
        assert (done is None) == (total is None), phase
        if done is not None:
            assert 0 <= done <= total, (phase, done, total)


def _index(phases: list[str], words: str) -> int:
    return next(i for i, p in enumerate(phases) if words in p)


@pytest.fixture
def mission_file(tmp_path) -> Path:
    p = tmp_path / "short.toml"
    p.write_text(SHORT_MISSION, encoding="utf-8")
    return p


# --------------------------------------------------------------------------- the library
def test_run_mission_reports_the_compile_then_simulated_time(mission_file):
    from trustuav.supervisor.mission import run_mission

    rec = Recorder()
    res = run_mission(mission_file, on_phase=rec)
    assert rec.calls[0][0].startswith("compiling the flight program")
    flying = [(d, t) for p, d, t in rec.calls if p == "flying the mission"]
    assert flying and all(t == 3.0 for _, t in flying)
    times = [d for d, _ in flying]
    assert times == sorted(times) and times[0] > 0 and times[-1] == 3.0
    _counts_are_sane(rec.calls)
    assert res.completed
    # the callback changes nothing
    plain = run_mission(mission_file)
    assert (plain.time == res.time).all() and (plain.states == res.states).all()


def test_synthesize_reports_its_phases_in_order():
    from trustuav.model.aircraft import Aircraft
    from trustuav.synthesis import synthesize

    rec = Recorder()
    r = synthesize(Aircraft.default(), 0.01, multistart=1, on_phase=rec)
    ph = rec.phases()
    order = [
        _index(ph, "trim sweep"),
        _index(ph, "prescreening 256 draws"),
        _index(ph, "local searches"),
        _index(ph, "checking the result"),
    ]
    assert order == sorted(order)
    _counts_are_sane(rec.calls)
    assert abs(r.fcm.gamma - 0.01) < 1e-4


@pytest.mark.parametrize("bad", [3, "x", object()])
def test_on_phase_must_be_callable_and_is_named(bad, mission_file, tmp_path):
    from trustuav.controllers.files import paper_controllers
    from trustuav.model.aircraft import Aircraft
    from trustuav.supervisor.mission import run_mission
    from trustuav.sweep.reporting import report
    from trustuav.synthesis import synthesize, synthesize_child
    from trustuav.synthesis.library import build_library

    ac = Aircraft.default()
    calls = [
        lambda: synthesize(ac, 0.01, on_phase=bad),
        lambda: synthesize_child(paper_controllers(ac)["G3"], 0.01, on_phase=bad),
        lambda: build_library(on_phase=bad),
        lambda: run_mission(mission_file, on_phase=bad),
        lambda: report(tmp_path / "none.nc", tmp_path / "out", on_phase=bad),
    ]
    for call in calls:
        with pytest.raises(TrustUAVError, match="on_phase"):
            call()


# --------------------------------------------------------------------------- the display
NOW = {"TRUSTUAV_PROGRESS_DELAY": "0"}
"""Phases printed at once off a terminal (else only once a command has run 2 s)."""


def test_display_prints_one_plain_line_per_phase_off_a_terminal(monkeypatch):
    monkeypatch.setenv("TRUSTUAV_PROGRESS_DELAY", "0")
    buf = io.StringIO()
    p = Phases(Console(file=buf, force_terminal=False, width=200))
    p.start()
    p("compiling", None, None)
    for k in range(5):
        p("local searches", k, 5)
    p("drawing figures", 0, 2)
    p.stop()
    assert buf.getvalue().splitlines() == ["compiling…", "local searches…", "drawing figures…"]


def test_display_off_a_terminal_waits_for_the_delay(monkeypatch):
    """A quick command prints no phase (a quick failure stays one line); a long phase is
    printed when the delay is up, and every phase after it at once."""
    monkeypatch.setenv("TRUSTUAV_PROGRESS_DELAY", "0.3")
    buf = io.StringIO()
    p = Phases(Console(file=buf, force_terminal=False, width=200))
    p.start()
    p("quick", None, None)
    p.stop()
    assert buf.getvalue() == ""

    p = Phases(Console(file=buf, force_terminal=False, width=200))
    p.start()
    p("compiling", None, None)
    for _ in range(100):
        if buf.getvalue():
            break
        time.sleep(0.05)
    p("flying", 1.0, 3.0)
    p.stop()
    assert buf.getvalue().splitlines() == ["compiling…", "flying…"]


def test_display_on_a_terminal_shows_the_phase_and_its_count():
    buf = io.StringIO()
    p = Phases(Console(file=buf, force_terminal=True, width=200), counter=seconds_text)
    p.start()
    p("compiling the flight program", None, None)
    p("flying the mission", 40.0, 140.0)
    p.bar.refresh()
    p.stop()
    text = buf.getvalue()
    assert "flying the mission" in text and "t = 40.0 of 140 s" in text


def test_count_text():
    assert count_text("x", 3, 8) == "3/8"
    assert count_text("x", None, None) == ""
    assert count_text("x", 1.25, 70.0) == "1.2 of 70"
    assert seconds_text("x", 40.0, 140) == "t = 40.0 of 140 s"


# --------------------------------------------------------------------------- the commands
def test_mission_command_shows_phases_and_is_quiet_under_json(runner, mission_file, tmp_path):
    out = tmp_path / "m"
    res = runner.invoke(app, ["mission", str(mission_file), "--out", str(out)], env=NOW)
    assert res.exit_code == 0, (res.output, res.exception)
    err = res.stderr.splitlines()
    # the mission file is loaded and checked before the first phase line (a bad one is one error line)
    assert not any("loading the mission" in line for line in err)
    compiling = _index(err, "compiling the flight program")
    flying = _index(err, "flying the mission")
    writing = _index(err, "writing the log")
    assert compiling < flying < writing
    assert "compiling" not in res.stdout and "flying the mission" not in res.stdout

    res = runner.invoke(app, ["mission", str(mission_file), "--out", str(out), "--force", "--json"], env=NOW)
    assert res.exit_code == 0, (res.output, res.exception)
    assert res.stderr == ""
    assert json.loads(res.stdout)["mission"] == "short"


def test_synthesize_command_shows_phases_and_is_quiet_under_json(runner):
    args = ["synthesize", "--gamma", "0.01", "--multistart", "1", "--cover", "none"]
    res = runner.invoke(app, args, env=NOW)
    assert res.exit_code == 0, (res.output, res.exception)
    assert "prescreening 256 draws" in res.stderr and "local searches" in res.stderr
    assert "prescreening" not in res.stdout

    res = runner.invoke(app, [*args, "--json"], env=NOW)
    assert res.exit_code == 0, (res.output, res.exception)
    assert res.stderr == ""
    assert abs(json.loads(res.stdout)["gamma_target"] - 0.01) < 1e-12


@pytest.mark.slow
def test_sweep_names_the_first_chunks_compile_and_the_report_its_figures(runner, tmp_path):
    cfg = tmp_path / "tiny.toml"
    cfg.write_text(TINY_SWEEP, encoding="utf-8")
    nc = tmp_path / "tiny.nc"
    res = runner.invoke(app, ["sweep", str(cfg), "--out", str(nc)])
    assert res.exit_code == 0, (res.output, res.exception)
    assert "compiling the sweep program (first chunk)" in res.stderr

    res = runner.invoke(app, ["sweep-report", str(nc), "--out", str(tmp_path / "rep")], env=NOW)
    assert res.exit_code == 0, (res.output, res.exception)
    err = res.stderr.splitlines()
    # the result is read and checked before the first phase line (a bad one is one error line)
    assert not any(line.startswith("reading") for line in err) and _index(err, "drawing figures") >= 0

    res = runner.invoke(app, ["sweep", str(cfg), "--out", str(nc), "--force", "--json"], env=NOW)
    assert res.exit_code == 0, (res.output, res.exception)
    assert res.stderr == "" and json.loads(res.stdout)["chunks"] == 2
    res = runner.invoke(
        app, ["sweep-report", str(nc), "--out", str(tmp_path / "rep"), "--force", "--json"], env=NOW
    )
    assert res.exit_code == 0, (res.output, res.exception)
    assert res.stderr == "" and "figures" in json.loads(res.stdout)
