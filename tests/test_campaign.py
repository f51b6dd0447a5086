"""Tests of robust_oco_cert.selfcheck: the soundness campaign, its oracle and its executors.

The campaign is only worth something if its checks can fail; the "mutation" tests below break
the code under test on purpose (a norm bound that is too low, a verify() that accepts anything,
a gain bound far above the certified one) and check that the campaign notices.
"""

from __future__ import annotations

import dataclasses
import importlib
import math
from concurrent.futures import ProcessPoolExecutor, ThreadPoolExecutor
from fractions import Fraction

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from robust_oco_cert import InputError, build_lft, certify, lai_seiler, max_beta
from robust_oco_cert.exceptions import CertificateFormatError
from robust_oco_cert.selfcheck import (
    CATEGORIES,
    CampaignOptions,
    CampaignReport,
    CaseSpec,
    closed_loop_runs,
    generate_case,
    run_campaign,
    run_case,
    structured_truth_bracket,
    theorem2_beta,
    truth_bracket,
)
from robust_oco_cert.selfcheck import campaign as cp
from robust_oco_cert.selfcheck.truth import ball_vertices, brute_force_rate, definition_step
from robust_oco_cert.systems import DiscreteSystem

#: Closed-form reference vs the longdouble truth bracket (its width is ~1e-12 relative).
TRUTH_RTOL = 1e-11
#: theorem2_beta vs the the Perron closed form of Theorem 2 closed form for SISO blocks.
BETA_RTOL = 1e-12
#: A small campaign for the normal suite (seconds).
FAST = CampaignOptions(T=60)


def _zero_delta(nu: int) -> DiscreteSystem:
    return DiscreteSystem(np.zeros((0, 0)), np.zeros((0, nu)), np.zeros((nu, 0)),
                          np.zeros((nu, nu)))


# ---------------------------------------------------------------------------------------------
# the independent oracle
# ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize("a, b, c", [(0.9, 0.1, 1.0), (-0.95, 0.3, -2.0), (0.5, 1.0, 1.0),
                                     (0.999, 1e-3, 1.0)])
def test_truth_bracket_first_order_closed_form(a, b, c):
    # source: closed form |cb| / (1 - |a|) (geometric series), exact from the float entries
    exact = float(abs(Fraction(c) * Fraction(b)) / (1 - abs(Fraction(a))))
    tb = truth_bracket(DiscreteSystem([[a]], [[b]], [[c]], [[0.0]]))
    assert tb.decided
    assert tb.lo[0, 0] <= exact <= tb.hi[0, 0]
    assert tb.hi[0, 0] - tb.lo[0, 0] <= TRUTH_RTOL * exact


def test_truth_bracket_mimo_delay_is_exact():
    # source: definition -- K z^-2 has the single Markov parameter h[2] = K, N = |K|
    K = np.array([[1.0, -2.0, 0.5], [0.25, 3.0, -1.0]])
    A = np.block([[np.zeros((3, 3)), np.zeros((3, 3))], [np.eye(3), np.zeros((3, 3))]])
    B = np.vstack([np.eye(3), np.zeros((3, 3))])
    C = np.hstack([np.zeros((2, 3)), K])
    tb = truth_bracket(DiscreteSystem(A, B, C, np.zeros((2, 3))))
    assert np.all(tb.lo <= np.abs(K)) and np.all(np.abs(K) <= tb.hi)


def test_truth_bracket_undecided_when_horizon_too_short():
    tb = truth_bracket(DiscreteSystem([[0.9999]], [[1.0]], [[1.0]], [[0.0]]), max_horizon=1000)
    assert not tb.decided and np.all(np.isinf(tb.hi))


