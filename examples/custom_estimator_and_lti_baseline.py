"""Your own estimator E(z) and an LTI baseline K(z): what they do to the certified beta.

The paper's loop has two design choices besides the learned gains: the disturbance estimator
``E(z)`` of eq. (estimator) and the baseline controller (eq. baseline; the paper notes that its
results extend to an LTI ``K(z)``). On the paper's Section V example this script

1. builds a *filtered* one-step estimator, ``w_hat_t = alpha w_hat_{t-1} + (1 - alpha) r_t``
   with ``r_t = x_t - A x_{t-1} - B u_{t-1}`` the reconstruction of eq. (what), as an
   :class:`~robust_oco_cert.Estimator` (two states per plant state);
2. certifies every combination of three estimators and four baselines (static gains and a
   low-pass ``K(z)``) with ``certify_margin`` and prints the table: the norm-bounded ``beta``
   (Theorem 2) and the known-Delta ``beta`` for the paper's ``F``;
3. simulates the OCO controller with the default and the filtered estimator on the true plant
   ``G F`` (the simulator takes static baselines) and plots ``w_hat`` and the per-step cost.

Run headless (about a second): ``python examples/custom_estimator_and_lti_baseline.py
[DIR]`` (``DIR`` defaults to ``docs/figures``; writes ``custom_estimator.png``).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from robust_oco_cert import (  # noqa: E402
    DiscreteSystem,
    Estimator,
    OCOController,
    certify_margin,
    lai_seiler,
    simulate,
)

ALPHAS = (0.0, 0.5, 0.8)  # filter poles of the estimator; 0 is eq. (what) itself
BETA_SIM = 1.5  # the paper's C-OCO bound


def filtered_estimator(A: np.ndarray, B: np.ndarray, alpha: float) -> Estimator:
    """One-step reconstruction followed by a first-order low-pass filter with pole ``alpha``.

    States ``xi1_t = -A x_{t-1} - B u_{t-1}`` (as in eq. what) and ``xi2_t = w_hat_{t-1}``::

        w_hat_t = (1 - alpha) (x_t + xi1_t) + alpha xi2_t
        xi1_{t+1} = -A x_t - B u_t,    xi2_{t+1} = w_hat_t

    ``alpha = 0`` gives back eq. (what) (with one redundant state).
    """
    nx, nu = B.shape
    eye, zero = np.eye(nx), np.zeros((nx, nx))
    return Estimator(
        Ae=np.block([[zero, zero], [(1 - alpha) * eye, alpha * eye]]),
        Be1=np.vstack([-A, (1 - alpha) * eye]),
        Be2=np.vstack([-B, np.zeros((nx, nu))]),
        Ce=np.hstack([(1 - alpha) * eye, alpha * eye]),
        De1=(1 - alpha) * eye,
        De2=np.zeros((nx, nu)),
    )


def baselines() -> dict[str, object]:
    """Static gains and a low-pass LTI baseline ``K(z) = 0.15 * 0.5 / (z - 0.5)``."""
    lowpass = DiscreteSystem([[0.5]], [[0.5]], [[0.15]], [[0.0]])  # DC gain 0.15
    return {"K = 0.15 (paper)": 0.15, "K = 0.10": 0.10, "K = 0.05": 0.05,
            "K(z) = 0.075/(z - 0.5)": lowpass}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("outdir", nargs="?", default="docs/figures",
                        help="directory for the figure (default: docs/figures)")
    args = parser.parse_args(argv)
    out = Path(args.outdir)
    out.mkdir(parents=True, exist_ok=True)
    ex = lai_seiler()
    A, B = ex.A, ex.B

    print(f"{'baseline':<24}{'estimator':<16}{'status':<15}{'beta (Thm 2)':>13}"
          f"{'known-Delta beta':>18}")
    for name, K in baselines().items():
        for alpha in ALPHAS:
            est = filtered_estimator(A, B, alpha)
            rep = certify_margin(A, B, K, Delta=ex.Delta, estimator=est)
            label = "eq. (what)" if alpha == 0 else f"alpha = {alpha:g}"
            known = rep.known_delta.beta if rep.known_delta is not None else float("nan")
            print(f"{name:<24}{label:<16}{rep.status:<15}{rep.beta:>13.6g}{known:>18.6g}")

    runs = {}
    for alpha in (0.0, 0.8):
        ctrl = OCOController(A, B, ex.K, H=ex.H, eta=ex.eta, Q=ex.Q, R=ex.R, beta=BETA_SIM,
                             estimator=filtered_estimator(A, B, alpha))
        runs[alpha] = simulate(ctrl, Delta=ex.Delta, disturbance=ex.disturbance())
        tr = runs[alpha]
        print(f"simulated, alpha = {alpha:g}, beta = {BETA_SIM:g}, true plant G F: "
              f"J_T/T = {tr.average_cost:.2f}, max |M_t| = {np.abs(tr.gains).max():.4f}, "
              f"diverged = {tr.diverged}")

    fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(6.4, 5.0), sharex=True, layout="constrained")
    for alpha, tr in runs.items():
        label = "eq. (what)" if alpha == 0 else f"filtered, alpha = {alpha:g}"
        ax1.plot(tr.time, tr.w_hat[:, 0], lw=1.2, label=label)
        ax2.plot(tr.time, tr.cost, lw=1.2, label=label)
    ax1.set_ylabel(r"$\hat w_t$")
    ax1.set_title(f"C-OCO, beta = {BETA_SIM:g}, true plant G F (paper's Section V)")
    ax1.legend(fontsize=8)
    ax2.set_ylabel(r"per-step cost $c_t$")
    ax2.set_xlabel("t")
    ax2.set_yscale("log")
    for ax in (ax1, ax2):
        ax.grid(True, alpha=0.3)
    path = out / "custom_estimator.png"
    fig.savefig(path, dpi=120)
    plt.close(fig)
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
