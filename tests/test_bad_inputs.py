"""The bad-input catalogue: every public function and CLI command fed hostile input.

The rules, checked for every entry:

* the error is one of the package's own (a :class:`~robust_oco_cert.RobustOCOError` subclass);
  a foreign exception (``TypeError``, ``OverflowError``, ``MemoryError``, numpy's
  ``LinAlgError``, cvxpy's errors, ...) is a failure;
* nothing hangs: every call runs under a :data:`DEADLINE_S` alarm;
* values that are certainly invalid (NaN, strings for numbers, complex numbers, ragged lists,
  object arrays, ...) are rejected, not silently accepted;
* the CLI never prints a traceback and exits with code 2 on bad input;
* nothing returns a certificate it did not prove (hostile certificate files, forged fields,
  injected solver failures).

The catalogue is data: :data:`TEMPLATES` holds one valid call per public function and the kind
of each parameter; :data:`HOSTILE` holds the hostile values per kind. Every combination is one
test (the id is ``function-parameter-value``). Numerical edge cases (poles near the unit circle,
defective ``A``, ``D``-only systems, reducible Perron matrices, ``delta = 0``, ``beta = 0``,
``beta = inf``) follow at the end.
"""

from __future__ import annotations

import contextlib
import json
import math
import signal
import subprocess
import sys
import time
import zipfile
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from fractions import Fraction
from pathlib import Path
from typing import Any

import control
import cvxpy as cp
import numpy as np
import pytest
import scipy.signal

import robust_oco_cert as roc
from robust_oco_cert import (
    Certificate,
    InputError,
    NotStabilizingError,
    RobustOCOError,
    SolverError,
    UnstableSystemError,
)
from robust_oco_cert.certificate import content_digest as _digest
from robust_oco_cert.cli import main
from robust_oco_cert.dscales import DSCALE_METHODS, block_sums, largest_beta_from_sums
from robust_oco_cert.exceptions import (
    CertificateFormatError,
    ContinuousTimeError,
    HorizonError,
    NumericalError,
)
from robust_oco_cert.selfcheck import theorem2_beta, truth_bracket
from robust_oco_cert.simulate import random_disturbance, sinusoid_disturbance, step_disturbance

#: Wall-clock limit of every call in the catalogue (a hang is a failure).
DEADLINE_S = 30


class Hang(BaseException):  # noqa: N818 - BaseException: code under test cannot swallow it
    """Raised by the alarm when a call exceeds its deadline."""


@contextlib.contextmanager
def deadline(seconds: float = DEADLINE_S) -> Iterator[None]:
    def _alarm(signum: int, frame: Any) -> None:
        raise Hang(f"call exceeded {seconds} s")

    old = signal.signal(signal.SIGALRM, _alarm)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, old)


def outcome(fn: Callable[..., Any], *args: Any, **kwargs: Any) -> tuple[str, Any]:
    """Run ``fn`` under the deadline: ``("ok", value)`` or ``("own", exc)``; foreign errors and
    hangs fail the test with the exception chained."""
    try:
        with deadline():
            return "ok", fn(*args, **kwargs)
    except RobustOCOError as exc:
        assert str(exc).strip(), f"{type(exc).__name__} with an empty message"
        return "own", exc
    except Hang as exc:
        pytest.fail(f"hang: {exc}")
    except Exception as exc:  # noqa: BLE001 - the point of the catalogue
        pytest.fail(f"foreign exception {type(exc).__name__}: {exc}", pytrace=False)


# ---------------------------------------------------------------------------------------------
# fixtures shared by the templates (valid values)
# ---------------------------------------------------------------------------------------------

G = roc.DiscreteSystem([[0.5]], [[1.0]], [[1.0]], [[0.0]])
LFT = roc.build_lft((0.9, 0.1), 0.15)
CTRL = roc.OCOController((0.9, 0.1), 0.15, H=1, eta=5e-4, Q=1.0, R=0.1, beta=1.0)
CERT = roc.max_beta(LFT, 1.0).certificate
NB = roc.linf_induced_norm(LFT.P11)

#: Hostile values by name.
V: dict[str, Any] = {
    "nan": math.nan,
    "inf": math.inf,
    "-inf": -math.inf,
    "neg": -1.0,
    "zero": 0.0,
    "half": 0.5,
    "str": "abc",
    "none": None,
    "object": object(),
    "complex": 1j,
    "bigint": 10**400,
    "bool": True,
    "list2": [1.0, 2.0],
    "nan_arr": np.array([[np.nan]]),
    "inf_arr": np.array([[np.inf]]),
    "empty": np.zeros((0, 0)),
    "3d": np.zeros((2, 2, 2)),
    "ragged": [[1.0, 2.0], [3.0]],
    "obj_arr": np.array([1.0, "a"], dtype=object),
    "cplx_arr": np.array([[1j]]),
    "dict": {},
    "wrong_shape": np.ones((3, 2)),
    "ct_control": control.tf([1.0], [1.0, 1.0]),
    "ct_scipy": scipy.signal.lti([1.0], [1.0, 1.0]),
    "system": G,
    "huge_int": 10**15,
    "option": "no-such-option",
    "pair_nan": (math.nan, 0.1),
    "pair_shape": (np.ones((2, 3)), 1.0),
    "triple": (0.9, 0.1, 0.15),
    "output_not_state": roc.DiscreteSystem([[0.5]], [[1.0]], [[2.0]], [[0.0]]),
}

