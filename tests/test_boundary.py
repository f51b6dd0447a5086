"""Tests of robust_oco_cert.boundary: the loop model, the bracket and its soundness."""

from __future__ import annotations

import json
import math
import re

import numpy as np
import pytest

from robust_oco_cert import lai_seiler
from robust_oco_cert.boundary import StabilityBoundary, stability_boundary, switched_loop
from robust_oco_cert.exceptions import InputError, UnstableSystemError
from robust_oco_cert.lft import Estimator
from robust_oco_cert.systems import DiscreteSystem

#: Paper example (output realization). The period-6 sign pattern (+, -, -, -, -, -) has
#: rho(product) = 1 at 1.845714, but it is not the boundary: a period-61 pattern (runs of five
#: "-" or four between "+", and "++" once per period) is marginal at 1.8235532, and the invariant
#: polytope of that pattern closes just below it. The time-domain checks below are independent.
OUTPUT_MARGINAL = 1.8235531671
OUTPUT_PERIOD6_MARGINAL = 1.845714


def simulate_definitions(A, B, K, Delta, gains, x0, H):
    """Homogeneous loop from the definitions: true plant G (I + Delta), one-step estimator.

    ``p = u + d`` (d = 0), ``q = Delta p``, ``x+ = A x + B (p + q)``,
    ``w_t = x_t - A x_{t-1} - B u_{t-1}``, ``u_t = -K x_t + sum_i M_t^[i] w_{t-i}``.
    Returns the plant states ``x_0 .. x_T``.
    """
    nx, nu = B.shape
    xd = np.zeros(Delta.nstates)
    x, x_prev, u_prev = x0.copy(), np.zeros(nx), np.zeros(nu)
    w_hist = [np.zeros(nx)] * H
    out = [x.copy()]
    for M in gains:
        w = x - A @ x_prev - B @ u_prev
        w_hist = [w] + w_hist[:-1]
        u = -K @ x + M @ np.concatenate(w_hist)
        p = u
        q = Delta.C @ xd + Delta.D @ p
        xd = Delta.A @ xd + Delta.B @ p
        x_prev, u_prev = x, u
        x = A @ x + B @ (p + q)
        out.append(x.copy())
    return np.array(out)


def mimo_case():
    rng = np.random.default_rng(11)
    A = np.array([[0.9, 0.2], [-0.1, 0.7]])
    B = np.array([[1.0, 0.0], [0.3, 1.0]])
    K = np.array([[0.3, 0.1], [0.0, 0.2]])
    Delta = DiscreteSystem(np.diag([0.5, -0.3]), 0.2 * rng.standard_normal((2, 2)),
                           0.2 * rng.standard_normal((2, 2)), 0.1 * rng.standard_normal((2, 2)))
    return A, B, K, Delta


@pytest.mark.parametrize("H", [1, 3])
@pytest.mark.parametrize("case", ["paper", "mimo"])
def test_loop_matches_time_domain(case: str, H: int) -> None:
    if case == "paper":
        ex = lai_seiler("scaled")
        A, B, K, Delta = ex.A, ex.B, ex.K, ex.Delta
    else:
        A, B, K, Delta = mimo_case()
    nx, nu = B.shape
    loop = switched_loop((A, B), K, Delta, H=H)
    assert (loop.nu, loop.nw) == (nu, nx * H)
    rng = np.random.default_rng(H)
    gains = rng.uniform(-1, 1, size=(40, nu, nx * H))
    x0 = rng.standard_normal(nx)
    ref = simulate_definitions(A, B, K, Delta, gains, x0, H)
    z = np.zeros(loop.nz)
    # P realises the one-step estimator in the states [x; zeta = x + x^e]: x^e = 0 at the start
    z[:nx] = z[nx:2 * nx] = x0
    xs = [z[:nx].copy()]
    for M in gains:
        z = loop.matrix(M) @ z
        xs.append(z[:nx].copy())
    np.testing.assert_allclose(np.array(xs), ref, rtol=1e-10, atol=1e-10)


def test_vertices() -> None:
    A, B, K, Delta = mimo_case()
    loop = switched_loop((A, B), K, Delta, H=1)
    V = loop.vertex_gains(2.0)
    assert V.shape == (16, 2, 2) and loop.n_vertices == 16
    # every vertex has one entry +-beta per row, and all are distinct
    assert np.all(np.abs(V).sum(axis=2) == 2.0) and np.all((V != 0).sum(axis=2) == 1)
    assert len({v.tobytes() for v in V}) == 16


@pytest.fixture(scope="module")
def output_boundary() -> StabilityBoundary:
    ex = lai_seiler("output")
    return stability_boundary((ex.A, ex.B), ex.K, ex.Delta)


