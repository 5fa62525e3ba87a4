"""Interval reachability: does the child's reachable tube from a measurement box enter its certificate?

A switch state known only to a box ``[x − x_box, x + x_box]`` is certified when every state of
the box flies, under the child's closed loop ``ẋ = f_G(x) = f(x, u_ref − G (x − x_ref))``,
into the child's proof certificate within the horizon, staying in the envelope and (input
policy ``check`` or ``saturate``) within the input limits until it does. Once inside, the
certificate (an invariant sublevel set of a proven Lyapunov function) takes over for all time.

**Method: a mixed-monotone embedding system** (as in immrax). For ``ẇ = g(t, w)`` and a box
``[w̲, w̄]`` the embedding ODE is

    dw̲ᵢ/dt = G̲ᵢ([w̲, w̄] with wᵢ collapsed to w̲ᵢ),   dw̄ᵢ/dt = Ḡᵢ(… wᵢ collapsed to w̄ᵢ),

with ``[G̲, Ḡ]`` an inclusion function of ``g``; its solution bounds every trajectory that
starts in the box (no state can cross face ``wᵢ = w̲ᵢ`` outward, since there ``ẇᵢ ≥ G̲ᵢ``). Two
inclusion functions, both from the project's interval interpreter
(:mod:`trustuav.engine._interval`) run on the engine's own closed loop, so any registered
model structure works:

- ``"jacobian"`` (the default; centred, mean-value): on face ``i``, ``gᵢ(c) ± Σ_{j≠i}
  sup|∂gᵢ/∂wⱼ| rⱼ``, ``c`` the face's centre, ``r`` the half-widths, the sup over the interval
  enclosure of ``jax.jacfwd(g)`` on the whole box;
- ``"natural"``: the interpreter run on ``g`` over each face box;
- ``"both"``: the tighter end of the two.

(The ``"variational"`` frame always uses ``"jacobian"``.)

**Coordinates** (``frame``).

- ``"variational"`` (the default): the tube moves with its own centre, ``x = xc(t) + B(t) z``:
  ``xc`` is a flight of the closed loop, ``B`` follows the variational equation
  ``Ḃ = J(xc) B`` (so ``B z`` carries the box's image under the linearised flow exactly), and
  the box ``[z̲, z̄]`` moves by the embedding of ``ż = B⁻¹(f_G(xc + B z) − f_G(xc)) −
  B⁻¹J(xc)B z``, which has no linear part: only the model's curvature over the tube widens it.
  At each saved time the centre moves to the middle of the tube and, once ``B`` is
  ill-conditioned (condition number of its normalised columns above :data:`RECOND`), the frame
  is replaced by the QR factors of the tube's generators (Lohner's method), which wraps the
  parallelotope into a box of that orthogonal frame. A test checks that, from a small box, the
  tube holds the linearised flow's exact image and is at most 2.5 times as wide.
- The static frames, for comparison: the natural Metzler over-approximation of a stable but
  strongly rotating closed loop grows: the paper's loops have two complex pole pairs ``a ± ib``
  with ``|b| > |a|``, and for a 2×2 block of that kind no fixed linear coordinates make the
  embedding's linear part (diagonal + |off-diagonal|) stable: its largest eigenvalue is at least
  ``a + |b| > 0``. ``"x"``: the states themselves; ``"jordan"``: ``z = T⁻¹(x − x_a)``, ``T`` the
  real-Jordan basis of the closed loop's Jacobian at the child's x_a (blocks ``[[a, b], [−b,
  a]]``), in state units scaled by ``scale`` (the sweep's box); ``"schur"``: ``T`` an orthogonal
  real-Schur basis after whitening by a Lyapunov function (``AᵀP + PA = −I``, ``P = LLᵀ``, Schur
  form of ``LᵀAL⁻ᵀ``): the Jacobian at x_a is block upper triangular with blocks ``a I + skew +
  s``, ``|s| < |a|``; ``"rotating"``: the ``"schur"`` basis, and ``w = R(t)ᵀ z`` with ``R(t) =
  exp(S t)``, ``S`` the blocks' rotation ``[[0, b], [−b, 0]]``, whose Jacobian at x_a is block
  triangular with the rotation taken out of its diagonal blocks, so that the embedding's linear
  part is Metzler-stable at x_a (``tests/test_reach.py`` checks this for the paper's loops, and
  that the three other static frames are not). A static frame fits the loop at x_a only: along a
  switch's transient the Jacobian is another, and the tube grows.

Measured (``benchmarks/reach.py``, 40 of the paper sweep's verified switches, input policy
``check``, one part, 2026-12-21): ``"variational"`` certifies 93 % of the switches from a box of
10⁻² times the sweep's ``[0.05, 0.002, 0.002, 0.01]`` (``"rotating"``: 9 %, on 500), 100 % at
10⁻³ (94 %), 12 % at 10⁻¹ and none at the full box. What stops it there is the switch itself:
the child's gains amplify the box 30–100 times within half a second (the linearised flow's
image, computed exactly), and over a tube that wide the model's curvature, bounded
component-wise by the interval Jacobian, widens the tube faster than the loop contracts it. At
the full box, under ``check``, three quarters of the switches are *refuted* besides: a corner
of the box leaves the input limits (:func:`box_counterexamples`).

**The box is partitioned**: each state is tried with its box whole, then split into ``k`` parts
per axis for each ``k`` of ``partitions`` (default ``(1, 2, 3)``: 1, 16, 81 boxes) while some
part fails; every part's tube must enter.

**The test**, at ``SAVES`` saved times over the horizon (every 0.1 s of the sweep's 20 s): the
tube there is a parallelotope ``centre + Σⱼ sⱼ gⱼ``, ``|sⱼ| ≤ 1`` (``xc + B [z̲, z̄]``, or
``x_a + T R(t) [w̲, w̄]`` in a static frame); its x-hull (``|g| 1``, exact per coordinate) lies in
the envelope and, unless the policy is ``ignore``, its commands ``u = u_ref − G (x − x_ref)``
(an interval exact on the parallelotope) within ``aircraft.u_lower/u_upper``; it has entered
when ``inside_box(certificate, centre, solver_margin(centre, rtol, atol), generators=g)``
(:func:`trustuav.certify.certificate.inside_box`, the one rule: for a quadratic V the
parallelotope itself is tested, ``√V(centre) + Σⱼ ‖gⱼ‖_P + margin ≤ √level``) at a saved time
before any saved time where it was outside the envelope or the limits. Between saved times
only the input limits and the tube's growth are tested (at every solver step, an event that
stops a failed tube: its later saved times are NaN and count as failed); entry and the
envelope are not.

**Refuted boxes.** A box whose tube did not enter may still be certifiable by a better method,
or not at all: :func:`box_counterexamples` flies the box's 16 corners, and a corner that fails
(under ``check``: leaves the input limits or does not converge) refutes the box: no method can
certify it under that policy (the switch's ``box_refuted`` code).

**What is and is not proven.** The embedding system is integrated by diffrax (Tsit5 at
``rtol``, ``atol``): this is *not validated integration*: the solver's truncation error is not
bounded, and floating-point rounding is not outward-rounded (neither in the interpreter nor in
the solver), so the tube is an enclosure of the model's flows up to the solver's error. A
certified result says so in its ``reason``.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from .. import _checks as check
from .._numerics import ShortRepr, json_safe
from ..engine._config import jax_module
from ..errors import ArgumentError

jax = jax_module()
import diffrax  # noqa: E402
import jax.numpy as jnp  # noqa: E402

from ..engine._aot import kernel, register_export_types  # noqa: E402
from ..engine._dynamics import closed_loop, command_range  # noqa: E402
from ..engine._interval import Interval, interval_eval  # noqa: E402
from ..engine._solvers import Tsit5  # noqa: E402
from .certificate import inside_box, solver_margin  # noqa: E402

__all__ = [
    "FRAMES",
    "INCLUSIONS",
    "SAVES",
    "Frame",
    "TubeResult",
    "box_counterexamples",
    "frame_for",
    "tube_enters",
    "tube_hull",
    "tubes_enter",
]

FRAMES = ("variational", "rotating", "schur", "jordan", "x")
INCLUSIONS = ("jacobian", "natural", "both")

SAVES = 201
"""Saved times over the horizon, both ends included (every 0.1 s of a 20 s horizon)."""

CHUNKS = (16, 128)
"""Boxes per call of the compiled program: a call is padded to the smaller that fits, and
longer batches run in chunks of the larger."""

MAX_STEPS = 8192
"""The solver's step budget per tube (a tube that spends it is not certified)."""

