"""Every public function refuses a bad argument with the project's own error, naming it.

The walk goes over ``trustuav.__all__`` by :mod:`inspect`: for each function, each parameter
is given, one at a time, a value of the wrong type, NaN, inf and an array of the wrong shape,
with every other argument valid (:data:`VALID`). Each call must raise a
:class:`~trustuav.errors.TrustUAVError` whose message names that parameter, before any
work: never numpy's or JAX's bare errors, never a silent NaN.
"""

from __future__ import annotations

import inspect
import sys
from importlib import resources

import numpy as np
import pytest

import trustuav as tu
from trustuav.errors import TrustUAVError

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

BAD = {
    "a wrong type": object(),
    "NaN": float("nan"),
    "inf": float("inf"),
    "a wrong shape": np.zeros((3, 3, 3)),
}

ALIASES = {("parse_poles", "text"): "poles"}
"""Where a message names the argument as its callers know it: ``parse_poles`` parses the
``poles`` of every design function."""


@pytest.fixture(scope="module")
def world():
    ac = tu.load_aircraft()
    cs = tu.paper_controllers(ac)
    x_ref, u_ref = tu.paper_reference()
    return {"ac": ac, "cs": cs, "model": tu.linearize(ac, x_ref, u_ref), "x0": tu.paper_x0()}


def _valid(w, tmp_path) -> dict:
    """A valid call of each public function: name -> keyword arguments."""
    ac, cs, model, x0 = w["ac"], w["cs"], w["model"], w["x0"]
    G3 = cs["G3"]
    poles = "-5±5.5j,-2±2.5j"
    return {
        "auxiliary_equilibrium": dict(controller=G3, hold_tolerance=1e-3, tol=1e-10),
        "choose_parent": dict(sigma_max={"G1": 0.9, "G3": 0.16}),
        "classify_fcm": dict(gamma=0.01, tol=1e-3),
        "error_matrix": dict(controller=G3, x=x0),
        "given": dict(model=model, gain=G3.gain, name="G", poles=None, allow_unstable=False),
        "lfc": dict(model=model, poles=poles, w=[1.0, 0.5, 0.2, 1.0], name="L", allow_unstable=False),
        "lfc_family": dict(
            model=model, poles=poles, count=2, seed=0, best=False, name="L", allow_unstable=False
        ),
        "linearize": dict(aircraft=ac, x=x0, u=[0.0163, 0.0]),
        "load_aircraft": dict(path=None),
        "load_controllers": dict(path="paper", aircraft=ac, allow_unstable=False),
        "lqr": dict(model=model, Q=np.eye(4), R=np.eye(2), name="LQR"),
        "monitor": dict(controller=G3, states=np.array([x0, x0]), time=np.array([0.0, 1.0])),
        "monitor_trajectory": dict(trajectory=tu.simulate(ac, G3, x0, 0.5)),
        "paper_controllers": dict(aircraft=ac),
        "parse_poles": dict(text=poles),
        "robust": dict(model=model, poles=poles, method="YT", name="R", allow_unstable=False),
        "save_controllers": dict(controllers=[G3], path=tmp_path / "c.toml", overwrite=False),
        "simulate": dict(
            aircraft=ac,
            controller=G3,
            x0=x0,
            t_final=1.0,
            switches=[(cs["G1"], 0.5)],
            t0=0.0,
            timepts=None,
            dt=0.1,
            extra_times=[0.25],
            rtol=1e-9,
            atol=1e-11,
            saturate=False,
            state_bounds=None,
            position0=(0.0, 0.0),
            solver="tsit5",
            max_steps=200_000,
        ),
        "simulate_many": dict(
            aircraft=ac,
            controllers=[G3],
            x0s=[x0],
            t_final=1.0,
            timepts=None,
            dt=0.1,
            rtol=1e-9,
            atol=1e-11,
            saturate=False,
            solver="tsit5",
            max_steps=200_000,
        ),
        "transcription": dict(
            controllers=cs,
            x0=x0,
            t_d=1.0,
            parent="G3",
            children=["G1"],
            t_final=2.0,
            horizon=1.0,
            input_policy="check",
            dt=0.1,
        ),
        "trim": dict(aircraft=ac, airspeed=21.0, gamma=0.0, tol=1e-10),
        "verify_switch": dict(
            parent=G3,
            child=cs["G1"],
            x0=x0,
            t_d=1.0,
            horizon=1.0,
            tol=1e-4,
            input_policy="check",
            dt=0.1,
            child_fcm=None,
        ),
        "verify_switches": dict(
            parent=G3,
            children=[cs["G1"]],
            x0=x0,
            t_d=1.0,
            horizon=1.0,
            tol=1e-4,
            input_policy="check",
            dt=0.1,
            child_fcms=None,
        ),
    }


