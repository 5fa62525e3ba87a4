"""Every public function refuses a bad argument with the project's own error, naming it.

The walk goes over ``trustuav.__all__`` by :mod:`inspect`: for each function, each parameter
is given, one at a time, a value of the wrong type, NaN, inf and an array of the wrong shape,
with every other argument valid (:data:`VALID`). Each call must raise a
:class:`~trustuav.errors.TrustUAVError` whose message names that parameter, before any
work: never numpy's or JAX's bare errors, never a silent NaN.
"""

from __future__ import annotations

import dataclasses
import inspect
import re

import numpy as np
import pytest

import trustuav as tu
from trustuav.errors import TrustUAVError
from user_structures import user_structure

BAD = {
    "a wrong type": object(),
    "NaN": float("nan"),
    "inf": float("inf"),
    "a wrong shape": np.zeros((3, 3, 3)),
}

ALIASES = {("parse_poles", "text"): "poles"}
"""Where a message names the argument as its callers know it: ``parse_poles`` parses the
``poles`` of every design function."""


def _names(message: str, param: str) -> bool:
    """Whether ``message`` names ``param`` as a word (``x`` in "x must …" or "x[1] …", not the
    ``x`` of "x0" or the ``t`` of "must")."""
    return re.search(rf"(?<![\w.]){re.escape(param)}(?!\w)", message) is not None


@pytest.fixture(scope="module")
def world():
    ac = tu.load_aircraft()
    cs = tu.paper_controllers(ac)
    x_ref, u_ref = tu.paper_reference()
    user = user_structure()
    args = dict(
        dynamics=user.dynamics,
        params=user.PARAMETERS,
        inputs=("delta_t", "delta_e"),
        limits={"delta_t": (0.0, 1.0)},
        envelope={"V": (10.0, 40.0), "alpha": (-0.3, 0.3)},
        states=("V", "alpha", "theta", "q"),
        units=user.UNITS,
        symbols=("δt", "δe"),
        positive=("mass", "Jy"),
        trim_guess=(0.05, 0.5, 0.0),
        name="first-edition",
        description="a user's structure",
    )
    return {
        "ac": ac,
        "cs": cs,
        "model": tu.linearize(ac, x_ref, u_ref),
        "x0": tu.paper_x0(),
        "user_model": user.model,
        "user_model_args": args,
        "transcription": tu.transcription(
            cs, tu.paper_x0(), 1.0, parent="G3", children=["G1"], t_final=2.0, horizon=1.0, dt=0.1
        ),
        "verification": tu.verify_switch(cs["G3"], cs["G1"], tu.paper_x0(), 1.0, horizon=1.0, dt=0.1),
    }


def _certificates_file(tmp_path, controller):
    import json

    path = tmp_path / "certificates.json"
    path.write_text(json.dumps([_certificate(controller).to_dict()]))
    return path


