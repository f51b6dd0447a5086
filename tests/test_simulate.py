"""Tests of robust_oco_cert.simulate: closed loop, engines, disturbances, divergence, β sweeps."""

from __future__ import annotations

import json
import math
import sys

import numpy as np
import pytest

from robust_oco_cert import DimensionError, InputError
from robust_oco_cert.examples import lai_seiler
from robust_oco_cert.lft import Estimator
from robust_oco_cert.oco import OCOController
from robust_oco_cert.simulate import (
    BetaSweep,
    Trajectory,
    beta_sweep,
    random_disturbance,
    simulate,
    sinusoid_disturbance,
    step_disturbance,
)
from robust_oco_cert.systems import DiscreteSystem, markov, spectral_radius

#: Two implementations of the same arithmetic (different summation order / FMA): relative
#: agreement on non-chaotic runs.
ENGINE_RTOL = 1e-9
#: Simulation vs convolution of the closed-loop impulse response (sums of T products).
CONV_RTOL = 1e-9
#: Exact reconstruction w_t = B d_{t-1}: rounding relative to the signal scale.
RECON_RTOL = 1e-12


def example_controller(realization: str = "output", **changes) -> tuple[OCOController, object]:
    ex = lai_seiler(realization)
    c = OCOController(ex.plant, ex.K, H=ex.H, eta=ex.eta, Q=ex.Q, R=ex.R)
    return (c.replace(**changes) if changes else c), ex


def mimo_problem(seed: int = 0, H: int = 2):
    """A 3-state, 2-input plant with a stable 2-state 2x2 uncertainty."""
    rng = np.random.default_rng(seed)
    Acl = rng.standard_normal((3, 3))
    Acl *= 0.7 / spectral_radius(Acl)
    B = rng.standard_normal((3, 2))
    K = 0.2 * rng.standard_normal((2, 3))
    c = OCOController((Acl + B @ K, B), K, H=H, eta=2e-3, Q=np.eye(3), R=0.1 * np.eye(2))
    Ad = rng.standard_normal((2, 2))
    Ad *= 0.5 / spectral_radius(Ad)
    Delta = DiscreteSystem(Ad, 0.2 * rng.standard_normal((2, 2)), 0.2 * rng.standard_normal((2, 2)),
                           0.1 * rng.standard_normal((2, 2)))
    return c, Delta


def frozen_loop(ctrl: OCOController, M: np.ndarray, Delta: DiscreteSystem | None) -> DiscreteSystem:
    """Closed loop d -> x for the static gain M, built independently of the simulator.

    State z = [x; x_Delta; x_{t-1}; u_{t-1}; w_{t-1}; ...; w_{t-H+1}]; the estimate is formed as
    w_t = x_t - A x_{t-1} - B u_{t-1} (eq. what) and u_t = -K x_t + sum_i M^[i] w_{t-i}. The
    matrices are obtained by evaluating the (linear) one-step map on unit vectors.
    """
    A, B, K, H = ctrl.A, ctrl.B, ctrl.K, ctrl.H
    nx, nu = B.shape
    D = Delta if Delta is not None else DiscreteSystem(np.zeros((0, 0)), np.zeros((0, nu)),
                                                       np.zeros((nu, 0)), np.zeros((nu, nu)))
    nd = D.nstates
    sizes = [nx, nd, nx, nu, (H - 1) * nx]
    nz = sum(sizes)

    def one_step(z, d):
        x, xd, xp, up, wh = np.split(z, np.cumsum(sizes)[:-1])
        w = x - A @ xp - B @ up
        W = np.concatenate([w, wh])
        u = -K @ x + M @ W
        p = u + d
        q = D.C @ xd + D.D @ p
        z_next = np.concatenate([A @ x + B @ (p + q), D.A @ xd + D.B @ p, x, u, W[:(H - 1) * nx]])
        return z_next, x

    Acl = np.column_stack([one_step(e, np.zeros(nu))[0] for e in np.eye(nz)])
    Bcl = np.column_stack([one_step(np.zeros(nz), e)[0] for e in np.eye(nu)])
    Ccl = np.column_stack([one_step(e, np.zeros(nu))[1] for e in np.eye(nz)])
    return DiscreteSystem(Acl, Bcl, Ccl, np.zeros((nx, nu)))


def convolve(sys: DiscreteSystem, d: np.ndarray) -> np.ndarray:
    """x_t = sum_k h[k] d_{t-k}, entry by entry with np.convolve (truncated to t <= T)."""
    N = d.shape[0]
    h = markov(sys, N)  # (N, ny, nu)
    out = np.zeros((N, h.shape[1]))
    for i in range(h.shape[1]):
        for j in range(h.shape[2]):
            out[:, i] += np.convolve(h[:, i, j], d[:, j])[:N]
    return out