def test_structured_truth_agrees_with_the_full_truth():
    # two oracles on the same P11: the longdouble sum over all 2 nx states of P11, and the
    # nx-state p <- q block with the exact one-step-estimator structure for the rest
    from robust_oco_cert import flexible_structure

    fs = flexible_structure(2, n_inputs=2, zeta=(0.05, 0.1), omega=(1.0, 3.0), dt=0.1,
                            input_weight=0.1)
    lft = build_lft((fs.A, fs.B), fs.K)
    full, fast = truth_bracket(lft.P11), structured_truth_bracket(lft)
    assert full.decided and fast.decided
    assert np.all(fast.lo <= full.hi) and np.all(full.lo <= fast.hi)
    np.testing.assert_allclose(fast.hi, full.hi, rtol=TRUTH_RTOL, atol=TRUTH_RTOL * full.hi.max())
    nu = lft.nu
    np.testing.assert_array_equal(fast.lo[nu:, :nu], np.abs(fs.B))  # w_hat <- q = B z^-1
    assert not fast.hi[nu:, nu:].any()  # w_hat <- u_oco = 0


def test_structured_truth_undecided_off_pattern_or_over_budget():
    ex = lai_seiler()
    assert structured_truth_bracket(ex.lft()).decided
    slow = build_lft(([[0.99999]], [[1.0]]), [[1e-6]])  # rho(A - B K) = 0.99998: 2e6 steps
    assert not structured_truth_bracket(slow, max_work=1e5).decided
    est = cp.generate_case(cp.case_spec("custom_estimator", 0, seed=0))
    lft = build_lft((est.A, est.B), est.K, estimator=est.estimator)
    tb = structured_truth_bracket(lft)
    assert not tb.decided and np.all(np.isinf(tb.hi))


def test_field_case_is_a_deterministic_stabilised_flexible_structure():
    spec = cp.case_spec("field", 1, seed=0)  # a 50-state structure
    c1, c2 = generate_case(spec), generate_case(spec)
    assert c1.A.shape == (50, 50) and np.array_equal(c1.A, c2.A) and np.array_equal(c1.K, c2.K)
    assert c1.description.startswith("flexible structure nx=50")
    assert build_lft((c1.A, c1.B), c1.K).spectral_radius < 1


@pytest.mark.slow
def test_field_case_runs_clean():
    # minutes: the norm bounds of a 100-state P11 at default settings, then the truth
    r = run_case(cp.case_spec("field", 1, seed=0), CampaignOptions(closed_loop=False))
    assert r.outcome in ("checked", "declined") and r.violations == 0, r.findings


@pytest.mark.parametrize("delta", [0.0, 0.3, 1.0, 2.0])
def test_theorem2_beta_matches_spec_closed_form(delta):
    # source: the Perron closed form of Theorem 2, SISO blocks: beta* = (1 - delta a)/(e (1 -
    # delta a) + delta b c)
    # for N = [[a, b], [c, e]] (with eps = 0 the Perron formula is exact)
    a, b, c, e = 0.2, 0.7, 0.4, 0.3
    N = np.array([[a, b], [c, e]])
    expected = (1 - delta * a) / (e * (1 - delta * a) + delta * b * c)
    assert math.isclose(theorem2_beta(N, 1, delta, 0.0), expected, rel_tol=BETA_RTOL)


def test_theorem2_beta_matches_grid_search_mimo():
    # independent check by brute force: largest beta over a fine log grid of scales s
    rng = np.random.default_rng(3)
    nu, nx = 2, 3
    for _ in range(20):
        N = rng.uniform(0, 1, (nu + nx, 2 * nu)) * (rng.random((nu + nx, 2 * nu)) < 0.8)
        delta = float(rng.uniform(0, 0.8) / max(N[:nu, :nu].sum(axis=1).max(), 1e-3))
        got = theorem2_beta(N, nu, delta, 1e-9)
        a, b = N[:, :nu].sum(axis=1), N[:, nu:].sum(axis=1)
        s = np.geomspace(1e-6, 1e6, 20001)[:, None]
        one = 1 - 1e-9
        with np.errstate(divide="ignore", invalid="ignore"):
            r1 = np.where(b[:nu] > 0, s * (one - delta * a[:nu]) / b[:nu], np.inf)
            r2 = np.where(b[nu:] > 0, (one - delta * a[nu:] * s) / b[nu:],
                          np.where(delta * a[nu:] * s <= one, np.inf, -np.inf))
        best = float(np.minimum(r1.min(axis=1), r2.min(axis=1)).max())
        if math.isinf(got):
            assert best > 1e5
        else:
            assert best <= got * (1 + 1e-9)
            assert best >= got * (1 - 2e-3)  # grid resolution


