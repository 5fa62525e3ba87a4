"""Every public function refuses a bad argument with the project's own error, naming it.

The walk goes over ``trustuav.__all__`` by :mod:`inspect`: for each function, each parameter
is given, one at a time, a value of the wrong type, NaN, inf and an array of the wrong shape,
with every other argument valid (:data:`VALID`). Each call must raise a
:class:`~trustuav.errors.TrustUAVError` whose message names that parameter, before any
work: never numpy's or JAX's bare errors, never a silent NaN.
"""

from __future__ import annotations

import inspect

import numpy as np
import pytest

import trustuav as tu
from trustuav.errors import TrustUAVError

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
