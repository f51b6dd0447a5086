"""Random interconnections of every campaign category, seeded by the case specification."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..exceptions import (
    NumericalError,
)
from ..lft import Estimator
from ..systems import DiscreteSystem
from .results import CaseSpec

# --------------------------------------------------------------------------------------------
# random interconnections
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class Case:
    """A generated interconnection: plant, baseline (static or K(z)), estimator, delta.

    ``jsr`` cases also carry the known uncertainty ``Δ(z)`` and the FIR length ``H``.
    """

    A: np.ndarray
    B: np.ndarray
    K: Any  # static gain (ndarray) or DiscreteSystem K(z)
    Ksys: DiscreteSystem
    estimator: Estimator | None
    description: str
    uncertainty: DiscreteSystem | None = None
    H: int = 1


def stable_matrix(rng: np.random.Generator, n: int, r_lo: float, r_hi: float) -> np.ndarray:
    """Draw a real normal ``n x n`` matrix with eigenvalue moduli in ``[r_lo, r_hi]``.

    One eigenvalue (or conjugate pair, random angle) has modulus ``r_hi``; the basis is a random
    orthonormal one.
    """
    blocks = []
    k = 0
    first = True
    while k < n:
        r = r_hi if first else rng.uniform(r_lo, r_hi)
        first = False
        if n - k >= 2 and rng.random() < 0.5:
            th = rng.uniform(0.05, math.pi - 0.05)
            blocks.append(r * np.array([[math.cos(th), -math.sin(th)],
                                        [math.sin(th), math.cos(th)]]))
            k += 2
        else:
            blocks.append(np.array([[r * rng.choice([-1.0, 1.0])]]))
            k += 1
    L = np.zeros((n, n))
    i = 0
    for blk in blocks:
        j = blk.shape[0]
        L[i:i + j, i:i + j] = blk
        i += j
    Q, _ = np.linalg.qr(rng.standard_normal((n, n)))
    return Q @ L @ Q.T


def _non_normal_matrix(rng: np.random.Generator, n: int, r_hi: float) -> np.ndarray:
    """Schur form with a large strictly upper part, or an exactly defective Jordan chain."""
    if rng.random() < 0.4:
        lam = rng.uniform(0.3, r_hi) * rng.choice([-1.0, 1.0])
        J = lam * np.eye(n) + np.diag(rng.uniform(0.5, 2.0, n - 1), 1)  # one Jordan block
        return J if rng.random() < 0.5 else _similar(rng, J, cond=10.0)
    T = np.diag(rng.uniform(-r_hi, r_hi, n))
    T[0, 0] = r_hi * rng.choice([-1.0, 1.0])
    T += np.triu(rng.standard_normal((n, n)), 1) * rng.uniform(2.0, 20.0)
    Q, _ = np.linalg.qr(rng.standard_normal((n, n)))
    return Q @ T @ Q.T


def _similar(rng: np.random.Generator, A: np.ndarray, cond: float) -> np.ndarray:
    n = A.shape[0]
    U, _ = np.linalg.qr(rng.standard_normal((n, n)))
    V, _ = np.linalg.qr(rng.standard_normal((n, n)))
    Sg = np.diag(np.geomspace(1.0, cond, n))
    T = U @ Sg @ V.T
    return T @ A @ np.linalg.inv(T)


def _spectral_radius(A: np.ndarray) -> float:
    return float(np.max(np.abs(np.linalg.eigvals(A)))) if A.size else 0.0


def _plant_from_closed_loop(
    rng: np.random.Generator, Acl: np.ndarray, nu: int, k_scale: float = 1.0
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Draw ``(A, B, K)`` with ``A - B K = Acl`` (up to rounding); ``A`` may be unstable."""
    n = Acl.shape[0]
    B = rng.standard_normal((n, nu))
    K = k_scale * rng.standard_normal((nu, n)) * rng.uniform(0.05, 1.0)
    return Acl + B @ K, B, K


def generate_case(spec: CaseSpec) -> Case:
    """Draw the random interconnection of ``spec`` (deterministic in ``spec.seed``)."""
    rng = np.random.default_rng(spec.seed)
    cat = spec.category
    for _ in range(200):
        case = _GENERATORS[cat](rng)
        S = case.Ksys
        A_loop = np.block([[case.A - case.B @ S.D, -case.B @ S.C], [S.B, S.A]])
        if _spectral_radius(A_loop) < 1.0 - 1e-6:
            return case
    raise NumericalError(f"generator for {cat!r} found no stabilising baseline in 200 draws")


def _static(A: np.ndarray, B: np.ndarray, K: np.ndarray, desc: str,
            estimator: Estimator | None = None) -> Case:
    nu, n = K.shape
    Ks = DiscreteSystem(np.zeros((0, 0)), np.zeros((0, n)), np.zeros((nu, 0)), K)
    return Case(A, B, K, Ks, estimator, desc)


