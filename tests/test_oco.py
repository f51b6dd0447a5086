"""Tests of robust_oco_cert.oco: parameters, ideal cost, exact gradient, online stepping."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from robust_oco_cert import (
    DimensionError,
    InputError,
    NotStabilizingError,
    UnstableSystemError,
    max_beta,
)
from robust_oco_cert.lft import Estimator
from robust_oco_cert.oco import OCOController
from robust_oco_cert.projections import induced_inf_norm
from robust_oco_cert.systems import DiscreteSystem

#: Central differences of a quadratic are exact up to rounding; relative tolerance on the gradient.
FD_RTOL = 1e-6
#: Step of the central differences (relative to the entry scale 1).
FD_STEP = 1e-4
#: Feasibility of a projected gain after a huge step (rounding relative to ||V||_1, not beta).
FEAS_RTOL = 1e-9
#: Agreement of two evaluations of the same closed-form quantity.
EXACT_RTOL = 1e-12

PAPER = {"H": 1, "eta": 5e-4, "Q": 1.0, "R": 0.1}  # Section V of the paper


def random_problem(seed: int, nx: int, nu: int, H: int, ideal_index: str = "consistent"):
    """A random stable problem: A = A_K + B K with rho(A_K) = 0.8, so A - B K is Schur."""
    rng = np.random.default_rng(seed)
    Acl = rng.standard_normal((nx, nx))
    Acl *= 0.8 / max(np.max(np.abs(np.linalg.eigvals(Acl))), 1e-12)
    B = rng.standard_normal((nx, nu))
    K = 0.3 * rng.standard_normal((nu, nx))
    Lq = rng.standard_normal((nx, nx))
    Lr = rng.standard_normal((nu, nu))
    ctrl = OCOController(
        (Acl + B @ K, B), K, H=H, eta=1e-2, Q=Lq @ Lq.T, R=Lr @ Lr.T + 0.1 * np.eye(nu),
        ideal_index=ideal_index,
    )
    M = rng.standard_normal((nu, nx * H))
    w = rng.standard_normal((2 * H, nx))
    return ctrl, M, w


def finite_difference_gradient(ctrl: OCOController, M: np.ndarray, w: np.ndarray) -> np.ndarray:
    grad = np.zeros_like(M)
    for idx in np.ndindex(*M.shape):
        E = np.zeros_like(M)
        E[idx] = FD_STEP
        grad[idx] = (ctrl.ideal_cost(M + E, w) - ctrl.ideal_cost(M - E, w)) / (2 * FD_STEP)
    return grad


# ------------------------------------------------------------------------------------------
# gradient of the ideal cost
# ------------------------------------------------------------------------------------------
@pytest.mark.parametrize("ideal_index", ["consistent", "paper"])
@pytest.mark.parametrize(("nx", "nu", "H"), [(1, 1, 1), (1, 1, 3), (2, 1, 2), (3, 2, 1), (3, 2, 4)])
def test_gradient_matches_finite_differences(nx, nu, H, ideal_index):
    ctrl, M, w = random_problem(nx * 100 + nu * 10 + H, nx, nu, H, ideal_index)
    fd = finite_difference_gradient(ctrl, M, w)
    g = ctrl.ideal_gradient(M, w)
    scale = np.max(np.abs(fd))
    np.testing.assert_allclose(g, fd, rtol=0, atol=FD_RTOL * scale)


@settings(max_examples=25, deadline=None)
@given(
    seed=st.integers(0, 2**31 - 1),
    nx=st.integers(1, 3),
    nu=st.integers(1, 2),
    H=st.integers(1, 3),
    ideal_index=st.sampled_from(["consistent", "paper"]),
)
def test_gradient_is_exact_for_the_quadratic(seed, nx, nu, H, ideal_index):
    # g is quadratic in M, so g(M + E) = g(M) + <grad g(M), E> + g2(E) with g2 quadratic:
    # g(M+E) - g(M-E) = 2 <grad, E> holds exactly (not only to first order) for any E.
    ctrl, M, w = random_problem(seed, nx, nu, H, ideal_index)
    E = np.random.default_rng(seed + 1).standard_normal(M.shape)
    lhs = ctrl.ideal_cost(M + E, w) - ctrl.ideal_cost(M - E, w)
    rhs = 2.0 * float(np.sum(ctrl.ideal_gradient(M, w) * E))
    assert lhs == pytest.approx(rhs, rel=1e-9, abs=1e-9 * ctrl.ideal_cost(M, w))


def test_gradient_closed_form_paper_example():
    # Hand computation (docstring of OCOController): M = 0, w_{t-1} = w_t = 1, B = 0.1,
    # K = 0.15, Q = 1, R = 0.1: x~ = 1, u~ = -0.15, grad = 2(-0.015 + 0.1 * 1.00225) = 0.17045.
    c = OCOController((0.9, 0.1), 0.15, **PAPER)
    assert c.ideal_gradient([[0.0]], [[1.0], [1.0]])[0, 0] == pytest.approx(0.17045, rel=1e-14)
    # With H = 1 the rollout has one step, so the gradient is not zero (H - 1 steps would be).
    assert c.ideal_cost([[0.0]], [[1.0], [1.0]]) == pytest.approx(1.0 + 0.1 * 0.15**2)


# ------------------------------------------------------------------------------------------
# ideal rollout: the "consistent" index reproduces the nominal plant, "paper" as documented
# ------------------------------------------------------------------------------------------
@pytest.mark.parametrize(("nx", "nu", "H"), [(1, 1, 1), (2, 1, 3), (3, 2, 2)])
def test_consistent_rollout_reproduces_nominal_plant(nx, nu, H):
    # With Delta = 0 and the one-step estimator, w_tau = B d_{tau-1}, and a closed loop with the
    # static M started at x_0 = 0 is exactly the ideal rollout over tau = 0..H (t = H).
    ctrl, M, _ = random_problem(7 + nx + H, nx, nu, H)
    rng = np.random.default_rng(3)
    d = rng.standard_normal((H + 1, nu))
    A, B, K = ctrl.A, ctrl.B, ctrl.K
    x = np.zeros((H + 1, nx))
    u = np.zeros((H + 1, nu))
    w = np.zeros((3 * H + 1, nx))  # w[H + tau] = w_tau; zeros before tau = 0
    for tau in range(H + 1):
        if tau > 0:
            x[tau] = A @ x[tau - 1] + B @ (u[tau - 1] + d[tau - 1])
            w[H + tau] = B @ d[tau - 1]
        W = w[H + tau - np.arange(H)].reshape(-1)
        u[tau] = -K @ x[tau] + M @ W
    window = w[H + H - 2 * H + 1:H + H + 1]  # w_{t-2H+1..t} with t = H
    xi, ui = ctrl.ideal_rollout(M, window)
    np.testing.assert_allclose(xi, x, rtol=EXACT_RTOL, atol=1e-13)
    np.testing.assert_allclose(ui, u, rtol=EXACT_RTOL, atol=1e-13)
    paper = ctrl.replace(ideal_index="paper")
    xp, _ = paper.ideal_rollout(M, window)
    assert not np.allclose(xp[-1], x[-1])


@pytest.mark.parametrize(("nx", "nu", "H"), [(1, 1, 1), (1, 1, 4), (2, 2, 3)])
def test_paper_and_consistent_differ_only_as_documented(nx, nu, H):
    ctrl, M, w = random_problem(11 * H + nx, nx, nu, H)
    paper = ctrl.replace(ideal_index="paper")
    xc, uc = ctrl.ideal_rollout(M, w)
    xp, up = paper.ideal_rollout(M, w)
    # documented difference: x~_t(paper) - x~_t(consistent) = sum_j A_K^{j-1}(w_{t-j} - w_{t-j+1})
    wr = w[::-1]  # wr[s] = w_{t-s}
    Ak = ctrl.A - ctrl.B @ ctrl.K
    diff = sum(np.linalg.matrix_power(Ak, j - 1) @ (wr[j] - wr[j - 1]) for j in range(1, H + 1))
    np.testing.assert_allclose(xp[-1] - xc[-1], diff, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(up[-1] - uc[-1], -ctrl.K @ diff, rtol=1e-10, atol=1e-12)
    # the M-dependent parts coincide: the Hessians (gradient differences) are identical
    M2 = M + np.random.default_rng(1).standard_normal(M.shape)
    np.testing.assert_allclose(
        ctrl.ideal_gradient(M2, w) - ctrl.ideal_gradient(M, w),
        paper.ideal_gradient(M2, w) - paper.ideal_gradient(M, w),
        rtol=1e-10, atol=1e-10,
    )
    # with w constant over the window both conventions coincide
    wc = np.repeat(w[-1:], 2 * H, axis=0)
    assert ctrl.ideal_cost(M, wc) == pytest.approx(paper.ideal_cost(M, wc), rel=EXACT_RTOL)
    np.testing.assert_allclose(
        ctrl.ideal_gradient(M, wc), paper.ideal_gradient(M, wc), rtol=EXACT_RTOL, atol=1e-14
    )


# ------------------------------------------------------------------------------------------
# online stepping: estimator convention, projection, implicit law
# ------------------------------------------------------------------------------------------
def test_step_uses_the_applied_previous_input():
    # SPEC 1: w_t = x_t - A x_{t-1} - B u_{t-1}, with u_{t-1} the input returned by step().
    ctrl, _, _ = random_problem(5, 2, 1, 2)
    rng = np.random.default_rng(0)
    xs = rng.standard_normal((30, 2))
    us = []
    for t, x in enumerate(xs):
        us.append(ctrl.step(x))
        w_expected = x - (ctrl.A @ xs[t - 1] + ctrl.B @ us[t - 1] if t else 0.0)
        np.testing.assert_allclose(ctrl.w_hat[-1], w_expected, rtol=1e-12, atol=1e-14)
    assert ctrl.t == 30
    ctrl.reset()
    assert ctrl.t == 0 and np.all(ctrl.gains == 0) and np.all(ctrl.w_hat == 0)


def test_step_applies_the_disturbance_action_law():
    ctrl, M, _ = random_problem(9, 2, 2, 3)
    frozen = ctrl.replace(M0=M, learn=False)
    rng = np.random.default_rng(2)
    hist = []
    for _ in range(10):
        x = rng.standard_normal(2)
        u = frozen.step(x)
        hist.append(frozen.w_hat[-1])
        W = np.concatenate([hist[-1 - i] if i < len(hist) else np.zeros(2) for i in range(3)])
        np.testing.assert_allclose(u, -frozen.K @ x + M @ W, rtol=1e-12, atol=1e-13)
    np.testing.assert_array_equal(frozen.gains, M)


def test_step_projects_onto_the_ball():
    ctrl, _, _ = random_problem(4, 2, 2, 2)
    beta = 0.05
    c = ctrl.replace(beta=beta, eta=10.0)
    rng = np.random.default_rng(4)
    for _ in range(20):
        c.step(rng.standard_normal(2))
        # feasible up to rounding relative to the (huge) step's l1 norm (projections docstring)
        assert c.gain_norm <= beta * (1 + FEAS_RTOL)
    assert c.gain_norm == pytest.approx(beta)  # the huge step always hits the boundary


def test_beta_zero_keeps_gains_zero():
    c = OCOController((0.9, 0.1), 0.15, beta=0.0, M0=[[0.7]], **PAPER)
    assert c.M0[0, 0] == 0.0  # M0 is projected onto the ball
    for x in (1.0, -3.0, 5.0):
        u = c.step([x])
        assert u[0] == pytest.approx(-0.15 * x)
        assert c.gains[0, 0] == 0.0


def test_implicit_law_with_feedthrough_estimator():
    # A general estimator with De2 != 0 makes u_t appear on both sides; step() solves it.
    rng = np.random.default_rng(8)
    A, B, K = np.array([[0.5, 0.1], [0.0, 0.3]]), np.array([[1.0], [0.5]]), np.array([[0.2, 0.1]])
    est = Estimator(
        Ae=[[0.2]], Be1=[[0.1, -0.3]], Be2=[[0.4]], Ce=[[1.0], [0.5]],
        De1=np.eye(2), De2=[[0.3], [-0.2]],
    )
    M = np.array([[0.4, -0.7, 0.2, 0.1]])
    c = OCOController((A, B), K, H=2, eta=1e-3, Q=np.eye(2), R=1.0, estimator=est, M0=M,
                      learn=False)
    xe = np.zeros(1)
    w_prev = np.zeros(2)
    for _ in range(8):
        x = rng.standard_normal(2)
        u = c.step(x)
        w = est.Ce @ xe + est.De1 @ x + est.De2 @ u
        np.testing.assert_allclose(c.w_hat[-1], w, rtol=1e-12, atol=1e-13)
        np.testing.assert_allclose(u, -K @ x + M[:, :2] @ w + M[:, 2:] @ w_prev, atol=1e-12)
        xe = est.Ae @ xe + est.Be1 @ x + est.Be2 @ u
        w_prev = w


def test_update_is_projected_gradient_step():
    ctrl, M, w = random_problem(12, 2, 2, 2)
    c = ctrl.replace(beta=0.5)
    V = M - c.eta * c.ideal_gradient(M, w)
    np.testing.assert_allclose(c.update(M, w), c.project(V), rtol=0, atol=0)
    assert induced_inf_norm(c.update(M, w)) <= 0.5 * (1 + 1e-12)


# ------------------------------------------------------------------------------------------
# parameters and errors
# ------------------------------------------------------------------------------------------
def test_properties_replace_and_to_dict():
    c = OCOController((0.9, 0.1), 0.15, beta=1.5, **PAPER)
    assert (c.nx, c.nu, c.H, c.eta, c.beta) == (1, 1, 1, 5e-4, 1.5)
    assert c.uses_one_step_estimator
    assert "beta=1.5" in repr(c)
    d = c.to_dict()
    assert d["beta"] == 1.5 and d["H"] == 1 and d["ideal_index"] == "consistent"
    assert OCOController((0.9, 0.1), 0.15, **PAPER).to_dict()["beta"] == "inf"
    c2 = c.replace(beta=math.inf, M0=[[2.0]])
    assert c2.beta == math.inf and c2.M0[0, 0] == 2.0 and c.beta == 1.5
    assert c2.replace(beta=1.0).M0[0, 0] == 1.0  # re-projected from the given M0
    with pytest.raises(InputError, match="unknown OCOController parameter"):
        c.replace(gamma=1.0)
    with pytest.raises(InputError, match="6-tuple"):
        OCOController((0.9, 0.1), 0.15, estimator="E", **PAPER)
    tup = OCOController((0.9, 0.1), 0.15, estimator=(0, -0.9, -0.1, 1, 1, 0), **PAPER)
    assert tup.uses_one_step_estimator


@pytest.mark.parametrize(
    ("kwargs", "exc", "match"),
    [
        ({"H": 0}, InputError, "H must be an integer >= 1"),
        ({"H": 1.5}, InputError, "H must be an integer"),
        ({"H": True}, InputError, "H must be an integer"),
        ({"eta": 0.0}, InputError, "eta must be positive"),
        ({"eta": -1.0}, InputError, "eta must be positive"),
        ({"eta": float("nan")}, InputError, "eta must be a real number; found NaN"),
        ({"beta": -0.1}, InputError, "beta must be nonnegative"),
        ({"beta": float("nan")}, InputError, "beta must be a real number; found NaN"),
        ({"Q": -1.0}, InputError, "Q must be positive semidefinite"),
        ({"Q": [[1.0, 2.0], [0.0, 1.0]]}, DimensionError, "Q has the wrong number of rows"),
        ({"R": 0.0}, InputError, "R must be positive definite"),
        ({"projection": "nearest"}, InputError, "projection must be one of"),
        ({"ideal_index": "shifted"}, InputError, "ideal_index must be one of"),
        ({"M0": [[1.0, 2.0]]}, DimensionError, "M0 has the wrong number of columns"),
        ({"learn": 1}, InputError, "learn must be True or False"),
    ],
)
def test_bad_parameters(kwargs, exc, match):
    params = {**PAPER, **kwargs}
    with pytest.raises(exc, match=match):
        OCOController((0.9, 0.1), 0.15, **params)


def test_bad_matrices():
    with pytest.raises(InputError, match="Q must be symmetric"):
        OCOController((np.eye(2), np.ones((2, 1))), [[0.1, 0.1]], Q=[[1.0, 0.5], [0.0, 1.0]],
                      H=1, eta=1e-3, R=1.0)
    with pytest.raises(DimensionError, match="B has the wrong number of rows"):
        OCOController((np.eye(2) * 0.5, np.ones((3, 1))), [[0.1, 0.1]], Q=np.eye(2), H=1,
                      eta=1e-3, R=1.0)
    with pytest.raises(DimensionError, match="K has the wrong number of columns"):
        OCOController((np.eye(2) * 0.5, np.ones((2, 1))), [[0.1]], Q=np.eye(2), H=1, eta=1e-3,
                      R=1.0)
    with pytest.raises(DimensionError, match="A must be square"):
        OCOController((np.ones((2, 3)), np.ones((2, 1))), [[0.1, 0.1]], Q=np.eye(2), H=1,
                      eta=1e-3, R=1.0)
    with pytest.raises(InputError, match="finite"):
        OCOController((float("inf"), 0.1), 0.15, **PAPER)
    with pytest.raises(NotStabilizingError, match=r"eigenvalue 1\.1"):
        OCOController((1.2, 1.0), 0.1, **PAPER)
    with pytest.raises(UnstableSystemError, match="Ae is not Schur"):
        OCOController((0.9, 0.1), 0.15, estimator=(1.0, -0.9, -0.1, 1, 1, 0), **PAPER)
    with pytest.raises(DimensionError, match="estimator has the wrong state dimension"):
        OCOController((0.9, 0.1), 0.15, estimator=Estimator.one_step((np.eye(2), np.ones((2, 1)))),
                      **PAPER)
    c = OCOController((0.9, 0.1), 0.15, **PAPER)
    with pytest.raises(DimensionError, match="w_hat has the wrong number of rows"):
        c.ideal_gradient([[0.0]], [[1.0]])
    with pytest.raises(DimensionError, match="M has the wrong number of columns"):
        c.ideal_cost([[0.0, 1.0]], [[1.0], [1.0]])


# ------------------------------------------------------------------------------------------
# LTI baseline K(z) (SPEC 1: "support both a static gain and a discrete state-space K(z)")
# ------------------------------------------------------------------------------------------
def lti_problem(seed: int, nx: int, nu: int, nk: int, H: int, ideal_index: str = "consistent"):
    """A random stable plant with an nk-state K(z) (small gains, so the loop stays Schur)."""
    rng = np.random.default_rng(seed)
    A = rng.standard_normal((nx, nx))
    A *= 0.8 / max(np.max(np.abs(np.linalg.eigvals(A))), 1e-12)
    B = rng.standard_normal((nx, nu))
    Ak = rng.standard_normal((nk, nk))
    Ak *= 0.6 / max(np.max(np.abs(np.linalg.eigvals(Ak))), 1e-12)
    Bk, Ck, Dk = (rng.standard_normal(s) for s in ((nk, nx), (nu, nk), (nu, nx)))
    scale = 0.3
    while True:  # shrink the controller gains until the loop of plant and K(z) is Schur
        Kz = DiscreteSystem(Ak, scale * Bk, scale * Ck, scale * Dk)
        loop = np.block([[A - B @ Kz.D, -B @ Kz.C], [Kz.B, Kz.A]])
        if np.max(np.abs(np.linalg.eigvals(loop))) < 0.95:
            break
        scale *= 0.5
    Lq = rng.standard_normal((nx, nx))
    Lr = rng.standard_normal((nu, nu))
    ctrl = OCOController((A, B), Kz, H=H, eta=1e-2, Q=Lq @ Lq.T, R=Lr @ Lr.T + 0.1 * np.eye(nu),
                         ideal_index=ideal_index)
    M = rng.standard_normal((nu, nx * H))
    w = rng.standard_normal((2 * H, nx))
    return ctrl, M, w


def static_as_system(K: np.ndarray) -> DiscreteSystem:
    nu, nx = K.shape
    return DiscreteSystem(np.zeros((0, 0)), np.zeros((0, nx)), np.zeros((nu, 0)), K)


@pytest.mark.parametrize("ideal_index", ["consistent", "paper"])
@pytest.mark.parametrize(("nx", "nu", "H"), [(1, 1, 1), (2, 1, 3), (3, 2, 2)])
def test_zero_state_baseline_equals_static_gain(nx, nu, H, ideal_index):
    # A static K given as a system without states is the static-gain controller, bit for bit.
    ctrl, M, w = random_problem(nx * 7 + nu + H, nx, nu, H, ideal_index)
    other = OCOController((ctrl.A, ctrl.B), static_as_system(ctrl.K), H=H, eta=ctrl.eta, Q=ctrl.Q,
                          R=ctrl.R, ideal_index=ideal_index)
    assert other.is_static and other.nk == 0
    np.testing.assert_array_equal(other.K, ctrl.K)
    np.testing.assert_array_equal(other.ideal_gradient(M, w), ctrl.ideal_gradient(M, w))
    assert other.ideal_cost(M, w) == ctrl.ideal_cost(M, w)
    rng = np.random.default_rng(1)
    for _ in range(6):
        x = rng.standard_normal(nx)
        np.testing.assert_array_equal(other.step(x), ctrl.step(x))
    np.testing.assert_array_equal(other.gains, ctrl.gains)


@pytest.mark.parametrize("ideal_index", ["consistent", "paper"])
@pytest.mark.parametrize(("nx", "nu", "nk", "H"),
                         [(1, 1, 1, 1), (1, 1, 2, 3), (2, 1, 1, 3), (3, 2, 2, 1), (3, 2, 1, 3)])
def test_gradient_with_lti_baseline_matches_finite_differences(nx, nu, nk, H, ideal_index):
    ctrl, M, w = lti_problem(nx * 100 + nu * 10 + nk + H, nx, nu, nk, H, ideal_index)
    assert not ctrl.is_static and ctrl.nk == nk
    fd = finite_difference_gradient(ctrl, M, w)
    g = ctrl.ideal_gradient(M, w)
    np.testing.assert_allclose(g, fd, rtol=0, atol=FD_RTOL * np.max(np.abs(fd)))
    # g is quadratic: the central difference with a large step is exact too
    E = np.random.default_rng(nk).standard_normal(M.shape)
    lhs = ctrl.ideal_cost(M + E, w) - ctrl.ideal_cost(M - E, w)
    assert lhs == pytest.approx(2.0 * float(np.sum(g * E)), rel=1e-9,
                                abs=1e-9 * ctrl.ideal_cost(M, w))


def test_lti_baseline_rollout_carries_the_controller_state():
    # H = 2, nx = nu = nk = 1, by hand: K(z) = (a, b, c, d), e = w (consistent index), M = 0.
    A, B, (a, b, c, d) = 0.9, 0.1, (0.5, 1.0, 0.2, 0.1)
    ctrl = OCOController((A, B), ([[a]], [[b]], [[c]], [[d]]), H=2, eta=1e-3, Q=1.0, R=1.0)
    w = np.array([[0.0], [0.0], [1.0], [2.0]])  # ŵ_{t-1} = 1, ŵ_t = 2
    x, u = ctrl.ideal_rollout(np.zeros((1, 2)), w)
    x1 = 1.0  # x̃_{t-1} = ŵ_{t-1}; x̃_K,{t-1} = 0
    u1 = -d * x1
    xk2 = b * x1
    x2 = A * x1 + B * u1 + 2.0
    np.testing.assert_allclose(x[:, 0], [0.0, x1, x2], rtol=1e-15)
    np.testing.assert_allclose(u[:, 0], [0.0, u1, -(c * xk2 + d * x2)], rtol=1e-15)


def test_step_applies_the_lti_baseline_law():
    ctrl, M, _ = lti_problem(3, 2, 2, 2, 2)
    frozen = ctrl.replace(M0=M, learn=False)
    Kz = frozen.baseline.system
    rng = np.random.default_rng(5)
    xk = np.zeros(2)
    hist = []
    for _ in range(10):
        x = rng.standard_normal(2)
        u = frozen.step(x)
        hist.append(frozen.w_hat[-1])
        W = np.concatenate([hist[-1 - i] if i < len(hist) else np.zeros(2) for i in range(2)])
        np.testing.assert_allclose(u, -(Kz.C @ xk + Kz.D @ x) + M @ W, rtol=1e-12, atol=1e-13)
        xk = Kz.A @ xk + Kz.B @ x
    frozen.reset()
    assert np.all(frozen._xk == 0.0)


def test_lti_baseline_that_does_not_stabilise():
    # K(z) = 1/(z - 2) on its own is unstable and cannot be rescued by a small plant gain.
    with pytest.raises(NotStabilizingError, match=r"eigenvalue 1\.9.*K\(z\)"):
        OCOController((0.9, 0.1), ([[2.0]], [[1.0]], [[1.0]], [[0.15]]), **PAPER)
    # a stable K(z) that destabilises the loop: x+ = 0.9 x - 0.1 * 20 x_K, x_K+ = 0.9 x_K + x
    with pytest.raises(NotStabilizingError, match="eigenvalue"):
        OCOController((0.9, 0.1), DiscreteSystem([[0.9]], [[1.0]], [[20.0]], [[0.0]]), **PAPER)


def test_lti_baseline_properties_replace_and_to_dict():
    Kz = DiscreteSystem([[0.5]], [[0.5]], [[0.15]], [[0.0]])
    c = OCOController((0.9, 0.1), Kz, beta=1.5, **PAPER)
    assert not c.is_static and c.nk == 1 and c.baseline.system is Kz
    with pytest.raises(InputError, match="K\\(z\\)"):
        _ = c.K
    c2 = c.replace(beta=0.5)
    assert c2.baseline.system is Kz and c2.beta == 0.5
    d = c.to_dict()["K"]
    assert d["static"] is False and d["A"] == [[0.5]] and d["C"] == [[0.15]]
    assert c.baseline_gain_matrices.shape == (1, 1, 1)
    # static: the baseline is a 0-state system with feedthrough K
    s = OCOController((0.9, 0.1), 0.15, **PAPER)
    assert s.baseline.is_static and s.baseline.system.D.tolist() == [[0.15]]
    np.testing.assert_array_equal(s.baseline_gain_matrices, s.K @ s.gain_matrices)
    # a tuple with the shape of a gain matrix stays a gain (as before K(z) was supported)
    t = OCOController(([[0.5, 0.1], [0.0, 0.3]], [[1.0], [0.5]]), ((0.2, 0.1),), H=1, eta=1e-3,
                      Q=np.eye(2), R=1.0)
    assert t.is_static and t.K.tolist() == [[0.2, 0.1]]


# --------------------------------------------------------------------------------------------
# the one OCO update, the spectral ball, building from a certificate
# --------------------------------------------------------------------------------------------
from robust_oco_cert.oco import oco_update  # noqa: E402
from robust_oco_cert.projections import PROJECTIONS, spectral_norm  # noqa: E402


@pytest.mark.parametrize("method", ["exact", "radial", "spectral"])
@pytest.mark.parametrize("v", [-3.0, -0.5, 0.0, 0.7, 5.0])
def test_oco_update_float_path_equals_array_path(method, v):
    m, act = oco_update(0.25, (0.25 - v) / 0.5, eta=0.5, beta=1.0, projection=method)
    M, ACT = oco_update(np.array([[0.25]]), np.array([[(0.25 - v) / 0.5]]), eta=0.5, beta=1.0,
                        projection=method)
    assert m == pytest.approx(float(M[0, 0]), rel=1e-15, abs=1e-15) and act == ACT


def test_spectral_projection_keeps_every_gain_in_the_spectral_ball():
    c = random_problem(5, 3, 2, 3)[0].replace(beta=0.2, projection="spectral", eta=1.0)
    rng = np.random.default_rng(0)
    for _ in range(60):
        c.step(rng.standard_normal(3))
        assert spectral_norm(c.gains) <= 0.2 * (1 + 1e-12)
    assert c.gain_norm == pytest.approx(spectral_norm(c.gains), rel=1e-14)


def test_from_certificate_linf_and_l2():

    from robust_oco_cert import build_lft, certify

    lft = build_lft((0.9, 0.1), 0.15)
    cert = certify(lft, delta=7.33, beta=0.05)
    c = OCOController.from_certificate(cert, (0.9, 0.1), 0.15, H=2, **{
        k: v for k, v in PAPER.items() if k != "H"})
    assert (c.beta, c.projection, c.H) == (0.05, "exact", 2)
    l2 = max_beta(lft, 5.3, norm="l2", H=4, rtol=1e-2)
    c2 = OCOController.from_certificate(l2, (0.9, 0.1), 0.15, H=4, eta=5e-4, Q=1.0, R=0.1)
    assert c2.H == 4 and c2.projection == "spectral" and PROJECTIONS[c2.projection] == "l2"
    assert c2.beta == pytest.approx(l2.beta / 2.0, rel=1e-15)
    with pytest.raises(InputError, match="projection 'exact' maps onto a linf ball"):
        OCOController.from_certificate(l2, (0.9, 0.1), 0.15, H=4, eta=5e-4, Q=1.0, R=0.1,
                                       projection="exact")
    with pytest.raises(InputError, match="H is required"):
        OCOController.from_certificate(cert, (0.9, 0.1), 0.15, eta=5e-4, Q=1.0, R=0.1)


def test_protocol_methods_reproduce_step():
    """propose/adapt (the controller protocol) give the gains of step(), bit for bit."""
    c = random_problem(2, 2, 1, 2)[0].replace(beta=0.3, eta=0.5)
    ref = c.replace()
    rng = np.random.default_rng(1)
    for _ in range(30):
        M = ref.gains
        ref.step(rng.standard_normal(2))
        window = ref.w_hat  # the 2H estimates up to the step just taken
        assert np.array_equal(c.propose(window), M)
        c.adapt(np.vstack([window, np.zeros((1, c.nx))]), M)  # its newest row is not used
        np.testing.assert_array_equal(c.propose(window), ref.gains)
    assert c.gain_norm > 0.0