def test_paper_output_bracket(output_boundary: StabilityBoundary) -> None:
    b = output_boundary
    assert b.certified and b.verify()
    assert b.beta < b.beta_upper and b.width <= 1e-3
    assert b.beta_upper == pytest.approx(OUTPUT_MARGINAL, rel=2e-8)  # proof margin: 1e-10 in rho
    assert b.witness_period == 61 and b.witness_rate > 1.0
    assert type(b.certificate).__name__ == "PolytopeNorm"
    signs = np.sign(b.witness_gains[:, 0, 0])
    assert int((signs > 0).sum()) == 12
    # independent check of the witness in the definitions' loop, over whole periods: it grows
    # 0.1 % above beta_upper (which is below the period-6 boundary) and decays 0.1 % below
    ex = lai_seiler("output")
    p = b.witness_period
    for beta, grows in ((b.beta_upper * 1.001, True), (b.beta_upper * 0.999, False)):
        assert beta < OUTPUT_PERIOD6_MARGINAL
        gains = np.tile(np.sign(b.witness_gains) * beta, (1000, 1, 1))
        x = simulate_definitions(ex.A, ex.B, ex.K, ex.Delta, gains, np.ones(1), 1)
        assert (abs(x[-1, 0]) > abs(x[-1 - 500 * p, 0])) == grows  # same phase of the period
    # growth shown in the result: the witness diverges in the loop at growth_beta
    assert b.growth[-1] > b.growth[len(b.growth) // 2] + 1.0
    # constant gains: an LTI M is admissible, so its boundary is not below the certified beta
    assert b.constant.beta >= b.beta and not b.constant.proven
    assert b.constant.spectral_radius >= 1.0


def test_paper_scaled_bracket_with_explicit_rtol() -> None:
    # the period-137 witness is a join of the periods 56 and 81 (docs/boundary.md); an explicit
    # rtol equal to the width the call aims at is met, not rejected for rounding
    ex = lai_seiler("scaled")
    b = stability_boundary((ex.A, ex.B), ex.K, ex.Delta, rtol=1e-5, n_constant=0)
    assert b.verify() and b.width <= 1e-5 * (1 + 1e-9)
    assert b.witness_period == 137
    assert b.beta_upper == pytest.approx(0.55283029, rel=1e-7)
    assert type(b.certificate).__name__ == "PolytopeNorm"


def test_result_interface(output_boundary: StabilityBoundary) -> None:
    b = output_boundary
    d = b.to_dict()
    assert d["norm"] == "linf" and d["constant"]["proven"] is False
    assert "StabilityBoundary(beta=" in repr(b)
    # the printed ends are rounded outwards: the certified one down, the witnessed one up
    shown = re.search(r"beta=([0-9.]+) .*beta_upper=([0-9.]+)", repr(b))
    assert shown is not None
    assert float(shown[1]) <= b.beta and float(shown[2]) >= b.beta_upper
    assert json.loads(json.dumps(d))["growth_log10"][0] == "-inf"  # x_0 = 0
    import matplotlib

    matplotlib.use("Agg")
    assert b.plot() is not None


def test_bad_inputs() -> None:
    ex = lai_seiler("output")
    with pytest.raises(InputError, match="H must be"):
        switched_loop((ex.A, ex.B), ex.K, ex.Delta, H=0)
    E = Estimator(Ae=[[0.0]], Be1=[[-0.9]], Be2=[[-0.1]], Ce=[[1.0]], De1=[[1.0]], De2=[[0.5]])
    with pytest.raises(InputError, match="feedthrough"):
        switched_loop((ex.A, ex.B), ex.K, ex.Delta, estimator=E)
    with pytest.raises(UnstableSystemError):
        switched_loop((0.9, 1.0), 0.15, lai_seiler("unit").Delta)
    with pytest.raises(InputError, match="rtol"):
        stability_boundary((ex.A, ex.B), ex.K, ex.Delta, rtol=-1.0)
    with pytest.raises(InputError, match=r"lift = 5 gives 16\^5 products"):
        stability_boundary((ex.A, ex.B), ex.K, ex.Delta, H=8, lift=5)  # 16 vertex gains


# soundness against an independent brute-force search: the jsr category of the campaign
# (tests/test_campaign.py, robust_oco_cert.selfcheck)


def test_no_witness_below_beta_max_is_said_and_serialises() -> None:
    ex = lai_seiler("output")  # the boundary is at 1.8236: nothing diverges up to beta_max = 1
    b = stability_boundary((ex.A, ex.B), ex.K, ex.Delta, beta_max=1.0, lift=1, n_constant=0)
    assert b.witness == () and math.isnan(b.beta_upper) and b.width == math.inf
    assert 0.99 < b.beta < 1.0 and b.verify()
    assert "no witness found up to beta_max = 1" in b.reason
    assert "beta_upper=nan (no witness found)" in repr(b)
    d = json.loads(json.dumps(b.to_dict(), allow_nan=False))
    assert d["beta_upper"] is None and d["width"] == "inf"


def test_a_looser_rtol_does_not_loosen_a_closing_polytope() -> None:
    # rtol bounds the width: the polytope at the default aim closes at the same cost
    ex = lai_seiler("output")
    ref = stability_boundary((ex.A, ex.B), ex.K, ex.Delta, lift=1, n_constant=0)
    for rtol in (1e-3, 10.0):
        b = stability_boundary((ex.A, ex.B), ex.K, ex.Delta, lift=1, n_constant=0, rtol=rtol)
        assert b.beta == ref.beta and b.beta_upper == ref.beta_upper and b.width < 1e-5


def test_a_loop_beyond_the_state_limit_is_refused_early():
    from robust_oco_cert import flexible_structure
    from robust_oco_cert.boundary import MAX_LOOP_STATES

    fs = flexible_structure(9, n_inputs=1, seed=1)  # 18 plant states, 36 in the loop
    with pytest.raises(InputError, match=f"has 36 states; stability_boundary handles at most "
                                         f"{MAX_LOOP_STATES}"):
        stability_boundary(fs.plant, fs.K, 0.05)
