"""Aircraft variants and wind for verification under uncertainty, and the guarantee they give.

A set of variants is, in this order (docs/supervisor.md, *Uncertainty*):

- variant 0, the nominal aircraft, gust phase 0 (the wind the flown aircraft meets);
- every corner of the declared box (each uncertain parameter at ``1 − r`` or ``1 + r``: 2^k
  corners for k parameters with ``r > 0``, in :func:`itertools.product` order over the
  parameters as declared, lower side first), each flown at ``corner_phases`` gust phases
  ``2πj / corner_phases`` (both components, j = 0 … corner_phases − 1; one phase when there
  is no gust);
- ``count − 1`` random draws: each parameter scaled by ``1 + U(−r, r)``, the gust phases
  U(0, 2π) per component (seeded; the same draws as before the corners were added).

Every variant has the declared wind: a constant disturbance on [V̇, α̇] plus a gust ``amp ·
sin(2π t / period + phase)``. The variants are stacked :class:`~trustuav.engine.AircraftParams`,
so verification flies them all in one batched call.

What a switch verified over them means is :meth:`Variants.guarantee`: every corner passed (a
check at those points and phases, not a proof between them), and the N random draws passed,
which bounds the probability of failure over the box and the gust phase by the scenario bound
:func:`scenario_epsilon`, ε = ln(1/δ)/N, at confidence 1 − δ.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, field

import numpy as np

from .. import _checks as check
from ..errors import ArgumentError, TrustUAVError

__all__ = [
    "CORNER_PHASES",
    "DELTA",
    "MAX_CORNER_FIELDS",
    "MAX_CORNER_PHASES",
    "MAX_VARIANTS",
    "UNCERTAIN_FIELDS",
    "Guarantee",
    "Variants",
    "box_corners",
    "nominal",
    "sample_variants",
    "scenario_epsilon",
]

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
"""The paper's MAV's parameters a variant may scale (:func:`uncertain_fields` of its structure)."""


def uncertain_fields(params) -> tuple:
    """The parameters of ``params``'s structure a variant may scale: every scalar parameter but
    gravity (``g`` or ``gravity``); :data:`UNCERTAIN_FIELDS` on the paper's MAV."""
    skip = {"g", "gravity", "u_lo", "u_hi", "V_range", "alpha_range"}
    return tuple(k for k, v in params._asdict().items() if k not in skip and np.ndim(v) == 0)


MAX_CORNER_FIELDS = 6
"""At most this many uncertain parameters when the corners are flown (2^6 = 64 corners)."""

CORNER_PHASES = 4
"""Gust phases each corner is flown at, by default (``2πj / 4``: 0, π/2, π, 3π/2)."""

MAX_CORNER_PHASES = 16
"""At most this many gust phases per corner."""

MAX_VARIANTS = 512
"""At most this many variants (the nominal one and the random draws), corners aside."""

DELTA = 1e-3
"""The default δ of the scenario bound: the guarantee holds at confidence 1 − δ = 0.999."""


def scenario_epsilon(n_random: int, delta: float = DELTA) -> float:
    """The scenario bound: when ``n_random`` independent draws of the uncertainty all pass,
    P(failure) ≤ ε = ln(1/δ) / N at confidence 1 − δ.

    (Were P(failure) > ε, all N draws would pass with probability (1 − ε)^N < e^(−εN) = δ.)

    Parameters
    ----------
    n_random : int
        N, the random draws that passed (≥ 1).
    delta : float
        δ, in (0, 1).
    """
    n = check.integer(n_random, "n_random", lo=1)
    d = check.real(delta, "delta")
    if not 0 < d < 1:
        raise ArgumentError(f"delta must be in (0, 1), got {d:g}", "delta")
    return math.log(1.0 / d) / n


def box_corners(relative: dict) -> tuple[tuple, np.ndarray]:
    """The corners of the box ``relative`` declares: ``(fields, factors)``, ``fields`` those
    with ``r > 0`` (k of them, as declared), ``factors`` (2^k, k) the scale of each at each
    corner, ``1 ∓ r``, in :func:`itertools.product` order (lower side first).

    More than :data:`MAX_CORNER_FIELDS` uncertain parameters is a :class:`TrustUAVError`
    naming the limit and the fix."""
    fields = tuple(k for k, r in relative.items() if r > 0)
    k = len(fields)
    if k > MAX_CORNER_FIELDS:
        raise TrustUAVError(
            f"the box of {k} uncertain parameters ({', '.join(fields)}) has 2^{k} = {2**k} corners, "
            f"more than the 2^{MAX_CORNER_FIELDS} = {2**MAX_CORNER_FIELDS} verification flies; "
            f"declare at most {MAX_CORNER_FIELDS} parameters in relative, or set corners = false "
            "to verify over the random variants alone"
        )
    if k == 0:
        return fields, np.ones((0, 0))
    sides = [(1.0 - relative[f], 1.0 + relative[f]) for f in fields]
    return fields, np.array(list(itertools.product(*sides)), float).reshape(2**k, k)