#: Which hostile values each kind of parameter must reject (all others: own error or accepted).
HOSTILE: dict[str, tuple[str, ...]] = {
    "system": ("nan", "str", "none", "object", "complex", "nan_arr", "inf_arr", "3d", "ragged",
               "obj_arr", "cplx_arr", "dict", "ct_control", "ct_scipy", "bigint"),
    "plant": ("nan", "str", "none", "object", "complex", "nan_arr", "inf_arr", "3d", "ragged",
              "obj_arr", "cplx_arr", "dict", "ct_control", "ct_scipy", "bigint", "list2",
              "empty", "pair_nan", "pair_shape", "triple", "output_not_state"),
    "matrix": ("nan", "inf", "str", "none", "object", "complex", "nan_arr", "inf_arr", "3d",
               "ragged", "obj_arr", "cplx_arr", "dict", "bigint", "wrong_shape", "system"),
    "nonneg": ("nan", "inf", "-inf", "neg", "str", "none", "object", "complex", "bigint",
               "list2", "nan_arr", "obj_arr", "dict", "system"),
    "nonneg_inf": ("nan", "-inf", "neg", "str", "none", "object", "complex", "list2",
                   "nan_arr", "obj_arr", "dict", "system"),
    "positive": ("nan", "inf", "-inf", "neg", "zero", "str", "none", "object", "complex",
                 "bigint", "list2", "nan_arr", "obj_arr", "dict", "system"),
    "fraction": ("nan", "inf", "-inf", "neg", "zero", "str", "none", "object", "complex",
                 "bigint", "list2", "nan_arr", "dict", "system"),
    # a norm tolerance: None is valid (the tightest certifiable bracket)
    "tolerance": ("nan", "inf", "-inf", "neg", "zero", "str", "object", "complex",
                  "bigint", "list2", "nan_arr", "dict", "system"),
    "count": ("nan", "inf", "neg", "zero", "half", "str", "none", "object", "complex", "bigint",
              "list2", "nan_arr", "dict", "system"),
    "big_count": ("nan", "inf", "neg", "zero", "half", "str", "none", "object", "complex",
                  "bigint", "huge_int", "list2", "nan_arr", "dict", "system"),
    "option": ("option", "none", "object", "nan", "bigint", "list2", "dict", "system"),
    "lft": ("none", "str", "object", "nan", "system", "dict", "nan_arr"),
    "estimator": ("str", "object", "nan", "system", "dict", "nan_arr", "list2"),
    "flag": ("str", "nan", "object", "none", "list2", "dict"),
    "seed": ("nan", "str", "object", "neg", "half", "complex", "list2", "dict", "system"),
    "gains": ("nan", "str", "none", "object", "complex", "nan_arr", "inf_arr", "ragged",
              "obj_arr", "cplx_arr", "dict", "bigint"),
    "gain_seq": ("nan", "str", "none", "object", "complex", "nan_arr", "inf_arr", "ragged",
                 "obj_arr", "cplx_arr", "dict", "empty", "bigint"),
    "real": ("nan", "inf", "-inf", "str", "none", "object", "complex", "bigint", "list2",
             "nan_arr", "obj_arr", "dict", "system"),
    "controller": ("none", "str", "object", "nan", "system", "list2", "nan_arr"),
    "betas": ("nan", "str", "none", "object", "neg", "complex", "nan_arr", "ragged", "obj_arr",
              "dict", "empty", "-inf"),
    "disturbance": ("nan", "object", "complex", "nan_arr", "inf_arr", "3d", "ragged",
                    "obj_arr", "cplx_arr", "dict", "empty", "option", "system"),
    "plants": ("str", "object", "nan", "list2", "nan_arr", "system"),
    "norm_bound": ("str", "object", "nan", "system", "dict", "nan_arr"),
}


@dataclass(frozen=True)
class Template:
    """One valid call of a public function and the kind of each mutable parameter."""

    name: str
    fn: Callable[..., Any]
    valid: dict[str, Any]
    kinds: dict[str, str]
    positional: tuple[str, ...] = ()


def _T(name: str, fn: Callable[..., Any], valid: dict[str, Any], kinds: dict[str, str],
       positional: tuple[str, ...] = ()) -> Template:
    return Template(name, fn, valid, kinds, positional)


TEMPLATES: list[Template] = [
    # systems
    _T("DiscreteSystem", roc.DiscreteSystem,
       {"A": [[0.5]], "B": [[1.0]], "C": [[1.0]], "D": [[0.0]], "dt": 1.0},
       {"A": "matrix", "B": "matrix", "C": "matrix", "D": "matrix", "dt": "positive"}),
    _T("as_system", roc.as_system, {"obj": G}, {"obj": "system"}),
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
       {"text": "system"}),
]


