"""Routing of bad input: every public entry point sends each argument through its rule.

The rules themselves (finite arrays, matrices, nonnegative and positive reals, counts, options,
systems and plants, norm tolerances) are tested once, against the whole hostile catalogue, in
``test_input_rules.py``. Here :data:`TEMPLATES` holds one valid call per public function and
the kind of each of its arguments, and :data:`BAD` one representative value per way an
argument of that kind can be wrong, with the error it must raise. Every combination is one
test (id ``function-argument-way``): the call raises that error, early, and its message names
the argument. Semantic refusals (continuous time, unstable or non-stabilising systems) and the
size limits that keep a call from exhausting memory or time follow at the end.
"""

from __future__ import annotations

import math
import re
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from typing import Any

import control
import cvxpy as cp
import numpy as np
import pytest
import scipy.signal

import robust_oco_cert as roc
from robust_oco_cert import (
    Certificate,
    DimensionError,
    InputError,
    NotStabilizingError,
    UnstableSystemError,
)
from robust_oco_cert.exceptions import CertificateFormatError, ContinuousTimeError
from robust_oco_cert.oco import MAX_H
from robust_oco_cert.simulate import random_disturbance, sinusoid_disturbance, step_disturbance

# ---------------------------------------------------------------------------------------------
# fixtures shared by the templates (valid values)
# ---------------------------------------------------------------------------------------------

G = roc.DiscreteSystem([[0.5]], [[1.0]], [[1.0]], [[0.0]])
LFT = roc.build_lft((0.9, 0.1), 0.15)
CTRL = roc.OCOController((0.9, 0.1), 0.15, H=1, eta=5e-4, Q=1.0, R=0.1, beta=1.0)
CERT = roc.max_beta(LFT, 1.0).certificate
NB = roc.linf_induced_norm(LFT.P11)

_CT = control.tf([1.0], [1.0, 1.0])

