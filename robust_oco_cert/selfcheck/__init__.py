"""Soundness campaign: random interconnections attacked with independent checks.

Each *case* is a random OCO interconnection ``P`` (paper Section III-A) drawn from one of the
:data:`CATEGORIES`, and is put through every claim the toolkit makes about it:

1. **Norm bounds.** ``linf_induced_norm(P11)`` must bracket the entrywise l1 norms ``N`` of the
   impulse response. The truth comes from :func:`truth_bracket`, code that shares nothing with
   :mod:`~robust_oco_cert.norms`: the impulse response summed in extended precision
   (``numpy.longdouble``) over a much longer horizon, plus a crude but safe tail from norms of
   matrix powers (no Lyapunov/Stein equation), plus a first-order rounding allowance.
2. **Three methods agree.** ``max_beta`` with ``method="perron"``, ``"bisection"`` and ``"lp"``
   (cvxpy; Clarabel unless another solver is configured) give the same ``beta`` to a relative
   :data:`METHOD_RTOL`; solver failures are counted apart.
3. **The certificate is true.** With the truth bracket of ``N``, the certificate's D-scales and
   ``beta`` give ``||P~11|| < 1`` (it is *proven false* if even the lower truth bound gives
   ``>= 1``); the certified ``beta`` does not exceed the largest ``beta`` that Theorem 2 allows
   for the true ``N``, and the top of the bracket is not below it (independent closed form,
   :func:`theorem2_beta`).
4. **verify().** ``Certificate.verify`` accepts the genuine certificate (also after a JSON round
   trip) and rejects tampered ones: a ``beta`` that no certificate of this form can reach, the
   same with ``N_upper`` scaled down so that the stored data look consistent, the same forged as
   a JSON file with a recomputed digest; a JSON text altered without its digest must not parse.
5. **Closed loop.** At the certified ``beta`` (and at ``0.9 beta``, where the bound below is
   tighter) the physical loop -- plant, estimator and baseline written out from their matrices,
   not from ``P`` -- is simulated with random uncertainties ``||Delta||_{inf->inf} <= delta``
   (static, FIR, IIR scaled by its certified upper bound, signed delays) and adversarial LTV
   gain sequences ``||M_t||_{inf->inf} <= beta`` (random on the boundary of the ball, bang-bang,
   greedy sign patterns, resonant square waves) with ``||d||_inf <= 1``. Small gain gives an a
   priori bound: with ``zeta = D^{-1} [p; w_hat]`` and ``gamma = ||P~11|| < 1``,
   ``||zeta||_inf <= ||D^{-1} P12||_{inf->inf} ||d||_inf / (1 - gamma)`` (Theorem 2's proof, on
   truncated signals). A run **diverges** if ``p`` or ``w_hat`` becomes non-finite or exceeds
   that bound. Lightly damped cases run ten times longer.
6. **Known Delta.** For one of those uncertainties, ``known_delta_beta`` must be true against
   the truth of ``||T_{w_hat <- u_oco}||``, its bracket top must not be below the robust beta
   (the robust certificate covers every LTV operator of that gain, and above ``1/||T||`` one
   destabilises the loop: Khammash-Pearson), and the loop with that ``Delta`` at the known-Delta
   beta must respect ``||w_hat|| <= ||T_{w_hat <- d}|| ||d|| / (1 - beta ||T||)``.

Every third case also checks the per-row tail bounds (``tail="per_row"``) against the truth.

Cases of the ``jsr`` category check the exact boundary instead (1-6 do not apply):
:func:`~robust_oco_cert.boundary.stability_boundary` on a small loop with a known ``Delta(z)``
against a brute-force search over every vertex product up to period 12 in the loop written
from its definitions (:func:`~robust_oco_cert.selfcheck.truth.brute_force_rate`): no product
may diverge at the certified ``beta`` (or half of it), the witness must diverge in that loop,
``verify()`` must accept the bracket and reject a ``beta`` raised above the witness.

A case the toolkit declines with a clean :class:`~robust_oco_cert.exceptions.HorizonError` or
:class:`~robust_oco_cert.exceptions.NumericalError` (lightly damped or very non-normal systems)
is counted as *declined*, never as a violation; any other exception is an *error* (a finding).

Campaigns accept any :class:`concurrent.futures.Executor` (``executor=``): a process pool here,
``distributed.Client(...).get_executor()`` on a Dask cluster. Cases are seeded from
``(seed, category, index)`` only, so the results do not depend on the executor.

Examples
--------
>>> rep = run_campaign(1, categories=("siso",), options=CampaignOptions(closed_loop=False))
>>> rep.ok, rep.summary()["siso"]["cases"]
(True, 1)
"""

from .attacks import closed_loop_runs
from .campaign import run_campaign, run_case
from .cases import generate_case
from .results import (
    ALL_CATEGORIES,
    CATEGORIES,
    METHOD_RTOL,
    CampaignOptions,
    CampaignReport,
    CaseResult,
    CaseSpec,
    case_spec,
)
from .truth import TruthBracket, structured_truth_bracket, theorem2_beta, truth_bracket

__all__ = [
    "CATEGORIES",
    "ALL_CATEGORIES",
    "METHOD_RTOL",
    "CampaignOptions",
    "CaseSpec",
    "case_spec",
    "CaseResult",
    "CampaignReport",
    "TruthBracket",
    "truth_bracket",
    "structured_truth_bracket",
    "theorem2_beta",
    "generate_case",
    "run_case",
    "run_campaign",
    "closed_loop_runs",
]