def _cases() -> Iterator[Any]:
    for t in TEMPLATES:
        for param, kind in t.kinds.items():
            optional = kind.endswith("?")  # None is a valid value of the parameter
            for key in HOSTILE[kind.rstrip("?")]:
                if optional and key == "none":
                    continue
                yield pytest.param(t, param, key, id=f"{t.name}-{param}-{key}")


@pytest.mark.parametrize("template, param, key", list(_cases()))
def test_hostile_argument_is_rejected_with_our_error(template: Template, param: str, key: str):
    kwargs = dict(template.valid)
    kwargs[param] = V[key]
    kind, value = outcome(template.fn, **kwargs)
    assert kind == "own", (
        f"{template.name}({param}={key}) was accepted (returned {type(value).__name__}); "
        "it should raise a RobustOCOError"
    )


@pytest.mark.parametrize("template", TEMPLATES, ids=[t.name for t in TEMPLATES])
def test_templates_are_valid_calls(template: Template):
    kind, value = outcome(template.fn, **template.valid)
    assert kind == "ok", value


# ---------------------------------------------------------------------------------------------
# the CLI and hostile files
# ---------------------------------------------------------------------------------------------

VALID_SYSTEM = {"A": [[0.9]], "B": [[0.1]], "K": [[0.15]], "delta": 1.0}


def _json_file(tmp: Path, name: str, content: Any, *, raw: bool = False) -> Path:
    path = tmp / name
    if isinstance(content, bytes):
        path.write_bytes(content)
    else:
        path.write_text(content if raw else json.dumps(content))
    return path


def _npz_file(tmp: Path, name: str, **arrays: Any) -> Path:
    path = tmp / name
    with open(path, "wb") as fh:
        np.savez(fh, **arrays)
    return path


def _with(**changes: Any) -> dict[str, Any]:
    out = dict(VALID_SYSTEM)
    for k, v in changes.items():
        if v is _DROP:
            out.pop(k)
        else:
            out[k] = v
    return out


_DROP = object()

#: Hostile ``--system`` JSON files: (id, content, raw text?).
HOSTILE_JSON: list[tuple[str, Any, bool]] = [
    ("not-json", "{A: [[0.9]]", True),
    ("empty-file", "", True),
    ("json-list", [1, 2, 3], False),
    ("json-null", None, False),
    ("json-string", "A", False),
    ("binary", b"\x89PNG\r\n\x1a\n\x00\xff\xfe", False),
    ("utf16", '{"A": 1}'.encode("utf-16"), False),
    ("deep-nesting", "[" * 100_000 + "]" * 100_000, True),
    ("deep-nesting-in-A", '{"A": ' + "[" * 50_000 + "]" * 50_000 + ', "B": 1, "K": 1, '
                          '"delta": 1}', True),
    ("missing-A", _with(A=_DROP), False),
    ("missing-delta-and-Delta", _with(delta=_DROP), False),
    ("unknown-key", _with(evil="rm -rf /"), False),
    ("A-string", _with(A="[[0.9]]"), False),
    ("A-dict", _with(A={"x": 1}), False),
    ("A-ragged", _with(A=[[0.9, 0.1], [0.2]]), False),
    ("A-bool", _with(A=[[True]]), False),
    ("A-null", _with(A=None), False),
    ("A-NaN-literal", '{"A": [[NaN]], "B": [[0.1]], "K": [[0.15]], "delta": 1}', True),
    ("A-Infinity-literal", '{"A": [[Infinity]], "B": [[0.1]], "K": [[0.15]], "delta": 1}', True),
    ("A-1e400", '{"A": [[1e400]], "B": [[0.1]], "K": [[0.15]], "delta": 1}', True),
    ("A-huge-int", '{"A": [[' + "9" * 500 + ']], "B": [[0.1]], "K": [[0.15]], "delta": 1}',
     True),
    ("A-unstable-K-not-stabilising", _with(A=[[2.0]], K=[[0.0]]), False),
    ("A-not-square", _with(A=[[0.9, 0.1]]), False),
    ("B-wrong-rows", _with(B=[[0.1], [0.2]]), False),
    ("K-wrong-shape", _with(K=[[0.1, 0.2]]), False),
    ("delta-negative", _with(delta=-1.0), False),
    ("delta-string", _with(delta="1.0"), False),
    ("delta-list", _with(delta=[1.0, 2.0]), False),
    ("delta-NaN", '{"A": [[0.9]], "B": [[0.1]], "K": [[0.15]], "delta": NaN}', True),
    ("delta-inf", '{"A": [[0.9]], "B": [[0.1]], "K": [[0.15]], "delta": Infinity}', True),
    ("method-unknown", _with(method="simplex"), False),
    ("method-list", _with(method=["lp", "perron"]), False),
    ("method-dict", _with(method={"x": 1}), False),
    ("Delta-partial", _with(delta=_DROP, Delta_A=[[0.5]]), False),
    ("Delta-unstable", _with(delta=_DROP, Delta_A=[[1.5]], Delta_B=[[1.0]], Delta_C=[[1.0]],
                             Delta_D=[[0.0]]), False),
    ("Delta-wrong-dims", _with(delta=_DROP, Delta_A=[[0.5]], Delta_B=[[1.0, 1.0]],
                               Delta_C=[[1.0]], Delta_D=[[0.0]]), False),
]


