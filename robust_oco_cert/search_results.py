"""The results of the certificate searches: the largest certified ``beta``, the known-Delta bound.

:class:`BetaResult` is what :func:`~robust_oco_cert.search.max_beta` returns (either norm, any
structure), :class:`KnownDeltaResult` what :func:`~robust_oco_cert.search.known_delta_beta`
returns; both carry the certified value ``beta``, the top of the bracket ``beta_upper`` and the
norm bounds they were computed from.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

from ._json import jsonable
from .certificate import CERTIFIED, Certificate
from .hinf import HinfBound
from .norms import NormBound

__all__ = ["BetaResult", "KnownDeltaResult"]


@dataclass(frozen=True, eq=False)
class BetaResult:
    """Largest ``beta`` that Theorem 2 certifies, with its bracket (either norm).

    Attributes
    ----------
    status : {"certified", "not certified"}
    reason : str
        Why (or how) it is (not) certified.
    beta : float
        Certified; ``nan`` when nothing is certifiable.
    beta_upper : float
        Top of the bracket, from the lower bounds of ``N``: no certificate of this form can
        exceed it. ``nan`` where it is not proven (l2).
    delta : float
        The uncertainty bound (largest block bound when structured).
    norm : {"linf", "l2"}
    d_scales : tuple of float
        One D-scale per block of ``Gamma`` at the certified ``beta`` (last, ``M_LTV``, is 1).
    certificate : Certificate or None
        Verified certificate at ``beta``.
    binding_rows : tuple of str
        l-inf, one block: rows of ``P~11`` whose scaled sums are within ``1e-6`` of the maximum.
    method : str
        How ``beta`` was found (``"perron"``, ``"lp"``, ``"bisection"``, ``"kyp-lmi"``).
    beta_step : float
        The bound to impose on every ``M_t``: ``beta`` (row sums, Theorem 3) in l-inf,
        ``beta / sqrt(H)`` (spectral norm) in l2.
    beta_infeasible : float
        l2: smallest tested ``beta`` at which the SDP found no certificate (the solver's claim,
        not certified); ``nan`` in l-inf.
    norm_bound : NormBound, HinfBound or None
        The norm bounds used: of ``P11`` (l-inf), of the scaled ``P~11`` (l2).
    solver : str or None
        The cvxpy solver used (``None`` for the solver-free methods).

    Examples
    --------
    >>> from robust_oco_cert import build_lft, max_beta
    >>> res = max_beta(build_lft((0.9, 0.1), 0.15), delta=7.33)
    >>> res.status, round(res.beta, 6), res.beta <= res.beta_upper
    ('certified', 0.052996, True)
    >>> res.binding_rows, res.certificate.certified
    (('p[0]', 'w_hat[0]'), True)
    """

    status: str
    reason: str
    beta: float
    beta_upper: float
    delta: float
    norm: str
    d_scales: tuple[float, ...]
    certificate: Certificate | None
    binding_rows: tuple[str, ...]
    method: str
    beta_step: float = math.nan
    beta_infeasible: float = math.nan
    norm_bound: NormBound | HinfBound | None = field(default=None, repr=False)
    solver: str | None = None

    @property
    def certified(self) -> bool:
        """Whether a ``beta`` was certified."""
        return self.status == CERTIFIED

    def to_dict(self) -> dict[str, Any]:
        """Plain-Python representation (JSON-ready)."""
        return jsonable({
            "status": self.status, "reason": self.reason, "beta": self.beta,
            "beta_upper": self.beta_upper, "delta": self.delta, "norm": self.norm,
            "d_scales": list(self.d_scales), "binding_rows": list(self.binding_rows),
            "method": self.method, "beta_step": self.beta_step,
            "beta_infeasible": self.beta_infeasible,
            "certificate": None if self.certificate is None else self.certificate.to_dict(),
        })


@dataclass(frozen=True, eq=False)
class KnownDeltaResult:
    """``beta*_known = 1 / ||T_{w_hat <- u_oco}||`` for the loop with the true plant.

    ``beta`` is certified (from the upper bound of the norm, times ``1 - strictness``);
    ``beta_upper`` is from the lower bound. Small gain is exact for causal LTV operators of
    gain ``<= beta`` (Khammash-Pearson in l-inf): above ``beta_upper`` some such operator
    destabilises the loop; the OCO gains are a smaller class, whose boundary may lie higher.

    Attributes
    ----------
    beta, beta_upper : float
    norm : {"linf", "l2"}
    norm_bound : NormBound or HinfBound
        The bracket of ``||T||`` (induced l-inf, or H-infinity).
    loop_spectral_radius : float
        Spectral radius of the true loop under the baseline.
    uncertainty : DiscreteSystem or None
        The known ``Δ`` the bound is for; a safety filter built from this result recomputes
        ``‖T‖`` for the wrapped controller's loop with it.

    Examples
    --------
    >>> from robust_oco_cert import known_delta_beta, lai_seiler
    >>> ex = lai_seiler()
    >>> kd = known_delta_beta(ex.lft(), ex.Delta)
    >>> round(kd.norm_bound.upper, 6), round(kd.loop_spectral_radius, 6)   # ||T||, rho
    (0.848258, 0.958656)
    """

    beta: float
    beta_upper: float
    norm: str
    norm_bound: NormBound | HinfBound = field(repr=False)
    loop_spectral_radius: float
    uncertainty: Any = field(default=None, repr=False)

    @property
    def certified(self) -> bool:
        """Always ``True``: a known-Delta bound is a proof whenever it is returned."""
        return True

    def to_dict(self) -> dict[str, Any]:
        """Plain-Python representation."""
        return jsonable({
            "norm": self.norm, "beta": self.beta, "beta_upper": self.beta_upper,
            "T_norm_lower": self.norm_bound.lower, "T_norm_upper": self.norm_bound.upper,
            "loop_spectral_radius": self.loop_spectral_radius,
        })
