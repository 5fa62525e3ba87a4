"""Controller files: the TOML schema, :func:`load_controllers`, :func:`save_controllers`, the
paper's G1..G4 (:func:`paper_controllers`) and the shipped FCM library (:func:`library_path`)."""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from importlib import resources
from pathlib import Path

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

from .. import _checks as check
from ..errors import ControllerFileError, DesignError
from ..model.aircraft import Aircraft, aircraft_arg, schema_message
from ..model.linearize import linearize
from .controller import Controller, controller_arg
from .methods import METHODS, given
from .poles import format_pole

__all__ = [
    "FCM_KEYS",
    "MAX_CONTROLLERS",
    "check_fcm_table",
    "library_path",
    "load_controllers",
    "paper_controllers",
    "save_controllers",
]

MAX_CONTROLLERS = 1000
"""Most controllers one controller file may hold."""


class _Strict(BaseModel):
    # As the aircraft file: a string or a boolean where a number belongs is an error.
    model_config = ConfigDict(extra="forbid", strict=True, allow_inf_nan=False)


class _GainEntry(_Strict):
    gain: list[list[float]]
    poles: list[str | float] | None = Field(default=None, max_length=64)
    method: str = "given"
    # The FCM a library member flies (x_a, gamma, kappa, ...), as `trustuav library build`
    # writes it: informational, but checked wherever the file is loaded (check_fcm_table).
    fcm: dict | None = None

    @field_validator("gain")
    @classmethod
    def _shape(cls, g):
        if len(g) != 2 or any(len(r) != 4 for r in g):
            shape = f"{len(g)} rows of {sorted({len(r) for r in g})} numbers"
            raise ValueError(f"gain must be 2 rows of 4 numbers (inputs x states), got {shape}")
        return g

    @field_validator("method")
    @classmethod
    def _method(cls, m):
        if m not in ("given", *METHODS):
            raise ValueError(f"method must be one of 'given', 'lfc', 'robust', 'lqr', got {m!r}")
        return m


class _Reference(_Strict):
    x: list[float] = Field(min_length=4, max_length=4)
    u: list[float] = Field(min_length=2, max_length=2)

    @model_validator(mode="after")
    def _airspeed(self) -> _Reference:
        if not self.x[0] > 0:
            raise ValueError(
                f"x: the airspeed V = {self.x[0]:g} m/s must be positive (the model divides by V)"
            )
        return self


class _ControllerFile(_Strict):
    reference: _Reference | None = None
    controllers: dict[str, _GainEntry] = Field(min_length=1, max_length=MAX_CONTROLLERS)

    @field_validator("controllers")
    @classmethod
    def _names(cls, cs):
        for n in cs:
            if not n.strip() or not n.isprintable() or len(n) > 64:
                raise ValueError(f"controller names must be 1 to 64 printable characters, got {n!r}")
        return cs


_CONTROLLER_EXAMPLE = "`trustuav design --save` writes one; see the README"

FCM_KEYS = {
    "gamma_target": "a number",
    "gamma": "a number",
    "mode": "a string",
    "state": "4 numbers",
    "input": "2 numbers",
    "climb_rate": "a number",
    "kappa": "a number",
    "bauer_fike_radius": "a number",
    "min_CT": "a number",
    "within_limits": "true or false",
    "poles": "a list of [re, im] pairs",
    "free_parameters": "a list of numbers",
}
"""The keys of a library member's ``[controllers.NAME.fcm]`` table (what ``trustuav library
build`` writes), and what each holds."""


def _number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and np.isfinite(v)


def _numbers(v, n: int | None = None) -> bool:
    return isinstance(v, list) and (n is None or len(v) == n) and all(_number(x) for x in v)


_FCM_CHECKS = {
    "a number": _number,
    "a string": lambda v: isinstance(v, str),
    "4 numbers": lambda v: _numbers(v, 4),
    "2 numbers": lambda v: _numbers(v, 2),
    "true or false": lambda v: isinstance(v, bool),
    "a list of [re, im] pairs": lambda v: (
        isinstance(v, list) and len(v) <= 64 and all(_numbers(p, 2) for p in v)
    ),
    "a list of numbers": lambda v: _numbers(v) and len(v) <= 64,
}


