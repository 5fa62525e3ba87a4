"""Running a sweep: chunks, the part store, in-process or Dask execution, the merged Dataset.

A sweep's initial conditions are cut into chunks of ``chunk_size`` (the last one padded by
repeating its last row, the padding dropped afterwards), so every chunk runs the same
compiled program (:mod:`trustuav.sweep._kernel`). Chunks are independent tasks. Each
finished chunk is written at once to ``RESULT.nc.parts/chunk-NNNNN.npz`` (a temporary file,
then a rename), beside a manifest holding the hash of the normalised configuration; when
every chunk is there they are merged into ``RESULT.nc`` and the parts are removed. A sweep
that is interrupted keeps its finished chunks, and running the same command again resumes
it; a changed configuration is refused rather than mixed in.
"""

from __future__ import annotations

import contextlib
import json
import logging
import os
import re
import shutil
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .._io import atomic_path, check_output, remove_stale
from ..engine._status import Status, Verdict
from ..errors import ArgumentError, TrustUAVError
from ..model.aircraft import STATE_NAMES, STATE_UNITS
from . import criterion
from .config import SweepConfig, SweepPlan, plan

__all__ = [
    "MAX_RETRIES",
    "MAX_WORKERS",
    "RESULT_SUFFIXES",
    "SweepError",
    "SweepResult",
    "build_dataset",
    "check_run",
    "problem_arrays",
    "run_sweep",
    "scheduler_address",
]

PART_FORMAT = 1
MANIFEST = "sweep.json"
MAX_WORKERS = 256
"""Most worker processes of a local Dask cluster (``--workers``)."""
MAX_RETRIES = 100
"""Most retries of a failed chunk (``--retries``)."""
RESULT_SUFFIXES = (".nc", ".nc4", ".netcdf")
"""The suffixes a sweep result may have (NetCDF)."""
SCHEDULER_SCHEMES = ("tcp", "tls", "ws", "wss", "ucx")
"""Dask's network protocols a scheduler address may name."""


class SweepError(TrustUAVError):
    """A sweep cannot start or finish: an existing result, a part store of another config,
    a chunk that failed on every retry."""


@dataclass(frozen=True)
class SweepResult:
    """What :func:`run_sweep` did.

    Attributes
    ----------
    out : Path
        The result file (written only when ``complete``).
    parts : Path
        The part store.
    complete : bool
    chunks_done, n_chunks : int
    ran : int
        Chunks computed in this call (the others were resumed from the part store).
    seconds : float
        Wall time of this call.
    """

    out: Path
    parts: Path
    complete: bool
    chunks_done: int
    n_chunks: int
    ran: int
    seconds: float

    def dataset(self):
        """The result, opened with xarray (loaded into memory)."""
        import xarray as xr

        with xr.open_dataset(self.out, engine="h5netcdf") as ds:
            return ds.load()


# --------------------------------------------------------------------------- arguments
def scheduler_address(text) -> str:
    """``text`` checked as a Dask scheduler address, ``[PROTOCOL://]HOST[:PORT]`` (an IPv6 host
    in brackets); a malformed one is a :class:`SweepError` before anything starts."""
    from .. import _checks as check

    hint = "give one like tcp://host:8786 (an IPv6 host in brackets: tcp://[::1]:8786)"
    if not isinstance(text, str):
        raise check.wrong("scheduler", "a Dask scheduler address such as 'tcp://host:8786'", text)
    flag = check.name("scheduler")

    def bad(why: str) -> SweepError:
        return SweepError(f"{flag} {text!r} is not a Dask scheduler address: {why}; {hint}")

    if not text or any(c.isspace() or not c.isprintable() for c in text):
        raise bad("it is empty or holds spaces" if text.strip() == text else "it holds spaces")
    scheme, sep, rest = text.partition("://")
    if not sep:
        scheme, rest = "tcp", text
    if scheme.lower() not in SCHEDULER_SCHEMES:
        raise bad(f"unknown protocol {scheme!r} (known: {', '.join(SCHEDULER_SCHEMES)})")
    if rest.startswith("["):
        host, close, port = rest[1:].partition("]")
        if not close or not host or (port and not port.startswith(":")):
            raise bad("an IPv6 host needs its closing bracket, then :PORT or nothing")
        port = port[1:]
    else:
        if rest.count(":") > 1:
            raise bad("an IPv6 host needs brackets")
        host, _, port = rest.partition(":")
    if not host or "/" in host or "@" in host:
        raise bad("no host name" if not host else f"{host!r} is not a host name")
    if port and not (port.isdigit() and port.isascii() and 1 <= int(port) <= 65535):
        raise bad(f"the port {port!r} is not a number from 1 to 65535")
    return text