# ------------------------------------------------------------------------------------------
# the estimator, beta = 0, beta = inf, fixed M
# ------------------------------------------------------------------------------------------
@pytest.mark.parametrize("engine", ["scalar", "batch", "reference"])
@pytest.mark.parametrize("disturbance", ["step", "random"])
def test_perfect_model_estimator_reconstructs_B_d_exactly(engine, disturbance):
    # SPEC 1 / paper Section IV-A: with Delta = 0, w_t = B d_{t-1} (and w_0 = 0), here under
    # U-OCO learning (beta = inf) so u varies.
    c, ex = example_controller("scaled")
    tr = simulate(c, disturbance=disturbance, seed=1, T=300, engine=engine)
    assert not tr.diverged
    expected = np.vstack([np.zeros((1, 1)), tr.disturbance[:-1] @ c.B.T])
    scale = np.max(np.abs(tr.states))
    np.testing.assert_allclose(tr.w_hat, expected, rtol=0, atol=RECON_RTOL * scale)


@pytest.mark.parametrize("engine", ["batch", "reference"])
def test_perfect_model_estimator_mimo(engine):
    c, _ = mimo_problem(3, H=3)
    d = random_disturbance(200, seed=5, scale=1.0, nu=2)
    tr = simulate(c, disturbance=d, engine=engine)
    assert not tr.diverged
    expected = np.vstack([np.zeros((1, 3)), tr.disturbance[:-1] @ c.B.T])
    np.testing.assert_allclose(tr.w_hat, expected, rtol=0,
                               atol=RECON_RTOL * np.max(np.abs(tr.states)))
    with_delta = simulate(c, uncertainty=mimo_problem(3, H=3)[1], disturbance=d)
    assert not np.allclose(with_delta.w_hat, expected, atol=1e-6)  # Delta != 0 breaks it


@pytest.mark.parametrize("realization", ["output", "scaled"])
@pytest.mark.parametrize("imperfect", [False, True])
def test_beta_zero_is_pure_state_feedback(realization, imperfect):
    c, ex = example_controller(realization, beta=0.0)
    Delta = ex.Delta if imperfect else None
    tr = simulate(c, uncertainty=Delta)
    sf = convolve(frozen_loop(c, np.zeros((1, 1)), Delta), ex.disturbance()[:, None])
    np.testing.assert_allclose(tr.states, sf, rtol=CONV_RTOL, atol=1e-9)
    np.testing.assert_allclose(tr.inputs, -0.15 * sf, rtol=CONV_RTOL, atol=1e-9)
    assert np.all(tr.gains == 0.0)
    sweep = beta_sweep(c, [0.0], plants={"p": Delta})
    assert sweep.average_cost[0, 0] == pytest.approx(tr.average_cost, rel=ENGINE_RTOL)


def unconstrained_loop(ctrl: OCOController, Delta, d: np.ndarray) -> np.ndarray:
    """OPGD with no projection at all (M - eta grad), plant in numpy; returns the states."""
    x = np.zeros(ctrl.nx)
    xd = np.zeros(0 if Delta is None else Delta.nstates)
    M = np.zeros_like(ctrl.M0)
    w = np.zeros((2 * ctrl.H, ctrl.nx))
    x_prev, u_prev = np.zeros(ctrl.nx), np.zeros(ctrl.nu)
    xs = []
    for t in range(d.shape[0]):
        w = np.vstack([w[1:], x - ctrl.A @ x_prev - ctrl.B @ u_prev])
        u = -ctrl.K @ x + M @ w[::-1][:ctrl.H].reshape(-1)
        xs.append(x)
        M = M - ctrl.eta * ctrl.ideal_gradient(M, w)
        p = u + d[t]
        q = np.zeros(ctrl.nu)
        if Delta is not None:
            q = Delta.C @ xd + Delta.D @ p
            xd = Delta.A @ xd + Delta.B @ p
        x_prev, u_prev = x, u
        x = ctrl.A @ x + ctrl.B @ (p + q)
    return np.array(xs)


@pytest.mark.parametrize("case", ["paper-output", "mimo-H2"])
def test_beta_inf_is_unconstrained(case):
    if case == "paper-output":
        c, ex = example_controller("output")
        Delta, d = ex.Delta, ex.disturbance()[:, None]
    else:
        c, Delta = mimo_problem(1, H=2)
        d = sinusoid_disturbance(400, nu=2, period=37.0, amplitude=1.0)
    tr = simulate(c, uncertainty=Delta, disturbance=d)
    assert tr.projection_steps == 0 and not tr.diverged
    ref = unconstrained_loop(c, Delta, d)
    np.testing.assert_allclose(tr.states, ref, rtol=ENGINE_RTOL, atol=1e-9 * np.abs(ref).max())
    # a finite beta that is never reached gives the same run through the projection code path
    huge = simulate(c.replace(beta=1e300), uncertainty=Delta, disturbance=d)
    np.testing.assert_array_equal(huge.states, tr.states)


@pytest.mark.parametrize("engine", ["scalar", "batch", "reference"])
def test_fixed_gain_matches_impulse_response_convolution_siso(engine):
    c, ex = example_controller("output", M0=[[-0.6]], learn=False)
    loop = frozen_loop(c, c.M0, ex.Delta)
    assert spectral_radius(loop.A) < 1.0
    d = ex.disturbance()[:, None]
    tr = simulate(c, uncertainty=ex.Delta, disturbance=d, engine=engine)
    np.testing.assert_allclose(tr.states, convolve(loop, d), rtol=CONV_RTOL, atol=1e-9)
    assert np.all(tr.gains == -0.6)