#: kind of argument -> way it is wrong -> (value, error it must raise, text the message must
#: hold besides the argument's name or None).
BAD: dict[str, dict[str, tuple[Any, type[Exception], str | None]]] = {
    "system": {"not-numeric": ("abc", InputError, None),
               "not-finite": (np.array([[np.nan]]), InputError, "finite"),
               "not-2d": (np.zeros((2, 2, 2)), DimensionError, None),
               "continuous-time": (_CT, ContinuousTimeError, "sample_system")},
    "plant": {"not-numeric": ("abc", InputError, None),
              "not-finite": ((math.nan, 0.1), InputError, "finite"),
              "wrong-shape": ((np.ones((2, 3)), 1.0), DimensionError, None),
              "not-a-pair": ((0.9, 0.1, 0.15), InputError, "tuple"),
              "output-not-state": (roc.DiscreteSystem([[0.5]], [[1.0]], [[2.0]], [[0.0]]),
                                   InputError, "state"),
              "continuous-time": (_CT, ContinuousTimeError, "sample_system")},
    "matrix": {"not-numeric": ("abc", InputError, None),
               "not-finite": (np.array([[np.nan]]), InputError, "finite"),
               "complex": (np.array([[1j]]), InputError, "real"),
               "not-2d": (np.zeros((2, 2, 2)), DimensionError, None)},
    "nonneg": {"negative": (-1.0, InputError, None), "nan": (math.nan, InputError, None),
               "infinite": (math.inf, InputError, None), "string": ("1.0", InputError, None)},
    "nonneg_inf": {"negative": (-1.0, InputError, None), "nan": (math.nan, InputError, None),
                   "string": ("1.0", InputError, None)},
    "positive": {"zero": (0.0, InputError, None), "negative": (-1.0, InputError, None),
                 "nan": (math.nan, InputError, None), "infinite": (math.inf, InputError, None),
                 "string": ("1.0", InputError, None)},
    "fraction": {"zero": (0.0, InputError, None), "negative": (-1.0, InputError, None),
                 "nan": (math.nan, InputError, None), "string": ("abc", InputError, None)},
    "tolerance": {"zero": (0.0, InputError, None), "negative": (-1.0, InputError, None),
                  "nan": (math.nan, InputError, None), "string": ("abc", InputError, None)},
    "count": {"zero": (0, InputError, None), "fraction": (0.5, InputError, None),
              "string": ("10", InputError, None), "nan": (math.nan, InputError, None)},
    "big_count": {"zero": (0, InputError, None), "fraction": (0.5, InputError, None),
                  "string": ("10", InputError, None), "too-large": (10**15, InputError, None)},
    "option": {"unknown": ("no-such-option", InputError, None), "none": (None, InputError, None),
               "list": ([1.0, 2.0], InputError, None)},
    "lft": {"none": (None, InputError, None), "string": ("abc", InputError, None),
            "system": (G, InputError, None)},
    "estimator": {"string": ("abc", InputError, None), "system": (G, InputError, None)},
    "flag": {"string": ("no", InputError, "True or False"), "none": (None, InputError, None),
             "number": (1.5, InputError, None)},
    "seed": {"negative": (-1, InputError, None), "fraction": (0.5, InputError, None),
             "string": ("abc", InputError, None)},
    "gains": {"not-numeric": ("abc", InputError, None),
              "not-finite": (np.array([[np.nan]]), InputError, None),
              "complex": (np.array([[1j]]), InputError, None)},
    "gain_seq": {"not-numeric": ("abc", InputError, None),
                 "not-finite": (np.array([[np.nan]]), InputError, None),
                 "empty": (np.zeros((0, 0)), DimensionError, None)},
    "real": {"nan": (math.nan, InputError, None), "infinite": (math.inf, InputError, None),
             "string": ("abc", InputError, None)},
    "controller": {"none": (None, InputError, None), "system": (G, InputError, None)},
    "betas": {"negative": ([-1.0], InputError, None), "not-finite": ([math.nan], InputError, None),
              "empty": ([], InputError, None)},
    "disturbance": {"unknown": ("no-such-option", InputError, None),
                    "not-finite": (np.array([[np.nan]]), InputError, None),
                    "not-2d": (np.zeros((2, 2, 2)), DimensionError, None)},
    "plants": {"string": ("abc", InputError, "mapping"), "list": ([1.0, 2.0], InputError,
                                                                  "mapping")},
    "norm_bound": {"string": ("abc", InputError, "NormBound"),
                   "array": (np.ones((2, 2)), InputError, "NormBound")},
    "json": {"not-json": ("abc", CertificateFormatError, None),
             "not-text": (math.nan, CertificateFormatError, None),
             "nested": ("[" * 100_000 + "]" * 100_000, CertificateFormatError, "nested")},
}


@dataclass(frozen=True)
class Template:
    """One valid call of a public function and the kind of each mutable parameter."""

    name: str
    fn: Callable[..., Any]
    valid: dict[str, Any]
    kinds: dict[str, str]
    #: the name an error message uses for an argument, where it is not the argument's own
    names: dict[str, str] = field(default_factory=dict)


def _T(name: str, fn: Callable[..., Any], valid: dict[str, Any], kinds: dict[str, str],
       names: dict[str, str] | None = None) -> Template:
    return Template(name, fn, valid, kinds, names or {})


