"""JAX kernels of FCM synthesis: the LFC gain from its free parameters, the auxiliary
equilibrium it flies, its transients and the eq. 22 margins, with exact derivatives.

The free vector ``z`` holds, per pole representative (one per conjugate pair, Im > 0, and one
per real pole, in the order of :func:`trustuav._numerics.sort_poles`), the eigenvector
parameters: ``w = [cos φ, sin φ·e^{iψ}]`` for a pair (φ, ψ), ``w = [cos φ, sin φ]`` for a
real pole (φ); with ``free_poles`` the poles follow: ``Re λ`` (and ``Im λ`` for a pair) per
representative. ``w`` ranges over all of ℂP¹ (docs/model.md#lfc-family: each w counts only up
to scale), so these are the LFC family's 4 real free parameters for two conjugate pairs.

Derivatives: the equilibrium by the implicit function theorem (optimistix's root find is
differentiable, dx_a/dz = −J⁻¹ ∂f/∂z), the transients by forward-mode sensitivities through
diffrax (``ForwardMode``), the rest by ``jax.jacfwd``. Every kernel goes through
:func:`trustuav.engine._aot.kernel`: traced once per machine, keyed by this file's source.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from ..engine._config import jax_module

jax = jax_module()
import diffrax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import optimistix as optx  # noqa: E402

from ..engine._aot import kernel  # noqa: E402
from ..engine._dynamics import Gains, closed_loop, control_law  # noqa: E402
from ..engine._solvers import SOLVERS  # noqa: E402

__all__ = ["Layout", "Problem", "eq_batch", "eq_vj", "full_vj", "layout", "lfc_gain", "pack"]


class Problem(NamedTuple):
    """Everything a candidate's terms depend on, as arrays (data, not compile-time constants).

    A, B : the linear model at the reference point; x_ref, u_ref, f_ref; pre, pim : the fixed
    poles' real and imaginary parts per representative (ignored where the poles are free);
    starts (S, 4) : where the transients start; ts (N,) : their sample times from 0;
    Xp (K, 4), sig_p (K,) : states on the parent's trajectory and σmax(E_parent) there (eq. 22;
    sig_p = 0 marks an unused row); rtol, atol : the transients' tolerances.
    """

    A: object
    B: object
    x_ref: object
    u_ref: object
    f_ref: object
    pre: object
    pim: object
    starts: object
    ts: object
    Xp: object
    sig_p: object
    rtol: object
    atol: object


class Layout(NamedTuple):
    """Where each term sits in the value vector of :func:`terms`."""

    log_kappa: int
    log_R: int
    gamma: int
    CT: int
    de: int
    residual: int
    max_re: int
    state: slice
    ct: slice
    de_min: slice
    de_max: slice
    eq22: slice
    size: int


def layout(n_starts: int, n_eq22: int, n_ts: int) -> Layout:
    """``ct`` holds C_T at every sample of every transient (S·N values, start-major): one
    smooth constraint per sample rather than one kinked minimum."""
    s0 = 11
    s1 = s0 + n_starts * n_ts
    return Layout(
        0, 1, 2, 3, 4, 5, 6, slice(7, 11),
        slice(s0, s1),
        slice(s1, s1 + n_starts),
        slice(s1 + n_starts, s1 + 2 * n_starts),
        slice(s1 + 2 * n_starts, s1 + 2 * n_starts + n_eq22),
        s1 + 2 * n_starts + n_eq22,
    )  # fmt: skip


def _poles(z, pre, pim, kinds, free_poles):
    n_w = sum(2 if k == "c" else 1 for k in kinds)
    if not free_poles:
        return z[:n_w], pre, pim
    re, im, i = [], [], n_w
    for k in kinds:
        re.append(z[i])
        im.append(z[i + 1] if k == "c" else jnp.zeros_like(z[i]))
        i += 2 if k == "c" else 1
    return z[:n_w], jnp.stack(re), jnp.stack(im)


def lfc_gain(A, B, wp, pre, pim, kinds):
    """``(G, κ, eigenvalues)``: G = W V⁻¹ with vᵢ = (A − λᵢI)⁻¹ B wᵢ, and κ(V) of the
    unit-column modal matrix (docs/model.md#lfc-family)."""
    n = A.shape[0]
    I = jnp.eye(n)
    Bc = B.astype(complex)
    V, W, lam_all = [], [], []
    i = 0
    for k, kind in enumerate(kinds):
        if kind == "c":
            phi, psi = wp[i], wp[i + 1]
            i += 2
            lam = pre[k] + 1j * pim[k]
            w = jnp.stack([jnp.cos(phi) + 0j, jnp.sin(phi) * jnp.exp(1j * psi)])
            v = jnp.linalg.solve(A - lam * I, Bc @ w)
            V += [v, jnp.conj(v)]
            W += [w, jnp.conj(w)]
            lam_all += [lam, jnp.conj(lam)]
        else:
            phi = wp[i]
            i += 1
            w = jnp.stack([jnp.cos(phi), jnp.sin(phi)]) + 0j
            v = jnp.linalg.solve(A - pre[k] * I + 0j, Bc @ w)
            V.append(v)
            W.append(w)
            lam_all.append(pre[k] + 0j)
    V = jnp.stack(V, axis=1)
    W = jnp.stack(W, axis=1)
    G = jnp.real(jnp.linalg.solve(V.T, W.T).T)
    Vn = V / jnp.linalg.norm(V, axis=0)
    ev = jnp.linalg.eigvalsh(Vn.conj().T @ Vn)
    kappa = jnp.sqrt(ev[-1] / ev[0])
    return G, kappa, jnp.stack(lam_all)


def _sigma(p, g, x):
    J = jax.jacfwd(lambda x: closed_loop(p, g, x))(x)
    return jnp.linalg.svd(J - g.A0, compute_uv=False)[0]


def _equilibrium(p, g, x_ref, f_ref):
    x_lin = x_ref - jnp.linalg.solve(g.A0, f_ref)
    fn = lambda x, args: closed_loop(p, g, x)  # noqa: E731
    sol = optx.root_find(fn, optx.Newton(rtol=1e-12, atol=1e-14), x_lin, max_steps=64, throw=False)
    return sol.value


def _base(p, pr: Problem, z, kinds, free_poles):
    wp, pre, pim = _poles(z, pr.pre, pr.pim, kinds, free_poles)
    G, kappa, lam = lfc_gain(pr.A, pr.B, wp, pre, pim, kinds)
    A0 = pr.A - pr.B @ G
    g = Gains(G, pr.x_ref, pr.u_ref, A0, jnp.zeros_like(A0))
    x_a = _equilibrium(p, g, pr.x_ref, pr.f_ref)
    r = jnp.linalg.norm(closed_loop(p, g, x_a))
    J = jax.jacfwd(lambda x: closed_loop(p, g, x))(x_a)
    max_re = jnp.max(jnp.real(jnp.linalg.eigvals(J)))
    u_a = control_law(g, x_a)
    R = jnp.min(-jnp.real(lam))
    head = jnp.stack(
        [jnp.log(kappa), jnp.log(jnp.maximum(R, 1e-12)), x_a[2] - x_a[1], u_a[0], u_a[1], r, max_re]
    )
    return g, jnp.concatenate([head, x_a])


def _eq22(p, g, pr):
    """Eq. 22 at the parent's sampled states: 1 − σmax(E_child)/σmax(E_parent) (1 where unused)."""
    sig = jax.vmap(lambda x: _sigma(p, g, x))(pr.Xp)
    used = pr.sig_p > 0
    return jnp.where(used, 1.0 - sig / jnp.where(used, pr.sig_p, 1.0), 1.0)


def _eq_terms(p, pr, z, *, kinds, free_poles, eq22=False):
    """The equilibrium terms, and with ``eq22`` the eq. 22 terms after them (no flights)."""
    g, head = _base(p, pr, z, kinds, free_poles)
    return jnp.concatenate([head, _eq22(p, g, pr)]) if eq22 else head


def _transient(p, g, x0, ts, rtol, atol):
    sol = diffrax.diffeqsolve(
        diffrax.ODETerm(lambda t, y, args: closed_loop(p, g, y)),
        SOLVERS["tsit5"](),
        ts[0],
        ts[-1],
        None,
        x0,
        saveat=diffrax.SaveAt(ts=ts),
        stepsize_controller=diffrax.PIDController(rtol=rtol, atol=atol),
        adjoint=diffrax.ForwardMode(),
        max_steps=8192,
        throw=False,
    )
    U = control_law(g, sol.ys)
    ok = jnp.all(jnp.isfinite(U)) & (sol.result == diffrax.RESULTS.successful)
    U = jnp.where(jnp.isfinite(U), U, 0.0)
    # a failed flight violates every bound
    ct = jnp.where(ok, U[:, 0], -1.0)
    de = jnp.where(ok, jnp.stack([U[:, 1].min(), U[:, 1].max()]), jnp.array([-1.0, 1.0]))
    return ct, de


def _full_terms(p, pr, z, *, kinds, free_poles, eq22=True):
    del eq22  # always there (1 where unused)
    g, head = _base(p, pr, z, kinds, free_poles)
    ct, de = jax.vmap(lambda x0: _transient(p, g, x0, pr.ts, pr.rtol, pr.atol))(pr.starts)
    return jnp.concatenate([head, ct.ravel(), de[:, 0], de[:, 1], _eq22(p, g, pr)])


def _unpack(pvec, data, pshapes, dims, ptype):
    """The aircraft's parameters and the :class:`Problem` from two flat vectors: one compiled
    call then takes three arrays, not dozens of leaves (the per-call host overhead)."""
    leaves, i = [], 0
    for shp in pshapes:
        n = int(np.prod(shp, dtype=int))
        leaves.append(pvec[i : i + n].reshape(shp))
        i += n
    p = ptype(*leaves)
    S, K, N, R = dims
    fields, i = [], 0
    for shp in ((4, 4), (4, 2), (4,), (2,), (4,), (R,), (R,), (S, 4), (N,), (K, 4), (K,), (), ()):
        n = int(np.prod(shp, dtype=int))
        fields.append(data[i : i + n].reshape(shp))
        i += n
    return p, Problem(*fields)


def pack(params, pr: Problem):
    """``(pvec, data, pshapes, dims)`` for the kernels below."""
    pl = [np.asarray(a, float) for a in params]
    pvec = np.concatenate([a.ravel() for a in pl])
    data = np.concatenate([np.asarray(a, float).ravel() for a in pr])
    dims = (int(pr.starts.shape[0]), int(pr.Xp.shape[0]), int(pr.ts.shape[0]), int(pr.pre.shape[0]))
    return pvec, data, tuple(a.shape for a in pl), dims


def _with_jacobian(fn):
    def vj(pvec, data, z, *, pshapes, dims, ptype, **static):
        p, pr = _unpack(pvec, data, pshapes, dims, ptype)
        J, v = jax.jacfwd(lambda z: (fn(p, pr, z, **static),) * 2, has_aux=True)(z)
        return v, J

    return vj


def _eq_batch(pvec, data, Z, *, pshapes, dims, ptype, kinds, free_poles, eq22=False):
    """:func:`_eq_terms` for each row of ``Z`` (M, nz): the prescreen of a multistart."""
    p, pr = _unpack(pvec, data, pshapes, dims, ptype)
    return jax.vmap(lambda z: _eq_terms(p, pr, z, kinds=kinds, free_poles=free_poles, eq22=eq22))(Z)


_STATIC = ("kinds", "free_poles", "pshapes", "dims", "ptype", "eq22")
eq_batch = kernel(_eq_batch, "synthesis_eq_batch", static=_STATIC)
eq_vj = kernel(_with_jacobian(_eq_terms), "synthesis_eq_vj", static=_STATIC)
full_vj = kernel(_with_jacobian(_full_terms), "synthesis_full_vj", static=_STATIC)
