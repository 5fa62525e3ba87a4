"""Model structures: the equations of motion as data.

A :class:`Model` is a pure JAX function ``dynamics(params, x, u) -> ẋ`` with what trustuav
needs to know about it: the parameters (names, units, which must be positive), the two
inputs (names, symbols, units and default limits), the default envelope, and a first guess
for trim. The state is always the longitudinal ``x = [V, α, θ, q]`` (m/s, rad, rad, rad/s).
Trim solves ``V̇ = α̇ = q̇ = 0`` for α and both inputs at a given V and γ, on every structure.

Built in:

- ``langelaan``: the paper's MAV (thrust-coefficient input ``CT``, linear lift, a drag polar);
- ``aerosonde``: Beard & McLain's Aerosonde (throttle ``delta_t``, a blended lift curve with
  stall, quadratic drag, a motor and propeller model).

A user's own: :meth:`Model.from_function`, or ``structure = "package.module:name"`` in an
aircraft file (imported, never evaluated). Each structure is one compiled program per kernel:
its parameter pytree is a NamedTuple type of its own, part of every program's input
structure, so a new aircraft of a structure already compiled is only new data.
"""

from __future__ import annotations

import hashlib
import importlib
import inspect
import math
import re
from collections import namedtuple
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field

import numpy as np

from .. import _checks as check
from ..errors import AircraftFileError, ArgumentError

__all__ = ["STATE_NAMES", "STATE_UNITS", "Model", "Param", "builtin_structure", "structure_from_spec"]

STATE_NAMES = ("V", "alpha", "theta", "q")
STATE_UNITS = ("m/s", "rad", "rad", "rad/s")

_TAIL = ("u_lo", "u_hi", "V_range", "alpha_range")
"""The last four fields of every structure's parameter pytree: limits and envelope."""


@dataclass(frozen=True)
class Param:
    """One parameter of a structure.

    Attributes
    ----------
    name : str
    unit : str
        SI; ``"-"`` for a coefficient, ``"1/rad"`` for a derivative.
    kind : {"real", "positive", "polynomial"}
        ``polynomial``: 1 to ``length`` coefficients, highest power first, padded with leading
        zeros to ``length`` (a fixed shape).
    description : str
    length : int
        Only for ``polynomial``.
    """

    name: str
    unit: str = "-"
    kind: str = "real"
    description: str = ""
    length: int = 0