def check_run(
    out,
    *,
    workers: int | None = None,
    scheduler: str | None = None,
    force: bool = False,
    retries: int = 3,
) -> Path:
    """Check a sweep's run arguments before anything is computed or printed: the result file
    (a NetCDF path that can be written, not an existing one without ``force``, its part folder
    not a file), ``workers`` (1 to :data:`MAX_WORKERS`), ``scheduler`` (an address) and
    ``retries`` (0 to :data:`MAX_RETRIES`); only one of ``workers`` and ``scheduler``. Returns
    the result path."""
    from .. import _checks as check
    from ..errors import OutputError

    if not isinstance(out, (str, os.PathLike)):
        raise check.wrong("out", "the path of the result file (.nc)", out)
    if workers is not None and scheduler is not None:
        raise SweepError("give --workers or --scheduler, not both")
    if workers is not None:
        check.integer(workers, "workers", lo=1, hi=MAX_WORKERS)
    if scheduler is not None:
        scheduler_address(scheduler)
    check.integer(retries, "retries", lo=0, hi=MAX_RETRIES)
    check.flag(force, "force")
    try:
        p = check_output(out, overwrite=True, arg="out", suffixes=RESULT_SUFFIXES)
    except OutputError as e:
        raise SweepError(str(e)) from None
    if p.exists() and not force:
        raise SweepError(f"{p} exists; choose another --out or pass --force to overwrite it")
    parts = p.with_name(p.name + ".parts")
    if parts.exists() and not parts.is_dir():
        raise SweepError(
            f"{parts} is a file, not the sweep's part folder; move it away or choose another --out"
        )
    return p


# --------------------------------------------------------------------------- the task
def problem_arrays(p: SweepPlan) -> dict:
    """Everything a chunk needs besides its initial states, as numpy arrays and numbers."""
    from ..engine._api import stack

    cfg = p.config
    return {
        "params": p.aircraft.params,
        "gains": stack([p.controllers[n].gains for n in p.names]),
        "x_a": p.x_a,
        "t_d": p.t_d,
        "s": p.sample_grid(),
        "horizon": float(cfg.horizon),
        "tol": float(cfg.tolerances.convergence),
        "rtol": float(cfg.tolerances.rtol),
        "atol": float(cfg.tolerances.atol),
        "saturate": float(cfg.input_policy == "saturate"),
        "check_inputs": cfg.input_policy == "check",
        "parent": np.array([i for i, _ in p.pairs], np.int32),
        "child": np.array([j for _, j in p.pairs], np.int32),
        "solver": cfg.solver,
        "max_steps": int(cfg.max_steps),
    }


def chunk_task(problem: dict, x0: np.ndarray, size: int, index: int, hook: Callable | None = None) -> dict:
    """Run chunk ``index``: ``x0`` holds its real rows, padded here to ``size`` rows by repeating
    the last; the padding is dropped from the result. ``hook(index)`` runs first (tests)."""
    if hook is not None:
        hook(index)
    from ._kernel import run_chunk

    n = x0.shape[0]
    pad = np.concatenate([x0, np.repeat(x0[-1:], size - n, axis=0)]) if n < size else x0
    out = run_chunk(problem, pad)
    out = {k: v[:n] for k, v in out.items()}
    out["x0"] = np.asarray(x0, float)
    return out


# --------------------------------------------------------------------------- part store
def _manifest(p: SweepPlan) -> dict:
    return {
        "format": PART_FORMAT,
        "config_hash": p.config_hash,
        "n_samples": int(p.x0.shape[0]),
        "chunk_size": p.config.chunk_size,
        "n_chunks": p.n_chunks,
        "config": p.normalised,
    }


def check_store(folder: Path, p: SweepPlan, *, force: bool) -> bool:
    """Whether the part folder ``folder`` is to be discarded (it holds another sweep's parts, or
    files without a manifest, and ``force`` says so); without ``force`` that is a
    :class:`SweepError` saying what to do. Reads only: a check before anything runs."""
    folder = Path(folder)
    if folder.exists() and not folder.is_dir():
        raise SweepError(
            f"{folder} is a file, not a sweep's part folder; move it away or choose another --out"
        )
    manifest = folder / MANIFEST
    if manifest.is_file():
        try:
            have = json.loads(manifest.read_text(encoding="utf-8"))
        except (OSError, ValueError):
            have = {}
        if not isinstance(have, dict):
            have = {}
        if have.get("config_hash") != p.config_hash or have.get("format") != PART_FORMAT:
            if not force:
                raise SweepError(
                    f"{folder} holds the parts of a sweep with another configuration "
                    f"(hash {str(have.get('config_hash'))[:12]}, this one {p.config_hash[:12]}); "
                    "run that configuration to finish it, delete the folder, "
                    "or pass --force to discard it"
                )
            return True
        return False
    if folder.exists() and any(n for n in os.listdir(folder) if not _temporary(n)):
        if not force:
            raise SweepError(
                f"{folder} exists without a sweep manifest; delete it or pass --force to discard it"
            )
        return True
    return False


def _temporary(name: str) -> bool:
    """A name :func:`~trustuav._io.atomic_path` gives its temporary files in the part folder."""
    return name.startswith(".") and ".tmp" in name