def _run_cli(argv: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str, str]:
    with deadline():
        try:
            code = main(argv)
        except SystemExit as exc:  # argparse exits by itself on a bad command line
            code = int(exc.code) if exc.code is not None else 0
    out, err = capsys.readouterr()
    return code, out, err


def _assert_clean_error(code: int, err: str, *, expect: int = 2) -> None:
    assert code == expect, err
    assert "Traceback" not in err
    assert "internal error" not in err, f"a foreign exception reached the CLI: {err}"
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("robust-oco-cert: error:"), err


@pytest.mark.parametrize("name, content, raw", HOSTILE_JSON, ids=[h[0] for h in HOSTILE_JSON])
def test_cli_certify_hostile_json(name, content, raw, tmp_path, capsys):
    path = _json_file(tmp_path, "system.json", content, raw=raw)
    code, out, err = _run_cli(["certify", "--system", str(path)], capsys)
    _assert_clean_error(code, err)


def _hostile_npz(tmp: Path, name: str) -> Path:
    ok = {k: np.asarray(v, dtype=float) for k, v in VALID_SYSTEM.items()}
    if name == "object-array":
        return _npz_file(tmp, "s.npz", **{**ok, "A": np.array([[0.9]], dtype=object)})
    if name == "pickled-object":
        return _npz_file(tmp, "s.npz", **{**ok, "A": np.array([{"x": 1}], dtype=object)})
    if name == "string-array":
        return _npz_file(tmp, "s.npz", **{**ok, "A": np.array([["0.9"]])})
    if name == "bool-array":
        return _npz_file(tmp, "s.npz", **{**ok, "A": np.array([[True]])})
    if name == "complex-array":
        return _npz_file(tmp, "s.npz", **{**ok, "A": np.array([[0.9 + 1j]])})
    if name == "datetime-array":
        return _npz_file(tmp, "s.npz", **{**ok, "A": np.array(["2020-01-01"],
                                                              dtype="datetime64[D]")})
    if name == "structured-array":
        return _npz_file(tmp, "s.npz", **{**ok, "A": np.zeros(1, dtype=[("a", float)])})
    if name == "nan-array":
        return _npz_file(tmp, "s.npz", **{**ok, "A": np.array([[np.nan]])})
    if name == "wrong-key":
        return _npz_file(tmp, "s.npz", **{**ok, "evil": np.zeros(1)})
    if name == "missing-key":
        return _npz_file(tmp, "s.npz", **{k: v for k, v in ok.items() if k != "K"})
    if name == "delta-array":
        return _npz_file(tmp, "s.npz", **{**ok, "delta": np.ones(3)})
    if name == "method-bytes":
        return _npz_file(tmp, "s.npz", **{**ok, "method": np.array([b"lp"])})
    if name == "npy-renamed":
        path = tmp / "s.npz"
        with open(path, "wb") as fh:
            np.save(fh, np.eye(2))
        return path
    if name == "garbage-zip":
        path = tmp / "s.npz"
        with zipfile.ZipFile(path, "w") as zf:
            zf.writestr("A.npy", b"not an npy file at all")
        return path
    if name == "truncated":
        path = _npz_file(tmp, "s.npz", **ok)
        path.write_bytes(path.read_bytes()[:40])
        return path
    if name == "empty-file":
        path = tmp / "s.npz"
        path.write_bytes(b"")
        return path
    if name == "directory":
        path = tmp / "dir.npz"
        path.mkdir()
        return path
    raise AssertionError(name)


HOSTILE_NPZ = ["object-array", "pickled-object", "string-array", "bool-array", "complex-array",
               "datetime-array", "structured-array", "nan-array", "wrong-key", "missing-key",
               "delta-array", "method-bytes", "npy-renamed", "garbage-zip", "truncated",
               "empty-file", "directory"]


@pytest.mark.parametrize("name", HOSTILE_NPZ)
def test_cli_certify_hostile_npz(name, tmp_path, capsys):
    path = _hostile_npz(tmp_path, name)
    code, out, err = _run_cli(["certify", "--system", str(path)], capsys)
    _assert_clean_error(code, err)


def test_npz_object_arrays_are_never_unpickled(tmp_path, monkeypatch):
    # allow_pickle=False: loading must refuse object arrays before anything is unpickled
    import pickle

    calls = []
    monkeypatch.setattr(pickle, "loads", lambda *a, **k: calls.append(a) or None)
    path = _hostile_npz(tmp_path, "pickled-object")
    with pytest.raises(CertificateFormatError):
        roc.cli.load_system_file(path)
    assert not calls