def _gen_siso(rng: np.random.Generator) -> Case:
    n = int(rng.integers(1, 4))
    Acl = stable_matrix(rng, n, 0.0, rng.uniform(0.3, 0.97))
    A, B, K = _plant_from_closed_loop(rng, Acl, 1)
    return _static(A, B, K, f"SISO nx={n}, rho(A-BK)={_spectral_radius(Acl):.4g}")


def _gen_mimo(rng: np.random.Generator) -> Case:
    n, nu = int(rng.integers(2, 6)), int(rng.integers(2, 4))
    Acl = stable_matrix(rng, n, 0.0, rng.uniform(0.3, 0.95))
    A, B, K = _plant_from_closed_loop(rng, Acl, nu)
    return _static(A, B, K, f"MIMO nx={n} nu={nu}, rho(A-BK)={_spectral_radius(Acl):.4g}")


def _gen_lightly_damped(rng: np.random.Generator) -> Case:
    n, nu = int(rng.integers(1, 4)), int(rng.integers(1, 3))
    r = 1.0 - 10.0 ** rng.uniform(-4.0, -2.0)  # spectral radius in [0.99, 0.9999]
    Acl = stable_matrix(rng, n, 0.0, r)
    A, B, K = _plant_from_closed_loop(rng, Acl, nu, k_scale=0.3)
    return _static(A, B, K, f"lightly damped nx={n} nu={nu}, rho(A-BK)={r:.6f}")


def _gen_non_normal(rng: np.random.Generator) -> Case:
    n, nu = int(rng.integers(2, 5)), int(rng.integers(1, 3))
    Acl = _non_normal_matrix(rng, n, rng.uniform(0.3, 0.9))
    A, B, K = _plant_from_closed_loop(rng, Acl, nu)
    U, s, Vt = np.linalg.svd(Acl)
    return _static(A, B, K, f"non-normal nx={n} nu={nu}, rho={_spectral_radius(Acl):.3g}, "
                            f"||A-BK||_2={s[0]:.3g}")


def _gen_badly_scaled(rng: np.random.Generator) -> Case:
    n, nu = int(rng.integers(2, 5)), int(rng.integers(1, 3))
    Acl = stable_matrix(rng, n, 0.0, rng.uniform(0.3, 0.95))
    A, B, K = _plant_from_closed_loop(rng, Acl, nu)
    if rng.random() < 0.5:  # diagonal state and input scaling: entries from 1e-6 to 1e6
        Sx = 10.0 ** rng.uniform(-3.0, 3.0, n)
        Su = 10.0 ** rng.uniform(-1.5, 1.5, nu)
        A = (Sx[:, None] * A) / Sx[None, :]
        B = Sx[:, None] * B * Su[None, :]
        K = (K / Su[:, None]) / Sx[None, :]
        how = "diagonal scaling"
    else:  # dense ill-conditioned change of state basis: cancellation in every product
        cond = 10.0 ** rng.uniform(2.0, 5.0)
        U, _ = np.linalg.qr(rng.standard_normal((n, n)))
        V, _ = np.linalg.qr(rng.standard_normal((n, n)))
        T = U @ np.diag(np.geomspace(1.0, cond, n)) @ V.T
        Ti = np.linalg.inv(T)
        A, B, K = T @ A @ Ti, T @ B, K @ Ti
        how = f"basis of condition {cond:.1e}"
    ent = np.abs(np.concatenate([A.ravel(), B.ravel(), K.ravel()]))
    ent = ent[ent > 0]
    return _static(A, B, K, f"badly scaled ({how}) nx={n} nu={nu}, entries in "
                            f"[{ent.min():.1e}, {ent.max():.1e}]")


def _gen_lti_baseline(rng: np.random.Generator) -> Case:
    n, nu, nk = int(rng.integers(1, 4)), int(rng.integers(1, 3)), int(rng.integers(1, 4))
    Acl = stable_matrix(rng, n, 0.0, rng.uniform(0.3, 0.9))
    A, B, K0 = _plant_from_closed_loop(rng, Acl, nu)
    AK = stable_matrix(rng, nk, 0.0, rng.uniform(0.1, 0.9))
    eps = 10.0 ** rng.uniform(-2.0, 0.0)
    BK = eps * rng.standard_normal((nk, n))
    CK = eps * rng.standard_normal((nu, nk))
    Ks = DiscreteSystem(AK, BK, CK, K0)
    return Case(A, B, Ks, Ks, None, f"K(z) with {nk} states, nx={n} nu={nu}, eps={eps:.2g}")