TEMPLATES: list[Template] = [
    # systems
    _T("DiscreteSystem", roc.DiscreteSystem,
       {"A": [[0.5]], "B": [[1.0]], "C": [[1.0]], "D": [[0.0]], "dt": 1.0},
       {"A": "matrix", "B": "matrix", "C": "matrix", "D": "matrix", "dt": "positive"}),
    _T("as_system", roc.as_system, {"obj": G}, {"obj": "system"}, {"obj": "system"}),
    _T("markov", roc.markov, {"sys": G, "n": 5},
       {"sys": "system", "n": "big_count"}),
    _T("series", roc.systems.series, {"first": G, "second": G},
       {"first": "system", "second": "system"}),
    _T("spectral_radius", roc.systems.spectral_radius, {"A": [[0.5]]}, {"A": "matrix"}),
    # norms
    _T("linf_induced_norm", roc.linf_induced_norm,
       {"sys": G, "rtol": 1e-9, "max_horizon": 1000, "tail": "common"},
       {"sys": "system", "rtol": "tolerance", "max_horizon": "count", "tail": "option"}),
    _T("hinf_norm", roc.hinf_norm, {"sys": G, "rtol": 1e-6},
       {"sys": "system", "rtol": "fraction?"}),
    # lft
    _T("build_lft", roc.build_lft, {"plant": (0.9, 0.1), "K": 0.15, "estimator": None},
       {"plant": "plant", "K": "system", "estimator": "estimator"}),
    _T("Estimator", roc.Estimator,
       {"Ae": [[0.0]], "Be1": [[-0.9]], "Be2": [[-0.1]], "Ce": [[1.0]], "De1": [[1.0]],
        "De2": [[0.0]]},
       {"Ae": "matrix", "Be1": "matrix", "Be2": "matrix", "Ce": "matrix", "De1": "matrix",
        "De2": "matrix"}),
    _T("as_baseline", roc.lft.as_baseline, {"K": 0.15, "nx": 1, "nu": 1},
       {"K": "system", "nx": "count", "nu": "count"}),
    _T("closed_loop_with_delta", roc.lft.closed_loop_with_delta,
       {"lft": LFT, "uncertainty": 0.1, "require_stable": True},
       {"lft": "lft", "uncertainty": "system", "require_stable": "flag"}),
    # certify
    _T("small_gain", roc.small_gain, {"lft": LFT, "delta": 0.1, "beta": 0.5, "rtol": 1e-9},
       {"lft": "lft", "delta": "nonneg", "beta": "nonneg_inf", "rtol": "tolerance"}),
    _T("certify", roc.certify,
       {"lft": LFT, "delta": 1.0, "beta": 1.0, "method": "perron", "rtol": 1e-9,
        "norm_bound": None},
       {"lft": "lft", "delta": "nonneg", "beta": "nonneg_inf", "method": "option?",
        "rtol": "tolerance", "norm_bound": "norm_bound?"}),
    _T("max_beta", roc.max_beta,
       {"lft": LFT, "delta": 1.0, "method": "perron", "rtol": 1e-9, "strictness": 1e-9,
        "delta_lower": None, "norm_bound": NB},
       {"lft": "lft", "delta": "nonneg", "method": "option?", "rtol": "tolerance",
        "strictness": "fraction?", "delta_lower": "nonneg?", "norm_bound": "norm_bound?"}),
    _T("max_beta_lp", roc.max_beta,
       {"lft": LFT, "delta": 1.0, "method": "lp", "solver": "CLARABEL", "norm_bound": NB},
       {"solver": "option?"}),
    _T("known_delta_beta", roc.known_delta_beta,
       {"lft": LFT, "uncertainty": 0.1, "rtol": 1e-9, "strictness": 1e-9},
       {"lft": "lft", "uncertainty": "system", "rtol": "tolerance", "strictness": "fraction?"}),
    _T("certify_margin", roc.certify_margin,
       {"plant": (0.9, 0.1), "K": 0.15, "delta": 1.0, "uncertainty": None, "estimator": None,
        "method": "perron", "rtol": 1e-9, "strictness": 1e-9},
       {"plant": "plant", "K": "system", "delta": "nonneg", "uncertainty": "system?",
        "estimator": "estimator", "method": "option?", "rtol": "tolerance",
        "strictness": "fraction?"}),
    _T("fir_induced_norm", roc.fir.fir_induced_norm, {"M_seq": np.ones((3, 1, 2))},
       {"M_seq": "gain_seq"}),
    _T("fir_worst_case_input", roc.fir.fir_worst_case_input, {"M_seq": np.ones((3, 1, 2)), "nx": 1},
       {"M_seq": "gain_seq", "nx": "count"}),
    # projections
    _T("induced_inf_norm", roc.projections.induced_inf_norm, {"M": np.ones((2, 3))},
       {"M": "gains"}),
    _T("project_linf_ball", roc.project_linf_ball,
       {"M": np.ones((2, 3)), "beta": 1.0, "method": "exact"},
       {"M": "gains", "beta": "nonneg_inf", "method": "option"}),
    # project_rows_l1 is left out on purpose: it is documented as the unchecked kernel of
    # project_linf_ball for the simulator's hot loop ("without any input checks")
    _T("project_spectral_ball", roc.project_spectral_ball, {"M": np.ones((2, 3)), "beta": 1.0},
       {"M": "gains", "beta": "nonneg_inf"}),
    # oco and simulation
    _T("OCOController", roc.OCOController,
       {"plant": (0.9, 0.1), "K": 0.15, "H": 1, "eta": 5e-4, "Q": 1.0, "R": 0.1, "beta": 1.0,
        "projection": "exact", "estimator": None, "ideal_index": "consistent", "M0": None,
        "learn": True},
       {"plant": "plant", "K": "system", "H": "big_count", "eta": "positive",
        "Q": "matrix", "R": "matrix", "beta": "nonneg_inf", "projection": "option",
        "estimator": "estimator", "ideal_index": "option", "M0": "matrix?", "learn": "flag"}),
    _T("simulate", roc.simulate,
       {"controller": CTRL, "uncertainty": None, "disturbance": "step", "T": 20, "seed": None,
        "divergence_threshold": 1e6, "engine": "auto"},
       {"controller": "controller", "uncertainty": "system?", "disturbance": "disturbance",
        "T": "big_count?", "divergence_threshold": "positive", "engine": "option"}),
    _T("simulate_random", roc.simulate,
       {"controller": CTRL, "disturbance": "random", "T": 20, "seed": 0}, {"seed": "seed"}),
    _T("beta_sweep", roc.beta_sweep,
       {"controller": CTRL, "betas": [0.0, 1.0], "plants": None, "disturbance": "step",
        "T": 20, "divergence_threshold": 1e6, "progress": False},
       {"controller": "controller", "betas": "betas", "plants": "plants?",
        "disturbance": "disturbance", "T": "big_count?", "divergence_threshold": "positive",
        "progress": "flag"}),
    _T("step_disturbance", step_disturbance,
       {"T": 10, "amplitude": 1.0, "switch": None, "nu": 1},
       {"T": "big_count", "amplitude": "real", "nu": "count"}),
    _T("sinusoid_disturbance", sinusoid_disturbance,
       {"T": 10, "amplitude": 1.0, "period": 4.0, "phase": 0.0, "nu": 1},
       {"T": "big_count", "period": "positive", "nu": "count"}),
    _T("random_disturbance", random_disturbance, {"T": 10, "seed": 0, "scale": 1.0, "nu": 1},
       {"T": "big_count", "seed": "seed", "scale": "positive", "nu": "count"}),
    # examples
    _T("lai_seiler", roc.lai_seiler, {"realization": "output"}, {"realization": "option"}),
    # the l2 and structured certificates, validation
    _T("certify_margin_l2", roc.certify_margin,
       {"plant": (0.9, 0.1), "K": 0.15, "delta": 1.0, "norm": "l2", "H": 1},
       {"norm": "option", "H": "count?"}),
    _T("lmi_beta_search", roc.kyp_search.lmi_beta_search,
       {"lft": LFT, "delta_l2": 1.0, "H": 1, "rtol": 1e-6, "beta_max": 1e6,
        "solver": "CLARABEL"},
       {"lft": "lft", "delta_l2": "nonneg", "H": "count", "rtol": "fraction",
        "beta_max": "positive", "solver": "option"}),
    _T("scaled_norm_l2", roc.kyp_search.scaled_norm_l2, {"lft": LFT, "delta_l2": 1.0, "beta": 0.5},
       {"lft": "lft", "delta_l2": "nonneg", "beta": "nonneg"}),
    _T("known_delta_beta_l2", roc.known_delta_beta, {"lft": LFT, "uncertainty": 0.1,
                                                     "norm": "l2"},
       {"lft": "lft", "uncertainty": "system", "norm": "option"}),
    _T("max_beta_blocks", roc.max_beta,
       {"lft": LFT, "delta": 1.0, "blocks": [1], "rtol": 1e-9, "method": "perron"},
       {"lft": "lft", "delta": "nonneg", "rtol": "tolerance", "method": "option?"}),
    _T("structured_beta", roc.structured_linf.structured_beta,
       {"N_upper": NB.entrywise_upper, "row_blocks": [[0], [1]], "col_blocks": [[0], [1]],
        "scales": [1.0], "method": "perron", "margin": 1e-9},
       {"N_upper": "matrix", "scales": "gain_seq", "method": "option", "margin": "fraction"}),
    _T("fir_ltv_l2_bound", roc.fir.fir_ltv_l2_bound, {"gains": np.ones((3, 1, 2)), "H": 2},
       {"gains": "gain_seq", "H": "count"}),
    _T("fit_uncertainty_weight", roc.fit_uncertainty_weight,
       {"uncertainty": roc.lai_seiler().Delta, "kind": "minimum_phase", "norm": "l2",
        "grid_points": 2001},
       {"uncertainty": "system", "kind": "option", "norm": "option", "grid_points": "count"}),
    _T("validate_certificate", roc.validate_certificate,
       {"plant": (0.9, 0.1), "K": 0.15, "beta": 0.5, "delta": 0.5, "T": 200, "n_random": 2,
        "n_periodic": 1, "max_products": 16, "search_above": False, "seed": 0},
       {"plant": "plant", "K": "system", "beta": "nonneg", "delta": "nonneg?",
        "T": "big_count", "max_products": "count", "seed": "seed",
        "search_above": "flag"}),
    # Certificate parsing
    _T("Certificate.from_json", Certificate.from_json, {"text": CERT.to_json()},
       {"text": "json"}, {"text": "certificate"}),
]


