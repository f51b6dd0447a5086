"""Tests of robust_oco_cert.projections (Theorem 3; eqs. constraint-set, projection-explicit)."""

from __future__ import annotations

import cvxpy as cp
import hypothesis.extra.numpy as hnp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from robust_oco_cert import projections
from robust_oco_cert.exceptions import DimensionError, InputError, SolverError
from robust_oco_cert.projections import (
    CVXPY_SOLVER_OPTIONS,
    PROJECTION_METHODS,
    induced_inf_norm,
    project_linf_ball,
    project_rows_l1,
)

#: exact vs cvxpy, worst entry relative to max|V| (Clarabel at gap 1e-13 on scaled data; measured
#: worst 1.5e-7 for sizes up to (5, 50), see CVXPY_SOLVER_OPTIONS).
CVXPY_RTOL = 1e-6
#: at (20, 500) entries near the threshold converge slowly in Clarabel: measured worst 1.5e-6.
CVXPY_RTOL_LARGE = 1e-5
#: cvxpy's objective can undercut the true minimum only through its feasibility slack (1e-10).
OBJECTIVE_RTOL = 1e-9
#: KKT residuals of the exact projection, relative to max(1, beta, max|V|) (rounding only).
KKT_RTOL = 1e-12
#: slack in "radial is never nearer than exact" (both distances computed in floating point).
DIST_RTOL = 1e-12

RANDOM_SHAPES = [(1, 1), (3, 1), (1, 7), (4, 6), (5, 50), (2, 200)]


def assert_projection_kkt(V: np.ndarray, M: np.ndarray, beta: float) -> None:
    """Check the optimality conditions of M = argmin ‖X − V‖_F s.t. every row has ‖x‖_1 ≤ β.

    Row i inside the ball: M_i = V_i exactly. Row i outside: ‖M_i‖_1 = β and there is one
    θ_i > 0 with V_ij − M_ij = θ_i sign(M_ij) on the support (so signs agree) and |V_ij| ≤ θ_i off
    it (0 ∈ M_i − V_i + θ_i ∂‖M_i‖_1). These are necessary and sufficient for the projection.
    """
    tol = KKT_RTOL * max(1.0, beta, float(np.abs(V).max(initial=0.0)))
    row_l1 = np.abs(M).sum(axis=1)
    assert np.all(row_l1 <= beta + tol), "infeasible row"
    for v, m, l1 in zip(V, M, row_l1, strict=True):
        if np.abs(v).sum() <= beta:
            np.testing.assert_array_equal(m, v)
            continue
        assert abs(l1 - beta) <= tol, "active row not on the boundary"
        support = m != 0
        if not support.any():  # M_i = 0 is optimal only if beta = 0 (up to rounding)
            assert beta <= tol
            continue
        thresholds = (v - m)[support] * np.sign(m[support])
        theta = float(np.median(thresholds))
        assert theta > -tol
        np.testing.assert_allclose(thresholds, theta, rtol=0, atol=tol)
        np.testing.assert_array_equal(np.sign(m[support]), np.sign(v[support]))
        assert np.all(np.abs(v[~support]) <= theta + tol)


def random_step(rng: np.random.Generator, shape: tuple[int, int]) -> tuple[np.ndarray, float]:
    """A random matrix and a beta that makes about half the rows active."""
    V = rng.normal(size=shape) * rng.uniform(0.1, 10.0)
    beta = float(np.median(np.abs(V).sum(axis=1))) * rng.uniform(0.5, 1.0)
    return V, beta


# ---------------------------------------------------------------------------------- the norm


def test_induced_inf_norm_is_max_abs_row_sum():
    # hand computation: rows sum to |1| + |-2| = 3 and 0.5 + 0.5 = 1
    assert induced_inf_norm([[1.0, -2.0], [0.5, 0.5]]) == 3.0
    assert induced_inf_norm(np.zeros((0, 3))) == 0.0


