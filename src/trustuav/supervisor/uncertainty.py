"""Aircraft variants and wind for verification under uncertainty.

A set of variants is the nominal aircraft (variant 0) and ``count − 1`` samples with chosen
parameters scaled by ``1 + U(−r, r)`` (seeded), each with the declared wind: a constant
disturbance on [V̇, α̇] plus a gust ``amp · sin(2π t / period + phase)``, the phase drawn per
variant (variant 0: phase 0, the wind the flown aircraft meets). The variants are stacked
:class:`~trustuav.engine.AircraftParams`, so verification flies them all in one batched call.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..errors import TrustUAVError

__all__ = ["UNCERTAIN_FIELDS", "Variants", "nominal", "sample_variants"]

UNCERTAIN_FIELDS = (
    "mass",
    "wing_area",
    "chord",
    "Iyy",
    "rho",
    "CL0",
    "CL_alpha",
    "CL_alphadot",
    "CL_q",
    "CL_de",
    "CD_de",
    "Cm0",
    "Cm_alpha",
    "Cm_q",
    "Cm_de",
)
"""Aircraft parameters a variant may scale."""


@dataclass(frozen=True, eq=False)
class Variants:
    """Stacked aircraft parameters (leading axis ``count``) and their winds.

    Attributes
    ----------
    params : AircraftParams with a leading axis
    wind : Wind with a leading axis
    scales : dict of str to ndarray (count,)
        The factor applied to each uncertain parameter, per variant.
    seed : int or None
    """

    params: object = field(repr=False)
    wind: object = field(repr=False)
    scales: dict
    seed: int | None = None

    @property
    def count(self) -> int:
        return int(np.shape(self.wind.omega)[0])

    def describe(self, v: int) -> str:
        if v == 0:
            return "nominal"
        return ", ".join(f"{k} ×{s[v]:.3f}" for k, s in self.scales.items()) or "nominal"

    def one(self, v: int):
        """``(params, wind)`` of variant ``v``, unbatched."""
        import jax

        return jax.tree.map(lambda a: np.asarray(a)[v], self.params), jax.tree.map(
            lambda a: np.asarray(a)[v], self.wind
        )

    def to_dict(self) -> dict:
        w = self.wind
        return {
            "count": self.count,
            "seed": self.seed,
            "scales": {k: [float(np.min(s)), float(np.max(s))] for k, s in self.scales.items()},
            "wind_const": np.asarray(w.const)[0].tolist(),
            "gust_amplitude": np.asarray(w.amp)[0].tolist(),
            "gust_omega": float(np.asarray(w.omega)[0]),
        }


def _wind(count, const, amp, omega, phase):
    from ._kernel import Wind

    return Wind(
        np.broadcast_to(np.asarray(const, float), (count, 2)).copy(),
        np.broadcast_to(np.asarray(amp, float), (count, 2)).copy(),
        np.full(count, float(omega)),
        np.asarray(phase, float).reshape(count, 2),
    )


def nominal(params) -> Variants:
    """The nominal aircraft alone, no wind."""
    from ..engine._api import stack

    return Variants(stack([params]), _wind(1, [0, 0], [0, 0], 0.0, np.zeros((1, 2))), {}, None)


def sample_variants(
    params,
    count: int,
    *,
    seed: int = 0,
    relative: dict | None = None,
    wind_const=(0.0, 0.0),
    gust=(0.0, 0.0),
    gust_period: float = 5.0,
) -> Variants:
    """Variant 0 the nominal ``params``; the others with each parameter in ``relative`` scaled
    by ``1 + U(−r, r)``; every variant with the wind ``wind_const + gust · sin(2π t /
    gust_period + phase)``, phase 0 for variant 0 and U(0, 2π) for the others (per component).

    Parameters
    ----------
    params : AircraftParams
    count : int
        Number of variants, the nominal one included (≥ 1).
    seed : int
    relative : dict of str to float
        Half-widths of the relative spread, e.g. ``{"mass": 0.01, "CL_alpha": 0.1}``.
    wind_const, gust : (float, float)
        On [V̇ (m/s²), α̇ (rad/s)].
    gust_period : float
        s.
    """
    from ..engine._api import stack

    relative = dict(relative or {})
    if count < 1:
        raise TrustUAVError(f"the number of variants must be at least 1, got {count}")
    for k, r in relative.items():
        if k not in UNCERTAIN_FIELDS:
            raise TrustUAVError(f"uncertain parameter {k!r} is not one of {', '.join(UNCERTAIN_FIELDS)}")
        if not 0 <= r < 1:
            raise TrustUAVError(f"the relative spread of {k} must be in [0, 1), got {r}")
    if not gust_period > 0:
        raise TrustUAVError(f"the gust period must be positive, got {gust_period}")
    rng = np.random.default_rng(seed)
    scales = {k: np.r_[1.0, 1.0 + rng.uniform(-r, r, count - 1)] for k, r in relative.items()}
    phase = np.vstack([np.zeros((1, 2)), rng.uniform(0, 2 * np.pi, (count - 1, 2))])
    members = []
    for v in range(count):
        members.append(
            params._replace(**{k: np.asarray(params._asdict()[k]) * s[v] for k, s in scales.items()})
        )
    return Variants(
        stack(members),
        _wind(count, wind_const, gust, 2 * np.pi / gust_period, phase),
        scales,
        seed,
    )