class PartStore:
    """``RESULT.nc.parts/``: a manifest and one ``.npz`` per finished chunk.

    A part that cannot be read back (cut short by a crash of the machine, emptied by a full
    disk) is not counted as finished: it is removed, with a warning, and computed again;
    temporary files that a killed run left are removed when the store is opened."""

    def __init__(self, folder: Path, p: SweepPlan, *, force: bool):
        self.folder = folder
        self.plan = p
        manifest = folder / MANIFEST
        if check_store(folder, p, force=force):
            shutil.rmtree(folder)
        folder.mkdir(parents=True, exist_ok=True)
        for n in os.listdir(folder):  # what a killed run was writing
            m = re.fullmatch(r"(\.(?:chunk-[0-9]+\.npz|sweep\.json)\.)[0-9]+-[A-Za-z0-9_]+(\.tmp\.[a-z]+)", n)
            if m:
                remove_stale(folder, m.group(1), m.group(2))
        if not manifest.is_file():
            with atomic_path(manifest, durable=True) as tmp:
                tmp.write_text(json.dumps(_manifest(p), indent=1), encoding="utf-8")

    def path(self, i: int) -> Path:
        return self.folder / f"chunk-{i:05d}.npz"

    def done(self) -> list[int]:
        """The chunks whose part is there and reads back as this sweep's chunk."""
        out = []
        for i in range(self.plan.n_chunks):
            path = self.path(i)
            if not path.is_file():
                continue
            why = self._unreadable(i)
            if why is None:
                out.append(i)
                continue
            import warnings

            warnings.warn(
                f"{path} {why}; it is removed and chunk {i} computed again", UserWarning, stacklevel=2
            )
            with contextlib.suppress(OSError):
                path.unlink()
        return out

    def _unreadable(self, i: int) -> str | None:
        """Why part ``i`` cannot be used (it is empty, not an npz, or another chunk's), or None."""
        from ._kernel import OUTPUTS

        path = self.path(i)
        try:
            if path.stat().st_size == 0:
                return "is empty (0 bytes)"
            with np.load(path) as z:
                missing = [k for k in (*OUTPUTS, "x0") if k not in z.files]
                if missing:
                    return f"lacks the arrays {', '.join(missing)}"
                x0 = z["x0"]
        except Exception as e:  # a damaged file raises anything numpy's zipfile does
            return f"cannot be read ({type(e).__name__}: {e})"
        if x0.shape != _chunk_x0(self.plan, i).shape or not np.array_equal(x0, _chunk_x0(self.plan, i)):
            return "holds another chunk's initial conditions"
        return None

    def write(self, i: int, arrays: dict) -> None:
        with atomic_path(self.path(i), durable=True, clean=False) as tmp:
            np.savez(tmp, **arrays)

    def read(self, i: int) -> dict:
        try:
            with np.load(self.path(i)) as z:
                return {k: z[k] for k in z.files}
        except Exception as e:  # damaged inside: removed, so that a re-run computes it
            with contextlib.suppress(OSError):
                self.path(i).unlink()
            raise SweepError(
                f"{self.path(i)} cannot be read ({type(e).__name__}: {e}); it is removed: run the same "
                f"command again to compute chunk {i} again"
            ) from None


# --------------------------------------------------------------------------- executors
def _chunk_x0(p: SweepPlan, i: int) -> np.ndarray:
    cs = p.config.chunk_size
    return p.x0[i * cs : (i + 1) * cs]


def _in_process(p, problem, todo, hook, retries):
    """Chunks in this process on a pool of ``$TRUSTUAV_THREADS`` threads (default: the CPU
    count), yielded as they finish. The chunk program makes no batched LAPACK call
    (``trustuav.engine._linalg``), so two run at once; it is built once (the engine kernel's
    build lock), the other threads waiting for it."""
    from concurrent.futures import ThreadPoolExecutor, as_completed

    from ..engine._api import threads

    todo = list(todo)
    size = p.config.chunk_size
    n = min(threads(), len(todo))
    if n <= 1:
        for i in todo:
            yield i, chunk_task(problem, _chunk_x0(p, i), size, i, hook)
        return
    pool = ThreadPoolExecutor(n, thread_name_prefix="trustuav-sweep")
    try:
        futures = {pool.submit(chunk_task, problem, _chunk_x0(p, i), size, i, hook): i for i in todo}
        for f in as_completed(futures):
            yield futures[f], f.result()
    finally:  # an error or an interrupted consumer: drop the chunks not started
        _through_interrupts(lambda: pool.shutdown(wait=True, cancel_futures=True))


def _through_interrupts(fn) -> None:
    """``fn()`` run to completion even when Ctrl-C lands in it, then the interrupt raised
    again. The pool's shutdown waits for the chunks in flight (a second or so); a Ctrl-C
    arriving in that wait left a pool thread inside XLA as the process exited, which aborted
    it (exit status 134 instead of 130) about one interrupted sweep in three."""
    interrupt = None
    while True:
        try:
            fn()
            break
        except KeyboardInterrupt as e:
            interrupt = e
    if interrupt is not None:
        raise interrupt