@dataclass(frozen=True, eq=False)
class Model:
    """A model structure: the dynamics and their metadata (see the module's docstring).

    Attributes
    ----------
    name : str
        ``"langelaan"``, ``"aerosonde"``, or a user's name.
    params_type : type
        The NamedTuple of the parameters, then ``u_lo, u_hi, V_range, alpha_range``.
    parameters : tuple of Param
    inputs : (str, str)
        Input names as files and JSON spell them, e.g. ``("CT", "delta_e")``.
    input_symbols : (str, str)
        As printed, e.g. ``("C_T", "δe")``.
    input_units : (str, str)
    input_descriptions : (str, str)
    limits : ((float, float), (float, float))
        Default input limits (``inf`` for none).
    envelope : ((float, float), (float, float)) or None
        Default ``(V_range, alpha_range)``; ``None``: an aircraft file must give it.
    defaults : mapping or None
        Parameter values of a model built with :meth:`from_function`.
    trim_guess : (float, float, float)
        First guess ``(α, u₀, u₁)`` for the trim solve.
    source : str
        ``"built in"``, or where a user's model was found.
    """

    name: str
    params_type: type
    parameters: tuple
    inputs: tuple
    input_symbols: tuple
    input_units: tuple
    input_descriptions: tuple = ("", "")
    limits: tuple = ((-math.inf, math.inf), (-math.inf, math.inf))
    envelope: tuple | None = None
    defaults: Mapping | None = None
    trim_guess: tuple = (0.02, 0.0, 0.0)
    source: str = "built in"
    description: str = ""
    validate: Callable | None = field(default=None, repr=False)
    """``validate(values) -> message or None``: checks across parameters (e.g. a divisor)."""
    function: Callable | None = field(default=None, repr=False)
    """The user's ``dynamics(params, x, u)`` (built-in structures' live in the engine)."""

    def __eq__(self, other) -> bool:
        return isinstance(other, Model) and self.params_type is other.params_type

    def __hash__(self) -> int:
        return hash(self.params_type)

    @property
    def states(self) -> tuple:
        return STATE_NAMES

    @property
    def parameter_names(self) -> tuple:
        return tuple(p.name for p in self.parameters)

    def input_text(self) -> str:
        """``[CT, delta_e]``: the inputs as the docs and errors spell them."""
        return f"[{', '.join(self.inputs)}]"

    # ---- the parameter pytree
    def _check_values(self, values: Mapping) -> dict:
        """Every parameter checked and converted (python floats; tuples for polynomials),
        an :class:`ArgumentError` naming the first one that is missing, unknown or wrong."""
        known = set(self.parameter_names)
        for k in values:
            if k not in known:
                raise ArgumentError(
                    f"{k!r} is not a parameter of the {self.name} structure "
                    f"(its parameters: {', '.join(self.parameter_names)})",
                    check.name(k),
                )
        out = {}
        for p in self.parameters:
            if p.name not in values:
                raise ArgumentError(f"parameter {p.name!r} of the {self.name} structure is missing", p.name)
            v = values[p.name]
            if p.kind == "positive":
                out[p.name] = check.positive(v, p.name)
            elif p.kind == "polynomial":
                a = check.array(v, p.name, (None,), what=f"1 to {p.length} coefficients")
                if not 1 <= a.size <= p.length:
                    raise ArgumentError(
                        f"{p.name} must hold 1 to {p.length} coefficients, got {a.size}", check.name(p.name)
                    )
                out[p.name] = tuple(a.tolist())
            else:
                out[p.name] = check.real(v, p.name)
        if self.validate is not None:
            problem = self.validate(out)
            if problem is not None:
                name, msg = problem
                raise ArgumentError(msg, check.name(name))
        return out

    def _pytree(self, values: Mapping, u_lo, u_hi, V_range, alpha_range):
        """The parameters as a :attr:`params_type` pytree of numpy float64 arrays (no JAX)."""
        f = lambda v: np.asarray(v, dtype=float)  # noqa: E731
        leaves = {}
        for p in self.parameters:
            v = values[p.name]
            if p.kind == "polynomial":
                poly = np.zeros(p.length)
                a = np.asarray(v, float)
                poly[p.length - a.size :] = a
                leaves[p.name] = poly
            else:
                leaves[p.name] = f(v)
        return self.params_type(
            **leaves, u_lo=f(u_lo), u_hi=f(u_hi), V_range=f(V_range), alpha_range=f(alpha_range)
        )

    # ---- a user's model
    @classmethod
    def from_function(
        cls,
        dynamics: Callable,
        params: Mapping,
        *,
        inputs: tuple = ("T", "delta_e"),
        limits: Mapping | None = None,
        envelope: Mapping | None = None,
        states: tuple = STATE_NAMES,
        units: Mapping | None = None,
        symbols: tuple | None = None,
        positive: tuple = (),
        trim_guess: tuple = (0.02, 0.5, 0.0),
        name: str | None = None,
        description: str = "",
    ) -> Model:
        """A structure from your own pure JAX function.

        Parameters
        ----------
        dynamics : callable
            ``dynamics(params, x, u) -> ẋ``, written in ``jax.numpy`` (it is traced, jitted,
            vmapped and differentiated): ``params`` a dict of the parameters (scalar arrays,
            1-D arrays for sequences), ``x = [V, α, θ, q]``, ``u`` the two inputs; returns the
            4 time derivatives.
        params : mapping
            Parameter names and values (SI units): the model's default aircraft.
        inputs : (str, str)
            Input names; the first is the one trim pins to find the steepest climb and
            descent (a thrust or throttle).
        limits : mapping, optional
            ``{input name: (lower, upper)}``; ``inf`` for no bound (the default).
        envelope : mapping
            ``{"V": (lo, hi), "alpha": (lo, hi)}``, where the model is valid (m/s, rad).
        states : tuple
            Must be ``("V", "alpha", "theta", "q")``: every trustuav structure is longitudinal.
        units : mapping, optional
            ``{parameter: unit}`` for the docs and errors.
        symbols : (str, str), optional
            The inputs as printed (default: their names).
        positive : tuple of str
            Parameters that must be positive (mass, inertia, density...).
        trim_guess : (float, float, float)
            First guess (α, u₀, u₁) for trim.
        name : str, optional
            Default: the function's name.
        description : str

        Returns
        -------
        Model
            Its default aircraft is ``trustuav.Aircraft.from_model(model)``.
        """
        if not callable(dynamics):
            raise check.wrong("dynamics", "a function dynamics(params, x, u)", dynamics)
        if not isinstance(states, (tuple, list)) or tuple(states) != STATE_NAMES:
            raise ArgumentError(
                f"states must be {list(STATE_NAMES)} (trustuav's structures are longitudinal), "
                f"got {check._show(states)}",
                "states",
            )
        if not isinstance(params, Mapping) or not params:
            raise check.wrong("params", "a dict of parameter names and values", params)
        if not (
            isinstance(inputs, (tuple, list))
            and len(inputs) == 2
            and all(isinstance(v, str) and re.fullmatch(r"[A-Za-z_]\w*", v) for v in inputs)
        ):
            raise check.wrong("inputs", "two input names (identifiers), e.g. ('T', 'delta_e')", inputs)
        inputs = tuple(inputs)
        if symbols is not None and not (
            isinstance(symbols, (tuple, list))
            and len(symbols) == 2
            and all(isinstance(v, str) for v in symbols)
        ):
            raise check.wrong("symbols", "two strings, the inputs as printed", symbols)
        for arg, v in (("units", units), ("limits", limits), ("envelope", envelope)):
            if v is not None and not isinstance(v, Mapping):
                raise check.wrong(arg, "a dict", v)
        if not isinstance(positive, (tuple, list, set, frozenset)) or not all(k in params for k in positive):
            raise check.wrong("positive", "a tuple of parameter names", positive)
        guess = check.array(trim_guess, "trim_guess", (3,), what="(alpha, u0, u1)")
        if name is not None:
            check.text(name, "name")
        check.text(description, "description")
        names = tuple(params)
        for k in names:
            if not (isinstance(k, str) and k.isidentifier() and not k.startswith("_")) or k in _TAIL:
                raise ArgumentError(
                    f"params: name {k!r} must be an identifier not starting with _, "
                    f"and none of {', '.join(_TAIL)}",
                    "params",
                )
        units = dict(units or {})
        spec = []
        for k in names:
            v = params[k]
            if isinstance(v, (list, tuple, np.ndarray)):
                a = check.array(v, f"params[{k!r}]", (None,), what="a number or a 1-D sequence of numbers")
                spec.append(Param(k, str(units.get(k, "-")), "polynomial", length=max(int(a.size), 1)))
            else:
                check.real(v, f"params[{k!r}]")
                spec.append(Param(k, str(units.get(k, "-")), "positive" if k in positive else "real"))
        lim = dict(limits or {})
        for k in lim:
            if k not in inputs:
                raise ArgumentError(f"limits: {k!r} is not an input (inputs: {list(inputs)})", "limits")
        limits_ = []
        for k in inputs:
            b = check.array(
                lim.get(k, (-math.inf, math.inf)),
                "limits",
                (2,),
                what=f"{k}'s (lower, upper)",
                allow_inf=True,
            )
            if not b[0] < b[1]:
                raise ArgumentError(f"limits: {k} must have lower < upper, got {b.tolist()}", "limits")
            limits_.append(tuple(b.tolist()))
        limits_ = tuple(limits_)
        if envelope is None or set(envelope) != {"V", "alpha"}:
            raise ArgumentError('envelope must be {"V": (lo, hi), "alpha": (lo, hi)} (m/s, rad)', "envelope")
        env = tuple(
            tuple(check.array(envelope[k], "envelope", (2,), what=f"{k}'s (lower, upper)").tolist())
            for k in ("V", "alpha")
        )
        trim_guess = tuple(guess.tolist())
        label = name or getattr(dynamics, "__name__", "model")
        ptype = _user_params_type(dynamics, names)
        model = cls(
            name=label,
            params_type=ptype,
            parameters=tuple(spec),
            inputs=inputs,
            input_symbols=tuple(symbols) if symbols else inputs,
            input_units=("-", "rad"),
            limits=limits_,
            envelope=env,
            defaults=dict(params),
            trim_guess=trim_guess,
            source=_where(dynamics),
            description=description,
            function=dynamics,
        )
        model._check_values(model.defaults)
        return model