def test_induced_inf_norm_matches_numpy_and_cvxpy():
    rng = np.random.default_rng(0)
    for shape in RANDOM_SHAPES:
        V = rng.normal(size=shape)
        ours = induced_inf_norm(V)
        assert ours == pytest.approx(np.linalg.norm(V, np.inf), rel=1e-15)
        # the cvxpy method relies on norm(X, "inf") being this same norm for every shape
        assert cp.norm(cp.Constant(V), "inf").value == pytest.approx(ours, rel=1e-12)


def test_stacked_and_per_lag_forms_agree():
    rng = np.random.default_rng(1)
    H, nu, nx = 4, 2, 3
    per_lag = rng.normal(size=(H, nu, nx))
    stacked = np.hstack(list(per_lag))  # [M^[0] ... M^[H-1]], the setting of the paper
    assert induced_inf_norm(per_lag) == pytest.approx(induced_inf_norm(stacked), rel=1e-15)
    beta = 0.5 * induced_inf_norm(stacked)
    for method in PROJECTION_METHODS:
        out3 = project_linf_ball(per_lag, beta, method=method)
        out2 = project_linf_ball(stacked, beta, method=method)
        assert out3.shape == (H, nu, nx)
        np.testing.assert_allclose(np.hstack(list(out3)), out2, rtol=0, atol=1e-12)


# -------------------------------------------------------------------- special values and errors


@pytest.mark.parametrize("method", PROJECTION_METHODS)
def test_beta_inf_is_identity_and_beta_zero_gives_zeros(method):
    V = np.array([[3.0, -1.0], [0.2, 0.1]])
    out = project_linf_ball(V, np.inf, method=method)
    np.testing.assert_array_equal(out, V)
    assert not np.shares_memory(out, V)
    zeros = project_linf_ball(V, 0.0, method=method)
    np.testing.assert_array_equal(zeros, np.zeros_like(V))


@pytest.mark.parametrize("method", ["exact", "radial"])
def test_points_inside_are_returned_unchanged_as_a_copy(method):
    V = np.array([[0.5, -0.25], [0.1, 0.0]])
    out = project_linf_ball(V, 1.0, method=method)
    np.testing.assert_array_equal(out, V)
    assert not np.shares_memory(out, V)


@pytest.mark.parametrize("method", PROJECTION_METHODS)
def test_scalar_case_is_a_clip_for_every_method(method):
    # nu = 1 and nx*H = 1, the paper's numerical example: all three projections are clip(v, ±β)
    for v in (-5.0, -0.3, 0.0, 0.7, 2.0, 9.0):
        out = project_linf_ball([[v]], 2.0, method=method)
        assert out.shape == (1, 1)
        assert out[0, 0] == pytest.approx(np.clip(v, -2.0, 2.0), abs=CVXPY_RTOL * abs(v))


def test_methods_differ_with_several_entries_or_rows():
    # one row, two entries (H = 2): exact soft-thresholds, radial shrinks uniformly
    V = np.array([[3.0, 1.0]])
    np.testing.assert_allclose(project_linf_ball(V, 2.0), [[2.0, 0.0]])
    np.testing.assert_allclose(project_linf_ball(V, 2.0, method="radial"), [[1.5, 0.5]])
    # two rows, one entry each (MIMO, nx*H = 1): exact clips only the violating row
    W = np.array([[4.0], [1.0]])
    np.testing.assert_allclose(project_linf_ball(W, 2.0), [[2.0], [1.0]])
    np.testing.assert_allclose(project_linf_ball(W, 2.0, method="radial"), [[2.0], [0.5]])


def test_radial_is_the_paper_formula():
    rng = np.random.default_rng(2)
    V = rng.normal(size=(3, 8))
    beta = 0.4 * induced_inf_norm(V)
    expected = beta * V / induced_inf_norm(V)  # eq. projection-explicit
    np.testing.assert_allclose(project_linf_ball(V, beta, method="radial"), expected, rtol=1e-15)


