"""Host-side helpers around the kernel: batching, fixed output capacities, and the batched
switch flight :func:`fly_switches`."""

from __future__ import annotations

import os
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from ..options import CHECK_SOLVER
from ._config import jax_module

jax = jax_module()

from ._kernel import Evaluation, eigenvalues_batch, evaluate_batch, sigma_batch  # noqa: E402
from ._verify import switch_states_batch  # noqa: E402

__all__ = [
    "SwitchResult",
    "broadcast",
    "capacity",
    "chunk_size",
    "eigenvalues_blocks",
    "evaluate_blocks",
    "fly_switches",
    "run_chunked",
    "sigma_blocks",
    "stack",
    "threads",
]

MIN_CAPACITY = 4096
"""Output grids are padded to this many samples (or the next power of two above), so that
every everyday flight (up to 40 s at 0.01 s) runs one compiled program: a new horizon is new
data, not a new program. (The padding is not free: the solver saves every padded sample at
the end time (docs/sweeps.md, *Measured costs*); a smaller minimum made a 3 s segment
cheaper but compiled again for a longer horizon.)"""


BLOCK = 512
"""Monitoring terms are evaluated in blocks of this many states: one compiled program for any
number of samples, and a cost proportional to the samples actually asked for."""


def capacity(n: int) -> int:
    """The padded length of an output grid of ``n`` samples."""
    return max(MIN_CAPACITY, 1 << (int(n) - 1).bit_length())


def _repeated(a, n: int) -> np.ndarray:
    """A read-only view of ``a`` repeated ``n`` times along a new leading axis: what
    ``np.broadcast_to`` gives, at a fifth of its cost (it matters on a batch of one)."""
    a = np.asarray(a, dtype=float)
    if not a.flags.c_contiguous:
        a = a.copy()
    view = np.ndarray((n, *a.shape), a.dtype, a, 0, (0, *a.strides))
    view.flags.writeable = False
    return view


def broadcast(tree, n: int):
    """Give every leaf of ``tree`` a leading batch axis of length ``n`` (no copy)."""
    if n == 1:
        return _batch_of_one(tree)
    return jax.tree.map(lambda a: _repeated(a, n), tree)


_ONE: dict = {}
"""``id(tree) -> (tree, batch of one)`` for the pytrees of float64 arrays that an aircraft and
a controller keep (``Aircraft.params``, ``Controller.gains``): a single flight gave a fifth of
its host time to adding their batch axes. The batch is views of the tree's own arrays, so it
cannot go stale, and the tree is held, so its id is not reused."""


def _batch_of_one(tree):
    hit = _ONE.get(id(tree))
    if hit is not None and hit[0] is tree:
        return hit[1]
    leaves, treedef = jax.tree.flatten(tree)
    arrays = [np.asarray(a, float) for a in leaves]
    out = jax.tree.unflatten(treedef, [a[None] for a in arrays])
    if all(a is b for a, b in zip(arrays, leaves)):  # views only
        if len(_ONE) >= 256:
            _ONE.clear()
        _ONE[id(tree)] = (tree, out)
    return out


def stack(trees):
    """Stack a sequence of equally shaped pytrees along a new leading batch axis."""
    return jax.tree.map(lambda *a: np.stack([np.asarray(v, float) for v in a]), *trees)


CHUNK_SIZES = (1, 32, 512)
"""Batches run in chunks of one of these sizes (the last chunk padded): three compiled
shapes serve every batch size. (A vmapped chunk of 4 costs as much as four unbatched ones,
so it is not among them.)"""

CHUNK_COST = {1: 0.51, 32: 5.35, 512: 72.6}
"""Wall time of one chunk of each size, ms, measured warm on the paper's switch (G3 → G1 at
3 s, 10 s horizon, rtol 1e-8) on one core (``TRUSTUAV_THREADS=1``), host work included: a chunk
of one runs unbatched (see :func:`~trustuav.engine._aot.batch_map`); batching pays from 32
members up. Measured 2026-12-15 (commit ad06f0f); the sizes' ratios, not the milliseconds,
are what :func:`chunk_size` uses."""


