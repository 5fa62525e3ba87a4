"""``region_of_attraction``: a certificate for one controller, by one method, cached.

- ``quadratic`` (:mod:`.quadratic`): V = eᵀPe with P shaped for the size of the proven set;
  the level proven by interval branch-and-bound on the full model. Guarantee ``proof``.
- ``statistical`` (:mod:`.statistical`): a polynomial set fitted to the simulated basin and
  tested by the scenario bound. Guarantee ``statistical``.
- ``sos`` (:mod:`.sos`): a quartic V found by SOS programming on a degree-3 Taylor model of
  the closed loop, its level re-proved on the full model by the same branch-and-bound.
  Guarantee ``proof``.

Each certificate is measured against the simulated basin of the same input policy
(:func:`~trustuav.certify.basin.simulate_basin`): ``basin_fraction`` is the share of the
basin's states inside the set, and for a proof, a basin state inside the set that does not
converge is counted (``failures``) and reported, never hidden. Certificates are cached in the
``roa`` section of the cache directory under a key of everything that computes them.
"""

from __future__ import annotations

import json
import time

import numpy as np

from .. import _checks as check
from ..analysis.equilibria import auxiliary_equilibrium
from ..controllers.controller import controller_arg
from ..errors import ArgumentError
from ..model.aircraft import aircraft_arg
from .basin import Basin, box_arg, simulate_basin
from .certificate import GUARANTEES, METHODS, Certificate, limits_of

__all__ = ["METHODS", "region_of_attraction"]

BOX_SAMPLES = 400_000
"""Uniform states in the box for a certificate's ``box_fraction`` (only its set is evaluated)."""


def _key(aircraft, controller, method, input_policy, box, samples, seed, epsilon, delta, budget) -> str:
    from .._version import __version__
    from ..engine._cache import cache_key, module_files

    inputs = json.dumps(
        {
            "params": [np.asarray(a, float).tolist() for a in aircraft.params],
            "structure": type(aircraft.params).__name__,
            "name": controller.name,
            "gain": controller.gain.tolist(),
            "x_ref": controller.x_ref.tolist(),
            "u_ref": controller.u_ref.tolist(),
            "method": method,
            "policy": input_policy,
            "box": np.asarray(box).tolist(),
            "samples": int(samples),
            "seed": int(seed),
            "epsilon": float(epsilon),
            "delta": float(delta),
            "budget": float(budget) if method != "statistical" else None,
            "version": __version__,
        },
        sort_keys=True,
    )
    return cache_key(*module_files("trustuav.certify.roa"), extra=inputs)