def check_fcm_table(name: str, table: dict, source: str) -> dict:
    """A library member's ``fcm`` table checked: unknown keys (a typo) and values of the wrong
    type are a :class:`ControllerFileError` naming the file and the key. Every loader of a
    controller file applies it (:func:`load_controllers`, hence ``--controllers``, a mission's
    ``controllers``, ``library matrix`` and :func:`trustuav.synthesis.library.load_library`)."""
    for k, v in table.items():
        what = FCM_KEYS.get(k)
        if what is None:
            raise ControllerFileError(
                f"controller file {source}: key 'controllers.{name}.fcm.{k}' is unknown (check its "
                f"spelling); known: {', '.join(FCM_KEYS)}"
            )
        if not _FCM_CHECKS[what](v):
            shown = repr(v) if len(repr(v)) <= 60 else repr(v)[:57] + "..."
            raise ControllerFileError(
                f"controller file {source}: key 'controllers.{name}.fcm.{k}' must be {what}, got {shown}"
            )
    return table


def load_controllers(
    path: str | Path | None = None,
    aircraft: Aircraft | None = None,
    *,
    allow_unstable: bool = False,
) -> dict[str, Controller]:
    """Load named gains from a TOML file: an optional ``[reference]`` with ``x`` and ``u``, and
    ``[controllers.NAME]`` tables with ``gain`` (2×4) and optional ``poles`` (the format
    :func:`save_controllers` writes; the paper's gains are the same sections of
    ``data/paper-values.toml``).

    Numbers must be numbers (a string or a boolean is an error, not converted), unknown
    keys are errors, the reference point must lie in the aircraft's envelope, and poles
    must be a full set (conjugate pairs complete, one per state, none repeated more than
    rank(B) times).

    Parameters
    ----------
    path : str, Path or None
        None (or ``"paper"``) loads the paper's G1..G4.
    aircraft : Aircraft, optional
        The aircraft to linearise at the file's reference point; the default aircraft if
        omitted. The reference defaults to the paper's when the file has none.
    allow_unstable : bool
        Silence the warning for a gain that does not stabilise A − B G.

    Raises
    ------
    ControllerFileError
        One line naming the file, the key and the problem.
    """
    from .._io import read_toml

    if aircraft is not None:
        aircraft_arg(aircraft)
    check.flag(allow_unstable, "allow_unstable")
    if path is None or str(path) == "paper":
        from ..model.paper_data import paper_values, require_paper_structure

        if aircraft is not None:
            require_paper_structure(
                aircraft,
                "the paper's set of gains G1..G4",
                "design controllers for it (trustuav design --at trim --save FILE, or trustuav study) "
                "and pass that file",
            )

        pv = paper_values()
        raw, source = {k: pv[k] for k in ("reference", "controllers")}, "trustuav/data/paper-values.toml"
    else:
        if not isinstance(path, (str, os.PathLike)):
            raise check.wrong("path", "the path of a controller file, 'paper' or None", path)
        p = Path(path)
        if str(path) == "library" and not p.exists():  # the shipped FCM library
            if aircraft is not None:
                from ..model.paper_data import require_paper_structure

                require_paper_structure(
                    aircraft,
                    "the shipped FCM library ('library')",
                    "build one for it (trustuav library build SPEC, or trustuav study) and pass that file",
                )
            p = library_path()
        hint = "pass 'paper' or the path of a TOML file written by `trustuav design --save`"
        raw, source = read_toml(p, "controller file", ControllerFileError, hint), str(p)
    try:
        f = _ControllerFile.model_validate(raw)
    except ValidationError as e:
        raise ControllerFileError(
            schema_message(f"controller file {source}", e, _CONTROLLER_EXAMPLE)
        ) from None
    ac = aircraft or Aircraft.default()
    if f.reference is None:
        from ..model.paper_data import paper_reference, require_paper_structure

        require_paper_structure(
            ac,
            f"controller file {source}: a file without [reference]",
            "add its [reference] x and u",
        )
        x_ref, u_ref = paper_reference()
    else:
        x_ref, u_ref = np.asarray(f.reference.x), np.asarray(f.reference.u)
        why = ac.envelope_violation(x_ref)
        if why is not None:
            raise ControllerFileError(
                f"controller file {source}: key 'reference.x' = {x_ref.tolist()} is outside the envelope of "
                f"aircraft {ac.name!r}: {why}"
            )
    model = linearize(ac, x_ref, u_ref)
    if not (np.all(np.isfinite(model.A)) and np.all(np.isfinite(model.B))):
        raise ControllerFileError(
            f"controller file {source}: the aircraft's linearisation at key 'reference' is not finite"
        )
    for name, entry in f.controllers.items():
        if entry.fcm is not None:
            check_fcm_table(name, entry.fcm, source)
    out = {}
    for name, entry in f.controllers.items():
        try:
            c = given(model, entry.gain, name=name, poles=entry.poles, allow_unstable=allow_unstable)
        except DesignError as e:
            raise ControllerFileError(f"controller file {source}: key 'controllers.{name}': {e}") from None
        if entry.method != "given":
            c = Controller(name, c.gain, model, entry.method, c.requested_poles, {"from": source})
        out[name] = c
    return out


