"""The modal route of the certified l1 sums: error-free pieces, verified bounds, brackets.

References: exact rational arithmetic (:class:`fractions.Fraction`) for the error-free
products and sums; 50-digit mpmath for inverses; the blocked-powers engine and the
extended-precision truth of :mod:`robust_oco_cert.selfcheck.truth` for the brackets.
"""

from __future__ import annotations

from fractions import Fraction
from pathlib import Path

import mpmath
import numpy as np
import pytest

from robust_oco_cert import linf_induced_norm, norms
from robust_oco_cert import modal_sums as ms
from robust_oco_cert.exceptions import NumericalError
from robust_oco_cert.selfcheck.truth import truth_bracket
from robust_oco_cert.systems import DiscreteSystem


def _frac(M: np.ndarray) -> list[list[Fraction]]:
    return [[Fraction(float(x)) for x in row] for row in np.atleast_2d(M)]


def _frac_matmul(A: np.ndarray, Y: np.ndarray) -> list[list[Fraction]]:
    Af, Yf = _frac(A), _frac(Y)
    return [[sum((Af[i][k] * Yf[k][j] for k in range(A.shape[1])), Fraction(0))
             for j in range(Y.shape[1])] for i in range(A.shape[0])]


def _wide_range(rng: np.random.Generator, shape: tuple[int, int]) -> np.ndarray:
    """Random entries spanning 2^-30 .. 2^30, with exact zeros."""
    M = rng.standard_normal(shape) * np.ldexp(1.0, rng.integers(-30, 30, size=shape))
    M[rng.random(shape) < 0.15] = 0.0
    return M


def test_two_prod_and_two_sum_are_exact() -> None:
    rng = np.random.default_rng(1)
    a = _wide_range(rng, (1, 200))[0]
    b = _wide_range(rng, (1, 200))[0]
    p, e = ms._two_prod(a, b)
    s, f = ms._two_sum(a, b)
    for i in range(a.size):
        assert Fraction(p[i]) + Fraction(e[i]) == Fraction(a[i]) * Fraction(b[i])
        assert Fraction(s[i]) + Fraction(f[i]) == Fraction(a[i]) + Fraction(b[i])


@pytest.mark.parametrize("seed", [0, 1])
def test_exact_product_terms_sum_to_the_product(seed: int) -> None:
    rng = np.random.default_rng(seed)
    A, Y = _wide_range(rng, (12, 24)), _wide_range(rng, (24, 9))
    terms, bound = ms._exact_product(A, Y)
    exact = _frac_matmul(A, Y)
    for i in range(12):
        for j in range(9):
            total = sum((Fraction(float(t[i, j])) for t in terms), Fraction(0))
            assert abs(total - exact[i][j]) <= Fraction(float(bound[i, j]))
    # the four slice products are exact: the remainder is below 2^-40 of a rounding of the
    # largest term of the row and column
    scale = np.abs(A).max(axis=1)[:, None] * np.abs(Y).max(axis=0)[None, :] * A.shape[1]
    assert np.all(bound <= 2.0**-80 * scale + 1e-300)


def test_accurate_sum_bound_holds() -> None:
    rng = np.random.default_rng(3)
    terms = [_wide_range(rng, (6, 5)) for _ in range(7)]
    terms.append(-sum(terms[:3]))  # heavy cancellation
    total, err = ms._accurate_sum(terms)
    for i in range(6):
        for j in range(5):
            exact = sum((Fraction(float(t[i, j])) for t in terms), Fraction(0))
            assert abs(Fraction(float(total[i, j])) - exact) <= Fraction(float(err[i, j]))


def _modal_matrix(rng: np.random.Generator, n_modes: int, radii: tuple[float, float],
                  coupling: float) -> np.ndarray:
    """``T diag(rotations) T^-1`` with ``T = I + coupling * randn``: lightly damped, non-normal."""
    n = 2 * n_modes
    L = np.zeros((n, n))
    r = rng.uniform(*radii, n_modes)
    r[0] = radii[1]
    th = rng.uniform(0.01, 3.0, n_modes)
    for i in range(n_modes):
        c, s = r[i] * np.cos(th[i]), r[i] * np.sin(th[i])
        L[2 * i: 2 * i + 2, 2 * i: 2 * i + 2] = [[c, s], [-s, c]]
    T = np.eye(n) + coupling * rng.standard_normal((n, n))
    return T @ L @ np.linalg.inv(T)