def test_theorem2_beta_agrees_with_max_beta_on_lai_seiler():
    lft = lai_seiler().lft()
    res = max_beta(lft, 1.0)
    own = theorem2_beta(res.norm_bound.entrywise_upper, 1, 1.0, 1e-9)
    assert math.isclose(res.beta, own, rel_tol=1e-9)


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), nu=st.integers(1, 3), nx=st.integers(1, 4),
       delta=st.floats(0.0, 2.0), bump=st.floats(0.0, 1.0))
def test_theorem2_beta_is_monotone(seed, nu, nx, delta, bump):
    # law: a larger N (entrywise) or a larger delta never certifies a larger beta
    rng = np.random.default_rng(seed)
    N = rng.uniform(0, 1, (nu + nx, 2 * nu)) * (rng.random((nu + nx, 2 * nu)) < 0.7)
    E = bump * rng.uniform(0, 1, N.shape)
    b, b_more = theorem2_beta(N, nu, delta, 1e-9), theorem2_beta(N + E, nu, delta, 1e-9)
    b_delta = theorem2_beta(N, nu, delta + bump, 1e-9)
    for other in (b_more, b_delta):
        if math.isnan(b):  # nothing certifiable for N: nothing for a larger N or delta either
            assert math.isnan(other)
        elif not math.isnan(other):
            assert other <= b * (1 + 1e-12)


@settings(max_examples=12, deadline=None)
@given(category=st.sampled_from(CATEGORIES), seed=st.integers(0, 2**32 - 1))
def test_property_every_random_case_is_clean(category, seed):
    r = run_case(CaseSpec(category, 0, seed), CampaignOptions(closed_loop=False))
    assert r.violations == 0, r.findings


# ---------------------------------------------------------------------------------------------
# generators and the physical loop
# ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize("category", CATEGORIES)
def test_generated_cases_are_deterministic_and_stabilised(category):
    spec = cp.case_spec(category, 4, seed=11)
    c1, c2 = generate_case(spec), generate_case(spec)
    assert np.array_equal(c1.A, c2.A) and np.array_equal(c1.B, c2.B)
    lft = build_lft((c1.A, c1.B), c1.K, estimator=c1.estimator)  # raises if not stabilising
    assert lft.spectral_radius < 1


def test_physical_loop_matches_frozen_gain_impulse_response():
    # with a constant gain M, Delta = 0 and the one-step estimator, w_hat_t = B d_{t-1}
    # exactly (the setting of the paper), whatever M is: the loop simulator must reproduce it
    A, B, K = np.array([[0.9]]), np.array([[0.1]]), np.array([[0.15]])
    Ks = DiscreteSystem(np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0)), K)
    out = closed_loop_runs(A, B, Ks, None, betas=np.array([2.0]), deltas=[_zero_delta(1)],
                           adversaries=["bang_bang"], H=1, T=200, rng=np.random.default_rng(0))
    assert out["peak_w"][0] <= 0.1 * out["peak_d"][0] * (1 + 1e-12)