@pytest.mark.parametrize("argv_tail", [
    ["--delta", "nan"], ["--delta", "-1"], ["--delta", "inf"], ["--delta", "abc"],
    ["--delta", "1e999"], ["--rtol", "nan"], ["--rtol", "0"], ["--rtol", "2"],
    ["--rtol", "-1e-9"], ["--rtol", "abc"], ["--method", "simplex"], ["--realization", "x"],
    ["--bogus"],
], ids=lambda a: " ".join(a))
def test_cli_certify_hostile_options(argv_tail, capsys):
    code, out, err = _run_cli(["certify", "--example", "lai-seiler", *argv_tail], capsys)
    _assert_clean_error(code, err)


@pytest.mark.parametrize("argv", [
    [], ["nonsense"], ["certify"], ["certify", "--system"], ["verify"],
    ["certify", "--example", "lai-seiler", "--system", "x.json"],
    ["certify", "--system", "/nonexistent/system.json"],
    ["certify", "--system", "system.txt"],
    ["verify", "/nonexistent/cert.json"],
    ["reproduce"],
], ids=lambda a: " ".join(a) or "no-arguments")
def test_cli_bad_command_lines(argv, capsys):
    code, out, err = _run_cli(argv, capsys)
    _assert_clean_error(code, err)


def _cert_body(**changes: Any) -> dict[str, Any]:
    body = CERT.to_dict()
    body.update(changes)
    return body


#: Hostile certificate files: (id, text, expected exit code). 2 = refused as malformed,
#: 1 = parsed but NOT verified, 12 = either (the field is checked by from_json or by verify).
#: Forged files carry a recomputed digest (the digest is only an integrity check), so they
#: reach the field checks and verify().
def _forged(**changes: Any) -> str:
    body = _cert_body(**changes)
    body["sha256"] = _digest(body)
    return json.dumps(body)


HOSTILE_CERTS: list[tuple[str, str, int]] = [
    ("not-json", "{", 2),
    ("json-list", "[]", 2),
    ("deep-nesting", "[" * 100_000 + "]" * 100_000, 2),
    ("wrong-format", json.dumps({"format": "something/else"}), 2),
    ("stale-digest", json.dumps(_cert_body(beta=1000.0) | {"sha256": CERT.to_dict().get(
        "sha256", "0" * 64)}), 2),
    ("no-digest", json.dumps(_cert_body(beta=1000.0)), 2),
    ("forged-beta", _forged(beta=1000.0), 1),
    ("forged-beta-and-N", _forged(beta=1000.0, N_upper=(np.asarray(CERT.N_upper) * 1e-4
                                                        ).tolist()), 1),
    ("forged-no-P11", _forged(P11=None, beta=1000.0,
                              N_upper=(np.asarray(CERT.N_upper) * 1e-4).tolist()), 1),
    ("forged-negative-scale", _forged(d_scales=[-1e-9, 1.0], beta=1000.0), 12),
    ("forged-zero-scale", _forged(d_scales=[0.0, 1.0]), 12),
    ("forged-negative-beta", _forged(beta=-1.0), 12),
    ("forged-negative-delta", _forged(delta=-1.0), 12),
    ("forged-nu", _forged(nu=5), 12),
    ("forged-nu-float", _forged(nu=1.7), 12),
    ("forged-N-shape", _forged(N_upper=[[1.0]]), 12),
    ("forged-N-negative", _forged(N_upper=(-np.asarray(CERT.N_upper)).tolist()), 12),
    ("forged-N-nan", _forged(N_upper=[[None, None], [None, None]]), 12),
    ("forged-theorem", _forged(theorem="theorem3"), 12),
    ("forged-status", _forged(status="certified!"), 12),
    ("forged-P11-unstable", _forged(P11={"A": [[1.5, 0.0], [0.0, 0.0]], "B": [[1.0, 1.0],
                                         [0.0, 0.0]], "C": [[1.0, 0.0], [0.0, 1.0]],
                                         "D": [[0.0, 1.0], [0.0, 0.0]]}), 12),
    ("forged-P11-shape", _forged(P11={"A": [[0.5]], "B": [[1.0]], "C": [[1.0]],
                                      "D": [[0.0]]}), 12),
    ("forged-P11-string", _forged(P11="x"), 12),
    ("forged-rtol", _forged(norm_rtol=5.0), 12),
    ("forged-strictness", _forged(strictness="abc"), 12),
    ("forged-d-scales-short", _forged(d_scales=[1.0]), 12),
]


@pytest.mark.parametrize("name, text, expect", HOSTILE_CERTS, ids=[h[0] for h in HOSTILE_CERTS])
def test_cli_verify_hostile_certificates(name, text, expect, tmp_path, capsys):
    path = tmp_path / "cert.json"
    path.write_text(text)
    code, out, err = _run_cli(["verify", str(path)], capsys)
    if expect == 1 or (expect == 12 and code == 1):
        assert code == 1 and "NOT verified" in out and not err, (code, out, err)
    else:
        _assert_clean_error(code, err)
    # the library says the same: never a verified certificate (a refusal may also be an error
    # of ours, e.g. an unstable P11 has no norm to recompute)
    kind, cert = outcome(Certificate.from_json, text)
    if kind == "ok":
        kind, verdict = outcome(cert.verify)
        assert kind == "own" or not verdict


