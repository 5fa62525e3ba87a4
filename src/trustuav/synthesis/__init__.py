"""Design for trust: controllers made to fly a chosen flight control mode (docs/design-for-trust.md).

- :func:`synthesize`: the LFC family member whose auxiliary equilibrium flies γ*, with C_T and
  δe within the limits at x_a and along the transients from stated starting states, and the
  least κ(V) (or the largest Bauer–Fike radius);
- :func:`synthesize_child`: a child for a parent that also keeps eq. 22 along the parent's
  trajectory, kept for the largest fraction of verified decision times;
- :func:`reference_point`, :func:`reference_model`: design at the paper's point, at a trim, or
  at any (x, u).

JAX is imported when a name here is first used, not at ``import trustuav``.
"""

from __future__ import annotations

import importlib

_NAMES = {
    "CHILD_POLE_REGION": "_design",
    "CT_MARGIN": "_design",
    "DEFAULT_POLES": "_design",
    "GAMMA_TOL": "_design",
    "ChildSynthesis": "_design",
    "Synthesis": "_design",
    "SynthesisError": "_design",
    "parse_pole_region": "_design",
    "reference_model": "_design",
    "reference_point": "_design",
    "synthesize": "_design",
    "synthesize_child": "_design",
    "transients": "_design",
}

__all__ = sorted(_NAMES)


def __getattr__(name: str):
    if name in _NAMES:
        return getattr(importlib.import_module(f"{__name__}._design"), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