def region_of_attraction(
    aircraft,
    controller,
    *,
    method: str = "quadratic",
    input_policy: str = "check",
    box=None,
    samples: int = 100_000,
    epsilon: float = 1e-3,
    delta: float = 1e-3,
    seed: int = 0,
    budget: float = 120.0,
    basin: Basin | None = None,
    cache: bool = True,
) -> Certificate:
    """A region of attraction of ``controller`` about its auxiliary equilibrium x_a, with a
    proof or a statistical guarantee (docs/certificates.md).

    Parameters
    ----------
    aircraft : Aircraft
    controller : Controller
    method : {"quadratic", "sos", "statistical"}
    input_policy : {"check", "ignore"}
        ``check``: the commands must stay within their limits too (proven on the whole set for
        a proof).
    box : array_like, shape (4,), optional
        Half-widths of the box about x_a where the basin is sampled (default ``[5, 0.25, 0.5,
        2]``: m/s, rad, rad, rad/s).
    samples : int
        States of the simulated basin (≥ 100,000 for the issue's measurements; fewer for a
        quick look). The statistical method fits its set to this basin.
    epsilon, delta : float
        The statistical test's P(failure) ≤ ε at confidence 1 − δ.
    seed : int
        Seed of the basin's draws (the test's is derived from it).
    budget : float
        Nominal seconds a proof may take (the quadratic method gives 40 % to shaping P and 60 %
        to the branch-and-bound; sos about 12 % to the quadratic P it starts from, 22 % to the
        SOS program and 40 % to the branch-and-bound; a smaller budget gives a smaller, still
        proven, set). They buy a fixed amount of work (for ``quadratic`` evaluations and bound
        calls, :mod:`~trustuav.certify.quadratic`; for ``sos`` SDP solves and bound calls,
        :mod:`~trustuav.certify.sos`), so a certificate is the same on any machine at any load.
    basin : Basin, optional
        A basin already flown (same controller, policy and box), to share between methods.
    cache : bool
        Read and write the cache directory.

    Returns
    -------
    Certificate
    """
    aircraft_arg(aircraft)
    controller_arg(controller)
    method = check.choice(method, "method", METHODS)
    input_policy = check.choice(input_policy, "input_policy", ("check", "ignore"))
    box = box_arg(box)
    samples = check.integer(samples, "samples", lo=1, hi=10_000_000)
    epsilon = check.positive(epsilon, "epsilon")
    delta = check.positive(delta, "delta")
    if not (epsilon < 1 and delta < 1):
        raise ArgumentError(f"epsilon and delta must be in (0, 1), got {epsilon:g} and {delta:g}", "epsilon")
    seed = check.integer(seed, "seed", lo=0)
    budget = check.positive(budget, "budget", " s")
    if basin is not None:
        check.instance(basin, "basin", Basin, "None or a Basin (trustuav.certify.simulate_basin())")
    cache = check.flag(cache, "cache")
    if controller.aircraft != aircraft:
        raise ArgumentError(f"controller {controller.name} was designed on another aircraft", "controller")
    from ..engine._cache import section_dir

    key = _key(aircraft, controller, method, input_policy, box, samples, seed, epsilon, delta, budget)
    d = section_dir("roa") if cache else None
    path = None if d is None else d / f"certificate-{key}.json"
    if path is not None and path.is_file():
        try:
            data = json.loads(path.read_text(encoding="utf-8"))
            data["cached"] = True
            return Certificate.from_dict(data, controller)
        except (OSError, ValueError, KeyError):
            pass
    if basin is None or basin.input_policy != input_policy or basin.fcm != controller.name:
        basin = simulate_basin(
            aircraft, controller, samples=samples, input_policy=input_policy, box=box, seed=seed, cache=cache
        )
    cert = _compute(aircraft, controller, method, input_policy, basin, epsilon, delta, seed, budget)
    if path is not None:
        from .._io import atomic_path
        from ..errors import OutputError

        try:
            with atomic_path(path) as tmp:
                tmp.write_text(json.dumps(cert.to_dict()), encoding="utf-8")
        except OutputError:
            pass
    return cert


