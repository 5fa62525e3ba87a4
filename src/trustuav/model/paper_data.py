"""The paper's printed numbers, signs restored (docs/model.md#linear-model-and-gains), as ``data/*.toml``."""

from __future__ import annotations

from functools import lru_cache
from importlib import resources

import numpy as np

from .._io import tomllib

__all__ = [
    "default_airspeed",
    "default_point",
    "default_x0",
    "is_paper_structure",
    "paper_reference",
    "paper_values",
    "paper_x0",
    "require_paper_structure",
]


@lru_cache(maxsize=1)
def _raw() -> str:
    return (resources.files("trustuav") / "data" / "paper-values.toml").read_text(encoding="utf-8")


def paper_values() -> dict:
    """Everything the paper prints: reference point, A, B, G1..G4, Table 1, eq. 23, x0."""
    return tomllib.loads(_raw())


def paper_reference() -> tuple[np.ndarray, np.ndarray]:
    """The paper's reference point ``x_ref = [21.021, 0, 0, 0]``, ``u_ref = [0.0163, 0]``."""
    ref = paper_values()["reference"]
    return np.asarray(ref["x"], float), np.asarray(ref["u"], float)


def paper_x0() -> np.ndarray:
    """The initial condition used throughout the paper's Section 5."""
    return np.asarray(paper_values()["simulation"]["x0"], float)


# --------------------------------------------------------------------------- defaults per aircraft
def is_paper_structure(aircraft) -> bool:
    """Whether ``aircraft`` has the paper's model structure (``langelaan``): the paper's
    reference point, x0 and gains G1..G4 mean something only there."""
    return aircraft.model.name == "langelaan"


def require_paper_structure(aircraft, what: str, fix: str) -> None:
    """An :class:`~trustuav.errors.ArgumentError` when ``aircraft`` is not of the paper's
    structure: ``what`` (e.g. "the paper's set of gains G1..G4") is the paper's MAV's, and
    ``fix`` says what to use instead."""
    if not is_paper_structure(aircraft):
        from ..errors import ArgumentError

        raise ArgumentError(
            f"{what} is defined for the paper's MAV (structure langelaan) only, and aircraft "
            f"{aircraft.name!r} has structure {aircraft.model.name}; {fix}"
        )


def default_airspeed(aircraft) -> float:
    """The airspeed of a trim when none is given: the paper's 21.021 m/s on its structure, the
    middle of the envelope's airspeeds on any other."""
    if is_paper_structure(aircraft):
        return float(paper_reference()[0][0])
    lo, hi = aircraft.V_range
    return 0.5 * (lo + hi)


def default_point(aircraft) -> tuple[np.ndarray, np.ndarray, str]:
    """``(x_ref, u_ref, label)`` where a design is built when no point is given: the paper's
    reference on its structure, else the level trim at :func:`default_airspeed`."""
    if is_paper_structure(aircraft):
        x, u = paper_reference()
        return x, u, "paper"
    from .trim import trim

    V = default_airspeed(aircraft)
    op = trim(aircraft, V, 0.0)
    return op.state, op.input, f"trim V={V:g} gamma=0"


def default_x0(aircraft) -> np.ndarray:
    """The initial condition when none is given: the paper's x0 on its structure, else the
    :func:`default_point` state offset by the paper's x0 − x_ref (α, θ, q nudged by 2e-4,
    1e-4 rad and 1e-4 rad/s)."""
    if is_paper_structure(aircraft):
        return paper_x0()
    offset = paper_x0() - paper_reference()[0]
    return default_point(aircraft)[0] + offset