@dataclass(frozen=True)
class Guarantee:
    """What a switch verified over a set of variants guarantees, in numbers.

    Attributes
    ----------
    corners : int
        Corners of the declared box flown (2^k; 0 when not flown or no box).
    corner_phases : int
        Gust phases each corner is flown at (1 without a gust).
    random : int
        Random draws (the nominal variant is not one).
    delta : float
        The scenario bound's δ: confidence 1 − δ.
    epsilon : float or None
        :func:`scenario_epsilon` of the random draws; None without any.
    """

    corners: int
    corner_phases: int
    random: int
    delta: float
    epsilon: float | None

    @property
    def text(self) -> str:
        """``"verified at the 8 corners (4 gust phases each) and 31 random variants: P(failure) ≤
        0.223 at confidence 0.999"``."""
        parts = []
        if self.corners:
            c = f"the {self.corners} corner{'s' if self.corners != 1 else ''}"
            if self.corner_phases > 1:
                c += f" ({self.corner_phases} gust phases each)"
            parts.append(c)
        if self.random:
            parts.append(f"{self.random} random variant{'s' if self.random != 1 else ''}")
        if not parts:
            return "verified on the nominal aircraft alone"
        text = "verified at " + " and ".join(parts)
        if self.epsilon is None:
            return text + " (no random variants: no bound on P(failure) between the corners)"
        return text + f": P(failure) ≤ {self.epsilon:.3g} at confidence {1 - self.delta:.6g}"

    def to_dict(self) -> dict:
        return {
            "corners": self.corners,
            "corner_phases": self.corner_phases,
            "random": self.random,
            "delta": self.delta,
            "confidence": 1 - self.delta,
            "epsilon": self.epsilon,
            "text": self.text,
        }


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
    n_corners : int
        Corner variants (box corners × gust phases): variants 1 … n_corners.
    corner_phases : int
        Gust phases each corner is flown at.
    n_random : int or None
        Random draws, the variants after the corners (default: all the others).
    delta : float
        δ of the guarantee's scenario bound.
    """

    params: object = field(repr=False)
    wind: object = field(repr=False)
    scales: dict
    seed: int | None = None
    n_corners: int = 0
    corner_phases: int = 1
    n_random: int | None = None
    delta: float = DELTA

    def __post_init__(self):
        if self.n_random is None:
            object.__setattr__(self, "n_random", self.count - 1 - self.n_corners)
        if 1 + self.n_corners + self.n_random != self.count:
            raise TrustUAVError(
                f"{self.count} variants are not the nominal one, {self.n_corners} corner variants "
                f"and {self.n_random} random ones; build them with sample_variants"
            )

    @property
    def count(self) -> int:
        return int(np.shape(self.wind.omega)[0])

    def kind(self, v: int) -> str:
        """``"nominal"``, ``"corner"`` or ``"random"``."""
        return "nominal" if v == 0 else "corner" if v <= self.n_corners else "random"

    def is_corner(self) -> np.ndarray:
        """(count,) bool: which variants are corners."""
        return (np.arange(self.count) >= 1) & (np.arange(self.count) <= self.n_corners)

    def describe(self, v: int) -> str:
        if v == 0:
            return "nominal"
        scales = ", ".join(f"{k} ×{s[v]:.3f}" for k, s in self.scales.items()) or "nominal"
        if self.kind(v) != "corner":
            return scales
        c = (v - 1) // self.corner_phases
        phase = ""
        if self.corner_phases > 1:
            phase = f", gust phase {float(np.asarray(self.wind.phase)[v, 0]):.3g} rad"
        return f"corner {c + 1} of {self.n_corners // self.corner_phases}: {scales}{phase}"

    def guarantee(self) -> Guarantee:
        """What a switch verified at every variant guarantees (:class:`Guarantee`)."""
        eps = scenario_epsilon(self.n_random, self.delta) if self.n_random else None
        return Guarantee(
            self.n_corners // self.corner_phases, self.corner_phases, self.n_random, self.delta, eps
        )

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
            "n_corners": self.n_corners,
            "n_random": self.n_random,
            "guarantee": self.guarantee().to_dict(),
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
    corners: bool = False,
    corner_phases: int = CORNER_PHASES,
    delta: float = DELTA,
) -> Variants:
    """Variant 0 the nominal ``params``; then (``corners``) every corner of the box
    ``relative`` declares, each at ``corner_phases`` gust phases 2πj / corner_phases; then
    ``count − 1`` random draws with each parameter in ``relative`` scaled by ``1 + U(−r, r)``.
    Every variant with the wind ``wind_const + gust · sin(2π t / gust_period + phase)``, phase
    0 for variant 0 and U(0, 2π) for the random draws (per component).

    Parameters
    ----------
    params : AircraftParams
    count : int
        The nominal variant and the random draws (≥ 1): ``count − 1`` draws. The corners come
        on top: 2^k × corner_phases more.
    seed : int
    relative : dict of str to float
        Half-widths of the relative spread, e.g. ``{"mass": 0.01, "CL_alpha": 0.1}``.
    wind_const, gust : (float, float)
        On [V̇ (m/s²), α̇ (rad/s)].
    gust_period : float
        s.
    corners : bool
        Add the 2^k corners of the box (k ≤ :data:`MAX_CORNER_FIELDS`). Off here, so that
        ``count`` stays the number of variants of a call written before the corners; a
        mission's ``[uncertainty] corners`` is on unless it says ``false``.
    corner_phases : int
        Gust phases per corner (1 to :data:`MAX_CORNER_PHASES`; one when there is no gust).
    delta : float
        δ of the scenario bound (:meth:`Variants.guarantee`), in (0, 1).
    """
    from ..engine._api import stack

    count = check.integer(count, "count", lo=1, hi=MAX_VARIANTS)
    seed = check.integer(seed, "seed", lo=0)
    if relative is not None and not isinstance(relative, dict):
        raise check.wrong("relative", "a dict of parameter name to relative spread", relative)
    relative = dict(relative or {})
    allowed = uncertain_fields(params)
    for k, r in relative.items():
        if k not in allowed:
            raise TrustUAVError(f"uncertain parameter {k!r} is not one of {', '.join(allowed)}")
        r = check.real(r, f"relative[{k!r}]")
        if not 0 <= r < 1:
            raise TrustUAVError(f"the relative spread of {k} must be in [0, 1), got {r}")
    wind_const = check.array(wind_const, "wind_const", (2,))
    gust = check.array(gust, "gust", (2,))
    if not check.real(gust_period, "gust_period") > 0:
        raise TrustUAVError(f"the gust period must be positive, got {gust_period}")
    corners = check.flag(corners, "corners")
    corner_phases = check.integer(corner_phases, "corner_phases", lo=1, hi=MAX_CORNER_PHASES)
    scenario_epsilon(1, delta)  # δ in (0, 1)
    rng = np.random.default_rng(seed)
    drawn = {k: 1.0 + rng.uniform(-r, r, count - 1) for k, r in relative.items()}
    phase = rng.uniform(0, 2 * np.pi, (count - 1, 2))
    fields, factors = box_corners(relative) if corners else ((), np.ones((0, 0)))
    n_phases = corner_phases if np.any(np.asarray(gust, float) != 0) else 1
    n_c = factors.shape[0] * n_phases if fields else 0
    corner = {k: np.ones(n_c) for k in relative}
    for i, f in enumerate(fields):
        corner[f] = np.repeat(factors[:, i], n_phases)
    corner_phase = np.tile(2 * np.pi * np.arange(n_phases) / n_phases, n_c // n_phases if n_c else 0)
    scales = {k: np.r_[1.0, corner[k], drawn[k]] for k in relative}
    phase = np.vstack([np.zeros((1, 2)), np.repeat(corner_phase[:, None], 2, axis=1), phase])
    total = 1 + n_c + count - 1
    members = []
    for v in range(total):
        members.append(
            params._replace(**{k: np.asarray(params._asdict()[k]) * s[v] for k, s in scales.items()})
        )
    return Variants(
        stack(members),
        _wind(total, wind_const, gust, 2 * np.pi / gust_period, phase),
        scales,
        seed,
        n_corners=n_c,
        corner_phases=n_phases,
        n_random=count - 1,
        delta=float(delta),
    )