RECOND = 1e2
"""The ``"variational"`` tube keeps its frame until the frame's condition number (columns in
the box's units, normalised) passes this; then it is re-framed by QR."""

WINDOW_STEPS = 256
"""The ``"variational"`` tube's step budget between two saved times."""

POLICIES = ("check", "saturate", "ignore")

RHO = 0.5
"""A complex pair's block is scaled until its non-rotating part is at most RHO times its decay
rate (:func:`_block_schur`)."""

LOST = 1000.0
"""A tube wider than LOST times the box (or the envelope) is lost: not certified."""

WHITEN = True
"""Whether :func:`_block_schur` whitens by a Lyapunov function first (measured better)."""

STATS: dict = {"steps": [], "done": []}
"""The solver's steps and success per box of every call in this process (for benchmarks)."""


class Frame(NamedTuple):
    """Coordinates of a tube: ``x = xa + T R(t) w``, ``w = R(t)ᵀ Tinv (x − xa)``; ``R(t)`` the
    rotations by ``omega[0]·t`` in the (w₀, w₁) plane and ``omega[1]·t`` in (w₂, w₃)."""

    xa: object
    T: object
    Tinv: object
    omega: object


register_export_types(Frame)


# --------------------------------------------------------------------------- the frame
def _rot(omega, t):
    """``R(t)`` (4, 4) for numpy or jax (``xp``), block-diagonal rotations."""
    xp = jnp if isinstance(omega, jax.Array) or isinstance(t, jax.Array) else np
    c0, s0 = xp.cos(omega[0] * t), xp.sin(omega[0] * t)
    c1, s1 = xp.cos(omega[1] * t), xp.sin(omega[1] * t)
    z = 0.0 * c0
    return xp.stack(
        [
            xp.stack([c0, s0, z, z]),
            xp.stack([-s0, c0, z, z]),
            xp.stack([z, z, c1, s1]),
            xp.stack([z, z, -s1, c1]),
        ]
    )


def frame_for(aircraft, child, kind: str = "variational", scale=None) -> Frame:
    """The :class:`Frame` of ``kind`` (:data:`FRAMES`) for the child's closed loop at its x_a.

    ``scale`` (4,) > 0: the state units in which the bases are built (default
    ``[0.05, 0.002, 0.002, 0.01]``, m/s, rad, rad, rad/s, the sweep's box), so that a box of
    those half-widths is a cube there."""
    from ..analysis.equilibria import auxiliary_equilibrium

    kind = check.choice(kind, "frame", FRAMES)
    xa = np.asarray(auxiliary_equilibrium(child).state, float)
    if kind == "x":
        return Frame(xa, np.eye(4), np.eye(4), np.zeros(2))
    D = np.asarray([0.05, 0.002, 0.002, 0.01] if scale is None else scale, float)
    if kind == "variational":  # the frame moves with the tube: only its units are fixed here
        return Frame(xa, np.diag(D), np.diag(1.0 / D), np.zeros(2))
    J = np.asarray(jax.jacfwd(lambda x: closed_loop(aircraft.params, child.gains, x))(jnp.asarray(xa)))
    A = J * (1.0 / D)[:, None] * D[None, :]  # D⁻¹ J D
    B, omega = (_jordan if kind == "jordan" else _block_schur)(A)
    T = D[:, None] * B
    cond = np.linalg.cond(T / D[:, None])
    if not np.isfinite(cond) or cond > 1e8:
        raise ArgumentError(
            f"the closed loop of {child.name} at its x_a has no well-conditioned {kind} basis "
            f"(condition number {cond:.3g}): use frame='x'",
            "frame",
        )
    if kind != "rotating":
        omega = np.zeros(2)
    return Frame(xa, T, np.linalg.inv(T), np.asarray(omega, float))


