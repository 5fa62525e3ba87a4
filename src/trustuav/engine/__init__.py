"""The compiled, batched flight engine.

A pure kernel turns data into arrays: the aircraft's parameters (a pytree), controllers
(gain, x_ref, u_ref as arrays), initial states, decision times, horizons and output times go
in; fixed-shape states, integer status codes and trust metrics come out. A single flight is
a batch of one, and one process compiles each kernel once per problem shape.

- :mod:`~trustuav.engine._dynamics`: ``dynamics(params, x, u)``, the closed loop and the
  control law ``u = u_ref − G (x − x_ref)``, written once;
- :mod:`~trustuav.engine._kernel`: :func:`flight_batch` (diffrax, events for the envelope
  and the run's bounds) and :func:`evaluate_batch` (A_G(x), σmax(E), Krasovskii terms);
- :mod:`~trustuav.engine._verify`: switch metrics and the :class:`Verdict` code;
- :mod:`~trustuav.engine._api`: host-side helpers (:func:`fly_switches`, batching).

JAX is imported when a name here is first used, not at ``import trustuav``.
"""

from __future__ import annotations

import importlib

_NAMES = {
    "AircraftParams": "_dynamics",
    "Gains": "_dynamics",
    "control_law": "_dynamics",
    "dynamics": "_dynamics",
    "closed_loop": "_dynamics",
    "apply_limits": "_limits",
    "input_violation": "_limits",
    "Status": "_status",
    "Verdict": "_status",
    "flight_batch": "_kernel",
    "evaluate_batch": "_kernel",
    "child_batch": "_verify",
    "switch_batch": "_verify",
    "switch_states_batch": "_verify",
    "reduce_batch": "_verify",
    "evaluate_blocks": "_api",
    "eigenvalues_blocks": "_api",
    "SwitchMetrics": "_verify",
    "SwitchResult": "_api",
    "fly_switches": "_api",
    "broadcast": "_api",
    "stack": "_api",
    "run_chunked": "_api",
    "cache_dir": "_config",
}

__all__ = sorted(_NAMES)


def __getattr__(name: str):
    if name in _NAMES:
        return getattr(importlib.import_module(f"{__name__}.{_NAMES[name]}"), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
