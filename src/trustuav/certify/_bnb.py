"""Interval branch-and-bound: a proof that V̇ < 0 on a whole sublevel set of V, on the full model.

The set is ``{x : V(x − x_a) ≤ c}``. The search works in scaled coordinates ``z``, with
``x = x_a + T z``: for a quadratic ``V(e) = eᵀPe`` and ``P = T⁻ᵀT⁻¹`` the set is the ball
``|z|² ≤ c`` (kind ``"ball"``); a polynomial V is given in ``z`` directly (kind ``"poly"``).

Each box ``Z`` of ``z`` is bounded by the interval interpreter
(:mod:`trustuav.engine._interval`) run on the engine's own closed loop
``f_G(x) = f(x, u_ref − G (x − x_ref))``:

- ``V̇(z) = ∇V · f_G`` over ``Z`` by the smallest of its plain interval enclosure, its
  mean-value form ``V̇(z_c) + Σ_i sup|∂V̇/∂z_i (Z)| · r_i`` (``z_c`` the centre, ``r`` the
  half-widths) and a second-order form with V̇'s Hessian enclosure. For a quadratic V the
  enclosures of V̇'s gradient and Hessian are the interpreter run on ``jax.grad`` and
  ``jax.hessian`` of V̇; for a polynomial V they are joined by the product rule from enclosures
  of V's derivatives (to third order) and ż's (to second), in a program of their own
  (:func:`_vdot_derivs`): on 2,048 boxes compared, V̇'s bound was tighter on every one and
  the call, with that part compiled apart, about 7 times cheaper. ż's own enclosure is
  the plain one intersected with its centred form (:func:`_centred`), which undoes the
  wrapping of the map ``x = x_a + T z``: on G4's sos V of 2026-12-21 the same 336 calls
  proved 0.916 instead of 0.057;
- the envelope margins and (policy ``check``) the input margins of the box's x-hull;
- ``V`` itself (lower and upper bounds), to tell boxes outside the set.

A box is settled when it lies outside the set, inside the small ball ``|z|² ≤ ρ`` about x_a
that a local bound covers (:func:`local_margin`), or when V̇ < 0, the envelope and (under
``check``) the input limits hold on all of it. A box that is not settled is split in two along
the coordinate that contributes most to the bound's slack. When the centre of an unsettled box
lies in the set and violates a condition, that state is a counterexample: the level is lowered
to ``(1 − η)`` times V there. A box still unsettled at the smallest width lowers the level
below the box. Boxes are bounded in the order of their least V (each box's lower bound of V,
or its parent's when that is higher), so when a budget is spent the level drops to just below
the lowest box still open (:data:`FRONTIER_MARGIN`): what a search proves grows with its budget
(a counterexample met later can take back at most its η) and depends little on the level it
starts from (measured on one sos V: the same from 1.0 and 1.3). The level only goes down, so
every box that was dropped as outside the set stays outside: when no box is left open, every
state of ``{V ≤ c}`` outside the ball has V̇ < 0 (and lies in the envelope and the input limits).

Rounding: the interval ends are computed in float64 with round-to-nearest, not rounded outward
(see :mod:`trustuav.engine._interval`).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np

from ..engine._config import jax_module

jax = jax_module()
import jax.numpy as jnp  # noqa: E402

from ..engine._aot import kernel, register_export_types  # noqa: E402
from ..engine._dynamics import closed_loop, command_range, control_law  # noqa: E402
from ..engine._interval import Interval, interval_eval  # noqa: E402

__all__ = ["BATCH", "Data", "Proof", "bounds_batch", "local_margin", "prove"]

BATCH = 2048
"""Boxes bounded per call of the compiled program (the last call of a round is padded)."""

FRONTIER_MARGIN = 1e-6
"""When a budget runs out, the level drops to this fraction below the lowest lower bound of V
among the boxes still open (until 2026-12-21 the counterexamples' η, 1 %)."""

COUNTEREXAMPLES_KEPT = 64
"""The counterexample states a :class:`Proof` keeps (the last ones met)."""


class Data(NamedTuple):
    """What a proof is about, as arrays: the aircraft ``p``, the controller ``g``, the centre
    ``xa``, the map ``x = xa + T z`` and its inverse ``Tinv``, and the polynomial's
    coefficients ``coef`` in ``z`` (kind ``"poly"``; a placeholder for ``"ball"``)."""

    p: object
    g: object
    xa: object
    T: object
    Tinv: object
    coef: object


class Bounds(NamedTuple):
    """Per box: ``v_lo, v_hi`` bounds of V; ``zz_hi`` the largest |z|²; ``vdot_hi`` the upper
    bound of V̇; ``v_c, vdot_c, zz_c`` at the centre; ``env_lo, env_c`` the smallest envelope
    margin (over the box's x-hull, at the centre), ``in_lo, in_c`` the smallest input margin;
    ``score`` (4,) each coordinate's share of V̇'s slack; ``h_lo, h_hi`` (4, 4) the enclosure
    of V̇'s Hessian over the box (for the local bound, :func:`local_margin`)."""

    v_lo: object
    v_hi: object
    zz_hi: object
    vdot_hi: object
    v_c: object
    vdot_c: object
    zz_c: object
    env_lo: object
    env_c: object
    in_lo: object
    in_c: object
    score: object
    h_lo: object
    h_hi: object


def _monomials(z, exponents):
    """The monomials ``Π z_i^{a_i}`` for each row of ``exponents`` (static)."""
    out = []
    for a in exponents:
        m = None
        for i, k in enumerate(a):
            if k:
                t = z[i] ** k if k > 1 else z[i]
                m = t if m is None else m * t
        out.append(jnp.ones_like(z[0]) if m is None else m)
    return jnp.stack(out)


def _V(z, d: Data, kind, exponents):
    if kind == "ball":
        return jnp.sum(z**2)
    return d.coef @ _monomials(z, exponents)


def _zdot(z, d: Data):
    """``ż = T⁻¹ f_G(x_a + T z)``, the closed loop in z."""
    return d.Tinv @ closed_loop(d.p, d.g, d.xa + d.T @ z)


def _Vdot(z, d: Data, kind, exponents):
    zdot = _zdot(z, d)
    if kind == "ball":
        return 2.0 * z @ zdot
    return jax.grad(lambda z: _V(z, d, kind, exponents))(z) @ zdot


def _margins(d: Data, x):
    """Envelope margins (4) and input margins (2 × inputs) at ``x`` (points or intervals are
    the caller's: it runs this through the interpreter)."""
    p = d.p
    env = jnp.stack(
        [x[0] - p.V_range[0], p.V_range[1] - x[0], x[1] - p.alpha_range[0], p.alpha_range[1] - x[1]]
    )
    u = control_law(d.g, x)
    return env, jnp.concatenate([u - p.u_lo, p.u_hi - u])


def _chol_solve(A, b):
    """``(ok, bᵀA⁻¹b)`` for a symmetric 4×4 ``A``: ``ok`` when its Cholesky factor exists
    (A positive definite), written out so that a batch makes no LAPACK call."""
    n = A.shape[0]
    L = [[None] * n for _ in range(n)]
    ok = jnp.array(True)
    for j in range(n):
        s = A[j, j] - sum(L[j][k] ** 2 for k in range(j))
        ok = ok & (s > 0)
        L[j][j] = jnp.sqrt(jnp.where(s > 0, s, 1.0))
        for i in range(j + 1, n):
            L[i][j] = (A[i, j] - sum(L[i][k] * L[j][k] for k in range(j))) / L[j][j]
    y = []
    for i in range(n):  # L y = b
        y.append((b[i] - sum(L[i][k] * y[k] for k in range(i))) / L[i][i])
    return ok, sum(v**2 for v in y)


QP_STEPS = 60
"""Iterations of the accelerated projected gradient in :func:`_concave_max`."""


def _concave_max(g, H, r):
    """An upper bound of ``q(s) = g·s + ½ sᵀHs`` over the box ``|s_i| ≤ r_i`` for a negative
    definite ``H``: accelerated projected gradient ascent finds ``s0`` near the maximiser, and
    the tangent plane at ``s0`` lies above the concave ``q``, so ``q(s0) + Σ_i max(∇q(s0)_i
    (±r_i − s0_i))`` bounds it whatever ``s0`` is."""
    L = jnp.max(jnp.sum(jnp.abs(H), axis=1))  # ≥ λ_max(−H) (Gershgorin)
    step = 1.0 / jnp.maximum(L, 1e-300)

    def body(k, c):
        s, y, t = c
        s_new = jnp.clip(y + step * (g + H @ y), -r, r)
        t_new = 0.5 * (1.0 + jnp.sqrt(1.0 + 4.0 * t * t))
        y_new = jnp.clip(s_new + ((t - 1.0) / t_new) * (s_new - s), -r, r)
        return s_new, y_new, t_new

    s0, _, _ = jax.lax.fori_loop(0, QP_STEPS, body, (jnp.zeros_like(r), jnp.zeros_like(r), jnp.ones(())))
    grad = g + H @ s0
    q0 = g @ s0 + 0.5 * s0 @ H @ s0
    return q0 + jnp.sum(jnp.maximum(grad * (r - s0), grad * (-r - s0)))


def _quad_max(g, H, r):
    """An upper bound of ``q(s) = g·s + ½ sᵀHs`` over ``|s_i| ≤ r_i`` for any symmetric ``H``.

    With ``μ ≥ 0`` such that ``H − μI`` is negative definite (μ = 0 when H is; else the
    smallest such μ found by bisection with Cholesky tests, from Gershgorin's bound, which
    always qualifies), ``q(s) = [g·s + ½ sᵀ(H − μI)s] + ½ μ|s|²``: the concave part by
    :func:`_concave_max`, the rest at most ``½ μ Σ r_i²``. Never above the crude
    ``Σ|g_i| r_i + ½ rᵀ|H|r``."""
    n = H.shape[0]
    eye = jnp.eye(n)
    scale = jnp.max(jnp.abs(H)) + 1e-300
    tiny = 1e-9 * scale
    pd = lambda mu: _chol_solve(-(H - (mu + tiny) * eye), g)[0]  # noqa: E731
    gersh = jnp.max(jnp.diag(H) + jnp.sum(jnp.abs(H), axis=1) - jnp.abs(jnp.diag(H)))
    hi = jnp.maximum(gersh, 0.0) + 2.0 * tiny

    def step(k, lh):
        lo, hi = lh
        mid = 0.5 * (lo + hi)
        ok = pd(mid)
        return jnp.where(ok, lo, mid), jnp.where(ok, mid, hi)

    concave = pd(0.0)
    _, hi = jax.lax.fori_loop(0, 30, step, (jnp.zeros(()), hi))
    mu = jnp.where(concave, 0.0, hi) + tiny
    qmax = _concave_max(g, H - mu * eye, r) + 0.5 * mu * jnp.sum(r**2)
    loose = jnp.sum(jnp.abs(g) * r) + 0.5 * (r @ jnp.abs(H) @ r)
    return jnp.minimum(jnp.where(jnp.isfinite(qmax), qmax, jnp.inf), loose)


def _taylor_model(d: Data, zc, r):
    """An upper bound of V̇ = 2 zᵀ T⁻¹ f_G(x_a + T z) (V = |z|²) over the box ``|z − z_c| ≤ r``
    from a second-order Taylor model of ``f_G`` about ``x_c = x_a + T z_c``:

    ``f_G(x_c + T s) = f_c + J_c T s + ½ R``, ``R_k = (Ts)ᵀ ∇²f_k(ξ_k) (Ts)`` with ξ_k in the
    box's x-hull, so ``V̇ = V̇(z_c) + g·s + ½ sᵀ H s + zᵀT⁻¹R`` with the point quantities
    ``g = 2T⁻¹f_c + 2(T⁻¹J_cT)ᵀz_c`` and ``H = 2(T⁻¹J_cT + (T⁻¹J_cT)ᵀ)``: the quadratic part
    is bounded by :func:`_concave_max` (or crudely), the remainder by
    ``Σ_k max|(T⁻ᵀz)_k| · aᵀ|∇²f_k|a`` with ``a = |T| r`` (the x-hull's half-widths) and the
    interpreter's enclosure of ``∇²f_G`` over the x-hull."""
    f = lambda x, d: closed_loop(d.p, d.g, x)  # noqa: E731
    xc = d.xa + d.T @ zc
    fc = f(xc, d)
    Jc = jax.jacfwd(f)(xc, d)
    a = jnp.abs(d.T) @ r
    Hf = interval_eval(jax.hessian(f), Interval(xc - a, xc + a), d)
    habs = Hf.mag  # (4, 4, 4)
    rho = jnp.einsum("kij,i,j->k", habs, a, a)
    M = d.Tinv @ Jc @ d.T
    g = 2.0 * d.Tinv @ fc + 2.0 * M.T @ zc
    H = 2.0 * (M + M.T)
    vdc = 2.0 * zc @ (d.Tinv @ fc)
    qmax = _quad_max(g, H, r)
    w = jnp.abs(d.Tinv.T @ zc) + jnp.abs(d.Tinv.T) @ r
    return vdc + qmax + w @ rho


def _zdot_derivs(z, d: Data):
    """``ż``, its Jacobian ``J[i, j] = ∂ż_i/∂z_j`` and Hessians ``H[i, j, k] = ∂²ż_i/∂z_j∂z_k``."""
    return _zdot(z, d), jax.jacfwd(_zdot)(z, d), jax.hessian(_zdot)(z, d)


def _V_derivs(z, d: Data, exponents):
    """V's gradient, Hessian and third derivatives (a polynomial V)."""
    V = lambda z: _V(z, d, "poly", exponents)  # noqa: E731
    return jax.grad(V)(z), jax.hessian(V)(z), jax.jacfwd(jax.hessian(V))(z)


def _vdot_derivs(gV, HV, TV, zd, J, H):
    """``V̇ = ∇V·ż``, its gradient and its Hessian from the derivatives of V and of ż, by the
    product rule, written elementwise (each product an interval product when run through the
    interpreter):

    ``∂_j V̇ = Σ_i ∂_ij V ż_i + ∂_i V ∂_j ż_i``,
    ``∂_jk V̇ = Σ_i ∂_ijk V ż_i + ∂_ij V ∂_k ż_i + ∂_ik V ∂_j ż_i + ∂_i V ∂_jk ż_i``."""
    vd = jnp.sum(gV * zd)
    g = jnp.sum(HV * zd[:, None], axis=0) + jnp.sum(J * gV[:, None], axis=0)
    A = jnp.sum(HV[:, :, None] * J[:, None, :], axis=0)  # A_jk = Σ_i ∂_ij V ∂_k ż_i
    Hv = jnp.sum(TV * zd[:, None, None], axis=0) + A + A.T + jnp.sum(gV[:, None, None] * H, axis=0)
    return vd, g, Hv


def _centred(zd: Interval, J: Interval, zlo, zhi, d: Data) -> Interval:
    """ż's enclosure over the box ``[zlo, zhi]`` tightened by its centred form: by the mean-value
    theorem ``ż(z) = ż(z_c) + J̄ (z − z_c)``, each row of ``J̄`` (an average of the Jacobian along
    the segment) inside ``J``'s enclosure over the box, so ``|ż(z) − ż(z_c)| ≤ |J|·r``.

    The plain enclosure runs ``f_G`` over the box's x-hull and maps it back by ``T⁻¹``: its
    width is about ``|T⁻¹| |J_f| |T| r`` where the truth is ``|T⁻¹ J_f T| r`` (the wrapping
    effect). At G4's x_a (the paper's gains, its sos V) that is 173 times wider in norm (6 to 23
    for G1 to G3): its proof crawled. The centred form's width is ``|J| r``, ``J`` itself
    enclosed in z (its own wrapping grows with the box, the Jacobian's variation only); the
    intersection of the two encloses ż."""
    zc, r = 0.5 * (zlo + zhi), 0.5 * (zhi - zlo)
    f_c = _zdot(zc, d)
    w = J.mag @ r
    return Interval(jnp.maximum(zd.lo, f_c - w), jnp.minimum(zd.hi, f_c + w))


def _derivs_batch(d: Data, zlo, zhi, *, exponents):
    """The enclosures over each box ``[zlo, zhi]`` (B, 4) of ż's derivatives
    (:func:`_zdot_derivs`) and of V's (:func:`_V_derivs`): the expensive part of a polynomial
    V's bounds, compiled as a program of its own (fused with the rest, XLA's CPU backend ran the
    whole about 7 times slower, measured 2026-12-21)."""

    def one(a, b):
        Z = Interval(a, b)
        zd, J, H = interval_eval(_zdot_derivs, Z, d)
        return (_centred(zd, J, a, b, d), J, H), interval_eval(lambda z, d: _V_derivs(z, d, exponents), Z, d)

    return jax.vmap(one)(zlo, zhi)


def _bound_one(d: Data, zlo, zhi, derivs=None, *, kind, exponents):
    """:class:`Bounds` of one box; for a polynomial V, ``derivs`` are its enclosures from
    :func:`_derivs_batch`."""
    Z = Interval(zlo, zhi)
    zc, r = 0.5 * (zlo + zhi), 0.5 * (zhi - zlo)
    V = lambda z, d: _V(z, d, kind, exponents)  # noqa: E731
    Vd = lambda z, d: _Vdot(z, d, kind, exponents)  # noqa: E731
    v_iv = interval_eval(V, Z, d)
    if kind == "poly":  # V̇ = ∇V·ż and its derivatives by the product rule
        zd_iv, v_der = derivs
        vd_iv, gvd, H = interval_eval(_vdot_derivs, *v_der, *zd_iv)
    else:
        vd_iv = interval_eval(Vd, Z, d)
        gvd = interval_eval(jax.grad(Vd), Z, d)
        H = interval_eval(jax.hessian(Vd), Z, d)
    v_c, vd_c = V(zc, d), Vd(zc, d)
    g_c = jax.grad(Vd)(zc, d)
    # mean-value form
    slack = gvd.mag * r
    mean_value = vd_c + jnp.sum(slack)
    # second-order form: V̇(z_c + s) = V̇(z_c) + ∇V̇(z_c)·s + ½ sᵀ H(ξ) s with H(ξ) = Hc + Δ,
    # |Δ| ≤ Hr. Where −Hc is positive definite, q(s) = ∇V̇(z_c)·s + ½ sᵀHc s is concave and
    # lies below its tangent plane at any s0: max over the box ≤ q(s0) + Σ |∇q(s0)_i| ... taken
    # at the box's best corner (:func:`_concave_max`); else it is at most Σ|g| r + ½ Σ |Hc| r r.
    Hc, Hr = H.mid, H.rad
    Hs = 0.5 * (Hc + Hc.T)
    taylor = vd_c + _quad_max(g_c, Hs, r) + 0.5 * (r @ Hr @ r)
    best = jnp.minimum(vd_iv.hi, mean_value)
    best = jnp.minimum(best, jnp.where(jnp.isfinite(taylor), taylor, jnp.inf))
    if kind == "ball":
        tm = _taylor_model(d, zc, r)
        best = jnp.minimum(best, jnp.where(jnp.isfinite(tm), tm, jnp.inf))
    vdot_hi = best
    v_lo, v_hi = v_iv.lo, v_iv.hi
    if kind == "poly":  # the mean-value form of V too
        gv = derivs[1][0]
        s = jnp.sum(gv.mag * r)
        v_lo, v_hi = jnp.maximum(v_lo, v_c - s), jnp.minimum(v_hi, v_c + s)
    X = interval_eval(lambda z, d: d.xa + d.T @ z, Z, d)  # each component exact (one row of T)
    env_iv, _ = interval_eval(_margins, d, X)
    env_c, in_c = _margins(d, d.xa + d.T @ zc)
    # the commands are affine in z, u = u(z_c) − (G T)(z − z_c): their range over the box is
    # exact, where the x-hull would widen it
    u_c, u_r = command_range(d.g, d.xa + d.T @ zc, d.T, r)
    in_lo = jnp.concatenate([u_c - u_r - d.p.u_lo, d.p.u_hi - u_c - u_r])
    zz = interval_eval(lambda z: jnp.sum(z**2), Z)
    return Bounds(
        v_lo,
        v_hi,
        zz.hi,
        vdot_hi,
        v_c,
        vd_c,
        jnp.sum(zc**2),
        jnp.min(env_iv.lo),
        jnp.min(env_c),
        jnp.min(in_lo),
        jnp.min(in_c),
        slack,
        H.lo,
        H.hi,
    )


def _bounds_batch(d: Data, zlo, zhi, *, kind="ball", exponents=()):
    """:class:`Bounds` of each box ``[zlo, zhi]`` (B, 4) of a quadratic V (kind ``"ball"``)."""
    return jax.vmap(lambda a, b: _bound_one(d, a, b, kind=kind, exponents=exponents))(zlo, zhi)


def _poly_bounds_batch(d: Data, zlo, zhi, derivs, *, exponents):
    """:class:`Bounds` of each box of a polynomial V, from its :func:`_derivs_batch`."""
    one = lambda a, b, e: _bound_one(d, a, b, e, kind="poly", exponents=exponents)  # noqa: E731
    return jax.vmap(one)(zlo, zhi, derivs)


register_export_types(Data, Bounds, Interval)
_ball_kernel = kernel(_bounds_batch, "certify_bounds", static=("kind", "exponents"))
_derivs_kernel = kernel(_derivs_batch, "certify_poly_derivs", static=("exponents",))
_poly_kernel = kernel(_poly_bounds_batch, "certify_poly_bounds", static=("exponents",))


def bounds_batch(d: Data, zlo, zhi, *, kind="ball", exponents=()) -> Bounds:
    """:class:`Bounds` of each box ``[zlo, zhi]`` (B, 4), by the compiled programs (for a
    polynomial V, two: its derivatives' enclosures, then the bounds)."""
    if kind == "ball":
        return _ball_kernel(d, zlo, zhi, kind=kind, exponents=exponents)
    derivs = _derivs_kernel(d, zlo, zhi, exponents=exponents)
    return _poly_kernel(d, zlo, zhi, derivs, exponents=exponents)


def local_margin(h_lo, h_hi) -> np.ndarray:
    """``λ_max(Hc) + ‖Hr‖₂`` for each Hessian enclosure ``[h_lo, h_hi]`` (N, 4, 4) of V̇ over a
    box that holds the centre ``z = 0``: negative exactly when the local bound proves V̇ < 0 on
    the whole box but the centre.

    V̇(0) = 0 and ∇V̇(0) = 0 (x_a is an equilibrium and V has its minimum there), so by Taylor's
    theorem ``V̇(z) = ½ zᵀ H(ξ) z`` with ξ on the segment from 0 to z, inside the box (it is
    convex and holds 0). ``H(ξ) = Hc + Δ`` with ``|Δ| ≤ Hr`` entrywise gives
    ``V̇(z) ≤ ½ (λ_max(Hc) + ‖Hr‖₂) |z|²``."""
    h_lo, h_hi = np.asarray(h_lo, float), np.asarray(h_hi, float)
    Hc, Hr = 0.5 * (h_lo + h_hi), 0.5 * (h_hi - h_lo)
    Hc = 0.5 * (Hc + np.swapaxes(Hc, -1, -2))
    Hr = 0.5 * (Hr + np.swapaxes(Hr, -1, -2))
    out = np.full(Hc.shape[0], np.inf)
    fin = np.isfinite(Hc).all(axis=(1, 2)) & np.isfinite(Hr).all(axis=(1, 2))
    if fin.any():
        out[fin] = np.linalg.eigvalsh(Hc[fin])[:, -1] + np.linalg.norm(Hr[fin], 2, axis=(1, 2))
    return out


@dataclass(frozen=True)
class Proof:
    """The result of :func:`prove`: the proven ``level`` (from ``start_level``), the boxes
    bounded (``boxes``), settled by V̇ < 0 (``proven``) and by the local bound about x_a
    (``local``, out to ``local_radius`` in |z|), the counterexamples met (``counterexamples``,
    the smallest V among them ``counterexample_level``, some of them in z
    ``counterexample_states``), whether the box, call or time budget ran out (``budget_hit``),
    the deepest split (``depth``), the time (``seconds``) and the bound program's calls
    (``calls``)."""

    level: float
    start_level: float
    boxes: int
    proven: int
    local: int
    local_radius: float
    counterexamples: int
    counterexample_level: float
    budget_hit: bool
    depth: int
    seconds: float
    counterexample_states: np.ndarray = field(default_factory=lambda: np.empty((0, 4)), repr=False)
    calls: int = 0

    def to_dict(self) -> dict:
        return {k: v for k, v in self.__dict__.items() if k != "counterexample_states"}


def _ball_vlo(lo, hi):
    """min |z|² over boxes (exact)."""
    m = np.where((lo <= 0) & (hi >= 0), 0.0, np.minimum(lo**2, hi**2))
    return m.sum(axis=1)


def prove(
    d: Data,
    c0: float,
    *,
    kind: str = "ball",
    exponents: tuple = (),
    outer: np.ndarray | None = None,
    check_inputs: bool = False,
    eta: float = 0.01,
    max_boxes: int = 2_000_000,
    max_calls: int | None = None,
    min_width: float = 1e-6,
    max_seconds: float | None = None,
    start: tuple | None = None,
    v_floor: float = 0.0,
) -> Proof:
    """Prove V̇ < 0 on ``{V ≤ c}`` but x_a for the largest level ``c ≤ c0`` this search reaches
    (see the module's docstring).

    Parameters
    ----------
    d : Data
    c0 : float
        The level to start from (the search only lowers it).
    kind : {"ball", "poly"}
    exponents : tuple of tuples
        The monomials of a ``"poly"`` V in z.
    outer : ndarray (4,), optional
        Half-widths of a box in z that holds ``{V ≤ c0}`` (kind ``"poly"``; for ``"ball"`` it
        is ``√c0``).
    check_inputs : bool
        Also prove the commands within their limits on the whole set.
    eta : float
        A counterexample at level ``V`` lowers the level to ``(1 − eta) V``.
    max_boxes : int
        Box budget; when it is spent, the level drops below every box still open.
    min_width : float
        Boxes are not split below this width (relative to the first box).
    max_calls : int, optional
        A budget of calls of the compiled bound program (each bounds :data:`BATCH` boxes, padded,
        at a fixed cost: a budget of work that gives the same result on any machine and load),
        treated like the box budget.
    max_seconds : float, optional
        A time budget, treated like the box budget (counted from the first bounds, so that a
        first compilation does not eat it).
    start : (ndarray (M, 4), ndarray (M, 4)), optional
        The first boxes ``[lo, hi]`` (they must cover the outer box, e.g. a grid over it), in
        place of the outer box alone: the first calls then bound full batches.
    v_floor : float
        A known bound ``V(z) ≥ v_floor · |z|²`` (kind ``"poly"``): it tightens V's lower bound
        on boxes, so that boxes left open by a budget lower the level less.
    """
    t0 = time.perf_counter()
    c = float(c0)
    R = np.full(4, np.sqrt(c0)) if outer is None else np.asarray(outer, float)
    if start is None:
        lo, hi = (-R)[None].copy(), R[None].copy()
    else:
        lo, hi = (np.array(a, float).reshape(-1, 4) for a in start)
    prio = np.zeros(lo.shape[0])
    depths = np.zeros(lo.shape[0], int)
    w_min = min_width * float(R.max())
    boxes = proven = n_local = cex = depth = calls = 0
    local_r = 0.0
    cex_level = np.inf
    cex_z: list = []
    budget_hit = False
    t_run = None  # the time budget counts from the first bounds computed (not the compilation)
    while lo.shape[0]:
        if (
            boxes >= max_boxes
            or (max_calls is not None and calls >= max_calls)
            or (max_seconds is not None and t_run is not None and time.perf_counter() - t_run > max_seconds)
        ):
            budget_hit = True
            # every open box's V is at least its priority: just below the lowest, none is in the
            # set (a counterexample's η keeps the set off a state where V̇ ≥ 0; here no state is
            # known to fail, and the whole η would be lost)
            c = min(c, float(prio.min()) * (1.0 - FRONTIER_MARGIN))
            break
        n = min(lo.shape[0], BATCH)
        order = np.argsort(prio, kind="stable")
        take, rest = order[:n], order[n:]
        blo, bhi, bd, bp = lo[take], hi[take], depths[take], prio[take]
        lo, hi, prio, depths = lo[rest], hi[rest], prio[rest], depths[rest]
        pad = BATCH - n
        plo = np.concatenate([blo, np.repeat(blo[-1:], pad, 0)]) if pad else blo
        phi = np.concatenate([bhi, np.repeat(bhi[-1:], pad, 0)]) if pad else bhi
        b = bounds_batch(d, plo, phi, kind=kind, exponents=exponents)
        calls += 1
        b = Bounds(*(np.asarray(a)[:n] for a in b))
        if v_floor > 0:
            b = b._replace(v_lo=np.maximum(b.v_lo, v_floor * _ball_vlo(blo, bhi)))
        # a box's least V is at least its own lower bound and its parent's (its priority)
        v_least = np.maximum(np.where(np.isfinite(b.v_lo), b.v_lo, -np.inf), bp)
        if t_run is None:
            t_run = time.perf_counter()
        boxes += n
        inputs_ok = (b.in_lo > 0) | (not check_inputs)
        feasible = (b.env_lo > 0) & inputs_ok
        ok = (b.vdot_hi < 0) & feasible
        # the boxes that hold x_a: the local bound
        centre = np.all((blo <= 0) & (bhi >= 0), axis=1) & feasible & ~ok
        local = np.zeros(n, bool)
        if centre.any():
            local[centre] = local_margin(b.h_lo[centre], b.h_hi[centre]) < 0
        bad_c = (b.vdot_c >= 0) | ~(b.env_c > 0) | (check_inputs & ~(b.in_c > 0)) | ~np.isfinite(b.vdot_c)
        hit = (b.v_c <= c) & (b.zz_c > 0) & bad_c & ~ok & ~local
        if hit.any():
            cex += int(hit.sum())
            zc_hit = 0.5 * (blo[hit] + bhi[hit])
            cex_z.extend(zc_hit[np.argsort(b.v_c[hit])[:8]])
            v_hit = float(b.v_c[hit].min())
            cex_level = min(cex_level, v_hit)
            c = min(c, v_hit * (1.0 - eta))
        outside = v_least > c
        settled = outside | ok | local
        proven += int((ok & ~outside).sum())
        if (local & ~outside).any():
            n_local += int((local & ~outside).sum())
            local_r = max(local_r, float(np.sqrt(b.zz_hi[local & ~outside].max())))
        open_ = ~settled
        if not open_.any():
            continue
        olo, ohi, od, score, vlo = blo[open_], bhi[open_], bd[open_], b.score[open_], v_least[open_]
        small = (ohi - olo).max(axis=1) < w_min
        if small.any():  # cannot be settled: the level goes below the box
            c = min(c, float(vlo[small].min()) * (1.0 - eta))
            keep = ~small
            olo, ohi, od, score, vlo = olo[keep], ohi[keep], od[keep], score[keep], vlo[keep]
        if olo.shape[0] == 0:
            continue
        wid = ohi - olo
        finite = np.isfinite(score).all(axis=1, keepdims=True) & (score.sum(axis=1, keepdims=True) > 0)
        # the coordinate with the largest share of the mean-value slack (the widest where the
        # slack says nothing)
        k = np.argmax(np.where(finite, score, wid), axis=1)
        rows = np.arange(len(k))
        mid = 0.5 * (olo[rows, k] + ohi[rows, k])
        ahi, blo2 = ohi.copy(), olo.copy()
        ahi[rows, k] = mid
        blo2[rows, k] = mid
        nlo, nhi = np.concatenate([olo, blo2]), np.concatenate([ahi, ohi])
        nd = np.concatenate([od, od]) + 1
        depth = max(depth, int(nd.max()))
        if kind == "ball":
            p_new = _ball_vlo(nlo, nhi)
        else:
            p_new = np.concatenate([vlo, vlo])
        lo, hi = np.concatenate([lo, nlo]), np.concatenate([hi, nhi])
        prio, depths = np.concatenate([prio, p_new]), np.concatenate([depths, nd])
        keep = prio <= c
        lo, hi, prio, depths = lo[keep], hi[keep], prio[keep], depths[keep]
    return Proof(
        max(c, 0.0),
        float(c0),
        boxes,
        proven,
        n_local,
        local_r,
        cex,
        float(cex_level),
        budget_hit,
        depth,
        time.perf_counter() - t0,
        np.asarray(cex_z[-COUNTEREXAMPLES_KEPT:], float).reshape(-1, 4),
        calls,
    )