def _jordan(A):
    """The real-Jordan basis of ``A`` (complex pairs first, as ``[Re v, Im v]`` with the phase
    that makes them orthogonal) and the pairs' rotation rates."""
    lam, vec = np.linalg.eig(A)
    cols, omega, used = [], [], np.zeros(4, bool)
    for k in np.argsort(-np.abs(lam.imag)):
        if used[k]:
            continue
        used[k] = True
        if abs(lam[k].imag) > 1e-9 * max(1.0, abs(lam[k])):
            mate = int(np.argmin(np.where(used, np.inf, np.abs(lam - np.conj(lam[k])))))
            used[mate] = True
            v = vec[:, k] if lam[k].imag > 0 else vec[:, mate]
            phi = 0.5 * np.arctan2(2 * v.real @ v.imag, v.real @ v.real - v.imag @ v.imag)
            v = v * np.exp(-1j * phi)
            v = v / np.linalg.norm(v.real)
            cols += [v.real, v.imag]
            omega.append(abs(lam[k].imag))  # the block [[a, b], [−b, a]], b = Im λ > 0
        else:
            cols.append(vec[:, k].real / np.linalg.norm(vec[:, k].real))
    return np.stack(cols, axis=1), np.asarray([*omega, 0.0, 0.0][:2])


