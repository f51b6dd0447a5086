"""Certified β vs the empirical stability boundaries of the paper's example.

For the realizations ``output`` and ``scaled`` of ``G(z) = 0.1/(z − 0.9)`` (the ones for which
``K = 0.15`` stabilises the true plant ``G F``) this script puts side by side, on one β axis:

1. the certified β of Theorem 2 (``robust_oco_cert.certify_margin``: norm-bounded
   ``‖Δ‖_{∞→∞} ≤ δ``, any LTV ``M`` with ``‖M_t‖ ≤ β``);
2. ``β*_known = 1/‖T_{ŵ←u^{oco}}‖_{∞→∞}`` (the true ``Δ = F − 1`` absorbed; exact for all LTV
   operators of gain β, Khammash & Pearson);
3. the adversarial boundary of the OCO gain class (``H``-tap FIR with time-varying coefficients,
   ``H = 1`` and ``H = 5``): the smallest β at which
   :func:`robust_oco_cert.validate.validate_certificate` finds a diverging admissible gain
   sequence, with its witness;
4. the boundary of constant gains ``u^{oco} = m ŵ``, ``|m| ≤ β`` (LTI, a subset of the class);
5. the empirical boundary of the learning controller itself (C-OCO of the paper, ``H = 1``): the
   first β of a sweep at which the imperfect plant is unstable (criterion of
   :mod:`robust_oco_cert.reproduce`), and where its gain settles, ``|M*|``, the minimiser of the
   ideal cost for a constant estimate.

For ``H = 1`` it brackets the boundary of the FIR class from both sides: from above by the
smallest β with a diverging *deterministic* sequence (``"periodic"`` and ``"greedy"`` families
only; the witness's period rescaled to where its product has spectral radius exactly 1), from
below by a
common quadratic Lyapunov function ``P`` for all products of ``k = 3`` vertex matrices
``A_T ± β B_T C_T`` (an SDP solved by Clarabel, then *checked in floating point*: the computed
smallest eigenvalues of ``P`` and of ``P − Πᵀ P Π`` are positive — not a rigorous certificate, no
rounding margin is added). Between the two lies the exact boundary of memoryless time-varying
gains, the β at which the joint spectral radius of ``{A_T ± β B_T C_T}`` reaches 1.

It also validates the two certificates (at the certified β and at ``0.999 β*_known``, no
admissible sequence may diverge) and draws, per realization, the β sweep with all boundaries and
the witness found at the adversarial boundary.

Run: ``PYTHONPATH=. python examples/certificate_gap.py [outdir]`` (78 s measured on a shared
2-core machine at load average 2.5 to 4); writes ``certificate_gap.png`` into ``outdir`` (default:
``robust_oco_cert_examples`` in the system's temporary directory) and prints Markdown tables.
"""

from __future__ import annotations

import argparse
import itertools
import tempfile
import time
import warnings
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import cvxpy as cp  # noqa: E402
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from robust_oco_cert import certify_margin  # noqa: E402
from robust_oco_cert.examples import lai_seiler  # noqa: E402
from robust_oco_cert.oco import OCOController  # noqa: E402
from robust_oco_cert.reproduce import GROWTH_LIMIT  # noqa: E402
from robust_oco_cert.simulate import beta_sweep  # noqa: E402
from robust_oco_cert.systems import spectral_radius  # noqa: E402
from robust_oco_cert.validate import CertificateValidation, validate_certificate  # noqa: E402

#: Where the figures go unless a folder is given (docs/make_figures.py passes docs/figures).
DEFAULT_OUT = Path(tempfile.gettempdir()) / "robust_oco_cert_examples"

REALIZATIONS = ("output", "scaled")
BETAS = np.round(np.linspace(0.0, 5.0, 201), 12)
VALIDATE = {"T": 3000, "n_random": 16}
#: Length of the vertex products the quadratic Lyapunov function must contract.
CQLF_PRODUCT_LENGTH = 3


def cqlf_holds(mats: np.ndarray) -> bool:
    """``P ⪰ I`` with ``Πᵀ P Π ⪯ P − 1e-6 I`` for every ``Π`` in ``mats``, checked afterwards."""
    n = mats.shape[1]
    P = cp.Variable((n, n), symmetric=True)
    cons = [P >> np.eye(n)] + [Pi.T @ P @ Pi << P - 1e-6 * np.eye(n) for Pi in mats]
    try:
        with warnings.catch_warnings():
            warnings.filterwarnings("ignore", message="Solution may be inaccurate")
            cp.Problem(cp.Minimize(cp.trace(P)), cons).solve(solver="CLARABEL")
    except cp.error.SolverError:
        return False
    if P.value is None:  # "inaccurate" solutions are accepted only if the check below passes
        return False
    Pv = 0.5 * (P.value + P.value.T)
    return bool(np.linalg.eigvalsh(Pv).min() > 0 and all(
        np.linalg.eigvalsh(Pv - Pi.T @ Pv @ Pi).min() > 0 for Pi in mats))


