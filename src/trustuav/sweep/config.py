"""The sweep's configuration file (TOML), validated before any work starts.

Schema (every key but ``t_d`` and ``[initial_conditions]`` has a default; unknown keys are
errors, and numbers must be numbers)::

    aircraft = "default"          # or the path of an aircraft TOML file
    controllers = "paper"         # or the path of a controller TOML file
    pairs = "all"                 # or a list like ["G3>G1", "G3>G4"]: parent>child
    t_d = [1.0, 3.0, 6.0]         # decision times, s; each in (0, horizon]
    horizon = 20.0                # s; the child flies [t_d, t_d + horizon]
    input_policy = "check"        # "check", "saturate" or "ignore"
    chunk_size = 64               # initial conditions per task
    samples_per_flight = 51       # monitoring samples of each child flight
    sample_spacing = "quadratic"  # or "linear": where the samples sit in the horizon
    solver = "tsit5"              # "tsit5", "dopri5" or "dopri8"
    max_steps = 20000             # solver steps per flight

    [tolerances]
    rtol = 1e-9                   # the solver's, as trustuav.analysis.simulate's defaults
    atol = 1e-11
    convergence = 1e-4            # ‖x − x_a(child)‖₂ at the end of the horizon

    [initial_conditions]          # one of three kinds
    kind = "grid"                 # each axis: a number, a list, or {start, stop, num}
    V = 21.021
    alpha = {start = -0.02, stop = 0.02, num = 5}
    theta = [-0.01, 0.0, 0.01]
    q = 0.0001
    # kind = "uniform": lower = [4 numbers], upper = [4 numbers], count, seed
    # kind = "normal":  mean = [4 numbers], std = [4 numbers], count, seed

Paths are taken relative to the configuration file's folder. Decision times must lie in
(0, horizon]: each controller is flown alone from x0 over the horizon (that flight gives the
parent's state at every t_d, σmax at t_d for eq. 19, and each controller's own stability
region), so a t_d past the horizon has no parent state.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Annotated, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError

from .._checks import MAX_STEPS
from ..errors import TrustUAVError
from ..model.aircraft import STATE_NAMES
from ..options import CHECK_SOLVER

__all__ = [
    "MAX_AXIS",
    "MAX_CHUNK_VALUES",
    "MAX_HORIZON",
    "MAX_SWITCHES",
    "SweepConfig",
    "SweepConfigError",
    "SweepPlan",
    "load_config",
    "plan",
]

MAX_SWITCHES = 10_000_000
"""Most child flights (initial conditions × decision times × pairs) one sweep runs: the paper's
sweep is 11 340, a day of a large machine some millions."""
MAX_AXIS = 100_000
"""Most values on one axis of an initial-condition grid."""
MAX_CHUNK_VALUES = 10_000_000
"""Most monitoring samples one chunk holds at once (chunk_size × decision times × pairs ×
samples_per_flight, each a 6-number state in memory): the default chunk holds 117 504."""
MAX_HORIZON = 3600.0
"""Longest horizon of a sweep, s (a mission flies at most an hour too)."""


class SweepConfigError(TrustUAVError):
    """A sweep configuration is missing, not TOML, or does not follow the schema."""


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, strict=True, allow_inf_nan=False)


class _Linspace(_Strict):
    start: float
    stop: float
    num: int = Field(ge=0, le=MAX_AXIS)


Axis = float | Annotated[list[float], Field(max_length=MAX_AXIS)] | _Linspace


def _axis_size(a) -> int:
    return a.num if isinstance(a, _Linspace) else len(a) if isinstance(a, list) else 1


class GridIC(_Strict):
    kind: Literal["grid"]
    V: Axis
    alpha: Axis
    theta: Axis
    q: Axis

    @property
    def size(self) -> int:
        """How many initial conditions the grid holds (computed, not built)."""
        return math.prod(_axis_size(getattr(self, name)) for name in STATE_NAMES)

    def axes(self) -> list[np.ndarray]:
        out = []
        for name in STATE_NAMES:
            a = getattr(self, name)
            if isinstance(a, _Linspace):
                v = np.linspace(a.start, a.stop, a.num)
            else:
                v = np.atleast_1d(np.asarray(a, float))
            out.append(v)
        return out

    def samples(self) -> np.ndarray:
        mesh = np.meshgrid(*self.axes(), indexing="ij")
        return np.stack([m.ravel() for m in mesh], axis=1)


class UniformIC(_Strict):
    kind: Literal["uniform"]
    lower: list[float] = Field(min_length=4, max_length=4)
    upper: list[float] = Field(min_length=4, max_length=4)
    count: int = Field(ge=0, le=MAX_SWITCHES)
    seed: int = Field(default=0, ge=0)

    @property
    def size(self) -> int:
        return self.count

    def samples(self) -> np.ndarray:
        rng = np.random.default_rng(self.seed)
        lo, hi = np.asarray(self.lower), np.asarray(self.upper)
        return lo + (hi - lo) * rng.random((self.count, 4))


class NormalIC(_Strict):
    kind: Literal["normal"]
    mean: list[float] = Field(min_length=4, max_length=4)
    std: list[float] = Field(min_length=4, max_length=4)
    count: int = Field(ge=0, le=MAX_SWITCHES)
    seed: int = Field(default=0, ge=0)

    @property
    def size(self) -> int:
        return self.count

    def samples(self) -> np.ndarray:
        rng = np.random.default_rng(self.seed)
        return np.asarray(self.mean) + np.asarray(self.std) * rng.standard_normal((self.count, 4))


class _Tolerances(_Strict):
    rtol: float = Field(default=CHECK_SOLVER.rtol, gt=0)
    atol: float = Field(default=CHECK_SOLVER.atol, gt=0)
    convergence: float = Field(default=1e-4, gt=0)


class SweepConfig(_Strict):
    """Schema of a sweep configuration file; see the module docstring."""

    aircraft: str = "default"
    controllers: str = "paper"
    pairs: Literal["all"] | list[str] = "all"
    t_d: list[float]
    horizon: float = Field(default=20.0, gt=0, le=MAX_HORIZON)
    input_policy: Literal["check", "saturate", "ignore"] = "check"
    chunk_size: int = Field(default=64, ge=1, le=100_000)
    samples_per_flight: int = Field(default=51, ge=2, le=100_000)
    sample_spacing: Literal["quadratic", "linear"] = "quadratic"
    solver: Literal["tsit5", "dopri5", "dopri8"] = CHECK_SOLVER.solver
    max_steps: int = Field(default=CHECK_SOLVER.max_steps, ge=1, le=MAX_STEPS)
    tolerances: _Tolerances = _Tolerances()
    initial_conditions: Annotated[GridIC | UniformIC | NormalIC, Field(discriminator="kind")]


_BRANCHES = ("float", "int", "grid", "uniform", "normal")


def _branch(p: str) -> bool:
    """Whether a pydantic location part names a union's branch, not a key."""
    return p == _Linspace.__name__ or "[" in p or p in _BRANCHES