def library_path() -> Path:
    """The shipped FCM library (``data/fcm-library.toml``): a controller file with the
    library's own tables, named ``library`` wherever a controller file is asked for."""
    return Path(str(resources.files("trustuav") / "data" / "fcm-library.toml"))


def paper_controllers(aircraft: Aircraft | None = None) -> dict[str, Controller]:
    """The paper's G1..G4 at the paper's reference point, on ``aircraft``'s linearisation.

    Parameters
    ----------
    aircraft : Aircraft, optional
        The default aircraft if omitted.
    """
    return load_controllers(None, aircraft)


def save_controllers(controllers: Sequence[Controller], path: str | Path, *, overwrite: bool = False) -> Path:
    """Write controllers to a TOML file that :func:`load_controllers` reads back.

    Refuses to overwrite an existing file unless ``overwrite=True``. The file is written
    atomically (a temporary file in the same folder, then renamed): a failed write leaves
    no partial file and an existing one untouched.

    Parameters
    ----------
    controllers : sequence of Controller
        All on the same reference point.
    path : str or Path
    overwrite : bool

    Raises
    ------
    OutputError
        When ``path`` exists (without ``overwrite``), is a directory or a device, lies under
        a file or in a folder that cannot be written, or the disk is full.
    """
    import tomli_w

    from .._io import atomic_write_text, check_output

    if isinstance(controllers, Controller):
        controllers = [controllers]
    if isinstance(controllers, (str, bytes, Mapping)) or not isinstance(controllers, Sequence):
        raise check.wrong("controllers", "a sequence of Controllers", controllers)
    for i, c in enumerate(controllers):
        controller_arg(c, f"controllers[{i}]")
    check.flag(overwrite, "overwrite")
    if not isinstance(path, (str, os.PathLike)):
        raise check.wrong("path", "a file path", path)
    if not controllers:
        raise ControllerFileError("no controllers to save")
    names = [c.name for c in controllers]
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise ControllerFileError(f"controller names must be unique in one file; {', '.join(dup)} repeats")
    for c in controllers:
        if not c.name.strip() or not c.name.isprintable() or len(c.name) > 64:
            raise ControllerFileError(
                f"controller names must be 1 to 64 printable characters to be read back, got {c.name!r}"
            )
    p = check_output(path, overwrite=overwrite, arg="path")
    ref = controllers[0].model
    data: dict = {
        "reference": {"x": [float(v) for v in ref.x_ref], "u": [float(v) for v in ref.u_ref]},
        "controllers": {},
    }
    header = [
        "# trustuav controllers: u = u_ref - G (x - x_ref)",
        "# states [V, alpha, theta, q], inputs [CT, delta_e]",
    ]
    for c in controllers:
        if not (np.array_equal(c.x_ref, ref.x_ref) and np.array_equal(c.u_ref, ref.u_ref)):
            raise ControllerFileError("all controllers in one file must share the reference point")
        poles = c.requested_poles if c.requested_poles is not None else c.poles
        data["controllers"][c.name] = {
            "gain": [[float(v) for v in row] for row in c.gain],  # written with repr: exact
            "poles": [format_pole(complex(p), exact=True) for p in poles],
            "method": c.method,
        }
        header.append(f"# {c.name}: kappa = {c.kappa:.6g}")
    return atomic_write_text(
        p, "\n".join(header) + "\n" + tomli_w.dumps(data), overwrite=overwrite, arg="path"
    )