@pytest.mark.parametrize("H", [1, 3])
def test_fixed_gain_matches_impulse_response_convolution_mimo(H):
    c, Delta = mimo_problem(2, H=H)
    M = 0.05 * np.random.default_rng(0).standard_normal((2, 3 * H))
    c = c.replace(M0=M, learn=False)
    loop = frozen_loop(c, M, Delta)
    assert spectral_radius(loop.A) < 1.0
    d = random_disturbance(150, seed=3, nu=2)
    tr = simulate(c, uncertainty=Delta, disturbance=d)
    ref = convolve(loop, d)
    np.testing.assert_allclose(tr.states, ref, rtol=CONV_RTOL, atol=1e-9 * np.abs(ref).max())


# ------------------------------------------------------------------------------------------
# engines agree with each other; paper vs consistent index
# ------------------------------------------------------------------------------------------
@pytest.mark.parametrize("beta", [0.0, 0.4, 1.5, math.inf])
@pytest.mark.parametrize("imperfect", [False, True])
@pytest.mark.parametrize("ideal_index", ["consistent", "paper"])
@pytest.mark.parametrize("projection", ["exact", "radial", "spectral"])
def test_scalar_batch_reference_agree(beta, imperfect, ideal_index, projection):
    c, ex = example_controller("output", beta=beta, ideal_index=ideal_index,
                               projection=projection)
    Delta = ex.Delta if imperfect else None
    runs = [simulate(c, uncertainty=Delta, T=400, engine=e)
            for e in ("scalar", "batch", "reference")]
    for other in runs[1:]:
        for name in ("states", "inputs", "w_hat", "gains", "cost"):
            np.testing.assert_allclose(getattr(other, name), getattr(runs[0], name),
                                       rtol=ENGINE_RTOL, atol=1e-10)
        assert other.projection_steps == runs[0].projection_steps


@pytest.mark.parametrize("projection", ["exact", "radial", "spectral"])
@pytest.mark.parametrize("ideal_index", ["consistent", "paper"])
@pytest.mark.parametrize("baseline", ["static K", "K(z)"])
def test_batch_matches_reference_mimo(projection, ideal_index, baseline):
    problem = mimo_problem if baseline == "static K" else mimo_lti_problem
    c, Delta = problem(4, H=3)
    c = c.replace(beta=0.3, projection=projection, ideal_index=ideal_index)
    d = sinusoid_disturbance(250, nu=2, period=23.0, amplitude=5.0)
    a = simulate(c, uncertainty=Delta, disturbance=d, engine="batch")
    b = simulate(c, uncertainty=Delta, disturbance=d, engine="reference")
    assert a.projection_steps == b.projection_steps > 0
    for name in ("states", "inputs", "w_hat", "gains"):
        np.testing.assert_allclose(getattr(a, name), getattr(b, name), rtol=ENGINE_RTOL,
                                   atol=1e-11)


@pytest.mark.parametrize("baseline", ["static K", "K(z)"])
def test_batch_matches_reference_with_feedthrough_estimator(baseline):
    A, B = np.array([[0.5, 0.1], [0.0, 0.3]]), np.array([[1.0], [0.5]])
    K = (np.array([[0.2, 0.1]]) if baseline == "static K"
         else DiscreteSystem([[0.3]], [[0.2, -0.1]], [[0.4]], [[0.2, 0.1]]))
    est = Estimator(Ae=[[0.2]], Be1=[[0.1, -0.3]], Be2=[[0.4]], Ce=[[1.0], [0.5]],
                    De1=np.eye(2), De2=[[0.3], [-0.2]])
    c = OCOController((A, B), K, H=2, eta=1e-3, Q=np.eye(2), R=1.0, estimator=est, beta=0.8)
    Delta = DiscreteSystem([[0.4]], [[0.3]], [[0.5]], [[0.1]])
    d = random_disturbance(200, seed=9, scale=2.0)
    a = simulate(c, uncertainty=Delta, disturbance=d)
    b = simulate(c, uncertainty=Delta, disturbance=d, engine="reference")
    assert a.engine == "batch"
    np.testing.assert_allclose(a.states, b.states, rtol=ENGINE_RTOL, atol=1e-12)
    np.testing.assert_allclose(a.gains, b.gains, rtol=ENGINE_RTOL, atol=1e-12)


def test_cvxpy_projection_matches_exact():
    c, Delta = mimo_problem(6, H=2)
    c = c.replace(beta=0.2, eta=0.05)
    d = sinusoid_disturbance(25, nu=2, period=7.0, amplitude=3.0)
    a = simulate(c, uncertainty=Delta, disturbance=d)
    b = simulate(c.replace(projection="cvxpy"), uncertainty=Delta, disturbance=d)
    assert a.projection_steps > 0
    np.testing.assert_allclose(b.states, a.states, rtol=1e-5, atol=1e-6)


