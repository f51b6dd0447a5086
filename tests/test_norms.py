"""Tests of robust_oco_cert.norms: certified induced l-inf norms (the l-inf norm reference values).

Every certificate test checks that the bracket is SAFE (``lower <= truth <= upper``) against a
truth that does not come from the code under test: exact closed forms (``fractions.Fraction``),
an mpmath computation, or the extended-precision long-horizon sum of
``reference_cases.long_horizon_truth``. Reference values and their sources live in
``tests/reference_cases.py``.
"""

from __future__ import annotations

import json
import math
import re
from fractions import Fraction

import control
import mpmath
import numpy as np
import pytest
import scipy.linalg
import scipy.signal
from hypothesis import given, settings
from hypothesis import strategies as st
from reference_cases import (
    PAPER_F,
    PAPER_F_NORM,
    PAPER_G,
    ReferenceCase,
    delay_cases,
    first_order_cases,
    long_horizon_truth,
    paper_F_norm_mpmath,
    row_max_case,
    static_gain_cases,
)

from robust_oco_cert import (
    DimensionError,
    DiscreteSystem,
    InputError,
    UnstableSystemError,
    as_system,
    build_lft,
    linf_induced_norm,
    markov,
)
from robust_oco_cert.exceptions import ContinuousTimeError, HorizonError, NumericalError
from robust_oco_cert.norms import NormBound
from robust_oco_cert.rounding import UNIT_ROUNDOFF
from robust_oco_cert.selfcheck import truth_bracket

#: Default relative gap asked of the certificate.
RTOL = 1e-9
#: Relative width the independent long-horizon truth must have to be a meaningful referee.
TRUTH_WIDTH = 1e-13
#: Hypothesis budget for the property test (each example sums up to ~5e4 Markov parameters).
PROPERTY_EXAMPLES = 25


def _assert_contains_exact(nb: NormBound, case: ReferenceCase) -> None:
    """Exact rational comparison of the bracket with the reference (no tolerance at all)."""
    assert Fraction(nb.lower) <= case.norm <= Fraction(nb.upper), (nb, float(case.norm))
    for i, row in enumerate(case.N):
        for j, exact in enumerate(row):
            assert Fraction(nb.entrywise_lower[i, j]) <= exact, (i, j)
            assert exact <= Fraction(nb.entrywise_upper[i, j]), (i, j)


def _assert_gap(nb: NormBound, rtol: float) -> None:
    assert nb.upper - nb.lower <= rtol * nb.upper, (nb.gap, rtol * nb.upper)


def _certify(sys: object, rtol: float = RTOL, **options: object) -> NormBound:
    """Certify at ``rtol``; if the fp margin alone is too big, retry at the rtol the message names.

    The retry must succeed: the message promises that rtol is achievable.
    """
    try:
        return linf_induced_norm(sys, rtol=rtol, **options)
    except NumericalError as exc:
        match = re.search(r"use rtol >= ([0-9.eE+-]+)", str(exc))
        if match is None:
            raise
        achievable = float(match.group(1))
        assert achievable > rtol
        return linf_induced_norm(sys, rtol=achievable, **options)


# --------------------------------------------------------------------------- reference values


@pytest.mark.parametrize("case", first_order_cases(), ids=lambda c: c.name)
def test_first_order_closed_form(case: ReferenceCase) -> None:
    # source: closed form |d| + |cb|/(1-|a|) (reference_cases.first_order_cases)
    nb = linf_induced_norm(case.system, rtol=RTOL)
    _assert_contains_exact(nb, case)
    _assert_gap(nb, RTOL)


@pytest.mark.parametrize(
    "realization",
    [PAPER_G, ([0.1], [1.0, -0.9]), control.tf([0.1], [1.0, -0.9], True)],
    ids=["(A,B)=(0.9,0.1)", "(num,den)", "control.tf"],
)
def test_paper_G_has_norm_one(realization: object) -> None:
    # source: the l-inf norm reference values, ||0.1/(z-0.9)||_1 = 1 exactly for the decimal
    # coefficients; for the
    # float coefficients the exact value is fl(0.1)/(1 - fl(0.9)) = 1 + 2.8e-16 (closed form)
    nb = linf_induced_norm(realization, rtol=RTOL)
    exact_float_system = Fraction(0.1) / (1 - Fraction(0.9))
    assert Fraction(nb.lower) <= exact_float_system <= Fraction(nb.upper)
    assert nb.lower <= 1.0 <= nb.upper
    _assert_gap(nb, RTOL)


@pytest.fixture(scope="module")
def paper_F_truth() -> tuple[object, object]:
    return paper_F_norm_mpmath(50)


def test_paper_F_reference_value_is_reproducible(paper_F_truth: tuple[object, object]) -> None:
    # source: the l-inf norm reference values quotes 6.3273234...; recomputed independently in
    # mpmath
    lo, hi = paper_F_truth
    with mpmath.workdps(50):
        assert hi - lo < mpmath.mpf(10) ** -40
        assert abs(lo - mpmath.mpf(PAPER_F_NORM)) < mpmath.mpf(10) ** -20
    assert PAPER_F_NORM.startswith("6.3273234")