# --------------------------------------------------------------------------- user types
_USER_TYPES: dict = {}


def _where(fn) -> str:
    mod = getattr(fn, "__module__", None) or "?"
    return f"{mod}:{getattr(fn, '__qualname__', getattr(fn, '__name__', '?'))}"


def _source_token(fn) -> str:
    """A hash of the source file that defines ``fn`` (an edit there re-traces the programs in
    the cache); ``nocache`` where it has none (typed at a prompt): then its programs are never
    stored on disk."""
    try:
        path = inspect.getsourcefile(fn)
        text = open(path, "rb").read() if path else None
    except (TypeError, OSError):
        text = None
    if not text:
        return "nocache"
    return hashlib.sha256(text + _where(fn).encode()).hexdigest()[:16]


def _user_params_type(fn, names: tuple) -> type:
    """One NamedTuple type per (function, parameter names), registered with the engine: its
    name carries a hash of the function's source, which keys the stored programs."""
    key = (fn, names)
    t = _USER_TYPES.get(key)
    if t is None:
        base = re.sub(r"\W", "_", getattr(fn, "__name__", "model"))
        t = namedtuple(f"UserParams_{base}_{_source_token(fn)}", (*names, *_TAIL))
        from ..engine._dynamics import register_structure

        def user_dynamics(p, x, u, _fn=fn, _names=names):
            import jax.numpy as jnp

            return jnp.asarray(_fn({k: getattr(p, k) for k in _names}, x, u))

        register_structure(t, user_dynamics)
        _USER_TYPES[key] = t
    return t