def _block_schur(A):
    """An orthogonal real-Schur basis of ``A`` with each 2×2 block of a complex pair scaled to
    ``[[a, b], [−b, a]]`` (condition number ``sqrt(|γ/β|)`` of the block's scaling): ``A`` is
    then block upper-triangular, and its blocks are rotations times ``a``."""
    import scipy.linalg

    # Whitened by a Lyapunov function first (AᵀP + PA = −I, P = LLᵀ, y = Lᵀz): there the flow
    # contracts in the 2-norm, an orthogonal Schur basis keeps that, and each 2×2 block's
    # symmetric part is negative definite: |s| < |a| before any scaling.
    P = scipy.linalg.solve_continuous_lyapunov(A.T, -np.eye(4)) if WHITEN else np.eye(4)
    L = np.linalg.cholesky(0.5 * (P + P.T))
    Linv_T = np.linalg.inv(L.T)
    U, Q = scipy.linalg.schur(L.T @ A @ Linv_T, output="real")
    d, omega = np.ones(4), [0.0, 0.0]
    tiny = 1e-12 * np.abs(U).max()
    i = 0
    while i < 4:
        if i < 3 and abs(U[i + 1, i]) > tiny:  # a complex pair's block [[a, β], [γ, a]]
            a, beta, gamma = U[i, i], U[i, i + 1], U[i + 1, i]
            # scaled by diag(1, d): [[a, βd], [γ/d, a]], whose symmetric part s = (βd + γ/d)/2 is
            # what the rotation leaves; keep |s| ≤ RHO·|a| (the block contracts in boxes) with d
            # as near 1 as that allows (d = sqrt(|γ/β|) makes s = 0 but can be ill-conditioned).
            bb, gg = abs(beta), abs(gamma)
            sig = RHO * abs(a)
            d_lo = (-sig + np.sqrt(sig**2 + bb * gg)) / bb
            d_hi = (sig + np.sqrt(sig**2 + bb * gg)) / bb
            d[i + 1] = min(max(1.0, d_lo), d_hi)
            beta = 0.5 * (beta * d[i + 1] - gamma / d[i + 1])  # the rotation rate
            if i in (0, 2):  # the planes R(t) rotates; a pair elsewhere is not rotated
                omega[i // 2] = beta
            i += 2
        else:
            i += 1
    return Linv_T @ (Q * d[None, :]), np.asarray(omega)


# --------------------------------------------------------------------------- the kernel
def _g(w, p, gains, M, Minv, S, xa):
    """``ẇ = Minv f_G(xa + M w) − S w`` (``M = T R(t)``, ``Minv = R(t)ᵀ T⁻¹``)."""
    return Minv @ closed_loop(p, gains, xa + M @ w) - S @ w


def _skew(omega):
    z = 0.0 * omega[0]
    o0, o1 = omega[0], omega[1]
    return jnp.stack(
        [
            jnp.stack([z, o0, z, z]),
            jnp.stack([-o0, z, z, z]),
            jnp.stack([z, z, z, o1]),
            jnp.stack([z, z, -o1, z]),
        ]
    )


def _faces(lo, hi):
    """The 8 face boxes: rows 0..3 with wᵢ collapsed to lo_i, rows 4..7 to hi_i."""
    eye = jnp.eye(4, dtype=bool)
    f_lo = (jnp.broadcast_to(lo, (4, 4)), jnp.where(eye, lo[None, :], hi[None, :]))
    f_hi = (jnp.where(eye, hi[None, :], lo[None, :]), jnp.broadcast_to(hi, (4, 4)))
    return jnp.concatenate([f_lo[0], f_hi[0]]), jnp.concatenate([f_lo[1], f_hi[1]])


def _centred(g, lo, hi):
    """The embedding's derivatives on the box's faces by the centred (mean-value) inclusion:
    on face ``i``, ``gᵢ(c) ± Σ_{j≠i} sup|∂gᵢ/∂wⱼ| rⱼ``, ``c`` the face's centre, the sup over the
    interval enclosure of ``jax.jacfwd(g)`` on the whole box. Returns (lower faces, upper faces)."""
    eye = jnp.eye(4, dtype=bool)
    J = interval_eval(jax.jacfwd(g), Interval(lo, hi))
    Jabs = J.mag
    spread = jnp.where(eye, 0.0, Jabs) @ (0.5 * (hi - lo))
    c = 0.5 * (lo + hi)
    C = jnp.concatenate([jnp.where(eye, lo[None, :], c[None, :]), jnp.where(eye, hi[None, :], c[None, :])])
    Gc = jax.vmap(g)(C)
    idx = jnp.arange(4)
    return Gc[idx, idx] - spread, Gc[4 + idx, idx] + spread


def _dead(p, gains, cap, limits, y, xc, M, r):
    """Whether the tube ``xc + M [−r, r]`` has failed for good: ``y`` not finite, its x-hull
    wider than ``cap``, or (``limits`` set) its commands (exact on the parallelotope) past the
    input limits."""
    xr = jnp.abs(M) @ r
    uc, ur = command_range(gains, xc, M, r)
    in_lim = jnp.all((uc - ur >= p.u_lo) & (uc + ur <= p.u_hi))
    return ~(jnp.all(jnp.isfinite(y)) & jnp.all(xr <= cap) & (in_lim | (limits < 0.5)))


def _embedding(t, y, args, inclusion):
    p, gains, fr = args[:3]
    lo, hi = y[:4], y[4:]
    R = _rot(fr.omega, t)
    M, Minv, S = fr.T @ R, R.T @ fr.Tinv, _skew(fr.omega)
    g = lambda w: _g(w, p, gains, M, Minv, S, fr.xa)  # noqa: E731
    idx = jnp.arange(4)
    d_lo = jnp.full(4, -jnp.inf)
    d_hi = jnp.full(4, jnp.inf)
    if inclusion in ("jacobian", "both"):
        j_lo, j_hi = _centred(g, lo, hi)
        d_lo, d_hi = jnp.maximum(d_lo, j_lo), jnp.minimum(d_hi, j_hi)
    if inclusion in ("natural", "both"):
        F_lo, F_hi = _faces(lo, hi)
        E = jax.vmap(lambda a, b: interval_eval(g, Interval(a, b)))(F_lo, F_hi)
        d_lo = jnp.maximum(d_lo, E.lo[idx, idx])
        d_hi = jnp.minimum(d_hi, E.hi[4 + idx, idx])
    return jnp.concatenate([d_lo, d_hi])


def _failed(t, y, args, **kwargs):
    """Whether a tube has failed for good (an event that ends its flight, so that the solver
    need not chase it; the saved times after it are NaN, which the test counts as failed): not
    finite, its x-hull wider than ``cap``, or (``limits`` set) its commands past the input
    limits."""
    p, gains, fr, cap, limits = args
    lo, hi = y[:4], y[4:]
    M = fr.T @ _rot(fr.omega, t)
    return _dead(
        p, gains, cap, limits, y, fr.xa + M @ (0.5 * (lo + hi)), M, jnp.maximum(0.5 * (hi - lo), 0.0)
    )


def _tube_one(p, gains, fr, cap, limits, lo, hi, ts, rtol, atol, *, inclusion, max_steps):
    sol = diffrax.diffeqsolve(
        diffrax.ODETerm(lambda t, y, a: _embedding(t, y, a, inclusion)),
        Tsit5(),
        t0=ts[0],
        t1=ts[-1],
        dt0=None,
        y0=jnp.concatenate([lo, hi]),
        args=(p, gains, fr, cap, limits),
        saveat=diffrax.SaveAt(ts=ts),
        stepsize_controller=diffrax.PIDController(rtol=rtol, atol=atol),
        max_steps=max_steps,
        event=diffrax.Event(_failed),
        throw=False,
    )
    ys = jnp.where(jnp.isfinite(sol.ys), sol.ys, jnp.nan)
    done = (sol.result == diffrax.RESULTS.successful) | (sol.result == diffrax.RESULTS.event_occurred)
    return ys[:, :4], ys[:, 4:], sol.stats["num_steps"], done


def _tube_batch(
    p, gains, fr, cap, limits, lo, hi, ts, rtol, atol, *, inclusion="jacobian", max_steps=MAX_STEPS
):
    """The tubes of boxes ``[lo, hi]`` (B, 4) in frame ``fr``: ``w̲, w̄`` (B, K, 4) at ``ts`` (K,)
    (NaN past a solver failure), the steps taken (B,) and whether the solver succeeded (B,)."""
    return jax.vmap(
        lambda a, b: _tube_one(
            p, gains, fr, cap, limits, a, b, ts, rtol, atol, inclusion=inclusion, max_steps=max_steps
        )
    )(lo, hi)


tube_batch = kernel(_tube_batch, "reach_tube", static=("inclusion", "max_steps"))


# --------------------------------------------------------------------------- the variational tube
def _var_split(y):
    return y[:4], y[4:20].reshape(4, 4), y[20:24], y[24:28]


def _var_rhs(t, y, args):
    """The ``"variational"`` frame's ODE: the tube is ``x = xc + B z``, ``z ∈ [z̲, z̄]``; the
    centre ``xc`` flies, its frame ``B`` follows the variational equation ``Ḃ = J(xc) B``, and
    the box moves by the embedding (centred, Jacobian inclusion) of
    ``ż = g(z) = B⁻¹(f_G(xc + B z) − f_G(xc)) − B⁻¹J(xc)B z``, which has no linear part: only
    the model's curvature over the tube moves it."""
    p, gains = args[:2]
    xc, B, lo, hi = _var_split(y)
    f = lambda x: closed_loop(p, gains, x)  # noqa: E731
    fx, Jx = f(xc), jax.jacfwd(f)(xc)
    JB = Jx @ B
    Binv = jnp.linalg.inv(B)
    L = Binv @ JB
    g = lambda z: Binv @ (f(xc + B @ z) - fx) - L @ z  # noqa: E731
    d_lo, d_hi = _centred(g, lo, hi)
    return jnp.concatenate([fx, JB.reshape(-1), d_lo, d_hi])


def _var_failed(t, y, args, **kwargs):
    """:func:`_failed` for the variational tube (its x-hull ``xc + B [z̲, z̄]``)."""
    p, gains, cap, limits = args
    xc, B, lo, hi = _var_split(y)
    return _dead(p, gains, cap, limits, y, xc + B @ (0.5 * (lo + hi)), B, jnp.maximum(0.5 * (hi - lo), 0.0))


def _var_one(p, gains, cap, limits, scale, x0, r0, ts, rtol, atol, recond, *, max_steps):
    """One variational tube from the box ``x0 ± r0``: at each saved time its centre (K, 4) and
    generators (K, 4, 4) (``x = centre + gens s``, ``|s| ≤ 1``), NaN after it failed; the steps
    taken and whether it ran to the end. At each saved time the centre moves to the middle of
    the tube; once the frame is ill-conditioned (:data:`RECOND`) it is re-framed (Lohner's QR
    method: the generators' QR factors, longest column first, give an orthogonal frame and the
    box in it), so that it stays well conditioned however the flow shears it."""
    term = diffrax.ODETerm(_var_rhs)
    args = (p, gains, cap, limits)

    def window(carry, t01):
        xc, A, rz, alive, steps = carry
        t0, t1 = t01[0], t01[1]
        y0 = jnp.concatenate([xc, A.reshape(-1), -rz, rz])
        sol = diffrax.diffeqsolve(
            term,
            Tsit5(),
            t0=t0,
            t1=jnp.where(alive, t1, t0),
            dt0=None,
            y0=y0,
            args=args,
            saveat=diffrax.SaveAt(t1=True),
            stepsize_controller=diffrax.PIDController(rtol=rtol, atol=atol),
            max_steps=max_steps,
            event=diffrax.Event(_var_failed),
            throw=False,
        )
        y1 = sol.ys[-1]
        ok = alive & (sol.result == diffrax.RESULTS.successful) & jnp.all(jnp.isfinite(y1))
        xc1, B1, lo, hi = _var_split(y1)
        r1 = jnp.maximum(0.5 * (hi - lo), 0.0)
        centre = xc1 + B1 @ (0.5 * (lo + hi))
        gens = B1 * r1[None, :]
        # re-frame once the frame is ill-conditioned: in scaled units, QR of the generators
        # (longest column first); until then the frame is kept (exact for the linear part)
        Ms = gens / scale[:, None]
        perm = jnp.argsort(-jnp.linalg.norm(Ms, axis=0))
        Q, R = jnp.linalg.qr(Ms[:, perm])
        Bs = B1 / scale[:, None]
        Bs = Bs / jnp.maximum(jnp.linalg.norm(Bs, axis=0), 1e-300)[None, :]
        reframe = jnp.linalg.cond(Bs) > recond
        A1 = jnp.where(reframe, scale[:, None] * Q, B1)
        rz1 = jnp.where(reframe, jnp.abs(R) @ jnp.ones(4), r1)
        keep = lambda new, old: jnp.where(ok, new, old)  # noqa: E731
        carry = (keep(centre, xc), keep(A1, A), keep(rz1, rz), ok, steps + sol.stats["num_steps"])
        return carry, (jnp.where(ok, centre, jnp.nan), jnp.where(ok, gens, jnp.nan))

    init = (x0, jnp.diag(scale), r0 / scale, jnp.asarray(True), jnp.asarray(0))
    t01 = jnp.stack([ts[:-1], ts[1:]], axis=1)
    (_, _, _, alive, steps), (C, Gs) = jax.lax.scan(window, init, t01)
    C = jnp.concatenate([x0[None], C])
    Gs = jnp.concatenate([jnp.diag(r0)[None], Gs])
    return C, Gs, steps, alive


def _var_batch(p, gains, cap, limits, scale, X0, R0, ts, rtol, atol, recond, *, max_steps=256):
    """:func:`_var_one` for boxes ``X0 ± R0`` (B, 4): centres (B, K, 4), generators
    (B, K, 4, 4), steps (B,), whether each ran to the end (B,)."""
    return jax.vmap(
        lambda x, r: _var_one(p, gains, cap, limits, scale, x, r, ts, rtol, atol, recond, max_steps=max_steps)
    )(X0, R0)


var_batch = kernel(_var_batch, "reach_variational", static=("max_steps",))


# --------------------------------------------------------------------------- the result
@dataclass(frozen=True, eq=False, repr=False)
class TubeResult(ShortRepr):
    """Whether the reachable tube from a box entered the certificate (module docstring).

    Attributes
    ----------
    certified : bool
    t_enter : float or None
        Absolute time (``t0`` + time to enter) by which every part's tube was inside, s.
    reason : str
        One sentence with the numbers.
    boxes : int
        Parts of the box in the last partition tried.
    seconds : float
        Wall time of the computation, s.
    """

    certified: bool
    t_enter: float | None
    reason: str
    boxes: int
    seconds: float
    frame: str = "variational"
    inclusion: str = "jacobian"

    def to_dict(self) -> dict:
        return json_safe(
            {
                "certified": bool(self.certified),
                "t_enter": self.t_enter,
                "reason": self.reason,
                "boxes": int(self.boxes),
                "seconds": float(self.seconds),
                "frame": self.frame,
                "inclusion": self.inclusion,
                "validated": False,
            }
        )


# --------------------------------------------------------------------------- arguments
def _args(X, x_box, t0, horizon, input_policy, rtol, atol, partitions, frame, inclusion):
    X = np.atleast_2d(
        check.array(X, "x", (None, 4) if np.ndim(X) == 2 else (4,), what="[V, alpha, theta, q]")
    )
    b = check.array(
        x_box, "x_box", (4,), what="4 half-widths [dV, dalpha, dtheta, dq] (m/s, rad, rad, rad/s)"
    )
    if not np.all(b >= 0):
        raise check.wrong("x_box", "4 half-widths ≥ 0 [dV, dalpha, dtheta, dq]", x_box)
    t0 = (
        np.broadcast_to(np.asarray(t0, float), (X.shape[0],))
        if np.ndim(t0) == 0
        else check.array(t0, "t0", (X.shape[0],), what="one decision time per state (s)")
    )
    if not np.all(np.isfinite(t0)):
        raise check.wrong("t0", "finite decision times (s)", t0)
    horizon = check.positive(horizon, "horizon", "s")
    input_policy = check.choice(input_policy, "input_policy", POLICIES)
    rtol, atol = check.positive(rtol, "rtol"), check.positive(atol, "atol")
    parts = tuple(check.integer(k, "partitions", lo=1, hi=6) for k in partitions)
    if not parts:
        raise check.wrong("partitions", "a non-empty sequence of parts per axis, e.g. (1, 2, 3)", partitions)
    frame = check.choice(frame, "frame", FRAMES)
    inclusion = check.choice(inclusion, "inclusion", INCLUSIONS)
    if frame == "variational" and inclusion != "jacobian":
        raise ArgumentError(
            f"the variational frame uses the jacobian inclusion only (inclusion={inclusion!r} given): "
            "leave inclusion out, or pick a static frame such as frame='rotating'",
            "inclusion",
        )
    return (X, b, np.array(t0, float), horizon, input_policy, rtol, atol, parts, frame, inclusion)


def _partition(X, b, k):
    """The ``k⁴`` parts of each box ``X ± b``: lo, hi (N·k⁴, 4)."""
    grid = np.stack(np.meshgrid(*[np.arange(k)] * 4, indexing="ij"), axis=-1).reshape(-1, 4)
    lo0 = X[:, None, :] - b
    step = 2.0 * b / k
    lo = lo0 + grid[None] * step
    return lo.reshape(-1, 4), (lo + step).reshape(-1, 4)


class _Outcome(NamedTuple):
    """Per box (B,): entered (bool), k_enter (saved-time index, −1), k_fail (−1), why (str), and
    the hull's half-widths at the end (B, 4)."""

    entered: np.ndarray
    k_enter: np.ndarray
    why: list
    r_end: np.ndarray


def _hull(fr, ts, Wlo, Whi):
    """The x-hull of the tubes (B, K, 4) at ``ts``: centre and half-widths, (B, K, 4) each."""
    Rk = np.stack([_rot(np.asarray(fr.omega), float(t)) for t in ts])  # (K, 4, 4)
    Mk = np.einsum("ij,kjl->kil", np.asarray(fr.T), Rk)
    wc, wr = 0.5 * (Wlo + Whi), np.maximum(0.5 * (Whi - Wlo), 0.0)  # crossed ends: a point
    xc = np.asarray(fr.xa) + np.einsum("kij,bkj->bki", Mk, wc)
    xr = np.einsum("kij,bkj->bki", np.abs(Mk), wr)
    return xc, xr, Mk, wr


def _judge(aircraft, child, cert, ts, xc, gens, rtol, atol, limits: bool, cap) -> _Outcome:
    """Test the tubes at the saved times (module docstring): numpy, after the flight. A tube at a
    saved time is the parallelotope ``xc + gens s``, ``|s| ≤ 1`` (centres (B, K, 4), generators
    (B, K, 4, 4)); its x-hull has half-widths ``|gens| 1``."""
    B, K = xc.shape[:2]
    xr = np.abs(gens).sum(axis=3)
    finite = np.all(np.isfinite(xc) & np.isfinite(xr), axis=2) & np.all(xr <= cap, axis=2)
    p = aircraft.params
    Vr, ar = np.asarray(p.V_range, float), np.asarray(p.alpha_range, float)
    env = (xc[..., 0] - xr[..., 0] >= Vr[0]) & (xc[..., 0] + xr[..., 0] <= Vr[1])
    env &= (xc[..., 1] - xr[..., 1] >= ar[0]) & (xc[..., 1] + xr[..., 1] <= ar[1])
    ok = finite & env
    ulo, uhi = np.asarray(aircraft.u_lower, float), np.asarray(aircraft.u_upper, float)
    uc, ur = command_range(child.gains, xc, gens, np.ones(gens.shape[-1]))
    if limits:
        ok &= np.all((uc - ur >= ulo) & (uc + ur <= uhi), axis=2)
    flat_c = np.where(finite[..., None], xc, 0.0).reshape(-1, 4)
    flat_g = np.where(finite[..., None, None], gens, 0.0).reshape(-1, 4, gens.shape[-1])
    ins = inside_box(cert, flat_c, solver_margin(flat_c, rtol, atol), generators=flat_g)
    ins = ins.reshape(B, K) & finite
    k_in = np.where(ins.any(1), np.argmax(ins, 1), K)
    k_bad = np.where((~ok).any(1), np.argmax(~ok, 1), K)
    entered = k_in < np.minimum(k_bad, K)
    why = []
    for i in range(B):
        if entered[i]:
            why.append("")
            continue
        kb = int(k_bad[i])
        if kb < K and kb <= k_in[i]:
            t = float(ts[kb])
            if not finite[i, kb]:
                cap_text = ", ".join(f"{v:.2g}" for v in cap)
                why.append(
                    f"the tube was stopped {t:.3g} s after the switch: it grew wider than ±[{cap_text}], "
                    "went non-finite or (between saved times) left the input limits"
                )
            elif not env[i, kb]:
                why.append(
                    f"the tube left the envelope {t:.3g} s after the switch "
                    f"(V in [{xc[i, kb, 0] - xr[i, kb, 0]:.4g}, {xc[i, kb, 0] + xr[i, kb, 0]:.4g}] m/s, "
                    f"alpha in [{xc[i, kb, 1] - xr[i, kb, 1]:.3g}, "
                    f"{xc[i, kb, 1] + xr[i, kb, 1]:.3g}] rad against {Vr.tolist()} and {ar.tolist()})"
                )
            else:
                j = int(np.argmax(~((uc[i, kb] - ur[i, kb] >= ulo) & (uc[i, kb] + ur[i, kb] <= uhi))))
                why.append(
                    f"the tube's command u[{j}] reached [{uc[i, kb, j] - ur[i, kb, j]:.3g}, "
                    f"{uc[i, kb, j] + ur[i, kb, j]:.3g}] {t:.3g} s after the switch, outside the limits "
                    f"[{ulo[j]:.3g}, {uhi[j]:.3g}]"
                )
        else:
            r = xr[i, -1]
            why.append(
                f"the tube did not enter within the horizon: at its end it was "
                f"±[{', '.join(f'{v:.2g}' for v in r)}] wide about V(x − x_a) = "
                f"{cert.V(xc[i, -1]):.3g} (level {cert.level:.3g})"
            )
    return _Outcome(entered, np.where(entered, k_in, -1), why, xr[:, -1])


def _fly(aircraft, child, fr, lo, hi, ts, rtol, atol, inclusion, cap, limits=False, frame="variational"):
    """Run the kernel on boxes ``lo, hi`` (x units, B × 4), padded to a chunk; returns the tubes
    at ``ts`` as parallelotopes: centres (B, K, 4) and generators (B, K, 4, 4)."""
    B = lo.shape[0]
    size = next((n for n in CHUNKS if B <= n), CHUNKS[-1])
    pad = lambda v, n: v if n == size else np.concatenate([v, np.repeat(v[-1:], size - n, 0)])  # noqa: E731
    outs_c, outs_g = [], []
    if frame == "variational":
        X0, R0 = 0.5 * (lo + hi), 0.5 * (hi - lo)
        scale = np.asarray(np.diag(fr.T), float)
        for s in range(0, B, size):
            n = min(size, B - s)
            C, Gs, steps, done = var_batch(
                aircraft.params,
                child.gains,
                np.asarray(cap, float),
                np.float64(limits),
                scale,
                pad(X0[s : s + size], n),
                pad(R0[s : s + size], n),
                np.asarray(ts, float),
                np.float64(rtol),
                np.float64(atol),
                np.float64(RECOND),
                max_steps=WINDOW_STEPS,
            )
            outs_c.append(np.array(C)[:n])
            outs_g.append(np.array(Gs)[:n])
            STATS["steps"].append(np.asarray(steps)[:n])
            STATS["done"].append(np.asarray(done)[:n])
        return np.concatenate(outs_c), np.concatenate(outs_g)
    Tinv, xa = np.asarray(fr.Tinv), np.asarray(fr.xa)
    c, r = 0.5 * (lo + hi) - xa, 0.5 * (hi - lo)
    wc, wr = c @ Tinv.T, r @ np.abs(Tinv).T  # R(0) = I
    wlo, whi = wc - wr, wc + wr
    for s in range(0, B, size):
        n = min(size, B - s)
        a, b = pad(wlo[s : s + size], n), pad(whi[s : s + size], n)
        Wl, Wh, steps, done = tube_batch(
            aircraft.params,
            child.gains,
            Frame(*(np.asarray(v, float) for v in fr)),
            np.asarray(cap, float),
            np.float64(limits),
            a,
            b,
            np.asarray(ts, float),
            np.float64(rtol),
            np.float64(atol),
            inclusion=inclusion,
            max_steps=MAX_STEPS,
        )
        Wl, Wh = np.array(Wl)[:n], np.array(Wh)[:n]
        # the tube at t = 0 is the initial box (R(0) = I): kept where a tube was stopped at once
        Wl[:, 0], Wh[:, 0] = a[:n], b[:n]
        xc, _, Mk, wr_ = _hull(fr, ts, Wl, Wh)
        outs_c.append(xc)
        outs_g.append(Mk[None] * wr_[:, :, None, :])
        STATS["steps"].append(np.asarray(steps)[:n])
        STATS["done"].append(np.asarray(done)[:n])
    return np.concatenate(outs_c), np.concatenate(outs_g)


def _cap(p, b):
    """Half-widths past which a tube counts as lost (and is frozen, not chased by the solver):
    ``LOST`` times the box, at most the envelope's widths."""
    env = np.asarray([float(np.diff(p.V_range)[0]), float(np.diff(p.alpha_range)[0]), np.pi, 10.0 * np.pi])
    return np.minimum(env, LOST * np.asarray(b, float) + 1e-6)


def _run(aircraft, child, cert, X, b, horizon, input_policy, rtol, atol, parts, frame, inclusion, fr=None):
    """Per state: certified, time to enter (s after the switch, NaN), boxes, why (str)."""
    if fr is None:
        fr = frame_for(aircraft, child, frame)
    ts = np.linspace(0.0, horizon, SAVES)
    p = aircraft.params
    cap = _cap(p, b)
    N = X.shape[0]
    ok = np.zeros(N, bool)
    t_in = np.full(N, np.nan)
    boxes = np.zeros(N, int)
    why = [""] * N
    todo = np.arange(N)
    for k in parts:
        if todo.size == 0:
            break
        lo, hi = _partition(X[todo], b, k)
        lim = input_policy != "ignore"
        xc, gens = _fly(aircraft, child, fr, lo, hi, ts, rtol, atol, inclusion, cap, lim, frame)
        o = _judge(aircraft, child, cert, ts, xc, gens, rtol, atol, lim, cap)
        n = k**4
        ent = o.entered.reshape(-1, n)
        kin = o.k_enter.reshape(-1, n)
        good = ent.all(1)
        boxes[todo] = n
        ok[todo[good]] = True
        t_in[todo[good]] = ts[kin[good].max(1)]
        for j, i in enumerate(todo):
            if not good[j]:
                m = int(np.argmin(ent[j]))
                why[i] = f"part {m + 1} of {n}: {o.why[j * n + m]}"
        todo = todo[~good]
    return ok, t_in, boxes, why


# --------------------------------------------------------------------------- the API
def tube_enters(
    aircraft,
    child,
    certificate,
    x,
    x_box,
    *,
    t0: float,
    horizon: float,
    input_policy: str,
    rtol: float,
    atol: float,
    partitions=(1, 2, 3),
    frame: str = "variational",
    inclusion: str = "jacobian",
) -> TubeResult:
    """Whether the child's reachable tube from the box ``[x − x_box, x + x_box]`` enters
    ``certificate`` within ``horizon`` s of ``t0`` (module docstring).

    Parameters
    ----------
    aircraft : Aircraft
    child : Controller
        The controller flown from the box.
    certificate : Certificate
        The child's certificate.
    x : array_like, shape (4,)
        The switch state ``[V, alpha, theta, q]`` (m/s, rad, rad, rad/s).
    x_box : array_like, shape (4,)
        Half-widths ≥ 0 of the box about ``x``, same units.
    t0 : float
        The decision time, s (the closed loop is autonomous: it only shifts ``t_enter``).
    horizon : float
        How long the tube may take to enter, s.
    input_policy : {"check", "saturate", "ignore"}
        Unless ``ignore``, the tube's commands must stay within the input limits until it enters.
    rtol, atol : float
        The solver's tolerances (and the margin of :func:`~trustuav.certify.switch.solver_margin`).
    partitions : sequence of int
        Parts per axis tried in turn while a part fails.
    frame, inclusion : str
        :data:`FRAMES`, :data:`INCLUSIONS`.

    Returns
    -------
    TubeResult
    """
    start = time.perf_counter()
    X, b, t0a, horizon, policy, rtol, atol, parts, frame, inclusion = _args(
        x, x_box, t0, horizon, input_policy, rtol, atol, partitions, frame, inclusion
    )
    if X.shape[0] != 1:
        raise check.wrong("x", "one state [V, alpha, theta, q] (4 numbers); use tubes_enter for many", x)
    _cert_arg(certificate)
    ok, t_in, boxes, why = _run(
        aircraft, child, certificate, X, b, horizon, policy, rtol, atol, parts, frame, inclusion
    )
    secs = time.perf_counter() - start
    note = (
        "integrated by diffrax, not validated: the solver's error is not bounded and floating-point "
        "rounding is not outward-rounded"
    )
    if ok[0]:
        reason = (
            ("the tube of the box" if boxes[0] == 1 else f"the tubes of all {boxes[0]} parts of the box")
            + f" entered the {certificate.method} certificate "
            f"{t_in[0]:.3g} s after the switch, within the envelope"
            + ("" if policy == "ignore" else " and the input limits")
            + f" ({note})"
        )
        return TubeResult(True, float(t0a[0] + t_in[0]), reason, int(boxes[0]), secs, frame, inclusion)
    return TubeResult(False, None, f"{why[0]} ({note})", int(boxes[0]), secs, frame, inclusion)


def tubes_enter(
    aircraft,
    child,
    certificate,
    X,
    x_box,
    *,
    t0,
    horizon: float,
    input_policy: str,
    rtol: float,
    atol: float,
    partitions=(1, 2, 3),
    frame: str = "variational",
    inclusion: str = "jacobian",
    details: bool = False,
):
    """:func:`tube_enters` for many states ``X`` (N, 4) with one box ``x_box`` and decision
    times ``t0`` (N,) or a scalar: one compiled program (:data:`CHUNKS` boxes a call, every part
    of every state's box a row). Returns ``certified`` (N,) bool and ``t_enter`` (N,) absolute
    times (NaN where not certified); with ``details``, also ``boxes`` (N,) and the reasons."""
    X2 = np.asarray(X, float)
    if X2.ndim != 2:
        raise check.wrong("X", "states of shape (N, 4)", X)
    X, b, t0a, horizon, policy, rtol, atol, parts, frame, inclusion = _args(
        X2, x_box, t0, horizon, input_policy, rtol, atol, partitions, frame, inclusion
    )
    _cert_arg(certificate)
    ok, t_in, boxes, why = _run(
        aircraft, child, certificate, X, b, horizon, policy, rtol, atol, parts, frame, inclusion
    )
    t_enter = np.where(ok, t0a + t_in, np.nan)
    return (ok, t_enter, boxes, why) if details else (ok, t_enter)


def _cert_arg(certificate) -> None:
    from .certificate import Certificate

    check.instance(certificate, "certificate", Certificate, "a Certificate (the child's proof certificate)")


def tube_hull(
    aircraft,
    child,
    x,
    x_box,
    *,
    horizon: float,
    rtol: float,
    atol: float,
    frame: str = "variational",
    inclusion: str = "jacobian",
):
    """The reachable tube of the child from the whole box ``[x − x_box, x + x_box]`` (one part),
    as its x-hull at the :data:`SAVES` saved times: ``ts`` (K,) s after the start, ``lo`` and
    ``hi`` (K, 4) (NaN once the solver failed; not validated, module docstring)."""
    X, b, _, horizon, _, rtol, atol, _, frame, inclusion = _args(
        x, x_box, 0.0, horizon, "ignore", rtol, atol, (1,), frame, inclusion
    )
    if X.shape[0] != 1:
        raise check.wrong("x", "one state [V, alpha, theta, q] (4 numbers)", x)
    fr = frame_for(aircraft, child, frame)
    ts = np.linspace(0.0, horizon, SAVES)
    xc, gens = _fly(
        aircraft, child, fr, X - b, X + b, ts, rtol, atol, inclusion, _cap(aircraft.params, b), False, frame
    )
    xr = np.abs(gens).sum(axis=3)
    return ts, xc[0] - xr[0], xc[0] + xr[0]


# --------------------------------------------------------------------------- refutation
def box_counterexamples(aircraft, child, X, x_box, *, input_policy: str):
    """Whether the box ``X ± x_box`` about each state (N, 4) holds a state the child's flight
    from which fails: its 16 corners are flown (the engine, :func:`~trustuav.certify.basin.fly_states`,
    60 s). Under ``check`` a corner fails when its commands leave the input limits (at the
    corner itself this is exact: the command is affine in the state, so the box's extreme
    commands are at its corners) or it does not converge; under ``ignore`` when it does not
    converge; under ``saturate`` nothing is flown (the flights here are unsaturated).

    A box with a failing corner cannot be certified under that policy, by any method: that is
    a refutation by a flight, the same kind of evidence as a switch whose own flight fails.
    A box without one is *not* shown to be safe (16 states are not the box).

    Returns ``refuted`` (N,) bool and one sentence per state (empty where not refuted)."""
    from .basin import T_FINAL, fly_states

    X = np.atleast_2d(np.asarray(X, float))
    b = np.asarray(x_box, float)
    policy = check.choice(input_policy, "input_policy", POLICIES)
    N = X.shape[0]
    if policy == "saturate" or N == 0 or not np.any(b > 0):
        return np.zeros(N, bool), [""] * N
    signs = np.stack(np.meshgrid(*[[-1.0, 1.0]] * 4, indexing="ij"), axis=-1).reshape(-1, 4)
    C = (X[:, None, :] + signs[None] * b).reshape(-1, 4)
    conv, within, _ = fly_states(aircraft, child, C)
    fail = ~conv if policy == "ignore" else ~(conv & within)
    fail = fail.reshape(N, 16)
    refuted = fail.any(axis=1)
    why = []
    for i in range(N):
        if not refuted[i]:
            why.append("")
            continue
        k = int(np.argmax(fail[i]))
        corner = ", ".join(f"{v:.6g}" for v in C[i * 16 + k])
        what = (
            "its commands left the input limits"
            if policy == "check" and conv[i * 16 + k] and not within[i * 16 + k]
            else f"it did not converge to x_a within {T_FINAL:g} s"
        )
        why.append(
            f"{int(fail[i].sum())} of the box's 16 corners fail: from [{corner}] {child.name}'s flight "
            f"(the engine, unsaturated) failed: {what}"
        )
    return refuted, why