def _dask(p, problem, todo, hook, retries, *, workers, scheduler):
    try:
        from distributed import Client, LocalCluster, as_completed
    except ImportError:  # pragma: no cover
        raise SweepError("--workers and --scheduler need dask.distributed: pip install distributed") from None
    cluster = None
    if scheduler is not None:
        try:
            client = Client(scheduler, timeout="20s")
        except (OSError, TimeoutError, ValueError) as e:
            raise SweepError(
                f"cannot reach the Dask scheduler at {scheduler}: {e}; check --scheduler and that the "
                "scheduler runs"
            ) from None
    else:
        cluster = LocalCluster(
            n_workers=int(workers),
            threads_per_worker=1,
            processes=True,
            dashboard_address=":0",
            silence_logs=logging.ERROR,
        )
        client = Client(cluster)
    try:
        futures = {}
        for i in todo:
            f = client.submit(
                chunk_task,
                problem,
                _chunk_x0(p, i),
                p.config.chunk_size,
                i,
                hook,
                key=f"trustuav-sweep-{p.config_hash[:12]}-{i:05d}",
                retries=retries,
                pure=False,
            )
            futures[f.key] = (i, f)
        for fut in as_completed([f for _, f in futures.values()]):
            i = futures[fut.key][0]
            try:
                res = fut.result()
            except Exception as e:  # a chunk that failed on every retry
                for _, f in futures.values():
                    f.cancel()
                raise SweepError(
                    f"chunk {i} failed after {retries} retries ({type(e).__name__}: {e}); the finished "
                    "chunks are kept: run the same command to resume"
                ) from None
            yield i, res
            fut.release()
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


# --------------------------------------------------------------------------- run
def run_sweep(
    config: SweepConfig | SweepPlan | str | Path,
    out: str | Path,
    *,
    workers: int | None = None,
    scheduler: str | None = None,
    force: bool = False,
    progress: bool = True,
    retries: int = 3,
    max_chunks: int | None = None,
    hook: Callable | None = None,
    certificates=None,
    x_box=None,
) -> SweepResult:
    """Run a sweep and write its result (an xarray Dataset) to ``out`` as NetCDF.

    Parameters
    ----------
    config : SweepPlan, SweepConfig or the path of a TOML file
        Validated (and resolved by :func:`~trustuav.sweep.config.plan`) before any work.
    out : path
        The result file. Finished chunks go to ``out`` + ``.parts/`` as they complete.
    workers : int, optional
        Start a local dask.distributed cluster of this many worker processes.
    scheduler : str, optional
        Use the Dask scheduler at this address (``tcp://host:8786``) instead.
    force : bool
        Overwrite an existing ``out``, and discard parts of another configuration.
    progress : bool
        Show a progress bar (count, rate, ETA) on stderr.
    retries : int
        How often Dask retries a chunk whose task failed or whose worker died.
    max_chunks : int, optional
        Compute at most this many new chunks in this call, then stop (the sweep resumes on
        the next call).
    hook : callable, optional
        ``hook(chunk_index)`` runs before each chunk, on the worker (tests).
    certificates : mapping or sequence of Certificate, optional
        Proof certificates of the children (:func:`trustuav.proof_certificates`,
        :func:`trustuav.load_certificates`): each verified switch whose child's flight ended
        inside its certificate by the margin is ``certified`` (docs/certificates.md). Without
        them the ``certification`` variable says ``not_asked``.
    x_box : array_like, shape (4,), optional
        Half-widths of a measurement box about each switch state: a switch is certified only
        when the child's reachable tube from the whole box enters its certificate.
    """
    from .. import _checks as check

    t0 = time.perf_counter()
    out = check_run(out, workers=workers, scheduler=scheduler, force=force, retries=retries)
    check.flag(progress, "progress")
    if max_chunks is not None:
        check.integer(max_chunks, "max_chunks", lo=0)
    if hook is not None and not callable(hook):
        raise check.wrong("hook", "a callable hook(chunk_index) or None", hook)
    from ..certify.switch import x_box_arg

    x_box = x_box_arg(x_box)
    if certificates is None and x_box is not None:
        raise ArgumentError(
            "x_box certifies switches by their children's certificates: give certificates too", "x_box"
        )
    p = config if isinstance(config, SweepPlan) else plan(config)
    out.parent.mkdir(parents=True, exist_ok=True)
    parts = out.with_name(out.name + ".parts")
    store = PartStore(parts, p, force=force)
    done = set(store.done())
    todo = [i for i in range(p.n_chunks) if i not in done]
    if max_chunks is not None:
        todo = todo[: max(0, int(max_chunks))]
    problem = problem_arrays(p)
    if workers is None and scheduler is None:
        results = _in_process(p, problem, todo, hook, retries)
    else:
        results = _dask(p, problem, todo, hook, retries, workers=workers, scheduler=scheduler)
    ran = 0
    # closing: an interrupt here (Ctrl-C while a part is written) still stops the chunks in
    # flight before the process exits; a pool thread left inside XLA at exit aborts it
    with contextlib.closing(results), _progress(p, done, enabled=progress) as advance:
        for i, arrays in results:
            store.write(i, arrays)
            ran += 1
            advance(i)
    n_done = len(store.done())
    complete = n_done == p.n_chunks
    if complete:
        merged = _merge(store)
        ds = build_dataset(p, merged, certificates=certificates, x_box=x_box)
        with atomic_path(out, durable=True) as tmp:
            ds.to_netcdf(tmp, engine="h5netcdf")
        shutil.rmtree(parts)
    return SweepResult(out, parts, complete, n_done, p.n_chunks, ran, time.perf_counter() - t0)


