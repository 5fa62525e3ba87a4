"""trustuav: trustable controller switching between UAV flight control modes.

The pipeline of Ashokkumar, York & Gruber (2017), one module per step:

aircraft → trim → linearize → design → simulate → equilibria → monitor → trust → reproduce
"""

import jax as _jax

_jax.config.update("jax_enable_x64", True)

__version__ = "0.1.0"

from .aircraft import INPUT_NAMES, STATE_NAMES, Aircraft, load_aircraft  # noqa: E402
from .design import (  # noqa: E402
    Controller,
    given,
    lfc,
    lfc_family,
    load_controllers,
    lqr,
    paper_controllers,
    parse_poles,
    robust,
    save_controllers,
)
from .equilibria import FCM, auxiliary_equilibrium, classify_fcm  # noqa: E402
from .errors import (  # noqa: E402
    AircraftFileError,
    ControllerFileError,
    DesignError,
    EquilibriumError,
    SimulationError,
    TrimError,
    TrustUAVError,
    UnstableDesignWarning,
)
from .linearize import LinearModel, linearize  # noqa: E402
from .monitor import Monitor, error_matrix, monitor, monitor_trajectory  # noqa: E402
from .paper import paper_reference, paper_values, paper_x0  # noqa: E402
from .simulate import Trajectory, simulate  # noqa: E402
from .trim import OperatingPoint, trim  # noqa: E402
from .trust import Candidate, Transcription, Verification, transcription, verify_switch  # noqa: E402

__all__ = [
    "FCM",
    "INPUT_NAMES",
    "STATE_NAMES",
    "Aircraft",
    "AircraftFileError",
    "Candidate",
    "Controller",
    "ControllerFileError",
    "DesignError",
    "EquilibriumError",
    "LinearModel",
    "Monitor",
    "OperatingPoint",
    "SimulationError",
    "Trajectory",
    "Transcription",
    "TrimError",
    "TrustUAVError",
    "UnstableDesignWarning",
    "Verification",
    "__version__",
    "auxiliary_equilibrium",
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
    "transcription",
    "trim",
    "verify_switch",
]
