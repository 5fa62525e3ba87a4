"""JAX set up once for trustuav: float64, and a persistent compilation cache.

Every module that needs JAX imports it through :func:`jax_module`, so that ``import
trustuav`` and ``trustuav --help`` stay free of JAX (it is imported on first use).

The persistent cache keeps compiled XLA programs on disk, so a second process starts warm.
JAX's defaults keep only programs that took over a second to compile and are larger than a
threshold, which dropped every diffrax solve; trustuav keeps them all. The cache lives in
``$TRUSTUAV_CACHE_DIR`` when set (``off`` or an empty value disables it), otherwise in the
user's cache directory (``platformdirs.user_cache_dir("trustuav")/jax``: on Linux
``$XDG_CACHE_HOME/trustuav/jax``, else ``~/.cache/trustuav/jax``). The same directory keeps
trustuav's own entries (:mod:`trustuav.engine._cache`, ``trustuav cache info``).
Programs that contain host callbacks are never cached by JAX, so equinox's runtime checks are
set to report through NaNs (``EQX_ON_ERROR=nan``) unless the user chose otherwise.

XLA's CPU runtime runs a program as a sequence of small compiled kernels, a few tens of ns of
dispatch each, and a solver's ``while_loop`` body is a few dozen of them per step. XLA compiles
a *small* loop (by default under 1 KiB of buffer traffic) into one function instead; trustuav
raises that threshold (:data:`SMALL_LOOP_BYTES`, through ``XLA_FLAGS``) so that every solver
loop is compiled whole (docs/sweeps.md, "Measured costs", gives the gain). A threshold the user sets in
``XLA_FLAGS`` is left as it is; the flag takes effect only if trustuav sets it before JAX
starts its CPU backend.
"""

from __future__ import annotations

import os
from pathlib import Path

__all__ = ["SMALL_LOOP_BYTES", "cache_dir", "jax_module", "xla_flags"]

_READY = False

SMALL_LOOP_BYTES = 1 << 40
"""``xla_cpu_small_while_loop_byte_threshold``: every loop counts as small."""

_SMALL_LOOP = "xla_cpu_small_while_loop_byte_threshold"
_EXTRA = "--xla_backend_extra_options="


def xla_flags(flags: str) -> str:
    """``flags`` (an ``XLA_FLAGS`` value) with trustuav's small-loop threshold added to XLA's
    backend options, unless ``flags`` sets that threshold already."""
    if _SMALL_LOOP in flags:
        return flags
    option = f"{_SMALL_LOOP}={SMALL_LOOP_BYTES}"
    if _EXTRA in flags:  # one list of backend options: add ours to it
        return flags.replace(_EXTRA, f"{_EXTRA}{option},", 1)
    return f"{flags} {_EXTRA}{option}".strip()


def cache_dir() -> Path | None:
    """Where compiled programs are kept, or ``None`` when the cache is off."""
    env = os.environ.get("TRUSTUAV_CACHE_DIR")
    if env is not None:
        return None if env.strip().lower() in ("", "off", "0", "none") else Path(env).expanduser()
    import platformdirs  # $XDG_CACHE_HOME/trustuav (~/.cache/trustuav) on Linux

    return Path(platformdirs.user_cache_dir("trustuav", appauthor=False)) / "jax"


def jax_module():
    """Import JAX, configured for trustuav (idempotent); returns the ``jax`` module."""
    global _READY
    # equinox's runtime checks default to a host callback, and XLA programs with host
    # callbacks are never written to the persistent cache; with "nan" a failed check gives
    # NaNs, which every kernel here already reports as a non-finite state.
    os.environ.setdefault("EQX_ON_ERROR", "nan")
    if not _READY:
        os.environ["XLA_FLAGS"] = xla_flags(os.environ.get("XLA_FLAGS", ""))
    import jax

    if not _READY:
        jax.config.update("jax_enable_x64", True)
        d = cache_dir()
        if d is not None and not jax.config.jax_compilation_cache_dir:
            try:
                d.mkdir(parents=True, exist_ok=True)
                jax.config.update("jax_compilation_cache_dir", str(d))
                jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
                jax.config.update("jax_persistent_cache_min_entry_size_bytes", -1)
            except OSError:
                pass  # an unwritable cache directory only costs compile time
        _READY = True
    return jax
