"""Tests of robust_oco_cert.joint_spectral_radius: reference values, invariances, certificates."""

from __future__ import annotations

import dataclasses
import itertools
import math

import numpy as np
import pytest

from robust_oco_cert.exceptions import DimensionError, InputError
from robust_oco_cert.joint_spectral_radius import (
    JSRBracket,
    QuadraticNorm,
    jsr,
    polytope_norm,
    product,
    product_rate,
    quadratic_norm,
)

#: Golden ratio: JSR{[[1,1],[0,1]], [[1,0],[1,1]]} (Jungers 2009, Section 2.4; attained by the
#: product of the two matrices, whose spectral radius is phi^2).
GOLDEN = (1 + math.sqrt(5)) / 2
GOLDEN_PAIR = np.array([[[1.0, 1.0], [0.0, 1.0]], [[1.0, 0.0], [1.0, 1.0]]])
#: Relative tolerance of the quadratic certificates (bisection width 1e-6 plus margins).
QUAD_RTOL = 1e-5


def brute_force_lower(A: np.ndarray, k_max: int) -> float:
    """Largest ``rho(Pi)^(1/k)`` over every product of length ``<= k_max`` (independent)."""
    best = 0.0
    for k in range(1, k_max + 1):
        for seq in itertools.product(range(len(A)), repeat=k):
            P = np.eye(A.shape[1])
            for s in seq:
                P = A[s] @ P
            best = max(best, float(np.abs(np.linalg.eigvals(P)).max()) ** (1.0 / k))
    return best


def test_golden_ratio_exact() -> None:
    r = jsr(GOLDEN_PAIR)
    assert r.method == "polytope" and r.exact
    assert r.lower == pytest.approx(GOLDEN, rel=1e-12)
    assert GOLDEN <= r.upper <= GOLDEN * (1 + 1e-9)
    assert sorted(r.witness) == [0, 1]
    assert r.verify()


def test_golden_ratio_quadratic() -> None:
    r = jsr(GOLDEN_PAIR, method="quadratic")
    assert r.method == "quadratic" and not r.exact
    assert GOLDEN * (1 - 1e-12) <= r.upper <= GOLDEN * (1 + QUAD_RTOL)
    assert r.verify()


def test_single_matrix_is_spectral_radius() -> None:
    A = np.array([[0.5, 10.0], [0.0, -0.4]])  # strongly non-normal: ||A||_2 >> rho
    r = jsr([A])
    assert r.lower == pytest.approx(0.5, rel=1e-12)
    assert 0.5 <= r.upper <= 0.5 * (1 + QUAD_RTOL)
    assert r.verify()


def test_triangular_family() -> None:
    # upper triangular: the JSR is the largest diagonal entry in modulus
    A = np.array([[[0.6, 1.0], [0.0, 0.3]], [[0.2, -1.0], [0.0, -0.5]]])
    r = jsr(A)
    assert r.lower == pytest.approx(0.6, rel=1e-12)
    assert 0.6 <= r.upper <= 0.6 * (1 + QUAD_RTOL)


def test_commuting_family() -> None:
    rng = np.random.default_rng(3)
    S = rng.standard_normal((3, 3))
    Si = np.linalg.inv(S)
    D = [np.diag([0.9, -0.3, 0.5]), np.diag([0.2, 0.95, -0.1])]
    A = np.array([S @ d @ Si for d in D])
    r = jsr(A)
    assert r.lower == pytest.approx(0.95, rel=1e-9)
    assert 0.95 * (1 - 1e-9) <= r.upper <= 0.95 * (1 + QUAD_RTOL)


@pytest.mark.parametrize("c", [3.0, -0.25])
def test_scale_invariance(c: float) -> None:
    r1, r2 = jsr(GOLDEN_PAIR), jsr(c * GOLDEN_PAIR)
    assert r2.lower == pytest.approx(abs(c) * r1.lower, rel=1e-12)
    assert r2.upper == pytest.approx(abs(c) * r1.upper, rel=1e-9)


def test_similarity_invariance() -> None:
    rng = np.random.default_rng(7)
    A = rng.standard_normal((2, 2, 2)) / 2
    T = rng.standard_normal((2, 2)) + 3 * np.eye(2)
    B = np.einsum("ij,ajk,kl->ail", T, A, np.linalg.inv(T))
    ra, rb = jsr(A), jsr(B)
    # both brackets contain the same JSR
    assert max(ra.lower, rb.lower) <= min(ra.upper, rb.upper) * (1 + 1e-12)
    assert rb.lower == pytest.approx(ra.lower, rel=1e-9)


@pytest.mark.parametrize("seed", range(6))
def test_bracket_contains_brute_force(seed: int) -> None:
    rng = np.random.default_rng(seed)
    A = rng.standard_normal((2, 3, 3))
    r = jsr(A)
    lo = brute_force_lower(A, 8)
    assert r.lower >= lo * (1 - 1e-12)  # the search is at least as good as length 8
    assert r.upper >= lo                # a sound upper bound is never below a witness
    assert r.verify()


def test_verify_rejects_tampering() -> None:
    r = jsr(GOLDEN_PAIR)
    assert not dataclasses.replace(r, upper=1.6).verify()
    assert not dataclasses.replace(r, lower=1.7).verify()


