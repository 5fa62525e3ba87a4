"""The simulated basin: many states about x_a, each flown by the batched engine.

States are drawn uniformly in a fixed box about the auxiliary equilibrium x_a (half-widths
:data:`BOX`: V ± 5 m/s, α ± 0.25 rad, θ ± 0.5 rad, q ± 2 rad/s) and flown for ``t_final``
(60 s) under the controller, commands unsaturated. A state is **in the basin** when its
flight stays in the envelope and ends within ``tol`` of x_a and, under the input policy
``check``, its commands stay within their limits all along (decided at every stage of every
solver step: the flight integrates the commands' distance outside the limits, which stays
exactly 0 while they are within them). Under ``check`` the states are drawn uniformly in the
part of the box where the commands are within their limits at the start (a state outside it is
outside that basin by definition; :attr:`Basin.limits_fraction` is that part's share of the
box), so the check basin, a fraction of a percent of the box, is sampled densely.

A flight is cheap to stop: most states leave the envelope within a second or two. The flights
run in stages (to 0.3 s, 3 s, then ``t_final``), each stage only the flights still in the
envelope, so a batch is not held as long as its slowest member.

The result is cached under a key of everything that computes it
(:func:`trustuav.engine._cache.cache_key`).
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass
from functools import partial
from pathlib import Path

import numpy as np

from .. import _checks as check
from .._numerics import ShortRepr
from ..analysis.equilibria import auxiliary_equilibrium
from ..controllers.controller import Controller, controller_arg
from ..model.aircraft import Aircraft

__all__ = ["BOX", "STAGES", "Basin", "box_arg", "fly_states", "simulate_basin"]

BOX = (5.0, 0.25, 0.5, 2.0)
"""Half-widths of the box about x_a in which basins are sampled: V (m/s), α, θ (rad), q (rad/s)."""

STAGES = (0.3, 3.0)
"""Flights stop at these times and only those still in the envelope fly on."""

T_FINAL = 60.0
"""How long each state is flown, s."""

TOL = 1e-4
"""A flight converged when it ends within this distance of x_a (‖x − x_a‖₂, as a verified
switch's child)."""

RTOL, ATOL = 1e-8, 1e-10
"""The basin flights' tolerances."""


def box_arg(box) -> np.ndarray:
    """``box`` as 4 positive half-widths (``None``: :data:`BOX`)."""
    if box is None:
        return np.asarray(BOX, float)
    b = check.array(box, "box", (4,), what="4 half-widths [V, alpha, theta, q]")
    if not np.all(b > 0):
        raise check.wrong("box", "4 positive half-widths [V, alpha, theta, q]", box)
    return b


@dataclass(frozen=True, eq=False, repr=False)
class Basin(ShortRepr):
    """States sampled about x_a and whether each is in the basin (module docstring).

    Attributes
    ----------
    fcm : str
        The controller's name.
    center : ndarray, shape (4,)
        x_a.
    box : ndarray, shape (4,)
        Half-widths of the sampling box.
    input_policy : {"ignore", "check"}
    states : ndarray, shape (N, 4)
        The sampled states (uniform in the box; under ``check``, in the part of it where the
        commands are within their limits).
    inside : ndarray of bool, shape (N,)
        In the basin.
    limits_fraction : float
        The share of the box where the commands are within their limits (1 under ``ignore``).
    t_final, tol : float
    seed : int
    seconds : float
        Flight time (0 when read from the cache).
    """

    fcm: str
    center: np.ndarray
    box: np.ndarray
    input_policy: str
    states: np.ndarray
    inside: np.ndarray
    limits_fraction: float
    t_final: float
    tol: float
    seed: int
    seconds: float = 0.0

    @property
    def n(self) -> int:
        return int(self.states.shape[0])

    @property
    def fraction(self) -> float:
        """The basin's share of the box."""
        return float(np.mean(self.inside)) * self.limits_fraction

    def summary(self) -> dict:
        return {
            "fcm": self.fcm,
            "center": self.center.tolist(),
            "box": self.box.tolist(),
            "input_policy": self.input_policy,
            "samples": self.n,
            "in_basin": int(self.inside.sum()),
            "basin_box_fraction": self.fraction,
            "limits_fraction": self.limits_fraction,
            "t_final": self.t_final,
            "tol": self.tol,
            "seed": self.seed,
            "seconds": self.seconds,
        }


# --------------------------------------------------------------------------- the flights
def _kernels():
    from ..engine._config import jax_module

    jax_module()  # JAX configured before diffrax is imported
    import diffrax
    import jax.numpy as jnp

    from ..engine._aot import batch_map, kernel
    from ..engine._dynamics import control_law, dynamics, margins
    from ..engine._limits import input_violation

    def rhs(t, y, args):
        p, g = args
        x = y[:4]
        u = control_law(g, x)
        return jnp.concatenate([dynamics(p, x, u), jnp.sum(input_violation(u, p.u_lo, p.u_hi))[None]])

    def leave(t, y, args, **kwargs):
        p = args[0]
        inf = jnp.full(4, jnp.inf)
        m = jnp.min(margins(p, y[:4], -inf, inf))
        return jnp.where(jnp.all(jnp.isfinite(y)), m, -1.0)

    def one(p, g, y0, t0, t1, rtol, atol, *, max_steps):
        sol = diffrax.diffeqsolve(
            diffrax.ODETerm(rhs),
            diffrax.Tsit5(),
            t0,
            t1,
            None,
            y0,
            args=(p, g),
            saveat=diffrax.SaveAt(t1=True),
            stepsize_controller=diffrax.PIDController(rtol=rtol, atol=atol),
            event=diffrax.Event(leave),
            max_steps=max_steps,
            throw=False,
        )
        ok = sol.result == diffrax.RESULTS.successful
        return sol.ys[-1], ok

    def batch(p, g, y0, t0, t1, rtol, atol, *, max_steps=20_000):
        """Fly each ``y0`` (B, 5) = ``[x, ∫violation]`` from ``t0`` to ``t1`` (B,); returns the
        end (or stop) and whether it reached ``t1`` in the envelope."""
        return batch_map(partial(one, max_steps=max_steps), p, g, y0, t0, t1, rtol, atol)

    return kernel(batch, "certify_basin_batch", static=("max_steps",))


_BATCH = None


def _batch():
    global _BATCH
    if _BATCH is None:
        _BATCH = _kernels()
    return _BATCH


def fly_states(
    aircraft: Aircraft, controller: Controller, X0, t_final: float = T_FINAL, *, tol: float = TOL
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Fly each row of ``X0`` (N, 4) for ``t_final`` under ``controller`` (unsaturated), in
    stages (:data:`STAGES`). Returns ``(converged, within_limits, x_end)``: ended within
    ``tol`` of x_a in the envelope; and the commands never left their limits (at any stage of
    any solver step); and where each flight ended."""
    from ..engine._api import broadcast, run_chunked

    X0 = np.asarray(X0, float)
    N = X0.shape[0]
    xa = auxiliary_equilibrium(controller).state
    Y = np.concatenate([X0, np.zeros((N, 1))], axis=1)
    alive = np.ones(N, bool)
    t = 0.0
    for t1 in (*[s for s in STAGES if s < t_final], float(t_final)):
        idx = np.nonzero(alive)[0]
        if idx.size == 0:
            break
        B = idx.size
        full = lambda v, B=B: np.full(B, float(v))  # noqa: E731
        args = (
            broadcast(aircraft.params, B),
            broadcast(controller.gains, B),
            Y[idx],
            full(t),
            full(t1),
            full(RTOL),
            full(ATOL),
        )
        y, ok = run_chunked(_batch(), args, B)
        Y[idx] = y
        alive[idx] = np.asarray(ok, bool)
        t = t1
    dist = np.linalg.norm(Y[:, :4] - xa, axis=1)
    converged = alive & (dist < tol)
    u0 = controller._control(X0).reshape(N, -1)
    start_ok = ~(aircraft.input_violation(u0) > 0).any(axis=1)
    return converged, converged & (Y[:, 4] == 0) & start_ok, Y[:, :4]


# --------------------------------------------------------------------------- sampling
def _limits_ok(aircraft: Aircraft, controller: Controller, X) -> np.ndarray:
    u = controller._control(X).reshape(X.shape[0], -1)
    return ~(aircraft.input_violation(u) > 0).any(axis=1)


def sample_states(aircraft, controller, center, box, n, input_policy, seed) -> tuple[np.ndarray, float]:
    """``n`` states uniform in the box (under ``check``, in its part within the input limits:
    rejection) and that part's share of the box."""
    rng = np.random.default_rng(seed)
    if input_policy != "check":
        return center + (2.0 * rng.random((n, 4)) - 1.0) * box, 1.0
    out, drawn, kept = [], 0, 0
    while kept < n:
        m = max(4096, 2 * (n - kept))
        X = center + (2.0 * rng.random((m, 4)) - 1.0) * box
        ok = _limits_ok(aircraft, controller, X)
        drawn += m
        kept += int(ok.sum())
        out.append(X[ok])
        if drawn > 2000 * n and kept == 0:
            break
    X = np.concatenate(out)[:n] if out else np.empty((0, 4))
    return X, (kept / drawn if drawn else 0.0)


def _key(aircraft, controller, box, n, input_policy, seed, t_final, tol) -> str:
    from .._version import __version__
    from ..engine._cache import cache_key, module_files

    inputs = json.dumps(
        {
            "params": [np.asarray(a, float).tolist() for a in aircraft.params],
            "structure": type(aircraft.params).__name__,
            "gain": controller.gain.tolist(),
            "x_ref": controller.x_ref.tolist(),
            "u_ref": controller.u_ref.tolist(),
            "box": np.asarray(box).tolist(),
            "n": int(n),
            "policy": input_policy,
            "seed": int(seed),
            "t_final": float(t_final),
            "tol": float(tol),
            "rtol": RTOL,
            "atol": ATOL,
            "version": __version__,
        },
        sort_keys=True,
    )
    return cache_key(*module_files("trustuav.certify.basin"), extra=inputs)


def _store(key: str) -> Path | None:
    from ..engine._cache import section_dir

    d = section_dir("roa")
    return None if d is None else d / f"basin-{key}.npz"


def simulate_basin(
    aircraft: Aircraft,
    controller: Controller,
    *,
    samples: int = 100_000,
    input_policy: str = "check",
    box=None,
    seed: int = 0,
    t_final: float = T_FINAL,
    tol: float = TOL,
    cache: bool = True,
) -> Basin:
    """Sample and fly the basin of ``controller`` about its x_a (module docstring).

    Parameters
    ----------
    aircraft : Aircraft
    controller : Controller
    samples : int
        How many states to fly (the issue's goals use ≥ 100,000).
    input_policy : {"check", "ignore"}
        ``check``: the commands must stay within their limits too.
    box : array_like, shape (4,), optional
        Half-widths of the box about x_a (default :data:`BOX`).
    seed : int
        Seed of the uniform draws.
    t_final : float
        How long each state is flown, s.
    tol : float
        Convergence distance to x_a.
    cache : bool
        Read and write the cache directory (``trustuav cache info``: section ``roa``).
    """
    from .._io import atomic_path
    from ..errors import OutputError

    controller_arg(controller)
    check.choice(input_policy, "input_policy", ("check", "ignore"))
    n = check.integer(samples, "samples", lo=1, hi=10_000_000)
    seed = check.integer(seed, "seed", lo=0)
    t_final = check.positive(t_final, "t_final", " s")
    tol = check.positive(tol, "tol")
    box = box_arg(box)
    center = auxiliary_equilibrium(controller).state
    key = _key(aircraft, controller, box, n, input_policy, seed, t_final, tol)
    path = _store(key) if cache else None
    if path is not None and path.is_file():
        try:
            with np.load(path) as z:
                return Basin(
                    controller.name,
                    center,
                    box,
                    input_policy,
                    z["states"],
                    z["inside"].astype(bool),
                    float(z["limits_fraction"]),
                    t_final,
                    tol,
                    seed,
                    0.0,
                )
        except (OSError, ValueError, KeyError):
            pass
    t0 = time.perf_counter()
    X, frac = sample_states(aircraft, controller, center, box, n, input_policy, seed)
    conv, within, _ = fly_states(aircraft, controller, X, t_final, tol=tol)
    inside = within if input_policy == "check" else conv
    basin = Basin(
        controller.name,
        center,
        box,
        input_policy,
        X,
        inside,
        frac,
        t_final,
        tol,
        seed,
        time.perf_counter() - t0,
    )
    if path is not None:
        try:
            with atomic_path(path) as tmp:
                with open(tmp, "wb") as fh:
                    np.savez_compressed(fh, states=X, inside=inside, limits_fraction=frac)
        except OutputError:
            pass  # an unwritable cache only costs the flights next time
    return basin
