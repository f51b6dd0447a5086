"""A safety filter that keeps any adaptive FIR controller inside a certified gain set.

A small-gain certificate (:func:`robust_oco_cert.max_beta`, ℓ∞ or ℓ2)
licenses every coefficient sequence in the safe set

    F_β = {M : ‖M‖_{∞→∞} ≤ β}        (each row of M in the ℓ1 ball of radius β)

at every step, however the sequence is chosen. A learner (RLS, LMS, OCO, your own) proposes
``M̂_t``, i.e. the command ``û_t = M̂_t W_t``; the filter applies coefficients ``M_t ∈ F_β`` that
change the command as little as possible in the ∞-norm::

    minimise ‖M W_t − û_t‖_∞   subject to   M ∈ F_β.                              (filter)

The problem is the one posed by Lai & Seiler [1]_: an ℓ∞ safe set for the FIR coefficients
(licensed by a small-gain condition), the command changed least in the ∞-norm, and — with the
induced ℓ∞-norm — an online implementation that directly limits the command; [1] states an
explicit solution (a theorem) and a saturating corollary. The statements and proofs below are
this toolkit's own, derived from the problem as posed above; they are not a transcription of
[1]'s theorem and corollary, whose exact conditions should be read there. Write
``r_t = β ‖W_t‖_∞``.

1. *The filtered command is the saturation* ``u_t = sat_{r_t}(û_t)``, entrywise
   ``u_{t,i} = min(max(û_{t,i}, −r_t), r_t)``, and it is the unique optimal command.
   Proof: (filter) decouples over rows ``i``. By Hölder ``|m_i · W| ≤ ‖m_i‖_1 ‖W‖_∞ ≤ r_t``,
   and ``m_i = ±β sign(W_l) e_l`` with ``|W_l| = ‖W‖_∞`` attains ``±r_t``; the ℓ1 ball is
   convex, so the set of commands of row ``i`` is exactly ``[−r_t, r_t]``, and the nearest
   point of an interval to ``û_{t,i}`` is unique and is the clip. The optimal value is
   ``max_i max(0, |û_{t,i}| − r_t)``. (*Saturation form*: the command alone is needed, at a
   cost of ``O(nu + nx H)`` per step; no coefficient is computed.)
2. *Explicit minimal-change coefficients.* Per row, let ``p_i`` be the Frobenius-nearest point
   of the ℓ1 ball to ``m̂_i`` (so ``p_i = m̂_i`` if the proposal is safe), ``c_i = p_i · W``
   and ``v_i = σ β sign(W_l) e_l`` the vertex with command ``σ r_t`` on the side
   ``σ = sign(u_{t,i} − c_i)``. Then ``m_i = (1 − τ) p_i + τ v_i``,
   ``τ = (u_{t,i} − c_i)/(σ r_t − c_i) ∈ [0, 1]`` lies in the ball (a convex combination) and
   has the optimal command ``u_{t,i}``, so it solves (filter); a safe proposal row is kept
   unchanged (``τ = 0``).
3. *When the two forms coincide.* Their commands always do (1 is unique). Their coefficients
   (the saturation form reports the single-tap realisation ``(u_{t,i}/W_l) e_l``) coincide when
   ``nx H = 1`` and ``ŵ_t ≠ 0`` — the paper's scalar ``H = 1`` example, where both are the clip
   of the proposal to ``[−β, β]`` — and differ in general (the explicit form keeps the
   learner's coefficients whenever they are safe).

Every applied ``M_t`` is in ``F_β`` by construction (up to rounding in the ℓ1 projection, a few
units in the last place), so the filtered loop is covered by the certificate whatever the
learner does. ``"cvxpy"`` solves (filter) as a linear program with Clarabel; it is the
cross-check of the other forms and the anchor of ``benchmarks/bench_safety_filter.py``.

ℓ2 certificates bound ``‖M_LTV‖_{2→2} ≤ sqrt(H) sup_t ‖M_t‖_2``, so the safe set is the
spectral ball ``‖M_t‖_2 ≤ β_2/sqrt(H)``. With ``ρ_t = β_step ‖W_t‖_2`` the commands
``{M W_t}`` form the Euclidean ball of radius ``ρ_t`` (``M = u W_tᵀ/‖W_t‖_2²`` attains ``u``),
and the filter with the Euclidean cost ``‖M W_t − û_t‖_2`` has the radial command
``u_t = û_t min(1, ρ_t/‖û_t‖_2)``; the coefficients are the proposal when it is safe, else that
rank-one ``M``.

References
----------
.. [1] J. Lai, P. Seiler, "Safety Filter for Robust Disturbance Rejection via Online
   Optimization", arXiv:2411.09582 (v2, April 2025), https://arxiv.org/abs/2411.09582.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from ._solvers import ProblemCache, solve, solver_name
from ._validation import check_nonnegative, check_options
from .exceptions import DimensionError, InputError, SolverError
from .learners import DisturbanceController, window
from .projections import (
    CVXPY_SOLVER_OPTIONS,
    check_licence,
    check_licence_form,
    constraint_from_certificate,
    project_rows_l1,
)

if TYPE_CHECKING:
    import cvxpy as cp

    from .loop_components import Baseline, Estimator

__all__ = ["FILTER_FORMS", "FilteredController", "FilterStep", "SafetyFilter"]

#: Accepted values of ``form``.
FILTER_FORMS: tuple[str, ...] = ("explicit", "saturation", "cvxpy")


@dataclass(frozen=True, eq=False)
class FilterStep:
    """One filtered step.

    Attributes
    ----------
    command : ndarray, shape (nu,)
        ``u_t`` applied (``= gains @ W_t`` up to rounding).
    gains : ndarray, shape (nu, nx*H)
        Coefficients actually applied, in the safe set.
    proposed : ndarray, shape (nu,)
        The learner's command ``û_t``.
    active : bool
        Whether the filter changed the command or the coefficients.
    """

    command: np.ndarray
    gains: np.ndarray
    proposed: np.ndarray
    active: bool

    @property
    def change(self) -> float:
        """``‖u_t − û_t‖_∞``, the cost the filter minimises."""
        return float(np.abs(self.command - self.proposed).max()) if self.command.size else 0.0


#: Windows with ``‖W‖_∞`` below this are filtered on an exactly rescaled copy (their products
#: would round in the subnormal range).
_TINY_WINDOW = 2.0**-400


class SafetyFilter:
    """Filter proposed FIR coefficients onto the certified safe set (module docstring).

    Parameters
    ----------
    beta : float
        Radius of the per-step safe set, ``β ≥ 0`` (``inf``: no filtering).
    H : int
        FIR length of the coefficients.
    norm : {"linf", "l2"}, optional
        ``"linf"`` (default): ``‖M_t‖_{∞→∞} ≤ β``; ``"l2"``: ``‖M_t‖_2 ≤ β`` (``β`` is then the
        per-step bound ``β_2/sqrt(H)`` of an ℓ2 certificate, see :meth:`from_certificate`).
    form : {"explicit", "saturation", "cvxpy"}, optional
        How :meth:`filter` solves (filter): the explicit minimal-change coefficients (default),
        the saturation of the command, or Clarabel (ℓ∞ only). All three give the same command.

    Examples
    --------
    A proposal of row sum 3 with ``β = 1`` and ``W = [2, 1]``: the command 5 is limited to
    ``r = β ‖W‖_∞ = 2``.

    >>> f = SafetyFilter(1.0, H=2)
    >>> s = f.filter(np.array([[2.0, 1.0]]), np.array([2.0, 1.0]))
    >>> s.command, s.gains, float(np.abs(s.gains).sum())
    (array([2.]), array([[1., 0.]]), 1.0)
    >>> f.saturate(np.array([5.0]), np.array([2.0, 1.0]))
    array([2.])
    """

    def __init__(
        self, beta: float, H: int, *, norm: str = "linf", form: str = "explicit"
    ) -> None:
        self.beta = check_nonnegative(beta, "beta", allow_inf=True)
        if isinstance(H, bool) or not isinstance(H, int | np.integer) or H < 1:
            raise InputError(f"H must be an integer >= 1; found {H!r}")
        self.H = int(H)
        self.norm = check_options(norm, "norm", ("linf", "l2"))
        self.form = check_options(form, "form", FILTER_FORMS)
        if norm == "l2" and form == "cvxpy":
            raise InputError("form='cvxpy' solves the l-inf filter only; use norm='linf'")
        #: The certificate the filter was built from (:meth:`from_certificate`), else ``None``;
        #: :meth:`wrap` checks that it holds for the wrapped controller's plant.
        self.certificate: Any = None
        #: The weight ``W_Delta`` of a weighted certificate (:meth:`from_certificate`).
        self.weight: Any = None

    @classmethod
    def from_certificate(
        cls, cert: Any, *, H: int | None = None, form: str = "explicit", weight: Any = None
    ) -> SafetyFilter:
        """Build the filter of the set a certificate licenses.

        ℓ∞ certificates: ``‖M_t‖_{∞→∞} ≤ β`` (any ``H``, which must then be given; a
        :class:`~robust_oco_cert.boundary.StabilityBoundary` holds for its own ``H`` only); ℓ2
        certificates: ``‖M_t‖_2 ≤ β_2/sqrt(H)`` with the certificate's ``H``. Read by
        :func:`robust_oco_cert.projections.constraint_from_certificate`. A
        :class:`~robust_oco_cert.certificate.Certificate` is verified from its stored data.

        The certificate is kept: :meth:`wrap` checks that it holds for the plant of the
        controller it wraps (:func:`~robust_oco_cert.projections.check_licence`); a weighted
        certificate needs its ``weight`` for that check.

        Raises
        ------
        InputError
            If the certificate is not certified or does not verify, ``H`` is missing (ℓ∞) or
            disagrees (ℓ2, or a stability boundary of another ``H``), ``cert`` is not a result
            that can be checked against a plant, or a weighted certificate comes without its
            ``weight``.

        Examples
        --------
        >>> from robust_oco_cert import build_lft, certify
        >>> cert = certify(build_lft((0.9, 0.1), 0.15), delta=7.33, beta=0.05)
        >>> SafetyFilter.from_certificate(cert, H=4)
        SafetyFilter(beta=0.05, H=4, norm='linf', form='explicit')
        """
        beta, norm, H_ = constraint_from_certificate(cert, H=H)
        if H_ is None:
            raise InputError("H is required with an l-inf certificate (it holds for any H)")
        check_licence_form(cert, H=H_, weight=weight)  # what needs no plant, at once
        out = cls(beta, H_, norm=norm, form=form)
        out.certificate, out.weight = cert, weight
        return out

    def replace(self, **changes: Any) -> SafetyFilter:
        """Return a copy with some parameters changed (``beta``, ``H``, ``norm``, ``form``).

        The certificate is kept only if ``beta``, ``H`` and ``norm`` are unchanged.
        """
        kw = {"beta": self.beta, "H": self.H, "norm": self.norm, "form": self.form, **changes}
        out = SafetyFilter(kw.pop("beta"), kw.pop("H"), **kw)
        if (out.beta, out.H, out.norm) == (self.beta, self.H, self.norm):
            out.certificate, out.weight = self.certificate, self.weight
        return out

    def __repr__(self) -> str:
        return (f"SafetyFilter(beta={self.beta:g}, H={self.H}, norm={self.norm!r}, "
                f"form={self.form!r})")

    # ---------------------------------------------------------------------------------------
    def limit(self, W: np.ndarray) -> float:
        """Command limit ``r_t = β ‖W_t‖_∞`` (ℓ∞) or ``ρ_t = β ‖W_t‖_2`` (ℓ2)."""
        if math.isinf(self.beta):
            return math.inf
        if not W.size:
            return 0.0
        if self.norm == "linf":  # one reduction of |W|: faster than W.max() and W.min() here
            return self.beta * float(np.abs(W).max())
        return self.beta * math.hypot(*W)  # no overflow or underflow of the squares

    def saturate(self, proposed: np.ndarray, W: np.ndarray) -> np.ndarray:
        """Return the filtered command from the proposed command alone (the saturation form).

        ``sat_{r_t}(û_t)`` for ℓ∞, ``û_t min(1, ρ_t/‖û_t‖_2)`` for ℓ2; no input checks
        (real-time path). ``proposed`` shape ``(nu,)``, ``W`` shape ``(nx·H,)``.
        """
        r = self.limit(W)
        if self.norm == "linf":
            return np.minimum(np.maximum(proposed, -r), r)
        n = math.hypot(*proposed)
        return proposed * (r / n) if n > r else proposed.copy()

    def filter(self, M: Any, W: Any) -> FilterStep:
        """Filter proposed coefficients ``M`` (``(nu, nx·H)``) for the window ``W`` (``(nx·H,)``).

        Returns the command and the coefficients applied (:class:`FilterStep`) by this filter's
        ``form``.

        Raises
        ------
        DimensionError
            If ``W`` is not a vector of ``M``'s column count, or ``M``'s columns are not a
            multiple of ``H``.
        InputError
            If ``M`` or ``W`` has a NaN or infinite entry (a learner that diverged), or the
            proposed command ``M W`` overflows with ``form="cvxpy"`` or ``beta = inf`` (the
            other forms saturate it, the product being formed on a scale that does not
            overflow).
        """
        M_ = np.asarray(M, dtype=float)
        W_ = np.asarray(W, dtype=float).reshape(-1)
        if M_.ndim != 2 or M_.shape[1] != W_.size or M_.shape[1] % self.H:
            raise DimensionError(
                f"M must have shape (nu, nx*H) with H = {self.H} and W shape (nx*H,); found "
                f"M {M_.shape}, W {W_.shape}"
            )
        wmax = float(np.abs(W_).max()) if W_.size else 0.0
        if 0.0 < wmax < _TINY_WINDOW and math.isfinite(wmax):
            # products of such a window round in the subnormal range, which can push the
            # gains above beta; the filter is homogeneous in W, so it runs on W 2^-e (exact)
            step = self.filter(M_, np.ldexp(W_, -math.frexp(wmax)[1]))
            u_hat = M_ @ W_
            u = step.gains @ W_ if self.form == "cvxpy" else self.saturate(u_hat, W_)
            return FilterStep(command=u, gains=step.gains, proposed=u_hat, active=step.active)
        u_hat = M_ @ W_
        overflow = False
        if not np.isfinite(u_hat).all():  # one check on the hot path: any NaN/inf reaches u_hat
            bad = [name for name, x in (("M (the proposed coefficients)", M_),
                                        ("W (the window)", W_)) if not np.isfinite(x).all()]
            if bad:
                raise InputError(f"{bad[0]} has a NaN or infinite entry; nothing to filter")
            if self.form == "cvxpy" or math.isinf(self.beta):
                raise InputError("the proposed command M W overflows; nothing to filter")
            overflow = True  # finite but runaway proposals: exactly when the filter must act
        if self.form == "cvxpy":
            gains = _solve_cvxpy(M_, W_, u_hat, self.beta)
            u = gains @ W_
        else:
            u = self._saturate_overflow(M_, W_) if overflow else self.saturate(u_hat, W_)
            gains = (self._explicit if self.form == "explicit" else self._single_tap)(
                M_, W_, u, u_hat)
        active = not np.array_equal(gains, M_)
        return FilterStep(command=u, gains=gains, proposed=u_hat, active=active)

    def _saturate_overflow(self, M: np.ndarray, W: np.ndarray) -> np.ndarray:
        """:meth:`saturate` of ``M W`` when that product overflows (``M``, ``W`` finite).

        The product is formed with ``M`` scaled by an exact power of two, ``M W = 2^e (M 2^-e)
        W``, and compared with the limit on the same scale.
        """
        e = math.frexp(float(np.abs(M).max()))[1]
        v = np.ldexp(M, -e) @ W
        r = self.limit(W)
        if not (np.isfinite(v).all() and math.isfinite(r)):
            raise InputError("the proposed command M W overflows even scaled (W is too large); "
                             "nothing to filter")
        r_s = math.ldexp(r, -e)  # the limit on the scale of v (may underflow to 0: r << M W)
        if self.norm == "linf":
            return np.where(np.abs(v) > r_s, np.sign(v) * r, np.ldexp(v, e))
        n = math.hypot(*v)
        return v * (r / n) if n > r_s else np.ldexp(v, e)

    def _explicit(self, M: np.ndarray, W: np.ndarray, u: np.ndarray, u_hat: np.ndarray
                  ) -> np.ndarray:
        if math.isinf(self.beta):
            return M.copy()
        if self.norm == "l2":
            if np.linalg.norm(M, 2) <= self.beta:
                return M.copy()
            return self._single_tap(M, W, u, u_hat)
        safe = np.abs(M).sum(axis=1) <= self.beta
        if safe.all():
            return M.copy()
        P = M.copy()
        P[~safe] = project_rows_l1(M[~safe], self.beta) if self.beta > 0 else 0.0
        c = P @ W
        r = self.limit(W)
        d = u - c
        sigma = np.sign(d)
        move = (sigma != 0.0) & (r > 0.0)
        if move.any():
            j = int(np.argmax(np.abs(W)))
            denom = sigma[move] * r - c[move]
            tau = np.clip(d[move] / denom, 0.0, 1.0)
            rows = np.flatnonzero(move)
            P[rows] *= (1.0 - tau)[:, None]
            P[rows, j] += tau * sigma[move] * self.beta * np.sign(W[j])
        return P

    def _single_tap(self, M: np.ndarray, W: np.ndarray, u: np.ndarray, u_hat: np.ndarray
                    ) -> np.ndarray:
        if math.isinf(self.beta):
            return M.copy()
        out = np.zeros_like(M)
        if self.norm == "l2":  # u W' / ‖W‖², on W 2^-e (exact) so the square cannot overflow
            wmax = float(np.abs(W).max()) if W.size else 0.0
            if wmax == 0.0:
                return out
            e = math.frexp(wmax)[1]
            Ws = np.ldexp(W, -e)
            return np.outer(np.ldexp(u, -e), Ws) / float(Ws @ Ws)
        j = int(np.argmax(np.abs(W)))
        if W[j] != 0.0:
            out[:, j] = u / W[j]
        return out

    def wrap(self, controller: DisturbanceController) -> FilteredController:
        """Return the controller with this filter between its proposals and the plant.

        Raises
        ------
        InputError
            If the filter's certificate does not hold for the controller's nominal plant: a
            :class:`~robust_oco_cert.Certificate` is verified against it; a known-Delta result
            or a stability boundary must have been computed for the same nominal loop (plant,
            baseline and estimator, the same matrices); a weighted certificate, whose weight
            the controller does not know, is checked for the plant's sizes only.
        """
        return FilteredController(controller, self)

    def check_plant(self, controller: DisturbanceController) -> None:
        """Raise :class:`InputError` if the certificate does not hold for ``controller``'s plant.

        :func:`~robust_oco_cert.projections.check_licence` on the controller's loop.
        """
        if self.certificate is None:
            return
        from .lft import build_lft

        beta, norm, _ = constraint_from_certificate(self.certificate, H=self.H)
        if self.norm != norm or not self.beta <= beta:
            raise InputError(f"the filter (norm {self.norm!r}, beta {self.beta!r}) is not the "
                             f"set its certificate licenses (norm {norm!r}, beta {beta!r})")
        lft = build_lft((controller.A, controller.B), controller.baseline,
                        estimator=controller.estimator)
        check_licence(self.certificate, lft, H=self.H, weight=self.weight)


class FilteredController:
    """A controller whose proposals pass through a :class:`SafetyFilter` (controller protocol).

    ``propose`` returns the filtered coefficients; ``adapt`` passes the applied ones on, so the
    learner knows what was applied. :attr:`active_steps` counts the steps at which the filter
    intervened since the last :meth:`reset`.

    Examples
    --------
    >>> from robust_oco_cert.learners import RLSController
    >>> safe = SafetyFilter(1.0, H=1).wrap(RLSController((0.9, 0.25), 0.15, H=1))
    >>> safe.beta, safe.H, safe.active_steps
    (1.0, 1, 0)
    """

    def __init__(self, controller: DisturbanceController, safety_filter: SafetyFilter) -> None:
        if not isinstance(controller, DisturbanceController):
            raise InputError(
                "controller must follow the controller protocol (propose, adapt, reset and the "
                f"plant attributes; see robust_oco_cert.learners); found "
                f"{type(controller).__name__}"
            )
        if controller.H != safety_filter.H:
            raise InputError(
                f"the filter is for H = {safety_filter.H} but the controller has H = "
                f"{controller.H}"
            )
        safety_filter.check_plant(controller)
        self.controller, self.safety_filter = controller, safety_filter
        self.A, self.B = controller.A, controller.B
        self.H, self.nx, self.nu = controller.H, controller.nx, controller.nu
        self.Q, self.R = controller.Q, controller.R
        self.active_steps = 0
        self.last: FilterStep | None = None

    @property
    def baseline(self) -> Baseline:
        """The inner controller's baseline."""
        return self.controller.baseline

    @property
    def estimator(self) -> Estimator:
        """The inner controller's estimator."""
        return self.controller.estimator

    @property
    def beta(self) -> float:
        """The filter's ``β``."""
        return self.safety_filter.beta

    def replace(self, **changes: Any) -> FilteredController:
        """Return a fresh copy (inner controller reset) with the filter's parameters changed."""
        import copy

        inner = copy.deepcopy(self.controller)
        inner.reset()
        return FilteredController(inner, self.safety_filter.replace(**changes))

    def reset(self) -> None:
        """Reset the inner controller and the intervention count."""
        self.controller.reset()
        self.active_steps = 0
        self.last = None

    def propose(self, history: np.ndarray) -> np.ndarray:
        """Return the filtered coefficients for the inner controller's proposal."""
        step = self.safety_filter.filter(self.controller.propose(history),
                                         window(history, self.H))
        self.active_steps += step.active
        self.last = step
        return step.gains

    def adapt(self, history: np.ndarray, applied: np.ndarray) -> None:
        """Pass the step's outcome and the applied coefficients to the inner controller."""
        self.controller.adapt(history, applied)

    def __repr__(self) -> str:
        return f"FilteredController({self.controller!r}, {self.safety_filter!r})"


