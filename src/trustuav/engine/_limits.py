"""Input limits: the applied input and the violation, one definition for numpy and JAX."""

from __future__ import annotations

import sys

import numpy as np

__all__ = ["apply_limits", "input_violation"]


def apply_limits(u, lo, hi, saturate):
    """The applied input: ``u`` clipped to ``[lo, hi]`` where ``saturate`` (0/1 or bool) is
    set, else ``u`` (numpy or jax arrays)."""
    xp = sys.modules["jax.numpy"] if type(u).__module__.startswith("jax") else np
    return xp.where(saturate, u.clip(lo, hi), u)


def input_violation(u, lo, hi):
    """How far each input is outside its limits, 0 inside (numpy or jax arrays)."""
    return (lo - u).clip(0.0) + (u - hi).clip(0.0)
