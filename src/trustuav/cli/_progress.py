"""Progress of the long commands on stderr, the phase named in words.

The library reports where it is through an optional callback, ``on_phase(phase, done, total)``:
``phase`` in words ("prescreening 256 draws", "flying the mission"), ``done`` of ``total``
steps of it, or both None where the phase is not counted. :func:`phases` turns that into

- on a terminal: one rich line on stderr, a spinner, the phase, a bar and its count, the time
  elapsed; it is cleared when the command ends;
- where stderr is not a terminal (a log, a pipe, a test): one plain line per phase, when the
  phase changes (not for each count), so that a log stays readable; only once the command has
  run for :data:`DELAY` seconds (``$TRUSTUAV_PROGRESS_DELAY``), so that a quick command, and a
  quick failure (one ``error:`` line), print nothing else;
- under ``--json`` (``quiet``): nothing; the callback is None and the library skips it.

stdout is never touched: the tables and the JSON stay as they are.
"""

from __future__ import annotations

import contextlib
import os
import threading
from collections.abc import Callable, Iterator

from rich.markup import escape

from ._common import err

Counter = Callable[[str, object, object], str]

DELAY = 2.0
"""Off a terminal, phases are printed once the command has run this long, s."""


def _delay() -> float:
    try:
        return max(0.0, float(os.environ.get("TRUSTUAV_PROGRESS_DELAY", DELAY)))
    except ValueError:
        return DELAY


def count_text(phase: str, done, total) -> str:
    """``done`` of ``total`` as shown beside the bar: ``3/8``, or ``12.5 of 70`` for times."""
    if done is None or total is None:
        return ""
    if isinstance(done, int) and isinstance(total, int):
        return f"{done}/{total}"
    return f"{float(done):.1f} of {float(total):g}"


def seconds_text(phase: str, done, total) -> str:
    """A count in simulated seconds: ``t = 40.0 of 140 s``."""
    if done is None or total is None:
        return ""
    return f"t = {float(done):.1f} of {float(total):g} s"


class Phases:
    """The ``on_phase`` callback of one command: a rich progress line on a terminal, one plain
    line per phase elsewhere (see the module's text). Use it through :func:`phases`."""

    def __init__(self, console=err, *, counter: Counter = count_text, prefix: str = ""):
        self.console = console
        self.counter = counter
        self.prefix = prefix
        self.last: str | None = None
        self.bar = None
        self.task = None
        self.current: str | None = None
        self.showing = False
        self.lock = threading.Lock()
        self.timer = None
        self.stopped = False

    def start(self) -> None:
        if not self.console.is_terminal:
            delay = _delay()
            self.showing = delay == 0
            if not self.showing:  # the phase in course when the delay is up, then every next one
                self.timer = threading.Timer(delay, self._due)
                self.timer.daemon = True
                self.timer.start()
            return
        from rich.progress import BarColumn, Progress, SpinnerColumn, TextColumn, TimeElapsedColumn

        self.bar = Progress(
            SpinnerColumn(),
            TextColumn("{task.description}"),
            BarColumn(),
            TextColumn("{task.fields[count]}"),
            TimeElapsedColumn(),
            console=self.console,
            transient=True,
            redirect_stdout=False,  # stdout (the tables, the JSON) is never the display's
            redirect_stderr=False,
        )
        self.bar.start()
        self.task = self.bar.add_task("starting", total=None, count="")

    def _due(self) -> None:
        with self.lock:
            if self.stopped:
                return
            self.showing = True
            self._print()

    def _print(self) -> None:
        if self.current is not None and self.current != self.last:
            self.console.print(escape(self.current) + "…", highlight=False, soft_wrap=True)
            self.last = self.current

    def stop(self) -> None:
        if self.timer is not None:
            self.timer.cancel()
            self.timer = None
        with self.lock:  # a timer already firing has printed, or prints nothing now
            self.stopped = True
        if self.bar is not None:
            self.bar.stop()
            self.bar = None

    def __call__(self, phase: str, done=None, total=None) -> None:
        text = self.prefix + str(phase)
        if self.bar is not None:
            counted = done is not None and total is not None and float(total) > 0
            self.bar.update(
                self.task,
                description=escape(text),
                total=float(total) if counted else None,
                completed=float(done) if counted else 0,
                count=escape(self.counter(text, done, total)),
            )
            return
        with self.lock:
            self.current = text
            if self.showing:
                self._print()


@contextlib.contextmanager
def phases(quiet: bool, *, counter: Counter = count_text, prefix: str = "") -> Iterator[Phases | None]:
    """The ``on_phase`` callback for a command's library calls, or None when ``quiet``
    (``--json``). The rich line, on a terminal, is cleared when the block ends, error or not."""
    if quiet:
        yield None
        return
    p = Phases(counter=counter, prefix=prefix)
    p.start()
    try:
        yield p
    finally:
        p.stop()
