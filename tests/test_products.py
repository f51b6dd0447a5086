"""Tests of the product searches: rates, joins of periodic sequences, the crossing bracket."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from robust_oco_cert.boundary import marginal_beta
from robust_oco_cert.exceptions import InputError
from robust_oco_cert.extremal_norms import _exit_facets, _hull
from robust_oco_cert.matrix_products import (
    best_concatenation,
    canonical_rotation,
    product_rate,
)

GOLDEN_PAIR = np.array([[[1.0, 1.0], [0.0, 1.0]], [[1.0, 0.0], [1.0, 1.0]]])


def explicit_rate(A: np.ndarray, seq: tuple[int, ...]) -> float:
    """``ρ(Π)^{1/k}`` of the plainly multiplied product (independent of the rescaling)."""
    P = np.eye(A.shape[1])
    for s in seq:
        P = A[s] @ P
    return float(np.abs(np.linalg.eigvals(P)).max()) ** (1.0 / len(seq))


@pytest.mark.parametrize("seed", range(5))
def test_product_rate_matches_the_plain_product(seed: int) -> None:
    rng = np.random.default_rng(seed)
    A = rng.standard_normal((3, 4, 4))
    seq = tuple(int(c) for c in rng.integers(0, 3, size=int(rng.integers(1, 30))))
    assert product_rate(A, seq) == pytest.approx(explicit_rate(A, seq), rel=1e-10)
    # scale invariance far outside the range where the plain product would overflow
    assert product_rate(1e200 * A, seq * 20) == pytest.approx(
        1e200 * explicit_rate(A, seq), rel=1e-9)
    assert product_rate(1e-200 * A, seq * 20) == pytest.approx(
        1e-200 * explicit_rate(A, seq), rel=1e-9)


def test_product_rate_of_nilpotent_and_zero_products() -> None:
    N = np.array([[[0.0, 1.0], [0.0, 0.0]]])
    assert product_rate(N, (0, 0)) == 0.0
    assert product_rate(np.zeros((1, 3, 3)), (0,)) == 0.0


def test_canonical_rotation() -> None:
    assert canonical_rotation((2, 0, 1)) == (0, 1, 2)
    assert canonical_rotation((1, 0, 1, 0)) == (0, 1, 0, 1)
    assert canonical_rotation(()) == ()


def brute_force_join(A: np.ndarray, u: tuple[int, ...], v: tuple[int, ...]) -> float:
    """Best rate over every rotation of ``u`` followed by every rotation of ``v``."""
    return max(explicit_rate(A, u[k:] + u[:k] + v[j:] + v[:j])
               for k in range(len(u)) for j in range(len(v)))


@pytest.mark.parametrize("seed", range(6))
def test_join_is_at_least_every_rotation_pair(seed: int) -> None:
    rng = np.random.default_rng(100 + seed)
    A = rng.standard_normal((2, 3, 3))
    u = tuple(int(c) for c in rng.integers(0, 2, size=5))
    v = tuple(int(c) for c in rng.integers(0, 2, size=4))
    rate, seq = best_concatenation(A, [u, v])
    assert rate == pytest.approx(explicit_rate(A, seq), rel=1e-10)  # a found product
    assert rate >= max(explicit_rate(A, u), explicit_rate(A, v)) * (1 - 1e-12)
    assert rate >= brute_force_join(A, u, v) * (1 - 1e-10)


def test_join_reaches_the_golden_ratio_from_single_matrices() -> None:
    # rho([[1,1],[0,1]] [[1,0],[1,1]])^(1/2) is the golden ratio (Jungers 2009, Sec. 2.4)
    rate, seq = best_concatenation(GOLDEN_PAIR, [(0,), (1,)])
    assert rate == pytest.approx((1 + math.sqrt(5)) / 2, rel=1e-14)
    assert sorted(seq) == [0, 1]


def test_join_never_exceeds_the_jsr_brute_force_upper_bound() -> None:
    # a found product is a lower bound: never above max ||products of length 8||^(1/8)
    rng = np.random.default_rng(7)
    A = rng.standard_normal((2, 3, 3))
    rate, _ = best_concatenation(A, [(0,), (1,), (0, 1), (0, 0, 1)])
    upper = max(np.linalg.norm(np.linalg.multi_dot([A[s] for s in seq]), 2) ** (1 / 8)
                for seq in itertools.product(range(2), repeat=8))
    assert rate <= upper


def test_join_bad_input() -> None:
    with pytest.raises(InputError, match="at least one"):
        best_concatenation(GOLDEN_PAIR, [])
    with pytest.raises(InputError, match="indices in"):
        best_concatenation(GOLDEN_PAIR, [(0, 2)])


@pytest.mark.parametrize("c", [0.7, 1.2345, 3.0])
def test_marginal_beta_brackets_the_crossing_to_rounding(c: float) -> None:
    calls = []

    def rate(b: float) -> float:
        calls.append(b)
        return math.exp(2.0 * (b - c)) * (1.0 + 0.2 * math.sin(b)) / (1.0 + 0.2 * math.sin(c))

    lo, hi = marginal_beta(rate, 0.0, 10.0)
    assert rate(hi) > 1.0 >= rate(lo)
    assert hi - lo <= 4e-16 * hi and abs(hi - c) <= 1e-14 * c
    assert len(calls) < 35  # regula falsi: bisection alone takes about 55 steps here


def test_marginal_beta_needs_divergence_at_hi() -> None:
    with pytest.raises(InputError, match="rate"):
        marginal_beta(lambda b: 0.5, 0.0, 1.0)


@pytest.mark.parametrize("seed", range(3))
def test_exit_facets_walk_finds_the_largest_facet_value(seed: int) -> None:
    # the walk may stop at a tie; its value must match the brute-force maximum
    rng = np.random.default_rng(seed)
    V = rng.standard_normal((300, 4)) * np.array([1.0, 0.3, 0.05, 0.01])
    hull = _hull(V, "QJ")
    F = hull.equations[:, :-1] / -hull.equations[:, -1:]
    X = rng.standard_normal((500, 4)) * np.array([1.0, 0.3, 0.05, 0.01])
    top = _exit_facets(X, F, hull.neighbors)
    best = (X @ F.T).max(axis=1)
    got = np.einsum("ki,ki->k", X, F[top])
    assert np.all(got <= best * (1 + 1e-12))
    assert np.mean(np.isclose(got, best, rtol=1e-9)) > 0.8
