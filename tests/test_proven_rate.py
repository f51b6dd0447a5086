"""The proven lower bound on the growth rate of a product (``matrix_products.proven_rate``).

References: the golden ratio for ``{[[1,1],[0,1]], [[1,0],[1,1]]}`` (Jungers, *The Joint
Spectral Radius*, 2009, Example 1.3: ``ρ(A_1 A_2)^{1/2} = (1 + √5)/2``), and the spectral
radius of the exact product in 50-digit mpmath for random families.
"""

from __future__ import annotations

import dataclasses

import mpmath
import numpy as np
import pytest

from robust_oco_cert import lai_seiler
from robust_oco_cert.adversaries import affine_error
from robust_oco_cert.boundary import stability_boundary, switched_loop
from robust_oco_cert.exceptions import DimensionError
from robust_oco_cert.matrix_products import product_rate, proven_rate

GOLDEN = (1 + 5**0.5) / 2


def exact_rate(F: np.ndarray) -> mpmath.mpf:
    """``ρ(F_p ⋯ F_1)^{1/p}`` of the stored (exact binary) factors, in 50 digits."""
    with mpmath.workdps(50):
        M = mpmath.eye(F.shape[1])
        for f in F:
            M = mpmath.matrix(f.tolist()) * M
        ev = mpmath.eig(M, left=False, right=False)
        return max(abs(e) for e in ev) ** (mpmath.mpf(1) / F.shape[0])


def test_golden_ratio() -> None:
    A = np.array([[[1.0, 1.0], [0.0, 1.0]], [[1.0, 0.0], [1.0, 1.0]]])
    r = proven_rate(A)
    assert GOLDEN * (1 - 1e-14) < r <= GOLDEN


@pytest.mark.parametrize("seed", range(4))
def test_never_above_the_exact_rate_and_tight_when_separated(seed: int) -> None:
    rng = np.random.default_rng(seed)
    tight = 0
    for k in range(40):
        n, p = int(rng.integers(1, 6)), int(rng.integers(1, 30))
        if k % 3 == 0:  # slightly damped rotations: a complex leading pair
            th = rng.uniform(0.0, 3.0, size=p)
            F = np.zeros((p, 2, 2))
            F[:, 0, 0] = F[:, 1, 1] = np.cos(th)
            F[:, 0, 1], F[:, 1, 0] = np.sin(th), -np.sin(th)
            F *= rng.uniform(0.9, 1.1, size=(p, 1, 1))
        else:
            F = rng.standard_normal((p, n, n)) * rng.uniform(0.2, 1.5)
        r, truth = proven_rate(F), exact_rate(F)
        assert r <= truth
        tight += bool(r >= truth * (1 - 1e-8))
    assert tight >= 35  # a bound, but not a vacuous one


def test_factor_errors_lower_the_bound() -> None:
    rng = np.random.default_rng(5)
    F = rng.standard_normal((8, 3, 3))
    r0 = proven_rate(F)
    r1 = proven_rate(F, 1e-6 * np.abs(F))
    assert 0.0 < r1 < r0 <= exact_rate(F)
    # an error as large as the factors leaves nothing provable above zero growth
    assert proven_rate(F, np.abs(F) + 1.0) < r1


def test_defective_and_zero_products_prove_nothing_false() -> None:
    J = np.array([[1.0, 1.0], [0.0, 1.0]])
    assert proven_rate(np.array([J, J])) <= 1.0  # ρ = 1 exactly; no claim of divergence
    assert proven_rate(np.zeros((3, 2, 2))) == 0.0
    N = np.array([[0.0, 1.0], [0.0, 0.0]])
    assert proven_rate(N[None]) == 0.0


def test_errors_must_match() -> None:
    with pytest.raises(DimensionError, match="errors"):
        proven_rate(np.eye(2)[None], np.zeros((2, 2, 2)))
    with pytest.raises(DimensionError, match="errors"):
        proven_rate(np.eye(2)[None], -np.ones((1, 2, 2)))


def test_affine_error_bounds_the_rounding_of_the_vertex_matrices() -> None:
    ex = lai_seiler("output")
    loop = switched_loop((ex.A, ex.B), ex.K, ex.Delta)
    V = loop.vertex_gains(1.8)
    E = affine_error(loop.Az, loop.Bz, V, loop.Cz)
    with mpmath.workdps(40):
        for Vi, Fi, Ei in zip(V, loop.matrix(V), E, strict=True):
            X = (mpmath.matrix(loop.Az.tolist()) + mpmath.matrix(loop.Bz.tolist())
                 * mpmath.matrix(Vi.tolist()) * mpmath.matrix(loop.Cz.tolist()))
            for i in range(Fi.shape[0]):
                for j in range(Fi.shape[1]):
                    assert abs(X[i, j] - mpmath.mpf(float(Fi[i, j]))) <= Ei[i, j]


def test_boundary_witness_is_proven_and_forgeries_fail() -> None:
    ex = lai_seiler("output")
    b = stability_boundary((ex.A, ex.B), ex.K, ex.Delta, lift=1, n_constant=0)
    assert b.verify() and b.witness_rate > 1.0
    assert b.witness_rate <= product_rate(b.loop.vertices(b.beta_upper), b.witness)
    # below the crossing (1e-7 relative; the end lies about 2e-9 above it) the proof must fail
    low = dataclasses.replace(b, beta_upper=b.beta_upper * (1 - 1e-7))
    assert not low.verify()


def test_a_defective_product_is_proven_from_its_powers() -> None:
    # H = 2 shift registers give the vertex matrix a nilpotent block: one period has an
    # ill-conditioned eigenvector basis, two periods prove the rate (the reference is the
    # spectral radius in 50 digits)
    from robust_oco_cert.matrix_products import _proven_rate_once

    rng = np.random.default_rng(3)
    B = rng.standard_normal((3, 2)) * 0.1
    loop = switched_loop((np.diag([0.9, 0.7, 0.5]), B), np.zeros((2, 3)), np.eye(2) * 0.3, H=2)
    F = loop.vertices(8.0)[6:7]
    assert _proven_rate_once(F, np.zeros_like(F)) == 0.0
    r = proven_rate(F)
    assert 1.1 < r <= exact_rate(F)
    assert loop.proven_rate(8.0, (6,)) > 1.1
    b = stability_boundary((np.diag([0.9, 0.7, 0.5]), B), np.zeros((2, 3)), np.eye(2) * 0.3,
                           H=2, n_constant=0)
    assert b.witness == (6,) and b.beta < b.beta_upper < 7.26 and b.verify()
