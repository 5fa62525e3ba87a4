"""Ahead-of-time kernels: trace once per machine, not once per process.

JAX's persistent cache skips XLA compilation in a second process, but not tracing, and
tracing a diffrax solve takes seconds. :func:`kernel` wraps a kernel so that, per argument
shapes and static options, its traced program is exported (``jax.export``) to the cache
directory and deserialised by later processes, which then only load the compiled program.
The key (:func:`trustuav.engine._cache.cache_key`) holds the versions of the numerical stack
and the source of the engine and of the kernel's own module, so an edit or an upgrade
re-traces. Without a cache directory the kernel runs as plain ``jit``; where export fails too,
after one warning per kernel name (:class:`CacheWarning`).
"""

from __future__ import annotations

import inspect
import math
import os
import threading
import warnings
from pathlib import Path

import numpy as np

from .._io import atomic_path
from ..errors import OutputError
from ._cache import cache_key, module_files
from ._config import cache_dir, jax_module

jax = jax_module()

__all__ = ["CacheWarning", "batch_map", "kernel", "register_export_types"]

_SOURCE_PATHS = tuple(module_files("trustuav.engine"))
"""Every engine module and what it imports (found from the imports, not listed by hand)."""


def _platform() -> tuple:
    """What else shapes an exported program: the backend it was lowered for, and equinox's error
    mode, which changes the traced program (XLA's flags act after it, when it is compiled)."""
    return (jax.default_backend(), os.environ.get("EQX_ON_ERROR", ""))


class CacheWarning(UserWarning):
    """A kernel could not be exported to (or loaded from) the cache directory: it runs, as plain
    ``jit``, but every process traces it again."""


_WARNED: set[str] = set()


def _warn_export(name: str, e: BaseException) -> None:
    """One warning per kernel name and process."""
    if name in _WARNED:
        return
    _WARNED.add(name)
    msg = " ".join(f"{type(e).__name__}: {e}".split())
    if len(msg) > 300:
        msg = msg[:297] + "..."
    warnings.warn(
        f"kernel {name!r} could not be exported to the cache ({msg}); it runs as plain jit, "
        "traced again in every process",
        CacheWarning,
        stacklevel=2,
    )


_REGISTERED: set = set()


def register_export_types(*types) -> None:
    """Let ``jax.export`` serialise these NamedTuple pytree types (arguments and results)."""
    for t in types:
        if t not in _REGISTERED:
            jax.export.register_namedtuple_serialization(t, serialized_name=f"trustuav.{t.__qualname__}")
            _REGISTERED.add(t)


from ._aerosonde import AerosondeParams  # noqa: E402
from ._dynamics import AircraftParams, Gains  # noqa: E402

register_export_types(AircraftParams, AerosondeParams, Gains)


def batch_map(one, *args, sequential: bool = False):
    """``jax.vmap(one)(*args)`` over the leading axis of every leaf; a batch of one runs
    ``one`` unbatched instead, and so does each member with ``sequential`` (``lax.map``, one
    after the other in one program). Under ``vmap`` a solver's ``while_loop`` and ``cond`` turn
    into selects that evaluate both branches at every step, so a vmapped batch of one costs
    about twice the unbatched flight, and a vmapped batch of a few flights of unequal length
    runs every member as long as the longest. The choice is made at trace time."""
    if jax.tree.leaves(args)[0].shape[0] == 1:
        out = one(*jax.tree.map(lambda a: a[0], args))
        return jax.tree.map(lambda a: a[None], out)
    if sequential:
        return jax.lax.map(lambda a: one(*a), args)
    return jax.vmap(one)(*args)


def _signature(a) -> tuple:
    """Shape and dtype of one argument leaf, cheaply (arrays carry both; scalars are typed)."""
    try:
        return (a.shape, a.dtype)
    except AttributeError:
        return ((), np.result_type(a))


PACK_MAX = 4096
"""Numpy argument leaves of up to this many elements travel packed (:class:`_Packing`)."""


class _Packing:
    """How a kernel's argument leaves travel: the small numpy ones raveled into one array per
    dtype, the rest (large arrays, arrays already on the device) as they are.

    A call moves each argument to the device separately, at several µs a leaf; an aircraft,
    two controllers and a flight's settings are about 40 leaves, so a single flight spent more
    time moving its arguments than flying. Packed, they are one or two transfers, and the
    program unpacks them (static slices, which XLA folds away)."""

    def __init__(self, signatures, packed):
        self.signatures = signatures
        groups: dict = {}
        for i, ((_, dt), p) in enumerate(zip(signatures, packed)):
            if p:
                groups.setdefault(np.dtype(dt).str, []).append(i)
        self.groups = sorted(groups.items())
        self.loose = [i for i, p in enumerate(packed) if not p]

    def pack(self, leaves) -> tuple:
        packs = tuple(
            np.concatenate([leaves[i] for i in idx], axis=None, dtype=dt) for dt, idx in self.groups
        )
        return packs, tuple(leaves[i] for i in self.loose)

    def unpack(self, packs, loose) -> list:
        out = [None] * len(self.signatures)
        for (_, idx), flat in zip(self.groups, packs):
            at = 0
            for i in idx:
                shape = self.signatures[i][0]
                size = math.prod(shape)
                out[i] = flat[at : at + size].reshape(shape)
                at += size
        for i, a in zip(self.loose, loose):
            out[i] = a
        return out

    def structs(self):
        packs = tuple(
            jax.ShapeDtypeStruct((sum(math.prod(self.signatures[i][0]) for i in idx),), dt)
            for dt, idx in self.groups
        )
        return packs, tuple(jax.ShapeDtypeStruct(*self.signatures[i]) for i in self.loose)