def test_bad_inputs_raise():
    V = np.ones((2, 2))
    with pytest.raises(InputError, match="beta must be nonnegative; found -1.0"):
        project_linf_ball(V, -1.0)
    with pytest.raises(InputError, match="beta must be a real number; found NaN"):
        project_linf_ball(V, float("nan"))
    with pytest.raises(InputError, match="method must be one of"):
        project_linf_ball(V, 1.0, method="nearest")
    with pytest.raises(DimensionError, match=r"\(nu, nx\*H\).*found shape \(4,\)"):
        project_linf_ball(np.ones(4), 1.0)
    with pytest.raises(DimensionError, match=r"found shape \(1, 1, 1, 1\)"):
        induced_inf_norm(np.ones((1, 1, 1, 1)))
    with pytest.raises(InputError, match="M must contain only finite values"):
        project_linf_ball([[np.inf]], 1.0)


# --------------------------------------------------------------------------- exact vs cvxpy


@pytest.mark.parametrize("shape", RANDOM_SHAPES)
def test_exact_agrees_with_cvxpy(shape):
    rng = np.random.default_rng(1000 * shape[0] + shape[1])
    for trial in range(4):
        V, beta = random_step(rng, shape)
        if trial == 0:  # degenerate: the largest row exactly on the boundary
            beta = induced_inf_norm(V)
        exact = project_linf_ball(V, beta)
        ref = project_linf_ball(V, beta, method="cvxpy")
        np.testing.assert_allclose(exact, ref, rtol=0, atol=CVXPY_RTOL * np.abs(V).max())


@pytest.mark.parametrize("shape", RANDOM_SHAPES + [(20, 500)])
def test_exact_satisfies_kkt(shape):
    rng = np.random.default_rng(sum(shape))
    for _ in range(5):
        V, beta = random_step(rng, shape)
        assert_projection_kkt(V, project_linf_ball(V, beta), beta)


def test_exact_kkt_with_ties_and_zeros():
    V = np.array([[1.0, 1.0, 1.0, 0.0], [2.0, -2.0, 0.0, 0.0], [0.0, 0.0, 0.0, 0.0]])
    for beta in (0.5, 1.0, 2.9, 3.0):
        assert_projection_kkt(V, project_linf_ball(V, beta), beta)
    # closed form: three equal entries, radius 1.5 -> each shrinks to 0.5
    np.testing.assert_allclose(project_rows_l1(V[:1], 1.5), [[0.5, 0.5, 0.5, 0.0]])


@settings(max_examples=150, deadline=None)
@given(
    V=hnp.arrays(
        float,
        hnp.array_shapes(min_dims=2, max_dims=2, min_side=1, max_side=12),
        elements=st.floats(-10, 10, allow_nan=False, width=64),
    ),
    beta=st.floats(0.0, 30.0),
)
def test_exact_kkt_property(V, beta):
    assert_projection_kkt(V, project_linf_ball(V, beta), beta)


@settings(max_examples=150, deadline=None)
@given(
    V=hnp.arrays(
        float,
        hnp.array_shapes(min_dims=2, max_dims=2, min_side=1, max_side=12),
        elements=st.floats(-10, 10, allow_nan=False, width=64),
    ),
    beta=st.floats(0.0, 30.0),
)
def test_radial_feasible_and_never_nearer_than_exact(V, beta):
    exact = project_linf_ball(V, beta)
    radial = project_linf_ball(V, beta, method="radial")
    scale = max(1.0, beta)
    assert induced_inf_norm(radial) <= beta + KKT_RTOL * scale
    d_exact = np.linalg.norm(exact - V)
    d_radial = np.linalg.norm(radial - V)
    assert d_radial >= d_exact - DIST_RTOL * max(scale, float(np.linalg.norm(V)))


def test_exact_beats_or_ties_cvxpy_objective_at_large_size():
    rng = np.random.default_rng(6)
    V, beta = random_step(rng, (20, 500))
    exact = project_linf_ball(V, beta)
    ref = project_linf_ball(V, beta, method="cvxpy")
    f_exact = np.sum((exact - V) ** 2)
    f_ref = np.sum((ref - V) ** 2)
    assert f_exact <= f_ref * (1 + OBJECTIVE_RTOL)
    np.testing.assert_allclose(exact, ref, rtol=0, atol=CVXPY_RTOL_LARGE * np.abs(V).max())