def test_radial_and_exact_differ_when_a_row_has_several_entries():
    c, Delta = mimo_problem(6, H=2)
    d = sinusoid_disturbance(200, nu=2, period=19.0, amplitude=3.0)
    exact = simulate(c.replace(beta=0.2), uncertainty=Delta, disturbance=d)
    radial = simulate(c.replace(beta=0.2, projection="radial"), uncertainty=Delta, disturbance=d)
    assert not np.allclose(exact.gains, radial.gains)
    for tr in (exact, radial):
        assert np.abs(tr.gains).sum(axis=2).max() <= 0.2 * (1 + 1e-9)


def test_paper_and_consistent_runs_differ_only_through_the_ideal_state():
    # Both conventions share the loop; with a constant estimate they coincide, so on the
    # perfect plant with the step disturbance the runs agree until the first change of w
    # (w_0 = 0 -> w_1 = B d_0: M_1 already differs) -- check that the difference starts there
    # and that it equals the documented gradient difference at t = 1.
    c, ex = example_controller("output")
    p = c.replace(ideal_index="paper")
    a, b = simulate(c, T=50), simulate(p, T=50)
    assert a.gains[1, 0, 0] == 0.0 == b.gains[1, 0, 0]  # t = 0: w_{-1} = w_0 = 0, no gradient
    w = np.array([[0.0], [a.w_hat[1, 0]]])  # window (w_0, w_1) used at t = 1
    assert a.gains[2, 0, 0] == pytest.approx(c.update(a.gains[1], w)[0, 0], rel=1e-12)
    assert b.gains[2, 0, 0] == pytest.approx(p.update(b.gains[1], w)[0, 0], rel=1e-12)
    assert a.gains[2, 0, 0] != b.gains[2, 0, 0]
    np.testing.assert_array_equal(a.states[:3], b.states[:3])


# ------------------------------------------------------------------------------------------
# divergence
# ------------------------------------------------------------------------------------------
@pytest.mark.parametrize("engine", ["scalar", "batch", "reference"])
def test_u_oco_diverges_on_scaled_imperfect_plant(engine):
    c, ex = example_controller("scaled")
    tr = simulate(c, uncertainty=ex.Delta, engine=engine)
    assert tr.diverged and tr.average_cost == math.inf and tr.total_cost == math.inf
    k = tr.diverged_at
    assert 0 < k < 1000
    assert np.all(np.isnan(tr.states[k:])) and np.all(np.isfinite(tr.states[:k]))
    assert np.all(np.isnan(tr.cost[k:]))
    assert tr.divergence_threshold == 1e6 * 100.0
    assert max(np.abs(tr.states[:k]).max(), np.abs(tr.inputs[:k]).max()) <= 1e8


def test_divergence_step_of_an_unstable_fixed_gain_loop():
    # A frozen gain that destabilises the true loop: diverged_at is the first t with
    # |x_t| or |u_t| above the threshold, computed from the impulse response.
    c, ex = example_controller("output", M0=[[-3.0]], learn=False)
    loop = frozen_loop(c, c.M0, ex.Delta)
    assert spectral_radius(loop.A) > 1.0
    d = ex.disturbance()[:, None]
    x = convolve(loop, d)[:, 0]
    tr = simulate(c, uncertainty=ex.Delta, divergence_threshold=1e3)
    first = int(np.argmax(np.abs(x) > 1e5))
    assert tr.diverged and tr.diverged_at <= first  # u_t = -Kx + M w may cross first
    np.testing.assert_allclose(tr.states[:tr.diverged_at, 0], x[:tr.diverged_at], rtol=CONV_RTOL)


# ------------------------------------------------------------------------------------------
# beta sweep
# ------------------------------------------------------------------------------------------
def test_sweep_equals_individual_runs():
    c, ex = example_controller("output")
    betas = np.array([0.0, 0.3, 0.8, 1.5, 10.0, math.inf])
    sw = beta_sweep(c, betas, plants={"perfect": None, "imperfect": ex.Delta})
    assert isinstance(sw, BetaSweep) and sw.plants == ("perfect", "imperfect")
    for i, D in enumerate([None, ex.Delta]):
        for j, b in enumerate(betas):
            tr = simulate(c.replace(beta=b), uncertainty=D)
            assert sw.average_cost[i, j] == pytest.approx(tr.average_cost, rel=ENGINE_RTOL)
            assert sw.projection_steps[i, j] == tr.projection_steps
            np.testing.assert_allclose(sw.cost[i, j], tr.cost, rtol=ENGINE_RTOL, atol=1e-9)
            assert sw.peak_state[i, j] == pytest.approx(tr.peak_state, rel=ENGINE_RTOL)


def test_sweep_divergence_flags_equal_individual_runs():
    # scaled realization, imperfect plant: these beta values diverge within ~300 steps
    c, ex = example_controller("scaled")
    betas = np.array([0.0, 4.5, 10.0, math.inf])
    sw = beta_sweep(c, betas, plants={"imperfect": ex.Delta})
    for j, b in enumerate(betas):
        tr = simulate(c.replace(beta=b), uncertainty=ex.Delta)
        assert sw.diverged[0, j] == tr.diverged
        assert sw.diverged_at[0, j] == (-1 if tr.diverged_at is None else tr.diverged_at)
    assert sw.diverged[0].tolist() == [False, True, True, True]
    assert np.isinf(sw.average_cost[0, 1:]).all()
    np.testing.assert_array_equal(sw.stable_betas("imperfect"), [0.0])