def kernel(fn, name: str, static: tuple[str, ...] = ()):
    """Wrap ``fn`` (a pure function of arrays and pytrees; ``static`` names keyword options
    that select a program) into a jitted kernel that is traced at most once per machine.

    The cached program is keyed (:func:`~trustuav.engine._cache.cache_key`) by the versions of
    the numerical stack, the engine's source and the source file that defines ``fn``, so a
    kernel written outside the engine (synthesis, supervisor) is re-traced when its own module
    changes too. Small numpy arguments travel packed (:class:`_Packing`)."""
    programs: dict = {}
    try:
        origin = inspect.getfile(inspect.unwrap(fn))
    except (TypeError, OSError):
        origin = None

    lock = threading.Lock()

    def call(*args, **options):
        leaves, tree = jax.tree.flatten(args)
        sig = tuple(map(_signature, leaves))
        packed = tuple(type(a) in _HOST and math.prod(s[0]) <= PACK_MAX for a, s in zip(leaves, sig))
        key = (tuple(sorted(options.items())), tree, sig, packed)
        prog = programs.get(key)
        if prog is None:
            with lock:  # one thread builds a program; the others wait for it
                prog = programs.get(key)
                if prog is None:
                    prog = programs[key] = _program(fn, name, key, options, origin)
        return prog(leaves)

    def stored() -> list:
        """The cache files of the programs this process has built or loaded (the next process
        loads these instead of tracing)."""
        paths = (_stored_path(name, k, origin) for k in list(programs))
        return [p for p in paths if p is not None and p.is_file()]

    call.stored = stored
    call.__name__ = call.__qualname__ = name
    call.__doc__ = fn.__doc__
    call.__wrapped__ = fn
    return call


_HOST = (np.ndarray, float, int, bool, np.float64, np.int64, np.bool_)
"""Argument types that live on the host (anything else, a jax array for one, is not packed)."""


_LAPACK = threading.Lock()


def _serialised(prog):
    """``prog`` run to completion under one process-wide lock.

    JAX's batched LAPACK kernels (``eigvals``, ``svd``) split their batch over XLA's intra-op
    thread pool and wait for the pieces. Two such programs running at once (chunks on a thread
    pool) can leave every pool thread waiting inside one of them, with the pieces never run: a
    deadlock, met on this 2-core machine with jax 0.10. So a program with a batched LAPACK call
    runs alone; the engine's own kernels make none (:mod:`trustuav.engine._linalg`) and run
    side by side."""

    def run(*a):
        with _LAPACK:
            return jax.block_until_ready(prog(*a))

    return run


def _batched_lapack(text: str) -> bool:
    """Whether a program's text has a LAPACK call over a batch (more than one matrix per call;
    :func:`trustuav.engine._linalg.eigvals` keeps its calls to one matrix)."""
    calls = [line for line in text.splitlines() if "lapack_" in line]
    return any('num_batch_dims = "0"' not in line for line in calls)


def _stored_path(name: str, key, origin: str) -> Path | None:
    """Where the traced program for ``key`` is kept (None when the cache is off)."""
    d = cache_dir()
    if d is None or not hasattr(jax, "export"):
        return None
    options_, tree, sig, packed = key
    leaves = tuple((tuple(shape), np.dtype(dt).str) for shape, dt in sig)
    ident = repr((name, options_, str(tree), leaves, packed, _platform()))
    if "_nocache" in ident:  # a user's structure without a source file (typed at a prompt)
        return None
    sources = (*_SOURCE_PATHS, origin) if origin is not None else _SOURCE_PATHS
    return d / "aot" / f"{name}-{cache_key(*sources, extra=ident)}.exported"


def _program(fn, name, key, options, origin):
    """The program for one key, from the cache directory when it is there, serialised when
    it calls LAPACK (:func:`_serialised`); it takes the argument leaves, packs them
    (:class:`_Packing`) and returns ``fn``'s output pytree."""
    _, tree, sig, packed = key
    layout = _Packing(sig, packed)

    def flat(packs, loose):
        return fn(*jax.tree.unflatten(tree, layout.unpack(packs, loose)), **options)

    structs = layout.structs()

    def wrap(prog, text=None):
        text = prog.lower(*structs).as_text() if text is None else text
        run = _serialised(prog) if _batched_lapack(text) else prog
        return lambda leaves: run(*layout.pack(leaves))

    path = _stored_path(name, key, origin)
    if path is None:
        return wrap(jax.jit(flat))
    exported = None
    if path.is_file():
        try:
            exported = jax.export.deserialize(bytearray(path.read_bytes()))
        except Exception:  # a truncated or foreign file: export again, over it
            exported = None
    if exported is None:
        # jax.export raises whatever tracing or lowering raises (ValueError, TypeError,
        # NotImplementedError, JAX's own errors): no narrower class covers them.
        try:
            exported = jax.export.export(jax.jit(flat))(*structs)
            blob = exported.serialize()
        except Exception as e:
            _warn_export(name, e)
            return wrap(jax.jit(flat))
        try:
            with atomic_path(path) as tmp:
                tmp.write_bytes(blob)
        except OutputError:
            pass  # an unwritable cache directory only costs tracing in the next process
    return wrap(jax.jit(exported.call), exported.mlir_module())