COMPILING = "compiling the sweep program (first chunk)…"
"""What the bar says until the first chunk is in: that chunk's time is mostly the compile."""


class _progress:
    """A rich progress bar on stderr counting child flights (trajectories): count, rate, ETA;
    until the first chunk is in, it says that the sweep program is being compiled."""

    def __init__(self, p: SweepPlan, done: set, *, enabled: bool):
        self.p, self.finished, self.enabled = p, done, enabled

    def __enter__(self):
        p = self.p
        per_chunk = p.config.chunk_size * p.t_d.size * len(p.pairs)
        last = p.n_trajectories - (p.n_chunks - 1) * per_chunk
        sizes = lambda i: last if i == p.n_chunks - 1 else per_chunk  # noqa: E731
        if not self.enabled:
            return lambda i: None
        from rich.console import Console
        from rich.progress import (
            BarColumn,
            MofNCompleteColumn,
            Progress,
            TaskProgressColumn,
            TextColumn,
            TimeElapsedColumn,
            TimeRemainingColumn,
        )

        self.bar = Progress(
            TextColumn("[bold]sweep[/]"),
            BarColumn(),
            TaskProgressColumn(),
            MofNCompleteColumn(),
            TextColumn("trajectories"),
            TextColumn("[cyan]{task.fields[rate]}[/]"),
            TextColumn("chunks {task.fields[chunks]}"),
            TimeElapsedColumn(),
            TextColumn("ETA"),
            TimeRemainingColumn(),
            TextColumn("[yellow]{task.fields[phase]}[/]"),
            console=Console(stderr=True),
        )
        self.done = len(self.finished)
        start = sum(sizes(i) for i in self.finished)
        compiling = self.done < p.n_chunks
        if compiling and not self.bar.console.is_terminal:  # a log: the phase as one plain line
            self.bar.console.print(COMPILING, highlight=False, soft_wrap=True)
        self.bar.start()
        self.t0 = time.perf_counter()
        self.count = 0
        self.task = self.bar.add_task(
            "sweep",
            total=p.n_trajectories,
            completed=start,
            rate="-",
            chunks=f"{self.done}/{p.n_chunks}",
            phase=COMPILING if compiling else "",
        )

        def advance(i):
            self.done += 1
            n = sizes(i)
            self.count += n
            rate = self.count / max(time.perf_counter() - self.t0, 1e-9)
            self.bar.update(
                self.task, advance=n, rate=f"{rate:,.0f}/s", chunks=f"{self.done}/{p.n_chunks}", phase=""
            )

        return advance

    def __exit__(self, *exc):
        if self.enabled:
            self.bar.stop()
        return False


def _merge(store: PartStore) -> dict:
    p = store.plan
    parts = [store.read(i) for i in range(p.n_chunks)]
    merged = {k: np.concatenate([a[k] for a in parts]) for k in parts[0]}
    if merged["x0"].shape != p.x0.shape or not np.array_equal(merged["x0"], p.x0):
        raise SweepError(f"the parts in {store.folder} do not match this sweep's initial conditions")
    return merged


# --------------------------------------------------------------------------- dataset
def _flags(enum) -> dict:
    return {
        "flag_values": np.array([int(e) for e in enum], np.int8),
        "flag_meanings": " ".join(e.key for e in enum),
    }


def build_dataset(p: SweepPlan, a: dict, *, certificates=None, x_box=None):
    """The merged chunk arrays as an xarray Dataset: dims sample × t_d × pair (and controller,
    state), coordinates and units as attributes, codes explained in the attributes; each
    switch's certification by the children's ``certificates`` (``x_box``: from a box)."""
    import xarray as xr

    par = np.array([i for i, _ in p.pairs])
    chi = np.array([j for _, j in p.pairs])
    sigma = np.transpose(a["sigma"], (0, 2, 1))  # (S, T, K)
    x_solo = np.transpose(a["solo_x"], (0, 2, 1, 3))  # (S, T, K, 4)
    chosen = criterion.choose_parent(sigma, axis=-1)  # (S, T)
    data = {
        **_controller_variables(p, a, sigma, x_solo, chosen),
        **_criterion_variables(p, sigma, x_solo, chosen, par, chi),
        **_verification_variables(a, p.aircraft.input_names),
        **_certification_variables(p, a, x_solo, par, chi, certificates, x_box),
    }
    attrs = _attributes(p)
    attrs.update(_certification_attributes(p, certificates, x_box))
    return xr.Dataset(data_vars=data, coords=_coordinates(p, par, chi), attrs=attrs)


