"""Files in and out: data files read with clear errors, output files checked before any work
and written atomically (a temporary file in the same folder, then ``os.replace``), so that a
failed write never leaves a half-written file or destroys the one that was there.

:func:`check_output`
    whether a path can take an output file; call it before the computation.
:func:`atomic_path`
    a context manager that yields a temporary path next to the target and moves it into
    place when the block succeeds (for writers that want a path: matplotlib, csv).
:func:`atomic_write_text`
    check, then write a string atomically.
:func:`read_data_file`
    the UTF-8 text of a small data file, or an error saying what the path is instead.
:func:`staging_dir`, :func:`publish_dir`, :func:`recover_dir`
    an output folder built beside its place and moved in as a unit (``reproduce``, ``mission``);
    what a killed run left is put back or removed by the next run.
:func:`remove_stale`
    the temporary files and staging folders of runs that were killed (their process is gone).
"""

from __future__ import annotations

import contextlib
import errno
import os
import re
import shutil
import stat
import sys
import tempfile
from collections.abc import Iterator, Sequence
from pathlib import Path

from ._spelling import fix, name

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib
from .errors import OutputError, TrustUAVError

__all__ = [
    "MAX_DATA_FILE_BYTES",
    "PLOT_SUFFIXES",
    "atomic_path",
    "atomic_write_text",
    "check_output",
    "check_output_dir",
    "publish_dir",
    "read_data_file",
    "read_toml",
    "recover_dir",
    "remove_stale",
    "staging_dir",
]

MAX_DATA_FILE_BYTES = 1 << 20
"""A data file (aircraft, controllers) is at most 1 MiB; the shipped ones are about 1 kB."""

PLOT_SUFFIXES = (".png", ".pdf", ".svg", ".svgz", ".jpg", ".jpeg", ".eps", ".ps", ".tif", ".tiff", ".webp")
"""Suffixes matplotlib writes without extra software; the suffix picks the format."""


def _what(mode: int) -> str:
    if stat.S_ISDIR(mode):
        return "a directory"
    if stat.S_ISCHR(mode):
        return "a character device"
    if stat.S_ISBLK(mode):
        return "a block device"
    if stat.S_ISFIFO(mode):
        return "a named pipe"
    if stat.S_ISSOCK(mode):
        return "a socket"
    return "not a regular file"


def _unnameable(path) -> str | None:
    """Why ``path`` cannot name a file at all (a NUL, or a character the file system's
    encoding has no bytes for, such as a lone surrogate), or ``None``."""
    text = str(path)
    if "\x00" in text:
        return "has a NUL character in its name"
    try:
        os.fsencode(text)
    except UnicodeEncodeError as e:
        return f"has a character ({text[e.start]!r}) the file system cannot encode in its name"
    return None


def _strerror(e: OSError) -> str:
    return e.strerror or str(e)


def _file_ancestor(p: Path) -> Path | None:
    """The nearest ancestor of ``p`` that exists and is not a directory, if any."""
    for a in p.parents:
        try:
            if a.exists():
                return None if a.is_dir() else a
        except OSError:
            return None
    return None


# --------------------------------------------------------------------------- reading
def read_data_file(path, kind: str, error: type[TrustUAVError], hint: str) -> str:
    """The text of the data file ``path``.

    Parameters
    ----------
    path : str or Path
    kind : str
        What the file is, for messages (``"aircraft file"``).
    error : type
        The :class:`TrustUAVError` subclass to raise.
    hint : str
        What the caller should pass instead, appended to a "not a file" message.
    """
    bad = _unnameable(path)
    if bad:
        raise error(f"{kind} {str(path)!r} {bad}; {hint}")
    p = Path(path)
    try:
        st = p.stat()
    except FileNotFoundError:
        raise error(f"{kind} {p} does not exist; {hint}") from None
    except NotADirectoryError:
        a = _file_ancestor(p)
        under = f": {a} is a file, not a folder" if a else ""
        raise error(f"{kind} {p} does not exist{under}; {hint}") from None
    except OSError as e:
        raise error(f"cannot read {kind} {p}: {_strerror(e)}") from None
    if stat.S_ISDIR(st.st_mode):
        raise error(f"{kind} {p} is a directory, not a file; {hint}")
    if not stat.S_ISREG(st.st_mode):
        raise error(f"{kind} {p} is {_what(st.st_mode)}, not a data file; {hint}")
    if st.st_size > MAX_DATA_FILE_BYTES:
        raise error(
            f"{kind} {p} is {st.st_size} bytes, more than the {MAX_DATA_FILE_BYTES} bytes (1 MiB) a data "
            "file may have; is it the right file?"
        )
    try:
        data = p.read_bytes()
    except PermissionError:
        raise error(f"cannot read {kind} {p}: permission denied; check the file's permissions") from None
    except OSError as e:
        raise error(f"cannot read {kind} {p}: {_strerror(e)}") from None
    if b"\x00" in data:
        raise error(f"{kind} {p} is a binary file, not TOML text; {hint}")
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as e:
        line = data[: e.start].count(b"\n") + 1
        raise error(
            f"{kind} {p} is not UTF-8 text (byte 0x{data[e.start]:02x} on line {line}); save it as UTF-8"
        ) from None
    return text.removeprefix("\ufeff")