def test_sweep_mimo_equals_individual_runs():
    c, Delta = mimo_problem(8, H=2)
    d = sinusoid_disturbance(120, nu=2, period=17.0, amplitude=2.0)
    betas = [0.0, 0.1, 0.5, math.inf]
    sw = beta_sweep(c.replace(projection="radial"), betas, plants={"a": None, "b": Delta},
                    disturbance=d)
    for i, D in enumerate([None, Delta]):
        for j, b in enumerate(betas):
            tr = simulate(c.replace(beta=b, projection="radial"), uncertainty=D, disturbance=d)
            np.testing.assert_allclose(sw.cost[i, j], tr.cost, rtol=ENGINE_RTOL, atol=1e-10)


def test_sweep_progress_bar_and_result_api(capsys, monkeypatch):
    c, ex = example_controller("output")
    plants = {"perfect": None, "imperfect": ex.Delta}
    beta_sweep(c, [0.0, 1.0], plants=plants, T=100, progress=True)
    assert capsys.readouterr().err == ""  # stderr is not a terminal here: no bar
    monkeypatch.setattr(sys.stderr, "isatty", lambda: True)
    sw = beta_sweep(c, [0.0, 1.0], plants=plants, T=100, progress=True)
    err = capsys.readouterr().err
    assert "simulating 4 runs" in err and "100%" in err
    assert "perfect: 0/2 diverged; imperfect: 0/2 diverged" in repr(sw)
    c2, ex2 = example_controller("scaled")
    div = beta_sweep(c2, [math.inf], plants={"imperfect": ex2.Delta}).to_dict()
    json.dumps(div, allow_nan=False)
    assert div["betas"] == ["inf"] and div["diverged"] == [[True]]
    assert div["average_cost"] == [["inf"]]
    d = sw.to_dict()
    json.dumps(d, allow_nan=False)
    assert d["plants"] == ["perfect", "imperfect"] and d["T"] == 100
    assert sw.index("imperfect") == 1
    with pytest.raises(InputError, match="unknown plant"):
        sw.index("other")


@pytest.mark.parametrize(
    ("betas", "match"),
    [([], "at least one"), ([-1.0], "betas must be >= 0"), ([float("nan")], "not NaN"),
     (["a"], "array of numbers")],
)
def test_sweep_bad_betas(betas, match):
    c, _ = example_controller()
    with pytest.raises(InputError, match=match):
        beta_sweep(c, betas, T=10)


def test_sweep_bad_plants():
    c, _ = example_controller()
    with pytest.raises(InputError, match="at least one plant"):
        beta_sweep(c, [1.0], plants={}, T=10)
    with pytest.raises(DimensionError, match=r"plants\['x'\] must be an nu x nu"):
        beta_sweep(c, [1.0], plants={"x": np.eye(2)}, T=10)


# ------------------------------------------------------------------------------------------
# disturbances, inputs, result API
# ------------------------------------------------------------------------------------------
def test_disturbance_generators():
    d = step_disturbance(1000)
    assert d.shape == (1001, 1) and d[500, 0] == 100.0 and d[501, 0] == -100.0
    np.testing.assert_array_equal(d[:, 0], lai_seiler().disturbance())  # the paper's step
    assert step_disturbance(10, amplitude=2.0, switch=3, nu=2)[4].tolist() == [-2.0, -2.0]
    s = sinusoid_disturbance(8, amplitude=1.0, period=8.0)
    assert s[2, 0] == pytest.approx(1.0) and s.shape == (9, 1)
    r1, r2 = random_disturbance(50, seed=4), random_disturbance(50, seed=4)
    np.testing.assert_array_equal(r1, r2)
    assert np.all(np.abs(random_disturbance(50, seed=1, scale=3.0)) <= 3.0)
    with pytest.raises(InputError, match="T must be an integer >= 1"):
        step_disturbance(0)
    with pytest.raises(InputError, match="period must be positive"):
        sinusoid_disturbance(5, period=0.0)


def test_simulate_input_errors():
    c, ex = example_controller()
    with pytest.raises(InputError, match="needs an explicit seed"):
        simulate(c, disturbance="random")
    with pytest.raises(InputError, match="disturbance must be one of"):
        simulate(c, disturbance="ramp")
    with pytest.raises(DimensionError, match="T = 10 needs T \\+ 1 = 11"):
        simulate(c, disturbance=np.ones(5), T=10)
    with pytest.raises(DimensionError, match="shape \\(T \\+ 1, nu\\)"):
        simulate(c, disturbance=np.ones((5, 2)))
    with pytest.raises(DimensionError, match="at least 2 samples"):
        simulate(c, disturbance=np.ones(1))
    with pytest.raises(DimensionError, match="uncertainty must be an nu x nu"):
        simulate(c, uncertainty=np.eye(2), T=5)
    with pytest.raises(InputError, match="engine must be one of"):
        simulate(c, engine="fast", T=5)
    with pytest.raises(InputError, match="engine='scalar' needs"):
        simulate(mimo_problem()[0], engine="scalar", disturbance=np.ones((5, 2)))
    with pytest.raises(InputError, match="divergence_threshold must be positive"):
        simulate(c, divergence_threshold=0.0, T=5)
    with pytest.raises(InputError, match="must include plant and K"):
        simulate({"plant": (0.9, 0.1)}, T=5)
    with pytest.raises(InputError, match="an OCOController, a mapping"):
        simulate(3.0, T=5)