def test_residual_bound_holds_exactly() -> None:
    rng = np.random.default_rng(4)
    A = _modal_matrix(rng, 5, (0.9, 0.99), 0.3)
    w, V = np.linalg.eig(A)
    real, pairs = ms._conjugate_pairs(w, V)
    X = np.linalg.inv(V)
    R0, eR0 = ms._residual(A, V, w)
    Vl = ms._refine(X @ R0, w, V, real, pairs)
    w_new = w + np.diag(X @ R0)
    w_new[real] = w_new[real].real
    w_new[pairs + 1] = np.conj(w_new[pairs])
    R, eR = ms._updated_residual(A, R0, eR0, V, Vl, w, w_new)
    w = w_new
    n = A.shape[0]
    Af = _frac(A)
    for part in ("real", "imag"):
        Vh = _frac(getattr(V, part))
        Vo = _frac(getattr(V, "imag" if part == "real" else "real"))
        Vlh = _frac(getattr(Vl, part))
        Vlo = _frac(getattr(Vl, "imag" if part == "real" else "real"))
        wr, wi = [Fraction(float(x)) for x in w.real], [Fraction(float(x)) for x in w.imag]
        for i in range(n):
            for j in range(n):
                av = sum((Af[i][k] * (Vh[i * 0 + k][j] + Vlh[k][j]) for k in range(n)),
                         Fraction(0))
                v = Vh[i][j] + Vlh[i][j]
                vo = Vo[i][j] + Vlo[i][j]
                # (v_re + i v_im)(w_re + i w_im): real part v_re w_re - v_im w_im, imaginary
                # part v_im w_re + v_re w_im
                vw = v * wr[j] - vo * wi[j] if part == "real" else v * wr[j] + vo * wi[j]
                got = Fraction(float(getattr(R[i, j], part)))
                assert abs(got - (av - vw)) <= Fraction(float(eR[i, j]))


def test_inverse_and_solve_bounds_against_mpmath() -> None:
    rng = np.random.default_rng(5)
    A = _modal_matrix(rng, 4, (0.5, 0.9), 0.5)
    w, V = np.linalg.eig(A)
    X = np.linalg.inv(V)
    Y = ms._inverse_error(V, X)
    assert Y is not None
    S = rng.standard_normal((8, 3)) + 1j * rng.standard_normal((8, 3))
    eS = np.full(S.shape, 1e-14)
    bound = ms._solve_bound(X, Y, S, eS)
    with mpmath.workdps(50):
        Vm = mpmath.matrix([[mpmath.mpc(complex(z)) for z in row] for row in V])
        Vi = Vm**-1
        for i in range(8):
            for j in range(8):
                assert abs(Vi[i, j] - mpmath.mpc(complex(X[i, j]))) <= Y[i, j]
        # the worst case of |S_true - S| <= eS, entry by entry
        for i in range(8):
            for j in range(3):
                worst = sum(abs(Vi[i, k]) * (abs(mpmath.mpc(complex(S[k, j]))) + eS[k, j])
                            for k in range(8))  # |Re| + |Im| magnitudes: up to sqrt(2) more
                assert abs(sum(Vi[i, k] * mpmath.mpc(complex(S[k, j])) for k in range(8))) \
                    <= bound[i, j] <= 1.5 * worst + 1e-30


def _system(seed: int, n_modes: int, radii: tuple[float, float], coupling: float,
            m: int = 3, p: int = 2) -> DiscreteSystem:
    rng = np.random.default_rng(seed)
    A = _modal_matrix(rng, n_modes, radii, coupling)
    return DiscreteSystem(A, rng.standard_normal((2 * n_modes, m)),
                          rng.standard_normal((p, 2 * n_modes)), np.zeros((p, m)))


def _modal(G: DiscreteSystem, target: float = 1e-10):
    def done(st) -> bool:
        lo = float(np.max((st.sums - st.margin).sum(axis=1)))
        return float(np.max((st.tail + 2 * st.margin).sum(axis=1))) <= target * lo

    return ms.modal_sums(G.A, G.B, G.C, 2**21, done)


@pytest.mark.parametrize("seed, coupling", [(10, 0.05), (11, 0.3)])
def test_modal_bracket_contains_extended_precision_truth(seed: int, coupling: float) -> None:
    G = _system(seed, 20, (0.95, 0.995), coupling)
    res = _modal(G)
    assert res is not None
    tb = truth_bracket(G, rel_tail=1e-13)
    assert tb.decided
    lo, hi = res.sums - res.margin, res.sums + res.margin + res.tail
    assert np.all(lo <= tb.hi) and np.all(tb.lo <= hi)
    assert np.max((hi - lo) / hi) < 1e-9  # and it is tight


