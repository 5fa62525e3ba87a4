"""Fuzzing the boundary: random strings, numbers and files into every command-line option and
every data-file key. Each run must end in exit 0 (with valid JSON, no NaN, where --json was
asked for) or exit 2 with one line ``error: ...`` on stderr (warnings aside): never a
traceback, never an internal error, never a hang.

Kept cheap: short flights, output samples capped at 1000 and design draws at 20 while the
fuzz runs (the caps are module globals of trustuav._checks, read at each call), and a
bounded number of examples per command.
"""

from __future__ import annotations

import json
import math
import os
import tempfile
import time
from contextlib import contextmanager
from importlib import resources
from pathlib import Path
from unittest import mock

import pytest
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

from trustuav import _checks as _validate
from trustuav._io import tomllib
from trustuav.cli import app

FUZZ = settings(
    max_examples=40,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture],
    database=None,
)

SPECIAL = [
    "1", "3", "nan", "inf", "-inf", "-1", "0", "1e-300", "1e300", "", " ", "1,2", "1;2", "1,2,3,4",
    "21,0,0,0", "[/]", "[bold red]x", ":smile:", "-5±5.5j,-2±2.5j", "-5+5.5j", "G1", "G3", "G1@3",
    "G1@nan", "theta=0:1", "theta=a:b", "V=5:", "paper", "trim", "lfc", "robust", "lqr", "check",
    "saturate", "ignore", "KNV0", "YT", "1,0;0,1", "0.01", "1e-7", "1e6", "G1,G4", ",", "G1,G1",
]  # fmt: skip
VALUES = st.one_of(
    st.floats(0.05, 30).map(lambda v: f"{v:.3g}"),
    st.sampled_from(SPECIAL),
    st.text(max_size=12),
    st.floats(allow_nan=True, allow_infinity=True).map(repr),
    st.floats(-50, 50).map(lambda v: f"{v:.3g}"),
    st.integers(-(10**20), 10**20).map(str),
    st.lists(st.floats(-30, 30).map(lambda v: f"{v:.3g}"), min_size=1, max_size=5).map(",".join),
)
# A file name inside the fuzz's own folder: any character but the separator.
NAMES = st.one_of(
    st.sampled_from(["out.csv", "out.png", "out.txt", "c.toml", "sub/dir/x.png", "..", ".", "exists.csv"]),
    st.text(st.characters(blacklist_characters="/"), min_size=1, max_size=10),
)

# command -> (base arguments, {option: kind}), kind "value" or "path"; flags separately.
COMMANDS = {
    "trim": ([], {"--airspeed": "value", "--gamma": "value", "--aircraft": "path"}, ["--json"]),
    "linearize": (
        [],
        {"--at": "value", "--airspeed": "value", "--gamma": "value", "--aircraft": "path"},
        ["--json"],
    ),
    "design": (
        ["--poles=-5±5.5j,-2±2.5j"],
        {
            "--poles": "value",
            "--method": "value",
            "--count": "value",
            "--seed": "value",
            "--robust-method": "value",
            "--q": "value",
            "--r": "value",
            "--save": "path",
        },
        ["--json", "--best", "--allow-unstable", "--force"],
    ),
    "aux": ([], {"--controllers": "path", "--hold-tol": "value"}, ["--json"]),
    "simulate": (
        ["--t-final=0.5"],
        {
            "--controller": "value",
            "--switch": "value",
            "--x0": "value",
            "--t-final": "value",
            "--dt": "value",
            "--at": "value",
            "--bound": "value",
            "--rtol": "value",
            "--atol": "value",
            "--max-steps": "value",
            "--csv": "path",
            "--plot": "path",
            "--controllers": "path",
        },
        ["--json", "--saturate", "--force"],
    ),
    "trust": (
        ["--parent=G3", "--t-d=1", "--horizon=2", "--t-final=3"],
        {
            "--parent": "value",
            "--children": "value",
            "--t-d": "value",
            "--x0": "value",
            "--horizon": "value",
            "--t-final": "value",
            "--input-policy": "value",
        },
        ["--json", "--auto"],
    ),
}