def test_simulate_accepts_parameter_mapping_and_systems():
    ex = lai_seiler()
    params = {"plant": ex.plant, "K": ex.K, "H": 1, "eta": ex.eta, "Q": ex.Q, "R": ex.R,
              "beta": 1.5}
    a = simulate(params, uncertainty=ex.Delta)
    b = simulate(OCOController(**params),
                 uncertainty=(ex.Delta.A, ex.Delta.B, ex.Delta.C, ex.Delta.D))
    assert a.average_cost == b.average_cost
    static = simulate(params, uncertainty=0.1, T=50)  # a static uncertainty gain
    assert not static.diverged


def test_trajectory_api():
    c, ex = example_controller("output", beta=1.5)
    tr = simulate(c, uncertainty=ex.Delta)
    assert isinstance(tr, Trajectory)
    assert tr.T == 1000 and tr.time[-1] == 1000 and tr.states.shape == (1001, 1)
    assert tr.gains.shape == (1001, 1, 1) and tr.cost.shape == (1001,)
    assert tr.average_cost == pytest.approx(np.sum(tr.cost) / 1000)
    assert tr.total_cost == pytest.approx(np.sum(tr.cost))
    assert "bounded" in repr(tr) and "engine='scalar'" in repr(tr)
    with pytest.raises(ValueError, match="read-only"):
        tr.states[0, 0] = 1.0
    d = tr.to_dict(signals=True)
    json.dumps(d, allow_nan=False)
    assert len(d["states"]) == 1001 and d["beta"] == 1.5
    div = simulate(example_controller("scaled")[0], uncertainty=lai_seiler("scaled").Delta)
    dd = div.to_dict(signals=True)
    json.dumps(dd, allow_nan=False)  # strict JSON: no Infinity or NaN tokens
    assert dd["average_cost"] == "inf" and dd["states"][-1] == [None]  # the JSON convention


# Regression (code review): step_disturbance accepted switch = -3 or 2.5 (int() truncation).
@pytest.mark.parametrize("switch", [-3, 2.5, "5", 11, math.nan])
def test_step_disturbance_checks_switch(switch):
    with pytest.raises(InputError, match="switch"):
        step_disturbance(10, switch=switch)


def test_step_disturbance_switch_at_the_ends():
    assert np.all(step_disturbance(10, switch=10) == 100.0)
    d = step_disturbance(10, switch=0)
    assert d[0, 0] == 100.0 and np.all(d[1:] == -100.0)


# ------------------------------------------------------------------------------------------
# LTI baseline K(z)
# ------------------------------------------------------------------------------------------
#: The paper's Section V plant with a low-pass K(z) = 0.075 / (z - 0.5) (DC gain 0.15), as in
#: examples/custom_estimator_and_lti_baseline.py.
LOWPASS = DiscreteSystem([[0.5]], [[0.5]], [[0.15]], [[0.0]])


def lti_controller(**changes) -> tuple[OCOController, object]:
    ex = lai_seiler()
    c = OCOController(ex.plant, LOWPASS, H=ex.H, eta=ex.eta, Q=ex.Q, R=ex.R)
    return (c.replace(**changes) if changes else c), ex


def mimo_lti_problem(seed: int = 0, H: int = 2):
    """mimo_problem's plant and Delta with a 2-state K(z) (with feedthrough) instead of K."""
    c, Delta = mimo_problem(seed, H)
    rng = np.random.default_rng(seed + 100)
    Kz = DiscreteSystem(np.diag([0.4, -0.3]), 0.2 * rng.standard_normal((2, 3)),
                        0.2 * rng.standard_normal((2, 2)), c.K)
    c = OCOController((c.A, c.B), Kz, H=H, eta=c.eta, Q=c.Q, R=c.R)
    return c, Delta


