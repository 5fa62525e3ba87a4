"""A quadratic certificate: ``V(e) = eᵀPe``, P shaped for the size of the proven set, the level
proven by interval branch-and-bound on the full nonlinear model.

1. **Shape.** The set ``{eᵀPe ≤ c}`` is only as large as the level at which V̇ first stops
   being negative (or the set leaves the envelope or, under ``check``, the input limits). For a
   given P that level is estimated along many rays from x_a (:func:`ray_level`: the first radius
   on each ray where a condition fails, refined by bisection), and P (its Cholesky factor, 10
   numbers, with det P = 1) is chosen by Nelder–Mead for the largest volume ``c² / √det P``,
   starting from the Lyapunov solutions of the Jacobian at x_a for a few weights. Each round's
   P is checked on 20,000 rays, and the rays where it fails first join the search's own, so that
   the search cannot keep exploiting the gaps between its rays. The estimate is only a guide.
2. **Proof.** With P scaled so the estimated level is 1, :func:`trustuav.certify._bnb.prove`
   proves V̇ < 0 (and the envelope, and the input limits under ``check``) on the whole set
   ``{eᵀPe ≤ c}`` but x_a, lowering ``c`` below any counterexample or box it cannot settle. The
   boxes about x_a are settled by a local bound on V̇'s Hessian.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
import scipy.linalg
import scipy.optimize

from ..engine._config import jax_module

jax = jax_module()
import jax.numpy as jnp  # noqa: E402

from ..engine._dynamics import closed_loop, control_law  # noqa: E402
from ._bnb import Data, Proof, prove  # noqa: E402

__all__ = ["QuadraticResult", "quadratic_certificate", "ray_level"]

RADII = np.geomspace(1e-3, 30.0, 64)

WEAK_RAYS = 128
"""Rays about the direction where V̇'s quadratic part decays slowest, in every evaluation (both
signs: twice as many)."""
"""The radii (in units where the estimated level is about 1) each ray is scanned at."""


def _bad(p, g, xa, L, z, check_inputs):
    T = jnp.linalg.inv(L.T)
    x = xa + T @ z
    vdot = 2.0 * z @ (L.T @ closed_loop(p, g, x))
    env = (
        (x[0] > p.V_range[0]) & (x[0] < p.V_range[1]) & (x[1] > p.alpha_range[0]) & (x[1] < p.alpha_range[1])
    )
    u = control_law(g, x)
    inp = jnp.all((u >= p.u_lo) & (u <= p.u_hi))
    return (vdot >= 0) | ~env | (check_inputs & ~inp) | ~jnp.isfinite(vdot)


@jax.jit
def _ray_radii(p, g, xa, L, U, check_inputs, radii):
    def ray(u):
        bad = jax.vmap(lambda s: _bad(p, g, xa, L, s * u, check_inputs))(radii)
        i = jnp.argmax(bad)
        lo = jnp.where(i > 0, radii[jnp.maximum(i - 1, 0)], 0.0)
        hi = radii[i]

        def step(k, lh):
            lo, hi = lh
            m = 0.5 * (lo + hi)
            b = _bad(p, g, xa, L, m * u, check_inputs)
            return jnp.where(b, lo, m), jnp.where(b, m, hi)

        lo, hi = jax.lax.fori_loop(0, 10, step, (lo, hi))
        return jnp.where(bad.any(), lo, radii[-1])

    return jax.vmap(ray)(U)


def directions(k: int, seed: int = 0) -> np.ndarray:
    U = np.random.default_rng(seed).normal(size=(k, 4))
    return U / np.linalg.norm(U, axis=1, keepdims=True)


def ray_level(aircraft, controller, xa, P, U, check_inputs: bool, radii=RADII) -> float:
    """The estimated largest level c with V̇ < 0 (and the envelope, and the inputs under
    ``check``) on ``{eᵀPe ≤ c}``: the smallest squared first-failure radius over the rays
    ``U`` (unit rows, in the coordinates z = Lᵀe, P = LLᵀ)."""
    return float(np.min(_radii(aircraft, controller, xa, P, U, check_inputs, radii)) ** 2)


def _radii(aircraft, controller, xa, P, U, check_inputs: bool, radii=RADII) -> np.ndarray:
    """The first-failure radius along each ray of ``U`` (z = Lᵀe, P = LLᵀ)."""
    L = np.linalg.cholesky(P)
    return np.asarray(
        _ray_radii(
            aircraft.params,
            controller.gains,
            jnp.asarray(xa),
            jnp.asarray(L),
            jnp.asarray(U),
            bool(check_inputs),
            jnp.asarray(radii),
        )
    )


def _unpack(th):
    L = np.zeros((4, 4))
    L[np.tril_indices(4)] = th
    d = np.diag_indices(4)
    L[d] = np.exp(np.clip(L[d], -30, 30))
    return L


def _pack(P):
    L = np.linalg.cholesky(P)
    d = np.diag_indices(4)
    L[d] = np.log(L[d])
    return L[np.tril_indices(4)].copy()


@dataclass(frozen=True)
class QuadraticResult:
    """``P`` (scaled so that the proven set is ``{eᵀPe ≤ level}``), the proof, the estimated
    level before it, the shaping's evaluations and the time of each step."""

    P: np.ndarray
    level: float
    proof: Proof
    estimated_level: float
    evaluations: int
    shape_seconds: float
    proof_seconds: float