def test_all_rows_active_closed_form():
    # soft thresholds by hand: row 1 theta = 1 -> [2, 0]; row 2 a single entry clipped to -2
    V = np.array([[3.0, 1.0], [0.0, -4.0]])
    np.testing.assert_allclose(project_rows_l1(V, 2.0), [[2.0, 0.0], [0.0, -2.0]])
    assert_projection_kkt(V, project_rows_l1(V, 2.0), 2.0)


def test_project_rows_l1_matches_public_function():
    rng = np.random.default_rng(3)
    V, beta = random_step(rng, (6, 9))
    np.testing.assert_array_equal(project_rows_l1(V, beta), project_linf_ball(V, beta))


# -------------------------------------------------------------------------------- cvxpy path


def _cached_problem(shape):
    with projections._CVXPY_PROBLEMS.use(shape) as (problem, *_):
        return problem


def test_cvxpy_problem_is_cached_per_shape_and_parameterised():
    # one problem per shape, built once, with the data as parameters (DPP: cvxpy reuses the
    # canonicalisation when only the parameters change)
    rng = np.random.default_rng(4)
    problem = _cached_problem((3, 5))
    assert problem.is_dpp() and problem.parameters()
    V, beta = random_step(rng, (3, 5))
    project_linf_ball(V, beta, method="cvxpy")
    W, gamma = random_step(rng, (3, 5))
    out = project_linf_ball(W, gamma, method="cvxpy")
    assert _cached_problem((3, 5)) is problem and _cached_problem((5, 3)) is not problem
    np.testing.assert_allclose(out, project_rows_l1(W, gamma), atol=CVXPY_RTOL * np.abs(W).max())


def test_cvxpy_failure_raises_our_error_from_cvxpys(monkeypatch):
    problem = _cached_problem((2, 2))

    def failing_solve(*args, **kwargs):
        raise cp.error.SolverError("Solver 'CLARABEL' failed.")

    monkeypatch.setattr(problem, "solve", failing_solve)
    with pytest.raises(SolverError, match="use method='exact'") as info:
        project_linf_ball(np.ones((2, 2)), 1.0, method="cvxpy")
    assert isinstance(info.value.__cause__, cp.error.SolverError)


def test_cvxpy_inaccurate_status_raises(monkeypatch):
    monkeypatch.setitem(CVXPY_SOLVER_OPTIONS, "max_iter", 1)
    V = np.random.default_rng(5).normal(size=(3, 4))
    with pytest.raises(SolverError, match="status 'user_limit'"):
        project_linf_ball(V, 0.5, method="cvxpy")


# ------------------------------------------------------------ spectral-norm ball (l2 certificate)

#: Relative accuracy of the SVD-clipped projection.
SPECTRAL_RTOL = 1e-12


def test_spectral_projection_clips_singular_values():
    rng = np.random.default_rng(11)
    for shape in [(1, 1), (1, 5), (3, 2), (2, 8)]:
        V = rng.normal(size=shape) * 3.0
        beta = 0.5 * projections.spectral_norm(V)
        P = projections.project_spectral_ball(V, beta)
        s_in = np.linalg.svd(V, compute_uv=False)
        s_out = np.linalg.svd(P, compute_uv=False)
        np.testing.assert_allclose(s_out, np.minimum(s_in, beta), rtol=SPECTRAL_RTOL)
        assert projections.spectral_norm(P) <= beta * (1 + SPECTRAL_RTOL)


def test_spectral_projection_is_nearest_point():
    # the nearest point beats any other point of the ball (random feasible competitors)
    rng = np.random.default_rng(12)
    V = rng.normal(size=(3, 4)) * 2.0
    beta = 1.0
    P = projections.project_spectral_ball(V, beta)
    d = np.linalg.norm(V - P)
    for _ in range(200):
        Q = rng.normal(size=(3, 4))
        Q *= rng.uniform(0, beta) / np.linalg.norm(Q, 2)
        assert np.linalg.norm(V - Q) >= d - 1e-12


