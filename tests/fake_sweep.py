"""A sweep's chunk without its flights, for tests of everything around the kernel (the part
store, the merge, the result file, the report's checks) that must not wait for a compile."""

from __future__ import annotations

from contextlib import contextmanager
from unittest import mock

import numpy as np

from trustuav.engine._status import Status, Verdict


def fake_chunk(problem: dict, x0, size: int, index: int, hook=None) -> dict:
    """What :func:`trustuav.sweep.run.chunk_task` returns, of the right shapes and codes: every
    controller converged (sigma 1 + sample index), every switch trustable."""
    if hook is not None:
        hook(index)
    x0 = np.asarray(x0, float)
    S, K = x0.shape[0], np.asarray(problem["x_a"]).shape[0]
    T, P = np.asarray(problem["t_d"]).size, np.asarray(problem["parent"]).size
    per_pair = lambda v, dt=float: np.full((S, T, P), v, dt)  # noqa: E731
    return {
        "solo_x": np.broadcast_to(np.asarray(problem["x_a"])[None, :, None, :], (S, K, T, 4)).copy(),
        "solo_ok": np.ones((S, K, T), bool),
        "solo_status": np.full((S, K), int(Status.OK), np.int32),
        "solo_distance": np.zeros((S, K)),
        "sigma": 1.0 + np.arange(S)[:, None, None] + np.zeros((S, K, T)),
        "verdict": per_pair(int(Verdict.TRUSTABLE), np.int32),
        "child_status": per_pair(int(Status.OK), np.int32),
        "final_distance": per_pair(0.0),
        "max_real_eig": per_pair(-1.0),
        "t_max_real_eig": per_pair(0.0),
        "t_not_hurwitz": per_pair(np.nan),
        "worst_violation": per_pair(0.0),
        "worst_input": per_pair(-1, np.int32),
        "worst_time": per_pair(np.nan),
        "max_V_K_dot": per_pair(-1.0),
        "x_stop": np.broadcast_to(
            np.asarray(problem["x_a"])[np.asarray(problem["child"])][None, None], (S, T, P, 4)
        ).copy(),
        "x0": x0,
    }


@contextmanager
def no_flights():
    """Within this block a sweep's chunks are :func:`fake_chunk` (in-process runs)."""
    with mock.patch("trustuav.sweep.run.chunk_task", fake_chunk):
        yield