def _refine(aircraft, controller, xa, P, U, check_inputs, rng, worst=60, tries=24):
    """Directions near the rays where ``P`` fails first, perturbed at a few angular scales, keeping
    each that fails sooner: thin cones of failure fall between random rays."""
    radii = _radii(aircraft, controller, xa, P, U, check_inputs)
    base = U[np.argsort(radii)[:worst]]
    cand = np.repeat(base, tries, axis=0)
    scale = np.tile(np.repeat([0.01, 0.03, 0.1, 0.3], tries // 4), worst)[:, None]
    cand = cand + scale * rng.normal(size=cand.shape)
    cand /= np.linalg.norm(cand, axis=1, keepdims=True)
    r2 = _radii(aircraft, controller, xa, P, cand, check_inputs)
    order = np.argsort(r2)[:worst]
    return np.concatenate([base, cand[order]])


EVALUATIONS_PER_SECOND = 100
"""The shaping's objective evaluations a nominal second of budget buys (measured 2026-12-21 on
this project's 2-core machine at load ≈ 2: 95–115 a second)."""

CALLS_PER_SECOND = 15
"""The branch-and-bound's bound calls (2,048 boxes each) a nominal second buys (measured the same
day: about 15 a second)."""


def quadratic_certificate(
    aircraft,
    controller,
    xa,
    *,
    check_inputs: bool,
    shape_budget: float = 48.0,
    proof_budget: float = 72.0,
    directions_shape: int = 1500,
    directions_final: int = 20000,
    rounds: int = 8,
    round_evaluations: int = 500,
    seed: int = 0,
) -> QuadraticResult:
    """Shape P and prove its level (module docstring).

    When the proof's level falls far below the estimate (a thin cone of failure that the rays
    missed), the proof's counterexamples join the rays, P is shaped again and proven again, as
    long as the budgets last; the largest proven set is kept.

    Parameters
    ----------
    aircraft, controller
    xa : ndarray (4,)
        The auxiliary equilibrium.
    check_inputs : bool
        The commands must be within their limits on the set too.
    shape_budget, proof_budget : float
        Nominal seconds for the shaping and for the branch-and-bound, all passes together: they
        buy a fixed amount of work (:data:`EVALUATIONS_PER_SECOND` evaluations of the shaping's
        objective, :data:`CALLS_PER_SECOND` calls of the bound program), so that the result is
        the same on any machine and at any load; the wall time is what that work takes.
    directions_shape, directions_final : int
        Rays while shaping, and for checking each round's P (and the final estimate).
    rounds, round_evaluations : int
        Rounds of Nelder–Mead in the first pass, and the evaluations each may take.
    seed : int
    """
    xa = np.asarray(xa, float)
    rng = np.random.default_rng(seed + 2)
    Ja = np.asarray(jax.jacfwd(lambda x: closed_loop(aircraft.params, controller.gains, x))(jnp.asarray(xa)))
    box = np.array([5.0, 0.25, 0.5, 2.0])
    U_check = directions(directions_final, seed + 1)
    work = [directions(directions_shape, seed)]
    n_eval = 0
    shape_s = proof_s = 0.0

    def normalised(th):
        L = _unpack(th)
        return L / np.exp(np.mean(np.log(np.diag(L))))  # det(LLᵀ) = 1

    jitter = rng.normal(size=(WEAK_RAYS, 4)) * np.repeat([0.02, 0.05, 0.1, 0.2], WEAK_RAYS // 4)[:, None]

    def level_of(th, U):
        L = normalised(th)
        P = L @ L.T
        if np.linalg.eigvalsh(P @ Ja + Ja.T @ P).max() >= 0:  # locally a Lyapunov function
            return 0.0, P
        # where V̇'s quadratic part decays slowest, the cubic terms win soonest, in cones too thin
        # for random rays: rays about that direction join every evaluation
        T = np.linalg.inv(L.T)
        M = L.T @ Ja @ T
        w = np.linalg.eigh(M + M.T)[1][:, -1]
        weak = np.concatenate([w + jitter, -w + jitter])
        weak /= np.linalg.norm(weak, axis=1, keepdims=True)
        return ray_level(aircraft, controller, xa, P, np.concatenate([U, weak]), check_inputs), P

    starts = []
    for q in (np.ones(4), 1.0 / box**2, np.array([1.0, 10.0, 1.0, 0.1])):
        try:
            P = scipy.linalg.solve_continuous_lyapunov(Ja.T, -np.diag(q))
            P = 0.5 * (P + P.T)
            np.linalg.cholesky(P)
            starts.append(_pack(P / np.abs(P).max()))
        except (np.linalg.LinAlgError, ValueError):
            continue
    if not starts:
        raise np.linalg.LinAlgError("the Jacobian at x_a has no Lyapunov solution: x_a is not stable")
    checked = [level_of(th, U_check)[0] for th in starts]
    best_th, best_c = starts[int(np.argmax(checked))], max(checked)

    def shape(th, n_rounds, seconds):
        """Nelder–Mead on the working rays; after each round the best P is checked on many more
        rays, and the rays where it fails first (refined) join the working set. ``seconds`` buys
        :data:`EVALUATIONS_PER_SECOND` evaluations each (a count, not a clock)."""
        nonlocal n_eval, best_th, best_c
        last = n_eval + max(1, round(seconds * EVALUATIONS_PER_SECOND))
        best_th, best_c = th, level_of(th, U_check)[0]
        for _ in range(n_rounds):
            U = np.concatenate(work)

            def obj(t, U=U):
                nonlocal n_eval
                n_eval += 1
                if n_eval > last:
                    raise StopIteration
                c, _ = level_of(t, U)
                return -2.0 * np.log(c) if c > 0 else 1e30

            res_th = th
            try:
                r = scipy.optimize.minimize(
                    obj,
                    th,
                    method="Nelder-Mead",
                    options=dict(maxfev=round_evaluations, xatol=1e-4, fatol=1e-5, adaptive=True),
                )
                res_th = r.x
            except StopIteration:
                pass
            c_chk, P_chk = level_of(res_th, U_check)
            if c_chk > best_c:
                best_th, best_c = np.array(res_th), c_chk
            th = res_th
            if c_chk > 0:
                work.append(_refine(aircraft, controller, xa, P_chk, U_check, check_inputs, rng))
            if n_eval >= last:
                break
        return best_th

    kept = None  # (volume, P, proof, c_est)
    passes = ((0.7, rounds, 0.5), (0.3, 2, 0.5))
    for k, (shape_share, n_rounds, proof_share) in enumerate(passes):
        t_s = time.perf_counter()
        th = shape(best_th, n_rounds, shape_share * shape_budget)
        shape_s += time.perf_counter() - t_s
        c_est, P = level_of(th, U_check)
        if not c_est > 0:
            break
        P = P / c_est
        Lp = np.linalg.cholesky(P)
        d = Data(aircraft.params, controller.gains, xa, np.linalg.inv(Lp.T), Lp.T.copy(), np.zeros(1))
        t_p = time.perf_counter()
        calls = max(1, round(proof_share * proof_budget * CALLS_PER_SECOND))
        proof = prove(d, 1.0, check_inputs=check_inputs, max_calls=calls)
        proof_s += time.perf_counter() - t_p
        volume = proof.level**2 / np.sqrt(np.linalg.det(P))
        if kept is None or volume > kept[0]:
            kept = (volume, P, proof, c_est)
        if proof.level >= 0.7 or k == len(passes) - 1:
            break
        # the rays missed a thin cone of failure: its counterexamples join them
        z = proof.counterexample_states
        if z.size:
            e = z @ np.linalg.inv(Lp.T).T  # x − x_a
            Lw = normalised(th)
            zw = e @ Lw  # the working coordinates of this P (Lᵀe)
            work.append(zw / np.linalg.norm(zw, axis=1, keepdims=True))
    if kept is None:
        raise np.linalg.LinAlgError("no quadratic V with V̇ < 0 near x_a was found")
    _, P, proof, c_est = kept
    return QuadraticResult(P, proof.level, proof, c_est, n_eval, shape_s, proof_s)