def lft_frozen_loop(ctrl: OCOController, M: np.ndarray, Delta: DiscreteSystem | None):
    """Closed loop d -> x from build_lft((A, B), K(z)).P, q = Delta p and u_oco = M(z) w_hat.

    Independent of the simulator and of OCOController: P (states [x; x^e; x_K], inputs
    [q; u_oco; d], outputs [p; w_hat; x]) is closed with Delta and with the FIR filter
    u_oco_t = sum_i M^[i] w_hat_{t-i}, whose state holds w_hat_{t-1} ... w_hat_{t-H+1}. The
    one-step estimator has no feedthrough into w_hat and P has none from q into p, so the loop
    is explicit; the matrices are read off the one-step map on unit vectors.
    """
    from robust_oco_cert.lft import build_lft

    lft = build_lft((ctrl.A, ctrl.B), ctrl.baseline)
    P = lft.P
    nx, nu, H = ctrl.nx, ctrl.nu, ctrl.H
    i_q, i_u, i_d = (slice(k * nu, (k + 1) * nu) for k in range(3))
    o_p, o_w, o_x = slice(0, nu), slice(nu, nu + nx), slice(nu + nx, nu + 2 * nx)
    assert np.all(P.D[o_w] == 0.0) and np.all(P.D[o_p, i_q] == 0.0)
    D = Delta if Delta is not None else DiscreteSystem(np.zeros((0, 0)), np.zeros((0, nu)),
                                                       np.zeros((nu, 0)), np.zeros((nu, nu)))
    sizes = [P.nstates, D.nstates, (H - 1) * nx]
    nz = sum(sizes)

    def one_step(z, d):
        xp, xd, wh = np.split(z, np.cumsum(sizes)[:-1])
        w = P.C[o_w] @ xp
        W = np.concatenate([w, wh])
        u_oco = M @ W
        p = P.C[o_p] @ xp + P.D[o_p, i_u] @ u_oco + P.D[o_p, i_d] @ d
        q = D.C @ xd + D.D @ p
        xp_next = P.A @ xp + P.B[:, i_q] @ q + P.B[:, i_u] @ u_oco + P.B[:, i_d] @ d
        z_next = np.concatenate([xp_next, D.A @ xd + D.B @ p, W[:(H - 1) * nx]])
        return z_next, P.C[o_x] @ xp

    Acl = np.column_stack([one_step(e, np.zeros(nu))[0] for e in np.eye(nz)])
    Bcl = np.column_stack([one_step(np.zeros(nz), e)[0] for e in np.eye(nu)])
    Ccl = np.column_stack([one_step(e, np.zeros(nu))[1] for e in np.eye(nz)])
    return DiscreteSystem(Acl, Bcl, Ccl, np.zeros((nx, nu)))


def direct_baseline_loop(A, B, Kz: DiscreteSystem, Delta, d: np.ndarray):
    """Plant + K(z) alone (u = -y_K) by a plain loop; returns states, inputs, per-step cost."""
    nx, nu = B.shape
    x, xk = np.zeros(nx), np.zeros(Kz.nstates)
    xd = np.zeros(0 if Delta is None else Delta.nstates)
    X, U = np.zeros((d.shape[0], nx)), np.zeros((d.shape[0], nu))
    for t in range(d.shape[0]):
        u = -(Kz.C @ xk + Kz.D @ x)
        X[t], U[t] = x, u
        p = u + d[t]
        q = np.zeros(nu)
        if Delta is not None:
            q = Delta.C @ xd + Delta.D @ p
            xd = Delta.A @ xd + Delta.B @ p
        xk = Kz.A @ xk + Kz.B @ x
        x = A @ x + B @ (p + q)
    return X, U