@pytest.mark.parametrize(
    "realization",
    [
        PAPER_F,
        control.tf(*PAPER_F, True),
        scipy.signal.dlti(*PAPER_F, dt=1.0),
        control.ss(control.tf(*PAPER_F, True)),
    ],
    ids=["(num,den)", "control.tf", "scipy.dlti", "control.ss"],
)
def test_paper_F(realization: object, paper_F_truth: tuple[object, object]) -> None:
    lo, hi = paper_F_truth
    nb = linf_induced_norm(realization, rtol=RTOL)
    with mpmath.workdps(50):
        assert mpmath.mpf(nb.lower) <= lo and hi <= mpmath.mpf(nb.upper), nb
    _assert_gap(nb, RTOL)


@pytest.mark.parametrize("case", delay_cases(), ids=lambda c: c.name)
def test_pure_delay(case: ReferenceCase) -> None:
    # source: definition, z^-k has exactly one non-zero Markov parameter
    nb = linf_induced_norm(case.system, rtol=RTOL)
    _assert_contains_exact(nb, case)
    _assert_gap(nb, RTOL)
    assert nb.spectral_radius == 0.0  # nilpotent shift register
    assert nb.tail_bound.max() < 1e-300  # A^N B = 0 exactly: nothing left


def test_pure_delay_from_transfer_function() -> None:
    # source: definition, z^-3 = 1/z^3
    nb = linf_induced_norm(([1.0], [1.0, 0.0, 0.0, 0.0]), rtol=RTOL)
    assert Fraction(nb.lower) <= 1 <= Fraction(nb.upper)
    _assert_gap(nb, RTOL)


@pytest.mark.parametrize("case", static_gain_cases(), ids=lambda c: c.name)
def test_static_gain(case: ReferenceCase) -> None:
    # source: definition, N = |D|
    nb = linf_induced_norm(case.system, rtol=RTOL)
    _assert_contains_exact(nb, case)
    assert nb.horizon == 1
    np.testing.assert_array_equal(nb.tail_bound, 0.0)
    np.testing.assert_array_equal(nb.entrywise_upper, np.abs(case.D))


def test_static_gain_uses_rows_not_columns() -> None:
    # D = [[1, -2], [3, 0.5]]: max row sum 3.5, max column sum 4 (definition)
    nb = linf_induced_norm(np.array([[1.0, -2.0], [3.0, 0.5]]))
    assert nb.contains(3.5)
    assert not nb.contains(4.0)
    assert nb.argmax_row == 1


def test_mimo_row_max_not_column_max() -> None:
    # source: closed form per channel (reference_cases.row_max_case): N = [[1, 3], [3.5, 0.25]]
    case = row_max_case()
    assert case.norm == 4 and case.column_norm == Fraction(9, 2)
    nb = linf_induced_norm(case.system, rtol=RTOL)
    _assert_contains_exact(nb, case)
    assert not nb.contains(4.5)
    assert nb.argmax_row == 0
    # the transposed system has N transposed: now the row max is 4.5
    A, B, C, D = case.system
    nbt = linf_induced_norm((A.T, C.T, B.T, D.T), rtol=RTOL)
    assert nbt.contains(4.5) and not nbt.contains(4.0)
    np.testing.assert_allclose(nbt.entrywise_upper, nb.entrywise_upper.T, rtol=1e-8)


@pytest.mark.parametrize("tail", ["common", "per_row"])
def test_tail_modes_are_both_safe(tail: str) -> None:
    case = row_max_case()
    nb = linf_induced_norm(case.system, rtol=RTOL, tail=tail)
    _assert_contains_exact(nb, case)
    _assert_gap(nb, RTOL)


def test_feedthrough_dominated_entries_are_rounded_outward() -> None:
    # D = 1 and a Markov tail far below one ulp of 1: fl(1 + tail) = 1, so an entrywise bound
    # that is not rounded outward falls below / above the truth (closed form 1 + 2b).
    # Regression test: entrywise_upper was 1.0 < 1 + 2e-17, entrywise_lower 1+2^-52 > 1+0.6*2^-52.
    for b in (1e-17, 0.6 * 2.0**-53):
        nb = linf_induced_norm(([[0.5]], [[b]], [[1.0]], [[1.0]]))
        exact = 1 + 2 * Fraction(b)
        assert Fraction(nb.entrywise_lower[0, 0]) <= exact <= Fraction(nb.entrywise_upper[0, 0])
        assert Fraction(nb.lower) <= exact <= Fraction(nb.upper)


def test_badly_scaled_states_are_certified() -> None:
    # A benign system (rho = 0.5) in badly scaled coordinates: states 2^(-5 i). The Markov
    # parameters, hence the norm, do not depend on the coordinates (similarity invariance).
    # Regression test: the Stein verification used to fail ("too close to instability").
    n = 6
    A0 = 0.5 * np.eye(n) + 10.0 * np.eye(n, k=1)  # Jordan-like, large off-diagonal
    B0, C0 = np.ones((n, 1)), np.ones((1, n))
    truth = long_horizon_truth(A0, B0, C0, np.zeros((1, 1)))
    nb = linf_induced_norm((A0, B0, C0, np.zeros((1, 1))), rtol=RTOL)
    assert nb.lower <= truth.norm_hi and truth.norm_lo <= nb.upper
    t = 2.0 ** (-5 * np.arange(n))
    scaled = (A0 * t[None, :] / t[:, None], B0 / t[:, None], C0 * t[None, :], np.zeros((1, 1)))
    nbs = linf_induced_norm(scaled, rtol=RTOL)
    assert nbs.lower <= truth.norm_hi and truth.norm_lo <= nbs.upper
    _assert_gap(nbs, RTOL)