def _cases() -> Iterator[Any]:
    for t in TEMPLATES:
        for param, kind in t.kinds.items():
            optional = kind.endswith("?")  # None is a valid value of the argument
            for way, (value, _, _) in BAD[kind.rstrip("?")].items():
                if optional and value is None:
                    continue
                yield pytest.param(t, param, kind.rstrip("?"), way,
                                   id=f"{t.name}-{param}-{way}")


@pytest.mark.parametrize("template, param, kind, way", list(_cases()))
def test_bad_argument_raises_the_rule_error_naming_it(template: Template, param: str, kind: str,
                                                      way: str) -> None:
    value, exc, text = BAD[kind][way]
    kwargs = dict(template.valid)
    kwargs[param] = value
    with pytest.raises(exc) as info:
        template.fn(**kwargs)
    message, name = str(info.value), template.names.get(param, param)
    assert re.search(rf"(^|\W){re.escape(name)}\b", message), f"{name} is not named: {message}"
    if text is not None:
        assert text in message, message


@pytest.mark.parametrize("template", TEMPLATES, ids=[t.name for t in TEMPLATES])
def test_templates_are_valid_calls(template: Template) -> None:
    template.fn(**template.valid)


# ---------------------------------------------------------------------------------------------
# semantic errors: continuous time, unstable plants, non-stabilising gains
# ---------------------------------------------------------------------------------------------