def _format(source: str, err: ValidationError) -> str:
    found = {}  # the key a union's branches share -> [(type, text)]
    for e in err.errors():
        loc = [str(p) for p in e["loc"]]
        key = ".".join(p for p in loc if not _branch(p)) or "(top level)"
        kinds = ("grid", "uniform", "normal")
        at = next((i for i, p in enumerate(loc) if _branch(p) and p not in kinds), None)
        group = ".".join(p for p in loc[:at] if not _branch(p)) if at is not None else key
        if e["type"] == "missing":
            text = f"key '{key}' is missing"
        elif e["type"] == "extra_forbidden":
            text = f"key '{key}' is not a known key (check its spelling)"
        elif e["type"] == "union_tag_invalid":
            tag = (e.get("ctx") or {}).get("tag", e.get("input"))
            text = f"key '{key}.kind' must be 'grid', 'uniform' or 'normal', got {tag!r}"
        elif e["type"] == "union_tag_not_found":
            text = f"key '{key}.kind' is missing ('grid', 'uniform' or 'normal')"
        else:
            got = repr(e.get("input"))
            got = got if len(got) <= 60 else got[:57] + "..."
            text = f"key '{key}': {e['msg']} (got {got})"
        found.setdefault(group, []).append((e["type"], text, e.get("input")))
    parts = []
    for key, errs in found.items():
        specific = [t for kind, t, _ in errs if not kind.endswith("_type")]
        if len(errs) > 1 and specific:
            # a value of one branch's type that breaks a bound of it: say the bound
            parts += specific
        elif len(errs) > 1 and key.startswith("initial_conditions."):
            got = repr(errs[0][2])
            got = got if len(got) <= 60 else got[:57] + "..."
            parts.append(
                f"key '{key}' must be a number, a list of numbers or a table {{start, stop, num}} (got {got})"
            )
        else:
            parts += [t for _, t, _ in errs]
    parts = list(dict.fromkeys(parts))
    if len(parts) > 3:
        parts = [*parts[:3], f"and {len(parts) - 3} more"]
    return f"sweep config {source}: " + "; ".join(parts)


def load_config(path: str | Path) -> SweepConfig:
    """Read and validate a sweep configuration (schema only; :func:`plan` checks the rest)."""
    from .._io import read_toml

    p = Path(path)
    raw = read_toml(p, "sweep config", SweepConfigError, "pass the path of a TOML file (see sweeps/)")
    return parse_config(raw, source=str(p))


