"""The paper's printed numbers, signs restored (docs/model.md#linear-model-and-gains), as ``data/*.toml``."""

from __future__ import annotations

from functools import lru_cache
from importlib import resources

import numpy as np

from .._io import tomllib

__all__ = ["paper_reference", "paper_values"]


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