def _compute(
    aircraft, controller, method, input_policy, basin: Basin, epsilon, delta, seed, budget
) -> Certificate:
    check_inputs = input_policy == "check"
    xa = auxiliary_equilibrium(controller).state
    t0 = time.perf_counter()
    info: dict = {"aircraft": aircraft.name, "cached": False}
    domain = None
    if method == "quadratic":
        from .quadratic import quadratic_certificate

        r = quadratic_certificate(
            aircraft,
            controller,
            xa,
            check_inputs=check_inputs,
            seed=seed,
            shape_budget=0.4 * budget,
            proof_budget=0.6 * budget,
        )
        V_spec = {"kind": "quadratic", "P": r.P.tolist()}
        level = r.level
        info["proof"] = {
            **r.proof.to_dict(),
            "estimated_level": r.estimated_level,
            "shape_evaluations": r.evaluations,
            "shape_seconds": r.shape_seconds,
            "proof_seconds": r.proof_seconds,
            "rounding": "float64, round-to-nearest: not outward-rounded",
        }
        eps = dlt = None
    elif method == "sos":
        from .sos import sos_certificate

        try:
            r = sos_certificate(
                aircraft,
                controller,
                xa,
                check_inputs=check_inputs,
                seed=seed,
                budget=budget,
                targets=basin.states[basin.inside],
            )
        except np.linalg.LinAlgError as e:
            raise ArgumentError(f"no sos certificate for {controller.name}: {e}", "method") from None
        V_spec = {"kind": "polynomial", "exponents": r.exponents, "coefficients": r.coefficients}
        level = r.level
        info["proof"] = {
            **r.proof.to_dict(),
            "taylor_level": r.taylor_level,
            "over_claim": (r.taylor_level / r.level) if r.level > 0 else None,
            "taylor_degree": 3,
            "sos_iterations": r.iterations,
            "sos_levels": r.levels,
            "proof_passes": [p.to_dict() for p in r.proofs],
            "quadratic_start": {"P": r.P.tolist(), "proven_level": r.quadratic_level},
            "v_lower_bound": r.min_eig,
            "quadratic_seconds": r.quadratic_seconds,
            "sos_seconds": r.sos_seconds,
            "sdp_solves": r.solves,
            "cut_calls": r.cut_calls,
            "cut_counterexample_levels": [v if np.isfinite(v) else None for v in r.cut_levels],
            "proof_seconds": r.proof_seconds,
            "notes": r.notes,
            "rounding": "float64, round-to-nearest: not outward-rounded",
        }
        eps = dlt = None
    else:
        from .statistical import statistical_certificate

        r = statistical_certificate(aircraft, controller, basin, epsilon=epsilon, delta=delta, seed=seed + 1)
        if not r.ok:
            raise ArgumentError(f"no statistical certificate for {controller.name}: {r.reason}", "method")
        V_spec = {"kind": "polynomial", "exponents": r.exponents, "coefficients": r.coefficients}
        level = r.level
        domain = {
            "box": np.asarray(r.domain_box).tolist(),
            "slab": r.slab,
            "cuts": r.cuts or [],
            "input_limits": check_inputs,
        }
        eps, dlt = r.epsilon, r.delta
        info["test"] = {
            "attempts": r.attempts,
            "fit_flights": r.fit_flights,
            "epsilon_target": epsilon,
            "seconds": r.seconds,
            "calibration": r.calibration,
            "left_out": r.left_out or [],
        }
    if GUARANTEES[method] == "proof" and not level > 0:
        # an empty set is no certificate: said, and never cached as one
        raise ArgumentError(
            f"no {method} certificate for {controller.name}: the branch-and-bound proved no level "
            f"within its budget ({budget:g} nominal seconds of work). A search that found no set "
            "is not a proof that none exists: a larger budget may find one",
            "budget",
        )
    seconds = time.perf_counter() - t0
    cert = Certificate(
        fcm=controller.name,
        center=xa,
        method=method,
        guarantee=GUARANTEES[method],
        input_policy=input_policy,
        V_spec=V_spec,
        level=float(level),
        box=basin.box,
        epsilon=eps,
        delta=dlt,
        seconds=seconds,
        domain=domain,
        info=info,
        _limits=limits_of(controller),
    )
    inside = cert.contains(basin.states)
    in_basin = basin.inside
    basin_fraction = float((inside & in_basin).sum() / in_basin.sum()) if in_basin.any() else None
    rng = np.random.default_rng(seed + 7)
    U = xa + (2.0 * rng.random((BOX_SAMPLES, 4)) - 1.0) * basin.box
    box_fraction = float(np.mean(cert.contains(U)))
    bad_inside = int((inside & ~in_basin).sum())
    info["basin"] = {
        **basin.summary(),
        "states_inside_set": int(inside.sum()),
        "failures_inside_set": bad_inside,
    }
    if method == "statistical":
        samples_n, failures = r.samples, r.failures
    else:
        samples_n, failures = int(inside.sum()), bad_inside
    return Certificate(
        fcm=cert.fcm,
        center=cert.center,
        method=method,
        guarantee=cert.guarantee,
        input_policy=input_policy,
        V_spec=V_spec,
        level=cert.level,
        box=cert.box,
        basin_fraction=basin_fraction,
        box_fraction=box_fraction,
        epsilon=eps,
        delta=dlt,
        samples=samples_n,
        failures=failures,
        seconds=seconds,
        domain=domain,
        info=info,
        _limits=cert._limits,
    )
