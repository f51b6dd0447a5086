"""Tests of robust_oco_cert.lft: the interconnection P (the LFT of paper Section III-A) and the
Delta-absorbed loop.

Every interconnection is checked against a direct, hand-written time-domain simulation of the
feedback loop (plant, estimator, baseline, and Delta), never against another formula for P.
"""

from __future__ import annotations

import dataclasses
import doctest
import json

import control
import numpy as np
import pytest
import scipy.linalg
import scipy.signal
from hypothesis import given, settings
from hypothesis import strategies as st

import robust_oco_cert.lft as lft_module
from robust_oco_cert import (
    DimensionError,
    DiscreteSystem,
    Estimator,
    InputError,
    Interconnection,
    NotStabilizingError,
    UnstableSystemError,
    build_lft,
    certify_margin,
    lai_seiler,
    markov,
)
from robust_oco_cert.boundary import stability_boundary
from robust_oco_cert.lft import (
    Baseline,
    DeltaLoop,
    _close_upper,
    as_baseline,
    closed_loop_with_delta,
)
from robust_oco_cert.systems import spectral_radius

#: Agreement of a state-space simulation with the hand-written loop (both O(1e-16) per step;
#: signals are O(1)-O(10) over 60 steps of a stable loop).
SIM_ATOL = 1e-10
SIM_RTOL = 1e-10
#: Horizon of the time-domain comparisons.
N_STEPS = 60
#: Impulse-response length for the structural (exact-zero) checks.
N_IMPULSE = 80


# ------------------------------------------------------------------------------------------
# helpers: random data and the direct simulation of the loop
# ------------------------------------------------------------------------------------------


def _lsim(sys: DiscreteSystem, U: np.ndarray) -> np.ndarray:
    """Outputs of ``sys`` for inputs ``U`` (T x m), x0 = 0, via scipy.signal.dlsim."""
    if sys.nstates == 0:
        return U @ sys.D.T
    _, y, _ = scipy.signal.dlsim((sys.A, sys.B, sys.C, sys.D, 1.0), U)
    return np.asarray(y).reshape(U.shape[0], -1)


def _random_plant(rng: np.random.Generator, nx: int, nu: int) -> tuple[np.ndarray, ...]:
    """Random (A, B), A possibly unstable, and an LQR gain K that stabilises it."""
    A = rng.standard_normal((nx, nx))
    A *= 1.1 / max(np.max(np.abs(np.linalg.eigvals(A))), 1e-9)
    B = rng.standard_normal((nx, nu))
    X = scipy.linalg.solve_discrete_are(A, B, np.eye(nx), np.eye(nu))
    K = np.linalg.solve(np.eye(nu) + B.T @ X @ B, B.T @ X @ A)
    return A, B, K


def _random_controller(
    rng: np.random.Generator, A: np.ndarray, B: np.ndarray, K0: np.ndarray, nk: int
) -> DiscreteSystem:
    """A dynamic K(z) = (AK, BK, CK, K0) stabilising (A, B), shrinking CK until it does."""
    nx, nu = B.shape
    AK = rng.standard_normal((nk, nk))
    AK *= 0.7 / max(np.max(np.abs(np.linalg.eigvals(AK))), 1e-9)
    BK = rng.standard_normal((nk, nx))
    CK = rng.standard_normal((nu, nk))
    for _ in range(60):
        Acl = np.block([[A - B @ K0, -B @ CK], [BK, AK]])
        if np.max(np.abs(np.linalg.eigvals(Acl))) < 0.99:
            return DiscreteSystem(AK, BK, CK, K0)
        CK = 0.5 * CK
    raise AssertionError("could not build a stabilising K(z)")


def _random_estimator(rng: np.random.Generator, nx: int, nu: int, ne: int) -> Estimator:
    """A general stable estimator with nonzero De2 (exercises every block of P)."""
    Ae = rng.standard_normal((ne, ne))
    Ae *= 0.8 / max(np.max(np.abs(np.linalg.eigvals(Ae))), 1e-9)
    return Estimator(
        Ae=Ae,
        Be1=rng.standard_normal((ne, nx)),
        Be2=rng.standard_normal((ne, nu)),
        Ce=rng.standard_normal((nx, ne)),
        De1=rng.standard_normal((nx, nx)),
        De2=rng.standard_normal((nx, nu)),
    )


def _random_delta(rng: np.random.Generator, nu: int, nd: int, scale: float) -> DiscreteSystem:
    Ad = rng.standard_normal((nd, nd))
    Ad *= 0.6 / max(spectral_radius(Ad), 1e-9)
    return DiscreteSystem(
        Ad,
        scale * rng.standard_normal((nd, nu)),
        scale * rng.standard_normal((nu, nd)),
        scale * rng.standard_normal((nu, nu)),
    )


def _as_ss(K: object, nx: int, nu: int) -> tuple[np.ndarray, ...]:
    """(AK, BK, CK, DK) of a baseline given as a gain or a DiscreteSystem."""
    if isinstance(K, DiscreteSystem):
        return K.A, K.B, K.C, K.D
    return np.zeros((0, 0)), np.zeros((0, nx)), np.zeros((nu, 0)), np.atleast_2d(K)


