"""Tests of robust_oco_cert.systems: DiscreteSystem, as_system, markov, series.

Conversions are checked against the Markov parameters of the source object computed by the
source library (scipy.signal.dimpulse, control.impulse_response); ``series`` against a direct,
hand-written time-domain simulation of the two systems one after the other.
"""

from __future__ import annotations

import dataclasses
import importlib.util
import warnings

import control
import numpy as np
import pytest
import scipy.signal
from hypothesis import given, settings
from hypothesis import strategies as st

from robust_oco_cert import (
    DimensionError,
    DiscreteSystem,
    InputError,
    UnstableSystemError,
    as_system,
    markov,
)
from robust_oco_cert.exceptions import ContinuousTimeError
from robust_oco_cert.systems import STABILITY_MARGIN, series, spectral_radius

#: Agreement of two float computations of the same Markov parameters / simulation.
ATOL = 1e-12
#: Horizon used when comparing impulse responses.
N_SAMPLES = 40
#: Both names must appear in every continuous-time rejection: the two ways to discretise.
CT_HINT = r"control\.sample_system.*scipy\.signal\.cont2discrete"


def _random_system(rng: np.random.Generator, n: int, m: int, p: int, rho: float = 0.9):
    A = rng.standard_normal((n, n))
    A *= rho / np.max(np.abs(np.linalg.eigvals(A)))
    return A, rng.standard_normal((n, m)), rng.standard_normal((p, n)), rng.standard_normal((p, m))


def _markov(A, B, C, D, n: int) -> np.ndarray:
    """Reference Markov parameters by explicit matrix powers (definition h[k] = C A^(k-1) B)."""
    A, B, C, D = (np.atleast_2d(np.asarray(M, dtype=float)) for M in (A, B, C, D))
    h = [D] + [C @ np.linalg.matrix_power(A, k - 1) @ B for k in range(1, n)]
    return np.array(h)


# --------------------------------------------------------------------------- DiscreteSystem


def test_discrete_system_shapes_and_properties() -> None:
    G = DiscreteSystem(np.eye(3) * 0.5, np.ones((3, 2)), np.ones((4, 3)), np.zeros((4, 2)), 0.1)
    assert (G.nstates, G.ninputs, G.noutputs) == (3, 2, 4)
    assert G.dt == 0.1
    assert G.spectral_radius == pytest.approx(0.5)
    assert repr(G) == "DiscreteSystem(nstates=3, ninputs=2, noutputs=4, dt=0.1, rho=0.5)"


def test_discrete_system_scalars_become_matrices() -> None:
    G = DiscreteSystem(0.5, 1.0, 2.0, 0.0)
    for M in (G.A, G.B, G.C, G.D):
        assert M.shape == (1, 1)
    assert G.dt is True


def test_static_gain_has_empty_A() -> None:
    G = DiscreteSystem([], [], [], [[1.0, 2.0]])
    assert (G.nstates, G.ninputs, G.noutputs) == (0, 2, 1)
    assert G.A.shape == (0, 0) and G.B.shape == (0, 2) and G.C.shape == (1, 0)
    assert G.spectral_radius == 0.0
    G.check_stable()  # a static gain is stable


def test_discrete_system_is_frozen_and_read_only() -> None:
    A = np.array([[0.5]])
    G = DiscreteSystem(A, [[1.0]], [[1.0]], [[0.0]])
    with pytest.raises(dataclasses.FrozenInstanceError):
        G.A = np.eye(1)  # type: ignore[misc]
    with pytest.raises(ValueError, match="read-only"):
        G.A[0, 0] = 2.0
    A[0, 0] = 0.25  # the system holds a copy
    assert G.A[0, 0] == 0.5


@pytest.mark.parametrize(
    ("dt", "exc", "match"),
    [
        (0, ContinuousTimeError, r"dt=0 denotes a continuous-time system.*" + CT_HINT),
        (0.0, ContinuousTimeError, CT_HINT),
        (None, ContinuousTimeError,
         r"dt=None, which python-control reads as an unspecified timebase.*dt=True.*" + CT_HINT),
        (False, ContinuousTimeError, r"dt=False"),
        (-0.1, InputError, r"dt must be nonnegative; found -0\.1"),
        (float("nan"), InputError, r"dt must be a real number; found NaN"),
        (float("inf"), InputError, r"dt must be finite"),
        ("fast", InputError, r"dt must be a real number; found 'fast'"),
    ],
)
def test_bad_dt(dt: object, exc: type, match: str) -> None:
    with pytest.raises(exc, match=match):
        DiscreteSystem([[0.5]], [[1.0]], [[1.0]], [[0.0]], dt)


