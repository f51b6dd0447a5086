"""Tests of robust_oco_cert.validate: adversarial gain sequences against beta certificates."""

from __future__ import annotations

import json
import math

import control
import numpy as np
import pytest

from robust_oco_cert import DimensionError, InputError
from robust_oco_cert.adversaries import augment_loop, make_families
from robust_oco_cert.examples import lai_seiler
from robust_oco_cert.lft import build_lft, closed_loop_with_delta
from robust_oco_cert.systems import DiscreteSystem, spectral_radius
from robust_oco_cert.validate import (
    FAMILIES,
    CertificateValidation,
    validate_certificate,
)

#: Row l1 norms of every simulated gain may exceed beta by rounding only.
ADMISSIBLE_RTOL = 1e-12
#: Growth-rate estimate of a constant gain vs log of the spectral radius (slope of log|z_t|
#: over the second half of T = 3000 steps; oscillation of complex modes gives O(1/T)).
CONSTANT_RATE_ATOL = 2e-4
#: Exact periodic rate recomputed independently (products of a few 4x4 matrices).
PERIODIC_RATE_RTOL = 1e-9

# Known-Delta beta of the paper's example, realization "output": 1/||T||_{inf->inf} with
# ||T|| = 0.84825776378 (robust_oco_cert.norms, certified bracket of width < 1e-10).
BETA_KNOWN_OUTPUT = 1.17888694061

# Proven stable for every admissible sequence: below the certified end of the exact boundary
# (robust_oco_cert.boundary.stability_boundary, a verified invariant polytope at 1.8235513 and
# 0.5528297; docs/boundary.md).
CERTIFIED_BOUNDARY = {"output": 1.7575, "scaled": 0.5291}

FAST = {"T": 800, "n_random": 6, "n_periodic": 4, "max_products": 1024}


def paper(realization: str = "output"):
    ex = lai_seiler(realization)
    return ex.A, ex.B, ex.K, ex.Delta


def mimo_problem(seed: int = 0):
    """A 3-state, 2-input plant with a stable 2-state 2x2 uncertainty (as in test_simulate)."""
    rng = np.random.default_rng(seed)
    Acl = rng.standard_normal((3, 3))
    Acl *= 0.7 / spectral_radius(Acl)
    B = rng.standard_normal((3, 2))
    K = 0.2 * rng.standard_normal((2, 3))
    Ad = rng.standard_normal((2, 2))
    Ad *= 0.5 / spectral_radius(Ad)
    Delta = DiscreteSystem(Ad, 0.2 * rng.standard_normal((2, 2)), 0.2 * rng.standard_normal((2, 2)),
                           0.1 * rng.standard_normal((2, 2)))
    return Acl + B @ K, B, K, Delta


def independent_rate(gains: np.ndarray, realization: str = "output") -> float:
    """log rho(prod (A_T + m_t B_T C_T)) / p from the loop's u_oco -> w_hat map (H = 1)."""
    T = lai_seiler(realization).true_loop().T
    P, log_scale = np.eye(T.nstates), 0.0
    for m in gains[:, 0, 0]:
        P = (T.A + m * T.B @ T.C) @ P
        s = np.abs(P).max()
        P, log_scale = P / s, log_scale + math.log(s)
    return (math.log(spectral_radius(P)) + log_scale) / gains.shape[0]


def constant_gain_boundary(realization: str) -> float:
    """Smallest |m| of a constant gain u_oco = m w_hat destabilising the H = 1 loop (grid)."""
    ex = lai_seiler(realization)
    T = ex.true_loop().T
    ms = np.linspace(0.0, 5.0, 50001)
    for m in ms:
        if max(spectral_radius(T.A + s * m * T.B @ T.C) for s in (1.0, -1.0)) >= 1.0:
            return float(m)
    return math.inf


# --------------------------------------------------------------------------------------------
# below the known-Delta beta nothing may diverge (small-gain theorem)
# --------------------------------------------------------------------------------------------
def test_paper_example_well_below_beta_known_passes():
    A, B, K, D = paper("output")
    v = validate_certificate((A, B), K, beta=0.5 * BETA_KNOWN_OUTPUT, uncertainty=D,
                             search_above=False, **FAST)
    assert isinstance(v, CertificateValidation)
    assert v.passed and v.witness is None
    assert not v.runs.diverged.any()
    assert v.runs.max_growth_rate < 0
    assert v.beta_known[0] == pytest.approx(BETA_KNOWN_OUTPUT, rel=1e-9)
    assert set(v.runs.family) == {"random", "bang_bang", "periodic", "impulse", "greedy"}