def simulate_loop(A, B, K, E, q, uoco, d, Delta=None):
    """Hand simulation of plant + estimator + baseline (+ Delta) from zero state.

    ``u_t = -(CK xK_t + DK x_t) + uoco_t``, ``p_t = u_t + d_t``, ``v_t = p_t + q_t`` where ``q``
    is the given sequence (``Delta is None``) or ``q_t = Delta(p)_t``. Returns p, w_hat, x, q.
    """
    nx, nu = B.shape
    AK, BK, CK, DK = _as_ss(K, nx, nu)
    T = uoco.shape[0]
    x, xe, xk = np.zeros(nx), np.zeros(E.Ae.shape[0]), np.zeros(AK.shape[0])
    xd = np.zeros(Delta.nstates) if Delta is not None else None
    P_, W_, X_, Q_ = (np.zeros((T, n)) for n in (nu, nx, nx, nu))
    for t in range(T):
        u = -(CK @ xk + DK @ x) + uoco[t]
        p = u + d[t]
        if Delta is None:
            qt = q[t]
        else:
            qt = Delta.C @ xd + Delta.D @ p
            xd = Delta.A @ xd + Delta.B @ p
        w = E.Ce @ xe + E.De1 @ x + E.De2 @ u
        P_[t], W_[t], X_[t], Q_[t] = p, w, x, qt
        x, xe, xk = A @ x + B @ (p + qt), E.Ae @ xe + E.Be1 @ x + E.Be2 @ u, AK @ xk + BK @ x
    return P_, W_, X_, Q_


def _case(seed: int, nx: int, nu: int, dynamic: bool, general_estimator: bool):
    rng = np.random.default_rng(seed)
    A, B, K0 = _random_plant(rng, nx, nu)
    K = _random_controller(rng, A, B, K0, nk=2) if dynamic else K0
    E = _random_estimator(rng, nx, nu, ne=2) if general_estimator else Estimator.one_step((A, B))
    return rng, A, B, K, E


CASES = [
    # (seed, nx, nu, dynamic K(z), general estimator)
    (0, 1, 1, False, False),
    (1, 3, 2, False, False),
    (2, 1, 1, True, False),
    (3, 4, 2, True, False),
    (4, 3, 2, False, True),
    (5, 3, 3, True, True),
]


# ------------------------------------------------------------------------------------------
# Estimator
# ------------------------------------------------------------------------------------------


def test_one_step_estimator_matrices():
    A = np.array([[0.9, 0.2], [0.0, 0.5]])
    B = np.array([[1.0], [2.0]])
    E = Estimator.one_step((A, B))
    np.testing.assert_array_equal(E.Ae, np.zeros((2, 2)))
    np.testing.assert_array_equal(E.Be1, -A)
    np.testing.assert_array_equal(E.Be2, -B)
    np.testing.assert_array_equal(E.Ce, np.eye(2))
    np.testing.assert_array_equal(E.De1, np.eye(2))
    np.testing.assert_array_equal(E.De2, np.zeros((2, 1)))
    assert (E.nstates, E.nx, E.nu) == (2, 2, 1)


def test_one_step_estimator_is_eq_what_with_previous_applied_input():
    """w_hat_t = x_t - A x_{t-1} - B u_{t-1}, with u_{t-1} the input applied at t-1 (eq. what)."""
    rng, A, B, K, E = _case(11, 3, 2, dynamic=True, general_estimator=False)
    lft = build_lft((A, B), K, estimator=E)
    q, uoco, d = (rng.standard_normal((N_STEPS, 2)) for _ in range(3))
    y = _lsim(lft.P, np.hstack([q, uoco, d]))
    w, x, p = y[:, 2:5], y[:, 5:8], y[:, 0:2]
    u = p - d  # the applied input u_t = p_t - d_t
    expected = x.copy()
    expected[1:] -= x[:-1] @ A.T + u[:-1] @ B.T
    np.testing.assert_allclose(w, expected, atol=SIM_ATOL)
    # ... which with the open q channel equals B (d + q) delayed by one step
    np.testing.assert_allclose(w[1:], (d[:-1] + q[:-1]) @ B.T, atol=SIM_ATOL)
    np.testing.assert_allclose(w[0], 0.0, atol=0)


def test_estimator_rejects_unstable_Ae():
    with pytest.raises(UnstableSystemError, match=r"Ae is not Schur stable: eigenvalue 1\.2 "):
        Estimator(Ae=[[1.2]], Be1=[[1.0]], Be2=[[1.0]], Ce=[[1.0]], De1=[[1.0]], De2=[[0.0]])


def test_estimator_rejects_complex_unstable_Ae_naming_the_pair():
    Ae = np.array([[0.0, -1.1], [1.1, 0.0]])  # eigenvalues +-1.1j
    with pytest.raises(UnstableSystemError, match=r"eigenvalue -?0[+-]1\.1j has modulus 1\.1"):
        Estimator(Ae=Ae, Be1=np.zeros((2, 1)), Be2=np.zeros((2, 1)), Ce=np.zeros((1, 2)),
                  De1=[[1.0]], De2=[[0.0]])


