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

import lazy_loader as _lazy

__getattr__, __dir__, __all__ = _lazy.attach(
    __name__,
    submod_attrs={
        "_api": [
            "SwitchResult",
            "broadcast",
            "eigenvalues_blocks",
            "evaluate_blocks",
            "fly_switches",
            "run_chunked",
            "stack",
        ],
        "_config": ["cache_dir"],
        "_dynamics": ["AircraftParams", "Gains", "closed_loop", "control_law", "dynamics"],
        "_kernel": ["evaluate_batch", "flight_batch"],
        "_limits": ["apply_limits", "input_violation"],
        "_status": ["Status", "Verdict"],
        "_verify": ["SwitchMetrics", "child_batch", "reduce_batch", "switch_batch", "switch_states_batch"],
    },
)
