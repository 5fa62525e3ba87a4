"""The aircraft: a nonlinear 3-DOF longitudinal model (paper eq. 6, docs/model.md#the-aircraft-model).

State ``x = [V, alpha, theta, q]`` (m/s, rad, rad, rad/s); input ``u = [CT, delta_e]``
(thrust coefficient, thrust = q̄·S·CT; elevator in rad, positive pitches the nose up).
The dynamics are written once, in ``jax.numpy``, as a pure function of the aircraft's
parameters (:func:`trustuav.engine.dynamics`); every Jacobian in trustuav is taken from it by
automatic differentiation. Loading a file does not import JAX.
"""

from __future__ import annotations

import dataclasses
import difflib
import math
import os
from collections.abc import Mapping
from dataclasses import dataclass, field
from functools import cached_property
from importlib import resources
from pathlib import Path

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from .. import _checks as check
from ..errors import AircraftFileError, ArgumentError
from .structures import STATE_NAMES, STATE_UNITS, Model, builtin_structure, structure_from_spec

__all__ = [
    "INPUT_NAMES",
    "STATE_NAMES",
    "STATE_UNITS",
    "Aircraft",
    "load_aircraft",
]

INPUT_NAMES = ("CT", "delta_e")
"""The inputs of the ``langelaan`` structure (another structure's: ``aircraft.input_names``)."""

DEFAULT_AIRCRAFT = "langelaan-mav.toml"

_X = "[V, alpha, theta, q] (4 numbers)"


# --------------------------------------------------------------------------- file schema
class _Strict(BaseModel):
    # strict: a string or a boolean where a number belongs is an error, not converted.
    model_config = ConfigDict(extra="forbid", frozen=True, strict=True, allow_inf_nan=False)


class _Geometry(_Strict):
    mass: float = Field(gt=0, description="kg")
    wing_area: float = Field(gt=0, description="m^2")
    chord: float = Field(gt=0, description="m, mean aerodynamic chord")
    Iyy: float = Field(gt=0, description="kg m^2")


class _Environment(_Strict):
    rho: float = Field(gt=0, description="air density, kg/m^3")
    g: float = Field(gt=0, description="gravity, m/s^2")


class _Aerodynamics(_Strict):
    CL0: float
    CL_alpha: float
    CL_alphadot: float
    CL_q: float
    CL_de: float
    CD_de: float = 0.0
    Cm0: float = 0.0
    Cm_alpha: float
    Cm_q: float
    Cm_de: float
    drag_polar: list[float] = Field(
        min_length=1,
        max_length=8,
        description="C_D = f_LD(C_L), coefficients from the highest power down (at most 8)",
    )


def _interval(lo_hi: list[float], what: str) -> list[float]:
    if len(lo_hi) != 2:
        raise ValueError(f"{what} must be [lower, upper], got {len(lo_hi)} numbers")
    if any(math.isnan(v) for v in lo_hi):
        raise ValueError(f"{what} must be [lower, upper] without NaN (inf for no bound), got {lo_hi}")
    if not lo_hi[0] < lo_hi[1]:
        raise ValueError(f"{what} must have lower < upper, got {lo_hi}")
    return lo_hi


class _Limits(_Strict):
    model_config = ConfigDict(allow_inf_nan=True)  # an input may be unbounded: inf
    CT: list[float] = Field(default=[0.0, math.inf])
    delta_e: list[float] = Field(default=[-0.35, 0.35])

    @model_validator(mode="after")
    def _check(self) -> _Limits:
        _interval(self.CT, "CT")
        _interval(self.delta_e, "delta_e")
        return self


class _Envelope(_Strict):
    V: list[float]
    alpha: list[float]

    @model_validator(mode="after")
    def _check(self) -> _Envelope:
        _interval(self.V, "V")
        _interval(self.alpha, "alpha")
        if self.V[0] <= 0:
            raise ValueError(f"V's lower bound must be positive (the model divides by V), got {self.V[0]}")
        return self


