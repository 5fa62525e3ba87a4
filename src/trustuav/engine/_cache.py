"""The cache directory's one key rule and its registry: what is kept there, and clearing it.

Every entry trustuav keeps on disk is stored under a key made by :func:`cache_key`: the
versions of the numerical stack (:data:`PACKAGES`, :func:`versions`) and a digest of the
source files of the code that computed the entry, so an upgrade or an edit of that code
gives a new key and the old entry is never read again. :func:`module_files` finds those
files for a module: the module and every trustuav module it imports, transitively (function
level imports included; importing a package counts all of its modules, since trustuav's
packages load their modules lazily).

The directory (:func:`~trustuav.engine._config.cache_dir`) holds four sections
(:data:`SECTIONS`): JAX's persistent compilation cache (its files at the top), the exported
kernels (``aot/``), ``trustuav reproduce``'s trust matrices (``results/``) and its trust map
(``sweeps/``). :func:`info` lists them, :func:`clear` empties them. Nothing here imports JAX.
"""

from __future__ import annotations

import ast
import hashlib
import json
import shutil
import tempfile
from functools import cache, lru_cache
from pathlib import Path

from ._config import cache_dir

__all__ = ["PACKAGES", "SECTIONS", "cache_key", "clear", "info", "module_files", "section_dir", "versions"]

PACKAGES = ("jax", "jaxlib", "diffrax", "equinox", "optimistix", "numpy", "scipy")
"""The packages whose versions are part of every cache key."""

SECTIONS = {
    "jax": "JAX's persistent compilation cache (compiled XLA programs)",
    "aot": "exported kernels (jax.export): loaded instead of traced",
    "results": "trustuav reproduce: trust matrices",
    "sweeps": "trustuav reproduce: the shipped trust map",
    "roa": "trustuav roa: simulated basins and region-of-attraction certificates",
}
"""The sections of the cache directory, by name."""

_JAX_SUFFIXES = ("-cache", "-atime")
_JAX_LOCK = ".lockfile"


@cache
def versions() -> dict[str, str]:
    """The installed version of each of :data:`PACKAGES` (``"none"`` where one is missing)."""
    from importlib.metadata import PackageNotFoundError, version

    out = {}
    for name in PACKAGES:
        try:
            out[name] = version(name)
        except PackageNotFoundError:
            out[name] = "none"
    return out


@cache
def _file_digest(path: str) -> str:
    """A file's digest, read once per process: the code a process runs is the code it
    imported, so an edit made while it runs must not move its entries to the new key."""
    try:
        return hashlib.sha256(Path(path).read_bytes()).hexdigest()
    except OSError:
        return "unknown"


def _digest(source) -> str:
    """The digest of one source: a file path, or a module (its file)."""
    path = getattr(source, "__file__", source)
    return "unknown" if path is None else _file_digest(str(Path(path).resolve()))


def cache_key(*sources, extra: str = "", length: int = 32) -> str:
    """The key of a cache entry: :func:`versions`, the content of ``sources`` (the files, or
    modules, of the code that computes the entry; order matters) and ``extra`` (the entry's
    own inputs), hashed; ``length`` hex digits."""
    h = hashlib.sha256(json.dumps(versions(), sort_keys=True).encode())
    for s in sources:
        h.update(b"\0" + _digest(s).encode())
    h.update(b"\0\0" + extra.encode())
    return h.hexdigest()[:length]


_PACKAGE_ROOT = Path(__file__).resolve().parents[1]  # src/trustuav


def _path_of(module: str) -> Path | None:
    """The source of a trustuav module: its file, or a package's ``__init__.py``."""
    parts = module.split(".")
    if parts[0] != "trustuav":
        return None
    p = _PACKAGE_ROOT.joinpath(*parts[1:])
    if p.is_dir() and (p / "__init__.py").is_file():
        return p / "__init__.py"
    f = p.with_suffix(".py")
    return f if f.is_file() else None