@pytest.mark.parametrize(
    ("matrices", "exc", "match"),
    [
        (([[np.nan]], [[1.0]], [[1.0]], [[0.0]]), InputError, r"A must contain only finite"),
        (([[0.5]], [[np.inf]], [[1.0]], [[0.0]]), InputError, r"B must contain only finite"),
        (([[0.5]], [[1.0]], [[np.nan]], [[0.0]]), InputError, r"C must contain only finite"),
        (([[0.5]], [[1.0]], [[1.0]], [[-np.inf]]), InputError, r"D must contain only finite"),
        ((["a"], [[1.0]], [[1.0]], [[0.0]]), InputError, r"A must be a real numeric array"),
        (([[0.5, 0.0]], [[1.0]], [[1.0]], [[0.0]]), DimensionError,
         r"A must be square; found shape \(1, 2\)"),
        (([0.5, 0.1], [[1.0]], [[1.0]], [[0.0]]), DimensionError,  # was a bare ValueError
         r"A must be square; found shape \(2,\)"),
        ((np.zeros((2, 2, 2)), [[1.0]], [[1.0]], [[0.0]]), DimensionError, r"A must be square"),
        ((np.eye(2), np.ones((3, 1)), np.ones((1, 2)), [[0.0]]), DimensionError,
         r"B has the wrong shape; expected \(2, 1\) instead of \(3, 1\)"),
        ((np.eye(2), np.ones((2, 1)), np.ones((1, 3)), [[0.0]]), DimensionError,
         r"C has the wrong shape; expected \(1, 2\) instead of \(1, 3\)"),
        ((np.eye(2), np.ones((2, 1)), np.ones((1, 2)), np.zeros((2, 2))), DimensionError,
         r"B has the wrong shape; expected \(2, 2\) instead of \(2, 1\)"),
        ((np.eye(2), np.ones((2, 1)), np.ones((1, 2)), np.zeros((1, 1, 1))), DimensionError,
         r"D must be a matrix \(2-D\); found shape \(1, 1, 1\)"),
    ],
)
def test_bad_matrices(matrices: tuple, exc: type, match: str) -> None:
    with pytest.raises(exc, match=match):
        DiscreteSystem(*matrices)
    with pytest.raises(exc, match=match):
        as_system(matrices)


@pytest.mark.parametrize(
    ("A", "match"),
    [
        ([[1.0]], r"eigenvalue 1 of its state matrix A has modulus 1 >= 1 - 1e-12"),
        ([[1.0 - STABILITY_MARGIN / 2]], r"modulus 0\.999999999999 >= 1 - 1e-12"),
        ([[0.0, -1.0], [1.0, 0.0]], r"eigenvalue [0-9.e+-]*\+?-?1j"),
        ([[2.0, 0.0], [0.0, 0.1]], r"eigenvalue 2 "),
    ],
)
def test_check_stable(A: list, match: str) -> None:
    n = len(A)
    G = DiscreteSystem(A, np.ones((n, 1)), np.ones((1, n)), [[0.0]])
    with pytest.raises(UnstableSystemError, match=r"^plant is not stable: .*Schur-stable"):
        G.check_stable("plant")
    with pytest.raises(UnstableSystemError, match=match):
        G.check_stable()


def test_check_stable_accepts_just_inside() -> None:
    DiscreteSystem([[1.0 - 2 * STABILITY_MARGIN]], [[1.0]], [[1.0]], [[0.0]]).check_stable()


def test_spectral_radius() -> None:
    assert spectral_radius(np.zeros((0, 0))) == 0.0
    assert spectral_radius(np.array([[0.0, -0.5], [0.5, 0.0]])) == pytest.approx(0.5)
    assert spectral_radius(np.array([[0.9, 100.0], [0.0, -0.95]])) == pytest.approx(0.95)


def test_getitem_selects_outputs_and_inputs() -> None:
    rng = np.random.default_rng(1)
    G = DiscreteSystem(*_random_system(rng, 4, 3, 2))
    h = markov(G, N_SAMPLES)
    np.testing.assert_allclose(markov(G[1, 2], N_SAMPLES), h[:, 1:2, 2:3], atol=ATOL)
    np.testing.assert_allclose(markov(G[:, 0:2], N_SAMPLES), h[:, :, 0:2], atol=ATOL)


def test_to_control_round_trip() -> None:
    rng = np.random.default_rng(2)
    G = DiscreteSystem(*_random_system(rng, 3, 2, 2), dt=0.5)
    back = as_system(G.to_control())
    for name in "ABCD":
        np.testing.assert_array_equal(getattr(back, name), getattr(G, name))
    assert back.dt == 0.5