def _valid(w, tmp_path) -> dict:
    """A valid call of each public function: name -> keyword arguments."""
    ac, cs, model, x0 = w["ac"], w["cs"], w["model"], w["x0"]
    G3 = cs["G3"]
    poles = "-5±5.5j,-2±2.5j"
    return {
        "auxiliary_equilibrium": dict(controller=G3, hold_tolerance=1e-3, tol=1e-10),
        "certify_transcription": dict(
            transcription=w["transcription"],
            controllers=cs,
            certificates=[_certificate(cs["G1"])],
            solver_options=None,
            x_box=None,
        ),
        "certify_verifications": dict(
            verifications=[w["verification"]],
            children=[cs["G1"]],
            certificates={"G1": _certificate(cs["G1"])},
            solver_options=tu.DEFAULT_SOLVER,
            x_box=None,
        ),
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
        "load_certificates": dict(path=_certificates_file(tmp_path, G3), controllers=None),
        "load_controllers": dict(path="paper", aircraft=ac, allow_unstable=False),
        "lqr": dict(model=model, Q=np.eye(4), R=np.eye(2), name="LQR"),
        "monitor": dict(controller=G3, states=np.array([x0, x0]), time=np.array([0.0, 1.0])),
        "monitor_trajectory": dict(trajectory=tu.simulate(ac, G3, x0, 0.5)),
        "paper_controllers": dict(aircraft=ac),
        "parse_poles": dict(text=poles),
        "region_of_attraction": dict(
            aircraft=ac,
            controller=G3,
            method="quadratic",
            input_policy="check",
            box=[5.0, 0.25, 0.5, 2.0],
            samples=1000,
            epsilon=1e-3,
            delta=1e-3,
            seed=0,
            budget=10.0,
            basin=None,
            cache=False,
        ),
        "proof_certificates": dict(
            aircraft=ac,
            controllers={"G3": G3},
            input_policy="check",
            budget=10.0,
            samples=1000,
            cache=False,
            on_progress=None,
        ),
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
            solver_options=tu.DEFAULT_SOLVER,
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
            solver_options=tu.DEFAULT_SOLVER,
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
            solver_options=tu.DEFAULT_SOLVER,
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
    assert _names(str(e.value), named), f"{fn}({param}={what}) raised {type(e.value).__name__}: {e.value}"


# --------------------------------------------------------------------------- public methods
def _public_classes() -> list[str]:
    return sorted(
        n
        for n in tu.__all__
        if inspect.isclass(getattr(tu, n)) and not issubclass(getattr(tu, n), (BaseException, Warning))
    )


def _method_params(cls, name: str) -> list[str]:
    """The parameters a caller passes: ``self`` and ``cls`` left out, and ``**changes`` (whose
    names are fields, checked by the constructor's walk)."""
    sig = inspect.signature(getattr(cls, name)).parameters
    params = [k for k, p in sig.items() if p.kind is not inspect.Parameter.VAR_KEYWORD]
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


def _certificate(controller):
    """A certificate built by hand (no computation): a small ellipsoid about x_a."""
    xa = tu.auxiliary_equilibrium(controller).state
    return tu.Certificate(
        fcm=controller.name,
        center=xa,
        method="quadratic",
        guarantee="proof",
        input_policy="check",
        V_spec={"kind": "quadratic", "P": np.diag([4.0, 100.0, 25.0, 1.0]).tolist()},
        level=0.01,
        box=np.array([5.0, 0.25, 0.5, 2.0]),
    )


def _valid_methods(w, tmp_path) -> dict:
    """A valid call of each public method: (class, method) -> (object, keyword arguments)."""
    ac, cs, x0 = w["ac"], w["cs"], w["x0"]
    G3 = cs["G3"]
    traj = tu.simulate(ac, G3, x0, 0.5, dt=0.25)
    mon = tu.monitor(G3, np.array([x0, x0]), np.array([0.0, 1.0]))
    return {
        ("Aircraft", "dynamics"): (ac, dict(x=x0, u=[0.0163, 0.0])),
        ("Aircraft", "from_model"): (
            tu.Aircraft,
            dict(
                model=w["user_model"],
                params={"mass": 14.0},
                limits={"delta_t": (0.0, 0.9)},
                envelope=None,
                name="variant",
            ),
        ),
        ("Aircraft", "envelope_violation"): (ac, dict(x=x0)),
        ("Aircraft", "input_violation"): (ac, dict(u=[0.0163, 0.0])),
        ("Aircraft", "kinematics"): (tu.Aircraft, dict(x=x0)),
        ("Aircraft", "range_text"): (ac, dict(lo=[0.01, -0.1], hi=[0.02, 0.1])),
        ("Aircraft", "stop_reason"): (
            ac,
            dict(status=5, bound=6, x=x0, x_lo=[-np.inf, -np.inf, -0.01, -np.inf], x_hi=[np.inf] * 4),
        ),
        ("Certificate", "V"): (_certificate(G3), dict(x=x0)),
        ("Certificate", "contains"): (_certificate(G3), dict(x=x0)),
        ("Certificate", "from_dict"): (tu.Certificate, dict(d=_certificate(G3).to_dict(), controller=G3)),
        ("Certificate", "plot"): (_certificate(G3), dict(fig=None, slices=None)),
        ("Controller", "control"): (G3, dict(x=x0)),
        ("Model", "from_function"): (tu.Model, dict(w["user_model_args"])),
        ("Monitor", "at"): (mon, dict(t=1.0)),
        ("Trajectory", "plot"): (traj, dict(fig=None)),
        ("Trajectory", "sample"): (traj, dict(times=[0.25])),
        ("Trajectory", "segment"): (traj, dict(name="G3")),
        ("Trajectory", "to_csv"): (traj, dict(path=tmp_path / "t.csv", overwrite=False)),
    }


METHOD_CASES = [
    (c, m, p, what) for c, m in METHODS for p in _method_params(getattr(tu, c), m) for what in BAD
]

UNCHECKED: dict[tuple[str, str], str] = {}
"""Public methods whose bad arguments are not refused with a TrustUAVError naming them (each
of their cases a strict xfail, with the reason): none now."""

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
    assert _names(str(e.value), param), (
        f"{cls}.{method}({param}={what}) raised {type(e.value).__name__}: {e.value}"
    )


# --------------------------------------------------------------------------- constructors
def _valid_constructors(w) -> dict:
    """A valid construction of each public class a user may build by hand: name -> keyword
    arguments (``dataclasses.replace`` goes through the same ``__init__``)."""
    ac, G3 = w["ac"], w["cs"]["G3"]
    return {
        "Aircraft": {f.name: getattr(ac, f.name) for f in dataclasses.fields(ac)},
        "Controller": dict(
            name="G", gain=G3.gain, model=G3.model, method="given", requested_poles=[-1.0, -2 + 1j], info={}
        ),
        "SolverOptions": dict(solver="dopri5", rtol=1e-10, atol=1e-12, max_steps=1000),
    }


NOT_WALKED = {
    # results: built by trustuav from its own checked arguments, never by hand
    "Trajectory": "built by simulate() and simulate_many()",
    "Monitor": "built by monitor() and monitor_trajectory()",
    "Transcription": "built by transcription()",
    "Verification": "built by verify_switch() and verify_switches()",
    "Candidate": "built by transcription(), one per child",
    "FCM": "built by auxiliary_equilibrium()",
    "Certificate": "built by region_of_attraction() (or Certificate.from_dict, walked as a method)",
    "Certification": "built by certify_verifications() and certify_transcription()",
    "OperatingPoint": "built by trim()",
    "LinearModel": "built by linearize() (the design functions take it from there)",
    "Model": "built by Model.from_function() (walked there) or shipped (the built-in structures)",
}
"""The public classes whose constructors are not walked, and why."""

CONSTRUCTORS = ("Aircraft", "Controller", "SolverOptions")
"""The public classes a user may build by hand (an Aircraft variant by ``dataclasses.replace``,
a Controller from a gain of their own): every field is checked in ``__post_init__``."""

CONSTRUCTOR_CASES = [
    (c, p, what) for c in CONSTRUCTORS for p in inspect.signature(getattr(tu, c)).parameters for what in BAD
]


def test_every_public_class_is_walked_or_excused(world):
    assert sorted((*CONSTRUCTORS, *NOT_WALKED)) == _public_classes()
    valid = _valid_constructors(world)
    assert sorted(valid) == sorted(CONSTRUCTORS)
    for c, kwargs in valid.items():
        assert sorted(kwargs) == sorted(inspect.signature(getattr(tu, c)).parameters), c
        getattr(tu, c)(**kwargs)  # the valid construction raises nothing
    assert world["ac"].replace(mass=world["ac"].mass) == world["ac"]


@pytest.mark.parametrize(
    ("cls", "param", "what"), CONSTRUCTOR_CASES, ids=[f"{c}-{p}-{w}" for c, p, w in CONSTRUCTOR_CASES]
)
def test_a_bad_constructor_argument_is_named(world, cls, param, what):
    kwargs = _valid_constructors(world)[cls]
    kwargs[param] = BAD[what]
    with pytest.raises(TrustUAVError) as e:
        getattr(tu, cls)(**kwargs)
    assert _names(str(e.value), param), f"{cls}({param}={what}) raised {type(e.value).__name__}: {e.value}"


# --------------------------------------------------------------------------- beyond the walk
def test_control_takes_a_state_or_rows_of_states_and_refuses_nan(world):
    G3, x0 = world["cs"]["G3"], np.asarray(world["x0"], float)
    u = G3.control(x0)
    assert u.shape == (2,)
    np.testing.assert_array_equal(G3.control(np.array([x0, x0])), [u, u])
    with pytest.raises(tu.ArgumentError, match=r"^x must hold finite numbers, got NaN in row 1"):
        G3.control(np.array([x0, [np.nan] * 4]))
    with pytest.raises(tu.ArgumentError, match=r"shape \(4,\) or \(N, 4\), got shape \(2, 3\)"):
        G3.control(np.zeros((2, 3)))
    # trustuav's own arrays (a stopped flight's inf rows) go through the unchecked twin
    with np.errstate(invalid="ignore"):
        assert not np.any(np.isfinite(G3._control(np.array([x0, [np.inf] * 4]))[1]))


def test_a_controller_built_by_hand_is_checked(world):
    G3 = world["cs"]["G3"]
    c = tu.Controller("mine", G3.gain.tolist(), G3.model)
    assert c.gain.dtype == float and c.gain.shape == (2, 4) and c.method == "given"
    np.testing.assert_array_equal(c.poles, G3.poles)
    with pytest.raises(tu.ArgumentError, match=r"^gain must be a 2x4 gain matrix \(inputs x states\)"):
        tu.Controller("mine", G3.gain.T, G3.model)
    with pytest.raises(tu.ArgumentError, match=r"^gain must hold finite numbers"):
        tu.Controller("mine", np.full((2, 4), np.nan), G3.model)
    with pytest.raises(tu.ArgumentError, match=r"^method must be one of 'given', 'lfc', 'robust', 'lqr'"):
        tu.Controller("mine", G3.gain, G3.model, method="pid")