def _child_certificates(p: SweepPlan, certificates) -> list:
    """Per controller (the sweep's order), its proof certificate valid under the sweep's input
    policy, or None."""
    from ..certify.switch import certificate_for

    return [certificate_for(certificates, n, p.config.input_policy) for n in p.names]


def _certification_variables(p: SweepPlan, a: dict, x_solo, par, chi, certificates, x_box) -> dict:
    """``x_stop``, ``certification`` (a :class:`~trustuav.certify.switch.CertCode`) and
    ``certified``: a verified switch whose child's flight ended inside the child's proof
    certificate by the margin (with ``x_box``: whose reachable tube from the box entered it)."""
    from ..certify.switch import CertCode, certify_final_states

    dims3 = ("sample", "t_d", "pair")
    verified = a["verdict"] == Verdict.TRUSTABLE
    S, T, P = verified.shape
    x_stop = a.get("x_stop")
    if x_stop is None:  # parts written before x_stop was kept
        x_stop = np.full((S, T, P, 4), np.nan)
    x_stop = np.where((a["verdict"] == Verdict.PARENT_NOT_REACHED)[..., None], np.nan, x_stop)
    tol = p.config.tolerances
    if certificates is None:
        code = np.where(verified, int(CertCode.NOT_ASKED), int(CertCode.REFUTED)).astype(np.int8)
    else:
        certs = _child_certificates(p, certificates)
        code = certify_final_states(
            verified, x_stop, np.broadcast_to(chi, (S, T, P)), certs, tol.rtol, tol.atol
        )
        if x_box is not None:
            code = _tube_codes(p, code, x_solo, par, chi, certs, x_box)
    flags = {
        "flag_values": np.array([int(e) for e in CertCode], np.int8),
        "flag_meanings": " ".join(e.key for e in CertCode),
        "flag_descriptions": "; ".join(f"{int(k)} {k.key}: {k.text}" for k in CertCode),
    }
    return {
        "x_stop": (
            ("sample", "t_d", "pair", "state"),
            x_stop,
            {
                "long_name": "where the child's flight ended (t_d + horizon, or where it stopped)",
                "units": ", ".join(STATE_UNITS),
            },
        ),
        "certification": (
            dims3,
            code,
            {"long_name": "why the switch is or is not certified by the child's proof certificate", **flags},
        ),
        "certified": (
            dims3,
            code == int(CertCode.CERTIFIED),
            {
                "long_name": "certified: verified, and the child's flight entered its proof certificate by "
                "the margin (convergence proven for all time)",
                "guarantee": "proof (on the model, up to floating-point rounding)",
            },
        ),
    }


def _tube_codes(p: SweepPlan, code, x_solo, par, chi, certs, x_box):
    """The codes of the point-state certification, narrowed to the switches whose child's
    reachable tube from the box about the switch state enters the child's certificate; of the
    others, those with a corner of the box whose flight fails are ``box_refuted``."""
    from ..certify.reach import box_counterexamples, tubes_enter
    from ..certify.switch import CertCode

    code = code.copy()
    _, T, P = code.shape
    policy = p.config.input_policy
    tol = p.config.tolerances
    for j in range(P):
        c = p.controllers[p.names[chi[j]]]
        cert = certs[chi[j]]
        for t in range(T):
            sel = code[:, t, j] == int(CertCode.CERTIFIED)
            if not sel.any():
                continue
            X = x_solo[sel, t, par[j]]
            ok, _ = tubes_enter(
                p.aircraft, c, cert, X, x_box, t0=float(p.t_d[t]), horizon=float(p.config.horizon),
                input_policy=policy, rtol=tol.rtol, atol=tol.atol,
            )  # fmt: skip
            ok = np.asarray(ok, bool)
            refuted, _ = box_counterexamples(p.aircraft, c, X[~ok], x_box, input_policy=policy)
            new = np.full(ok.shape, int(CertCode.CERTIFIED), np.int8)
            new[~ok] = np.where(refuted, int(CertCode.BOX_REFUTED), int(CertCode.TUBE_NOT_INSIDE))
            col = code[:, t, j]
            col[sel] = new
            code[:, t, j] = col
    return code


def _certification_attributes(p: SweepPlan, certificates, x_box) -> dict:
    from ..certify.switch import MARGIN_FACTOR

    if certificates is None:
        return {"certificates": "none given (the certification variable says not_asked)"}
    certs = _child_certificates(p, certificates)
    summary = {
        n: None if c is None else {"method": c.method, "input_policy": c.input_policy, "level": c.level}
        for n, c in zip(p.names, certs)
    }
    return {
        "certificates": json.dumps(summary, sort_keys=True),
        "certification_margin": f"{MARGIN_FACTOR:g} x (atol + rtol |x|) per state, inside the set",
        "x_box": "none (point states)" if x_box is None else json.dumps(np.asarray(x_box).tolist()),
    }