def test_cli_genuine_certificate_round_trip(tmp_path, capsys):
    out_file = tmp_path / "cert.json"
    code, out, err = _run_cli(["certify", "--example", "lai-seiler", "--out", str(out_file)],
                              capsys)
    assert code == 0 and not err
    code, out, err = _run_cli(["verify", str(out_file)], capsys)
    assert code == 0 and out.startswith("verified")


def test_cli_unwritable_outputs(tmp_path, capsys):
    code, out, err = _run_cli(["certify", "--example", "lai-seiler", "--out",
                               str(tmp_path / "missing-dir" / "c.json")], capsys)
    _assert_clean_error(code, err)
    blocker = tmp_path / "file"
    blocker.write_text("x")
    code, out, err = _run_cli(["reproduce", "--out", str(blocker / "sub"), "--quiet"], capsys)
    _assert_clean_error(code, err)


def test_cli_solver_failure_is_a_clean_error(monkeypatch, capsys):
    def fail(self, *args, **kwargs):
        raise cp.error.SolverError("injected failure")

    monkeypatch.setattr(cp.Problem, "solve", fail)
    code, out, err = _run_cli(["certify", "--example", "lai-seiler", "--method", "lp"], capsys)
    _assert_clean_error(code, err)
    assert "solver" in err.lower()