@pytest.mark.parametrize("H", [1, 2])
def test_mimo_well_below_beta_known_passes(H):
    A, B, K, D = mimo_problem()
    probe = validate_certificate((A, B), K, beta=0.0, uncertainty=D, H=H, search_above=False,
                                 **FAST)
    beta = 0.5 * probe.beta_known[0]
    v = validate_certificate((A, B), K, beta=beta, uncertainty=D, H=H, search_above=False, **FAST)
    assert v.passed
    assert "vertex" in v.runs.family  # nx H > 1: vertices differ from the bang-bang gains


def test_static_delta_plants_and_nominal():
    A, B, K, _ = paper("output")
    v = validate_certificate((A, B), K, beta=0.5, delta=0.1, search_above=False, **FAST)
    assert v.plants == ("+delta", "-delta") and v.passed
    assert {p for p in v.runs.plant} == {"+delta", "-delta"}
    n = validate_certificate((A, B), K, beta=0.5, search_above=False, **FAST)
    assert n.plants == ("nominal",) and n.passed
    # with Delta = 0 and the one-step estimator T_{w <- u_oco} vanishes (SPEC 2): no bound on beta
    assert n.T_norms == (None,) and n.beta_known == (math.inf, math.inf)


# --------------------------------------------------------------------------------------------
# far above: divergence, witness, search
# --------------------------------------------------------------------------------------------
def test_far_above_diverges_with_admissible_witness():
    A, B, K, D = paper("output")
    beta = 5.0 * BETA_KNOWN_OUTPUT
    v = validate_certificate((A, B), K, beta=beta, uncertainty=D, search_above=False, **FAST)
    assert not v.passed
    w = v.witness
    assert w is not None and w.exact_rate > 0
    assert w.max_gain_norm <= beta * (1 + ADMISSIBLE_RTOL)
    # the verdict, recomputed independently: the period's product in the loop u_oco -> w_hat
    assert independent_rate(w.period_gains) == pytest.approx(w.exact_rate, rel=PERIODIC_RATE_RTOL)
    assert v.runs.by_family()[w.family]["diverged"] >= 1
    # the constant gain -beta alone destabilises the loop this far up
    const = [i for i, lab in enumerate(v.runs.label) if lab == "constant -beta/(nx H)"]
    assert v.runs.diverged[const].all()


def test_periodic_witness_rate_matches_independent_product():
    """Exact rate of a periodic witness = log rho of the product of A_T + m_t B_T C_T."""
    A, B, K, D = paper("output")
    beta = 2.5
    v = validate_certificate((A, B), K, beta=beta, uncertainty=D, families=("periodic",),
                             search_above=False, **FAST)
    w = v.witness
    assert w is not None and w.period is not None
    T = lai_seiler("output").true_loop().T  # independent: the loop's u_oco -> w_hat map
    P = np.eye(T.nstates)
    for m in w.gains[-w.period:, 0, 0]:
        assert abs(m) == pytest.approx(beta, rel=ADMISSIBLE_RTOL)
        P = (T.A + m * T.B @ T.C) @ P
    exact = math.log(spectral_radius(P)) / w.period
    assert w.exact_rate == pytest.approx(exact, rel=PERIODIC_RATE_RTOL)
    assert w.growth_rate == pytest.approx(exact, abs=CONSTANT_RATE_ATOL)


@pytest.mark.parametrize("realization", ["output", "scaled"])
def test_search_bracket_between_known_and_constant_gain_boundary(realization):
    """beta*_known <= empirical boundary <= boundary of constant gains (both admissible)."""
    A, B, K, D = paper(realization)
    v = validate_certificate((A, B), K, beta=0.0, uncertainty=D, T=2000, n_random=8)
    s = v.search
    assert s is not None and s.upper is not None and s.witness is not None
    assert v.beta_known[0] <= s.lower < s.upper
    assert s.upper >= v.beta_known[1]  # no witness below the small-gain bound
    # the constant gains are among the runs: the search stops within search_rtol of them
    assert s.upper <= constant_gain_boundary(realization) * (1 + 2 * 2e-3) + 1e-4
    assert s.upper <= s.witness.beta and s.witness.exact_rate > 0
    # the upper end is exact: the witness's period rescaled is marginal between the two ends
    # (recomputed in an independent loop model)
    up, mid = s.upper_gains, s.upper_gains * (s.marginal / s.upper)
    assert np.abs(up).sum(axis=-1).max() <= s.upper * (1 + ADMISSIBLE_RTOL)
    assert independent_rate(up, realization) > 0 >= independent_rate(mid, realization) - 1e-9
    assert s.upper - s.marginal <= 1e-12 * s.upper
    # and never below the certified end of the exact boundary
    assert s.upper >= CERTIFIED_BOUNDARY[realization]
    assert v.gap_to_beta == pytest.approx(s.upper)
    lo, hi = v.ratio_to_known
    assert 1.0 <= lo <= hi