CT_SYSTEMS = [control.tf([1.0], [1.0, 1.0]), control.ss(-1.0, 1.0, 1.0, 0.0),
              scipy.signal.lti([1.0], [1.0, 1.0]), scipy.signal.StateSpace(-1.0, 1.0, 1.0, 0.0)]


@pytest.mark.parametrize("ct", CT_SYSTEMS, ids=["control.tf", "control.ss", "scipy.lti",
                                                "scipy.ss"])
@pytest.mark.parametrize("call", [
    lambda ct: roc.as_system(ct),
    lambda ct: roc.linf_induced_norm(ct),
    lambda ct: roc.hinf_norm(ct),
    lambda ct: roc.build_lft((0.9, 0.1), ct),
    lambda ct: roc.OCOController((0.9, 0.1), ct, H=1, eta=1e-3, Q=1.0, R=0.1),
    lambda ct: roc.lft.closed_loop_with_delta(LFT, ct),
    lambda ct: roc.known_delta_beta(LFT, ct),
    lambda ct: roc.certify_margin((0.9, 0.1), 0.15, uncertainty=ct),
    lambda ct: roc.simulate(CTRL, uncertainty=ct, T=10),
    lambda ct: roc.beta_sweep(CTRL, [0.0], plants={"x": ct}, T=10),
], ids=["as_system", "linf_induced_norm", "hinf_norm", "build_lft-K", "OCOController-K",
        "closed_loop_with_delta",
        "known_delta_beta", "certify_margin-Delta", "simulate-Delta", "beta_sweep-plants"])
def test_continuous_time_is_refused_with_the_fix(call, ct):
    with pytest.raises(ContinuousTimeError) as info:
        call(ct)
    assert "sample_system" in str(info.value) or "cont2discrete" in str(info.value)