def test_spectral_projection_inside_ball_and_special_radii():
    V = np.array([[0.3, -0.4]])
    np.testing.assert_array_equal(projections.project_spectral_ball(V, 1.0), V)
    np.testing.assert_array_equal(projections.project_spectral_ball(V, np.inf), V)
    np.testing.assert_array_equal(projections.project_spectral_ball(V, 0.0), np.zeros_like(V))


def test_spectral_projection_per_lag_form_uses_stacked_norm():
    rng = np.random.default_rng(13)
    M = rng.normal(size=(3, 2, 2))  # H = 3, nu = 2, nx = 2
    P = projections.project_spectral_ball(M, 0.5)
    stacked = P.transpose(1, 0, 2).reshape(2, 6)
    assert np.linalg.norm(stacked, 2) == pytest.approx(0.5, rel=SPECTRAL_RTOL)
    assert P.shape == M.shape


def test_spectral_projection_scalar_case_is_a_clip():
    # nu = nx*H = 1: the spectral and the induced inf-norm balls coincide
    for v in (-3.0, 0.2, 5.0):
        np.testing.assert_allclose(projections.project_spectral_ball([[v]], 1.0),
                                   project_linf_ball([[v]], 1.0))


def test_spectral_projection_bad_input():
    with pytest.raises(InputError, match="beta must be nonnegative"):
        projections.project_spectral_ball([[1.0]], -1.0)
    with pytest.raises(DimensionError, match="M must be the stacked FIR gain"):
        projections.project_spectral_ball([1.0, 2.0], 1.0)


def test_cvxpy_projection_is_thread_safe():
    # the parameterised problem is cached per shape and shared: concurrent threads must not
    # mix their data (regression, code review: the cache was documented as not thread-safe)
    from concurrent.futures import ThreadPoolExecutor

    rng = np.random.default_rng(5)
    Vs = [rng.standard_normal((3, 8)) * 4 for _ in range(16)]
    serial = [project_linf_ball(V, 1.0, method="exact") for V in Vs]
    with ThreadPoolExecutor(4) as ex:
        threaded = list(ex.map(lambda V: project_linf_ball(V, 1.0, method="cvxpy"), Vs))
    for a, b in zip(serial, threaded, strict=True):
        np.testing.assert_allclose(b, a, atol=1e-6)


# --------------------------------------------------------------------------------------------
# the registry: project_batch is the one route from a radius to a projected gain
# --------------------------------------------------------------------------------------------
@pytest.mark.parametrize("method", ["exact", "radial", "spectral"])
def test_project_batch_per_run_radius_equals_one_at_a_time(method):
    rng = np.random.default_rng(3)
    V = rng.standard_normal((6, 3, 5))
    betas = np.array([0.0, 0.3, 1.0, 2.5, np.inf, 100.0])
    out, active = projections.project_batch(V.copy(), betas, method)
    for b in range(6):
        one = projections.project(V[b], betas[b], method=method)
        np.testing.assert_allclose(out[b], one, rtol=1e-13, atol=1e-15)
        norm = projections.gain_norm(V[b:b + 1], projections.PROJECTIONS[method])[0]
        assert active[b] == (norm > betas[b])
    assert not active[4] and np.array_equal(out[4], V[4])  # inf: bit for bit unchanged


def test_spectral_ball_is_svd_clipping_by_an_independent_route():
    rng = np.random.default_rng(4)
    V = rng.standard_normal((3, 6))
    out = projections.project(V, 1.0, method="spectral")
    # the nearest point of the spectral ball: min ||X - V||_F s.t. sigma_max(X) <= 1, by cvxpy
    X = cp.Variable(V.shape)
    prob = cp.Problem(cp.Minimize(cp.sum_squares(X - V)), [cp.sigma_max(X) <= 1.0])
    prob.solve(solver=cp.CLARABEL)
    # the SDP's minimiser is accurate to ~1e-5 only; its objective to ~1e-9
    assert np.sum((out - V) ** 2) <= prob.value * (1 + OBJECTIVE_RTOL)
    np.testing.assert_allclose(out, X.value, atol=1e-4)
    assert np.linalg.norm(out, 2) <= 1.0 * (1 + 1e-12)


