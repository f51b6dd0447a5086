"""Certify your own plant: a sampled mass-spring-damper from python-control and from scipy.

The task: a continuous-time plant, sampled with a zero-order hold, an LQR baseline gain, and an
actuator that is known only up to ``||Delta||_{inf->inf} <= delta`` (input-multiplicative
uncertainty, paper eq. uncertainty-set). How large may the learned OCO gains be?

1. Build the plant with python-control, sample it (``control.sample_system``) and compute the
   baseline ``K`` with ``control.dlqr``; the uncertainty is a python-control transfer function.
2. ``certify_margin((A, B), K, uncertainty=...)`` certifies the largest ``beta`` (Theorem 2) and the
   known-Delta bound; the certificate survives a JSON round trip and re-verifies without a solver.
3. The same plant and uncertainty built with scipy (``cont2discrete``, ``dlti``) give the same
   numbers.
4. ``max_beta`` over a range of ``delta`` (the norm bounds of ``P11`` computed once) gives the
   trade-off curve "how much model error buys how much learning freedom", next to Theorem 1.

Run headless: ``python examples/certify_your_plant.py [DIR]`` (3 to 4 s measured on a shared
2-core machine at load average 1); writes ``certify_your_plant.png`` into ``DIR`` (default:
``robust_oco_cert_examples`` in the system's temporary directory).
"""

from __future__ import annotations

import argparse
import math
import tempfile
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import control  # noqa: E402
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import scipy.signal  # noqa: E402

from robust_oco_cert import (
    Certificate,
    build_lft,
    certify_margin,
    linf_induced_norm,
    max_beta,
    small_gain,
)  # noqa: E402

#: Where the figures go unless a folder is given (docs/make_figures.py passes docs/figures).
DEFAULT_OUT = Path(tempfile.gettempdir()) / "robust_oco_cert_examples"

DT = 0.1  # sampling time [s]
MASS, STIFFNESS, DAMPING = 1.0, 1.0, 0.4
Q_LQR = np.diag([10.0, 1.0])  # LQR weights of the baseline (position, velocity)
R_LQR = 10.0
# actuator: F(z) = 1 + Delta(z), Delta(z) = 0.1 / (z - 0.5): a slow 20 % gain error
DELTA_NUM, DELTA_DEN = [0.1], [1.0, -0.5]
AGREE_RTOL = 1e-9  # python-control and scipy must give the same beta to this relative tolerance


def plant_python_control() -> tuple[np.ndarray, np.ndarray, np.ndarray, control.TransferFunction]:
    """Sampled plant, LQR baseline and uncertainty, all from python-control."""
    sysc = control.ss([[0.0, 1.0], [-STIFFNESS / MASS, -DAMPING / MASS]], [[0.0], [1.0 / MASS]],
                      np.eye(2), np.zeros((2, 1)))
    sysd = control.sample_system(sysc, DT, method="zoh")
    K, _, _ = control.dlqr(sysd.A, sysd.B, Q_LQR, R_LQR)
    Delta = control.tf(DELTA_NUM, DELTA_DEN, DT)
    return np.asarray(sysd.A), np.asarray(sysd.B), np.asarray(K), Delta