def test_defective_eigenvalue_near_unit_circle_is_a_clear_error() -> None:
    # Known limitation: a 3x3 Jordan block at 0.999 makes the Stein solution so ill-conditioned
    # (||W|| ~ 1e14 ||C'C||) that no Lyapunov inequality can be verified in float64.
    A = 0.999 * np.eye(3) + np.eye(3, k=1)
    with pytest.raises(NumericalError, match=r"non-normal .* better conditioned realization"):
        linf_induced_norm((A, np.ones((3, 1)), np.ones((1, 3)), np.zeros((1, 1))))


# --------------------------------------------------------------------------- property test


@st.composite
def stable_systems(draw: st.DrawFn) -> tuple[np.ndarray, ...]:
    """Random stable systems: dense, upper triangular with large off-diagonals, Jordan blocks,
    lightly damped rotations; spectral radius up to 0.999."""
    kind = draw(st.sampled_from(["dense", "upper", "jordan", "rotation"]))
    n = draw(st.integers(1, 5))
    m = draw(st.integers(1, 3))
    p = draw(st.integers(1, 3))
    rho = draw(st.sampled_from([0.0, 0.3, 0.9, 0.99, 0.999]) | st.floats(0.05, 0.999))
    offdiag = draw(st.sampled_from([0.5, 3.0, 10.0]))
    seed = draw(st.integers(0, 2**32 - 1))
    rng = np.random.default_rng(seed)
    if kind == "dense":
        A = rng.standard_normal((n, n))
        A *= rho / max(float(np.max(np.abs(np.linalg.eigvals(A)))), 1e-300)
    elif kind == "upper":  # non-normal: distinct eigenvalues, large off-diagonal entries
        d = rho * rng.uniform(-1.0, 1.0, n)
        d[0] = rho
        A = np.diag(d) + np.triu(offdiag * rng.standard_normal((n, n)), 1)
    elif kind == "jordan":  # a defective eigenvalue (size <= 3, rho <= 0.99; see limitation)
        k = min(n, 3)
        lam = min(rho, 0.99)
        A = np.zeros((n, n))
        A[:k, :k] = lam * np.eye(k) + offdiag * np.eye(k, k=1)
        A[k:, k:] = np.diag(lam * rng.uniform(-1.0, 1.0, n - k))
    else:  # lightly damped oscillatory pairs in non-orthogonal coordinates
        A = np.zeros((n, n))
        for i in range(0, n - 1, 2):
            th = rng.uniform(0.05, 3.0)
            A[i : i + 2, i : i + 2] = rho * np.array(
                [[np.cos(th), -np.sin(th)], [np.sin(th), np.cos(th)]]
            )
        if n % 2:
            A[-1, -1] = -rho
        T = np.eye(n) + np.triu(rng.standard_normal((n, n)), 1)
        A = T @ A @ np.linalg.inv(T)
    B = rng.standard_normal((n, m))
    C = rng.standard_normal((p, n))
    D = rng.standard_normal((p, m)) * draw(st.sampled_from([0.0, 1.0]))
    return A, B, C, D


@settings(max_examples=PROPERTY_EXAMPLES, deadline=None)
@given(stable_systems(), st.sampled_from(["common", "per_row"]))
def test_property_bracket_contains_long_horizon_truth(
    system: tuple[np.ndarray, ...], tail: str
) -> None:
    truth = long_horizon_truth(*system)
    nb = _certify(system, tail=tail)
    # lower <= truth <= upper, entrywise and for the norm (truth is a bracket [lo, hi] itself:
    # these checks can only fail if the certificate is wrong)
    assert nb.lower <= truth.norm_hi, (nb, truth.norm_hi)
    assert truth.norm_lo <= nb.upper, (nb, truth.norm_lo)
    assert np.all(nb.entrywise_lower <= truth.hi)
    assert np.all(truth.lo <= nb.entrywise_upper)
    _assert_gap(nb, nb.rtol)
    # the referee is sharp enough to have caught an error of the size of the gap
    assert truth.norm_hi - truth.norm_lo <= TRUTH_WIDTH * max(truth.norm_hi, 1e-300)


def test_long_horizon_truth_matches_exact_references() -> None:
    # validates the referee itself against closed forms (reference_cases sources)
    for case in first_order_cases() + delay_cases() + static_gain_cases() + [row_max_case()]:
        truth = long_horizon_truth(*case.system)
        for i, row in enumerate(case.N):
            for j, exact in enumerate(row):
                assert Fraction(truth.lo[i, j]) <= exact <= Fraction(truth.hi[i, j]), case.name


def test_long_horizon_truth_matches_mpmath_for_paper_F(
    paper_F_truth: tuple[object, object],
) -> None:
    G = as_system(PAPER_F)
    truth = long_horizon_truth(G.A, G.B, G.C, G.D)
    lo, hi = paper_F_truth
    with mpmath.workdps(50):
        assert mpmath.mpf(truth.norm_lo) <= lo and hi <= mpmath.mpf(truth.norm_hi)


# --------------------------------------------------------------------------- floating point