FUNCTIONS = sorted(
    n
    for n in tu.__all__
    if inspect.isfunction(getattr(tu, n)) and n not in ("paper_values", "paper_reference", "paper_x0")
)
"""The public functions with arguments (the three paper_* getters take none)."""

CASES = [
    (fn, p, what) for fn in FUNCTIONS for p in inspect.signature(getattr(tu, fn)).parameters for what in BAD
]


def test_every_public_function_has_a_valid_call(world, tmp_path):
    valid = _valid(world, tmp_path)
    assert sorted(valid) == FUNCTIONS
    for fn in FUNCTIONS:
        assert sorted(valid[fn]) == sorted(inspect.signature(getattr(tu, fn)).parameters), fn


@pytest.mark.parametrize(("fn", "param", "what"), CASES, ids=[f"{f}-{p}-{w}" for f, p, w in CASES])
def test_a_bad_argument_is_named(world, tmp_path, fn, param, what):
    kwargs = _valid(world, tmp_path)[fn]
    kwargs[param] = BAD[what]
    with pytest.raises(TrustUAVError) as e:
        getattr(tu, fn)(**kwargs)
    named = ALIASES.get((fn, param), param)
    assert named in str(e.value), f"{fn}({param}={what}) raised {type(e.value).__name__}: {e.value}"


# --------------------------------------------------------------------------- public methods
def _public_classes() -> list[str]:
    return sorted(
        n
        for n in tu.__all__
        if inspect.isclass(getattr(tu, n)) and not issubclass(getattr(tu, n), (BaseException, Warning))
    )


def _method_params(cls, name: str) -> list[str]:
    """The parameters a caller passes: ``self`` and ``cls`` left out."""
    params = list(inspect.signature(getattr(cls, name)).parameters)
    return params[1:] if inspect.isfunction(inspect.getattr_static(cls, name)) else params


METHODS = sorted(
    (c, a)
    for c in _public_classes()
    for a in dir(getattr(tu, c))
    if not a.startswith("_")
    and callable(getattr(getattr(tu, c), a))
    and not isinstance(inspect.getattr_static(getattr(tu, c), a), property)
    and _method_params(getattr(tu, c), a)
)
"""Every public method with arguments of every public class (``to_dict``, ``summary``,
``to_control`` and ``Aircraft.default`` take none)."""


def _valid_methods(w, tmp_path) -> dict:
    """A valid call of each public method: (class, method) -> (object, keyword arguments)."""
    from trustuav.model.aircraft import AircraftFile

    ac, cs, x0 = w["ac"], w["cs"], w["x0"]
    G3 = cs["G3"]
    raw = tomllib.loads(
        (resources.files("trustuav") / "data" / "langelaan-mav.toml").read_text(encoding="utf-8")
    )
    traj = tu.simulate(ac, G3, x0, 0.5, dt=0.25)
    mon = tu.monitor(G3, np.array([x0, x0]), np.array([0.0, 1.0]))
    return {
        ("Aircraft", "dynamics"): (ac, dict(x=x0, u=[0.0163, 0.0])),
        ("Aircraft", "envelope_violation"): (ac, dict(x=x0)),
        ("Aircraft", "from_file_model"): (tu.Aircraft, dict(f=AircraftFile.model_validate(raw), source="x")),
        ("Aircraft", "input_violation"): (ac, dict(u=[0.0163, 0.0])),
        ("Aircraft", "kinematics"): (tu.Aircraft, dict(x=x0)),
        ("Aircraft", "stop_reason"): (
            ac,
            dict(status=5, bound=6, x=x0, x_lo=[-np.inf, -np.inf, -0.01, -np.inf], x_hi=[np.inf] * 4),
        ),
        ("Controller", "control"): (G3, dict(x=x0)),
        ("Monitor", "at"): (mon, dict(t=1.0)),
        ("Trajectory", "plot"): (traj, dict(fig=None)),
        ("Trajectory", "sample"): (traj, dict(times=[0.25])),
        ("Trajectory", "segment"): (traj, dict(name="G3")),
        ("Trajectory", "to_csv"): (traj, dict(path=tmp_path / "t.csv", overwrite=False)),
    }