def test_estimator_shape_errors():
    with pytest.raises(DimensionError, match="Be1 has the wrong number of columns; expected 2"):
        Estimator(Ae=[[0.0]], Be1=[[1.0]], Be2=[[1.0]], Ce=[[1.0], [1.0]],
                  De1=np.eye(2), De2=[[0.0], [0.0]])
    with pytest.raises(DimensionError, match="De1 must be square"):
        Estimator(Ae=[[0.0]], Be1=[[1.0]], Be2=[[1.0]], Ce=[[1.0]], De1=[[1.0, 2.0]], De2=[[0.0]])
    E = Estimator.one_step((np.eye(2), np.ones((2, 1))))
    with pytest.raises(DimensionError, match="expected nu = 2 .* instead of 1"):
        build_lft((np.eye(2) * 0.5, np.ones((2, 2))), np.zeros((2, 2)), estimator=E)
    with pytest.raises(DimensionError, match="expected nx = 3 .* instead of 2"):
        build_lft((np.eye(3) * 0.5, np.ones((3, 1))), np.zeros((1, 3)), estimator=E)


def test_static_estimator_without_states():
    """ne = 0 is allowed: w_hat = De1 x + De2 u."""
    E = Estimator(Ae=np.zeros((0, 0)), Be1=np.zeros((0, 1)), Be2=np.zeros((0, 1)),
                  Ce=np.zeros((1, 0)), De1=[[2.0]], De2=[[3.0]])
    lft = build_lft((0.9, 0.1), 0.15, estimator=E)
    assert lft.P.nstates == 1
    np.testing.assert_allclose(lft.block("w_hat", "u_oco").D, [[3.0]])


# ------------------------------------------------------------------------------------------
# Structural facts of the LFT of paper Section III-A (one-step estimator)
# ------------------------------------------------------------------------------------------


@pytest.mark.parametrize(("seed", "nx", "nu", "dynamic"), [
    (20, 1, 1, False), (21, 3, 2, False), (22, 1, 1, True), (23, 4, 3, True),
])
def test_w_hat_from_u_oco_is_identically_zero(seed, nx, nu, dynamic):
    _, A, B, K, E = _case(seed, nx, nu, dynamic, general_estimator=False)
    lft = build_lft((A, B), K)
    R2, C2 = lft.R2, lft.C2
    h = markov(lft.P11, N_IMPULSE)[:, R2][:, :, C2]
    assert h.shape == (N_IMPULSE, nx, nu)
    np.testing.assert_array_equal(h, np.zeros_like(h))  # exactly, not approximately
    np.testing.assert_array_equal(markov(lft.block("w_hat", "u_oco"), N_IMPULSE), h)


@pytest.mark.parametrize(("seed", "nx", "nu", "dynamic"), [
    (30, 1, 1, False), (31, 3, 2, False), (32, 1, 1, True), (33, 4, 3, True),
])
def test_w_hat_from_q_is_B_times_one_step_delay(seed, nx, nu, dynamic):
    _, A, B, K, E = _case(seed, nx, nu, dynamic, general_estimator=False)
    lft = build_lft((A, B), K)
    h = markov(lft.P11, N_IMPULSE)[:, lft.R2][:, :, lft.C1]
    expected = np.zeros_like(h)
    expected[1] = B
    np.testing.assert_array_equal(h, expected)  # B at k = 1, exactly zero elsewhere


def test_paper_matrix_for_static_K():
    """P equals the matrix printed in Section III-A entry by entry."""
    A = np.array([[0.5, 1.0], [0.0, 0.7]])
    B = np.array([[0.0], [1.0]])
    K = np.array([[0.1, 0.3]])
    rng = np.random.default_rng(7)
    E = _random_estimator(rng, 2, 1, ne=3)
    P = build_lft((A, B), K, estimator=E).P
    Z = np.zeros
    np.testing.assert_array_equal(P.A, np.block([[A - B @ K, Z((2, 3))],
                                                 [E.Be1 - E.Be2 @ K, E.Ae]]))
    np.testing.assert_array_equal(P.B, np.block([[B, B, B], [Z((3, 1)), E.Be2, Z((3, 1))]]))
    np.testing.assert_array_equal(P.C, np.block([[-K, Z((1, 3))],
                                                 [E.De1 - E.De2 @ K, E.Ce],
                                                 [np.eye(2), Z((2, 3))]]))
    np.testing.assert_array_equal(P.D, np.block([[Z((1, 1)), np.eye(1), np.eye(1)],
                                                 [Z((2, 1)), E.De2, Z((2, 1))],
                                                 [Z((2, 1)), Z((2, 1)), Z((2, 1))]]))