def test_closed_loop_detects_a_destabilising_gain():
    # mutation check: far above the certified beta the greedy gains make the loop diverge, so
    # "no divergence" at the certified beta is a result, not a property of the harness
    ex = lai_seiler()
    lft = ex.lft()
    delta = 1.0
    beta = max_beta(lft, delta).beta_upper * 50
    Ks = DiscreteSystem(np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0)), np.atleast_2d(ex.K))
    Delta = DiscreteSystem(np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0)), [[delta]])
    out = closed_loop_runs(np.atleast_2d(ex.A), np.atleast_2d(ex.B), Ks, None,
                           betas=np.array([beta]), deltas=[Delta], adversaries=["greedy"], H=1,
                           T=300, rng=np.random.default_rng(0))
    cert = certify(lft, delta, max_beta(lft, delta).beta)
    assert out["peak_w"][0] > 1e6 * max(cert.N_upper.max(), 1.0)


@pytest.mark.parametrize("kind", cp.DELTA_KINDS)
def test_random_delta_respects_the_bound(kind):
    rng = np.random.default_rng(5)
    for nu in (1, 2, 3):
        D = cp.random_delta(rng, kind, nu, 0.7)
        tb = truth_bracket(D)
        assert tb.lo.sum(axis=1).max() <= 0.7


# ---------------------------------------------------------------------------------------------
# cases and campaigns
# ---------------------------------------------------------------------------------------------


def test_small_campaign_every_category_is_clean():
    rep = run_campaign(1, seed=2024, options=FAST)
    s = rep.summary()
    assert rep.ok, rep.findings
    assert set(s) == set(CATEGORIES) | {"total"}
    assert s["total"]["cases"] == len(CATEGORIES)
    assert s["total"]["norm_entries"] > 0
    assert "violations: 0" in rep.table()
    d = rep.to_dict()
    assert d["violations"] == 0 and len(d["results"]) == len(CATEGORIES)


def test_run_case_is_reproducible_from_its_spec():
    spec = cp.case_spec("mimo", 0, seed=5)
    r1, r2 = run_case(spec, FAST), run_case(spec, FAST)
    strip = {"seconds"}
    d1 = {k: v for k, v in r1.to_dict().items() if k not in strip}
    d2 = {k: v for k, v in r2.to_dict().items() if k not in strip}
    assert d1 == d2


def test_thread_pool_gives_the_serial_results():
    opts = CampaignOptions(closed_loop=False)
    serial = run_campaign(1, categories=("siso", "mimo"), seed=9, options=opts)
    with ThreadPoolExecutor(2) as ex:
        pooled = run_campaign(1, categories=("siso", "mimo"), seed=9, options=opts, executor=ex)
    for a, b in zip(serial.results, pooled.results, strict=True):
        assert a.spec == b.spec and a.beta == b.beta and a.norm_entries == b.norm_entries
    assert pooled.executor == "ThreadPoolExecutor"


def test_process_pool_campaign():
    with ProcessPoolExecutor(2) as ex:
        rep = run_campaign({"siso": 2, "custom_estimator": 2}, seed=3, options=FAST, executor=ex)
    assert rep.ok, rep.findings
    assert rep.summary()["total"]["cases"] == 4
    assert rep.executor == "ProcessPoolExecutor"


def test_dask_cluster_campaign():
    # optional extra [dask]: a local cluster of worker *processes*, so cases and results are
    # pickled to and from the workers as on a real cluster; the results equal the serial ones
    distributed = pytest.importorskip("distributed")
    cats = ("siso", "custom_estimator")
    serial = run_campaign(1, categories=cats, seed=1, options=FAST)
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster, \
            distributed.Client(cluster) as client:
        rep = run_campaign(1, categories=cats, seed=1, options=FAST,
                           executor=client.get_executor())
    assert rep.ok
    untimed = [dataclasses.replace(r, seconds=0.0).to_dict() for r in rep.results]  # nan-safe
    assert untimed == [dataclasses.replace(r, seconds=0.0).to_dict() for r in serial.results]


def test_declines_are_counted_not_violations():
    # a horizon far too short for a lightly damped loop: HorizonError -> "declined"
    opts = CampaignOptions(max_horizon=64, rtol_lightly_damped=1e-9)
    r = run_case(cp.case_spec("lightly_damped", 0, seed=1), opts)
    assert r.outcome == "declined" and "HorizonError" in r.detail
    assert r.violations == 0