def _gen_custom_estimator(rng: np.random.Generator) -> Case:
    n, nu, ne = int(rng.integers(1, 4)), int(rng.integers(1, 3)), int(rng.integers(1, 4))
    Acl = stable_matrix(rng, n, 0.0, rng.uniform(0.3, 0.9))
    A, B, K = _plant_from_closed_loop(rng, Acl, nu)
    Ae = stable_matrix(rng, ne, 0.0, rng.uniform(0.0, 0.9))
    sc = rng.uniform(0.1, 1.0)
    De2 = sc * rng.standard_normal((n, nu)) if rng.random() < 0.5 else np.zeros((n, nu))
    E = Estimator(Ae, sc * rng.standard_normal((ne, n)), sc * rng.standard_normal((ne, nu)),
                  sc * rng.standard_normal((n, ne)), np.eye(n) + sc * rng.standard_normal((n, n)),
                  De2)
    return _static(A, B, K, f"estimator ne={ne} (De2 {'!= 0' if np.any(De2) else '= 0'}), "
                            f"nx={n} nu={nu}", estimator=E)


#: Shapes ``(nx, nu, H)`` of the ``jsr`` cases: ``(2 nx H)^nu`` vertices, 2 to 16.
_JSR_SHAPES = ((1, 1, 1), (2, 1, 1), (3, 1, 1), (1, 1, 2), (1, 2, 1), (2, 2, 1))


def _gen_jsr(rng: np.random.Generator) -> Case:
    """Small loop with a known ``Δ(z)`` whose true loop is stable (for the exact boundary)."""
    from .truth import definition_step  # the same independent loop the truth enumerates

    shape = _JSR_SHAPES[int(rng.choice(len(_JSR_SHAPES), p=[0.4, 0.15, 0.1, 0.15, 0.1, 0.1]))]
    n, nu, H = shape
    for _ in range(100):
        Acl = stable_matrix(rng, n, 0.0, rng.uniform(0.3, 0.95))
        A, B, K = _plant_from_closed_loop(rng, Acl, nu)
        if rng.random() < 0.7:  # the one-step estimator w_t = x_t - A x_{t-1} - B u_{t-1}
            E, kind = Estimator(np.zeros((n, n)), -A, -B, np.eye(n), np.eye(n),
                                np.zeros((n, nu))), "one-step"
        else:
            sc = rng.uniform(0.1, 1.0)
            E = Estimator(stable_matrix(rng, 1, 0.0, 0.8), sc * rng.standard_normal((1, n)),
                          sc * rng.standard_normal((1, nu)), sc * rng.standard_normal((n, 1)),
                          np.eye(n) + sc * rng.standard_normal((n, n)), np.zeros((n, nu)))
            kind = "custom"
        nd = int(rng.integers(0, 3))
        sc = rng.uniform(0.05, 0.6)
        Delta = DiscreteSystem(stable_matrix(rng, nd, 0.0, 0.8) if nd else np.zeros((0, 0)),
                               sc * rng.standard_normal((nd, nu)),
                               sc * rng.standard_normal((nu, nd)),
                               sc * rng.standard_normal((nu, nu)))
        if _spectral_radius(definition_step(A, B, K, E, Delta, H, np.zeros((nu, n * H)))) \
                < 1.0 - 1e-3:
            case = _static(A, B, K, f"known Delta of order {nd}, {kind} estimator, nx={n} "
                                    f"nu={nu} H={H}", estimator=E)
            return dataclasses.replace(case, uncertainty=Delta, H=H)
    raise NumericalError("generator for 'jsr' found no stable true loop in 100 draws")


#: State counts of the ``field`` cases and how often each is drawn (cost grows like n^3).
_FIELD_STATES = (50, 100, 200, 400)
_FIELD_WEIGHTS = (0.4, 0.3, 0.2, 0.1)


def _gen_field(rng: np.random.Generator) -> Case:
    from ..examples import flexible_structure

    n = int(rng.choice(_FIELD_STATES, p=_FIELD_WEIGHTS))
    z_lo = 10.0 ** rng.uniform(-3.0, math.log10(0.005))  # 0.1 % to 0.5 %
    rw = 10.0 ** rng.uniform(0.0, 4.0)  # weaker control: rho(A - B K) up to ~0.99999
    fs = flexible_structure(n // 2, n_inputs=int(rng.integers(2, 7)), zeta=(z_lo, 0.02),
                            seed=int(rng.integers(2**31)), input_weight=rw)
    K = np.array(fs.K)
    return _static(np.array(fs.A), np.array(fs.B), K,
                   f"flexible structure nx={n} nu={K.shape[0]}, zeta >= {z_lo:.2g}, R = "
                   f"{rw:.3g} I, rho(A-BK)={fs.spectral_radius:.7f}")


_GENERATORS: dict[str, Callable[[np.random.Generator], Case]] = {
    "siso": _gen_siso,
    "mimo": _gen_mimo,
    "lightly_damped": _gen_lightly_damped,
    "non_normal": _gen_non_normal,
    "badly_scaled": _gen_badly_scaled,
    "lti_baseline": _gen_lti_baseline,
    "custom_estimator": _gen_custom_estimator,
    "field": _gen_field,
    "jsr": _gen_jsr,
}