def cqlf_beta(T, top: float, k: int = CQLF_PRODUCT_LENGTH) -> float:
    """Largest β (bisection, 25 steps) at which :func:`cqlf_holds` for the length-``k`` products."""
    lo, hi = 0.0, top
    for _ in range(25):
        b = 0.5 * (lo + hi)
        V = [T.A + s * b * T.B @ T.C for s in (1.0, -1.0)]
        prods = []
        for seq in itertools.product(V, repeat=k):
            P = np.eye(T.nstates)
            for Vi in seq:
                P = Vi @ P
            prods.append(P)
        lo, hi = (b, hi) if cqlf_holds(np.stack(prods)) else (lo, b)
    return lo


def constant_boundary(T) -> float:
    """Smallest ``|m|`` with ``ρ(A_T ± m B_T C_T) ≥ 1`` (grid of step 1e-4)."""
    for m in np.linspace(0.0, 10.0, 100001):
        if max(spectral_radius(T.A + s * m * T.B @ T.C) for s in (1.0, -1.0)) >= 1.0:
            return float(m)
    return float("inf")


def ideal_optimum(ctrl: OCOController, amplitude: float) -> float:
    """``|M*|``: minimiser of the (quadratic) H = 1 ideal cost for a constant estimate ``B d``."""
    w = np.full((2, 1), float(ctrl.B[0, 0]) * amplitude)
    g0 = float(ctrl.ideal_gradient(np.zeros((1, 1)), w)[0, 0])
    g1 = float(ctrl.ideal_gradient(np.ones((1, 1)), w)[0, 0])
    return abs(g0 / (g1 - g0))


def study(name: str) -> dict[str, object]:
    ex = lai_seiler(name)
    rep = certify_margin(ex.plant, ex.K, uncertainty=ex.Delta)
    known = rep.known_delta.beta if rep.known_delta is not None else float("nan")
    cert_beta = rep.beta if rep.certified else None
    out: dict[str, object] = {"name": name, "report": rep, "known": known, "cert": cert_beta}
    out["at_cert"] = (None if cert_beta is None else validate_certificate(
        ex.plant, ex.K, beta=cert_beta, uncertainty=ex.Delta, search_above=False, **VALIDATE))
    out["at_known"] = validate_certificate(ex.plant, ex.K, beta=0.999 * known, uncertainty=ex.Delta,
                                           search_above=False, **VALIDATE)
    for H in (1, 5):
        out[f"fir{H}"] = validate_certificate(ex.plant, ex.K, beta=0.0, uncertainty=ex.Delta, H=H,
                                              **VALIDATE)
    out["sharp"] = validate_certificate(ex.plant, ex.K, beta=0.0, uncertainty=ex.Delta, T=6000,
                                        families=("periodic", "greedy"), search_rtol=1e-4)
    s = out["sharp"].search
    out["cqlf"] = cqlf_beta(ex.true_loop().T, s.upper if s and s.upper else 10.0)
    out["const"] = constant_boundary(ex.true_loop().T)
    ctrl = OCOController(ex.plant, ex.K, H=1, eta=ex.eta, Q=ex.Q, R=ex.R)
    out["M_star"] = ideal_optimum(ctrl, ex.d_amplitude)
    sw = beta_sweep(ctrl, BETAS, plants={"perfect": None, "imperfect": ex.Delta},
                    disturbance=ex.disturbance())
    peaks = np.maximum(sw.peak_state, sw.peak_input)
    stable = (~sw.diverged) & (peaks <= GROWTH_LIMIT * peaks[0, 0])
    bad = np.flatnonzero(~stable[1])
    out["sweep"], out["stable"] = sw, stable
    out["learned"] = None if bad.size == 0 else float(BETAS[bad[0]])
    return out


def fir_text(v: CertificateValidation) -> str:
    s = v.search
    if s is None or s.upper is None:
        return "none found"
    w = s.witness
    per = "" if w is None else f", period {w.period}"
    rate = "" if w is None else f", exact rate {w.exact_rate:.2e}/step"
    fam = "" if w is None else f" ({w.family}{per}{rate})"
    return f"({s.lower:.5g}, {s.upper:.5g}]{fam}"


def val_text(v: CertificateValidation | None) -> str:
    if v is None:
        return "n/a"
    word = "passed" if v.passed else "FAILED"
    return (f"{word}: {v.runs.n_runs} runs, 0 diverged, largest exact rate "
            f"{v.runs.max_exact_rate:.3g}/step" if v.passed else
            f"{word}: {int(v.runs.diverged.sum())} of {v.runs.n_runs} runs diverged")