@pytest.mark.parametrize(("seed", "nx", "nu", "dynamic"), [
    (40, 1, 1, False), (41, 4, 2, False), (42, 3, 2, True), (43, 6, 3, True),
])
def test_one_step_realization_equals_the_paper_coordinates(seed, nx, nu, dynamic):
    """With the one-step estimator P is realised on [x; zeta = x + x^e; x_K]: the same system.

    Reference: the paper's realization on [x; x^e; x_K] (build_lft's general formula), built
    here by hand; the two must have the same Markov parameters (to rounding of the paper's
    form, whose w_hat <- u_oco block is a cancellation x - x) and the new one exact copies of
    the plant blocks.
    """
    _, A, B, K, E = _case(seed, nx, nu, dynamic, general_estimator=False)
    lft = build_lft((A, B), K)
    base = lft.baseline.system
    AK, BK, CK, DK = base.A, base.B, base.C, base.D
    nk, Z = base.nstates, np.zeros
    paper = DiscreteSystem(
        np.block([[A - B @ DK, Z((nx, nx)), -B @ CK],
                  [-A + B @ DK, Z((nx, nx)), B @ CK],
                  [BK, Z((nk, nx)), AK]]),
        np.block([[B, B, B], [Z((nx, nu)), -B, Z((nx, nu))], [Z((nk, 3 * nu))]]),
        np.block([[-DK, Z((nu, nx)), -CK], [np.eye(nx), np.eye(nx), Z((nx, nk))],
                  [np.eye(nx), Z((nx, nx + nk))]]),
        lft.P.D,
    )
    h_new, h_paper = markov(lft.P, 40), markov(paper, 40)
    np.testing.assert_allclose(h_new, h_paper, rtol=1e-12, atol=1e-12 * np.abs(h_paper).max())
    x, z = lft.state_slices["x"], lft.state_slices["xe"]
    np.testing.assert_array_equal(lft.P.A[z, :], 0.0)  # zeta+ depends on no state
    np.testing.assert_array_equal(lft.P.B[z, :], np.hstack([B, Z((nx, nu)), B]))
    np.testing.assert_array_equal(lft.P.A[x, x], A - B @ DK)
    # an explicitly passed one-step estimator gives the same realization
    again = build_lft((A, B), K, estimator=Estimator.one_step((A, B)))
    np.testing.assert_array_equal(again.P.A, lft.P.A)


# ------------------------------------------------------------------------------------------
# P against a direct time-domain simulation
# ------------------------------------------------------------------------------------------


@pytest.mark.parametrize(("seed", "nx", "nu", "dynamic", "general"), CASES)
def test_P_matches_direct_simulation(seed, nx, nu, dynamic, general):
    rng, A, B, K, E = _case(seed, nx, nu, dynamic, general)
    lft = build_lft((A, B), K, estimator=E)
    q, uoco, d = (rng.standard_normal((N_STEPS, nu)) for _ in range(3))
    p, w, x, _ = simulate_loop(A, B, K, E, q, uoco, d)
    y = _lsim(lft.P, np.hstack([q, uoco, d]))
    o = lft.output_slices
    np.testing.assert_allclose(y[:, o["p"]], p, rtol=SIM_RTOL, atol=SIM_ATOL)
    np.testing.assert_allclose(y[:, o["w_hat"]], w, rtol=SIM_RTOL, atol=SIM_ATOL)
    np.testing.assert_allclose(y[:, o["x"]], x, rtol=SIM_RTOL, atol=SIM_ATOL)


@settings(max_examples=20, deadline=None)
@given(
    seed=st.integers(0, 2**31 - 1),
    nx=st.integers(1, 4),
    nu=st.integers(1, 3),
    nk=st.integers(0, 3),
    ne=st.integers(0, 3),
)
def test_P_matches_direct_simulation_random(seed, nx, nu, nk, ne):
    rng = np.random.default_rng(seed)
    A, B, K0 = _random_plant(rng, nx, nu)
    K = _random_controller(rng, A, B, K0, nk) if nk else K0
    E = _random_estimator(rng, nx, nu, ne) if ne else Estimator.one_step((A, B))
    lft = build_lft((A, B), K, estimator=E)
    assert lft.P.nstates == nx + E.nstates + nk
    assert lft.spectral_radius < 1.0
    U = rng.standard_normal((30, 3 * nu))
    p, w, x, _ = simulate_loop(A, B, K, E, *np.split(U, 3, axis=1))
    np.testing.assert_allclose(_lsim(lft.P, U), np.hstack([p, w, x]), rtol=SIM_RTOL,
                               atol=SIM_ATOL)


