"""Joint spectral radius of a finite set of matrices, bracketed from both sides.

For ``Σ = {A_1, …, A_m}`` the joint spectral radius is
``JSR(Σ) = lim_k max_{Π ∈ Σ^k} ‖Π‖^{1/k}``. For every product ``Π`` of length ``k``,
``ρ(Π)^{1/k} ≤ JSR(Σ)`` (a lower bound with the product as its witness), and for every norm
``‖·‖`` and every ``k``, ``JSR(Σ) ≤ max_{Π ∈ Σ^k} ‖Π‖^{1/k}`` (an upper bound; ``‖·‖`` is an
*extremal* norm when the two meet) [1]_.

:func:`jsr` returns a :class:`JSRBracket`:

* **lower bound** — a branch-and-bound search over products in the spirit of Gripenberg [2]_:
  products are extended level by level, a branch is kept while the norm of its product still
  exceeds the lower bound, and the best product found is then joined with the single matrices
  (:func:`~robust_oco_cert.matrix_products.best_concatenation`); the largest ``ρ(Π)^{1/k}``
  seen is the bound, with the product and its index sequence;
* **upper bound** — an extremal-norm certificate that is re-checked without trusting any solver:

  - :class:`PolytopeNorm` — the invariant-polytope algorithm of Guglielmi and Protasov [3]_:
    from the leading eigenvector of a candidate spectrum-maximising product ``Π`` of length
    ``k``, the polytope ``absconv{±v_j}`` is grown by the images ``A_i v_j / ρ(Π)^{1/k}`` until
    it is invariant. When it terminates it *proves* ``JSR = ρ(Π)^{1/k}`` (the bracket is exact
    up to the rounding margin of the check). When it keeps growing, the words of its largest
    vertices contain a product of a larger rate, which becomes the candidate (in dimension
    ``n ≤ 4``, where the polytope is a convex hull). Each image is written as
    ``A_i v_j = V c_ij + r_ij`` with coefficients ``c_ij`` (barycentric coordinates in a facet,
    or a linear program); the check recomputes ``r_ij`` and bounds it with explicit rounding
    margins, so ``‖A_i‖_P ≤ max_j (‖c_ij‖_1 + ‖r_ij‖_P)`` holds for the stored floating-point
    data.
  - :class:`QuadraticNorm` — a matrix ``P ≻ 0`` with ``Π' P Π ⪯ γ² P`` for every product ``Π``
    of length ``k`` (a semidefinite program solved by cvxpy/Clarabel, bisection on ``γ``), so
    ``JSR ≤ γ^{1/k}``. The check recomputes the products and ``γ² P − Π' P Π`` and bounds their
    eigenvalues with rounding margins.

Every ``upper`` stored in a result is the value recomputed by the certificate's ``bound``;
:meth:`JSRBracket.verify` recomputes both ends from the stored data.

References
----------
.. [1] R. Jungers, *The Joint Spectral Radius: Theory and Applications*, Springer, 2009.
   doi:10.1007/978-3-540-95980-9
.. [2] G. Gripenberg, "Computing the joint spectral radius", Linear Algebra Appl. 234, 1996.
   doi:10.1016/0024-3795(94)00082-4
.. [3] N. Guglielmi, V. Protasov, "Exact computation of joint spectral characteristics of linear
   operators", Found. Comput. Math. 13, 2013. doi:10.1007/s10208-012-9121-0
"""

from __future__ import annotations

import math
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from ._validation import check_count, check_options, read_only
from .exceptions import InputError, SolverError
from .extremal_norms import (
    MAX_LIFT_PRODUCTS,
    PolytopeNorm,
    QuadraticNorm,
    grown_as_hull,
    hull_polytope,
    invariant_polytope,
    polytope_norm,
    quadratic_certificate,
    quadratic_norm,
)
from .matrix_products import (
    WITNESS_MARGIN,
    RunningProduct,
    as_family,
    best_concatenation,
    best_products,
    check_sequence,
    primitive,
    product,
    product_rate,
)
from .rounding import directed

__all__ = [
    "METHODS",
    "QuadraticNorm",
    "PolytopeNorm",
    "JSRBracket",
    "jsr",
    "product",
    "product_rate",
    "RunningProduct",
    "WITNESS_MARGIN",
    "best_products",
    "polytope_norm",
    "quadratic_norm",
]

#: Upper-bound methods of :func:`jsr`.
METHODS: tuple[str, ...] = ("auto", "polytope", "quadratic")
#: Products of one length the default quadratic norm is built on (at most).
_DEFAULT_LIFTED = 64
#: Candidates the invariant-polytope algorithm tries (each failure gives a better one).
_MAX_CANDIDATES = 20
#: Single matrices joined with the best product of the search (at most this many).
_JOIN_SINGLES = 64


