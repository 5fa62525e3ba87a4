"""The base of the supervisor's typed records (candidates, routes, events): a frozen dataclass
whose :meth:`~Record.to_dict` is the JSON object the log writes, and which reads, key by key,
as that object (``record["reason"]``, ``record.get("id")``), so code written against the
log's dicts reads the records unchanged."""

from __future__ import annotations

from collections.abc import Mapping
from functools import cached_property


def plain(v):
    """``v`` with every record in it (in lists and dicts too) as its :meth:`Record.to_dict`."""
    if isinstance(v, Record):
        return v.to_dict()
    if isinstance(v, (list, tuple)):
        return [plain(w) for w in v]
    if isinstance(v, Mapping):
        return {k: plain(w) for k, w in v.items()}
    return v


class Record(Mapping):
    """A read-only mapping view of :meth:`to_dict` for frozen dataclasses (subclasses define
    ``to_dict`` and are ``@dataclass(frozen=True)``; equality stays the dataclass's)."""

    def to_dict(self) -> dict:  # pragma: no cover - every subclass defines it
        raise NotImplementedError

    @cached_property
    def _view(self) -> dict:
        return self.to_dict()

    def __getitem__(self, key):
        return self._view[key]

    def __iter__(self):
        return iter(self._view)

    def __len__(self) -> int:
        return len(self._view)