# --------------------------------------------------------------------------- built in
def _langelaan() -> Model:
    from ..engine._dynamics import POLAR_LEN, AircraftParams

    def validate(v):
        coupling = v["rho"] * v["wing_area"] * v["chord"] / (4.0 * v["mass"])
        k = 1.0 + coupling * v["CL_alphadot"]
        if not k > 0:
            return (
                "CL_alphadot",
                f"CL_alphadot = {v['CL_alphadot']:g} makes k = 1 + rho*S*c/(4m)*CL_alphadot = {k:.4g} "
                f"<= 0, and the alpha equation divides by k; CL_alphadot must be above "
                f"-4m/(rho*S*c) = {-1.0 / coupling:.6g}",
            )
        return None

    P = Param
    params = (
        P("mass", "kg", "positive"),
        P("wing_area", "m^2", "positive"),
        P("chord", "m", "positive", "mean aerodynamic chord"),
        P("Iyy", "kg m^2", "positive", "pitch moment of inertia"),
        P("rho", "kg/m^3", "positive", "air density"),
        P("g", "m/s^2", "positive", "gravity"),
        P("CL0", "-"),
        P("CL_alpha", "1/rad"),
        P("CL_alphadot", "-", description="per non-dimensional rate"),
        P("CL_q", "-", description="per non-dimensional rate"),
        P("CL_de", "1/rad"),
        P("CD_de", "1/rad"),
        P("Cm0", "-"),
        P("Cm_alpha", "1/rad"),
        P("Cm_q", "-", description="per non-dimensional rate"),
        P("Cm_de", "1/rad"),
        P("drag_polar", "-", "polynomial", "C_D = polyval(drag_polar, C_L), highest power first", POLAR_LEN),
    )
    return Model(
        name="langelaan",
        params_type=AircraftParams,
        parameters=params,
        inputs=("CT", "delta_e"),
        input_symbols=("C_T", "δe"),
        input_units=("-", "rad"),
        input_descriptions=("thrust coefficient (thrust = q̄·S·CT)", "elevator, positive pitches the nose up"),
        limits=((0.0, math.inf), (-0.35, 0.35)),
        trim_guess=(0.0, 0.02, 0.0),
        description="the paper's MAV: thrust-coefficient input, linear lift, a drag polar (paper eq. 6)",
        validate=validate,
    )