@pytest.mark.parametrize("call, exc, match", [
    (lambda: roc.build_lft((0.9, 0.1), -5.0), NotStabilizingError, r"eigenvalue 1\.4"),
    (lambda: roc.build_lft((2.0, 1.0), 0.0), NotStabilizingError, "eigenvalue 2"),
    (lambda: roc.build_lft((0.9, 0.1), ([[2.0]], [[1.0]], [[1.0]], [[0.15]])),
     NotStabilizingError, "K\\(z\\)"),
    (lambda: roc.certify_margin((2.0, 1.0), 0.5, delta=0.1), NotStabilizingError, "eigenvalue"),
    (lambda: roc.OCOController((0.9, 0.1), -5.0, H=1, eta=1e-3, Q=1.0, R=0.1),
     NotStabilizingError, "eigenvalue"),
    (lambda: roc.OCOController((0.9, 0.1), ([[2.0]], [[1.0]], [[1.0]], [[0.15]]), H=1, eta=1e-3,
                               Q=1.0, R=0.1),
     NotStabilizingError, "eigenvalue 1\\.9.* K\\(z\\)"),
    (lambda: roc.Estimator([[1.5]], [[1.0]], [[1.0]], [[1.0]], [[1.0]], [[0.0]]),
     UnstableSystemError, "Ae is not Schur"),
    (lambda: roc.linf_induced_norm(([[1.2]], [[1.0]], [[1.0]], [[0.0]])), UnstableSystemError,
     "not stable"),
    (lambda: roc.known_delta_beta(LFT, -50.0), UnstableSystemError, "true plant"),
    (lambda: roc.certify_margin((0.9, 0.1), 0.15, uncertainty=([[1.5]], [[1.0]], [[1.0]], [[0.0]])),
     UnstableSystemError, "not stable"),
    (lambda: roc.lft.closed_loop_with_delta(LFT, -50.0), UnstableSystemError, "eigenvalue"),
])
def test_unstable_and_non_stabilising(call, exc, match):
    with pytest.raises(exc, match=match):
        call()


def test_unstable_plant_with_stabilising_gain_is_fine():
    rep = roc.certify_margin((1.5, 1.0), 1.0, delta=0.1)  # A - B K = 0.5
    assert rep.certified and rep.certificate.verify()


# ---------------------------------------------------------------------------------------------
# size limits (a call that would exhaust memory or never return is refused before it starts)
# and arguments a path cannot honour
# ---------------------------------------------------------------------------------------------

_LIMITS: list[tuple[str, Callable[[], Any], str]] = [
    ("markov-n", lambda: roc.markov(G, 10**12), "GiB"),
    ("OCOController-H", lambda: roc.OCOController((0.9, 0.1), 0.15, H=MAX_H + 1, eta=5e-4,
                                                  Q=1.0, R=0.1), f"at most {MAX_H}"),
    ("simulate-T", lambda: roc.simulate(CTRL, T=10**15), "too large"),
    ("beta_sweep-T", lambda: roc.beta_sweep(CTRL, [0.0], T=10**15), "too large"),
    ("random_disturbance-T", lambda: random_disturbance(10**15, seed=0), "too large"),
    ("sinusoid_disturbance-T", lambda: sinusoid_disturbance(10**15), "too large"),
    ("step_disturbance-T", lambda: step_disturbance(10**15), "too large"),
    ("lmi_beta_search-H", lambda: roc.kyp_search.lmi_beta_search(LFT, 1.0, H=10**400),
     "H"),
    ("certify_margin_l2-H", lambda: roc.certify_margin((0.9, 0.1), 0.15, delta=1.0, norm="l2",
                                                      H=10**400), "H"),
    ("validate_certificate-max_products",
     lambda: roc.validate_certificate((0.9, 0.1), 0.15, beta=0.5, delta=0.5,
                                      max_products=10**400), "too large"),
    ("validate_certificate-n_random",
     lambda: roc.validate_certificate((0.9, 0.1), 0.15, beta=0.5, delta=0.5, n_random=10**12),
     "too large"),
    ("random_disturbance-seed-None", lambda: random_disturbance(10, seed=None), "explicitly"),
    ("structured_beta-margin-1", lambda: roc.structured_linf.structured_beta(
        NB.entrywise_upper, [[0], [1]], [[0], [1]], [1.0], margin=1.0), "margin must be in"),
    ("fit_uncertainty_weight-grid_points-None",
     lambda: roc.fit_uncertainty_weight(roc.lai_seiler().Delta, grid_points=None),
     "grid_points"),
]