def parse_config(raw: dict, *, source: str = "(dict)") -> SweepConfig:
    """Validate a configuration given as a dict (the parsed TOML)."""
    try:
        return SweepConfig.model_validate(raw)
    except ValidationError as e:
        raise SweepConfigError(_format(source, e)) from None


@dataclass(frozen=True, eq=False)
class SweepPlan:
    """A validated sweep, resolved: the aircraft, the controllers, the samples and the pairs.

    Attributes
    ----------
    config : SweepConfig
    source : str
        Where the config came from.
    aircraft : Aircraft
    controllers : dict of str to Controller
    names : list of str
        The controllers in the sweep (all of ``controllers``).
    pairs : list of (int, int)
        Indices into ``names``: (parent, child).
    x0 : ndarray, shape (n, 4)
    t_d : ndarray, shape (T,)
        Sorted.
    x_a : ndarray, shape (K, 4)
        Each controller's auxiliary equilibrium.
    sigma_aux : ndarray, shape (K,)
        σmax(E_c(x_a(c))), for eq. 20.
    config_hash : str
        SHA-256 of the normalised config and of the numbers it resolves to.
    """

    config: SweepConfig
    source: str
    aircraft: object
    controllers: dict
    names: list
    pairs: list
    x0: np.ndarray
    t_d: np.ndarray
    x_a: np.ndarray
    sigma_aux: np.ndarray
    config_hash: str
    normalised: dict = field(repr=False)

    @property
    def pair_labels(self) -> list[str]:
        return [f"{self.names[i]}>{self.names[j]}" for i, j in self.pairs]

    @property
    def n_chunks(self) -> int:
        return math.ceil(self.x0.shape[0] / self.config.chunk_size)

    @property
    def n_trajectories(self) -> int:
        """Child flights: samples × decision times × pairs."""
        return self.x0.shape[0] * self.t_d.size * len(self.pairs)

    def sample_grid(self) -> np.ndarray:
        """Where the child's monitoring samples sit, as fractions of the horizon in [0, 1]."""
        s = np.linspace(0.0, 1.0, self.config.samples_per_flight)
        return s**2 if self.config.sample_spacing == "quadratic" else s


def _resolve(spec: str, base: Path) -> Path:
    p = Path(spec).expanduser()
    return p if p.is_absolute() else base / p


def _pairs(cfg: SweepConfig, names: list[str], source: str) -> list[tuple[int, int]]:
    if cfg.pairs == "all":
        return [(i, j) for i in range(len(names)) for j in range(len(names)) if i != j]
    if not cfg.pairs:
        raise SweepConfigError(f"sweep config {source}: 'pairs' is empty; give 'all' or pairs like 'G3>G1'")
    out = []
    for text in cfg.pairs:
        parent, sep, child = (s.strip() for s in text.partition(">"))
        if not sep or not parent or not child:
            raise SweepConfigError(
                f"sweep config {source}: pair {text!r} must read PARENT>CHILD, e.g. 'G3>G1'"
            )
        for n in (parent, child):
            if n not in names:
                raise SweepConfigError(
                    f"sweep config {source}: pair {text!r} names an unknown controller {n!r}; "
                    f"known: {', '.join(names)}"
                )
        if parent == child:
            raise SweepConfigError(f"sweep config {source}: pair {text!r} switches {parent} to itself")
        ij = (names.index(parent), names.index(child))
        if ij in out:
            raise SweepConfigError(f"sweep config {source}: pair {text!r} is listed twice")
        out.append(ij)
    return out


def _bounded(pre: str, switches: int, what: str) -> None:
    """Refuse a sweep of more than :data:`MAX_SWITCHES` child flights, before it allocates."""
    if switches > MAX_SWITCHES:
        raise SweepConfigError(
            f"{pre} {what} = {switches:,} switches, more than the {MAX_SWITCHES:,} one sweep may fly; "
            "use fewer initial conditions or decision times, or split the sweep into several configs"
        )


def _digest(obj) -> str:
    return hashlib.sha256(json.dumps(obj, sort_keys=True).encode()).hexdigest()