def test_accessors_are_the_right_channels():
    rng, A, B, K, E = _case(40, 3, 2, dynamic=True, general_estimator=True)
    lft = build_lft((A, B), K, estimator=E)
    nx, nu = 3, 2
    assert (lft.P11.noutputs, lft.P11.ninputs) == (nu + nx, 2 * nu)
    assert (lft.P12.noutputs, lft.P12.ninputs) == (nu + nx, nu)
    assert (lft.P21.noutputs, lft.P21.ninputs) == (nx, 2 * nu)
    assert (lft.P22.noutputs, lft.P22.ninputs) == (nx, nu)
    np.testing.assert_array_equal(lft.R1, [0, 1])
    np.testing.assert_array_equal(lft.R2, [2, 3, 4])
    np.testing.assert_array_equal(lft.C1, [0, 1])
    np.testing.assert_array_equal(lft.C2, [2, 3])
    h = markov(lft.P, 12)
    o, i = lft.output_slices, lft.input_slices
    pairs = [
        (lft.P11, slice(0, nu + nx), slice(0, 2 * nu)),
        (lft.P12, slice(0, nu + nx), i["d"]),
        (lft.P21, o["x"], slice(0, 2 * nu)),
        (lft.P22, o["x"], i["d"]),
        (lft.block("w_hat", "q"), o["w_hat"], i["q"]),
        (lft.block("p", "u_oco"), o["p"], i["u_oco"]),
        (lft.block("what", "uoco"), o["w_hat"], i["u_oco"]),  # aliases
    ]
    for sub, r, c in pairs:
        np.testing.assert_array_equal(markov(sub, 12), h[:, r, c])
    P11h = markov(lft.P11, 12)
    np.testing.assert_array_equal(P11h[:, lft.R1][:, :, lft.C2], h[:, o["p"], i["u_oco"]])
    with pytest.raises(InputError, match="unknown output channel 'y'"):
        lft.block("y", "q")
    with pytest.raises(InputError, match="unknown input channel 'v'"):
        lft.block("p", "v")


def test_p_from_q_has_zero_feedthrough_and_u_oco_passes_to_p():
    lft = build_lft((0.9, 0.1), 0.15)
    np.testing.assert_array_equal(lft.block("p", "q").D, [[0.0]])
    np.testing.assert_array_equal(lft.block("p", "u_oco").D, [[1.0]])
    np.testing.assert_array_equal(lft.block("p", "d").D, [[1.0]])


def test_repr_and_to_dict():
    lft = build_lft((0.9, 0.1), 0.15)
    text = repr(lft)
    assert "nx=1" in text and "static K" in text and "rho=0.885" in text
    data = json.loads(json.dumps(lft.to_dict()))
    assert data["P"]["A"] == [[0.885, 0.0], [0.0, 0.0]]  # states [x; zeta = x + x^e]
    assert data["inputs"] == {"q": [0, 1], "u_oco": [1, 2], "d": [2, 3]}
    assert data["outputs"] == {"p": [0, 1], "w_hat": [1, 2], "x": [2, 3]}
    with pytest.raises(dataclasses.FrozenInstanceError):
        lft.P = None  # type: ignore[misc]
    with pytest.raises(ValueError, match="read-only"):
        lft.P.A[0, 0] = 1.0


# ------------------------------------------------------------------------------------------
# Baseline K / K(z)
# ------------------------------------------------------------------------------------------


def test_baseline_forms_are_equivalent():
    """A static K given as a scalar, a matrix, a 0-state system or a python-control ss."""
    A, B = 0.9, 0.1
    ref = build_lft((A, B), 0.15).P
    for K in (0.15, [[0.15]], np.array([[0.15]]), DiscreteSystem(np.zeros((0, 0)),
              np.zeros((0, 1)), np.zeros((1, 0)), [[0.15]]), control.ss([], [], [], 0.15, True)):
        P = build_lft((A, B), K).P
        for name in ("A", "B", "C", "D"):
            np.testing.assert_array_equal(getattr(P, name), getattr(ref, name))


def test_dynamic_baseline_from_control_and_scipy():
    """K(z) = 0.15 + 0.05 z/(z - 0.5) as python-control tf, scipy dlti, (num, den); u = -K(z) x."""
    Kc = control.tf([0.2, -0.075], [1, -0.5], True)
    Ks = scipy.signal.dlti([0.2, -0.075], [1, -0.5], dt=1.0)
    rng = np.random.default_rng(3)
    q, uoco, d = (rng.standard_normal((N_STEPS, 1)) for _ in range(3))
    for K in (Kc, Ks, ([0.2, -0.075], [1, -0.5])):
        lft = build_lft((0.9, 0.1), K)
        base = lft.baseline
        assert not base.is_static and base.nstates == 1
        np.testing.assert_allclose(base.gain, [[0.25]], rtol=1e-14)  # K(1) = 0.15 + 0.1
        Ksys = base.system
        p, w, x, _ = simulate_loop(np.array([[0.9]]), np.array([[0.1]]), Ksys,
                                   Estimator.one_step((0.9, 0.1)), q, uoco, d)
        y = _lsim(lft.P, np.hstack([q, uoco, d]))
        np.testing.assert_allclose(y, np.hstack([p, w, x]), rtol=SIM_RTOL, atol=SIM_ATOL)
        # sign convention: u_base = p - u_oco - d = -K(z) x
        np.testing.assert_allclose(p[:, 0] - uoco[:, 0] - d[:, 0],
                                   -_lsim(Ksys, x)[:, 0], rtol=SIM_RTOL, atol=SIM_ATOL)


def test_as_baseline_and_repr():
    b = as_baseline(0.15, nx=1, nu=1)
    assert isinstance(b, Baseline) and b.is_static
    assert repr(b) == "Baseline(static, nx=1, nu=1, K=[[0.15]])"
    assert as_baseline(b, nx=1, nu=1) is b
    assert json.loads(json.dumps(b.to_dict()))["D"] == [[0.15]]
    with pytest.raises(DimensionError, match=r"K must map the nx = 2 plant states to nu = 1 "
                                             r"inputs \(shape \(1, 2\)\); found 2 outputs and 1"):
        as_baseline(np.ones((2, 1)), nx=2, nu=1)