# --------------------------------------------------------------------------- as_system


def test_as_system_returns_discrete_system_unchanged() -> None:
    G = DiscreteSystem([[0.5]], [[1.0]], [[1.0]], [[0.0]])
    assert as_system(G) is G


def test_as_system_tuple_with_dt() -> None:
    G = as_system(([[0.5]], [[1.0]], [[1.0]], [[0.0]]), dt=0.2)
    assert G.dt == 0.2 and G.nstates == 1


@pytest.mark.parametrize(
    ("gain", "shape"),
    [(2.0, (1, 1)), (3, (1, 1)), (np.float64(-1.5), (1, 1)), (np.array(2.0), (1, 1)),
     ([1.0, 2.0], (2, 1)), ([[1.0, 2.0], [3.0, 4.0]], (2, 2)), (np.ones((3, 2)), (3, 2))],
)
def test_as_system_static_gains(gain: object, shape: tuple[int, int]) -> None:
    G = as_system(gain)
    assert G.nstates == 0 and G.D.shape == shape
    np.testing.assert_array_equal(G.D, np.asarray(gain, dtype=float).reshape(shape))


@pytest.mark.parametrize(
    ("num", "den"),
    [([0.1], [1.0, -0.9]), ([1.0, 0.5], [1.0, -0.2, 0.1]), ([2.0, 1.0], [1.0, 0.5]),
     ([1.0], [1.0, 0.0, 0.0]), ([0.0, 0.0, 1.0], [1.0, 0.5]), ([2.0], [4.0])],
    ids=["first order", "second order", "biproper", "delay z^-2", "padded num", "constant"],
)
def test_as_system_num_den_matches_scipy(num: list[float], den: list[float]) -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no BadCoefficients warning on padded numerators
        G = as_system((num, den))
    # reference: scipy on the same coefficients (leading zeros trimmed: scipy warns on them)
    _, (y,) = scipy.signal.dimpulse((np.trim_zeros(num, "f"), den, 1.0), n=N_SAMPLES)
    np.testing.assert_allclose(markov(G, N_SAMPLES)[:, 0, 0], y[:, 0], atol=ATOL)


def test_as_system_zero_transfer_function() -> None:
    G = as_system(([0.0, 0.0], [1.0, 0.5]))
    np.testing.assert_array_equal(markov(G, 5), 0.0)


@pytest.mark.parametrize(
    ("obj", "exc", "match"),
    [
        (([1.0, 2.0, 3.0], [1.0, 0.5]), InputError, r"improper \(deg num > deg den\)"),
        (([1.0], [0.0, 0.0]), InputError, r"denominator of \(num, den\) is identically zero"),
        (([[1.0], [2.0]], [1.0, 0.5]), DimensionError, r"must describe a SISO transfer function"),
        (([1.0], [np.nan, 1.0]), InputError, r"transfer-function coefficients must contain only"),
        ((1.0, 2.0, 3.0), InputError, r"cannot interpret an object of type tuple"),
        (True, InputError, r"cannot interpret an object of type bool"),
        (None, InputError, r"cannot interpret an object of type NoneType"),
        ("plant", InputError, r"cannot interpret an object of type str"),
        ([[np.inf]], InputError, r"system must contain only finite values"),
    ],
)
def test_as_system_bad_objects(obj: object, exc: type, match: str) -> None:
    with pytest.raises(exc, match=match):
        as_system(obj)


def _control_systems():
    A, B, C, D = _random_system(np.random.default_rng(3), 3, 2, 2)
    return [
        (control.ss(A, B, C, D, True), (A, B, C, D)),
        (control.ss(A, B, C, D, 0.1), (A, B, C, D)),
        (control.tf([1.0, 0.5], [1.0, -0.2, 0.1], True), None),
        (control.tf([0.1], [1.0, -0.9], 0.05), None),
    ]


@pytest.mark.parametrize("case", _control_systems(), ids=["ss dt=True", "ss dt=0.1", "tf", "tf dt"])
def test_as_system_python_control_matches_control_impulse_response(case) -> None:
    obj, _ = case
    G = as_system(obj)
    assert G.dt == obj.dt
    step = 1.0 if obj.dt is True else obj.dt
    resp = control.impulse_response(obj, T=np.arange(N_SAMPLES) * step)
    y = np.asarray(resp.outputs).reshape(G.noutputs, G.ninputs, N_SAMPLES)
    if obj.dt is not True:
        y = y * obj.dt  # python-control divides the discrete impulse response by dt
    np.testing.assert_allclose(markov(G, N_SAMPLES), np.moveaxis(y, -1, 0), atol=ATOL)