def tables(results: list[dict[str, object]]) -> str:
    lines = [
        "| realization | certified β (Thm 2) | β*_known | adversarial FIR boundary, H = 1 | "
        "adversarial FIR boundary, H = 5 | constant-gain boundary | learned C-OCO: first "
        "unstable β | learned gain abs(M*) |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for r in results:
        rep = r["report"]
        cert = (f"{r['cert']:.4g}" if r["cert"] is not None
                else f"not certified ({rep.reason.split(':')[0]})")
        learned = "none in [0, 5]" if r["learned"] is None else f"{r['learned']:g}"
        lines.append(
            f"| {r['name']} | {cert} | {r['known']:.6g} | {fir_text(r['fir1'])} | "
            f"{fir_text(r['fir5'])} | {r['const']:.4g} | {learned} | {r['M_star']:.4g} |"
        )
    lines += ["", "| realization | quadratic Lyapunov bound (products of length "
              f"{CQLF_PRODUCT_LENGTH}, checked in floating point) | smallest β with a diverging "
              "deterministic sequence (ρ(Π) = 1 of its period) | β*_known |", "|---|---|---|---|"]
    for r in results:
        lines.append(f"| {r['name']} | {r['cqlf']:.4g} | {fir_text(r['sharp'])} | "
                     f"{r['known']:.6g} |")
    lines += ["", "| realization | validation at the certified β | validation at 0.999 β*_known |",
              "|---|---|---|"]
    for r in results:
        lines.append(f"| {r['name']} | {val_text(r['at_cert'])} | {val_text(r['at_known'])} |")
    return "\n".join(lines)


def plot(results: list[dict[str, object]], path: Path) -> None:
    fig, axes = plt.subplots(2, len(results), figsize=(5.2 * len(results), 7.2),
                             gridspec_kw={"height_ratios": [2.0, 1.0]}, layout="constrained")
    for j, r in enumerate(results):
        ax, axw = axes[0, j], axes[1, j]
        sw, stable = r["sweep"], r["stable"]
        curves = (("#d62728", "--", "perfect model (plant G)"),
                  ("#1f77b4", "-", "imperfect model (plant G F)"))
        for i, (color, style, label) in enumerate(curves):
            J = np.where(stable[i], sw.average_cost[i], np.nan)
            ax.semilogy(BETAS, J, style, color=color, lw=1.5, label=f"C-OCO, {label}")
            if (~stable[i]).any():
                y = np.nanmax(np.where(stable, sw.average_cost, np.nan)) * 2.0
                ax.plot(BETAS[~stable[i]], np.full((~stable[i]).sum(), y), "x", color=color,
                        ms=4, label=f"unstable C-OCO runs, {label.split(' ')[0]}")
        marks = [
            (r["cert"], "certified β (Thm 2)", "k", "-."),
            (r["known"], "β*_known", "k", ":"),
            (r["fir5"].search.upper if r["fir5"].search else None,
             "adversarial FIR, H = 5", "#9467bd", "--"),
            (r["fir1"].search.upper if r["fir1"].search else None,
             "adversarial FIR, H = 1", "#2ca02c", "--"),
            (r["const"], "constant gains", "#8c564b", "-"),
            (r["M_star"], "learned gain abs(M*)", "#ff7f0e", "-"),
        ]
        for val, lab, color, ls in marks:
            if val is not None:
                ax.axvline(val, color=color, ls=ls, lw=1.1, label=f"{lab} = {val:.4g}")
        ax.set_xlim(-0.05, 5.05)
        ax.set_xlabel(r"$\beta$ (bound on $\|M_t\|_{\infty\to\infty}$)")
        ax.set_ylabel(r"$J_T/T$ (stable runs)")
        ax.grid(True, which="major", alpha=0.3)
        ax.legend(fontsize=8, loc="center right")
        ax.set_title(f"realization '{r['name']}': proven vs observed boundaries", fontsize=10)
        w = r["fir1"].search.witness if r["fir1"].search else None
        if w is not None:
            t = np.arange(w.log_norm.size)
            axw.plot(t, w.log_norm / np.log(10.0), color="#2ca02c", lw=0.6, alpha=0.35,
                     label="every step")
            if w.period < w.log_norm.size // 2:
                k = np.arange(w.log_norm.size - 1, -1, -w.period)[::-1]
                axw.plot(t[k], w.log_norm[k] / np.log(10.0), color="#1b5e20", lw=1.4,
                         label="once per period")
                axw.legend(fontsize=8, loc="lower right")
            axw.set_xlabel("time step t (homogeneous loop, d = 0)")
            axw.set_ylabel(r"$\log_{10}\|z_t\| / \|z_0\|$")
            axw.set_title(f"H = 1 witness at β = {w.beta:.4g}: {w.family}, period {w.period}, "
                          f"exact rate {w.exact_rate:.2e}/step", fontsize=9)
            axw.grid(True, alpha=0.3)
            if w.period <= 200:
                ins = axw.inset_axes([0.06, 0.55, 0.4, 0.38])
                m = w.gains[-w.period:, 0, 0]
                ins.step(np.arange(m.size + 1), np.append(m, m[-1]), where="post", color="k",
                         lw=0.9)
                ins.set_title("one period of m_t", fontsize=7)
                ins.tick_params(labelsize=6)
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("outdir", nargs="?", default=DEFAULT_OUT,
                        help="directory for the figures (default: %(default)s)")
    args = parser.parse_args(argv)
    out = Path(args.outdir)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    results = [study(n) for n in REALIZATIONS]
    path = out / "certificate_gap.png"
    plot(results, path)
    print(tables(results))
    print(f"\n({time.perf_counter() - t0:.1f} s)\nfigure: {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