def read_toml(path, kind: str, error: type[TrustUAVError], hint: str) -> dict:
    """The table of the TOML data file ``path`` (read by :func:`read_data_file`); a file that
    is not TOML is an ``error`` naming the file, the line and the column."""
    text = read_data_file(path, kind, error, hint)
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise error(f"{kind} {Path(path)} is not valid TOML: {e}") from None


# --------------------------------------------------------------------------- writing
def check_output(
    path,
    *,
    overwrite: bool = False,
    arg: str = "path",
    suffixes: Sequence[str] | None = None,
) -> Path:
    """Refuse, before any work, a path that cannot take an output file.

    Missing folders are fine (they are created); a path that exists (without
    ``overwrite``), is a directory or a device, lies under a file, sits in a folder that
    cannot be written, or has a suffix not in ``suffixes`` is an :class:`OutputError`.

    Parameters
    ----------
    path : str or Path
    overwrite : bool
        Whether an existing regular file may be replaced.
    arg : str
        The argument's name for messages (spelled as the caller spells it).
    suffixes : sequence of str, optional
        Allowed suffixes, lower case with the dot (``(".png", ".pdf")``).
    """
    if isinstance(path, str) and not path.strip():
        raise OutputError(f"{name(arg)} is empty; give a file path")
    bad = _unnameable(path)
    if bad:
        raise OutputError(f"{name(arg)} {str(path)!r} {bad}; give a file path")
    p = Path(path)
    if suffixes is not None and p.suffix.lower() not in suffixes:
        got = f"'{p.suffix}'" if p.suffix else "no suffix"
        raise OutputError(
            f"{name(arg)} {p} has {got}; the suffix picks the format: use one of {', '.join(suffixes)}"
        )
    try:
        st = p.stat()
    except FileNotFoundError:
        st = None
    except NotADirectoryError:
        a = _file_ancestor(p)
        raise OutputError(f"cannot write {p}: {a or p.parent} is a file, not a folder") from None
    except OSError as e:
        raise OutputError(f"cannot write {p}: {_strerror(e)}") from None
    if st is not None:
        if stat.S_ISDIR(st.st_mode):
            raise OutputError(f"{name(arg)} {p} is a directory; give the path of a file")
        if not stat.S_ISREG(st.st_mode):
            raise OutputError(f"{name(arg)} {p} is {_what(st.st_mode)}; give the path of a regular file")
        if not overwrite:
            raise OutputError(f"{p} exists; choose another path or pass {fix('overwrite')}")
    _check_folder(p.parent, p)
    return p


def check_output_dir(path, *, arg: str = "out") -> Path:
    """Refuse, before any work, a directory that cannot take output files: a path that is a
    file or a device, under a file, or in a folder that cannot be written."""
    if isinstance(path, str) and not path.strip():
        raise OutputError(f"{name(arg)} is empty; give a directory")
    bad = _unnameable(path)
    if bad:
        raise OutputError(f"{name(arg)} {str(path)!r} {bad}; give a directory")
    p = Path(path)
    try:
        st = p.stat()
    except FileNotFoundError:
        st = None
    except NotADirectoryError:
        a = _file_ancestor(p)
        raise OutputError(f"cannot create {p}: {a or p.parent} is a file, not a folder") from None
    except OSError as e:
        raise OutputError(f"cannot create {p}: {_strerror(e)}") from None
    if st is not None and not stat.S_ISDIR(st.st_mode):
        what = "a file" if stat.S_ISREG(st.st_mode) else _what(st.st_mode)
        raise OutputError(f"{name(arg)} {p} is {what}, not a directory; give a directory")
    _check_folder(p if st is not None else p.parent, p)
    return p