def test_non_stabilising_static_K_names_eigenvalue():
    with pytest.raises(NotStabilizingError, match=r"eigenvalue 1\.1 of A - B K has modulus 1\.1"):
        build_lft((0.9, 0.1), -2.0)  # A - BK = 0.9 + 0.2
    A = np.diag([0.5, 1.3])
    B = np.eye(2)
    with pytest.raises(NotStabilizingError, match=r"eigenvalue 1\.2 of A - B K"):
        build_lft((A, B), np.diag([0.0, 0.1]))
    # a gain that is stabilising passes and gives rho(P) = rho(A - BK)
    assert build_lft((A, B), np.diag([0.0, 0.6])).spectral_radius == pytest.approx(0.7, rel=1e-14)


def test_marginal_K_is_rejected():
    with pytest.raises(NotStabilizingError, match=r"eigenvalue 1 of A - B K"):
        build_lft((0.9, 0.1), -1.0)  # A - BK = 1 exactly


def test_non_stabilising_dynamic_K_names_closed_loop_eigenvalue():
    # plant 0.5, B = 0.1; K(z) with state xK+ = 1.5 xK + x, yK = xK: closed-loop matrix
    # [[0.5, -0.1], [1, 1.5]]: trace 2, det 0.85 -> eigenvalues 1 +- sqrt(0.15)
    K = DiscreteSystem([[1.5]], [[1.0]], [[1.0]], [[0.0]])
    lam = 1.0 + np.sqrt(0.15)
    with pytest.raises(NotStabilizingError,
                       match=rf"eigenvalue {lam:.6g} of the closed loop of the plant"):
        build_lft((0.5, 0.1), K)


def test_unstable_K_z_that_stabilises_the_loop_is_accepted():
    """Only the closed loop matters: an unstable controller pole is fine if the loop is stable."""
    # plant x+ = 2x + v; K(z): xK+ = 1.1 xK + x, yK = 0.1 xK + 1.5 x. Closed-loop matrix
    # [[0.5, -0.1], [1, 1.1]]: trace 1.6, det 0.65 -> |lambda| = sqrt(0.65)
    K = DiscreteSystem([[1.1]], [[1.0]], [[0.1]], [[1.5]])
    lft = build_lft((2.0, 1.0), K)
    assert lft.spectral_radius == pytest.approx(np.sqrt(0.65), rel=1e-12)


def test_bad_plant_inputs():
    with pytest.raises(DimensionError, match="A must be square"):
        build_lft((np.ones((2, 3)), np.ones((2, 1))), np.zeros((1, 2)))
    with pytest.raises(DimensionError, match="B has the wrong number of rows; expected 2 "
                                             "\\(the states of A\\), found shape \\(3, 1\\)"):
        build_lft((np.eye(2), np.ones((3, 1))), np.zeros((1, 2)))
    with pytest.raises(InputError, match="A must contain only finite values"):
        build_lft((np.array([[np.nan]]), 1.0), 0.0)
    with pytest.raises(DimensionError, match="K must map the nx = 2 plant states"):
        build_lft((np.eye(2) * 0.5, np.ones((2, 1))), np.zeros((2, 1)))
    with pytest.raises(InputError, match="estimator must be an Estimator"):
        build_lft((0.5, 1.0), 0.0, estimator=(0, 0, 0, 0, 0, 0))  # type: ignore[arg-type]


# ------------------------------------------------------------------------------------------
# The loop with a known Delta absorbed
# ------------------------------------------------------------------------------------------


DELTA_CASES = [
    # (seed, nx, nu, dynamic, general estimator, Delta states)
    (50, 1, 1, False, False, 2),
    (51, 3, 2, False, False, 2),
    (52, 2, 2, True, False, 3),
    (53, 3, 2, True, True, 1),
    (54, 2, 1, False, False, 0),  # static Delta (pure feedthrough)
]


@pytest.mark.parametrize(("seed", "nx", "nu", "dynamic", "general", "nd"), DELTA_CASES)
def test_delta_loop_matches_direct_simulation(seed, nx, nu, dynamic, general, nd):
    rng, A, B, K, E = _case(seed, nx, nu, dynamic, general)
    lft = build_lft((A, B), K, estimator=E)
    for scale in (0.3, 0.1, 0.03):
        Delta = _random_delta(rng, nu, nd, scale)
        try:
            loop = closed_loop_with_delta(lft, Delta)
            break
        except UnstableSystemError:
            continue
    else:
        raise AssertionError("no stable Delta found")
    assert isinstance(loop, DeltaLoop)
    uoco, d = (rng.standard_normal((N_STEPS, nu)) for _ in range(2))
    p, w, x, _ = simulate_loop(A, B, K, E, None, uoco, d, Delta=Delta)
    y = _lsim(loop.system, np.hstack([uoco, d]))
    o = loop.output_slices
    np.testing.assert_allclose(y[:, o["w_hat"]], w, rtol=SIM_RTOL, atol=SIM_ATOL)
    np.testing.assert_allclose(y[:, o["x"]], x, rtol=SIM_RTOL, atol=SIM_ATOL)
    np.testing.assert_allclose(y[:, o["p"]], p, rtol=SIM_RTOL, atol=SIM_ATOL)
    np.testing.assert_allclose(_lsim(loop.T, uoco), _lsim(loop.block("w_hat", "u_oco"), uoco))
    # T alone: response to u_oco with d = 0
    _, w0, _, _ = simulate_loop(A, B, K, E, None, uoco, np.zeros_like(d), Delta=Delta)
    np.testing.assert_allclose(_lsim(loop.T, uoco), w0, rtol=SIM_RTOL, atol=SIM_ATOL)