def test_slow_transient_of_a_stable_loop_is_not_a_divergence():
    """Regression: a proven-stable loop was called diverged by a growth-rate threshold.

    Closed form: the baseline loop is a Jordan block with eigenvalue 0.999, so
    ``‖A^k‖ ~ k 0.999^k`` and the least-squares slope of ``log ‖z_t‖`` over steps 200..400 is
    about ``log 0.999 + ln 2 / 200 > 1e-3`` per step, the former divergence threshold, although
    every run decays. The verdict is the spectral radius of the period product: at ``β = 0``
    every run's product is ``A^200`` (rate exactly ``log 0.999``), and at the certified end of
    the exact boundary (verified extremal norm) nothing may diverge either.
    """
    from robust_oco_cert.boundary import stability_boundary

    A, B, K = np.array([[0.999, 1.0], [0.0, 0.999]]), np.array([[0.0], [1.0]]), np.zeros((1, 2))
    v0 = validate_certificate((A, B), K, beta=0.0, uncertainty=0.1, T=400, search_above=False)
    assert v0.passed and v0.runs.growth_rate.min() > 1e-3  # observed "growth" of every run
    np.testing.assert_allclose(v0.runs.exact_rate, math.log(0.999), rtol=1e-9)
    sb = stability_boundary((A, B), K, 0.1, n_constant=0, T=10)
    assert sb.verify()
    v = validate_certificate((A, B), K, beta=sb.beta, uncertainty=0.1, T=400, search_above=False)
    assert v.passed and v.runs.max_growth_rate > 1e-3 and v.runs.max_exact_rate < 0


def test_search_with_H_and_json():
    A, B, K, D = paper("output")
    v = validate_certificate((A, B), K, beta=1.0, uncertainty=D, H=3, T=1000, n_random=4,
                             search_rtol=2e-2)
    s = v.search
    assert s is not None and s.upper is not None
    assert v.beta_known[0] <= s.lower < s.upper
    assert s.witness is not None and s.witness.gains.shape == (1000, 1, 3)
    out = json.loads(json.dumps(v.to_dict()))
    assert out["search"]["upper"] == s.upper and out["passed"] is True
    assert "BoundarySearch" in repr(v) and "Witness" in repr(s.witness)


# --------------------------------------------------------------------------------------------
# the loop and the families
# --------------------------------------------------------------------------------------------
@pytest.mark.parametrize("H", [1, 3])
def test_constant_gain_rate_equals_independent_closed_loop(H):
    """Constant bang-bang run: growth rate = log rho of the loop closed with python-control."""
    A, B, K, D = paper("output")
    beta = 0.8
    v = validate_certificate((A, B), K, beta=beta, uncertainty=D, H=H, T=3000, n_random=2,
                             families=("bang_bang",), search_above=False)
    T = lai_seiler("output").true_loop().T
    # FIR u = sum_i (beta/H) w_{t-i}: states w_{t-1} .. w_{t-H+1}
    n = H - 1
    Af = np.eye(n, k=-1) if n else np.zeros((0, 0))
    Bf = np.eye(n, 1) if n else np.zeros((0, 1))
    Cf = np.full((1, n), beta / H)
    fir = control.ss(Af, Bf, Cf, [[beta / H]], True)
    loop = control.feedback(control.ss(T.A, T.B, T.C, T.D, True), fir, sign=+1)
    rho = max(abs(np.asarray(control.poles(loop))))
    i = v.runs.label.index("constant +beta/(nx H)")
    assert v.runs.growth_rate[i] == pytest.approx(math.log(rho), abs=CONSTANT_RATE_ATOL)