class AircraftFile(_Strict):
    """Schema of an aircraft data file (TOML). See ``data/langelaan-mav.toml``."""

    name: str
    description: str = ""
    geometry: _Geometry
    environment: _Environment
    aerodynamics: _Aerodynamics
    limits: _Limits = _Limits()
    envelope: _Envelope

    @model_validator(mode="after")
    def _alpha_dot_factor(self) -> AircraftFile:
        # Paper eq. 6e divides the alpha equation by k = 1 + rho S c / (4 m) CL_alphadot.
        g, e = self.geometry, self.environment
        coupling = e.rho * g.wing_area * g.chord / (4.0 * g.mass)
        k = 1.0 + coupling * self.aerodynamics.CL_alphadot
        if not k > 0:
            raise ValueError(
                f"aerodynamics.CL_alphadot = {self.aerodynamics.CL_alphadot:g} makes "
                f"k = 1 + rho*S*c/(4m)*CL_alphadot = {k:.4g} <= 0 (rho = {e.rho:g}, S = {g.wing_area:g}, "
                f"c = {g.chord:g}, m = {g.mass:g}), and the alpha equation divides by k; "
                f"CL_alphadot must be above -4m/(rho*S*c) = {-1.0 / coupling:.6g}"
            )
        return self


SCHEMA_EXAMPLE = f"trustuav's data/{DEFAULT_AIRCRAFT}"


def _short(value, limit: int = 40) -> str:
    r = repr(value)
    return r if len(r) <= limit else r[: limit - 3] + "..."


def _problem(e: dict, example: str, missing: list[tuple]) -> str:
    key = ".".join(str(p) for p in e["loc"])
    kind = e["type"]
    ctx = e.get("ctx") or {}
    if kind == "missing":
        msg = f"missing; add it (see {example})"
    elif kind == "extra_forbidden":
        loc = tuple(e["loc"])
        near = [m[-1] for m in missing if m[:-1] == loc[:-1]]
        close = difflib.get_close_matches(str(loc[-1]), [str(n) for n in near], n=1)
        msg = (
            f"not a known key; did you mean '{close[0]}'?" if close else "not a known key; check its spelling"
        )
    elif kind == "too_long":
        msg = f"has {ctx.get('actual_length', 'too many')} entries, at most {ctx.get('max_length')} allowed"
    elif kind == "too_short":
        msg = f"has {ctx.get('actual_length', 'too few')} entries, at least {ctx.get('min_length')} needed"
    elif kind in ("value_error", "assertion_error"):
        msg = e["msg"].removeprefix("Value error, ").removeprefix("Assertion failed, ")
    else:
        msg = f"{e['msg']} (got {_short(e.get('input'))})"
    return f"key '{key}': {msg}" if key else msg


def schema_message(what: str, err: ValidationError, example: str) -> str:
    """One line for a pydantic ``ValidationError``: the first problem, and how many more."""
    errors = err.errors()
    missing = [tuple(e["loc"]) for e in errors if e["type"] == "missing"]
    # A misspelt key is both unknown and missing: say the unknown one first, with its fix.
    errors.sort(key=lambda e: e["type"] != "extra_forbidden")
    problems = [_problem(e, example, missing) for e in errors]
    msg = f"{what} does not follow the schema: {problems[0]}"
    if len(problems) > 1:
        more = len(problems) - 1
        msg += f"; and {more} more problem{'s' if more > 1 else ''}"
    return msg


def _format_validation_error(path: str, err: ValidationError) -> str:
    return schema_message(f"aircraft file {path!s}", err, SCHEMA_EXAMPLE)