def test_delta_loop_matches_series_true_plant():
    """Paper example: the loop equals the baseline around G F simulated as one series system."""
    from robust_oco_cert.examples import lai_seiler

    ex = lai_seiler("output")
    loop = ex.true_loop()
    F = ex.F
    # true plant state model: v = F p, x+ = A x + B v; states [x; xF]
    a, b = ex.A.item(), ex.B.item()
    rng = np.random.default_rng(8)
    uoco, d = rng.standard_normal((N_STEPS, 1)), rng.standard_normal((N_STEPS, 1))
    x, xf, u_prev, x_prev = 0.0, np.zeros(F.nstates), 0.0, 0.0
    rows = []
    for t in range(N_STEPS):
        u = -0.15 * x + uoco[t, 0]
        p = u + d[t, 0]
        v = (F.C @ xf).item() + F.D.item() * p
        w = x - a * x_prev - b * u_prev if t else x  # eq. (what)
        rows.append((w, x, p))
        x_prev, u_prev = x, u
        x, xf = a * x + b * v, F.A @ xf + F.B[:, 0] * p
    np.testing.assert_allclose(_lsim(loop.system, np.hstack([uoco, d])), np.array(rows),
                               rtol=SIM_RTOL, atol=SIM_ATOL)


def test_zero_delta_gives_nominal_loop():
    """Delta = 0: T = w_hat<-u_oco of P (identically 0), and w_hat<-d = B z^-1 (w_t = B d_{t-1})."""
    rng, A, B, K, E = _case(60, 3, 2, dynamic=True, general_estimator=False)
    loop = closed_loop_with_delta(build_lft((A, B), K), np.zeros((2, 2)))
    hT = markov(loop.T, N_IMPULSE)
    np.testing.assert_array_equal(hT, np.zeros_like(hT))
    hd = markov(loop.block("w_hat", "d"), N_IMPULSE)
    expected = np.zeros_like(hd)
    expected[1] = B
    np.testing.assert_allclose(hd, expected, atol=1e-15)


def test_delta_feedthrough_only():
    """A static Delta = 0.5: v = 1.5 p, so the true input gain is scaled; T = 0.5 B z^-1 / (...)."""
    loop = closed_loop_with_delta(build_lft((0.9, 0.1), 0.15), 0.5)
    # w_t = B q_{t-1} for u_oco alone, q = 0.5 p, p = -K x + u_oco, x+ = 0.9x + 0.15 p
    uoco = np.zeros((40, 1))
    uoco[0] = 1.0
    x, rows = 0.0, []
    for t in range(40):
        p = -0.15 * x + uoco[t, 0]
        rows.append(x)
        x = 0.9 * x + 0.1 * 1.5 * p
    w = np.zeros(40)
    p_seq = uoco[:, 0] - 0.15 * np.array(rows)
    w[1:] = 0.1 * 0.5 * p_seq[:-1]
    np.testing.assert_allclose(markov(loop.T, 40)[:, 0, 0], w, atol=1e-15)


def test_unstable_true_loop_raises_naming_eigenvalue():
    # Delta = 10 (static): v = 11 p, A - 11 B K = 0.9 - 11*0.1*2 = -1.3
    lft = build_lft((0.9, 0.1), 2.0)
    with pytest.raises(UnstableSystemError,
                       match=r"true plant G \(I \+ Delta\): eigenvalue -1\.3 "):
        closed_loop_with_delta(lft, 10.0)
    loop = closed_loop_with_delta(lft, 10.0, require_stable=False)
    assert loop.spectral_radius == pytest.approx(1.3, rel=1e-12)


def test_delta_dimension_and_type_errors():
    lft = build_lft((np.eye(2) * 0.5, np.eye(2)), np.zeros((2, 2)))
    with pytest.raises(DimensionError,
                       match=r"uncertainty must be nu x nu = 2 x 2 .* found 1 outputs"):
        closed_loop_with_delta(lft, 0.1)
    with pytest.raises(InputError, match="lft must be an Interconnection"):
        closed_loop_with_delta(lft.P, np.zeros((2, 2)))  # type: ignore[arg-type]
    with pytest.raises(InputError, match="continuous-time"):
        closed_loop_with_delta(lft, control.ss(-np.eye(2), np.eye(2), np.eye(2), 0))


