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

import lazy_loader as _lazy

__getattr__, __dir__, __all__ = _lazy.attach(
    __name__,
    submod_attrs={
        "child": ["CHILD_POLE_REGION", "ChildSynthesis", "synthesize_child"],
        "fcm": ["synthesize"],
        "reference": ["DEFAULT_POLES", "parse_pole_region", "reference_model", "reference_point"],
        "result": ["Synthesis", "SynthesisError", "transients"],
        "search": ["CT_MARGIN", "GAMMA_TOL"],
    },
)