# --------------------------------------------------------------------------- generic files
def _generic_schema(model: Model):
    """The pydantic schema of an aircraft file of ``model``'s structure: ``[parameters]`` with
    the structure's parameters, ``[limits]`` with its inputs, ``[envelope]``."""
    from pydantic import create_model

    fields = {}
    for prm in model.parameters:
        default = (
            ... if model.defaults is None or prm.name not in model.defaults else model.defaults[prm.name]
        )
        if prm.kind == "polynomial":
            fields[prm.name] = (
                list[float],
                Field(default, min_length=1, max_length=prm.length, description=prm.unit),
            )
        elif prm.kind == "positive":
            fields[prm.name] = (float, Field(default, gt=0, description=prm.unit))
        else:
            fields[prm.name] = (float, Field(default, description=prm.unit))
    parameters = create_model(f"{model.name}_parameters", __base__=_Strict, **fields)

    def check_limits(self):
        for k in model.inputs:
            _interval(getattr(self, k), k)
        return self

    limits = create_model(
        f"{model.name}_limits",
        __base__=_Lenient,
        __validators__={"_check": model_validator(mode="after")(check_limits)},
        **{k: (list[float], Field(default=list(lim))) for k, lim in zip(model.inputs, model.limits)},
    )
    env_default = ... if model.envelope is None else None
    top = create_model(
        f"{model.name}_file",
        __base__=_Strict,
        name=(str, ...),
        structure=(str, ...),
        description=(str, ""),
        parameters=(parameters, ... if model.defaults is None else parameters()),
        limits=(limits, limits()),
        envelope=(_Envelope | None, env_default),
    )
    return top


class _Lenient(_Strict):
    model_config = ConfigDict(allow_inf_nan=True)