def test_close_upper_general_feedthrough_against_algebraic_loop():
    """Generic closure with D_pq != 0 (build_lft never makes one): algebraic loop solved by hand."""
    rng = np.random.default_rng(9)
    n, nd = 3, 2
    A = rng.standard_normal((n, n))
    A *= 0.5 / np.max(np.abs(np.linalg.eigvals(A)))
    P = DiscreteSystem(A, rng.standard_normal((n, 2)), rng.standard_normal((2, n)),
                       np.array([[0.7, 0.3], [0.2, -0.4]]))  # inputs [q; w], outputs [p; y]
    Delta = DiscreteSystem(0.3 * np.eye(nd), rng.standard_normal((nd, 1)),
                           0.2 * rng.standard_normal((1, nd)), [[0.9]])
    closed = _close_upper(P, Delta, nz=1, nw=1)  # w -> [y; p]
    w = rng.standard_normal(25)
    xP, xd, rows = np.zeros(n), np.zeros(nd), []
    for t in range(25):
        # p = C0 xP + D00 q + D01 w, q = Cd xd + Dd p  -> solve the 2x2 linear system
        M = np.array([[1.0, -P.D[0, 0]], [-Delta.D[0, 0], 1.0]])
        rhs = np.array([P.C[0] @ xP + P.D[0, 1] * w[t], (Delta.C @ xd).item()])
        p, q = np.linalg.solve(M, rhs)
        y = P.C[1] @ xP + P.D[1, 0] * q + P.D[1, 1] * w[t]
        rows.append((y, p))
        xP, xd = P.A @ xP + P.B[:, 0] * q + P.B[:, 1] * w[t], Delta.A @ xd + Delta.B[:, 0] * p
    np.testing.assert_allclose(_lsim(closed, w[:, None]), np.array(rows), rtol=SIM_RTOL,
                               atol=SIM_ATOL)


def test_close_upper_ill_posed_loop_raises():
    P = DiscreteSystem(np.zeros((0, 0)), np.zeros((0, 2)), np.zeros((2, 0)),
                       np.array([[2.0, 0.0], [1.0, 1.0]]))
    with pytest.raises(InputError, match=r"ill-posed: I - D_Delta D_pq is singular"):
        _close_upper(P, DiscreteSystem(np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0)),
                                       [[0.5]]), nz=1, nw=1)


def test_delta_loop_repr_and_to_dict():
    loop = closed_loop_with_delta(build_lft((0.9, 0.1), 0.15), 0.0)
    assert "DeltaLoop(" in repr(loop) and "rho=0.885" in repr(loop)
    data = json.loads(json.dumps(loop.to_dict()))
    assert data["Delta"]["D"] == [[0.0]]
    assert isinstance(loop.lft, Interconnection)


def test_doctests():
    assert doctest.testmod(lft_module).failed == 0


def test_sampling_times_must_agree() -> None:
    # a plant sampled at 1 s with an uncertainty (or baseline) sampled at 0.1 s is refused,
    # by every entry point that joins them
    ex = lai_seiler("output")
    G = control.ss(ex.A, ex.B, np.eye(ex.A.shape[0]), 0, dt=1)
    D = control.tf([0.1], [1, -0.5], dt=0.1)  # the example's Delta is 0.1 / (z - 0.5)
    with pytest.raises(InputError, match=r"plant and the uncertainty have different sampling "
                                         r"times \(dt=1\.0 and dt=0\.1\)"):
        closed_loop_with_delta(build_lft(G, ex.K), D)
    with pytest.raises(InputError, match="different sampling times"):
        certify_margin(G, ex.K, uncertainty=D)
    with pytest.raises(InputError, match="different sampling times"):
        stability_boundary(G, ex.K, D)
    K = control.ss([[0.5]], [[0.0]], [[0.0]], ex.K, dt=0.1)  # the static K, sampled at 0.1 s
    with pytest.raises(InputError, match=r"plant and K have different sampling times"):
        build_lft(G, K)
    # an unspecified timebase (dt=True) joins any sampling time
    assert closed_loop_with_delta(build_lft(G, ex.K), control.tf([0.1], [1, -0.5], dt=True))


def test_a_one_d_gain_is_the_row_of_a_one_input_plant():
    A, B = np.diag([0.9, 0.5]), np.array([[0.1], [0.2]])
    row = build_lft((A, B), np.array([0.1, 0.2]))
    ref = build_lft((A, B), np.array([[0.1, 0.2]]))
    np.testing.assert_array_equal(row.baseline.gain, ref.baseline.gain)
    assert row.baseline.gain.shape == (1, 2)
    # a one-state plant with two inputs: the column
    col = build_lft((np.array([[0.9]]), np.array([[0.1, 0.2]])), [0.1, 0.2])
    assert col.baseline.gain.shape == (2, 1)
    # two states and two inputs: ambiguous, refused with the shape to give
    with pytest.raises(DimensionError, match="give the 2 x 2 gain"):
        build_lft((A, np.eye(2)), np.array([0.1, 0.2]))
