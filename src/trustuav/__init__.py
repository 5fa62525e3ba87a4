"""trustuav: trustable controller switching between UAV flight control modes.

The pipeline of Ashokkumar, York & Gruber (2017), one folder per layer, each importing only
the layers below it:

- :mod:`trustuav.engine`: compiled, batched kernels (dynamics, flights, verification);
- :mod:`trustuav.model`: the aircraft, trim and linearisation;
- :mod:`trustuav.controllers`: the Controller and its design methods (LFC, robust, LQR, given);
- :mod:`trustuav.analysis`: simulation, auxiliary equilibria, monitoring and trust;
- :mod:`trustuav.synthesis`: design for trust and the FCM library;
- :mod:`trustuav.sweep`: trust maps over many initial conditions and decision times;
- :mod:`trustuav.supervisor`: the higher-level architecture and its missions;
- :mod:`trustuav.paper`: the reproduction of the paper's case study;
- :mod:`trustuav.cli`: the ``trustuav`` command.

Names are imported on first use (``lazy_loader``), so that ``import trustuav`` and the CLI's
``--help`` do not pay for JAX; JAX is configured (float64, compilation cache) by
:mod:`trustuav.engine` when it is first needed.
"""

import lazy_loader as _lazy

from ._version import __version__ as __version__

__getattr__, __dir__, __all__ = _lazy.attach(
    __name__,
    submod_attrs={
        "analysis.equilibria": ["FCM", "auxiliary_equilibrium", "classify_fcm"],
        "analysis.monitor": ["Monitor", "error_matrix", "monitor", "monitor_trajectory"],
        "analysis.simulate": ["Trajectory", "simulate", "simulate_many"],
        "analysis.trust": [
            "Candidate",
            "Transcription",
            "Verification",
            "choose_parent",
            "transcription",
            "verify_switch",
            "verify_switches",
        ],
        "certify.certificate": ["Certificate"],
        "certify.roa": ["region_of_attraction"],
        "certify.switch": [
            "Certification",
            "certify_transcription",
            "certify_verifications",
            "load_certificates",
            "proof_certificates",
        ],
        "controllers.controller": ["Controller"],
        "controllers.files": ["load_controllers", "paper_controllers", "save_controllers"],
        "controllers.methods": ["given", "lfc", "lfc_family", "lqr", "robust"],
        "controllers.poles": ["parse_poles"],
        "errors": [
            "AircraftFileError",
            "ArgumentError",
            "ControllerFileError",
            "DesignError",
            "EquilibriumError",
            "OutputError",
            "SimulationError",
            "TrimError",
            "TrustUAVError",
            "UnstableDesignWarning",
        ],
        "model.aircraft": ["Aircraft", "INPUT_NAMES", "STATE_NAMES", "load_aircraft"],
        "model.structures": ["Model"],
        "model.linearize": ["LinearModel", "linearize"],
        "model.paper_data": ["paper_reference", "paper_values", "paper_x0"],
        "model.trim": ["OperatingPoint", "trim"],
        "options": ["DEFAULT_SOLVER", "INPUT_POLICIES", "SolverOptions"],
    },
)
__all__ = sorted([*__all__, "__version__"])