@pytest.mark.parametrize("cases, kwargs, match", [
    ({"nope": 1}, {}, "unknown category"),
    (-1, {}, "must be >= 0"),
    (1.5, {}, "cases must be an int"),
    (1, {"executor": object()}, "concurrent.futures.Executor"),
])
def test_run_campaign_rejects_bad_arguments(cases, kwargs, match):
    with pytest.raises(InputError, match=match):
        run_campaign(cases, **kwargs)


# ---------------------------------------------------------------------------------------------
# mutation checks: the campaign notices broken code
# ---------------------------------------------------------------------------------------------


def test_campaign_catches_a_norm_bound_that_is_too_low(monkeypatch):
    real = cp.linf_induced_norm

    def too_low(sys, **kw):
        nb = real(sys, **kw)
        return dataclasses.replace(nb, entrywise_upper=nb.entrywise_upper * (1 - 1e-6),
                                   upper=nb.upper * (1 - 1e-6))

    monkeypatch.setattr(cp, "linf_induced_norm", too_low)
    r = run_case(cp.case_spec("siso", 1, seed=0), CampaignOptions(closed_loop=False))
    assert r.norm_violations > 0 and r.violations > 0


def test_campaign_catches_a_verify_that_accepts_everything(monkeypatch):
    certify_mod = importlib.import_module("robust_oco_cert.certificate")

    monkeypatch.setattr(certify_mod.Certificate, "verify",
                        lambda self, **kw: certify_mod.Verification(True, 0.0, ""))
    rep = run_campaign(3, categories=("siso",), seed=0, options=CampaignOptions(closed_loop=False))
    assert sum(r.tamper_accepted for r in rep.results) > 0


def test_campaign_catches_an_unsound_beta(monkeypatch):
    # certificates computed from N_lower instead of N_upper are not proofs: the truth checks
    # (and the closed-loop bound) must object on some case
    real = cp.max_beta

    def optimistic(lft, delta, *, norm_bound=None, **kw):
        nb = dataclasses.replace(norm_bound, entrywise_upper=norm_bound.entrywise_lower * 0.9)
        return real(lft, delta, norm_bound=nb, **kw)

    monkeypatch.setattr(cp, "max_beta", optimistic)
    rep = run_campaign(4, categories=("siso", "mimo"), seed=0,
                       options=CampaignOptions(closed_loop=False))
    assert sum(r.certificate_violations for r in rep.results) > 0


def test_campaign_catches_an_optimistic_known_delta_beta(monkeypatch):
    real = cp.known_delta_beta

    def optimistic(lft, Delta, **kw):
        kd = real(lft, Delta, **kw)
        return dataclasses.replace(kd, beta=kd.beta * 3, beta_upper=kd.beta_upper * 3)

    monkeypatch.setattr(cp, "known_delta_beta", optimistic)
    rep = run_campaign(3, categories=("siso",), seed=4, options=FAST)
    assert sum(r.certificate_violations + r.divergences for r in rep.results) > 0


# ---------------------------------------------------------------------------------------------
# the large campaign
# ---------------------------------------------------------------------------------------------


@pytest.mark.slow
def test_large_campaign_is_clean():
    with ProcessPoolExecutor(2) as ex:
        rep = run_campaign(40, seed=7, executor=ex)
    assert rep.ok, rep.findings
    s = rep.summary()["total"]
    assert s["cl_runs"] > 5_000 and s["divergences"] == 0
    assert s["declined"] <= 0.1 * s["cases"]


def test_case_spec_is_picklable_and_result_json_ready():
    import json
    import pickle

    spec = CaseSpec("siso", 0, 123)
    assert pickle.loads(pickle.dumps(spec)) == spec
    r = run_case(cp.case_spec("siso", 0, seed=0), CampaignOptions(closed_loop=False))
    json.dumps(r.to_dict())