def test_constraint_from_certificate_reads_both_norms():
    from types import SimpleNamespace as NS

    assert projections.constraint_from_certificate(
        NS(certified=True, beta=0.5, norm="linf"), H=3) == (0.5, "linf", 3)
    # l2: ||M_LTV||_2 <= sqrt(H) sup_t ||M_t||_2, so the per-step bound is beta / sqrt(H)
    b, n, H = projections.constraint_from_certificate(NS(certified=True, beta=1.0, norm="l2"),
                                                       H=4)
    assert (b, n, H) == (0.5, "l2", 4)
    with pytest.raises(InputError, match="not certified.*delta a >= 1"):
        projections.constraint_from_certificate(NS(certified=False, beta=0.0,
                                                   reason="delta a >= 1", norm="linf"))
    with pytest.raises(InputError, match="pass H"):
        projections.constraint_from_certificate(NS(certified=True, beta=1.0, norm="l2"))
    with pytest.raises(InputError, match="'certified' flag"):
        projections.constraint_from_certificate(NS(beta=1.0, norm="linf"))


def test_project_refuses_unknown_method():
    with pytest.raises(InputError, match="method"):
        projections.project([[1.0]], 1.0, method="nearest")


# --------------------------------------------------------------------------------------------
# the cvxpy projection checks what the solver returns


@pytest.mark.parametrize("bad", [np.nan, 3e12, -3.0])
def test_cvxpy_projection_outside_the_ball_is_a_solver_error(bad, monkeypatch):
    # a point the solver calls optimal but that is not finite or not in the ball would let a
    # controller with projection="cvxpy" run gains its beta certificate does not cover
    from robust_oco_cert import OCOController

    real = cp.Problem.solve

    def broken(self, *args, **kwargs):
        real(self, *args, **kwargs)
        for v in self.variables():
            v.save_value(np.full(v.shape, bad))

    monkeypatch.setattr(cp.Problem, "solve", broken)
    V = np.array([[3.0, -1.0, 0.5], [0.2, 0.1, -0.1]])
    with pytest.raises(SolverError, match="not in it"):
        project_linf_ball(V, 1.0, method="cvxpy")
    ctrl = OCOController((np.diag([0.5, 0.5, 0.5]), np.eye(3)[:, :2]), np.zeros((2, 3)), H=1,
                         eta=1e-3, Q=np.eye(3), R=np.eye(2), beta=1.0, projection="cvxpy")
    with pytest.raises(SolverError):
        ctrl.project(V)


@pytest.mark.parametrize("mode", ["raise", "infeasible", "solver_error", "none", "inaccurate"])
def test_cvxpy_projection_under_a_failing_solver_is_feasible_or_our_error(
        mode, monkeypatch, injectable_cvxpy_status):
    real = cp.Problem.solve

    def solve(self, *args, **kwargs):
        if mode == "raise":
            raise cp.error.SolverError("injected solver crash")
        if mode in ("infeasible", "solver_error"):
            self.injected_status = cp.INFEASIBLE if mode == "infeasible" else cp.SOLVER_ERROR
            return None
        result = real(self, *args, **kwargs)
        for v in self.variables():
            v.save_value(None if mode == "none" else v.value * 1.5)
        if mode == "inaccurate":
            self.injected_status = cp.OPTIMAL_INACCURATE
        return result

    monkeypatch.setattr(cp.Problem, "solve", solve)
    V = np.array([[3.0, -1.0, 0.5], [0.2, 0.1, -0.1]])
    try:
        M = project_linf_ball(V, 1.0, method="cvxpy")
    except SolverError:
        return
    assert np.all(np.isfinite(M)) and induced_inf_norm(M) <= 1.0 + 1e-9