def test_as_system_python_control_state_space_is_exact() -> None:
    A, B, C, D = _random_system(np.random.default_rng(4), 3, 2, 2)
    G = as_system(control.ss(A, B, C, D, 0.1))
    for got, want in zip((G.A, G.B, G.C, G.D), (A, B, C, D), strict=True):
        np.testing.assert_array_equal(got, want)


@pytest.mark.skipif(importlib.util.find_spec("slycot") is not None, reason="slycot converts")
def test_as_system_mimo_control_tf_without_slycot_is_input_error() -> None:
    tf = control.tf([[[1.0], [2.0]]], [[[1.0, -0.5], [1.0, 0.2]]], True)
    with pytest.raises(InputError, match=r"without slycot; pass a StateSpace or \(A, B, C, D\)"):
        as_system(tf)


def _scipy_systems():
    A, B, C, D = _random_system(np.random.default_rng(5), 3, 2, 2)
    return [
        scipy.signal.dlti(A, B, C, D, dt=0.1),
        scipy.signal.StateSpace(A, B, C, D, dt=1.0),
        scipy.signal.dlti([1.0, 0.5], [1.0, -0.2, 0.1], dt=0.5),
        scipy.signal.TransferFunction([0.1], [1.0, -0.9], dt=0.1),
        scipy.signal.ZerosPolesGain([0.5], [0.2, -0.3], 2.0, dt=0.1),
        scipy.signal.dlti([0.5], [0.9 * np.exp(1j), 0.9 * np.exp(-1j)], 1.5, dt=1.0),
    ]


@pytest.mark.parametrize(
    "obj", _scipy_systems(), ids=["dlti ss", "StateSpace", "dlti tf", "TransferFunction",
                                  "ZerosPolesGain", "dlti zpk complex poles"]
)
def test_as_system_scipy_matches_dimpulse(obj) -> None:
    G = as_system(obj)
    assert G.dt == obj.dt
    _, ys = scipy.signal.dimpulse(obj, n=N_SAMPLES)  # one output array per input
    h = markov(G, N_SAMPLES)
    assert len(ys) == G.ninputs
    for j, y in enumerate(ys):
        np.testing.assert_allclose(h[:, :, j], y, atol=ATOL)


@pytest.mark.parametrize(
    ("obj", "match"),
    [
        (control.ss([[-1.0]], [[1.0]], [[1.0]], [[0.0]]), r"continuous-time \(dt=0\)"),
        (control.tf([1.0], [1.0, 1.0]), r"continuous-time \(dt=0\)"),
        (control.ss([[-1.0]], [[1.0]], [[1.0]], [[0.0]], None),
         r"dt=None, which python-control reads as an unspecified timebase"),
        (scipy.signal.lti([[-1.0]], [[1.0]], [[1.0]], [[0.0]]), r"continuous-time scipy system"),
        (scipy.signal.lti([1.0], [1.0, 1.0]), r"continuous-time scipy system"),
        (scipy.signal.ZerosPolesGain([], [-1.0], 1.0), r"continuous-time scipy system"),
        (scipy.signal.StateSpace([[-1.0]], [[1.0]], [[1.0]], [[0.0]]), r"continuous-time scipy"),
    ],
    ids=["control ss", "control tf", "control dt=None", "scipy lti ss", "scipy lti tf",
         "scipy zpk", "scipy StateSpace"],
)
def test_continuous_time_is_rejected_with_both_hints(obj: object, match: str) -> None:
    with pytest.raises(ContinuousTimeError, match=match + r".*" + CT_HINT):
        as_system(obj)


# --------------------------------------------------------------------------- markov


def test_impulse_response_definition_and_shape() -> None:
    rng = np.random.default_rng(6)
    A, B, C, D = _random_system(rng, 5, 3, 2)
    h = markov((A, B, C, D), N_SAMPLES)
    assert h.shape == (N_SAMPLES, 2, 3)
    np.testing.assert_allclose(h, _markov(A, B, C, D, N_SAMPLES), atol=ATOL)


def test_impulse_response_matches_scipy_dimpulse_mimo() -> None:
    A, B, C, D = _random_system(np.random.default_rng(7), 4, 2, 3)
    _, ys = scipy.signal.dimpulse((A, B, C, D, 1.0), n=N_SAMPLES)  # one response per input
    h = markov((A, B, C, D), N_SAMPLES)
    for j, y in enumerate(ys):
        np.testing.assert_allclose(h[:, :, j], y, atol=ATOL)