# --------------------------------------------------------------------------- the model
@dataclass(frozen=True)
class Aircraft:
    """A longitudinal aircraft: a model structure, its parameter values, limits and envelope.

    Two aircraft are equal when their model is: the name, description and source are
    prose and do not take part. The numbers reach compiled code as data
    (:attr:`params`), never as compile-time constants.
    Build one with :func:`load_aircraft` (or :meth:`Aircraft.default`, or
    :meth:`Model.aircraft <trustuav.Model.aircraft>`); a variant (``ac.replace(mass=...)``)
    has every field checked, an :class:`~trustuav.errors.ArgumentError` naming the field.
    A parameter reads as an attribute: ``ac.mass``.

    Attributes
    ----------
    name : str
    model : Model
        The structure (``ac.model.name``: ``"langelaan"``, ``"aerosonde"`` or a user's).
    values : dict
        The structure's parameters (SI units, radians), by name.
    input_lower, input_upper : tuple of float
        Bounds on the two inputs (``ac.input_names``).
    V_range, alpha_range : tuple of float
        The envelope where the model is valid.
    description, source : str
        What it is and where the data came from.
    """

    name: str = field(compare=False)
    model: Model
    values: dict
    input_lower: tuple[float, float]
    input_upper: tuple[float, float]
    V_range: tuple[float, float]
    alpha_range: tuple[float, float]
    description: str = field(default="", compare=False)
    source: str = field(default="", compare=False)

    def __post_init__(self) -> None:
        # Every field checked and converted (python floats, tuples of them), each error naming
        # the field: about 30 us, once per aircraft (load_aircraft, Aircraft.replace).
        set_ = object.__setattr__
        for key in ("name", "description", "source"):
            check.text(getattr(self, key), key)
        if not isinstance(self.model, Model):
            raise check.wrong("model", "a trustuav.Model (a structure)", self.model)
        if not isinstance(self.values, Mapping):
            raise check.wrong("values", "a dict of the structure's parameters", self.values)
        set_(self, "values", self.model._check_values(self.values))
        what = f"{self.model.input_text()} bounds"
        lo = check.array(self.input_lower, "input_lower", (2,), what=what, allow_inf=True)
        hi = check.array(self.input_upper, "input_upper", (2,), what=what, allow_inf=True)
        if not np.all(lo < hi):
            raise ArgumentError(
                f"input_lower must be below input_upper, got {lo.tolist()} and {hi.tolist()}",
                check.name("input_lower"),
            )
        set_(self, "input_lower", tuple(lo.tolist()))
        set_(self, "input_upper", tuple(hi.tolist()))
        for key in ("V_range", "alpha_range"):
            r = check.array(getattr(self, key), key, (2,), what="[lower, upper]")
            if not r[0] < r[1]:
                raise ArgumentError(f"{key} must have lower < upper, got {r.tolist()}", check.name(key))
            set_(self, key, tuple(r.tolist()))
        if not self.V_range[0] > 0:
            raise ArgumentError(
                f"V_range's lower bound must be positive (the model divides by V), got {self.V_range[0]}",
                check.name("V_range"),
            )

    def __getattr__(self, name: str):
        # A parameter as an attribute (ac.mass). Only called when normal lookup fails.
        if not name.startswith("_") and name not in ("values", "model"):
            values = self.__dict__.get("values")
            if values is not None and name in values:
                return values[name]
        raise AttributeError(f"{type(self).__name__!s} has no attribute or parameter {name!r}")

    def __hash__(self) -> int:
        return hash((self.model, tuple(self.values.items()), self.input_lower, self.input_upper))

    def replace(self, **changes) -> Aircraft:
        """A copy with fields or parameters changed (``ac.replace(mass=2.0, V_range=(5, 30))``),
        every one checked."""
        fields_ = {f.name for f in dataclasses.fields(self)}
        values = dict(self.values)
        kw = {}
        for k, v in changes.items():
            if k in fields_:
                kw[k] = v
            elif k in values:
                values[k] = v
            else:
                raise ArgumentError(
                    f"{k!r} is neither a field of Aircraft nor a parameter of the "
                    f"{self.model.name} structure",
                    check.name(k),
                )
        if "values" not in kw:
            kw["values"] = values
        return dataclasses.replace(self, **kw)

    @property
    def input_names(self) -> tuple[str, str]:
        """The inputs as files and JSON spell them, e.g. ``("CT", "delta_e")``."""
        return self.model.inputs

    @property
    def input_symbols(self) -> tuple[str, str]:
        """The inputs as printed, e.g. ``("C_T", "δe")``."""
        return self.model.input_symbols

    def range_text(self, lo, hi) -> str:
        """``CT in [0.0120, 0.0300], δe in [-0.0100, 0.0200] rad``: each input's range in words,
        with the structure's names and units (the paper's MAV prints ``CT``)."""
        what = f"{self.model.input_text()} (2 numbers)"
        lo, hi = check.vector(lo, "lo", 2, what=what), check.vector(hi, "hi", 2, what=what)
        names = ("CT", "δe") if self.model.name == "langelaan" else self.input_symbols
        units = [("" if u in ("-", "") else f" {u}") for u in self.model.input_units]
        return ", ".join(f"{n} in [{lo[j]:.4f}, {hi[j]:.4f}]{units[j]}" for j, n in enumerate(names))

    # ---- construction
    @classmethod
    def _from_file_model(cls, f: AircraftFile, source: str = "") -> Aircraft:
        """Build from a validated :class:`AircraftFile` (private: :func:`load_aircraft` is the
        way in)."""
        a = f.aerodynamics
        values = {**f.geometry.model_dump(), **f.environment.model_dump(), **a.model_dump()}
        values["drag_polar"] = tuple(a.drag_polar)
        return cls(
            name=f.name,
            model=builtin_structure("langelaan"),
            values=values,
            description=f.description,
            input_lower=(f.limits.CT[0], f.limits.delta_e[0]),
            input_upper=(f.limits.CT[1], f.limits.delta_e[1]),
            V_range=(f.envelope.V[0], f.envelope.V[1]),
            alpha_range=(f.envelope.alpha[0], f.envelope.alpha[1]),
            source=source,
        )

    @classmethod
    def from_model(
        cls, model: Model, params: Mapping | None = None, *, limits=None, envelope=None, name=None
    ):
        """An aircraft of ``model``'s structure: its default parameters
        (:meth:`Model.from_function <trustuav.Model.from_function>`) updated by ``params``.

        Parameters
        ----------
        model : Model
        params : dict, optional
            Parameter values that replace the model's defaults (all of them for a structure
            without defaults).
        limits : dict, optional
            ``{input name: (lower, upper)}`` replacing the model's default limits.
        envelope : dict, optional
            ``{"V": (lo, hi), "alpha": (lo, hi)}``; default the model's.
        name : str, optional
        """
        if not isinstance(model, Model):
            raise check.wrong("model", "a trustuav.Model (Model.from_function)", model)
        self = model

        for arg, v in (("params", params), ("limits", limits), ("envelope", envelope)):
            if v is not None and not isinstance(v, Mapping):
                raise check.wrong(arg, "a dict", v)
        if name is not None:
            check.text(name, "name")
        if self.defaults is None and params is None:
            raise ArgumentError(f"the {self.name} structure has no default parameters; pass params", "params")
        values = {**(self.defaults or {}), **(params or {})}
        lim = dict(zip(self.inputs, self.limits))
        for k, b in (limits or {}).items():
            if k not in lim:
                raise ArgumentError(f"limits: {k!r} is not an input (inputs: {list(self.inputs)})", "limits")
            lim[k] = tuple(
                check.array(b, "limits", (2,), what=f"{k}'s (lower, upper)", allow_inf=True).tolist()
            )
        if envelope is None:
            V, a = self.envelope
        elif set(envelope) != {"V", "alpha"}:
            raise ArgumentError('envelope must be {"V": (lo, hi), "alpha": (lo, hi)} (m/s, rad)', "envelope")
        else:
            V, a = envelope["V"], envelope["alpha"]
        return cls(
            name=name or self.name,
            model=self,
            values=values,
            input_lower=tuple(lim[k][0] for k in self.inputs),
            input_upper=tuple(lim[k][1] for k in self.inputs),
            V_range=tuple(V),
            alpha_range=tuple(a),
            description=self.description,
            source=self.source,
        )

    @classmethod
    def default(cls) -> Aircraft:
        """The shipped default: the reconstructed Langelaan MAV (docs/model.md#parameter-reconstruction)."""
        return load_aircraft(None)

    # ---- dynamics
    @cached_property
    def params(self):
        """The numbers as the structure's parameter pytree of arrays (``model.params_type``:
        :class:`~trustuav.engine.AircraftParams` for ``langelaan``)."""
        return self.model._pytree(
            self.values, self.input_lower, self.input_upper, self.V_range, self.alpha_range
        )

    def dynamics(self, x, u):
        """Time derivative ``ẋ = f(x, u)`` of ``x = [V, α, θ, q]`` (the structure's equations;
        paper eq. 6 for ``langelaan``).

        Parameters
        ----------
        x : array, shape (4,)
            ``[V (m/s), alpha (rad), theta (rad), q (rad/s)]``.
        u : array, shape (2,)
            The two inputs, ``ac.input_names`` (``[CT, delta_e (rad)]`` for ``langelaan``).

        Returns
        -------
        jax.Array, shape (4,)

        Raises
        ------
        ArgumentError
            When ``x`` or ``u`` is not 4 (2) finite numbers, or V <= 0. Under ``jax.jit``,
            ``grad`` or ``vmap`` only the shapes are checked.
        """
        x = check.vector(x, "x", 4, what=_X)
        u = check.vector(u, "u", 2, what=f"{self.model.input_text()} (2 numbers)")
        if type(x) is np.ndarray and not x[0] > 0:
            raise ArgumentError(
                f"x: the airspeed V = {x[0]:g} m/s must be positive (the model divides by V)", check.name("x")
            )
        return self._dynamics(x, u)

    def _dynamics(self, x, u):
        """:meth:`dynamics` unchecked, for arrays trustuav built itself."""
        from ..engine._dynamics import dynamics

        return dynamics(self.params, x, u)

    @staticmethod
    def kinematics(x):
        """Position rates ``[Ẋ, ḣ] = V [cos γ, sin γ]``, γ = θ − α, h the altitude (up).

        The paper's ``Z_i`` is the NED down coordinate, ``Z_i = −h`` (paper eqs. 2-3).
        ``x`` is 4 finite numbers (an :class:`ArgumentError` naming it otherwise).
        """
        from ..engine._dynamics import kinematics

        return kinematics(check.vector(x, "x", 4, what=_X))

    # ---- limits
    @property
    def u_lower(self) -> np.ndarray:
        return np.asarray(self.input_lower, dtype=float)

    @property
    def u_upper(self) -> np.ndarray:
        return np.asarray(self.input_upper, dtype=float)

    def input_violation(self, u) -> np.ndarray:
        """How far each input is outside its limits (0 inside), same shape as ``u``: 2 finite
        numbers (``ac.input_names``), or rows of them (shape (N, 2))."""
        what = f"{self.model.input_text()} (2 numbers)"
        return self._input_violation(check.vector(u, "u", 2, batch=True, what=what))

    def _input_violation(self, u) -> np.ndarray:
        """:meth:`input_violation` unchecked, for arrays trustuav built itself."""
        from ..engine._limits import input_violation

        return input_violation(np.asarray(u, dtype=float), self.u_lower, self.u_upper)

    def envelope_violation(self, x) -> str | None:
        """Why ``x`` (4 numbers ``[V, alpha, theta, q]``) is outside the model's envelope, or
        ``None`` when inside; a state that is not finite is outside ("the state is not finite")."""
        x = check.vector(x, "x", 4, finite=False, what=_X)
        if not np.all(np.isfinite(x)):
            return self._stop_reason(6, -1, x)
        m = np.array(
            [
                x[0] - self.V_range[0],
                self.V_range[1] - x[0],
                x[1] - self.alpha_range[0],
                self.alpha_range[1] - x[1],
            ]
        )
        k = int(np.argmin(m))
        return None if m[k] >= 0 else self._stop_reason(k + 1, k, x)

    def stop_reason(self, status: int, bound: int, x, x_lo=None, x_hi=None) -> str:
        """Words for a flight that stopped with kernel status ``status`` at state ``x``;
        ``bound`` indexes the margins ``[V lo, V hi, α lo, α hi, x ≥ x_lo (4), x ≤ x_hi (4)]``
        (-1 for none); ``x_lo``, ``x_hi`` are the run's own state bounds (±inf for none), needed
        for a stop at one of them. ``x`` may be non-finite: that is a reason to stop."""
        from ..engine._status import Status

        code = check.integer(status, "status")
        try:
            Status(code)
        except ValueError:
            codes = ", ".join(str(int(s)) for s in Status)
            raise ArgumentError(
                f"status must be an engine Status code ({codes}), got {code}",
                check.name("status"),
            ) from None
        bound = check.integer(bound, "bound", lo=-1)
        if code == Status.USER_BOUND and not 4 <= bound <= 11:
            raise ArgumentError(
                f"bound must index a run's own bound (4 to 11) for a stop at one, got {bound}",
                check.name("bound"),
            )
        x = check.vector(x, "x", 4, finite=False, what=_X)
        bounds = []
        for key, b in (("x_lo", x_lo), ("x_hi", x_hi)):
            if b is not None:
                b = check.array(b, key, (4,), what="4 state bounds (inf for none)", allow_inf=True)
            elif code == Status.USER_BOUND:
                raise ArgumentError(f"{key} is needed for a stop at a run's own bound", check.name(key))
            bounds.append(b)
        return self._stop_reason(code, bound, x, *bounds)

    def _stop_reason(self, status: int, bound: int, x, x_lo=None, x_hi=None) -> str:
        """:meth:`stop_reason` unchecked, for codes and arrays trustuav built itself."""
        from ..engine._status import Status

        status = Status(int(status))
        if status == Status.NONFINITE or not np.all(np.isfinite(np.asarray(x, float))):
            return "the state is not finite"
        if status in (Status.V_LOW, Status.V_HIGH):
            lo, hi = self.V_range
            return f"airspeed V = {x[0]:.4g} m/s left the envelope [{lo}, {hi}] m/s"
        if status in (Status.ALPHA_LOW, Status.ALPHA_HIGH):
            lo, hi = self.alpha_range
            return f"angle of attack alpha = {x[1]:.4g} rad left the envelope [{lo}, {hi}] rad"
        if status == Status.USER_BOUND:
            i = (bound - 4) % 4
            if bound < 8:
                return f"{STATE_NAMES[i]} = {x[i]:.4g} fell below the bound {x_lo[i]:.4g} set for this run"
            return f"{STATE_NAMES[i]} = {x[i]:.4g} rose above the bound {x_hi[i]:.4g} set for this run"
        return status.label