# --------------------------------------------------------------------------------------------
# the cvxpy formulation (reference)
# --------------------------------------------------------------------------------------------
def _filter_problem(shape: tuple[int, int]) -> tuple[cp.Problem, Any, Any, Any, Any]:
    """``min ‖M W − û‖_∞ s.t. ‖M‖_{∞→∞} ≤ β`` with ``W``, ``û``, ``β`` as parameters (DPP)."""
    import cvxpy as cp

    nu, nw = shape
    W = cp.Parameter(nw, name="W")
    u_hat = cp.Parameter(nu, name="u_hat")
    beta = cp.Parameter(nonneg=True, name="beta")
    M = cp.Variable((nu, nw), name="M")
    prob = cp.Problem(cp.Minimize(cp.norm(M @ W - u_hat, "inf")),
                      [cp.sum(cp.abs(M), axis=1) <= beta])
    return prob, W, u_hat, beta, M


_FILTER_PROBLEMS = ProblemCache(_filter_problem, maxsize=16)


def _solve_cvxpy(M: np.ndarray, W: np.ndarray, u_hat: np.ndarray, beta: float) -> np.ndarray:
    if math.isinf(beta):
        return M.copy()
    scale = max(float(np.abs(W).max(initial=0.0)), 1e-300)
    solver = solver_name(None)
    with _FILTER_PROBLEMS.use(M.shape) as (prob, Wp, up, bp, Mv):
        # solve for M' = M s with W' = W / s (s = ‖W‖_∞): M' W' = M W, ‖M'‖ ≤ β s
        Wp.value, up.value, bp.value = W / scale, u_hat, beta * scale
        solve(prob, solver, what="the safety-filter LP",
              hint="use form='explicit', which needs no solver", accept=("optimal",),
              **CVXPY_SOLVER_OPTIONS)
        val = Mv.value
    if val is None:
        raise SolverError(f"{solver} returned no point for the safety-filter LP; use "
                          "form='explicit', which needs no solver")
    gains = np.array(val, dtype=float) / scale
    # the solver meets the row-sum constraint only to its tolerance: rows above beta are
    # projected onto the l1 ball, so the applied gains are in the certified set
    over = np.abs(gains).sum(axis=1) > beta
    if over.any():
        gains[over] = project_rows_l1(gains[over], beta) if beta > 0 else 0.0
    return gains