def _awkward_system() -> tuple[np.ndarray, ...]:
    """2 states, 2 inputs, 2 outputs with entries that are not short binary fractions."""
    A = np.array([[0.1, 1.0 / 3.0], [-0.7, 0.3]]) * 0.9
    B = np.array([[1.0 / 7.0, -0.3], [0.2, 1.0 / 11.0]])
    C = np.array([[0.6, -1.0 / 3.0], [np.pi / 10, np.e / 10]])
    D = np.array([[0.0, 0.1], [0.0, 0.0]])
    return A, B, C, D


def _mp_truncated_sum(system: tuple[np.ndarray, ...], horizon: int, dps: int = 60) -> np.ndarray:
    """``sum_{k < horizon} |h[k]|`` entrywise in mpmath (exact float inputs, ``dps`` digits)."""
    A, B, C, D = system
    with mpmath.workdps(dps):
        Am, Bm, Cm = (mpmath.matrix(M.tolist()) for M in (A, B, C))
        acc = [[abs(mpmath.mpf(D[i, j])) for j in range(B.shape[1])] for i in range(C.shape[0])]
        X = Bm
        for _ in range(1, horizon):
            H = Cm * X
            for i in range(C.shape[0]):
                for j in range(B.shape[1]):
                    acc[i][j] += abs(H[i, j])
            X = Am * X
        return np.array([[mpmath.mpf(x) for x in row] for row in acc], dtype=object)


def fp_margin_vs_actual_error() -> tuple[np.ndarray, np.ndarray]:
    """Entrywise (fp margin, actual rounding error) of the truncated sum, awkward system.

    The float truncated sum is recomputed with the same operations as the code (recursion
    ``X <- A X``, then ``|C X|`` summed); the exact value comes from mpmath at 60 digits.
    """
    system = _awkward_system()
    nb = linf_induced_norm(system, rtol=1e-12)
    h = markov(system, nb.horizon)
    float_sum = np.abs(h).sum(axis=0)
    exact = _mp_truncated_sum(system, nb.horizon)
    err = np.array([[float(abs(mpmath.mpf(float_sum[i, j]) - exact[i, j])) for j in range(2)]
                    for i in range(2)])
    return np.array(nb.fp_margin), err


def test_fp_margin_bounds_the_actual_rounding_error() -> None:
    margin, err = fp_margin_vs_actual_error()
    assert np.count_nonzero(err) >= 2  # not vacuous: the float sums are not exact
    assert np.all(margin >= err), (margin, err)
    ratio = margin[err > 0] / err[err > 0]
    assert ratio.max() < 1e6  # and not absurdly loose (measured: 10-100, see the report)


def test_margin_limited_certificate_is_safe_against_mpmath() -> None:
    # rtol = 1e-15 is below what the margin allows: the message names an achievable rtol,
    # and the certificate at that rtol must contain the mpmath truth (truncated sum + closed
    # tail: rho ~ 0.55, 400 terms leave < 1e-60)
    system = _awkward_system()
    with pytest.raises(NumericalError, match=r"use rtol >= [0-9.e-]+"):
        linf_induced_norm(system, rtol=1e-15)
    nb = _certify(system, rtol=1e-15)
    assert nb.rtol > 1e-15
    exact = _mp_truncated_sum(system, 400)
    with mpmath.workdps(60):
        for i in range(2):
            for j in range(2):
                assert mpmath.mpf(nb.entrywise_lower[i, j]) <= exact[i, j]
                assert exact[i, j] <= mpmath.mpf(nb.entrywise_upper[i, j])
        row = max(sum(exact[i, j] for j in range(2)) for i in range(2))
        assert mpmath.mpf(nb.lower) <= row <= mpmath.mpf(nb.upper)


def test_numerical_error_when_fp_margin_exceeds_rtol() -> None:
    # rho = 0.9999: ~3e5 terms for rtol 1e-13, where the summation margin alone is ~3e-11
    G = ([[0.9999]], [[1.0]], [[1.0]], [[0.0]])
    with pytest.raises(NumericalError, match=r"floating-point margin .* alone exceeds .* use rtol"):
        linf_induced_norm(G, rtol=1e-13)


# --------------------------------------------------------------------------- errors


def test_horizon_error_names_the_horizon_needed() -> None:
    # pole within 1e-6 of the unit circle: the closed form needs H = log(rtol)/log(a) ~ 4.1e7
    a = 1.0 - 5e-7
    with pytest.raises(HorizonError, match=r"horizon needed is about \d+") as info:
        linf_induced_norm(([[a]], [[1.0]], [[1.0]], [[0.0]]), rtol=RTOL, max_horizon=1000)
    needed = int(re.search(r"about (\d+)", str(info.value)).group(1))
    closed_form = np.log(RTOL) / np.log(a)
    assert closed_form <= needed <= 2 * closed_form


@pytest.mark.parametrize("a", [0.9, 0.99, -0.995, 0.999])
def test_horizon_error_advice_is_sufficient(a: float) -> None:
    G = ([[a]], [[1.0]], [[1.0]], [[0.0]])
    with pytest.raises(HorizonError, match=r"raise max_horizon or rtol") as info:
        linf_induced_norm(G, rtol=RTOL, max_horizon=10)
    needed = int(re.search(r"about (\d+)", str(info.value)).group(1))
    nb = linf_induced_norm(G, rtol=RTOL, max_horizon=needed)  # following the advice works
    assert nb.horizon <= needed