@contextmanager
def _cheap():
    """Caps lowered, and the working directory a fresh folder (relative output paths land there)."""
    cwd = os.getcwd()
    with (
        mock.patch.object(_validate, "MAX_SAMPLES", 1000),
        mock.patch.object(_validate, "MAX_COUNT", 20),
        tempfile.TemporaryDirectory() as d,
    ):
        folder = Path(d)
        (folder / "exists.csv").write_text("keep\n", encoding="utf-8")
        os.chdir(folder)
        try:
            yield folder
        finally:
            os.chdir(cwd)


def _no_nan(text: str):
    def bad(c):
        raise AssertionError(f"{c} in JSON output")

    return json.loads(text, parse_constant=bad)


def check_outcome(runner, args, *, wants_json: bool | None = None):
    """Exit 0 with valid JSON (if --json), or exit 2 with one error line; nothing else."""
    t = time.monotonic()
    res = runner.invoke(app, args)
    took = time.monotonic() - t
    assert took < 20, f"{args} took {took:.1f} s"
    err = res.stderr
    assert "Traceback" not in err and "internal error" not in err, (args, err)
    if res.exit_code == 0:
        if wants_json if wants_json is not None else "--json" in args:
            _no_nan(res.stdout)
        return res
    assert res.exit_code == 2, (args, res.exit_code, res.stdout[-500:], err, res.exception)
    lines = [ln for ln in err.splitlines() if ln.strip()]
    errors = [ln for ln in lines if ln.startswith("error: ")]
    assert len(errors) == 1, (args, err)
    assert all(ln.startswith(("error: ", "warning: ")) for ln in lines), (args, err)
    return res


@st.composite
def invocations(draw, command: str, folder: Path):
    base, options, flags = COMMANDS[command]
    chosen = draw(st.lists(st.sampled_from(sorted(options)), min_size=1, max_size=3, unique=True))
    args = [command, *base]
    for opt in chosen:
        if options[opt] == "path":
            value = str(folder / draw(NAMES)) if draw(st.booleans()) else draw(VALUES)
        else:
            value = draw(VALUES)
        args.append(f"{opt}={value}")
    args += draw(st.lists(st.sampled_from(flags), unique=True, max_size=len(flags)))
    return args


@pytest.mark.parametrize("command", sorted(COMMANDS))
def test_fuzz_options(runner, command):
    with _cheap() as folder:

        @FUZZ
        @given(invocations(command, folder))
        def run(args):
            check_outcome(runner, args)

        run()


# --------------------------------------------------------------------------- data files
def _toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, int):
        return str(v)
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, list):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{json.dumps(k)} = {_toml_value(x)}" for k, x in v.items()) + "}"
    raise TypeError(v)


def _toml(doc: dict) -> str:
    """A small TOML writer for the two data formats: scalars, arrays, tables of tables."""
    out, tables = [], []
    for k, v in doc.items():
        (tables if isinstance(v, dict) else out).append((k, v))
    lines = [f"{json.dumps(k)} = {_toml_value(v)}" for k, v in out]

    def table(prefix, d):
        scal = [(k, v) for k, v in d.items() if not isinstance(v, dict)]
        subs = [(k, v) for k, v in d.items() if isinstance(v, dict)]
        lines.append(f"[{prefix}]")
        lines.extend(f"{json.dumps(k)} = {_toml_value(v)}" for k, v in scal)
        for k, v in subs:
            table(f"{prefix}.{json.dumps(k)}", v)

    for k, v in tables:
        table(json.dumps(k), v)
    return "\n".join(lines) + "\n"


SCALARS = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.floats(-100, 100),
    st.integers(-(10**6), 10**6),
    st.booleans(),
    st.text(max_size=8),
    st.sampled_from([0.0, -0.0, 1e-300, 1e300, -1.0, 0.5]),
)
TOML_VALUES = st.one_of(
    SCALARS,
    st.lists(SCALARS, max_size=10),
    st.lists(st.lists(st.floats(-10, 10), max_size=5), max_size=3),
    st.dictionaries(st.text(max_size=5), SCALARS, max_size=2),
)


