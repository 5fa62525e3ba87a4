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
- :mod:`.reporting`: :func:`report`, figures and ``summary.json``;
- :mod:`.explorer`: :func:`explorer_html`, the interactive trust explorer (one offline page).
"""

import lazy_loader as _lazy

__getattr__, __dir__, __all__ = _lazy.attach(
    __name__,
    submod_attrs={
        "config": ["SweepConfig", "SweepConfigError", "SweepPlan", "load_config", "parse_config", "plan"],
        "criterion": ["choose_parent", "sstt", "ttt"],
        "explorer": ["explorer_html"],
        "reporting": ["open_result", "report", "summarize"],
        "run": ["SweepError", "SweepResult", "build_dataset", "run_sweep"],
    },
)