@pytest.mark.parametrize(
    ("A", "match"),
    [
        ([[1.0]], r"not stable: eigenvalue 1 .* Schur"),
        ([[-1.0]], r"not stable"),
        ([[1.0 - 1e-13]], r"modulus 1 >= 1 - 1e-12"),  # 1 - 1e-13: within STABILITY_MARGIN
        ([[0.0, -1.0], [1.0, 0.0]], r"not stable"),  # rotation: eigenvalues +-i
        ([[1.2]], r"not stable: eigenvalue 1\.2"),
        ([[0.5, 0.0], [0.0, -1.5]], r"eigenvalue -1\.5"),
    ],
)
def test_unstable_or_marginal(A: list[list[float]], match: str) -> None:
    n = len(A)
    with pytest.raises(UnstableSystemError, match=match):
        linf_induced_norm((A, np.ones((n, 1)), np.ones((1, n)), [[0.0]]))


@pytest.mark.parametrize(
    ("rtol", "exc", "match"),
    [
        (0.0, InputError, r"rtol must be positive; found 0"),
        (-1e-3, InputError, r"rtol must be positive; found -0\.001"),
        (1.0, InputError, r"rtol must be in \(0, 1\); found 1\.0"),
        (2.5, InputError, r"rtol must be in \(0, 1\); found 2\.5"),
        (float("nan"), InputError, r"rtol must be a real number; found NaN"),
        (float("inf"), InputError, r"rtol must be finite"),
        ("tight", InputError, r"rtol must be a real number"),
    ],
)
def test_bad_rtol(rtol: object, exc: type, match: str) -> None:
    with pytest.raises(exc, match=match):
        linf_induced_norm(PAPER_G, rtol=rtol)


@pytest.mark.parametrize(
    ("max_horizon", "match"),
    [(0, r"max_horizon must be positive"), (2.5, r"max_horizon must be a positive integer"),
     ("long", r"max_horizon must be a real number")],
)
def test_bad_max_horizon(max_horizon: object, match: str) -> None:
    with pytest.raises(InputError, match=match):
        linf_induced_norm(PAPER_G, max_horizon=max_horizon)


def test_bad_tail_option() -> None:
    with pytest.raises(InputError, match=r"tail must be one of \('common', 'per_row'\)"):
        linf_induced_norm(PAPER_G, tail="rowwise")


@pytest.mark.parametrize(
    ("system", "exc", "match"),
    [
        (([[np.nan]], [[1.0]], [[1.0]], [[0.0]]), InputError, r"A must contain only finite"),
        (([[0.5]], [[np.inf]], [[1.0]], [[0.0]]), InputError, r"B must contain only finite"),
        (([[0.5]], [[1.0]], [[-np.inf]], [[0.0]]), InputError, r"C must contain only finite"),
        (([[0.5]], [[1.0]], [[1.0]], [[np.nan]]), InputError, r"D must contain only finite"),
        (([[0.5, 0.1]], [[1.0]], [[1.0]], [[0.0]]), DimensionError, r"A must be square"),
        (([[0.5]], [[1.0, 2.0]], [[1.0]], [[0.0]]), DimensionError,
         r"B has the wrong shape; expected \(1, 1\) instead of \(1, 2\)"),
        (([[0.5]], [[1.0]], [[1.0], [2.0]], [[0.0]]), DimensionError,
         r"C has the wrong shape; expected \(1, 1\) instead of \(2, 1\)"),
        (control.tf([1.0], [1.0, 0.5]), ContinuousTimeError,
         r"control\.sample_system.*scipy\.signal\.cont2discrete"),
        (control.ss([[-1.0]], [[1.0]], [[1.0]], [[0.0]]), ContinuousTimeError,
         r"continuous-time \(dt=0\).*control\.sample_system"),
        (scipy.signal.lti([1.0], [1.0, 0.5]), ContinuousTimeError,
         r"continuous-time scipy system.*scipy\.signal\.cont2discrete"),
        ("G", InputError, r"cannot interpret an object of type str"),
    ],
)
def test_bad_system(system: object, exc: type, match: str) -> None:
    with pytest.raises(exc, match=match):
        linf_induced_norm(system)


# --------------------------------------------------------------------------- result object


def test_norm_bound_result_object() -> None:
    nb = linf_induced_norm(row_max_case().system, rtol=RTOL)
    d = nb.to_dict()
    assert json.loads(json.dumps(d)) == d
    assert set(d) >= {"lower", "upper", "entrywise_lower", "entrywise_upper", "horizon",
                      "tail_bound", "fp_margin", "spectral_radius", "rtol", "method"}
    assert re.fullmatch(r"NormBound\(lower=\S+, upper=\S+, gap=\S+, horizon=\d+, shape=\(2, 2\)\)",
                        repr(nb))
    assert nb.gap == nb.upper - nb.lower
    assert nb.spectral_radius == pytest.approx(0.875)
    for arr in (nb.entrywise_lower, nb.entrywise_upper, nb.tail_bound, nb.fp_margin):
        assert arr.shape == (2, 2)
        with pytest.raises(ValueError, match="read-only"):
            arr[0, 0] = 0.0
    with pytest.raises(AttributeError):
        nb.upper = 0.0  # type: ignore[misc]
    # entrywise bounds are consistent with the norm bounds
    assert nb.lower <= nb.entrywise_lower.sum(axis=1).max() * (1 + 1e-15)
    assert nb.upper >= nb.entrywise_upper.sum(axis=1).max()