def _aerosonde() -> Model:
    from ..engine._aerosonde import AerosondeParams

    units = {
        "mass": "kg", "Jy": "kg m^2", "S_wing": "m^2", "c": "m", "rho": "kg/m^3", "gravity": "m/s^2",
        "C_L_alpha": "1/rad", "C_L_delta_e": "1/rad", "C_D_delta_e": "1/rad", "C_m_alpha": "1/rad",
        "C_m_delta_e": "1/rad", "M": "1/rad", "alpha0": "rad", "D_prop": "m", "KV": "V s/rad",
        "KQ": "N m/A", "R_motor": "ohm", "i0": "A", "V_max": "V",
    }  # fmt: skip
    positive = {
        "mass",
        "Jy",
        "S_wing",
        "c",
        "rho",
        "gravity",
        "e",
        "AR",
        "M",
        "D_prop",
        "KV",
        "KQ",
        "R_motor",
        "V_max",
    }
    params = tuple(
        Param(k, units.get(k, "-"), "positive" if k in positive else "real")
        for k in AerosondeParams._fields[:-4]
    )
    return Model(
        name="aerosonde",
        params_type=AerosondeParams,
        parameters=params,
        inputs=("delta_t", "delta_e"),
        input_symbols=("δt", "δe"),
        input_units=("-", "rad"),
        input_descriptions=(
            "throttle, 0 to 1 (motor voltage V_max·δt)",
            "elevator, positive pitches the nose up",
        ),
        limits=((0.0, 1.0), (-math.pi / 4, math.pi / 4)),
        trim_guess=(0.05, 0.6, 0.1),
        description=(
            "Beard & McLain's Aerosonde: throttle input with a motor and propeller model, lift blended "
            "to a flat plate past stall, quadratic drag"
        ),
    )


_BUILTIN = {"langelaan": _langelaan, "aerosonde": _aerosonde}
_MADE: dict = {}


def builtin_structure(name: str) -> Model:
    """The built-in structure ``name`` (``langelaan`` or ``aerosonde``)."""
    if name not in _MADE:
        _MADE[name] = _BUILTIN[name]()
    return _MADE[name]


def structure_from_spec(spec: str, where: str = "structure") -> Model:
    """A built-in name, or ``package.module:attribute`` naming a :class:`Model` (imported,
    never evaluated); an :class:`AircraftFileError` naming ``where`` otherwise."""
    if spec in _BUILTIN:
        return builtin_structure(spec)
    m = re.fullmatch(r"([A-Za-z_][\w]*(?:\.[A-Za-z_]\w*)*):([A-Za-z_]\w*)", spec)
    if not m:
        raise AircraftFileError(
            f"{where} = {spec!r}: not a structure; use {' or '.join(map(repr, _BUILTIN))}, or "
            "'package.module:name' naming a trustuav.Model"
        )
    try:
        module = importlib.import_module(m.group(1))
    except Exception as e:  # an import runs the user's code: any exception can come out of it
        raise AircraftFileError(
            f"{where} = {spec!r}: importing {m.group(1)} failed ({type(e).__name__}: {e}); "
            "make the module importable (install it, or add its folder to PYTHONPATH)"
        ) from None
    obj = getattr(module, m.group(2), None)
    if not isinstance(obj, Model):
        raise AircraftFileError(
            f"{where} = {spec!r}: {m.group(1)}.{m.group(2)} is "
            f"{'missing' if obj is None else type(obj).__name__}, not a trustuav.Model "
            "(build one with trustuav.Model.from_function)"
        )
    return obj