@pytest.mark.parametrize("call, match", [(c, m) for _, c, m in _LIMITS],
                         ids=[i for i, _, _ in _LIMITS])
def test_limits_are_refused_before_the_work(call: Callable[[], Any], match: str) -> None:
    with pytest.raises(InputError, match=match):
        call()


@pytest.mark.parametrize("M", [np.zeros((2, 0, 3)), np.zeros((2, 1, 0))])
def test_gain_sequences_without_rows_or_columns(M):
    with pytest.raises(DimensionError, match="non-empty"):
        roc.fir.fir_worst_case_input(M, 1)
    with pytest.raises(DimensionError, match="non-empty"):
        roc.fir.fir_induced_norm(M)


@pytest.mark.parametrize("strictness", [1.0, math.inf])
def test_strictness_at_or_above_one_is_refused(strictness):
    with pytest.raises(InputError, match="strictness"):
        roc.known_delta_beta(LFT, 0.1, strictness=strictness)
    with pytest.raises(InputError, match="strictness"):
        roc.max_beta(LFT, 1.0, strictness=strictness)


@pytest.mark.parametrize("kwargs, name", [
    ({"rtol": math.nan}, "rtol"), ({"rtol": 2.0}, "rtol"),
])
def test_rtol_is_checked_when_a_norm_bound_is_given(kwargs, name):
    kw = {"norm_bound": NB, **kwargs}
    for call in (lambda: roc.max_beta(LFT, 1.0, **kw), lambda: roc.certify(LFT, 1.0, 1.0, **kw),
                 lambda: roc.small_gain(LFT, 0.1, 0.5, **kw)):
        with pytest.raises(InputError, match=name):
            call()


@pytest.mark.parametrize("kwargs, name", [
    ({"method": "perron"}, "method"), ({"method": "lp"}, "method"),
    ({"strictness": 1e-9}, "strictness"), ({"solver": "OSQP"}, "solver"),
])
def test_l2_refuses_arguments_it_cannot_honour(kwargs, name):
    with pytest.raises(InputError, match=name):
        roc.certify_margin((0.9, 0.1), 0.15, delta=1.0, norm="l2", **kwargs)


@pytest.mark.skipif("SCS" not in cp.installed_solvers(), reason="needs SCS (the test extra)")
@pytest.mark.parametrize("method", ["perron", "bisection"])
def test_solver_without_lp_is_refused(method):
    with pytest.raises(InputError, match="applies to method='lp' only"):
        roc.max_beta(LFT, 1.0, method=method, solver="SCS")
    with pytest.raises(InputError, match="applies to method='lp' only"):
        roc.certify(LFT, 1.0, 1.0, method=method, solver="CLARABEL")
    with pytest.raises(InputError, match="applies to method='lp' only"):
        roc.certify_margin((0.9, 0.1), 0.15, delta=1.0, method=method, solver="SCS")
    assert roc.max_beta(LFT, 1.0, method="lp", solver="SCS").status == "certified"


def test_certify_margin_refuses_H_in_linf():
    """H has no meaning for the l-inf certificate; it was silently ignored."""
    with pytest.raises(roc.InputError, match="H=3 has no meaning with norm='linf'"):
        roc.certify_margin((0.9, 0.1), 0.15, delta=1.0, H=3)
    assert roc.certify_margin((0.9, 0.1), 0.15, delta=1.0, norm="l2", H=3).certified


def test_an_unstable_loop_hidden_by_extreme_scaling_is_found():
    """Entries 1e-300 and 0.36e300 hide the eigenvalue 1.1 of A from LAPACK (it returns 0.5,
    0.5); balanced first (an exact power-of-two similarity) the loop is refused, not
    certified."""
    A = np.array([[0.5, 1e-300], [0.36e300, 0.5]])
    with pytest.raises(roc.NotStabilizingError, match="eigenvalue 1.1 "):
        roc.certify_margin((A, [[1.0], [0.0]]), np.zeros((1, 2)), delta=0.1)
