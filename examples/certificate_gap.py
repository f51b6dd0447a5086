"""Certified β vs the empirical stability boundaries of the paper's example.

For the realizations ``output`` and ``scaled`` of ``G(z) = 0.1/(z − 0.9)`` (the ones for which
``K = 0.15`` stabilises the true plant ``G F``) this script puts side by side, on one β axis:

1. the certified β of Theorem 2 (``robust_oco_cert.certify_margin``: norm-bounded
   ``‖Δ‖_{∞→∞} ≤ δ``, any LTV ``M`` with ``‖M_t‖ ≤ β``);
2. ``β*_known = 1/‖T_{ŵ←u^{oco}}‖_{∞→∞}`` (the true ``Δ = F − 1`` absorbed; exact for all LTV
   operators of gain β, Khammash & Pearson);
3. the exact boundary of the OCO gain class (``H``-tap FIR with time-varying coefficients,
   ``H = 1`` and ``H = 5``) from :func:`robust_oco_cert.boundary.stability_boundary`: a
   certified lower end (a verified extremal norm: every admissible gain sequence is stable) and
   a proven upper end (a periodic vertex sequence whose product has spectral radius above 1);
4. the smallest β at which the adversarial search of
   :func:`robust_oco_cert.validate.validate_certificate` *found* a diverging admissible gain
   sequence (an upper bound on the boundary, found by search; that it found none just below is
   not a proof of stability there);
5. the boundary of constant gains ``u^{oco} = m ŵ``, ``|m| ≤ β`` (LTI, a subset of the class);
6. the empirical boundary of the learning controller itself (C-OCO of the paper, ``H = 1``): the
   first β of a sweep at which the imperfect plant is unstable (criterion of
   :mod:`robust_oco_cert.reproduce`), and where its gain settles, ``|M*|``, the minimiser of the
   ideal cost for a constant estimate.

It also validates the two certificates (at the certified β and at ``0.999 β*_known``, no
admissible sequence may diverge) and draws, per realization, the β sweep with all boundaries and
the diverging sequence the adversarial search found (H = 1).

Run: ``PYTHONPATH=. python examples/certificate_gap.py [outdir]`` (84 s measured on a shared
2-core machine at load average 1 to 2); writes ``certificate_gap.png`` into ``outdir`` (default:
``robust_oco_cert_examples`` in the system's temporary directory) and prints Markdown tables.
"""

from __future__ import annotations

import argparse
import tempfile
import time
import warnings
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from robust_oco_cert import certify_margin  # noqa: E402
from robust_oco_cert.boundary import StabilityBoundary, stability_boundary  # noqa: E402
from robust_oco_cert.examples import lai_seiler  # noqa: E402
from robust_oco_cert.oco import OCOController  # noqa: E402
from robust_oco_cert.reproduce import GROWTH_LIMIT  # noqa: E402
from robust_oco_cert.rounding import directed  # noqa: E402
from robust_oco_cert.simulate import beta_sweep  # noqa: E402
from robust_oco_cert.systems import spectral_radius  # noqa: E402
from robust_oco_cert.validate import CertificateValidation, validate_certificate  # noqa: E402

#: Where the figures go unless a folder is given (docs/make_figures.py passes docs/figures).
DEFAULT_OUT = Path(tempfile.gettempdir()) / "robust_oco_cert_examples"

REALIZATIONS = ("output", "scaled")
BETAS = np.round(np.linspace(0.0, 5.0, 201), 12)
VALIDATE = {"T": 3000, "n_random": 16}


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
        with warnings.catch_warnings():  # the witness simulation may overflow: it diverges
            warnings.simplefilter("ignore", RuntimeWarning)
            out[f"exact{H}"] = stability_boundary(ex.plant, ex.K, ex.Delta, H=H)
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


def found_text(v: CertificateValidation) -> str:
    """The smallest β at which the adversarial search found a diverging sequence."""
    s = v.search
    if s is None or s.upper is None:
        return "none found"
    w = s.witness
    per = "" if w is None else f", period {w.period}"
    rate = "" if w is None else f", exact rate {w.exact_rate:.2e}/step"
    fam = "" if w is None else f" ({w.family}{per}{rate})"
    return f"found at {s.upper:.5g}{fam}"


