"""Adversarial validation of β certificates: admissible LTV gain sequences in the true loop.

A certificate says that every gain sequence ``M_t`` with ``‖M_t‖_{∞→∞} ≤ β`` (eq.
constraint-set) keeps the loop of the true plant ``G (I + Δ)`` stable. :func:`validate_certificate`
tries to break that claim: it closes the loop of :func:`robust_oco_cert.lft.closed_loop_with_delta`
(``Δ`` absorbed, ``T = T_{ŵ←u^{oco}}``) with adversarial sequences of the class the OCO
controller can produce — an ``H``-tap FIR with time-varying coefficients,
``u^{oco}_t = Σ_{i=0}^{H-1} M_t^{[i]} ŵ_{t−i}`` (eq. oco-control), memoryless when ``H = 1`` — and
looks for one that diverges. Above the certified β it searches for the smallest β at which one
does, and reports the witness.

Verdicts rest on spectral radii, not on a growth threshold: a run *diverges* when the periodic
admissible sequence taken from it (one period of its pattern, or its gains over the second half
of the horizon, repeated) has a one-period product with ``ρ(Π) > 1``, by the floating-point
spectral radius with the margin :data:`~robust_oco_cert.matrix_products.WITNESS_MARGIN` (a
found divergence); the simulated growth rate is reported as observed only. The smallest
diverging β of the search is where the witness's periodic product becomes marginal,
``ρ(Π(β)) = 1``, bracketed by bisection (:func:`robust_oco_cert.boundary.marginal_beta`) on a
*proven* lower bound of the rate (:func:`robust_oco_cert.matrix_products.proven_rate`): the
divergence at its upper end is proven (``BoundarySearch.proven``). The floating-point rate is
used, and the result says so, only when no bound can be proven. Finding no divergence proves
nothing; :func:`robust_oco_cert.boundary.stability_boundary` certifies stability for a known ``Δ``.

The adversarial families and the augmented loop are in :mod:`robust_oco_cert.adversaries`,
the result types in :mod:`robust_oco_cert.validation_results`; the references (Khammash &
Pearson on the ℓ∞ small-gain boundary, Jungers on the joint spectral radius) are in
:mod:`robust_oco_cert.adversaries`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from ._validation import check_nonnegative, check_options, check_positive, read_only
from .adversaries import (
    DWELLS,
    FAMILIES,
    HALF_PERIODS,
    AugmentedLoop,
    augment_loop,
    diverging,
    make_families,
    period_rate,
    proven_period_rate,
    run_families,
    run_periods,
)
from .boundary import marginal_beta
from .exceptions import InputError
from .lft import Estimator, Interconnection, build_lft, closed_loop_with_delta
from .matrix_products import WITNESS_MARGIN
from .oco import MAX_H
from .validation_results import AdversarialRuns, BoundarySearch, CertificateValidation, Witness

__all__ = [
    "FAMILIES",
    "DWELLS",
    "HALF_PERIODS",
    "AdversarialRuns",
    "Witness",
    "BoundarySearch",
    "CertificateValidation",
    "validate_certificate",
]

#: Geometric factor of the search's bracketing sweep.
_SEARCH_FACTOR = 1.5
#: Largest horizon, number of runs per family and number of enumerated products accepted
#: (beyond them the arrays or the enumeration would not fit in memory or time).
MAX_T = 10**7
MAX_RUNS = 10**5
MAX_PRODUCTS = 10**6


# --------------------------------------------------------------------------------------------
# entry point
# --------------------------------------------------------------------------------------------
class _Evaluator:
    """Runs every family on every plant at a given β, reproducibly from one integer seed."""

    def __init__(
        self, loops: list[AugmentedLoop], families: tuple[str, ...], T: int, n_random: int,
        n_periodic: int, max_products: int, seed: int,
    ) -> None:
        self.loops, self.families, self.T = loops, families, T
        self.n_random, self.n_periodic, self.max_products = n_random, n_periodic, max_products
        self.seed = seed

    def _families(self, k: int, loop: AugmentedLoop, beta: float, rng: np.random.Generator
                  ) -> list[Any]:
        fams = make_families(loop, beta, self.families, self.n_random, self.n_periodic,
                             self.max_products, rng)
        return [f for f in fams if not f.feedback] + [f for f in fams if f.feedback]

    def runs(self, beta: float) -> AdversarialRuns:
        plant, family, label, rates, exact, period = [], [], [], [], [], []
        for k, loop in enumerate(self.loops):
            rng = np.random.default_rng([self.seed, k])
            fams = self._families(k, loop, beta, rng)
            r, ex, _, _ = run_families(loop, fams, self.T, rng)
            rates.append(r)
            exact.append(ex)
            period.append(run_periods(fams, self.T))
            for f in fams:
                plant += [loop.name] * f.n
                family += [f.name] * f.n
                label += list(f.labels)
        ex = np.concatenate(exact)
        return AdversarialRuns(
            beta=beta, plant=tuple(plant), family=tuple(family), label=tuple(label),
            growth_rate=read_only(np.concatenate(rates)), exact_rate=read_only(ex),
            period=read_only(np.concatenate(period), dtype=None),
            diverged=read_only(diverging(ex), dtype=None), T=self.T,
        )

    def witness(self, runs: AdversarialRuns) -> Witness:
        """Re-simulate the worst run of ``runs`` (same seed) and record its gains."""
        w = runs.worst
        k = [lp.name for lp in self.loops].index(runs.plant[w])
        offset = runs.plant.index(runs.plant[w])
        loop = self.loops[k]
        rng = np.random.default_rng([self.seed, k])
        fams = self._families(k, loop, runs.beta, rng)
        rate, _, rec, logn = run_families(loop, fams, self.T, rng, record=w - offset)
        assert rec is not None and logn is not None
        p = int(runs.period[w])
        return Witness(
            beta=runs.beta, plant=runs.plant[w], family=runs.family[w], label=runs.label[w],
            growth_rate=float(rate[w - offset]), period=p,
            exact_rate=period_rate(loop, rec[self.T - p:]), gains=read_only(rec),
            log_norm=read_only(logn),
        )

    def marginal(self, witness: Witness) -> tuple[float, float, bool]:
        """Bracket the ``β`` at which the witness's period, rescaled, has ``ρ(Π) = 1``.

        Every family's gains are ``β`` times a sequence of unit norm, so the witness's period
        scaled to ``b`` is admissible at ``b``; at ``b = 0`` the product is a power of the
        stable baseline loop. Returns ``(lo, hi, proven)``: ``proven`` when the divergence at
        ``hi`` is proven (:func:`~robust_oco_cert.adversaries.proven_period_rate`), else the
        floating-point rate with the margin :data:`~robust_oco_cert.matrix_products.
        WITNESS_MARGIN` was used (a long or ill-conditioned period).
        """
        loop = self.loops[[lp.name for lp in self.loops].index(witness.plant)]
        unit = witness.period_gains / witness.beta

        def proven(b: float) -> float:  # with the margin for the rounding of the loop matrices
            return proven_period_rate(loop, b * unit) / (1.0 + WITNESS_MARGIN)

        def found(b: float) -> float:  # floating-point rate, with the margin
            return math.exp(period_rate(loop, b * unit)) / (1.0 + WITNESS_MARGIN)

        if proven(witness.beta) > 1.0:
            return (*marginal_beta(proven, 0.0, witness.beta), True)
        return (*marginal_beta(found, 0.0, witness.beta), False)


def _search(
    ev: _Evaluator, beta: float, at_beta: AdversarialRuns, beta_start: float, beta_max: float,
    rtol: float,
) -> BoundarySearch:
    evals: list[tuple[float, float, str]] = []
    cache: dict[float, AdversarialRuns] = {beta: at_beta}

    def run(b: float) -> AdversarialRuns:
        if b not in cache:
            cache[b] = ev.runs(b)
        r = cache[b]
        w = r.worst
        evals.append((b, r.max_exact_rate, f"{r.family[w]}: {r.label[w]}"))
        return r

    lo, hi = 0.0, None
    b = max(beta, beta_start)
    r = run(b)
    if r.any_diverged:
        hi = b
        while b > 0:
            b = b / _SEARCH_FACTOR if b > 1e-3 * beta_start else 0.0
            if not run(b).any_diverged:
                lo = b
                break
            hi = b
    else:
        lo = b
        while b < beta_max:
            b = min(b * _SEARCH_FACTOR, beta_max)
            if run(b).any_diverged:
                hi = b
                break
            lo = b
    if hi is None:
        return BoundarySearch(lower=lo, upper=None, marginal=None, witness=None,
                              evaluations=tuple(evals), beta_max=beta_max)
    while hi - lo > rtol * hi:
        mid = 0.5 * (lo + hi)
        if run(mid).any_diverged:
            hi = mid
        else:
            lo = mid
    witness = ev.witness(cache[hi])
    m_lo, m_hi, proven = ev.marginal(witness)
    lower = max([b for b, c in cache.items() if not c.any_diverged and b < m_hi], default=0.0)
    return BoundarySearch(lower=lower, upper=m_hi, marginal=m_lo, witness=witness,
                          evaluations=tuple(evals), beta_max=beta_max, proven=proven)


def _check_int(value: Any, name: str, minimum: int, maximum: int | None = None) -> int:
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < minimum:
        raise InputError(f"{name} must be an integer >= {minimum}; found {value!r}")
    if maximum is not None and value > maximum:
        raise InputError(f"{name} = {value} is too large (at most {maximum})")
    return int(value)


def validate_certificate(
    plant: Any,
    K: Any = None,
    *,
    beta: float,
    uncertainty: Any = None,
    delta: float | None = None,
    H: int = 1,
    estimator: Estimator | None = None,
    T: int = 3000,
    n_random: int = 28,
    n_periodic: int = 8,
    max_products: int = 4096,
    families: Sequence[str] = FAMILIES,
    seed: int | np.random.Generator = 0,
    search_above: bool = True,
    beta_max: float | None = None,
    search_rtol: float = 2e-3,
    controllers: Sequence[Any] = (),
) -> CertificateValidation:
    """Try to destabilise the true loop with admissible gain sequences ``‖M_t‖_{∞→∞} ≤ β``.

    Simulates the families of the module docstring at ``beta`` on the loop of the true plant
    (``G (I + Δ)``, baseline ``K``, estimator ``E``, ``M_LTV`` an ``H``-tap FIR), and optionally
    searches for the smallest β at which one of them diverges.

    Parameters
    ----------
    plant : tuple (A, B), DiscreteSystem, StateSpace, dlti or Interconnection
        Nominal plant ``x+ = A x + B v`` whose output is its state
        (:func:`~robust_oco_cert.systems.as_plant`); or an :class:`Interconnection`, with
        ``K`` and ``estimator`` omitted.
    K : array_like or system
        Baseline (static ``K`` or ``K(z)``, see :func:`robust_oco_cert.lft.build_lft`).
    beta : float
        The β to validate (finite, ``≥ 0``), e.g. a certified one.
    uncertainty : system, optional
        The true uncertainty ``Δ(z)`` (``nu × nu``), absorbed into the plant.
    delta : float, optional
        Without ``uncertainty``: validate against the static uncertainties ``Δ = +δ I`` and
        ``−δ I`` (two plants). Give ``uncertainty`` or ``delta``, not both; with neither, the
        nominal plant.
    H : int, optional
        FIR length of the gains (the OCO controller's ``H``).
    estimator : Estimator, optional
        ``E(z)`` (default the one-step estimator, eq. what).
    T : int, optional
        Horizon of each run (``≥ 100``).
    n_random : int, optional
        Runs of each random family (``"random"``, the random part of ``"bang_bang"``,
        ``"vertex"``).
    n_periodic : int, optional
        Periodic sequences kept by the ``"periodic"`` family.
    max_products : int, optional
        Budget of vertex products enumerated by the ``"periodic"`` family (per length).
    families : sequence of str, optional
        Subset of :data:`FAMILIES`.
    seed : int or numpy.random.Generator, optional
        Source of randomness (a Generator is drawn from once); equal seeds give equal results.
    search_above : bool, optional
        Also search for the smallest diverging β. The search starts at
        ``max(beta, 1/upper(‖T‖))`` — below the certified lower end of ``β*_known`` the
        small-gain theorem rules out every destabilising operator — sweeps up by factors of 1.5
        until a run diverges (or down, should one diverge at the start, which would contradict
        the small-gain theorem), then bisects to ``search_rtol``. The witness's period is then
        rescaled down to where its product becomes marginal, ``ρ(Π(β)) = 1`` (bisection to
        rounding): ``search.upper`` is the smallest β found at which an admissible periodic
        sequence diverges.
    beta_max : float, optional
        Largest β the search tests; default ``20 max(beta, 1/‖T‖_{∞→∞})``.
    search_rtol : float, optional
        Relative width at which the bisection stops.
    controllers : sequence of controller-protocol objects, optional
        Learners (:mod:`robust_oco_cert.learners`: RLS, LMS, OCO, your own) to run on every
        plant behind a :class:`~robust_oco_cert.safety_filter.SafetyFilter` at ``beta``, with a
        seeded uniform disturbance in ``[−1, 1]`` for ``T`` steps, through
        :func:`robust_oco_cert.simulate.simulate` (``learner_runs``). Their ``H`` must be the
        ``H`` validated and their plant the nominal plant. Their gains adapt to the run, so
        what the simulation shows is observed (``observed_diverged``, the simulator's
        threshold); the verdict ``diverged`` is exact, on the filtered gains of the second
        half of the run repeated periodically (``exact_rate`` as for the families).

    Returns
    -------
    CertificateValidation

    Raises
    ------
    InputError
        On invalid values (``beta < 0``, NaN, both ``Delta`` and ``delta``, unknown families).
    DimensionError
        On inconsistent shapes.
    UnstableSystemError
        If the baseline does not stabilise a plant (no certificate can hold there).

    Examples
    --------
    >>> from robust_oco_cert.examples import lai_seiler
    >>> ex = lai_seiler()
    >>> v = validate_certificate(ex.plant, ex.K, beta=1.0, uncertainty=ex.Delta, T=600,
    ...                          search_above=False)
    >>> v.passed, round(v.beta_known[0], 4)
    (True, 1.1789)
    """
    beta = check_nonnegative(beta, "beta")
    H = _check_int(H, "H", 1, MAX_H)
    T = _check_int(T, "T", 100, MAX_T)
    n_random = _check_int(n_random, "n_random", 1, MAX_RUNS)
    n_periodic = _check_int(n_periodic, "n_periodic", 1, MAX_RUNS)
    max_products = _check_int(max_products, "max_products", 1, MAX_PRODUCTS)
    if not isinstance(search_above, bool):
        raise InputError(f"search_above must be True or False; found {search_above!r}")
    search_rtol = check_positive(search_rtol, "search_rtol")
    fams = tuple(families) if not isinstance(families, str) else (families,)
    if not fams:
        raise InputError("families must name at least one family")
    for f in fams:
        check_options(f, "families", FAMILIES)
    fams = tuple(f for f in FAMILIES if f in fams)
    if isinstance(plant, Interconnection):
        if K is not None or estimator is not None:
            raise InputError("with an Interconnection, K and estimator must be omitted")
        lft = plant
    else:
        if K is None:
            raise InputError("K is required unless plant is an Interconnection")
        lft = build_lft(plant, K, estimator=estimator)
    nu = lft.nu
    if uncertainty is not None and delta is not None:
        raise InputError("give uncertainty (the true Delta(z)) or delta (static +-delta I), "
                         "not both")
    if uncertainty is not None:
        plants = [("true", uncertainty)]
    elif delta is not None:
        dl = check_nonnegative(delta, "delta")
        plants = [("+delta", dl * np.eye(nu)), ("-delta", -dl * np.eye(nu))]
    else:
        plants = [("nominal", np.zeros((nu, nu)))]
    bmax = None if beta_max is None else check_positive(beta_max, "beta_max")
    if search_above and bmax is not None and bmax <= beta:
        raise InputError(f"beta_max must exceed beta = {beta!r}; found {bmax!r}")
    if isinstance(seed, np.random.Generator):
        seed_int = int(seed.integers(0, 2**63 - 1))
    else:
        seed_int = _check_int(seed, "seed", 0)
    loops = [augment_loop(name, closed_loop_with_delta(lft, D), H) for name, D in plants]
    learner_runs = _learner_runs(controllers, lft, plants, loops, beta, H, T, seed_int)
    ev = _Evaluator(loops, fams, T, n_random, n_periodic, max_products, seed_int)
    at_beta = ev.runs(beta)
    witness = ev.witness(at_beta) if at_beta.any_diverged else None
    search = None
    if search_above:
        known = min(lp.known[0] for lp in loops)
        if bmax is None:
            bmax = 20.0 * max(beta, known if math.isfinite(known) else 1.0)
        start = min(max(beta, known), bmax)
        search = _search(ev, beta, at_beta, start, bmax, search_rtol)
    return CertificateValidation(
        beta=beta, H=H, plants=tuple(lp.name for lp in loops),
        T_norms=tuple(lp.norm for lp in loops), known=tuple(lp.known for lp in loops),
        runs=at_beta, witness=witness, search=search,
        seed=seed_int, learner_runs=learner_runs,
    )


def _learner_runs(
    controllers: Sequence[Any], lft: Interconnection, plants: list[tuple[str, Any]],
    loops: list[AugmentedLoop], beta: float, H: int, T: int, seed: int,
) -> tuple[dict[str, Any], ...]:
    """Each controller behind a safety filter at ``beta`` on each plant (shared simulator)."""
    from .learners import DisturbanceController
    from .safety_filter import SafetyFilter
    from .simulate import random_disturbance, simulate

    out = []
    for k, c in enumerate(controllers):
        if not isinstance(c, DisturbanceController):
            raise InputError(f"controllers[{k}] must follow the controller protocol "
                             f"(robust_oco_cert.learners); found {type(c).__name__}")
        if c.H != H or c.nu != lft.nu or c.nx != lft.nx:
            raise InputError(f"controllers[{k}] has (nx, nu, H) = ({c.nx}, {c.nu}, {c.H}); "
                             f"the validated loop has ({lft.nx}, {lft.nu}, {H})")
        if not (np.array_equal(c.A, lft.A) and np.array_equal(c.B, lft.B)):
            raise InputError(f"controllers[{k}] is built for another nominal plant (A, B) "
                             "than the validated loop")
        safe = SafetyFilter(beta, H).wrap(c)
        d = random_disturbance(T, seed=seed + k, scale=1.0, nu=lft.nu)
        for (name, D), loop in zip(plants, loops, strict=True):
            tr = simulate(safe, uncertainty=D, disturbance=d)
            end = T if tr.diverged_at is None else max(tr.diverged_at, 1)
            ex = period_rate(loop, tr.gains[end // 2:end])
            out.append({"controller": repr(c), "plant": name,
                        "diverged": bool(diverging(np.array([ex]))[0]), "exact_rate": ex,
                        "observed_diverged": tr.diverged, "peak_state": tr.peak_state,
                        "max_gain_norm": float(np.nanmax(np.abs(tr.gains).sum(axis=2)))})
    return tuple(out)