def plan(config: SweepConfig | str | Path, *, base: str | Path | None = None) -> SweepPlan:
    """Check a configuration against the aircraft and the controllers, and resolve it.

    Everything that can be wrong is found here, before any flight: an empty set of initial
    conditions, one outside the aircraft's envelope, a pair naming an unknown controller, a
    decision time outside (0, horizon], a controller without an auxiliary equilibrium.

    Parameters
    ----------
    config : SweepConfig, or the path of its TOML file
    base : path, optional
        The folder relative paths in the config are taken from (the config file's folder, or
        the working directory for a :class:`SweepConfig`).
    """
    if isinstance(config, (str, os.PathLike)):
        source = str(config)
        base = Path(config).resolve().parent if base is None else Path(base)
        config = load_config(config)
    elif isinstance(config, SweepConfig):
        source = "(config)"
        base = Path.cwd() if base is None else Path(base)
    else:
        from .. import _checks as check

        raise check.wrong("config", "a SweepConfig or the path of a sweep config (TOML)", config)
    cfg = config
    pre = f"sweep config {source}:"
    # Decision times.
    td = np.asarray(cfg.t_d, float)
    if td.size == 0:
        raise SweepConfigError(f"{pre} 't_d' is empty; give at least one decision time, s")
    for t in td:
        if not (0.0 < t <= cfg.horizon):
            raise SweepConfigError(
                f"{pre} t_d = {t:g} s is outside (0, horizon = {cfg.horizon:g} s]; each decision time "
                "must be positive and at most the horizon"
            )
    if np.unique(td).size != td.size:
        raise SweepConfigError(f"{pre} 't_d' lists a decision time twice: {cfg.t_d}")
    td = np.sort(td)
    # Initial conditions: counted first, drawn only once the sweep is known to be of a size
    # that is allowed (a grid of 10^6 x 10^6 is refused, not built).
    ic = cfg.initial_conditions
    n = ic.size
    _bounded(pre, n * td.size, f"{n:,} initial conditions x {td.size} decision times")
    if isinstance(ic, GridIC):
        for name, ax in zip(STATE_NAMES, ic.axes()):
            if ax.size == 0:
                raise SweepConfigError(
                    f"{pre} the initial-condition grid is empty: axis '{name}' has no values"
                )
    elif ic.count == 0:
        raise SweepConfigError(f"{pre} the initial conditions are empty: 'count' is 0")
    if isinstance(ic, UniformIC) and not all(lo <= hi for lo, hi in zip(ic.lower, ic.upper)):
        raise SweepConfigError(f"{pre} 'initial_conditions.lower' must not exceed 'upper' on any axis")
    if isinstance(ic, NormalIC) and min(ic.std) < 0:
        raise SweepConfigError(f"{pre} 'initial_conditions.std' must not be negative")
    # Aircraft and controllers (their own loaders give file errors).
    from ..analysis.equilibria import auxiliary_equilibrium
    from ..controllers.files import load_controllers
    from ..model.aircraft import load_aircraft

    ac = load_aircraft(None if cfg.aircraft == "default" else _resolve(cfg.aircraft, base))
    cs = load_controllers(None if cfg.controllers == "paper" else _resolve(cfg.controllers, base), ac)
    names = list(cs)
    pairs = _pairs(cfg, names, source)
    P = len(pairs)
    _bounded(pre, n * td.size * P, f"{n:,} initial conditions x {td.size} decision times x {P} pairs")
    per_chunk = min(cfg.chunk_size, n) * td.size * P * cfg.samples_per_flight
    if per_chunk > MAX_CHUNK_VALUES:
        raise SweepConfigError(
            f"{pre} a chunk holds {per_chunk:,} monitoring samples at once (chunk_size {cfg.chunk_size} x "
            f"{td.size} decision times x {P} pairs x samples_per_flight {cfg.samples_per_flight}), more "
            f"than the {MAX_CHUNK_VALUES:,} allowed; lower chunk_size or samples_per_flight"
        )
    x0 = ic.samples()
    V_lo, V_hi = ac.V_range
    a_lo, a_hi = ac.alpha_range
    inside = np.isfinite(x0).all(axis=1) & (x0[:, 0] >= V_lo) & (x0[:, 0] <= V_hi)
    inside &= (x0[:, 1] >= a_lo) & (x0[:, 1] <= a_hi)
    if not inside.all():
        i = int(np.argmin(inside))
        why = ac.envelope_violation(x0[i])
        raise SweepConfigError(
            f"{pre} initial condition {i} = {x0[i].tolist()} is outside the envelope: {why}; move the "
            "initial conditions inside it"
        )
    x_a = np.stack([auxiliary_equilibrium(cs[n]).state for n in names])
    from ..analysis.monitor import monitor

    sigma_aux = np.array([float(monitor(cs[n], x_a[k][None]).sigma_max[0]) for k, n in enumerate(names)])
    from .._version import __version__

    normalised = cfg.model_dump(mode="json")
    numbers = {
        "aircraft": {k: np.asarray(v).tolist() for k, v in ac.params._asdict().items()},
        "controllers": {
            n: {k: np.asarray(v).tolist() for k, v in cs[n].gains._asdict().items()} for n in names
        },
        "trustuav": __version__,
    }
    h = _digest({"config": normalised, "numbers": numbers})
    return SweepPlan(
        config=cfg,
        source=source,
        aircraft=ac,
        controllers=cs,
        names=names,
        pairs=pairs,
        x0=x0,
        t_d=td,
        x_a=x_a,
        sigma_aux=sigma_aux,
        config_hash=h,
        normalised=normalised,
    )