def _name_of(path: Path) -> str:
    parts = list(path.relative_to(_PACKAGE_ROOT.parent).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _imports(path: Path) -> set[str]:
    """The trustuav modules that ``path`` imports, at any level; a package counts as all of its
    modules."""
    me = _name_of(path)
    package = me if path.name == "__init__.py" else me.rpartition(".")[0]
    found: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[: len(package.split(".")) - node.level + 1]
                mod = ".".join(base + ([node.module] if node.module else []))
            else:
                mod = node.module or ""
            if mod.split(".")[0] != "trustuav":
                continue
            for alias in node.names:
                sub = f"{mod}.{alias.name}"
                found.add(sub if _path_of(sub) is not None else mod)
        elif isinstance(node, ast.Import):
            found.update(a.name for a in node.names if a.name.split(".")[0] == "trustuav")
    out: set[str] = set()
    for m in found:
        p = _path_of(m)
        if p is None:
            continue
        out.add(m)
        if p.name == "__init__.py":
            out.update(_name_of(f) for f in p.parent.rglob("*.py"))
    return out


@lru_cache(maxsize=64)
def _closure(modules: tuple[str, ...]) -> tuple[Path, ...]:
    seen: set[str] = set()
    todo = list(modules)
    while todo:
        m = todo.pop()
        if m in seen:
            continue
        seen.add(m)
        p = _path_of(m)
        if p is None:
            raise ValueError(f"{m!r} is not a trustuav module")
        if p.name == "__init__.py":
            todo.extend(_name_of(f) for f in p.parent.rglob("*.py"))
        todo.extend(_imports(p))
    return tuple(sorted({_path_of(m) for m in seen}))


def module_files(*modules: str) -> tuple[Path, ...]:
    """The source files of these trustuav modules (dotted names) and of every trustuav module
    they import, transitively, sorted: the code an entry computed by them depends on."""
    return _closure(tuple(sorted(modules)))


# --------------------------------------------------------------------------- the registry
def section_dir(name: str) -> Path | None:
    """Where section ``name`` of :data:`SECTIONS` is kept (None when the cache is off; the trust
    map of ``trustuav reproduce`` then goes to the temporary directory)."""
    if name not in SECTIONS:
        raise ValueError(f"unknown cache section {name!r}; one of {', '.join(SECTIONS)}")
    d = cache_dir()
    if name == "jax":
        return d
    if name == "sweeps" and d is None:
        return Path(tempfile.gettempdir()) / "trustuav" / "sweeps"
    return None if d is None else d / name


def _files(name: str) -> list[Path]:
    d = section_dir(name)
    if d is None or not d.is_dir():
        return []
    if name == "jax":  # JAX's files sit at the top of the directory, beside the other sections
        return [
            p for p in d.iterdir() if p.is_file() and (p.name.endswith(_JAX_SUFFIXES) or p.name == _JAX_LOCK)
        ]
    return [p for p in d.rglob("*") if p.is_file()]


def _size(p: Path) -> int:
    try:
        return p.stat().st_size
    except OSError:  # removed meanwhile
        return 0


def info() -> dict:
    """What the cache directory holds: per section its path, file count and bytes (the kernels
    by name in ``aot``), and the versions that the keys hold."""
    sections = {}
    for name, what in SECTIONS.items():
        files = _files(name)
        d = section_dir(name)
        entry = {
            "description": what,
            "path": None if d is None else str(d),
            "files": len(files),
            "bytes": sum(map(_size, files)),
        }
        if name == "aot":
            kernels: dict[str, int] = {}
            for f in files:
                if f.suffix == ".exported":
                    k = f.stem.rpartition("-")[0] or f.stem
                    kernels[k] = kernels.get(k, 0) + 1
            entry["kernels"] = dict(sorted(kernels.items()))
        sections[name] = entry
    d = cache_dir()
    return {
        "dir": None if d is None else str(d),
        "enabled": d is not None,
        "versions": versions(),
        "sections": sections,
        "files": sum(s["files"] for s in sections.values()),
        "bytes": sum(s["bytes"] for s in sections.values()),
    }


def clear() -> dict:
    """Remove every entry of every section; returns the files and bytes removed per section.
    Only trustuav's own sections and JAX's cache files are touched, nothing else in the
    directory. A process running meanwhile re-creates what it needs."""
    removed = {}
    for name in SECTIONS:
        files = _files(name)
        size = sum(map(_size, files))
        if name == "jax":
            for f in files:
                f.unlink(missing_ok=True)
        else:
            d = section_dir(name)
            if d is not None and d.is_dir():
                shutil.rmtree(d, ignore_errors=True)
        removed[name] = {"files": len(files), "bytes": size}
    d = cache_dir()
    return {
        "dir": None if d is None else str(d),
        "removed": removed,
        "files": sum(r["files"] for r in removed.values()),
        "bytes": sum(r["bytes"] for r in removed.values()),
    }
