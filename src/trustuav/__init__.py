"""trustuav: trustable controller switching between UAV flight control modes.

The pipeline of Ashokkumar, York & Gruber (2017), one module per step:

aircraft → trim → linearize → design → simulate → equilibria → monitor → trust → reproduce
"""

import importlib as _importlib

__version__ = "0.1.0"

# Names are imported on first use (PEP 562), so that ``import trustuav`` and the CLI's
# ``--help`` do not pay for JAX; JAX is configured (float64, compilation cache) by
# ``trustuav.engine`` when it is first needed.
_LAZY = {
    "INPUT_NAMES": "aircraft",
    "STATE_NAMES": "aircraft",
    "Aircraft": "aircraft",
    "load_aircraft": "aircraft",
    "Controller": "design",
    "given": "design",
    "lfc": "design",
    "lfc_family": "design",
    "load_controllers": "design",
    "lqr": "design",
    "paper_controllers": "design",
    "parse_poles": "design",
    "robust": "design",
    "save_controllers": "design",
    "FCM": "equilibria",
    "auxiliary_equilibrium": "equilibria",
    "classify_fcm": "equilibria",
    "AircraftFileError": "errors",
    "ArgumentError": "errors",
    "OutputError": "errors",
    "ControllerFileError": "errors",
    "DesignError": "errors",
    "EquilibriumError": "errors",
    "SimulationError": "errors",
    "TrimError": "errors",
    "TrustUAVError": "errors",
    "UnstableDesignWarning": "errors",
    "LinearModel": "linearize",
    "linearize": "linearize",
    "Monitor": "monitor",
    "error_matrix": "monitor",
    "monitor": "monitor",
    "monitor_trajectory": "monitor",
    "paper_reference": "paper",
    "paper_values": "paper",
    "paper_x0": "paper",
    "Trajectory": "simulate",
    "simulate": "simulate",
    "simulate_many": "simulate",
    "OperatingPoint": "trim",
    "trim": "trim",
    "Candidate": "trust",
    "Transcription": "trust",
    "Verification": "trust",
    "transcription": "trust",
    "verify_switch": "trust",
    "verify_switches": "trust",
    "choose_parent": "trust",
}


# Four functions share their module's name. Importing the module binds the module to the
# package attribute, so these are bound eagerly (none of the four imports JAX at load).
from .linearize import linearize  # noqa: E402
from .monitor import monitor  # noqa: E402
from .simulate import simulate  # noqa: E402
from .trim import trim  # noqa: E402


def __getattr__(name: str):
    if name in _LAZY:
        value = getattr(_importlib.import_module(f"{__name__}.{_LAZY[name]}"), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__():
    return sorted(__all__)


__all__ = [
    "FCM",
    "INPUT_NAMES",
    "STATE_NAMES",
    "Aircraft",
    "AircraftFileError",
    "ArgumentError",
    "Candidate",
    "Controller",
    "ControllerFileError",
    "DesignError",
    "EquilibriumError",
    "LinearModel",
    "Monitor",
    "OperatingPoint",
    "OutputError",
    "SimulationError",
    "Trajectory",
    "Transcription",
    "TrimError",
    "TrustUAVError",
    "UnstableDesignWarning",
    "Verification",
    "__version__",
    "auxiliary_equilibrium",
    "choose_parent",
    "classify_fcm",
    "error_matrix",
    "given",
    "lfc",
    "lfc_family",
    "linearize",
    "load_aircraft",
    "load_controllers",
    "lqr",
    "monitor",
    "monitor_trajectory",
    "paper_controllers",
    "paper_reference",
    "paper_values",
    "paper_x0",
    "parse_poles",
    "robust",
    "save_controllers",
    "simulate",
    "simulate_many",
    "transcription",
    "trim",
    "verify_switch",
    "verify_switches",
]
