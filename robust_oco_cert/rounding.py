"""Floating-point rounding bounds shared by every certified computation.

``u = 2^-53`` is the unit roundoff of IEEE double precision and
``gamma_n = n u / (1 - n u)`` bounds the relative error of ``n`` rounded operations
(N. J. Higham, *Accuracy and Stability of Numerical Algorithms*, 2nd ed., SIAM 2002, Lemma 3.1).
"""

from __future__ import annotations

import math
from decimal import ROUND_CEILING, ROUND_FLOOR, Decimal
from typing import Any

import numpy as np

from .exceptions import NumericalError

__all__ = ["UNIT_ROUNDOFF", "gamma_n", "round_up", "directed"]

#: Unit roundoff ``u`` of IEEE double precision.
UNIT_ROUNDOFF = 2.0**-53


def gamma_n(n: Any) -> Any:
    """Higham's ``gamma_n = n u / (1 - n u)`` (elementwise for an array of counts).

    Raises
    ------
    NumericalError
        If ``n u >= 1/2``, where the bound is no longer meaningful.

    Examples
    --------
    >>> gamma_n(2) == 2 * UNIT_ROUNDOFF / (1 - 2 * UNIT_ROUNDOFF)
    True
    """
    nu = np.asarray(n, dtype=float) * UNIT_ROUNDOFF
    if np.any(nu >= 0.5):
        raise NumericalError(f"rounding-error bound undefined for n = {np.max(n)} operations")
    out = nu / (1.0 - nu)
    return float(out) if out.ndim == 0 else out


def round_up(x: Any, ulps: int = 4) -> np.ndarray:
    """``x`` moved ``ulps`` floating-point steps towards ``+inf`` (a safe upper bound).

    Examples
    --------
    >>> bool(round_up(1.0, 1) > 1.0)
    True
    """
    out = np.asarray(x, dtype=float)
    for _ in range(ulps):
        out = np.nextafter(out, np.inf)
    return out


def directed(x: float, digits: int, *, up: bool) -> str:
    """``x`` to ``digits`` significant digits, rounded up or down (not to nearest).

    For printing bounds: a lower end is shown rounded down, an upper end rounded up. The
    rounding is done on the exact decimal value of ``x``, so the printed number is never on the
    wrong side of it.

    Examples
    --------
    >>> directed(1.5941754554846561, 10, up=True), directed(1.5941754554846561, 10, up=False)
    ('1.594175456', '1.594175455')
    >>> directed(0.1, 3, up=True), directed(0.1, 3, up=False)  # 0.1 is 0.1000000000000000055...
    ('0.101', '0.1')
    """
    if not math.isfinite(x) or x == 0.0:
        return f"{x:.{digits}g}"
    exact = Decimal(x)
    step = Decimal(1).scaleb(exact.adjusted() - digits + 1)
    v = exact.quantize(step, rounding=ROUND_CEILING if up else ROUND_FLOOR)
    mantissa, e, exponent = f"{v:.{digits}g}".partition("e")
    if "." in mantissa:  # trailing zeros dropped, as the float "g" format does
        mantissa = mantissa.rstrip("0").rstrip(".")
    return mantissa + e + exponent