def _check_folder(folder: Path, target: Path) -> None:
    """The nearest existing ancestor of ``folder`` (itself included) must be a writable folder."""
    existing = folder
    for a in (folder, *folder.parents):
        try:
            if a.exists():
                existing = a
                break
        except OSError:
            continue
    if not existing.is_dir():
        raise OutputError(f"cannot write {target}: {existing} is a file, not a folder")
    try:
        fd, probe = tempfile.mkstemp(dir=existing, prefix=".trustuav-probe-")
    except PermissionError:
        raise OutputError(
            f"cannot write {target}: the folder {existing} is not writable (permission denied)"
        ) from None
    except OSError as e:
        raise OutputError(f"cannot write {target}: {_strerror(e)} (in {existing})") from None
    os.close(fd)
    with contextlib.suppress(OSError):
        os.unlink(probe)


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def staging_dir(prefix: str, parent) -> Path:
    """A new empty folder in ``parent`` to build an output folder in before it is renamed into
    place, with the mode a folder made by ``mkdir`` gets (``tempfile.mkdtemp`` makes it 0700,
    and a renamed output would keep that). It is named ``{prefix}{pid}-{random}``: one that a
    killed run left behind is found, and removed, by :func:`remove_stale`."""
    d = Path(tempfile.mkdtemp(prefix=f"{prefix}{os.getpid()}-", dir=parent))
    os.chmod(d, 0o777 & ~_umask())
    return d


def _alive(pid: int) -> bool:
    """Whether process ``pid`` runs on this machine (one of another user's counts as running)."""
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except OSError:  # another user's process, or no way to tell: keep its files
        return True
    return True


def _stale(parent: Path, prefix: str, tail: str = "") -> list[Path]:
    """The entries of ``parent`` named ``{prefix}{pid}-{random}{tail}`` (what
    :func:`staging_dir` and :func:`atomic_path` create) whose process ``pid`` is gone."""
    pattern = re.compile(re.escape(prefix) + r"([1-9][0-9]*)-[A-Za-z0-9_]+" + re.escape(tail))
    try:
        names = os.listdir(parent)
    except OSError:
        return []
    found = []
    for n in names:
        m = pattern.fullmatch(n)
        if m and not _alive(int(m.group(1))):
            found.append(Path(parent) / n)
    return found


def _remove(p: Path) -> None:
    with contextlib.suppress(OSError):
        if p.is_dir() and not p.is_symlink():
            shutil.rmtree(p)
        else:
            p.unlink()


def remove_stale(parent, prefix: str, tail: str = "") -> list[Path]:
    """Remove what a killed run (``SIGKILL``, a power cut) left in ``parent``: the staging
    folders and temporary files named ``{prefix}{pid}-{random}{tail}`` whose process is gone
    (a running one's are kept). Returns what was removed."""
    gone = _stale(Path(parent), prefix, tail)
    for p in gone:
        _remove(p)
    return gone


def _old_prefix(out: Path) -> str:
    return f".{out.name}.old-"


def recover_dir(out) -> None:
    """Before an output folder ``out`` is built again: put back the earlier set if a killed run
    had moved it aside and not yet renamed the new one into place (see :func:`publish_dir`),
    and remove the staging folders and set-aside copies killed runs left beside it."""
    out = Path(out)
    parent = out.parent
    old = sorted(_stale(parent, _old_prefix(out)), key=lambda p: p.stat().st_mtime if p.exists() else 0)
    if old and not out.exists():
        with contextlib.suppress(OSError):
            old.pop().rename(out)
    for p in old:
        _remove(p)
    remove_stale(parent, f".{out.name}.new-")