def test_quadratic_certificate_is_checked_not_trusted() -> None:
    # a P that does not contract the matrices: the bound is computed, not the claimed gamma
    A = np.array([[[0.0, 2.0], [0.0, 0.0]]])
    bad = QuadraticNorm(P=np.eye(2), length=1, gamma=0.1)
    assert bad.bound(A) >= 2.0
    q = quadratic_norm(A, 0.5)
    assert q is not None and q.bound(A) <= 0.5 * (1 + 1e-6)


def test_polytope_norm_and_products() -> None:
    c = polytope_norm(GOLDEN_PAIR, [0, 1])
    assert c is not None and c.bound(GOLDEN_PAIR) == pytest.approx(GOLDEN, rel=1e-9)
    assert product(GOLDEN_PAIR, [0, 1]).tolist() == [[1.0, 1.0], [1.0, 2.0]]
    assert product_rate(GOLDEN_PAIR, [0, 1]) == pytest.approx(GOLDEN, rel=1e-14)
    assert product_rate(np.zeros((1, 2, 2)), [0]) == 0.0


def test_bad_inputs() -> None:
    with pytest.raises(DimensionError, match="square matrices"):
        jsr(np.zeros((2, 2, 3)))
    with pytest.raises(InputError, match="method must be one of"):
        jsr(GOLDEN_PAIR, method="sos")
    with pytest.raises(InputError, match="indices in"):
        product(GOLDEN_PAIR, [0, 2])
    with pytest.raises(InputError, match="finite"):
        jsr([[[np.nan]]])


def test_result_interface() -> None:
    r = jsr(GOLDEN_PAIR)
    assert isinstance(r, JSRBracket)
    d = r.to_dict()
    assert d["certificate"]["kind"] == "polytope" and d["exact"] is True
    assert "JSRBracket(lower=1.618033988, upper=1.618033989" in repr(r)
    with pytest.raises(dataclasses.FrozenInstanceError):
        r.lower = 0.0  # type: ignore[misc]


def _full_sdp_gamma(X: np.ndarray, lo: float, hi: float) -> float:
    """Smallest ``γ`` (to 1e-5) with ``X_i' P X_i ⪯ γ² P`` for all ``i``, all imposed at once."""
    from robust_oco_cert.extremal_norms import _QuadraticProblem

    prob = _QuadraticProblem(X)
    while hi - lo > 1e-5 * hi:
        mid = 0.5 * (lo + hi)
        lo, hi = (lo, mid) if prob.solve(mid**2) is not None else (mid, hi)
    return hi


def test_quadratic_norm_by_cutting_planes_matches_the_full_sdp() -> None:
    # 3^4 = 81 products of length 4: quadratic_norm and quadratic_certificate impose them by
    # cutting planes; the reference imposes all of them at once
    from robust_oco_cert.extremal_norms import _CUT_DIRECT, quadratic_certificate
    from robust_oco_cert.matrix_products import best_products, products_with_error

    rng = np.random.default_rng(3)
    A = rng.standard_normal((3, 3, 3)) / 3
    assert 3**4 > _CUT_DIRECT
    lower = best_products(A, max_length=8)[0]
    X = products_with_error(A, 4)[0] / lower**4
    top = float(np.linalg.norm(X, 2, axis=(1, 2)).max())
    full = lower * _full_sdp_gamma(X, 1.0 - 1e-12, top) ** 0.25
    best = quadratic_certificate(A, 4, lower).bound(A)
    assert lower <= best <= full * (1 + 1e-4)
    q = quadratic_norm(A, best * (1 + 1e-3), length=4)
    assert q is not None and q.bound(A) <= best * (1 + 2e-3)
    assert quadratic_norm(A, lower * (1 - 1e-3), length=4) is None  # below a witness: none


def test_jsr_lift_beyond_64_products_and_its_limit() -> None:
    rng = np.random.default_rng(5)
    A = rng.standard_normal((4, 3, 3)) / 3
    r3 = jsr(A, method="quadratic", lift=3)  # 64 products: one SDP
    r4 = jsr(A, method="quadratic", lift=4)  # 256 products: cutting planes
    assert r4.certificate.length == 4 and r4.verify()
    assert r4.lower <= r4.upper <= r3.upper * (1 + 1e-6)
    with pytest.raises(InputError, match=r"lift = 9 gives 4\^9 products"):
        jsr(A, lift=9)


def test_one_by_one_matrices_give_the_largest_modulus() -> None:
    r = jsr([[[2.0]], [[-3.0]]])
    assert r.lower == 3.0 and 3.0 <= r.upper <= 3.0 * (1 + 1e-8) and r.exact and r.verify()
    assert jsr([[0.5]]).lower == 0.5


@pytest.mark.parametrize("k", [-996, -300, 300, 997])
def test_extreme_scales_are_exact_powers_of_two(k: int) -> None:
    # JSR(2^k A) = 2^k JSR(A): the bracket of a scaled family is the scaled bracket
    ref = jsr(GOLDEN_PAIR)
    r = jsr(np.ldexp(np.array(GOLDEN_PAIR), k))
    assert r.lower == math.ldexp(ref.lower, k) and r.upper == math.ldexp(ref.upper, k)
    assert r.verify() and r.scale == ref.scale + k
    assert r.to_dict()["scale"] == r.scale


def test_repr_rounds_outwards() -> None:
    r = jsr(GOLDEN_PAIR)
    text = repr(r)
    lo = float(text.split("lower=")[1].split(",")[0])
    up = float(text.split("upper=")[1].split(",")[0])
    assert lo <= r.lower and up >= r.upper
