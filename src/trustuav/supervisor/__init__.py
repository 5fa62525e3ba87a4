"""Autonomous parent and child FCMs (the paper's Fig. 6): a supervisor that complies with a
planner's instructions by switching controllers only where the switch verifies.

- :func:`fcm_set`: a controller set as FCMs (equilibria, γ, modes, feasibility, variants);
- :class:`Supervisor`: ``request(instruction)`` and ``step(t, x) -> u``, for any loop;
- :func:`load_mission`, :func:`run_mission`, :func:`write_outputs`: mission files.

See docs/supervisor.md. JAX is imported on first use.
"""

from __future__ import annotations

import importlib

_NAMES = {
    "FCMSet": "fcms",
    "Mode": "fcms",
    "fcm_set": "fcms",
    "Settings": "core",
    "Supervisor": "core",
    "Decision": "core",
    "parse_instruction": "instructions",
    "Climb": "instructions",
    "Descend": "instructions",
    "Hold": "instructions",
    "Gamma": "instructions",
    "Altitude": "instructions",
    "Switch": "instructions",
    "When": "instructions",
    "Variants": "uncertainty",
    "sample_variants": "uncertainty",
    "Mission": "mission",
    "MissionError": "mission",
    "MissionResult": "mission",
    "load_mission": "mission",
    "run_mission": "mission",
    "write_outputs": "report",
    "read_events": "report",
}

__all__ = sorted(_NAMES)


def __getattr__(name: str):
    if name in _NAMES:
        return getattr(importlib.import_module(f"{__name__}.{_NAMES[name]}"), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
