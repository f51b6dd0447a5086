"""robust_oco_cert: certified robustness margins for OCO disturbance-rejection controllers.

Implements and extends Lai & Seiler, "Robust Online Convex Optimization for Disturbance
Rejection" (arXiv:2405.07037). The names below follow the pipeline: the plant, its
interconnection with the baseline and estimator, the norms, the certificate, the controller,
the simulation and the validation. Everything else lives in the module of its concept
(``robust_oco_cert.kyp``, ``robust_oco_cert.dscales``, ``robust_oco_cert.exceptions``, ...).
"""

from __future__ import annotations

from .boundary import stability_boundary
from .certificate import Certificate
from .examples import flexible_structure, lai_seiler
from .exceptions import (
    DimensionError,
    InputError,
    NotStabilizingError,
    RobustOCOError,
    SolverError,
    UnstableSystemError,
)
from .hinf import hinf_norm
from .joint_spectral_radius import jsr
from .learners import DisturbanceController, FIRController, LMSController, RLSController
from .lft import Estimator, Interconnection, build_lft
from .norms import linf_induced_norm
from .oco import OCOController
from .projections import project_linf_ball, project_spectral_ball
from .report import MarginReport, certify_margin
from .reproduce import reproduce
from .safety_filter import SafetyFilter
from .search import BetaResult, certify, known_delta_beta, max_beta, small_gain
from .simulate import beta_sweep, simulate
from .systems import DiscreteSystem, as_plant, as_system, markov
from .validate import validate_certificate
from .weights import fit_uncertainty_weight

__version__ = "0.1.0"

__all__ = [
    # the plant
    "DiscreteSystem",
    "as_plant",
    "as_system",
    "markov",
    # the interconnection P (baseline, estimator)
    "build_lft",
    "Estimator",
    "Interconnection",
    # norms
    "linf_induced_norm",
    "hinf_norm",
    "fit_uncertainty_weight",
    # certificates
    "certify_margin",
    "MarginReport",
    "max_beta",
    "BetaResult",
    "certify",
    "small_gain",
    "known_delta_beta",
    "Certificate",
    # the controller
    "OCOController",
    "project_linf_ball",
    "project_spectral_ball",
    "DisturbanceController",
    "FIRController",
    "RLSController",
    "LMSController",
    "SafetyFilter",
    # simulation
    "simulate",
    "beta_sweep",
    # validation
    "validate_certificate",
    "stability_boundary",
    "jsr",
    "reproduce",
    "lai_seiler",
    "flexible_structure",
    # errors (all of them in robust_oco_cert.exceptions)
    "RobustOCOError",
    "InputError",
    "DimensionError",
    "NotStabilizingError",
    "UnstableSystemError",
    "SolverError",
]