def chunk_size(B: int, n_threads: int | None = None) -> int:
    """The chunk size that finishes a batch of ``B`` soonest on ``n_threads`` threads,
    by :data:`CHUNK_COST`: on two threads, for example, 4 members run as four unbatched chunks,
    128 as four chunks of 32, and 1000 as two chunks of 512."""
    n = n_threads or threads()

    def wall(c: int) -> float:
        chunks = -(-B // c)
        return -(-chunks // n) * CHUNK_COST[c]  # rounds of n chunks at a time

    return min(CHUNK_SIZES, key=lambda c: (wall(c), -c))


def threads() -> int:
    """Chunks run on this many threads (``$TRUSTUAV_THREADS``, default: the CPU count); XLA
    runs one chunk on one core, and JAX releases the GIL while it runs."""
    try:
        return max(1, int(os.environ.get("TRUSTUAV_THREADS", "")))
    except ValueError:
        return _cpus()


@lru_cache(maxsize=1)
def _cpus() -> int:
    return os.cpu_count() or 1


@lru_cache(maxsize=4)
def _pool(n: int) -> ThreadPoolExecutor:
    return ThreadPoolExecutor(max_workers=n, thread_name_prefix="trustuav-chunk")


def _map(fn, items) -> list:
    """``[fn(i) for i in items]``, on the thread pool when there is more than one item."""
    items = list(items)
    n = min(threads(), len(items))
    return list(_pool(n).map(fn, items)) if n > 1 else [fn(i) for i in items]


def run_chunked(fn, args: tuple, B: int, *, flights: bool = True, **static):
    """``fn(*args, **static)`` over a batch of ``B`` members, in fixed-size chunks on a thread
    pool; every leaf of ``args`` has leading axis ``B``. Returns ``fn``'s output pytree as numpy
    arrays with leading axis ``B``.

    ``flights``: ``fn`` flies (chunks sized by :func:`chunk_size`); otherwise it is a cheap
    loop-free kernel, run in the smallest chunk that holds the batch (at most 512)."""
    size = chunk_size(B) if flights else next((c for c in CHUNK_SIZES if c >= B), CHUNK_SIZES[-1])
    starts = range(0, B, size)
    if B == size:  # one chunk, exactly full: no gathering, no concatenation
        return jax.tree.map(np.asarray, fn(*args, **static))

    def piece(i0: int):
        if i0 + size <= B:  # a whole chunk: views, no copy
            part = jax.tree.map(lambda a: a[i0 : i0 + size], args)
        else:  # the last chunk repeats its last row
            idx = np.minimum(np.arange(i0, i0 + size), B - 1)
            part = jax.tree.map(lambda a: np.asarray(a)[idx], args)
        return jax.tree.map(np.asarray, fn(*part, **static))

    parts = _map(piece, starts)
    return jax.tree.map(lambda *a: np.concatenate(a)[:B], *parts)


def _by_blocks(fn, rows: np.ndarray):
    """``fn`` over ``rows`` (N, ...) in blocks of :data:`BLOCK` rows (the last padded with its
    last row), the blocks on the thread pool; ``fn``'s output pytree concatenated, N rows."""
    n = rows.shape[0]
    nb = -(-n // BLOCK)
    pad = np.empty((nb * BLOCK, *rows.shape[1:]))
    pad[:n], pad[n:] = rows, rows[-1]
    outs = _map(lambda i: jax.tree.map(np.asarray, fn(pad[i * BLOCK : (i + 1) * BLOCK])), range(nb))
    return jax.tree.map(lambda *a: np.concatenate(a)[:n], *outs)


def evaluate_blocks(params, gains, X, *, sigma: bool = True) -> Evaluation:
    """The monitoring terms (:class:`~trustuav.engine._kernel.Evaluation`) at each row of
    ``X`` (N, 4), as numpy arrays with a leading axis N; ``sigma_max`` is ``None`` with
    ``sigma=False`` (take it from the Jacobians with :func:`sigma_blocks`). The kernel makes no
    LAPACK call, so its blocks run side by side."""
    p1, g1 = broadcast(params, 1), broadcast(gains, 1)

    def one(blk):
        ev = evaluate_batch(p1, g1, blk[None], sigma=sigma)
        return jax.tree.map(lambda a: np.asarray(a)[0], ev)

    return _by_blocks(one, np.asarray(X, float))


def sigma_blocks(E) -> np.ndarray:
    """σmax of each matrix of ``E`` (N, 4, 4), in blocks of :data:`BLOCK` on the thread pool."""
    E = np.asarray(E, float)
    if E.shape[0] == 0:
        return np.empty(0)
    return _by_blocks(sigma_batch, E)


def eigenvalues_blocks(J) -> np.ndarray:
    """Eigenvalues of each matrix of ``J`` (N, 4, 4), shape (N, 4) complex: blocks of
    :data:`BLOCK` matrices, one LAPACK call per matrix, the blocks on the thread pool."""
    J = np.asarray(J, float)
    if J.shape[0] == 0:
        return np.empty((0, J.shape[-1]), complex)
    return _by_blocks(eigenvalues_batch, J)


@dataclass(frozen=True, eq=False)
class SwitchResult:
    """A batch of switch flights, parent from x0 to t_d, then the child to t_d + horizon.

    Attributes
    ----------
    x_dp : ndarray, shape (B, 4)
        The switch states x_p(t_d).
    x_final : ndarray, shape (B, 4)
        The states at the end (or where the flight stopped).
    position_final : ndarray, shape (B, 2)
        ``[X, h]`` there, m.
    status : ndarray of int, shape (B,)
        :class:`~trustuav.engine.Status` codes; ``NOT_STARTED`` when the parent stopped
        before t_d.
    """

    x_dp: np.ndarray
    x_final: np.ndarray
    position_final: np.ndarray
    status: np.ndarray


def fly_switches(
    aircraft,
    parent,
    child,
    x0,
    t_d,
    horizon,
    *,
    rtol: float = 1e-8,
    atol: float = 1e-10,
    saturate: bool = False,
    solver: str = CHECK_SOLVER.solver,
    max_steps: int = CHECK_SOLVER.max_steps,
) -> SwitchResult:
    """Fly a batch of switches parent → child, states only (the cheapest batched flight).

    Parameters
    ----------
    aircraft : Aircraft
    parent, child : Controller
    x0 : array_like, shape (B, 4) or (4,)
    t_d : float or array_like, shape (B,)
        Decision times, s (> 0).
    horizon : float or array_like, shape (B,)
        How long the child flies after t_d, s.
    rtol, atol : float
    saturate : bool
    solver : {"tsit5", "dopri5", "dopri8"}
    max_steps : int
        Step budget per segment.
    """
    X0 = np.atleast_2d(np.asarray(x0, float))
    B = X0.shape[0]
    full = lambda v: np.full(B, float(v))  # noqa: E731
    t_d = np.asarray(t_d, float)
    t_d = full(t_d) if t_d.ndim == 0 else np.broadcast_to(t_d, (B,))
    horizon = np.asarray(horizon, float)
    t_end = t_d + (horizon if horizon.ndim == 0 else np.broadcast_to(horizon, (B,)))
    args = (
        broadcast(aircraft.params, B),
        broadcast(parent.gains, B),
        broadcast(child.gains, B),
        X0,
        t_d,
        t_end,
        full(rtol),
        full(atol),
        np.full((B, 4), -np.inf),
        np.full((B, 4), np.inf),
        full(saturate),
    )
    y_dp, y_end, status = run_chunked(switch_states_batch, args, B, solver=solver, max_steps=int(max_steps))
    return SwitchResult(y_dp[:, :4], y_end[:, :4], y_end[:, 4:], status)
