"""Autonomous parent and child FCMs (the paper's Fig. 6): a supervisor that complies with a
planner's instructions by switching controllers only where the switch verifies.

- :func:`fcm_set`: a controller set as FCMs (equilibria, γ, modes, feasibility, variants);
- :class:`Supervisor`: ``request(instruction)`` and ``step(t, x) -> u``, for any loop;
- :func:`load_mission`, :func:`run_mission`, :func:`write_outputs`: mission files.

See docs/supervisor.md. JAX is imported on first use.
"""

import lazy_loader as _lazy

__getattr__, __dir__, __all__ = _lazy.attach(
    __name__,
    submod_attrs={
        "candidates": ["Candidate", "Verification"],
        "core": ["Decision", "Settings", "Supervisor"],
        "events": ["Event"],
        "fcms": ["FCMSet", "Mode", "fcm_set"],
        "instructions": [
            "Altitude",
            "Climb",
            "Descend",
            "Gamma",
            "Hold",
            "Switch",
            "When",
            "parse_instruction",
        ],
        "mission": ["Mission", "MissionError", "MissionResult", "load_mission", "run_mission"],
        "outcomes": ["Outcome", "instruction_outcomes"],
        "report": ["read_events", "write_outputs"],
        "routes": ["Route"],
        "uncertainty": ["Variants", "sample_variants"],
    },
)
