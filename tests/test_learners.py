"""Tests of robust_oco_cert.learners: the controller protocol, RLS and NLMS learners.

Each learner is checked against an independent straightforward implementation written here
(plain Python loops), RLS also against the weighted least-squares closed form and the Wiener
predictor of a stationary AR(2) disturbance; the protocol engine against the OCO batch engine.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from robust_oco_cert import DiscreteSystem, InputError
from robust_oco_cert.examples import lai_seiler
from robust_oco_cert.learners import (
    DisturbanceController,
    FIRController,
    LMSController,
    RLSController,
    check_step,
    run_closed_loop,
    window,
)
from robust_oco_cert.lft import Estimator
from robust_oco_cert.oco import OCOController
from robust_oco_cert.safety_filter import SafetyFilter
from robust_oco_cert.simulate import beta_sweep, simulate
from robust_oco_cert.systems import as_system

#: Same algorithm, different code: agreement up to rounding.
SAME_RTOL = 1e-12


def _history_sequence(rng: np.random.Generator, T: int, nx: int, H: int):
    w = rng.standard_normal((T, nx))
    hist = np.zeros((2 * H + 1, nx))
    for t in range(T):
        hist = np.vstack([hist[1:], w[t]])
        yield hist


def rls_by_hand(phis, ys, lam, p0):
    """Textbook RLS in plain Python floats (lists), one output row at a time."""
    n = len(phis[0])
    P = [[p0 if i == j else 0.0 for j in range(n)] for i in range(n)]
    theta = [[0.0] * n for _ in ys[0]]
    for phi, y in zip(phis, ys, strict=True):
        Pphi = [sum(P[i][j] * phi[j] for j in range(n)) for i in range(n)]
        den = lam + sum(phi[i] * Pphi[i] for i in range(n))
        k = [v / den for v in Pphi]
        for r, yr in enumerate(y):
            e = yr - sum(theta[r][j] * phi[j] for j in range(n))
            theta[r] = [theta[r][j] + e * k[j] for j in range(n)]
        P = [[(P[i][j] - k[i] * Pphi[j]) / lam for j in range(n)] for i in range(n)]
    return np.array(theta)


def mimo_plant():
    A = np.array([[0.5, 0.2], [0.0, 0.6]])
    B = np.array([[1.0, 0.0], [0.3, 1.0]])
    return (A, B), 0.1 * np.eye(2)


@pytest.mark.parametrize("lam", [1.0, 0.95])
def test_rls_matches_textbook_implementation_and_least_squares(lam):
    plant, K = mimo_plant()
    H, p0 = 3, 10.0
    c = RLSController(plant, K, H=H, forgetting=lam, initial_covariance=p0)
    Binv = np.linalg.pinv(plant[1])
    phis, ys = [], []
    for hist in _history_sequence(np.random.default_rng(0), 60, 2, H):
        c.adapt(hist, np.zeros(c.shape))
        phis.append(window(hist, H, lag=1).tolist())
        ys.append((Binv @ hist[-1]).tolist())
    np.testing.assert_allclose(c.theta, rls_by_hand(phis, ys, lam, p0), rtol=SAME_RTOL,
                               atol=SAME_RTOL)
    # the exponentially weighted, regularised least-squares solution (closed form)
    F, Y = np.array(phis), np.array(ys)
    wts = lam ** np.arange(len(phis) - 1, -1, -1.0)
    G = (F * wts[:, None]).T @ F + lam ** len(phis) / p0 * np.eye(F.shape[1])
    theta_ls = np.linalg.solve(G, (F * wts[:, None]).T @ Y).T
    np.testing.assert_allclose(c.theta, theta_ls, rtol=1e-8, atol=1e-10)
    np.testing.assert_array_equal(c.propose(hist), -c.theta)


def test_nlms_matches_textbook_implementation():
    plant, K = mimo_plant()
    H, mu, eps = 2, 0.7, 1e-3
    c = LMSController(plant, K, H=H, step=mu, eps=eps)
    Binv = np.linalg.pinv(plant[1])
    theta = [[0.0] * 4 for _ in range(2)]
    for hist in _history_sequence(np.random.default_rng(1), 80, 2, H):
        c.adapt(hist, np.zeros(c.shape))
        phi = [float(v) for v in hist[-2]] + [float(v) for v in hist[-3]]
        y = (Binv @ hist[-1]).tolist()
        norm = eps + sum(v * v for v in phi)
        for r in range(2):
            e = y[r] - sum(theta[r][j] * phi[j] for j in range(4))
            theta[r] = [theta[r][j] + mu * e * phi[j] / norm for j in range(4)]
    np.testing.assert_allclose(c.theta, theta, rtol=SAME_RTOL, atol=SAME_RTOL)


def closed_loop_rls_by_hand(a, b, k, Delta, d, H, lam, p0, beta=None):
    """The scalar plant x+ = a x + b (u + d + q), q = Delta(u + d), one-step estimator, RLS
    on d_hat = w_hat / b, u = -k x - theta W (saturated at beta max|W| if beta given)."""
    A_d, B_d, C_d, D_d = (np.asarray(m, dtype=float) for m in
                          (Delta.A, Delta.B, Delta.C, Delta.D))
    xd = np.zeros(A_d.shape[0])
    x, x_prev, u_prev = 0.0, 0.0, 0.0
    ws = [0.0] * (H + 1)  # ws[0] = w_t, ws[1] = w_{t-1}, ...
    theta = np.zeros(H)
    P = p0 * np.eye(H)
    xs = []
    for t in range(len(d)):
        w = x - a * x_prev - b * u_prev
        ws = [w] + ws[:-1]
        if t >= 1:
            phi, y = np.array(ws[1:H + 1]), w / b
            Pphi = P @ phi
            kk = Pphi / (lam + phi @ Pphi)
            theta = theta + (y - theta @ phi) * kk
            P = (P - np.outer(kk, Pphi)) / lam
        u_oco = -float(theta @ np.array(ws[:H]))
        if beta is not None:
            r = beta * max(abs(v) for v in ws[:H])
            u_oco = min(max(u_oco, -r), r)
        u = -k * x + u_oco
        xs.append(x)
        p = u + d[t]
        q = float((C_d @ xd)[0] + D_d[0, 0] * p)
        xd = A_d @ xd + B_d[:, 0] * p
        x_prev, u_prev = x, u
        x = a * x + b * (p + q)
    return np.array(xs)


@pytest.mark.parametrize("beta", [None, 0.3])
def test_closed_loop_rls_matches_independent_loop(beta):
    ex = lai_seiler(realization="scaled")
    H, lam, p0 = 2, 0.99, 100.0
    rls = RLSController(ex.plant, ex.K, H=H, forgetting=lam, initial_covariance=p0)
    ctrl = rls if beta is None else SafetyFilter(beta, H, form="saturation").wrap(rls)
    T = 10 if beta is None else 300  # unfiltered it diverges from t = 11 on
    d = ex.disturbance()[:T + 1]
    tr = simulate(ctrl, uncertainty=ex.Delta, disturbance=d)
    ref = closed_loop_rls_by_hand(0.9, 0.25, 0.15, ex.Delta, d, H, lam, p0, beta)
    assert tr.engine == "protocol" and not tr.diverged
    np.testing.assert_allclose(tr.states[:, 0], ref, rtol=SAME_RTOL, atol=1e-9)


def test_rls_converges_to_the_wiener_predictor_of_an_ar2_disturbance():
    """d_t = a1 d_{t-1} + a2 d_{t-2} + e_t, exact model: w_hat_t = b d_{t-1}, so the best
    predictor of d_hat_{t-1} = d_{t-1} from W_{t-1} = b [d_{t-2}, d_{t-3}] is (a1, a2) / b."""
    a1, a2, b = 1.2, -0.5, 0.25
    rng = np.random.default_rng(7)
    T = 15000
    e = rng.standard_normal(T + 3)
    d = np.zeros(T + 3)
    for t in range(2, T + 3):
        d[t] = a1 * d[t - 1] + a2 * d[t - 2] + e[t]
    rls = RLSController((0.9, b), 0.15, H=2, forgetting=1.0, initial_covariance=1e3)
    tr = simulate(rls, disturbance=d[:T + 1], divergence_threshold=1e9)
    assert not tr.diverged
    # the gains applied at the last step are -theta
    np.testing.assert_allclose(-tr.gains[-1, 0], [a1 / b, a2 / b], atol=0.1)


def test_oco_controller_through_the_protocol_engine_equals_the_batch_engine():
    ex = lai_seiler(realization="output")
    c = OCOController(ex.plant, ex.K, H=2, eta=ex.eta, Q=ex.Q, R=ex.R, beta=0.8)
    a = simulate(c, uncertainty=ex.Delta, T=400, engine="batch")
    b = simulate(SafetyFilter(math.inf, 2).wrap(c), uncertainty=ex.Delta, T=400)
    assert b.engine == "protocol"
    for name in ("states", "inputs", "gains", "cost"):
        np.testing.assert_allclose(getattr(b, name), getattr(a, name), rtol=1e-12, atol=1e-10)


def test_protocol_and_user_learner():
    class Constant(FIRController):
        def propose(self, history):
            return np.full(self.shape, -2.0)

    c = Constant((0.9, 0.25), 0.15, H=1)
    assert isinstance(c, DisturbanceController)
    tr = simulate(c, T=50)
    assert np.all(tr.gains[:, 0, 0] == -2.0)
    sw = beta_sweep(SafetyFilter(1.0, 1).wrap(c), [0.0, 0.5, 1.0], T=50)
    assert sw.max_gain_norm.tolist() == [[0.0, 0.5, 1.0]]
    with pytest.raises(InputError, match="wrap it with SafetyFilter"):
        beta_sweep(c, [0.0, 1.0], T=50)
    with pytest.raises(InputError, match="engine='batch' runs an OCOController only"):
        simulate(c, T=10, engine="batch")


def test_learner_input_errors():
    with pytest.raises(InputError, match="forgetting must be in"):
        RLSController((0.9, 0.25), 0.15, H=1, forgetting=1.5)
    with pytest.raises(InputError, match="step must be in"):
        LMSController((0.9, 0.25), 0.15, H=1, step=2.0)
    with pytest.raises(InputError, match="H must be an integer"):
        RLSController((0.9, 0.25), 0.15, H=0)
    E = Estimator(*(np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((0, 1)), np.zeros((1, 0)),
                    np.eye(1), np.ones((1, 1))))
    with pytest.raises(InputError, match="De2 != 0"):
        RLSController((0.9, 0.25), 0.15, H=1, estimator=E)


@pytest.mark.parametrize("make", [
    lambda: RLSController((0.9, 0.25), 0.15, H=2),
    lambda: LMSController((0.9, 0.25), 0.15, H=2),
    lambda: OCOController((0.9, 0.25), 0.15, H=2, eta=0.1, beta=0.5, Q=1.0, R=0.1),
])
def test_adapt_rejects_a_bad_history_or_applied_gain(make):
    c = make()
    good_h, good_a = np.zeros((5, 1)), np.zeros((1, 2))
    c.adapt(good_h, good_a)  # the shapes the simulator passes
    for h, a, match in [
        (np.zeros((5, 2)), good_a, r"history must have shape \(L, 1\) with L >= 2 H \+ 1 = 5"),
        (np.zeros(5), good_a, "history must have shape"),
        (np.zeros((4, 1)), good_a, "history must have shape"),
        (good_h, np.zeros((1, 3)), r"applied must have shape \(1, 2\)"),
        (np.full((5, 1), np.nan), good_a, "history must be finite"),
        (good_h, np.full((1, 2), np.inf), "applied must be finite"),
    ]:
        with pytest.raises(InputError, match=match):
            c.adapt(h, a)
    assert np.all(np.isfinite(c.propose(good_h)))  # nothing was learned from the bad calls


def test_protocol_engine_reports_an_overflow_as_divergence():
    """A state that overflows to inf stops the run as diverged: adapt never receives a
    non-finite estimate. The synthetic Δ overflows at its second step."""

    class Checking(FIRController):  # zero gains, and an adapt that checks its input
        def adapt(self, history, applied):
            check_step(history, applied, self.nx, self.nu, self.H)

    ex = lai_seiler("output")
    boom = as_system(DiscreteSystem([[1e308]], [[1.0]], [[1e308]], [[0.0]]))
    r = run_closed_loop(Checking((ex.A, ex.B), ex.K, H=1), boom, np.ones((50, 1)), math.inf)
    t = int(r["diverged_at"][0])
    assert 0 < t < 50 and np.all(np.isfinite(r["x"][0, :t]))


def test_the_base_controller_reports_beta_0_and_a_learner_none():
    ex = lai_seiler("output")
    assert FIRController(ex.plant, ex.K, H=2).beta == 0.0  # it proposes M_t = 0
    assert RLSController(ex.plant, ex.K, H=2).beta == math.inf  # no constraint on its gains
    assert simulate(FIRController(ex.plant, ex.K, H=2), T=20).beta == 0.0
