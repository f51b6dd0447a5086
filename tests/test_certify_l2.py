"""certify_margin(norm="l2") and the CLI flag: the l2 route through the one-call API."""

import json
import math

import cvxpy as cp
import numpy as np
import pytest

from robust_oco_cert import InputError, certify_margin, known_delta_beta, lai_seiler
from robust_oco_cert.cli import main
from robust_oco_cert.hinf import hinf_norm
from robust_oco_cert.kyp_search import lmi_beta_search

REL = 1e-6  # bisection width of lmi_beta_search is 1e-6 relative


def test_l2_report_matches_the_l2_module_called_directly():
    ex = lai_seiler()
    rep = certify_margin(ex.plant, ex.K, uncertainty=ex.Delta, norm="l2")
    delta2 = hinf_norm(ex.Delta).upper
    direct = lmi_beta_search(ex.lft(), delta2)
    assert rep.norm == "l2" and rep.certified
    assert rep.delta == pytest.approx(delta2, rel=1e-12)
    assert rep.beta == pytest.approx(direct.beta, rel=REL)
    assert rep.certificate.verify()
    kd = known_delta_beta(ex.lft(), ex.Delta, norm="l2")
    assert rep.known_delta.beta == pytest.approx(kd.beta)
    # l2 is less conservative than l-inf on this example (||F-1||_inf = 5.30 < ||F-1||_1 = 7.33)
    linf = certify_margin(ex.plant, ex.K, uncertainty=ex.Delta)
    assert rep.beta > 10 * linf.beta
    assert "induced l2 norm" in str(rep) and "per-step bound" in str(rep)
    json.dumps(rep.to_dict(), default=str)


def test_l2_with_delta_below_the_true_norm_is_rejected():
    ex = lai_seiler()
    with pytest.raises(InputError, match="below"):
        certify_margin(ex.plant, ex.K, uncertainty=ex.Delta, delta=1.0, norm="l2")


def test_l2_not_certified_is_a_status():
    ex = lai_seiler()
    rep = certify_margin(ex.plant, ex.K, delta=100.0, norm="l2")
    assert not rep.certified and math.isnan(rep.beta) and rep.reason


def test_unknown_norm_is_rejected():
    ex = lai_seiler()
    with pytest.raises(InputError, match="norm must be one of"):
        certify_margin(ex.plant, ex.K, delta=1.0, norm="l1")


def test_cli_norm_flag(capsys):
    assert main(["certify", "--example", "lai-seiler", "--norm", "l2", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["norm"] == "l2" and out["beta"] > 0.5


def test_destabilising_delta_is_not_certified_not_an_error(capsys):
    # realization "unit": K = 0.15 does not stabilise G F; that is an answer (exit 1)
    ex = lai_seiler("unit")
    rep = certify_margin(ex.plant, ex.K, uncertainty=ex.Delta)
    assert not rep.certified and rep.known_delta is None
    assert "does not stabilise the true plant" in rep.reason
    assert main(["certify", "--example", "lai-seiler", "--realization", "unit"]) == 1


def test_l2_certificate_round_trip_forgery_and_your_plant():
    """One Certificate for l2 too: JSON round trip, a forged beta fails, verify(against=)."""
    import dataclasses

    from robust_oco_cert import Certificate, build_lft, max_beta

    paper = build_lft((0.9, 0.1), 0.15)
    res = max_beta(paper, 5.3, norm="l2", rtol=1e-3)
    cert = res.certificate
    assert res.certified and cert.norm == "l2" and cert.beta == res.beta
    back = Certificate.from_json(cert.to_json())
    assert back.verify() and back.verify(against=paper)
    assert not dataclasses.replace(back, beta=back.beta * 1.01).verify()  # not what X proves
    harder = build_lft((0.99, 0.1), 0.05)  # slower plant, weaker baseline: X does not fit
    v = back.verify(against=harder)
    assert not v and "fails its solver-free check" in v.reason
    mimo = build_lft((np.diag([0.9, 0.5]), np.eye(2) * 0.1), np.eye(2) * 0.15)
    v = back.verify(against=mimo)
    assert not v and "yours has 4 states" in v.reason


def test_cli_saves_and_verifies_an_l2_certificate(tmp_path, capsys):
    path = tmp_path / "l2.json"
    assert main(["certify", "--example", "lai-seiler", "--norm", "l2", "--out", str(path)]) == 0
    capsys.readouterr()
    assert main(["verify", str(path), "--example", "lai-seiler"]) == 0
    assert "the KYP LMI holds" in capsys.readouterr().out


# --------------------------------------------------------------------------------------------
# the l2 path of certify_margin: the solver goes to the SDP, an unstable true loop is "not
# certified" as in l-inf, and no unproven bracket top is reported


@pytest.mark.skipif("SCS" not in cp.installed_solvers(), reason="needs SCS (the test extra)")
def test_l2_passes_the_solver_on(capsys):
    rep = certify_margin((0.9, 0.1), 0.15, delta=100.0, norm="l2", solver="scs")
    assert rep.result.solver == "SCS"
    assert main(["certify", "--example", "lai-seiler", "--norm", "l2", "--method", "lp"]) == 2
    assert "method" in capsys.readouterr().err


def test_l2_unstable_true_loop_is_not_certified_like_linf():
    ex = lai_seiler("unit")
    for norm in ("linf", "l2"):
        rep = certify_margin(ex.plant, ex.K, uncertainty=ex.Delta, norm=norm)
        assert not rep.certified and rep.known_delta is None
        assert "does not stabilise the true plant" in rep.reason


def test_l2_report_has_no_unproven_bracket_top():
    ex = lai_seiler()
    rep = certify_margin(ex.plant, ex.K, delta=5.3, norm="l2")
    assert rep.certified and math.isnan(rep.beta_upper) and rep.to_dict()["beta_upper"] is None
    assert rep.result.beta_infeasible >= rep.beta  # the SDP's claim, still reported as such
    text = str(rep)
    assert "top of bracket" not in text and "no proven bracket top" in text


def test_a_weight_is_used_in_its_own_norm_and_bounds_delta_w_inverse():
    """A fitted weight bounds ||Delta W^-1|| in one norm: another norm is refused, and with
    uncertainty= the certificate's delta is the certified ||Delta W^-1||, not ||Delta||
    (which, on top of the weight, gave 0.041 instead of 1.56)."""
    from robust_oco_cert import fit_uncertainty_weight
    from robust_oco_cert.report import _weighted_uncertainty
    from robust_oco_cert.weights import UncertaintyWeight

    ex = lai_seiler()
    W = fit_uncertainty_weight(ex.Delta)  # l2
    assert isinstance(W, UncertaintyWeight) and W.norm == "l2"
    with pytest.raises(InputError, match="fitted in the l2 norm .* certificate is in linf"):
        certify_margin(ex.plant, ex.K, delta=1.0, weight=W, norm="linf")
    rep = certify_margin(ex.plant, ex.K, uncertainty=ex.Delta, weight=W, norm="l2")
    ratio = hinf_norm(_weighted_uncertainty(ex.Delta, W, None, 1, "l2"))
    assert rep.certified and rep.delta == ratio.upper and ratio.lower <= W.bound <= 1.0
    plain = certify_margin(ex.plant, ex.K, delta=ratio.upper, weight=W, norm="l2")
    assert rep.beta == pytest.approx(plain.beta, rel=1e-5) and rep.beta > 1.5
    assert "||Delta W^-1||" in str(rep)