@pytest.mark.parametrize("H", [1, 2])
def test_every_family_is_admissible(H):
    """Every gain any family produces satisfies ||M_t||_{inf->inf} <= beta."""
    A, B, K, D = mimo_problem()
    loop = augment_loop("true", closed_loop_with_delta(build_lft((A, B), K), D), H)
    beta = 0.7
    rng = np.random.default_rng(3)
    fams = make_families(loop, beta, FAMILIES, 5, 4, 512, rng)
    z = rng.standard_normal((64, loop.nz))
    W = z @ loop.Cz.T
    for f in fams:
        if f.feedback:
            gains = np.stack([f.gains(t, z[: f.n], W[: f.n]) for t in range(40)])
        else:
            gains = np.concatenate([f.block(0, 70, rng), f.block(70, 70, rng)], axis=1)
        rows = np.abs(gains).sum(axis=-1)
        assert rows.max() <= beta * (1 + ADMISSIBLE_RTOL), f.name
        assert rows.max() >= beta * (1 - ADMISSIBLE_RTOL), f.name  # on the boundary


def test_reproducible_with_seed():
    A, B, K, D = paper("output")
    kw = dict(beta=1.5, uncertainty=D, search_above=False, **FAST)
    a = validate_certificate((A, B), K, seed=7, **kw)
    b = validate_certificate((A, B), K, seed=7, **kw)
    c = validate_certificate((A, B), K, seed=8, **kw)
    np.testing.assert_array_equal(a.runs.growth_rate, b.runs.growth_rate)
    rand = np.array(a.runs.family) == "random"
    assert not np.array_equal(a.runs.growth_rate[rand], c.runs.growth_rate[rand])
    g = validate_certificate((A, B), K, seed=np.random.default_rng(1), **kw)
    h = validate_certificate((A, B), K, seed=g.seed, **kw)
    np.testing.assert_array_equal(g.runs.growth_rate, h.runs.growth_rate)


# --------------------------------------------------------------------------------------------
# bad input
# --------------------------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("kwargs", "err", "match"),
    [
        ({"beta": -1.0}, InputError, "beta must be nonnegative"),
        ({"beta": math.nan}, InputError, "beta must be a real number; found NaN"),
        ({"beta": math.inf}, InputError, "beta must be finite"),
        ({"beta": 1.0, "H": 0}, InputError, "H must be an integer >= 1"),
        ({"beta": 1.0, "T": 10}, InputError, "T must be an integer >= 100"),
        ({"beta": 1.0, "families": ("nope",)}, InputError, "families must be one of"),
        ({"beta": 1.0, "families": ()}, InputError, "at least one family"),
        ({"beta": 1.0, "growth_tol": 1e-3}, TypeError, "unexpected keyword argument"),
        ({"beta": 1.0, "delta": 0.1, "uncertainty": 0.0}, InputError, "not both"),
        ({"beta": 1.0, "beta_max": 0.5}, InputError, "beta_max must exceed beta"),
        ({"beta": 1.0, "seed": -1}, InputError, "seed must be an integer >= 0"),
    ],
)
def test_bad_input_raises(kwargs, err, match):
    A, B, K, _ = paper("output")
    with pytest.raises(err, match=match):
        validate_certificate((A, B), K, **kwargs)


def test_bad_shapes_raise():
    A, B, K, D = paper("output")
    with pytest.raises(DimensionError, match="B has the wrong number of rows"):
        validate_certificate((A, np.ones((2, 1))), K, beta=1.0)
    with pytest.raises(DimensionError, match="uncertainty must be nu x nu"):
        validate_certificate((A, B), K, beta=1.0, uncertainty=np.eye(2))
    with pytest.raises(InputError, match="K is required unless plant is an Interconnection"):
        validate_certificate((A, B), beta=1.0)


def test_validate_certificate_runs_filtered_learners_in_the_true_loop():
    from robust_oco_cert.learners import LMSController, RLSController

    ex = lai_seiler("scaled")
    learners = [RLSController(ex.plant, ex.K, H=2, forgetting=0.99),
                LMSController(ex.plant, ex.K, H=2)]
    v = validate_certificate(ex.plant, ex.K, beta=0.3, uncertainty=ex.Delta, H=2, T=300,
                             search_above=False, families=("random",), controllers=learners)
    assert len(v.learner_runs) == 2 and v.passed
    for r in v.learner_runs:
        assert not r["diverged"] and r["max_gain_norm"] <= 0.3 * (1 + 1e-12)
    assert v.to_dict()["learner_runs"][0]["plant"] == "true"
    with pytest.raises(InputError, match=r"controllers\[0\] has \(nx, nu, H\) = \(1, 1, 2\)"):
        validate_certificate(ex.plant, ex.K, beta=0.3, uncertainty=ex.Delta, H=1, T=300,
                             search_above=False, families=("random",), controllers=learners)