def _paths(d, prefix=()):
    for k, v in d.items():
        yield (*prefix, k)
        if isinstance(v, dict):
            yield from _paths(v, (*prefix, k))


NUDGES = {
    int: st.one_of(
        st.integers(-3, 10), st.integers(-(10**7), 10**7), st.sampled_from([10**9, 10**12, 2**63 - 1])
    ),
    float: st.one_of(
        st.floats(-50, 50),
        st.floats(allow_nan=True, allow_infinity=True),
        st.sampled_from([0.0, 1e-12, 1e12]),
    ),
}


@st.composite
def mutated(draw, base: dict, values=TOML_VALUES, *, nudge: bool = False):
    """``base`` with 1 to 3 keys set to random values, dropped or added; with ``nudge``, a
    number may also be set to another number of its type (a huge one, 0, a negative one, NaN),
    so that more of the files get past the schema to the checks of sizes and ranges."""
    doc = json.loads(json.dumps(base, allow_nan=True))  # a deep copy
    for _ in range(draw(st.integers(1, 3))):
        paths = list(_paths(doc))
        path = draw(st.sampled_from(paths)) if paths else ("x",)
        parent = doc
        for k in path[:-1]:
            parent = parent[k]
        action = draw(
            st.sampled_from(["set", "set", "set", "delete", "add"] + ["nudge"] * (4 if nudge else 0))
        )
        kind = type(parent.get(path[-1]))
        if action == "nudge" and kind in NUDGES:
            parent[path[-1]] = draw(NUDGES[kind])
        elif action == "nudge":
            continue
        elif action == "delete":
            parent.pop(path[-1], None)
        elif action == "add":
            parent[draw(st.text(min_size=1, max_size=6))] = draw(values)
        else:
            parent[path[-1]] = draw(values)
    return doc


AIRCRAFT = tomllib.loads((resources.files("trustuav") / "data" / "langelaan-mav.toml").read_text("utf-8"))
CONTROLLERS = {
    "reference": {"x": [21.021, 0.0, 0.0, 0.0], "u": [0.0163, 0.0]},
    "controllers": {
        "G3": {
            "gain": [[0.0054, -0.1911, -0.2758, 0.1415], [-0.9719, -1.5841, -1.2641, 0.0489]],
            "poles": ["-4+7.5j", "-4-7.5j", "-2+2.5j", "-2-2.5j"],
            "method": "given",
        }
    },
}


def test_toml_writer_round_trips():
    assert tomllib.loads(_toml(AIRCRAFT)) == AIRCRAFT
    assert tomllib.loads(_toml(CONTROLLERS)) == CONTROLLERS


def test_fuzz_aircraft_file(runner):
    with _cheap() as folder:

        @FUZZ
        @given(mutated(AIRCRAFT))
        def run(doc):
            p = folder / "aircraft.toml"
            p.write_text(_toml(doc), encoding="utf-8")
            check_outcome(runner, ["trim", "--aircraft", str(p), "--json"])

        run()


def test_fuzz_controller_file(runner):
    with _cheap() as folder:

        @FUZZ
        @given(mutated(CONTROLLERS), st.sampled_from(["aux", "simulate"]))
        def run(doc, command):
            p = folder / "controllers.toml"
            p.write_text(_toml(doc), encoding="utf-8")
            extra = ["--t-final=0.5"] if command == "simulate" else []
            names = list(doc.get("controllers", {})) if isinstance(doc.get("controllers"), dict) else []
            if command == "simulate" and names:
                extra.append(f"--controller={names[0]}")
            check_outcome(runner, [command, "--controllers", str(p), *extra, "--json"])

        run()