@pytest.mark.parametrize("seed, radii, coupling", [
    (20, (0.99, 0.9995), 0.05),
    (21, (0.995, 0.9999), 0.2),  # rho = 0.9999: ~2e5 terms
    (22, (0.9, 0.999), 0.5),
])
def test_linf_norm_modal_route_agrees_with_blocked_powers(seed, radii, coupling, monkeypatch
                                                          ) -> None:
    G = _system(seed, 25, radii, coupling)
    modal = linf_induced_norm(G)
    assert modal.achieved_rtol <= 1e-9
    monkeypatch.setattr(norms, "MODAL_MIN_STATES", 10**9)  # force the other engine
    blocked = linf_induced_norm(G, rtol=1e-6)
    assert modal.lower <= blocked.upper and blocked.lower <= modal.upper
    assert np.all(modal.entrywise_lower <= blocked.entrywise_upper)
    assert np.all(blocked.entrywise_lower <= modal.entrywise_upper)


def test_defective_matrix_declines_and_the_norm_stays_certified() -> None:
    n = 40
    A = 0.9 * np.eye(n) + np.diag(np.full(n - 1, 0.05), 1)  # one Jordan block
    B, C = np.ones((n, 1)), np.ones((1, n)) / n
    assert _modal(DiscreteSystem(A, B, C, np.zeros((1, 1)))) is None
    nb = linf_induced_norm((A, B, C, np.zeros((1, 1))), rtol=1e-6)
    tb = truth_bracket(DiscreteSystem(A, B, C, np.zeros((1, 1))), rel_tail=1e-12)
    assert nb.lower <= tb.hi.sum() and tb.lo.sum() <= nb.upper


def test_structural_zeros_stay_zero_on_the_modal_route() -> None:
    G = _system(30, 25, (0.9, 0.999), 0.2, m=2, p=2)
    B = np.hstack([G.B, np.zeros((G.nstates, 1))])  # an input that reaches no state
    nb = linf_induced_norm((G.A, B, G.C, np.array([[0.0, 0.0, 0.25], [0.0, 0.0, 0.0]])))
    assert nb.entrywise_lower[0, 2] == nb.entrywise_upper[0, 2] == 0.25
    assert nb.entrywise_lower[1, 2] == nb.entrywise_upper[1, 2] == 0.0


def test_default_returns_the_modal_bracket_when_blocked_powers_cannot_certify(monkeypatch
                                                                             ) -> None:
    # 33 rotations with angles within 1e-6 of each other (radii 0.9-0.995) under a random
    # similarity, cond(V) ~ 1e5 (found by a random search): the modal margin is ~4e-9 of the
    # norm, above the 1e-9 aimed at, and no Stein inequality verifies for the blocked powers
    data = np.load(Path(__file__).parent / "data" / "clustered_modes_66.npz")
    G = DiscreteSystem(data["A"], data["B"], data["C"],
                       np.zeros((data["C"].shape[0], data["B"].shape[1])))
    nb = linf_induced_norm(G)
    assert 1e-9 < nb.achieved_rtol < 1e-7
    tb = truth_bracket(G, rel_tail=1e-13)
    assert np.all(nb.entrywise_lower <= tb.hi) and np.all(tb.lo <= nb.entrywise_upper)
    with pytest.raises(NumericalError):  # an explicit rtol that neither route meets
        linf_induced_norm(G, rtol=1e-9)
    monkeypatch.setattr(norms, "MODAL_MIN_STATES", 10**9)
    with pytest.raises(NumericalError, match="Stein"):  # the blocked powers alone
        linf_induced_norm(G)


def test_modal_bracket_against_the_exact_dc_gain_at_rho_09999() -> None:
    # a positive A, B, C has a positive impulse response, so N = C (I - A)^-1 B exactly:
    # solved in 40-digit mpmath from the floating-point matrices; rho = 0.9999 needs ~2e5
    # terms, where the rounding of the sums and of the basis must stay far below 1e-9
    rng = np.random.default_rng(7)
    n = 40
    A = rng.random((n, n))
    A *= 0.9999 / np.max(np.abs(np.linalg.eigvals(A)))
    B, C = rng.random((n, 2)), rng.random((3, n))
    nb = linf_induced_norm((A, B, C, np.zeros((3, 2))))
    assert nb.horizon > 10**5 and nb.achieved_rtol <= 1e-9
    with mpmath.workdps(40):
        M = mpmath.eye(n) - mpmath.matrix(A.tolist())
        cols = [mpmath.lu_solve(M, mpmath.matrix(B[:, j].tolist())) for j in range(2)]
        for i in range(3):
            for j in range(2):
                exact = mpmath.fsum(mpmath.mpf(float(C[i, k])) * cols[j][k] for k in range(n))
                assert mpmath.mpf(nb.entrywise_lower[i, j]) <= exact
                assert exact <= mpmath.mpf(nb.entrywise_upper[i, j])
                # the upper end: the margin and the tail bound's slack, both tiny
                assert nb.entrywise_upper[i, j] - exact <= 1e-10 * exact
