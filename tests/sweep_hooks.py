"""Test hooks for sweeps: a chunk that fails on purpose (kept out of the package)."""

from __future__ import annotations

import os
from pathlib import Path


class FailOnce:
    """A test hook: the first time a chunk named in ``how`` runs, fail it: ``"raise"`` an
    exception, or ``"die"`` (end the worker's process at once, as a crashed worker does).
    Marker files in ``folder`` remember what happened, across processes.

    Parameters
    ----------
    folder : path
    how : dict of int to str
        Chunk index to ``"raise"`` or ``"die"``.
    """

    def __init__(self, folder, how: dict):
        self.folder, self.how = str(folder), {int(k): str(v) for k, v in how.items()}

    def __call__(self, index: int) -> None:
        if index not in self.how:
            return
        marker = Path(self.folder) / f"failed-{index}"
        try:
            fd = os.open(marker, os.O_CREAT | os.O_EXCL | os.O_WRONLY)
        except FileExistsError:
            return
        os.close(fd)
        if self.how[index] == "die":
            os._exit(1)
        raise RuntimeError(f"chunk {index} failed on purpose (test hook)")