@FUZZ
@given(st.binary(max_size=300), st.sampled_from(["trim --aircraft", "aux --controllers"]))
def test_fuzz_raw_bytes(runner, data, command):
    with tempfile.TemporaryDirectory() as d:
        p = Path(d) / "data.toml"
        p.write_bytes(data)
        check_outcome(runner, [*command.split(), str(p), "--json"])


# --------------------------------------------------------------------------- sweeps, missions, libraries
# Mutated valid files (keys dropped, added or set to wrong types, huge numbers, NaN) of the three
# kinds the shell reads besides the aircraft and controller files. Kept cheap: a sweep's chunks
# are faked (no flight program to compile) and at most 100 switches; a mission flies 0.3 s and
# draws no pictures; a library has two members.
HUGE = st.sampled_from([10**12, 2**63 - 1, -(2**63), 10**30, 1e308, -1e308, 1e-320, float("nan")])
FILE_VALUES = st.one_of(TOML_VALUES, HUGE)
FILE_FUZZ = settings(FUZZ, max_examples=20)

SWEEP = {
    "aircraft": "default",
    "controllers": "paper",
    "pairs": ["G3>G1", "G3>G4"],
    "t_d": [1.0, 3.0],
    "horizon": 10.0,
    "input_policy": "check",
    "chunk_size": 4,
    "samples_per_flight": 5,
    "sample_spacing": "quadratic",
    "solver": "tsit5",
    "max_steps": 20000,
    "tolerances": {"rtol": 1e-9, "atol": 1e-11, "convergence": 1e-4},
    "initial_conditions": {
        "kind": "grid",
        "V": 21.021,
        "alpha": {"start": -0.02, "stop": 0.02, "num": 3},
        "theta": [0.0001],
        "q": [-0.1, 0.0001],
    },
}
UNIFORM = {"kind": "uniform", "lower": [21.0, 0.0, 0.0, 0.0], "upper": [21.05, 0.01, 0.01, 0.01], "count": 5}
MISSION = {
    "name": "fuzz",
    "controllers": "paper",
    "initial_fcm": "G3",
    "x0": [21.021, 0.0002, 0.0001, 0.0001],
    "position0": [0.0, 100.0],
    "duration": 0.5,
    "control_period": 0.1,
    "limits": {"CT": [0.0, math.inf], "delta_e": [-0.35, 0.35], "policy": "check"},
    "verification": {"horizon": 2.0, "samples": 5, "recheck": 1.0, "timeout": 6.0},
    "uncertainty": {"variants": 1, "seed": 0, "wind": {"V": 0.0, "gust_V": 0.0}},
    "instructions": [],  # none: a request would compile the verification program, minutes cold
}
_SHIPPED = tomllib.loads((resources.files("trustuav") / "data" / "fcm-library.toml").read_text("utf-8"))
LIBRARY = {
    "reference": _SHIPPED["reference"],
    "controllers": {k: _SHIPPED["controllers"][k] for k in ("hold", "climb2")},
}


def test_file_bases_round_trip():
    for doc in (SWEEP, MISSION, LIBRARY):
        assert tomllib.loads(_toml(doc)) == doc


@contextmanager
def _no_flights():
    """A sweep's chunks faked and its size capped at 100 switches; a mission flown for 0.3 s at
    most and drawn without pictures."""
    import dataclasses

    from fake_sweep import no_flights
    from trustuav.supervisor import mission as mission_module
    from trustuav.supervisor import report as report_module
    from trustuav.sweep import config as config_module

    real = mission_module.run_mission

    def short(m, **kwargs):
        spec = m.spec.model_copy(update={"duration": min(m.spec.duration, 0.3)})
        return real(dataclasses.replace(m, spec=spec), **kwargs)

    with (
        no_flights(),
        mock.patch.object(config_module, "MAX_SWITCHES", 100),
        mock.patch.object(mission_module, "run_mission", short),
        mock.patch.object(report_module, "_png", lambda fig: b""),
        mock.patch.object(report_module, "flight_path_figure", lambda result: None),
        mock.patch.object(report_module, "controls_figure", lambda result: None),
    ):
        yield