def _controller_variables(p: SweepPlan, a: dict, sigma, x_solo, chosen) -> dict:
    """Each controller flown alone from each x0: its state and σ at each t_d, how it ended, and
    whether x0 lies in its stability region; the paper's parent choice."""
    cfg = p.config
    solo_conv = (a["solo_status"] == Status.OK) & (a["solo_distance"] < cfg.tolerances.convergence)
    s_flags = _flags(Status)
    return {
        "x0": (("sample", "state"), a["x0"], {"long_name": "initial state", "units": ", ".join(STATE_UNITS)}),
        "x_a": (("controller", "state"), p.x_a, {"long_name": "auxiliary equilibrium (eq. 10)"}),
        "sigma_aux": (
            ("controller",),
            p.sigma_aux,
            {"long_name": "sigma_max(E_c(x_a(c))), for eq. 20", "units": "1/s"},
        ),
        "x_solo": (
            ("sample", "t_d", "controller", "state"),
            x_solo,
            {
                "long_name": "state at t_d of each controller flown alone from x0 (a parent's x_p(t_d))",
                "units": ", ".join(STATE_UNITS),
                "note": "inf where the flight stopped before t_d",
            },
        ),
        "sigma_max": (
            ("sample", "t_d", "controller"),
            sigma,
            {
                "long_name": "sigma_max(E_c(x_c(t_d))), each controller flown alone from x0 (eq. 19, 23)",
                "units": "1/s",
                "note": "NaN where the controller left the envelope before t_d",
            },
        ),
        "solo_status": (
            ("sample", "controller"),
            a["solo_status"].astype(np.int8),
            {"long_name": "how each controller's own flight from x0 over the horizon ended", **s_flags},
        ),
        "solo_final_distance": (
            ("sample", "controller"),
            a["solo_distance"],
            {
                "long_name": "||x(horizon) - x_a||_2 of each controller flown alone",
                "units": "mixed (state units)",
            },
        ),
        "in_region": (
            ("sample", "controller"),
            solo_conv,
            {
                "long_name": "x0 in the controller's stability region S_G: flown alone it converges to its "
                "x_a within the horizon (Definition 1)"
            },
        ),
        "chosen_parent": (
            ("sample", "t_d"),
            chosen.astype(np.int8),
            {
                "long_name": "the paper's parent: index into 'controller' of the smallest sigma_max at t_d",
                "note": "-1 where no controller reached t_d",
            },
        ),
    }


def _criterion_variables(p: SweepPlan, sigma, x_solo, chosen, par, chi) -> dict:
    """The paper's criterion for each pair: σ of parent and child at t_d, TTT (eq. 19), SSTT
    (eq. 20), which one applies, and whether the pair's parent is the paper's choice."""
    dims3 = ("sample", "t_d", "pair")
    sigma_p = sigma[:, :, par]
    sigma_c = sigma[:, :, chi]
    with np.errstate(invalid="ignore"):
        p_dist = np.linalg.norm(x_solo[:, :, par] - p.x_a[par][None, None], axis=-1)  # (S, T, P)
    p_dist = np.where(np.isfinite(p_dist), p_dist, np.nan)
    ttt = criterion.ttt(sigma_p, sigma_c)
    sstt = criterion.sstt(p.sigma_aux[par][None, None, :], sigma_c)
    steady = criterion.steady(p_dist)
    return {
        "sigma_parent": (dims3, sigma_p, {"long_name": "sigma_max(E_p(x_p(t_d)))", "units": "1/s"}),
        "sigma_child": (
            dims3,
            sigma_c,
            {"long_name": "sigma_max(E_d(x_d(t_d))), the child flown alone", "units": "1/s"},
        ),
        "ttt": (
            dims3,
            ttt,
            {"long_name": "TTT criterion, eq. 19: sigma_parent < sigma_child"},
        ),
        "sstt": (
            dims3,
            sstt,
            {"long_name": "SSTT criterion, eq. 20: sigma_max(E_p(x_a(p))) < sigma_child"},
        ),
        "parent_distance": (
            dims3,
            p_dist,
            {"long_name": "||x_p(t_d) - x_a(p)||_2, the parent's distance to its steady state"},
        ),
        "sstt_applies": (
            dims3,
            steady,
            {
                "long_name": "the parent is at steady state at t_d, so SSTT applies, else TTT",
                "steady_tol": criterion.STEADY_TOL,
            },
        ),
        "qualifies": (
            dims3,
            criterion.qualifies(ttt, sstt, steady),
            {"long_name": "the criterion that applies at t_d (TTT, or SSTT at steady state) says yes"},
        ),
        "parent_is_choice": (
            dims3,
            chosen[:, :, None] == par[None, None, :],
            {"long_name": "the pair's parent is the paper's choice at this sample and t_d"},
        ),
    }


