"""Tests of robust_oco_cert.report: the one-call report, its notebook reprs and its plot."""

from __future__ import annotations

import math
import subprocess
import sys

import matplotlib
import pytest

from robust_oco_cert import Certificate, certify_margin, flexible_structure, lai_seiler, max_beta
from robust_oco_cert.kyp import LMI_MAX_STATES

matplotlib.use("Agg")


@pytest.fixture(scope="module")
def report():
    ex = lai_seiler()
    return certify_margin(ex.plant, ex.K, uncertainty=ex.Delta)


def test_notebook_reprs(report):
    class Printer:  # the part of IPython's RepresentationPrinter that _repr_pretty_ uses
        def __init__(self):
            self.out = ""

        def text(self, s):
            self.out += s

    p = Printer()
    report._repr_pretty_(p, False)
    assert p.out == str(report) and "certified beta (Theorem 2)  : 0.0534369" in p.out
    html = report._repr_html_()
    assert html.startswith("<table>") and "certified beta" in html and "0.0534369" in html
    cert = report.certificate
    assert isinstance(cert, Certificate)
    assert "<table>" in cert._repr_html_() and "theorem2" in cert._repr_html_()
    q = Printer()
    cert._repr_pretty_(q, False)
    assert q.out == repr(cert)


def test_plot_is_the_margin_curve(report):
    ax = report.plot(norms=("linf",), points=12)
    import matplotlib.pyplot as plt

    try:
        assert isinstance(ax, plt.Axes)
        (curve,) = [ln for ln in ax.get_lines() if ln.get_label().startswith("certified beta")]
        deltas, betas = curve.get_xdata(), curve.get_ydata()
        # the curve is max_beta at each delta (spot check), decreasing in delta
        assert betas[3] == max_beta(report.lft, float(deltas[3])).beta
        finite = [b for b in betas if not math.isnan(b)]
        assert all(x >= y for x, y in zip(finite, finite[1:], strict=False))
        labels = [ln.get_label() for ln in ax.get_lines()]
        assert any(lab.startswith("this report") for lab in labels)
        assert any(lab.startswith("known Delta") for lab in labels)
    finally:
        plt.close("all")


def test_plot_rejects_an_unknown_norm(report):
    from robust_oco_cert import InputError

    with pytest.raises(InputError, match="norms must be one of"):
        report.plot(norms=("l1",))


@pytest.fixture(scope="module")
def field_report():
    # 40 modes: P11 has 160 states, more than the l2 certificate's LMI handles
    fs = flexible_structure(40, n_inputs=1, seed=1)
    return certify_margin(fs.plant, fs.K, delta=0.05)


def test_default_plot_of_a_large_plant_draws_l_inf_and_says_why_not_l2(field_report):
    import matplotlib.pyplot as plt

    assert field_report.lft.P11.nstates > LMI_MAX_STATES
    try:
        ax = field_report.plot(points=6)
        labels = [ln.get_label() for ln in ax.get_lines()]
        assert any("l-inf" in lab for lab in labels) and not any("l2" in lab for lab in labels)
        assert any("l2 not drawn" in tx.get_text() for tx in ax.texts)
    finally:
        plt.close("all")


def test_l2_on_a_large_plant_is_refused_early(field_report):
    from robust_oco_cert import InputError

    with pytest.raises(InputError, match="norms: the l2 curve"):
        field_report.plot(norms=("linf", "l2"))
    fs = flexible_structure(40, n_inputs=1, seed=1)
    with pytest.raises(InputError, match=f"at most {LMI_MAX_STATES} are handled"):
        certify_margin(fs.plant, fs.K, delta=0.05, norm="l2")


def test_python_dash_m_runs_the_cli():
    proc = subprocess.run([sys.executable, "-m", "robust_oco_cert", "--version"],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0 and proc.stdout.strip()