# Regression (code review): with B = 0 or C = 0 the result reported spectral_radius = 0
# whatever A was.
@pytest.mark.parametrize("B, C", [([[0.0]], [[1.0]]), ([[1.0]], [[0.0]])])
def test_spectral_radius_is_reported_when_the_dynamics_are_invisible(B, C):
    nb = linf_induced_norm(([[0.5]], B, C, [[2.0]]))
    assert nb.spectral_radius == 0.5 and nb.lower <= 2.0 <= nb.upper and nb.gap < 1e-15


# --------------------------------------------------------------------------- defaults, structure


def lightly_damped_modal(seed: int, n: int = 10, rho: float = 0.998) -> tuple[np.ndarray, ...]:
    """Random lightly damped modal system: rotations with radii in [0.99, rho] (one at rho) in
    non-orthogonal coordinates ``T = I + 0.3 randn``, 2 inputs, 2 outputs, no feedthrough."""
    rng = np.random.default_rng(seed)
    A = np.zeros((n, n))
    radii = np.concatenate([[rho], rng.uniform(0.99, rho, n // 2 - 1)])
    for i in range(n // 2):
        th = rng.uniform(0.02, 1.5)
        A[2 * i:2 * i + 2, 2 * i:2 * i + 2] = radii[i] * np.array(
            [[np.cos(th), -np.sin(th)], [np.sin(th), np.cos(th)]])
    T = np.eye(n) + 0.3 * rng.standard_normal((n, n))
    A = T @ A @ np.linalg.inv(T)
    return A, rng.standard_normal((n, 2)), rng.standard_normal((2, n)), np.zeros((2, 2))


#: Seed of the 10-state rho = 0.998 reference case: before the blocked engine the default
#: refused it ("floating-point margin ... relative 7.5e-10 ... use rtol >= 3e-09").
LIGHTLY_DAMPED_SEED = 19


def test_lightly_damped_10_states_certified_at_the_default() -> None:
    system = lightly_damped_modal(LIGHTLY_DAMPED_SEED)
    assert abs(np.max(np.abs(np.linalg.eigvals(system[0]))) - 0.998) < 1e-12
    nb = linf_induced_norm(system)
    assert nb.rtol is None and nb.achieved_rtol <= RTOL
    truth = long_horizon_truth(*system)
    assert nb.lower <= truth.norm_hi and truth.norm_lo <= nb.upper
    assert np.all(nb.entrywise_lower <= truth.hi) and np.all(truth.lo <= nb.entrywise_upper)


def test_default_never_refuses_for_want_of_digits() -> None:
    # rho = 0.9999 with rtol = 1e-13 is below what the margin allows: the explicit request
    # raises (naming the achievable rtol), the default returns the tightest bracket and says so
    G = ([[0.9999]], [[1.0]], [[1.0]], [[0.0]])
    with pytest.raises(NumericalError, match=r"use rtol >= "):
        linf_induced_norm(G, rtol=1e-13)
    nb = linf_induced_norm(G)
    assert nb.rtol is None and 0 < nb.achieved_rtol <= RTOL
    assert Fraction(nb.lower) <= 1 / (1 - Fraction(0.9999)) <= Fraction(nb.upper)  # closed form
    assert nb.achieved_rtol == pytest.approx(nb.gap / nb.upper)
    assert nb.to_dict()["achieved_rtol"] == nb.achieved_rtol


def _mp_rotation_sum(A: np.ndarray, b: np.ndarray, c: np.ndarray, horizon: int) -> object:
    """``sum_{k < horizon} |c A^k b|`` in mpmath at 40 digits (exact float inputs)."""
    with mpmath.workdps(40):
        a = [[mpmath.mpf(float(v)) for v in row] for row in A]
        x1, x2 = mpmath.mpf(float(b[0])), mpmath.mpf(float(b[1]))
        c1, c2 = mpmath.mpf(float(c[0])), mpmath.mpf(float(c[1]))
        acc = mpmath.mpf(0)
        for _ in range(horizon):
            acc += abs(c1 * x1 + c2 * x2)
            x1, x2 = a[0][0] * x1 + a[0][1] * x2, a[1][0] * x1 + a[1][1] * x2
        return acc


@pytest.mark.parametrize("theta", [0.37, 2.1])
def test_rounding_margin_against_mpmath_on_a_rotation_rho_09999(theta: float) -> None:
    # the truncated sum of the certificate is within its margin of the exact sum (mpmath over
    # the same horizon): lower <= exact_truncated and exact_truncated + tail <= upper; and the
    # margin stays near horizon * u (not the old first-order bound, which grew like 1/(1-rho)^2)
    rho = 0.9999
    A = rho * np.array([[np.cos(theta), -np.sin(theta)], [np.sin(theta), np.cos(theta)]])
    b, c = np.array([1.0, 0.3]), np.array([0.7, -1.1])
    nb = linf_induced_norm((A, b[:, None], c[None, :], [[0.0]]))
    exact = _mp_rotation_sum(A, b, c, nb.horizon - 1)
    with mpmath.workdps(40):
        assert mpmath.mpf(nb.lower) <= exact
        assert exact + mpmath.mpf(float(nb.tail_bound[0, 0])) <= mpmath.mpf(nb.upper)
        rel_margin = float(nb.fp_margin[0, 0] / exact)
    assert rel_margin < 100 * nb.horizon * UNIT_ROUNDOFF
    assert nb.achieved_rtol <= RTOL


def test_quarter_rotation_closed_form() -> None:
    # A = [[0, -r], [r, 0]]: A^2 = -r^2 I, so with b = e1, c = e1' the Markov parameters are
    # (-r^2)^j at odd k and exactly 0 at even k: N = 1 / (1 - r^2) (closed form, exact rational)
    r = 0.9999
    nb = linf_induced_norm(([[0.0, -r], [r, 0.0]], [[1.0], [0.0]], [[1.0, 0.0]], [[0.0]]))
    exact = 1 / (1 - Fraction(r) ** 2)
    assert Fraction(nb.lower) <= exact <= Fraction(nb.upper)
    assert nb.achieved_rtol <= RTOL


def test_structural_zeros_are_exact() -> None:
    # two decoupled channels (u1 -> y1, u2 -> y2) plus a feedthrough D21: the cross entries have
    # no path through the states, so N = |D| exactly with zero margin and zero tail
    A = np.diag([0.9, -0.5])
    nb = linf_induced_norm((A, np.eye(2), np.eye(2), [[0.0, 0.0], [0.25, 0.0]]))
    assert nb.entrywise_lower[0, 1] == nb.entrywise_upper[0, 1] == 0.0
    assert nb.entrywise_lower[1, 0] == nb.entrywise_upper[1, 0] == 0.25
    assert nb.fp_margin[0, 1] == nb.fp_margin[1, 0] == 0.0
    assert nb.tail_bound[0, 1] == nb.tail_bound[1, 0] == 0.0
    assert nb.lower <= 10.0 <= nb.upper  # 1/(1 - 0.9), closed form


def test_p11_structure_with_the_one_step_estimator() -> None:
    # w_hat <- u_oco = 0 and w_hat <- q = B z^-1 (the LFT of paper Section III-A): exact zeros,
    # |B| bracketed
    A, B, _, _ = lightly_damped_modal(5, n=6, rho=0.99)
    K = np.asarray(control.dlqr(A, B, np.eye(6), np.eye(2))[0])
    lft = build_lft((A, B), K)
    nb = linf_induced_norm(lft.P11)
    blk = np.ix_(lft.R2, lft.C2)
    assert np.all(nb.entrywise_upper[blk] == 0) and np.all(nb.fp_margin[blk] == 0)
    blk = np.ix_(lft.R2, lft.C1)
    assert np.all(nb.entrywise_lower[blk] <= np.abs(B))
    assert np.all(np.abs(B) <= nb.entrywise_upper[blk])
    assert nb.achieved_rtol <= RTOL


def test_power_of_two_scalings_scale_the_bounds() -> None:
    # states, inputs and outputs scaled by powers of two (by up to 2^200): the same Markov
    # parameters up to exact factors; the internal scalings make the bounds scale with them
    # (to 1e-9 relative: the balancing of the scaled A may pick other powers of two)
    A, B, C, D = lightly_damped_modal(7, n=6, rho=0.995)
    nb = linf_induced_norm((A, B, C, D))
    t = 2.0 ** np.array([40, -3, 7, 0, -60, 12])
    s_in, s_out = 2.0 ** np.array([100, -30]), 2.0 ** np.array([-200, 5])
    scaled = ((A / t[:, None]) * t[None, :], (B / t[:, None]) * s_in[None, :],
              (C * t[None, :]) * s_out[:, None], D)
    nbs = linf_induced_norm(scaled)
    factor = s_out[:, None] * s_in[None, :]
    np.testing.assert_allclose(nbs.entrywise_upper, nb.entrywise_upper * factor, rtol=RTOL)
    np.testing.assert_allclose(nbs.entrywise_lower, nb.entrywise_lower * factor, rtol=RTOL)
    assert nbs.achieved_rtol <= RTOL


def test_state_rescaling_changes_the_norm_by_less_than_the_gap() -> None:
    # a non-power-of-two diagonal similarity: the Markov parameters agree to rounding, and the
    # two certified brackets overlap and have the same width class
    A, B, C, D = lightly_damped_modal(8, n=8, rho=0.997)
    t = np.random.default_rng(8).uniform(0.1, 10.0, 8)
    nb = linf_induced_norm((A, B, C, D))
    nbs = linf_induced_norm(((A / t[:, None]) * t[None, :], B / t[:, None], C * t[None, :], D))
    assert nb.lower <= nbs.upper and nbs.lower <= nb.upper
    assert abs(nbs.upper - nb.upper) <= 1e-9 * nb.upper


@st.composite
def structured_systems(draw: st.DrawFn) -> tuple[np.ndarray, ...]:
    """Block-diagonal systems with lightly damped modes, decoupled channels and feedthrough."""
    seed = draw(st.integers(0, 2**32 - 1))
    rng = np.random.default_rng(seed)
    nblocks = draw(st.integers(1, 3))
    rho = draw(st.sampled_from([0.5, 0.99, 0.999, 0.9995]))
    blocks = []
    for _ in range(nblocks):
        th = rng.uniform(0.05, 3.0)
        r = rho * rng.uniform(0.97, 1.0)
        blocks.append(r * np.array([[np.cos(th), -np.sin(th)], [np.sin(th), np.cos(th)]]))
    A = scipy.linalg.block_diag(*blocks)
    n = A.shape[0]
    B = rng.standard_normal((n, 2)) * (rng.uniform(size=(n, 2)) < 0.6)
    C = rng.standard_normal((2, n)) * (rng.uniform(size=(2, n)) < 0.6)
    D = rng.standard_normal((2, 2)) * draw(st.sampled_from([0.0, 1.0]))
    return A, B, C, D


@settings(max_examples=12, deadline=None, derandomize=True)
@given(structured_systems())
def test_property_structured_bracket_contains_truth(system: tuple[np.ndarray, ...]) -> None:
    truth = long_horizon_truth(*system)
    nb = linf_induced_norm(system)
    assert np.all(nb.entrywise_lower <= truth.hi) and np.all(truth.lo <= nb.entrywise_upper)
    assert nb.lower <= truth.norm_hi and truth.norm_lo <= nb.upper


# --------------------------------------------------------------------------------------------
# numerical edge cases: poles near the unit circle, defective A, D-only systems


@pytest.mark.parametrize("eps", [1e-6, 1e-7, 1e-9])
def test_pole_near_unit_circle_stops_at_max_horizon_and_says_what_is_needed(eps):
    # the work is bounded by max_horizon (a parameter), not by a clock: the error says where it
    # stopped and which horizon rtol needs
    rho, max_horizon = 1.0 - eps, 2**12
    with pytest.raises(HorizonError, match=r"horizon needed is about (\d+)") as info:
        linf_induced_norm(([[rho]], [[1.0]], [[1.0]], [[0.0]]), rtol=1e-9,
                          max_horizon=max_horizon)
    message = str(info.value)
    reached = int(re.search(r"at the largest horizon (\d+)", message).group(1))
    assert reached <= max_horizon and "max_horizon" in message
    needed = int(re.search(r"horizon needed is about (\d+)", message).group(1))
    # the tail of rho^k / (1 - rho) drops below rtol after log(rtol) / log(rho) samples
    ideal = math.log(1e-9) / math.log(rho)
    assert 0.5 * ideal <= needed <= 4 * ideal


@pytest.mark.slow
def test_pole_1e6_from_the_unit_circle_is_certified_when_the_horizon_allows():
    # source: closed form |cb| / (1 - |a|) = 1e6 (geometric series)
    nb = linf_induced_norm(([[1 - 1e-6]], [[1.0]], [[1.0]], [[0.0]]), rtol=1e-3,
                           max_horizon=2**25)
    exact = 1.0 / float(np.float64(1.0) - np.float64(1 - 1e-6))
    assert nb.lower <= exact <= nb.upper


@pytest.mark.parametrize("rho", [1.0, 1.0 - 1e-13, -1.0, 1.5])
def test_marginally_stable_is_unstable_error(rho):
    with pytest.raises(UnstableSystemError, match="not stable"):
        linf_induced_norm(([[rho]], [[1.0]], [[1.0]], [[0.0]]))


@pytest.mark.parametrize("lam, size", [(0.5, 2), (0.5, 5), (-0.8, 3), (0.9, 4), (0.0, 6)])
def test_defective_A_jordan_block_contains_the_truth(lam, size):
    A = lam * np.eye(size) + np.diag(np.ones(size - 1), 1)  # one Jordan block
    G = DiscreteSystem(A, np.eye(size)[:, -1:], np.eye(size)[:1], [[0.0]])
    try:
        nb = linf_induced_norm(G, rtol=1e-8)
    except NumericalError:  # declining is allowed (a clean NumericalError), a wrong answer not
        return
    tb = truth_bracket(G)
    assert tb.decided
    assert nb.entrywise_upper[0, 0] >= tb.lo[0, 0] and nb.entrywise_lower[0, 0] <= tb.hi[0, 0]


def test_defective_A_near_the_circle_declines_or_is_right():
    A = 0.99 * np.eye(5) + np.diag(np.ones(4), 1)
    G = DiscreteSystem(A, np.eye(5)[:, -1:], np.eye(5)[:1], [[0.0]])
    try:
        nb = linf_induced_norm(G, rtol=1e-6)
    except NumericalError:
        return
    tb = truth_bracket(G, max_horizon=2**23)
    assert not tb.decided or (nb.upper >= tb.lo.max() and nb.lower <= tb.hi.max())


@pytest.mark.parametrize("sys, N", [
    (2.0, [[2.0]]),
    (np.array([[1.0, -2.0], [3.0, 0.5]]), [[1.0, 2.0], [3.0, 0.5]]),
    (DiscreteSystem([[0.5]], [[0.0]], [[1.0]], [[-3.0]]), [[3.0]]),  # B = 0
    (DiscreteSystem([[0.5]], [[1.0]], [[0.0]], [[0.25]]), [[0.25]]),  # C = 0
    (DiscreteSystem(np.zeros((0, 0)), np.zeros((0, 2)), np.zeros((1, 0)), [[1.0, -1.0]]),
     [[1.0, 1.0]]),
])
def test_D_only_systems_are_exact(sys, N):
    # source: definition -- only h[0] = D is non-zero, N = |D|
    nb = linf_induced_norm(sys)
    np.testing.assert_allclose(nb.entrywise_upper, N, rtol=1e-15)
    np.testing.assert_allclose(nb.entrywise_lower, N, rtol=1e-15)


def test_an_overflowing_impulse_response_raises_instead_of_a_nan_bound():
    with np.errstate(all="ignore"), pytest.raises(NumericalError, match="overflow"):
        linf_induced_norm((0.9, 1e200, 1e200, 0.0), max_horizon=1000)