def load_aircraft(path: str | Path | None = None) -> Aircraft:
    """Load an aircraft from a TOML data file, validated against :class:`AircraftFile`.

    Parameters
    ----------
    path : str, Path or None
        The file; ``None`` loads the shipped ``langelaan-mav.toml``.

    Raises
    ------
    AircraftFileError
        When the file is missing, a directory or a device, unreadable, not UTF-8 text, larger
        than 1 MiB, not TOML, or a key is missing, unknown or of the wrong type or value. The
        message (one line) names the file and the key.
    """
    from .._io import read_toml, tomllib

    if path is None:
        ref = resources.files("trustuav") / "data" / DEFAULT_AIRCRAFT
        raw, source = tomllib.loads(ref.read_text(encoding="utf-8")), f"trustuav/data/{DEFAULT_AIRCRAFT}"
    else:
        if not isinstance(path, (str, os.PathLike)):
            raise check.wrong("path", "the path of an aircraft file, or None", path)
        p = Path(path)
        hint = f"pass the path of a TOML file like {SCHEMA_EXAMPLE}"
        raw, source = read_toml(p, "aircraft file", AircraftFileError, hint), str(p)
    spec = raw.get("structure", "langelaan")
    if not isinstance(spec, str):
        raise AircraftFileError(
            f"aircraft file {source}: key 'structure' must be a string such as "
            f'"aerosonde", got {_short(spec)}'
        )
    if spec == "langelaan" and "parameters" not in raw:
        raw = {k: v for k, v in raw.items() if k != "structure"}
        try:
            model = AircraftFile.model_validate(raw)
        except ValidationError as e:
            raise AircraftFileError(_format_validation_error(source, e)) from None
        return Aircraft._from_file_model(model, source=source)
    structure = structure_from_spec(spec, where=f"aircraft file {source}: key 'structure'")
    try:
        f = _generic_schema(structure).model_validate(raw)
    except ValidationError as e:
        raise AircraftFileError(schema_message(f"aircraft file {source}", e, _example(structure))) from None
    env = f.envelope
    V, alpha = (env.V, env.alpha) if env is not None else structure.envelope
    lim = f.limits
    try:
        return Aircraft(
            name=f.name,
            model=structure,
            values={
                k: (tuple(v) if isinstance(v, list) else v) for k, v in f.parameters.model_dump().items()
            },
            input_lower=tuple(getattr(lim, k)[0] for k in structure.inputs),
            input_upper=tuple(getattr(lim, k)[1] for k in structure.inputs),
            V_range=tuple(V),
            alpha_range=tuple(alpha),
            description=f.description,
            source=source,
        )
    except ArgumentError as e:
        raise AircraftFileError(f"aircraft file {source}: {e}") from None


def _example(structure: Model) -> str:
    shipped = {"aerosonde": "trustuav's data/aerosonde.toml", "langelaan": SCHEMA_EXAMPLE}
    return shipped.get(structure.name, f"the parameters of {structure.source}")


def aircraft_arg(value, arg: str = "aircraft") -> Aircraft:
    """``value`` if it is an :class:`Aircraft`, else an ArgumentError naming ``arg``."""
    return check.instance(value, arg, Aircraft, "an Aircraft (trustuav.load_aircraft())")