def _verification_variables(a: dict, input_names=("CT", "delta_e")) -> dict:
    """The verified switch: its verdict code and the child's metrics, undefined (NaN, −1, not
    started) where the parent did not reach t_d and the child never flew (as in
    :func:`trustuav.verify_switch`)."""
    dims3 = ("sample", "t_d", "pair")
    verdict = a["verdict"].astype(np.int8)
    a = dict(a)
    gone = verdict == Verdict.PARENT_NOT_REACHED
    for k, fill in (
        ("final_distance", np.nan),
        ("max_real_eig", np.nan),
        ("t_max_real_eig", np.nan),
        ("t_not_hurwitz", np.nan),
        ("worst_violation", 0.0),
        ("worst_input", -1),
        ("worst_time", np.nan),
        ("max_V_K_dot", np.nan),
        ("child_status", int(Status.NOT_STARTED)),
    ):
        a[k] = np.where(gone, fill, a[k])
    v_flags = _flags(Verdict)
    s_flags = _flags(Status)
    return {
        "verdict": (
            dims3,
            verdict,
            {
                "long_name": "verified verdict of the switch, the first reason that applies",
                **v_flags,
                "flag_descriptions": "; ".join(f"{int(k)} {k.key}: {k.text}" for k in Verdict),
            },
        ),
        "trustable": (dims3, verdict == Verdict.TRUSTABLE, {"long_name": "verdict == trustable"}),
        "child_status": (
            dims3,
            a["child_status"].astype(np.int8),
            {
                "long_name": "how the child's flight over the horizon ended",
                "note": f"{Status.NOT_STARTED.key}: {Status.NOT_STARTED.text}",
                **s_flags,
            },
        ),
        "final_distance": (
            dims3,
            a["final_distance"],
            {
                "long_name": "||x - x_a(child)||_2 at t_d + horizon or where the flight stopped",
                "units": "mixed (state units)",
                "note": "NaN where the parent did not reach t_d (so are the child's other metrics)",
            },
        ),
        "max_real_eig": (
            dims3,
            a["max_real_eig"],
            {
                "long_name": "worst (largest) Re lambda(A_G(x)) over the child's monitoring samples",
                "units": "1/s",
            },
        ),
        "t_max_real_eig": (
            dims3,
            a["t_max_real_eig"],
            {"long_name": "when max_real_eig occurred", "units": "s"},
        ),
        "t_not_hurwitz": (
            dims3,
            a["t_not_hurwitz"],
            {
                "long_name": "the first time A_G(x) was not Hurwitz along the child's flight",
                "units": "s",
                "note": "at a sample or between them (a solver event); NaN: Hurwitz throughout",
            },
        ),
        "worst_violation": (
            dims3,
            a["worst_violation"],
            {
                "long_name": "largest distance of a command outside its limit over the child's samples",
                "note": "0: within the limits at the samples (worst_time: a crossing found between them)",
            },
        ),
        "worst_input": (
            dims3,
            a["worst_input"].astype(np.int8),
            {
                "long_name": "the input of worst_violation",
                "flag_values": np.array([-1, 0, 1], np.int8),
                "flag_meanings": "none " + " ".join(input_names),
            },
        ),
        "worst_time": (dims3, a["worst_time"], {"long_name": "when worst_violation occurred", "units": "s"}),
        "max_V_K_dot": (
            dims3,
            a["max_V_K_dot"],
            {
                "long_name": "largest Krasovskii derivative over the child's samples",
                "note": "reported, not part of the verdict",
            },
        ),
    }


def _coordinates(p: SweepPlan, par, chi) -> dict:
    return {
        "sample": ("sample", np.arange(p.x0.shape[0]), {"long_name": "initial-condition index"}),
        "t_d": ("t_d", p.t_d, {"long_name": "decision time", "units": "s"}),
        "pair": ("pair", p.pair_labels, {"long_name": "switch parent>child"}),
        "parent": ("pair", [p.names[i] for i in par], {"long_name": "parent controller"}),
        "child": ("pair", [p.names[j] for j in chi], {"long_name": "child controller"}),
        "controller": ("controller", p.names),
        "state": ("state", list(STATE_NAMES), {"units": ", ".join(STATE_UNITS)}),
    }


def _attributes(p: SweepPlan) -> dict:
    """The run's provenance and settings, and what the criterion and the verification mean."""
    from .._version import __version__

    cfg = p.config
    return {
        "title": "trustuav sweep: the paper's transcription criterion against verification",
        "trustuav_version": __version__,
        "source_config": p.source,
        "config": json.dumps(p.normalised, sort_keys=True),
        "config_hash": p.config_hash,
        "aircraft": p.aircraft.name,
        "input_policy": cfg.input_policy,
        "horizon_s": float(cfg.horizon),
        "rtol": cfg.tolerances.rtol,
        "atol": cfg.tolerances.atol,
        "convergence_tol": cfg.tolerances.convergence,
        "samples_per_flight": cfg.samples_per_flight,
        "sample_spacing": cfg.sample_spacing,
        "solver": cfg.solver,
        "criterion": "TTT (eq. 19): sigma_max(E_p(x_p(t_d))) < sigma_max(E_d(x_d(t_d))); SSTT (eq. 20) with "
        "x_a(p) in place of x_p(t_d); both False where a sigma is NaN. 'qualifies': the one that applies "
        f"at t_d, SSTT once ||x_p(t_d) - x_a(p)||_2 < {criterion.STEADY_TOL:g}, else TTT "
        "(trustuav.analysis.trust).",
        "verification": "the child flown from x_p(t_d) over the horizon, reduced by the engine's "
        "switch_metrics at samples_per_flight samples",
    }