def exact_text(b: StabilityBoundary) -> str:
    """``[certified, proven witness]`` with the witness period."""
    return (f"[{directed(b.beta, 8, up=False)}, {directed(b.beta_upper, 8, up=True)}] (width "
            f"{b.width:.1e}, witness period "
            f"{b.witness_period})")


def val_text(v: CertificateValidation | None) -> str:
    if v is None:
        return "n/a"
    word = "passed" if v.passed else "FAILED"
    return (f"{word}: {v.runs.n_runs} runs, 0 diverged, largest exact rate "
            f"{v.runs.max_exact_rate:.3g}/step" if v.passed else
            f"{word}: {int(v.runs.diverged.sum())} of {v.runs.n_runs} runs diverged")


def tables(results: list[dict[str, object]]) -> str:
    lines = [
        "| realization | certified β (Thm 2) | β*_known | exact boundary, H = 1 | exact "
        "boundary, H = 5 | constant-gain boundary | learned C-OCO: first unstable β | learned "
        "gain abs(M*) |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for r in results:
        rep = r["report"]
        cert = (directed(r["cert"], 4, up=False) if r["cert"] is not None
                else f"not certified ({rep.reason.split(':')[0]})")
        learned = "none in [0, 5]" if r["learned"] is None else f"{r['learned']:g}"
        lines.append(
            f"| {r['name']} | {cert} | {r['known']:.6g} | {exact_text(r['exact1'])} | "
            f"{exact_text(r['exact5'])} | {r['const']:.4g} | {learned} | {r['M_star']:.4g} |"
        )
    lines += ["", "| realization | diverging sequence found by the adversarial search, H = 1 | "
              "H = 5 |", "|---|---|---|"]
    for r in results:
        lines.append(f"| {r['name']} | {found_text(r['fir1'])} | {found_text(r['fir5'])} |")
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
            (r["exact5"].beta, "exact boundary, H = 5 (certified end)", "#9467bd", "--"),
            (r["exact1"].beta, "exact boundary, H = 1 (certified end)", "#2ca02c", "--"),
            (r["const"], "constant gains", "#8c564b", "-"),
            (r["M_star"], "learned gain abs(M*)", "#ff7f0e", "-"),
        ]
        for val, lab, color, ls in marks:
            if val is not None:
                proven = "certified" in lab or "known" in lab  # rounded down: still true
                text = directed(val, 4, up=False) if proven else f"{val:.4g}"
                ax.axvline(val, color=color, ls=ls, lw=1.1, label=f"{lab} = {text}")
        ax.set_xlim(-0.05, 5.05)
        ax.set_xlabel(r"$\beta$ (bound on $\|M_t\|_{\infty\to\infty}$)")
        ax.set_ylabel(r"$J_T/T$ (stable runs)")
        ax.grid(True, which="major", alpha=0.3)
        ax.legend(fontsize=8, loc="center right")
        ax.set_title(f"realization '{r['name']}': proven vs observed boundaries", fontsize=10)
        b = r["exact1"]
        if b.growth.size:
            t = np.arange(b.growth.size)
            p = b.witness_period
            axw.plot(t, b.growth, color="#2ca02c", lw=0.6, alpha=0.35, label="every step")
            k = np.arange(b.growth.size - 1, 0, -p)[::-1]
            axw.plot(t[k], b.growth[k], color="#1b5e20", lw=1.4, label="once per period")
            axw.legend(fontsize=8, loc="lower right")
            axw.set_xlabel("time step t (unit impulse of d at t = 0)")
            axw.set_ylabel(r"$\log_{10}\|x_t\|$")
            axw.set_title(f"H = 1 proven witness, period {p}, at β = {b.growth_beta:.4g} "
                          "(5 % above its end)", fontsize=9)
            axw.grid(True, alpha=0.3)
            ins = axw.inset_axes([0.06, 0.55, 0.4, 0.38])
            m = b.witness_gains[:, 0, 0]
            ins.step(np.arange(m.size + 1), np.append(m, m[-1]), where="post", color="k", lw=0.9)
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