def _power_of_two_scale(A: np.ndarray) -> int:
    """Exponent ``e`` with ``max |A| · 2^{-e}`` in ``[1/2, 1)``; ``0`` if that is not exact."""
    top = float(np.abs(A).max())
    if top == 0.0:
        return 0
    e = math.frexp(top)[1]
    return e if np.array_equal(np.ldexp(np.ldexp(A, -e), e), A) else 0


@dataclass(frozen=True, eq=False)
class JSRBracket:
    """Result of :func:`jsr`: ``lower ≤ JSR(matrices) ≤ upper``.

    Attributes
    ----------
    lower : float
        ``ρ(Π)^{1/k}`` of the witness product (a proven lower bound up to the rounding of one
        eigenvalue computation).
    upper : float
        Certified upper bound, recomputed from ``certificate`` without any solver.
    witness : tuple of int
        Index sequence of the witness product (first index applied first).
    product : ndarray
        The witness product ``A_{s_k} ⋯ A_{s_1}``.
    certificate : PolytopeNorm or QuadraticNorm
        The extremal-norm certificate of ``upper``.
    method : str
        ``"polytope"`` or ``"quadratic"``.
    exact : bool
        Whether the invariant-polytope algorithm terminated with the witness as the
        spectrum-maximising product: then ``JSR = lower`` and ``upper`` differs from it only by
        the rounding margin of the check.
    matrices : ndarray, shape (m, n, n)
        The family (read-only).
    scale : int
        The certificate is for ``matrices · 2^{-scale}`` (an exact power-of-two rescaling to
        entries of order 1; ``0`` when none was needed or it would not be exact).

    Examples
    --------
    >>> r = jsr([[[1.0, 1.0], [0.0, 1.0]], [[1.0, 0.0], [1.0, 1.0]]])
    >>> r.exact, round(r.lower, 9), r.upper - r.lower < 1e-9   # the golden ratio
    (True, 1.618033989, True)
    >>> r.verify()
    True
    """

    lower: float
    upper: float
    witness: tuple[int, ...]
    product: np.ndarray
    certificate: PolytopeNorm | QuadraticNorm
    method: str
    exact: bool
    matrices: np.ndarray
    scale: int = 0

    @property
    def width(self) -> float:
        """Relative width ``upper / lower − 1`` (``inf`` when ``lower = 0``)."""
        return self.upper / self.lower - 1.0 if self.lower > 0 else math.inf

    def verify(self) -> bool:
        """Recompute both ends from the stored data, without any solver.

        Checks that the certificate bounds the JSR by at most ``upper`` and that the witness
        sequence reproduces ``lower`` (to a relative ``1e-9``).
        """
        scaled = np.ldexp(self.matrices, -self.scale)
        up = math.ldexp(self.certificate.bound(scaled), self.scale)
        lo = math.ldexp(product_rate(scaled, self.witness), self.scale)
        return bool(up <= self.upper and abs(lo - self.lower) <= 1e-9 * max(self.lower, 1e-300)
                    and self.lower <= self.upper)

    def __repr__(self) -> str:
        seq = self.witness if len(self.witness) <= 12 else (
            f"{self.witness[:12]}... (length {len(self.witness)})")
        return (
            f"JSRBracket(lower={directed(self.lower, 10, up=False)}, "
            f"upper={directed(self.upper, 10, up=True)}, method={self.method!r}"
            f", exact={self.exact}, witness={seq})"
        )

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready summary (with the certificate's data)."""
        return {"lower": self.lower, "upper": self.upper, "witness": list(self.witness),
                "method": self.method, "exact": self.exact, "width": self.width,
                "scale": self.scale, "certificate": self.certificate.to_dict()}


# --------------------------------------------------------------------------------------------
# entry point
# --------------------------------------------------------------------------------------------
def _polytope_candidates(
    A: np.ndarray, seq: tuple[int, ...], lower: float, max_vertices: int
) -> tuple[PolytopeNorm | None, tuple[int, ...], float]:
    """Invariant polytopes from ``seq``; a better product found on the way replaces it."""
    if not grown_as_hull(A.shape[1], A.shape[0]):
        return invariant_polytope(A, seq, max_vertices), seq, lower
    for _ in range(_MAX_CANDIDATES):
        poly, better = hull_polytope(A, seq, max_vertices=max_vertices)
        if better is None:
            return poly, seq, lower
        rate = product_rate(A, better)
        if not rate > lower:
            break
        seq, lower = better, rate
    return None, seq, lower


def jsr(
    matrices: Any,
    *,
    method: str = "auto",
    candidate: Sequence[int] | None = None,
    max_length: int = 16,
    lift: int | None = None,
    max_vertices: int = 20000,
) -> JSRBracket:
    """Bracket the joint spectral radius of a finite set of matrices.

    Parameters
    ----------
    matrices : array_like, shape (m, n, n)
        The family ``Σ`` (a single ``n × n`` matrix is a family of one).
    method : {"auto", "polytope", "quadratic"}, optional
        Upper-bound certificate. ``"auto"`` tries the invariant polytope first and falls back
        to the quadratic norm if it does not close (or certifies a larger bound).
    candidate : sequence of int, optional
        Index sequence of a product believed to be spectrum-maximising; used as the starting
        point of the polytope algorithm when it is at least as good as the search's product.
    max_length : int, optional
        Longest product examined by the lower-bound search.
    lift : int, optional
        Length of the products the quadratic norm is built on; default the largest ``k ≤ 6``
        with ``m^k ≤ 64``. At most 65 536 products are accepted; beyond 64 the inequalities
        are imposed by cutting planes.
    max_vertices : int, optional
        Largest polytope tried before the polytope algorithm gives up.

    Returns
    -------
    JSRBracket

    Raises
    ------
    DimensionError
        If ``matrices`` is not a non-empty set of square matrices of one size.
    InputError
        On invalid options.

    Examples
    --------
    >>> r = jsr([[[0.5, 0.0], [0.0, -0.2]]])   # one matrix: its spectral radius
    >>> round(r.lower, 12), r.upper < 0.5 * (1 + 1e-5), r.method
    (0.5, True, 'quadratic')
    """
    A = as_family(matrices)
    check_options(method, "method", METHODS)
    max_length = check_count(max_length, "max_length", minimum=1, maximum=64)
    max_vertices = check_count(max_vertices, "max_vertices", minimum=1, maximum=10**5)
    m, n, _ = A.shape
    if lift is None:
        lift = max([1] + [k for k in range(1, 7) if m**k <= _DEFAULT_LIFTED])
    lift = check_count(lift, "lift", minimum=1, maximum=16)
    if m**lift > MAX_LIFT_PRODUCTS:
        raise InputError(f"lift = {lift} gives {m}^{lift} products; at most "
                         f"{MAX_LIFT_PRODUCTS} are accepted")
    scale = _power_of_two_scale(A)
    original, A = A, np.ldexp(A, -scale)  # exact: entries of order 1 whatever the input's size
    lower, seq = best_products(A, max_length=max_length)
    # joins of the best product with the single matrices can beat every product searched
    lower, seq = best_concatenation(A, [seq, *((i,) for i in range(min(m, _JOIN_SINGLES)))])
    if candidate is not None:
        cand = primitive(check_sequence(candidate, m, "candidate"))
        rc = product_rate(A, cand)
        if rc >= lower * (1 - 1e-12):
            lower, seq = rc, cand
    if lower == 0.0:
        # every product found is nilpotent: fall back to the norm bound alone
        method = "quadratic"
    cert: PolytopeNorm | QuadraticNorm | None = None
    upper, used, exact = math.inf, "quadratic", False
    if method in ("auto", "polytope") and lower > 0:
        poly, seq, lower = _polytope_candidates(A, seq, lower, max_vertices)
        if poly is not None:
            upper, cert, used, exact = poly.bound(A), poly, "polytope", True
    if cert is None or (method == "auto" and upper > lower * (1 + 1e-6)):
        if method == "polytope" and cert is None:
            raise SolverError(
                "the invariant-polytope algorithm did not close within max_vertices = "
                f"{max_vertices} (candidate {seq} may not be spectrum-maximising, or its leading "
                "eigenvalue is complex); use method='quadratic' or 'auto'"
            )
        q = quadratic_certificate(A, lift, lower)
        up = q.bound(A)
        if up < upper:
            upper, cert, used, exact = up, q, "quadratic", False
    assert cert is not None
    upper = math.ldexp(max(upper, lower), scale)
    if 0.0 < upper < sys.float_info.min:  # a subnormal result may have been rounded down
        upper = math.nextafter(upper, math.inf)
    with np.errstate(over="ignore"):  # a witness product beyond the float range is inf
        witness_product = np.ldexp(product(A, seq), scale * len(seq))
    return JSRBracket(lower=math.ldexp(lower, scale), upper=upper, witness=seq,
                      product=read_only(witness_product, dtype=None), certificate=cert,
                      method=used, exact=exact, matrices=read_only(original, dtype=None),
                      scale=scale)