def test_impulse_response_matches_control_mimo() -> None:
    A, B, C, D = _random_system(np.random.default_rng(8), 4, 2, 3)
    resp = control.impulse_response(control.ss(A, B, C, D, True), T=N_SAMPLES - 1)
    y = np.moveaxis(np.asarray(resp.outputs), -1, 0)  # (n, ny, nu)
    np.testing.assert_allclose(markov((A, B, C, D), N_SAMPLES), y, atol=ATOL)


def test_impulse_response_static_gain_and_single_sample() -> None:
    D = np.array([[1.0, -2.0]])
    h = markov(D, 4)
    np.testing.assert_array_equal(h[0], D)
    np.testing.assert_array_equal(h[1:], 0.0)
    np.testing.assert_array_equal(markov(([[0.5]], [[1.0]], [[1.0]], [[3.0]]), 1),
                                  [[[3.0]]])


@pytest.mark.parametrize("n", [0, -3])
def test_impulse_response_bad_length(n: int) -> None:
    with pytest.raises(InputError, match=r"n must be a positive number of samples; found"):
        markov(2.0, n)


# --------------------------------------------------------------------------- series


def _simulate(A, B, C, D, u: np.ndarray) -> np.ndarray:
    """Direct time-domain simulation from x0 = 0 (independent of series and of scipy)."""
    x = np.zeros(A.shape[0])
    y = np.empty((u.shape[0], C.shape[0]))
    for t, ut in enumerate(u):
        y[t] = C @ x + D @ ut
        x = A @ x + B @ ut
    return y


def test_series_matches_direct_simulation() -> None:
    rng = np.random.default_rng(9)
    G1 = _random_system(rng, 3, 2, 4)  # 2 inputs -> 4 outputs
    G2 = _random_system(rng, 2, 4, 3)  # 4 inputs -> 3 outputs
    u = rng.standard_normal((60, 2))
    y_direct = _simulate(*G2, _simulate(*G1, u))
    S = series(G1, G2)
    assert (S.nstates, S.ninputs, S.noutputs) == (5, 2, 3)
    np.testing.assert_allclose(_simulate(S.A, S.B, S.C, S.D, u), y_direct, atol=1e-10)


def test_series_with_static_gains() -> None:
    rng = np.random.default_rng(10)
    G = _random_system(rng, 3, 2, 2)
    K = np.array([[1.0, 2.0], [0.0, -1.0]])
    u = rng.standard_normal((30, 2))
    np.testing.assert_allclose(_simulate(*[getattr(series(K, G), n) for n in "ABCD"], u),
                               _simulate(*G, u @ K.T), atol=1e-10)
    np.testing.assert_allclose(_simulate(*[getattr(series(G, K), n) for n in "ABCD"], u),
                               _simulate(*G, u) @ K.T, atol=1e-10)


@settings(max_examples=30, deadline=None)
@given(st.integers(0, 2**32 - 1), st.integers(0, 3), st.integers(0, 3), st.integers(1, 3),
       st.integers(1, 3), st.integers(1, 3))
def test_series_impulse_response_is_the_convolution(seed, n1, n2, m, k, p) -> None:
    # law: h_{G2 G1}[t] = sum_s h2[t-s] h1[s]
    rng = np.random.default_rng(seed)
    G1, G2 = _random_system(rng, max(n1, 1), m, k), _random_system(rng, max(n2, 1), k, p)
    if n1 == 0:
        G1 = rng.standard_normal((k, m))
    if n2 == 0:
        G2 = rng.standard_normal((p, k))
    h1, h2 = markov(G1, 20), markov(G2, 20)
    conv = np.array([sum(h2[t - s] @ h1[s] for s in range(t + 1)) for t in range(20)])
    np.testing.assert_allclose(markov(series(G1, G2), 20), conv, atol=1e-10)


def test_series_dimension_and_dt_errors() -> None:
    with pytest.raises(DimensionError, match=r"second system has 2 inputs but first has 1 outputs"):
        series(1.0, np.ones((1, 2)))
    G1 = DiscreteSystem([[0.5]], [[1.0]], [[1.0]], [[0.0]], 0.1)
    G2 = DiscreteSystem([[0.5]], [[1.0]], [[1.0]], [[0.0]], 0.2)
    with pytest.raises(InputError, match=r"sampling times differ \(first dt=0\.1, second dt=0\.2"):
        series(G1, G2)
    assert series(G1, 2.0).dt == 0.1 and series(2.0, G1).dt == 0.1