def _sweep_args(folder: Path, doc: dict) -> list[str]:
    p = folder / "sweep.toml"
    p.write_text(_toml(doc), encoding="utf-8")
    return ["sweep", str(p), "--out", str(folder / "r.nc"), "--force", "--no-progress", "--json"]


def _mission_args(folder: Path, doc: dict) -> list[str]:
    p = folder / "mission.toml"
    p.write_text(_toml(doc), encoding="utf-8")
    return ["mission", str(p), "--out", str(folder / "out"), "--force", "--json"]


def _library_args(folder: Path, doc: dict, command: str) -> list[str]:
    lib = folder / "library.toml"
    lib.write_text(_toml(doc), encoding="utf-8")
    if command == "library matrix":
        return ["library", "matrix", str(lib), "--t-d", "1", "--json"]
    if command == "aux":
        return ["aux", "--controllers", str(lib), "--json"]
    names = list(doc["controllers"]) if isinstance(doc.get("controllers"), dict) else []
    first = names[0] if names and isinstance(names[0], str) else "hold"
    return _mission_args(folder, {"controllers": str(lib), "initial_fcm": first, "duration": 0.3})


def _base_runs(runner, args) -> None:
    """The unmutated file is valid: it runs to exit 0 (and compiles, outside the fuzz's time
    limit, what the valid mutants fly)."""
    res = runner.invoke(app, args)
    assert res.exit_code == 0, (args, res.stderr, res.exception)
    _no_nan(res.stdout)


def test_fuzz_sweep_config(runner):
    with _cheap() as folder, _no_flights():
        _base_runs(runner, _sweep_args(folder, SWEEP))

        @FILE_FUZZ
        @given(
            st.one_of(
                mutated(SWEEP, FILE_VALUES, nudge=True),
                mutated({**SWEEP, "initial_conditions": UNIFORM}, FILE_VALUES, nudge=True),
            )
        )
        def run(doc):
            event(f"exit {check_outcome(runner, _sweep_args(folder, doc)).exit_code}")
            # merged and removed, or refused before it was made: no part folder is left
            assert not (folder / "r.nc.parts").exists()

        run()


def test_fuzz_mission_file(runner):
    with _cheap() as folder, _no_flights():
        _base_runs(runner, _mission_args(folder, MISSION))

        @FILE_FUZZ
        @given(mutated(MISSION, FILE_VALUES, nudge=True))
        def run(doc):
            event(f"exit {check_outcome(runner, _mission_args(folder, doc)).exit_code}")
            assert not [q.name for q in folder.iterdir() if q.name.startswith(".out.")]  # no staging left

        run()


LIBRARY_COMMANDS = ("library matrix", "mission", "aux")


def test_fuzz_library_file(runner):
    with _cheap() as folder, _no_flights():
        for command in LIBRARY_COMMANDS:
            _base_runs(runner, _library_args(folder, LIBRARY, command))

        @FILE_FUZZ
        @given(mutated(LIBRARY, FILE_VALUES, nudge=True), st.sampled_from(LIBRARY_COMMANDS))
        def run(doc, command):
            event(f"{command}: exit {check_outcome(runner, _library_args(folder, doc, command)).exit_code}")

        run()


@FUZZ
@given(
    st.binary(max_size=300),
    st.sampled_from(["sweep", "mission", "library matrix", "library build", "sweep-report"]),
)
def test_fuzz_raw_bytes_into_the_new_files(runner, data, command):
    with tempfile.TemporaryDirectory() as d:
        p = Path(d) / "data.toml"
        p.write_bytes(data)
        out = {"sweep": "r.nc", "mission": "out", "library build": "lib.toml", "sweep-report": "rep"}
        args = [*command.split(), str(p)] + (["--out", str(Path(d) / out[command])] if command in out else [])
        res = check_outcome(runner, [*args, "--json"])
        assert res.exit_code == 2  # 300 random bytes are no sweep, mission, spec, library or result