METHOD_CASES = [
    (c, m, p, what) for c, m in METHODS for p in _method_params(getattr(tu, c), m) for what in BAD
]

UNCHECKED = {
    ("Aircraft", "dynamics"): "x and u are not checked: a bare TypeError, IndexError or ValueError "
    "from engine/_dynamics.py",
    ("Aircraft", "envelope_violation"): "x is not checked: a bare TypeError or ValueError, and NaN "
    "or inf pass silently",
    ("Aircraft", "from_file_model"): "f is not checked (a bare AttributeError) and source is not "
    "checked at all (anything passes)",
    ("Aircraft", "input_violation"): "u is not checked: a bare TypeError or ValueError, and NaN or "
    "inf pass silently",
    ("Aircraft", "kinematics"): "x is not checked: a bare TypeError, and a wrong shape passes",
    ("Aircraft", "stop_reason"): "no argument is checked: bare TypeError, ValueError or "
    "OverflowError from int()/float()/format, or the bad value passes",
    ("Controller", "control"): "x is not checked: a bare TypeError or ValueError, and NaN or inf "
    "give a NaN or inf command silently",
    ("Monitor", "at"): "t is not checked: a bare TypeError or ValueError, and NaN or inf a bare KeyError",
    ("Trajectory", "plot"): "fig is not checked: a bare AttributeError from matplotlib",
    ("Trajectory", "sample"): "times is not checked: a bare TypeError, and a wrong shape passes",
    ("Trajectory", "segment"): "name is not checked: a bare KeyError or ValueError",
    ("Trajectory", "to_csv"): "path is not checked (a bare TypeError) and overwrite is not "
    "checked (anything truthy passes, an array a bare ValueError)",
}
"""Public methods whose bad arguments are not refused with a TrustUAVError naming them today
(found by this walk; every one of their cases fails now, so they are strict xfails)."""

METHOD_XFAIL: dict[tuple[str, str, str, str], str] = {
    case: UNCHECKED[case[0], case[1]] for case in METHOD_CASES if (case[0], case[1]) in UNCHECKED
}


def _call(obj, method, kwargs):
    import matplotlib.pyplot as plt

    try:
        return getattr(obj, method)(**kwargs)
    finally:
        plt.close("all")


def test_every_public_method_has_a_valid_call_that_runs(world, tmp_path):
    valid = _valid_methods(world, tmp_path)
    assert sorted(valid) == METHODS
    for (c, m), (obj, kwargs) in valid.items():
        assert sorted(kwargs) == sorted(_method_params(getattr(tu, c), m)), (c, m)
        assert isinstance(obj, getattr(tu, c)) or obj is getattr(tu, c)
        _call(obj, m, kwargs)  # the valid call raises nothing


@pytest.mark.parametrize(
    ("cls", "method", "param", "what"),
    [
        pytest.param(*case, marks=pytest.mark.xfail(strict=True, reason=METHOD_XFAIL[case]))
        if case in METHOD_XFAIL
        else case
        for case in METHOD_CASES
    ],
    ids=[f"{c}.{m}-{p}-{w}" for c, m, p, w in METHOD_CASES],
)
def test_a_bad_method_argument_is_named(world, tmp_path, cls, method, param, what):
    obj, kwargs = _valid_methods(world, tmp_path)[cls, method]
    kwargs[param] = BAD[what]
    with pytest.raises(TrustUAVError) as e:
        _call(obj, method, kwargs)
    assert param in str(e.value), f"{cls}.{method}({param}={what}) raised {type(e.value).__name__}: {e.value}"
