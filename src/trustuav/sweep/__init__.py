"""Sweeps: the paper's criterion against verification over many initial conditions.

``trustuav sweep CONFIG.toml --out RESULT.nc`` (docs/sweeps.md). For every initial condition
x0 of the config, each controller is flown alone once over the horizon, saved at every
decision time t_d (σmax(E) at t_d for eqs. 19-20, the parent's switch state, the controller's
own stability region); then every (parent, child) pair is switched at every t_d and the
child's flight is reduced to the engine's switch metrics. Chunks of initial conditions are
independent tasks, run in-process or on Dask, stored as they finish and merged into one
xarray Dataset written as NetCDF.

- :mod:`.config`: the configuration schema, :func:`load_config`, :func:`plan`;
- :mod:`.criterion`: the parent choice, TTT and SSTT as array code;
- :mod:`.run`: :func:`run_sweep`, the part store, the Dataset;
- :mod:`.reporting`: :func:`report`, figures and ``summary.json``.
"""

from __future__ import annotations

import importlib

_NAMES = {
    "SweepConfig": "config",
    "SweepConfigError": "config",
    "SweepPlan": "config",
    "load_config": "config",
    "parse_config": "config",
    "plan": "config",
    "choose_parent": "criterion",
    "ttt": "criterion",
    "sstt": "criterion",
    "SweepError": "run",
    "SweepResult": "run",
    "run_sweep": "run",
    "build_dataset": "run",
    "report": "reporting",
    "open_result": "reporting",
    "summarize": "reporting",
}

__all__ = sorted(_NAMES)


def __getattr__(name: str):
    if name in _NAMES:
        return getattr(importlib.import_module(f"{__name__}.{_NAMES[name]}"), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
