"""The paper's transcription criterion over whole arrays of decision points (eqs. 19-20,
docs/model.md#transcription-and-trust).

The rule itself lives once, in :mod:`trustuav.analysis.trust`: :func:`~trustuav.analysis.trust.eq19` (TTT) and
:func:`~trustuav.analysis.trust.eq20` (SSTT) already work on arrays, and
:data:`~trustuav.analysis.trust.STEADY_TOL` says when SSTT applies. This module adds only the array
form of :func:`trustuav.analysis.trust.choose_parent` and of the choice between the two criteria, with
the same conventions:

- σ is NaN for a controller that did not reach t_d (it left the envelope before), and every
  comparison with NaN is False: such a parent or child never passes;
- the **parent** is the controller with the smallest σmax(E) at t_d among those that reached
  it, the first in order on a tie; none (−1) when no controller reached t_d;
- **TTT** (eq. 19): ``σ_p(x_p(t_d)) < σ_d(x_d(t_d))``; **SSTT** (eq. 20): ``σ_p(x_a(G_p)) <
  σ_d(x_d(t_d))``;
- the criterion that **applies** at t_d is SSTT once the parent is at steady state
  (``‖x_p(t_d) − x_a(G_p)‖₂ < STEADY_TOL``), else TTT.
"""

from __future__ import annotations

import numpy as np

from ..analysis.trust import STEADY_TOL, eq19, eq20

__all__ = ["STEADY_TOL", "choose_parent", "confusion", "qualifies", "sstt", "steady", "ttt"]

ttt = eq19
sstt = eq20


def choose_parent(sigma, axis: int = -1) -> np.ndarray:
    """Index of the smallest σmax(E) along ``axis`` (the paper's parent, as
    :func:`trustuav.analysis.trust.choose_parent`), ignoring NaN; −1 where every entry is NaN."""
    s = np.asarray(sigma, float)
    none = np.all(np.isnan(s), axis=axis)
    idx = np.argmin(np.where(np.isnan(s), np.inf, s), axis=axis)
    return np.where(none, -1, idx)


def steady(parent_distance, tol: float = STEADY_TOL) -> np.ndarray:
    """The parent is at steady state at t_d, so SSTT (eq. 20) applies rather than TTT."""
    return np.asarray(parent_distance) < tol


def qualifies(ttt_, sstt_, steady_) -> np.ndarray:
    """The criterion that applies at t_d says yes: SSTT where ``steady_``, else TTT."""
    return np.where(steady_, sstt_, ttt_)


def confusion(predicted, verified) -> dict:
    """Counts, precision, recall and accuracy of boolean ``predicted`` (a criterion) against
    ``verified`` (trustable): the one definition, read by the report and the explorer."""
    p = np.asarray(predicted, bool).ravel()
    v = np.asarray(verified, bool).ravel()
    tp, fp = int(np.sum(p & v)), int(np.sum(p & ~v))
    fn, tn = int(np.sum(~p & v)), int(np.sum(~p & ~v))
    ratio = lambda a, b: None if b == 0 else a / b  # noqa: E731
    return {
        "tp": tp,
        "fp": fp,
        "fn": fn,
        "tn": tn,
        "precision": ratio(tp, tp + fp),
        "recall": ratio(tp, tp + fn),
        "accuracy": ratio(tp + tn, tp + fp + fn + tn),
    }