@pytest.mark.parametrize("engine", ["scalar", "batch", "reference"])
@pytest.mark.parametrize("beta", [0.0, 1.5, math.inf])
def test_zero_state_baseline_simulates_exactly_like_static_gain(engine, beta):
    c, ex = example_controller("output", beta=beta)
    K0 = DiscreteSystem(np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0)), ex.K)
    c0 = OCOController(ex.plant, K0, H=ex.H, eta=ex.eta, Q=ex.Q, R=ex.R, beta=beta)
    a = simulate(c, uncertainty=ex.Delta, T=300, engine=engine)
    b = simulate(c0, uncertainty=ex.Delta, T=300, engine=engine)
    assert a.engine == b.engine == engine
    for name in ("states", "inputs", "w_hat", "gains", "cost"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
    assert a.projection_steps == b.projection_steps


def test_zero_state_baseline_mimo_batch_and_sweep_exact():
    c, Delta = mimo_problem(1, H=2)
    K0 = DiscreteSystem(np.zeros((0, 0)), np.zeros((0, 3)), np.zeros((2, 0)), c.K)
    c0 = OCOController((c.A, c.B), K0, H=2, eta=c.eta, Q=c.Q, R=c.R, beta=0.3)
    c = c.replace(beta=0.3)
    d = random_disturbance(150, seed=4, scale=1.0, nu=2)
    np.testing.assert_array_equal(simulate(c0, uncertainty=Delta, disturbance=d).states,
                                  simulate(c, uncertainty=Delta, disturbance=d).states)
    s0 = beta_sweep(c0, [0.0, 0.3], plants={"p": Delta}, disturbance=d)
    s = beta_sweep(c, [0.0, 0.3], plants={"p": Delta}, disturbance=d)
    np.testing.assert_array_equal(s0.cost, s.cost)


@pytest.mark.parametrize("engine", ["auto", "batch", "reference"])
def test_fixed_gain_with_lti_baseline_matches_lft_impulse_response_siso(engine):
    c, ex = lti_controller(M0=[[-0.6]], learn=False)
    loop = lft_frozen_loop(c, c.M0, ex.Delta)
    assert spectral_radius(loop.A) < 1.0
    d = ex.disturbance()[:, None]
    tr = simulate(c, uncertainty=ex.Delta, disturbance=d, engine=engine)
    assert tr.engine == ("batch" if engine == "auto" else engine)
    np.testing.assert_allclose(tr.states, convolve(loop, d), rtol=CONV_RTOL, atol=1e-9)
    assert np.all(tr.gains == -0.6)


@pytest.mark.parametrize("H", [1, 3])
@pytest.mark.parametrize("engine", ["batch", "reference"])
def test_fixed_gain_with_lti_baseline_matches_lft_impulse_response_mimo(H, engine):
    c, Delta = mimo_lti_problem(2, H=H)
    M = 0.05 * np.random.default_rng(0).standard_normal((2, 3 * H))
    c = c.replace(M0=M, learn=False)
    loop = lft_frozen_loop(c, M, Delta)
    assert spectral_radius(loop.A) < 1.0
    d = random_disturbance(150, seed=3, nu=2)
    tr = simulate(c, uncertainty=Delta, disturbance=d, engine=engine)
    ref = convolve(loop, d)
    np.testing.assert_allclose(tr.states, ref, rtol=CONV_RTOL, atol=1e-9 * np.abs(ref).max())
    # the static-K loop is a different system: K(z) really acts
    static = convolve(frozen_loop(mimo_problem(2, H=H)[0].replace(M0=M), M, Delta), d)
    assert not np.allclose(static, ref, atol=1e-3 * np.abs(ref).max())


@pytest.mark.parametrize("engine", ["batch", "reference"])
def test_perfect_model_estimator_with_lti_baseline(engine):
    # Delta = 0: w_t = B d_{t-1} exactly, also with K(z) (u-OCO learning, u varies)
    c, _ = lti_controller()
    tr = simulate(c, disturbance="random", seed=2, T=300, engine=engine)
    expected = np.vstack([np.zeros((1, 1)), tr.disturbance[:-1] @ c.B.T])
    np.testing.assert_allclose(tr.w_hat, expected, rtol=0,
                               atol=RECON_RTOL * np.max(np.abs(tr.states)))
    cm, _ = mimo_lti_problem(3, H=3)
    d = random_disturbance(200, seed=5, scale=1.0, nu=2)
    tm = simulate(cm, disturbance=d, engine=engine)
    assert not tm.diverged
    expected = np.vstack([np.zeros((1, 3)), d[:-1] @ cm.B.T])
    np.testing.assert_allclose(tm.w_hat, expected, rtol=0,
                               atol=RECON_RTOL * np.max(np.abs(tm.states)))


def test_scalar_engine_refuses_lti_baseline_and_auto_uses_batch():
    c, ex = lti_controller()
    with pytest.raises(InputError, match="engine='scalar'.*K\\(z\\).*engine='batch'"):
        simulate(c, T=10, engine="scalar")
    assert simulate(c, T=10).engine == "batch"
    # the mapping form takes a K(z) too
    tr = simulate({"plant": ex.plant, "K": LOWPASS, "H": 1, "eta": ex.eta, "Q": ex.Q,
                   "R": ex.R}, T=10)
    assert tr.engine == "batch" and not tr.diverged


@pytest.mark.parametrize("imperfect", [False, True])
def test_sweep_with_lti_baseline_beta_zero_is_pure_baseline_feedback(imperfect):
    c, ex = lti_controller()
    Delta = ex.Delta if imperfect else None
    d = ex.disturbance()[:, None]
    betas = [0.0, 0.5, 1.5]
    sw = beta_sweep(c, betas, plants={"p": Delta}, disturbance=d)
    X, U = direct_baseline_loop(ex.A, ex.B, LOWPASS, Delta, d)
    cost = (X @ ex.Q * X).sum(axis=1) + (U @ ex.R * U).sum(axis=1)
    np.testing.assert_allclose(sw.cost[0, 0], cost, rtol=CONV_RTOL, atol=1e-9)
    assert sw.average_cost[0, 0] == pytest.approx(cost.sum() / (d.shape[0] - 1), rel=CONV_RTOL)
    assert sw.peak_state[0, 0] == pytest.approx(np.abs(X).max(), rel=CONV_RTOL)
    for j, b in enumerate(betas):
        tr = simulate(c.replace(beta=b), uncertainty=Delta, disturbance=d, engine="reference")
        np.testing.assert_allclose(sw.cost[0, j], tr.cost, rtol=ENGINE_RTOL, atol=1e-9)
        assert sw.projection_steps[0, j] == tr.projection_steps
    assert sw.average_cost[0, 2] < sw.average_cost[0, 0]  # learning helps on the step


def test_an_uncertainty_sampled_otherwise_than_the_plant_is_refused():
    import control

    c = OCOController(control.ss(0.9, 0.1, 1, 0, dt=0.1), 0.15, H=1, eta=1e-3, Q=1.0, R=0.1)
    other = control.tf([0.1], [1, -0.5], dt=0.2)
    with pytest.raises(InputError, match=r"different sampling times \(dt=0.1 and dt=0.2\)"):
        simulate(c, uncertainty=other, T=10)
    with pytest.raises(InputError, match="different sampling times"):
        beta_sweep(c, [0.0], plants={"other": other}, T=10)
    assert not simulate(c, uncertainty=control.tf([0.1], [1, -0.5], dt=0.1), T=10).diverged