@pytest.mark.parametrize("argv", [
    ["certify", "--system", "/nonexistent.json"],
    ["verify", "-"],
    ["certify", "--example", "lai-seiler", "--delta", "nan"],
])
def test_cli_subprocess_never_prints_a_traceback(argv):
    proc = subprocess.run([sys.executable, "-m", "robust_oco_cert", *argv],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2, proc.stderr
    assert "Traceback" not in proc.stderr and "Traceback" not in proc.stdout


# ---------------------------------------------------------------------------------------------
# injected solver failures: an error of ours, or a result that is still true
# ---------------------------------------------------------------------------------------------

#: beta certified for LFT at delta = 1 without any injection, and the top of its bracket.
_REF = roc.max_beta(LFT, 1.0)


def _broken_solve(mode: str) -> Callable[..., Any]:
    real = cp.Problem.solve

    def solve(self: Any, *args: Any, **kwargs: Any) -> Any:
        if mode == "raise":
            raise cp.error.SolverError("injected solver crash")
        if mode in ("infeasible", "unbounded", "solver_error"):
            self._status = {"infeasible": cp.INFEASIBLE, "unbounded": cp.UNBOUNDED,
                            "solver_error": cp.SOLVER_ERROR}[mode]
            return None
        result = real(self, *args, **kwargs)
        for v in self.variables():
            if mode == "none":
                v.save_value(None)
            elif v.value is not None:
                bad = {"nan": np.nan, "negative": -1.0, "huge": 1e12, "tiny": 1e-300,
                       "inaccurate": None}[mode]
                v.save_value(np.full(v.shape, bad) if bad is not None else v.value * 1.5)
        if mode == "inaccurate":
            self._status = cp.OPTIMAL_INACCURATE
        return result

    return solve


SOLVER_MODES = ["raise", "infeasible", "unbounded", "solver_error", "nan", "negative", "huge",
                "tiny", "none", "inaccurate"]


@pytest.mark.parametrize("mode", SOLVER_MODES)
@pytest.mark.parametrize("what", ["max_beta", "certify_low", "certify_high", "certify_margin",
                                  "project_cvxpy"])
def test_injected_solver_failure(what, mode, monkeypatch):
    monkeypatch.setattr(cp.Problem, "solve", _broken_solve(mode))
    if what == "max_beta":
        kind, res = outcome(roc.max_beta, LFT, 1.0, method="lp")
        cert = res.certificate if kind == "ok" else None
    elif what == "certify_margin":
        kind, res = outcome(roc.certify_margin, (0.9, 0.1), 0.15, delta=1.0, method="lp")
        cert = res.certificate if kind == "ok" else None
    elif what in ("certify_low", "certify_high"):
        beta = 0.5 * _REF.beta if what == "certify_low" else 10 * _REF.beta_upper
        kind, cert = outcome(roc.certify, LFT, 1.0, beta, method="lp")
    else:
        V = np.array([[3.0, -1.0, 0.5], [0.2, 0.1, -0.1]])
        kind, M = outcome(roc.project_linf_ball, V, 1.0, method="cvxpy")
        if kind == "ok":  # a projection that is returned must be feasible
            assert np.all(np.isfinite(M)) and roc.projections.induced_inf_norm(M) <= 1.0 + 1e-9
        return
    if kind == "own":
        assert isinstance(res if what != "certify_low" and what != "certify_high" else cert,
                          RobustOCOError)
        return
    if cert is not None and cert.certified:
        # whatever the solver said, a certificate that is returned is true
        assert 0 <= cert.beta <= _REF.beta_upper * (1 + 1e-12)
        assert all(d > 0 for d in cert.d_scales)
        assert cert.verify()


def test_solver_failure_is_chained_from_cvxpy(monkeypatch):
    monkeypatch.setattr(cp.Problem, "solve", _broken_solve("raise"))
    with pytest.raises(SolverError, match="solver") as info:
        roc.max_beta(LFT, 1.0, method="lp")
    assert isinstance(info.value.__cause__, cp.error.SolverError)


# ---------------------------------------------------------------------------------------------
# numerical edge cases
# ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize("eps", [1e-6, 1e-7, 1e-9])
def test_pole_near_unit_circle_says_which_horizon_is_needed(eps):
    rho = 1.0 - eps
    t0 = time.perf_counter()
    with deadline(), pytest.raises(HorizonError, match=r"horizon needed is about (\d+)") as info:
        roc.linf_induced_norm(([[rho]], [[1.0]], [[1.0]], [[0.0]]), rtol=1e-9)
    assert time.perf_counter() - t0 < DEADLINE_S
    needed = int(__import__("re").search(r"horizon needed is about (\d+)",
                                         str(info.value)).group(1))
    # the tail of rho^k / (1 - rho) drops below rtol after log(rtol) / log(rho) samples
    ideal = math.log(1e-9) / math.log(rho)
    assert 0.5 * ideal <= needed <= 4 * ideal


def test_pole_near_unit_circle_in_the_closed_loop_is_declined_cleanly():
    # A - B K = 1 - 1e-7: rtol = 1e-9 needs ~2e8 samples. An explicit rtol is a clean
    # HorizonError; the default returns the bracket reached at max_horizon, says how wide it is,
    # and answers from it (here: not certified, delta * ||p <- q|| >= 1 already on the lower side)
    B, K = 0.1, 0.15
    with deadline(), pytest.raises(HorizonError, match="horizon needed"):
        roc.certify_margin((1 - 1e-7 + B * K, B), K, delta=0.1, rtol=1e-9)
    with deadline():
        rep = roc.certify_margin((1 - 1e-7 + B * K, B), K, delta=0.1)
    nb = rep.norm_bound
    assert not rep.certified and nb.rtol is None and nb.achieved_rtol > 1e-3
    a = Fraction(rep.lft.P.A[0, 0])  # the float A - B K; ||p <- q|| = K B / (1 - a) (closed form)
    exact = Fraction(K) * Fraction(B) / (1 - a)
    assert Fraction(nb.entrywise_lower[0, 0]) <= exact <= Fraction(nb.entrywise_upper[0, 0])


@pytest.mark.slow
def test_pole_1e6_from_the_unit_circle_is_certified_when_the_horizon_allows():
    # source: closed form |cb| / (1 - |a|) = 1e6 (geometric series)
    nb = roc.linf_induced_norm(([[1 - 1e-6]], [[1.0]], [[1.0]], [[0.0]]), rtol=1e-3,
                               max_horizon=2**25)
    exact = 1.0 / float(np.float64(1.0) - np.float64(1 - 1e-6))
    assert nb.lower <= exact <= nb.upper


@pytest.mark.parametrize("rho", [1.0, 1.0 - 1e-13, -1.0, 1.5])
def test_marginally_stable_is_unstable_error(rho):
    with pytest.raises(UnstableSystemError, match="not stable"):
        roc.linf_induced_norm(([[rho]], [[1.0]], [[1.0]], [[0.0]]))


@pytest.mark.parametrize("lam, size", [(0.5, 2), (0.5, 5), (-0.8, 3), (0.9, 4), (0.0, 6)])
def test_defective_A_jordan_block_contains_the_truth(lam, size):
    A = lam * np.eye(size) + np.diag(np.ones(size - 1), 1)  # one Jordan block
    G = roc.DiscreteSystem(A, np.eye(size)[:, -1:], np.eye(size)[:1], [[0.0]])
    with deadline():
        kind, nb = outcome(roc.linf_induced_norm, G, rtol=1e-8)
    if kind == "own":  # declining is allowed (clean NumericalError), a wrong answer is not
        assert isinstance(nb, NumericalError)
        return
    tb = truth_bracket(G)
    assert tb.decided
    assert nb.entrywise_upper[0, 0] >= tb.lo[0, 0] and nb.entrywise_lower[0, 0] <= tb.hi[0, 0]


def test_defective_A_near_the_circle_declines_or_is_right():
    A = 0.99 * np.eye(5) + np.diag(np.ones(4), 1)
    G = roc.DiscreteSystem(A, np.eye(5)[:, -1:], np.eye(5)[:1], [[0.0]])
    kind, nb = outcome(roc.linf_induced_norm, G, rtol=1e-6)
    if kind == "own":
        assert isinstance(nb, NumericalError)
    else:
        tb = truth_bracket(G, max_horizon=2**23)
        assert not tb.decided or (nb.upper >= tb.lo.max() and nb.lower <= tb.hi.max())


@pytest.mark.parametrize("sys, N", [
    (2.0, [[2.0]]),
    (np.array([[1.0, -2.0], [3.0, 0.5]]), [[1.0, 2.0], [3.0, 0.5]]),
    (roc.DiscreteSystem([[0.5]], [[0.0]], [[1.0]], [[-3.0]]), [[3.0]]),  # B = 0
    (roc.DiscreteSystem([[0.5]], [[1.0]], [[0.0]], [[0.25]]), [[0.25]]),  # C = 0
    (roc.DiscreteSystem(np.zeros((0, 0)), np.zeros((0, 2)), np.zeros((1, 0)), [[1.0, -1.0]]),
     [[1.0, 1.0]]),
])
def test_D_only_systems_are_exact(sys, N):
    # source: definition -- only h[0] = D is non-zero, N = |D|
    nb = roc.linf_induced_norm(sys)
    np.testing.assert_allclose(nb.entrywise_upper, N, rtol=1e-15)
    np.testing.assert_allclose(nb.entrywise_lower, N, rtol=1e-15)


def test_plant_with_B_zero_is_certified_at_the_cap():
    # u never reaches x: p <- u_oco is the identity D and nothing feeds back, so beta / s -> 0
    # as s -> inf: every finite beta passes Theorem 2, beta = inf only in the limit. One
    # certificate cannot cover inf; max_beta certifies the cap BETA_CAP and says why (before:
    # "not certified", although Theorem 1 alone certifies beta < 1)
    from robust_oco_cert.search import BETA_CAP

    rep = roc.certify_margin((0.9, 0.0), 0.15, delta=0.1)
    assert rep.status == "certified" and rep.beta == BETA_CAP and rep.beta_upper == math.inf
    assert "every finite beta passes" in rep.reason and rep.certificate.verify()
    assert rep.certificate.verify(against=roc.build_lft((0.9, 0.0), 0.15))
    assert not rep.certificate.verify(against=roc.build_lft((0.9, 0.1), 0.15))
    for beta in (1.0, 1e6):
        c = roc.certify(roc.build_lft((0.9, 0.0), 0.15), 0.1, beta)
        assert c.certified and c.verify()


def _patterns(shape: tuple[int, int]) -> Iterator[np.ndarray]:
    rng = np.random.default_rng(0)
    base = rng.uniform(0.1, 1.0, shape)
    n = shape[0] * shape[1]
    for mask in range(2**n):
        bits = np.array([(mask >> k) & 1 for k in range(n)], dtype=bool).reshape(shape)
        yield np.where(bits, base, 0.0)


@pytest.mark.parametrize("shape, nu", [((2, 2), 1), ((3, 4), 2)])
def test_reducible_perron_matrices_all_zero_patterns(shape, nu):
    # zero rows/columns make the 2x2 Perron matrices reducible (the optimum is only
    # approached): every method must still agree with the independent closed form, and the
    # (beta, s) it returns must pass the scaled test exactly
    eps = 1e-9
    for N in _patterns(shape) if shape == (2, 2) else list(_patterns(shape))[::37]:
        bs = block_sums(N, nu)
        for delta in (0.0, 0.5 / max(float(bs.a1.max(initial=0.0)), 1.0)):
            truth = theorem2_beta(N, nu, delta, eps)
            for method in DSCALE_METHODS:
                kind, res = outcome(largest_beta_from_sums, bs, delta, method=method,
                                    strictness=eps)
                if kind == "own":
                    assert isinstance(res, SolverError) and method == "lp", (N, res)
                    continue
                beta, s, reason = res
                if math.isnan(truth) or math.isinf(truth):
                    assert (math.isnan(beta) and math.isnan(truth)) or (
                        math.isinf(beta) and math.isinf(truth)), (N, delta, method, beta)
                    continue
                assert math.isclose(beta, truth, rel_tol=1e-6), (N, delta, method, beta, truth)
                rows = np.concatenate([delta * bs.a1 + beta * bs.b1 / s,
                                       delta * bs.a2 * s + beta * bs.b2])
                assert rows.max() <= (1 - eps) * (1 + 1e-12), (N, delta, method)


def test_delta_zero_beta_zero_beta_inf():
    c00 = roc.certify(LFT, 0.0, 0.0)
    assert c00.certified and c00.scaled_norm_upper == 0.0 and c00.verify()
    c_inf = roc.certify(LFT, 1.0, math.inf)  # p <- u_oco = I: infinite gain cannot pass
    assert not c_inf.certified and c_inf.reason and not c_inf.verify()
    s_inf = roc.small_gain(LFT, 0.1, math.inf)
    assert not s_inf.certified and not s_inf.verify()
    b0 = roc.max_beta(LFT, 0.0)
    assert b0.status == "certified" and math.isinf(b0.beta_upper) and b0.certificate.verify()
    with pytest.raises(InputError, match="delta"):
        roc.max_beta(LFT, math.inf)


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
    kind, exc = outcome(call, ct)
    assert kind == "own" and isinstance(exc, ContinuousTimeError), exc
    assert "sample_system" in str(exc) or "cont2discrete" in str(exc)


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
    with deadline(), pytest.raises(exc, match=match):
        call()


def test_unstable_plant_with_stabilising_gain_is_fine():
    rep = roc.certify_margin((1.5, 1.0), 1.0, delta=0.1)  # A - B K = 0.5
    assert rep.certified and rep.certificate.verify()
