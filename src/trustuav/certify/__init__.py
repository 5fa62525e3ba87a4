"""Certified trust: regions of attraction with proofs (docs/certificates.md).

A *certificate* is a set ``{x : V(x − x_a) ≤ level}`` about a controller's auxiliary
equilibrium x_a from which the closed loop provably (``guarantee = "proof"``) or with a stated
confidence (``"statistical"``) converges to x_a:

- :mod:`.basin`: the simulated basin, many states about x_a flown by the batched engine;
- :mod:`._bnb`: interval branch-and-bound on the engine's own dynamics (V̇ < 0 on a set);
- :mod:`.quadratic`: a quadratic V shaped for the size of the proven set;
- :mod:`.statistical`: a set fitted to the basin, tested by the scenario bound;
- :mod:`.certificate`: the :class:`Certificate`; :mod:`.roa`: :func:`region_of_attraction`.

JAX is imported when a name here is first used, not at ``import trustuav``.
"""

import lazy_loader as _lazy

__getattr__, __dir__, __all__ = _lazy.attach(
    __name__,
    submod_attrs={
        "basin": ["BOX", "Basin", "simulate_basin"],
        "certificate": ["Certificate"],
        "roa": ["METHODS", "region_of_attraction"],
    },
)