def publish_dir(staging, out, names, *, last: str | None = None) -> None:
    """Move the finished set in ``staging`` into the folder ``out`` as a unit where possible.

    When ``out`` is missing, or is a folder (not a link, nor the working folder or one holding
    it) with nothing but ``names`` in it (an earlier run's set), the folders are swapped by two
    renames: ``out`` is set aside as ``.{out.name}.old-{pid}-…`` and ``staging`` renamed to
    ``out``, so that an interrupt leaves the old set or the new one (a kill between the two
    renames leaves the old one aside, and :func:`recover_dir` puts it back on the next run).
    Otherwise (``out`` holds other files, which are left alone) each entry of ``staging``
    replaces its namesake atomically, ``last`` last. ``staging`` is gone afterwards."""
    staging, out = Path(staging), Path(os.path.abspath(out))
    ours = set(names)
    try:
        here = Path(os.getcwd())
    except OSError:  # the working folder was removed
        here = Path("/nonexistent")
    if not out.exists() and not out.is_symlink():
        out.parent.mkdir(parents=True, exist_ok=True)
        staging.rename(out)
        return
    swap = out.is_dir() and not out.is_symlink() and not (here == out or out in here.parents)
    if swap and {p.name for p in out.iterdir()} <= ours:
        import uuid

        old = out.with_name(f"{_old_prefix(out)}{os.getpid()}-{uuid.uuid4().hex[:8]}")
        out.rename(old)
        try:
            staging.rename(out)
        except BaseException:
            if not out.exists():
                old.rename(out)
            raise
        shutil.rmtree(old, ignore_errors=True)
        return
    out.mkdir(parents=True, exist_ok=True)
    for p in sorted(staging.iterdir(), key=lambda p: (p.name == last, p.name)):
        target = out / p.name
        if p.is_dir():
            shutil.rmtree(target, ignore_errors=True)
        os.replace(p, target)
    shutil.rmtree(staging, ignore_errors=True)


@contextlib.contextmanager
def atomic_path(path, *, overwrite: bool = True, durable: bool = False, clean: bool = True) -> Iterator[Path]:
    """Yield a temporary path in ``path``'s folder; move it onto ``path`` when the block ends
    without an error, remove it otherwise.

    The temporary file keeps ``path``'s suffix (writers that pick a format by suffix work)
    and ends up with the mode a new file would have (or the replaced file's). An
    ``OSError`` (a full disk, a read-only folder) becomes an :class:`OutputError`; nothing
    is left behind and an existing ``path`` is untouched. With ``durable`` the file's data
    reach the disk (``fsync``) before it is moved into place, so a crash of the machine right
    after leaves the whole file or none of it (a sweep's parts, which a resumed run trusts).
    The temporary file is named ``.{name}.{pid}-{random}.tmp{suffix}``; with ``clean`` (the
    default) the ones a killed run left for the same ``path`` are removed first
    (:func:`remove_stale`).

    Example
    -------
    >>> with atomic_path("run.png") as tmp:  # doctest: +SKIP
    ...     fig.savefig(tmp)
    """
    p = Path(path)
    try:
        p.parent.mkdir(parents=True, exist_ok=True)
        if clean:
            remove_stale(p.parent, f".{p.name}.", ".tmp" + p.suffix)
        fd, tmp_name = tempfile.mkstemp(
            dir=p.parent, prefix=f".{p.name}.{os.getpid()}-", suffix=".tmp" + p.suffix
        )
    except FileExistsError:
        raise OutputError(
            f"cannot write {p}: {_file_ancestor(p) or p.parent} is a file, not a folder"
        ) from None
    except OSError as e:
        raise OutputError(f"cannot write {p}: {_strerror(e)}") from None
    os.close(fd)
    tmp = Path(tmp_name)
    try:
        yield tmp
        try:
            mode = stat.S_IMODE(p.stat().st_mode)
        except OSError:
            mode = 0o666 & ~_umask()
        os.chmod(tmp, mode)
        if durable:
            with open(tmp, "rb+") as fh:
                os.fsync(fh.fileno())
        if not overwrite and p.exists():
            raise OutputError(f"{p} exists; choose another path or pass {fix('overwrite')}")
        os.replace(tmp, p)
    except OSError as e:
        if e.errno == errno.ENOSPC:
            raise OutputError(f"cannot write {p}: the disk is full (no space left on device)") from None
        raise OutputError(f"cannot write {p}: {_strerror(e)}") from None
    finally:
        with contextlib.suppress(OSError):
            tmp.unlink()


def atomic_write_text(path, text: str, *, overwrite: bool = False, arg: str = "path") -> Path:
    """Check ``path`` (:func:`check_output`), then write ``text`` (UTF-8) to it atomically."""
    p = check_output(path, overwrite=overwrite, arg=arg)
    with atomic_path(p, overwrite=overwrite) as tmp:
        tmp.write_text(text, encoding="utf-8")
    return p