def plant_scipy(K: np.ndarray) -> tuple[np.ndarray, np.ndarray, scipy.signal.dlti]:
    """The same plant and uncertainty from scipy (the gain ``K`` is reused)."""
    A = np.array([[0.0, 1.0], [-STIFFNESS / MASS, -DAMPING / MASS]])
    B = np.array([[0.0], [1.0 / MASS]])
    Ad, Bd, _, _, _ = scipy.signal.cont2discrete((A, B, np.eye(2), np.zeros((2, 1))), DT,
                                                 method="zoh")
    Delta = scipy.signal.dlti(DELTA_NUM, DELTA_DEN, dt=DT)
    return Ad, Bd, Delta


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("outdir", nargs="?", default=DEFAULT_OUT,
                        help="directory for the figure (default: %(default)s)")
    args = parser.parse_args(argv)
    out = Path(args.outdir)
    out.mkdir(parents=True, exist_ok=True)

    # 1-2: python-control
    A, B, K, Delta = plant_python_control()
    print(f"baseline K = {np.array2string(K, precision=4)}, "
          f"rho(A - BK) = {max(abs(np.linalg.eigvals(A - B @ K))):.4f}")
    report = certify_margin((A, B), K, uncertainty=Delta)
    print(report)
    cert = report.certificate
    assert cert is not None, report.reason
    text = cert.to_json()
    again = Certificate.from_json(text)
    check = again.verify()
    print(f"certificate: {len(text)} bytes of JSON; re-verified from the JSON: {bool(check)} "
          f"(||P~11|| <= {check.scaled_norm_upper:.12g})")

    # 3: scipy, same numbers
    Ad, Bd, Delta_sp = plant_scipy(K)
    report_sp = certify_margin((Ad, Bd), K, uncertainty=Delta_sp)
    agree = math.isclose(report.beta, report_sp.beta, rel_tol=AGREE_RTOL)
    print(f"scipy: certified beta = {report_sp.beta:.6g} "
          f"(python-control: {report.beta:.6g}; agree: {agree})")
    if not agree:
        return 1

    # 4: the trade-off curve, with the norm bounds of P11 computed once
    lft = build_lft((A, B), K)
    nb = linf_induced_norm(lft.P11)
    a_max = float(nb.entrywise_upper[: lft.nu, : lft.nu].sum(axis=1).max())  # ||T_{p<-q}||
    # delta -> 0 sends beta to infinity (with the one-step estimator the w_hat <- u_oco block of
    # P11 is zero, so only the Delta channel limits beta): start the curve a little above 0
    deltas = np.linspace(0.02, 0.98, 60) / a_max
    thm2 = np.array([max_beta(lft, d, norm_bound=nb).beta for d in deltas])
    thm1 = np.array([_theorem1_beta(lft, d, nb) for d in deltas])
    d_true = linf_induced_norm(Delta).upper
    print(f"||T_p<-q|| = {a_max:.6g}: no beta is certifiable for delta >= {1 / a_max:.6g}")
    for d, b2, b1 in zip(deltas[::15], thm2[::15], thm1[::15], strict=True):
        print(f"  delta = {d:8.4f}   Theorem 2 beta = {b2:10.5g}   Theorem 1 beta = {b1:.5g}")

    fig, ax = plt.subplots(figsize=(6.4, 3.8), layout="constrained")
    ax.plot(deltas, thm2, lw=2, label="Theorem 2 (optimal D-scales), certified")
    ax.plot(deltas, thm1, lw=1.5, ls="--", label="Theorem 1 (no scaling), certified")
    ax.axvline(d_true, color="0.4", lw=1, ls=":")
    ax.plot([d_true], [report.beta], "o", color="C0",
            label=f"delta = ||Delta|| = {d_true:.3g}: beta = {report.beta:.3g}")
    ax.plot([d_true], [report.known_delta.beta], "s", color="C3",
            label=f"known Delta = {DELTA_NUM[0]:g}/(z - 0.5): beta = {report.known_delta.beta:.3g}")
    ax.set_yscale("log")
    ax.set_xlabel(r"uncertainty bound $\delta \geq \|\Delta\|_{\infty\to\infty}$")
    ax.set_ylabel(r"largest certified $\beta$")
    ax.set_title("Sampled mass-spring-damper, LQR baseline")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8, loc="upper right")
    path = out / "certify_your_plant.png"
    fig.savefig(path, dpi=120)
    plt.close(fig)
    print(f"wrote {path}")
    return 0


def _theorem1_beta(lft, delta: float, nb) -> float:  # noqa: ANN001
    """Largest beta with ``||P11|| max(delta, beta) < 1`` (Theorem 1), by a direct check."""
    beta = (1.0 - 1e-9) / nb.upper
    if delta >= beta:
        return math.nan
    assert small_gain(lft, delta, beta, norm_bound=nb).certified
    return beta


if __name__ == "__main__":
    raise SystemExit(main())