def test_report_json_round_trip_and_replot(tmp_path):
    import json

    rep = run_campaign(1, categories=("siso", "lightly_damped"), seed=3, options=FAST)
    back = CampaignReport.from_dict(json.loads(json.dumps(rep.to_dict())))
    assert back.table() == rep.table() and back.summary() == rep.summary()
    assert [r.spec for r in back.results] == [r.spec for r in rep.results]
    with pytest.raises(CertificateFormatError, match="campaign"):
        CampaignReport.from_dict({"results": [{"spec": {"category": "siso"}}]})
    path = tmp_path / "rep.json"
    path.write_text(json.dumps(rep.to_dict()))
    import importlib.util
    import pathlib


    script = pathlib.Path(__file__).parents[1] / "benchmarks" / "soundness_campaign.py"
    spec = importlib.util.spec_from_file_location("soundness_campaign", script)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    png = tmp_path / "c.png"
    assert mod.main(["--replot", str(path), "--figure", str(png)]) == 0
    assert png.stat().st_size > 10_000
    md = rep.table(markdown=True)
    assert md.startswith("| category | cases |") and "| **total** | **2** |" in md


# ---------------------------------------------------------------------------------------------
# the jsr category: the exact boundary against a brute-force search from the definitions
# ---------------------------------------------------------------------------------------------


def test_definition_loop_has_the_spectrum_of_the_switched_loop():
    # two independent models of the same loop: same eigenvalues for every vertex gain
    from robust_oco_cert.boundary import switched_loop

    for i in range(4):
        c = generate_case(cp.case_spec("jsr", i, seed=3))
        sl = switched_loop((c.A, c.B), c.K, c.uncertainty, H=c.H, estimator=c.estimator)
        for M in sl.vertex_gains(0.7):
            mine = definition_step(c.A, c.B, c.K, c.estimator, c.uncertainty, c.H, M)
            np.testing.assert_allclose(np.sort_complex(np.linalg.eigvals(mine)),
                                       np.sort_complex(np.linalg.eigvals(sl.matrix(M))),
                                       atol=1e-9)


def test_brute_force_finds_the_golden_ratio():
    # source: JSR{[[1,1],[0,1]], [[1,0],[1,1]]} = golden ratio, attained by the product of both
    rate, seq = brute_force_rate([np.array([[1.0, 1.0], [0.0, 1.0]]),
                                  np.array([[1.0, 0.0], [1.0, 1.0]])])
    assert rate == pytest.approx((1 + 5**0.5) / 2, rel=1e-12) and sorted(seq) == [0, 1]
    assert len(ball_vertices(2, 3, 1.0)) == 36


def test_jsr_category_fast():
    rep = run_campaign(2, categories=("jsr",), seed=0)
    s = rep.summary()["jsr"]
    assert rep.ok, rep.findings
    assert s["checked"] == 2 and s["tampers"] == 2 and 0 < s["worst_bound_ratio"] <= 1.0


def test_jsr_category_catches_an_overstated_boundary(monkeypatch):
    # mutation check: a certified end raised to 1.5 x the witness must be found false
    from robust_oco_cert import boundary

    real = boundary.stability_boundary

    def overstated(*args, **kwargs):
        b = real(*args, **kwargs)
        return dataclasses.replace(b, beta=1.5 * b.beta_upper)

    monkeypatch.setattr(boundary, "stability_boundary", overstated)
    r = run_case(cp.case_spec("jsr", 0, seed=0))
    assert r.certificate_violations >= 1 and r.verify_failures == 1


@pytest.mark.slow
def test_jsr_category_200_loops():
    with ProcessPoolExecutor(2) as ex:
        rep = run_campaign(200, categories=("jsr",), seed=0, executor=ex)
    assert rep.ok, rep.findings
    assert rep.summary()["jsr"]["declined"] <= 10
