"""Forged block structures: a stored block map or LMI layout that drops or rescales a channel of
``M`` must fail ``verify``, with and without ``against=``.

Reference case: a decoupled two-channel plant whose channel 1 is the paper's loop (``Δ = F − 1``,
certified β = 0.0534) and whose channel 2 has ``Δ = 0``. Moving the first ``u_oco`` column and
``ŵ`` row into a zero-bound "uncertainty" block multiplies them by 0, and ``β = 10`` then passes
the numeric checks; yet ``M_t = diag(m_t, 0)`` with ``|m_t| = 1.9`` in the paper's period-61
sign pattern destabilises the true loop (spectral radius of the product 1.002).
"""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from robust_oco_cert import (
    Certificate,
    InputError,
    OCOController,
    RLSController,
    SafetyFilter,
    build_lft,
    certify_margin,
    known_delta_beta,
    lai_seiler,
    max_beta,
    stability_boundary,
)
from robust_oco_cert._json import content_digest
from robust_oco_cert.kyp import lmi_data, solve_lmi
from robust_oco_cert.structure import Structure
from robust_oco_cert.systems import DiscreteSystem

A, B, K = np.diag([0.9, 0.5]), np.diag([0.1, 0.01]), np.diag([0.15, 0.0])


def _delta() -> DiscreteSystem:
    d = lai_seiler().Delta
    return DiscreteSystem(d.A, np.hstack([d.B, np.zeros((d.A.shape[0], 1))]),
                          np.vstack([d.C, np.zeros((1, d.A.shape[0]))]),
                          np.diag([float(d.D[0, 0]), 0.0]))


def _resign(body: dict) -> Certificate:
    body = {k: v for k, v in body.items() if k != "sha256"}
    body["sha256"] = content_digest(body)
    return Certificate.from_json(json.dumps(body))


def test_an_linf_block_map_that_moves_an_M_channel_is_refused():
    lft = build_lft((A, B), K)
    rep = certify_margin((A, B), K, uncertainty=_delta())
    assert rep.certified and rep.beta < 0.06
    body = rep.certificate.to_dict()
    body["blocks"] = {"row_of": [0, 0, 1, 2], "col_of": [0, 0, 1, 2],
                      "scales": [body["delta"], 0.0]}
    body["beta"], body["d_scales"] = 10.0, [12.0, 1e9, 1.0]
    forged = _resign(body)
    for v in (forged.verify(), forged.verify(recompute_norms=False), forged.verify(against=lft)):
        assert not v and "M_LTV block exactly the w_hat rows and u_oco columns" in v.reason
    # pairing q rows with other p columns (Delta not block diagonal) is refused too
    body["blocks"] = {"row_of": [0, 1, 2, 2], "col_of": [1, 0, 2, 2],
                      "scales": [body["delta"], body["delta"]]}
    v = _resign(body).verify(recompute_norms=False)
    assert not v and "pair the q rows and p columns" in v.reason


def test_an_l2_lmi_that_drops_an_M_channel_is_refused():
    lft = build_lft((A, B), K)
    rep = certify_margin((A, B), K, uncertainty=_delta(), norm="l2")
    assert rep.certified and rep.beta < 1.0
    body = rep.certificate.to_dict()
    delta = body["delta"]
    st = Structure(P11=lft.P11, row_of=np.array([0, 0, 1, 2]), col_of=np.array([0, 0, 1, 2]),
                   delta=np.array([delta, 0.0]), sizes=(2, 1), weighted=False)
    att = solve_lmi(st, np.array([delta, 0.0, 10.0]), "CLARABEL", [0])
    assert att.ok  # the LMI without the dropped channel does hold at beta = 10
    body["lmi"], body["beta"] = lmi_data(st, att).to_dict(), 10.0
    forged = _resign(body)
    for v in (forged.verify(), forged.verify(against=lft), forged.verify(against=lft.P11)):
        assert not v and ("w_hat row and u_oco column" in v.reason
                          or "M_LTV block exactly" in v.reason)


@pytest.mark.parametrize("norm", ["linf", "l2"])
def test_genuine_structured_certificates_still_verify(norm):
    lft = build_lft((A, B), K)
    rep = certify_margin((A, B), K, uncertainty=_delta(), norm=norm)
    cert = Certificate.from_json(rep.certificate.to_json())
    assert cert.verify() and cert.verify(against=lft)


def _paper_l2_body() -> dict:
    return max_beta(build_lft((0.9, 0.1), 0.15), 1.0, norm="l2").certificate.to_dict()


def test_an_l2_lmi_with_aliased_or_static_data_is_refused():
    """A kept row -1 (numpy's alias of the last w_hat row) made channel 0 report the M bound;
    an LMI for a 0-state system was not compared with the stored P11 (and a 0-state system
    passed without its D being checked)."""
    lft = build_lft((0.9, 0.1), 0.15)
    body = _paper_l2_body()
    body["lmi"]["keep_rows"] = [0, -1]
    aliased = _resign(body)
    for v in (aliased.verify(), aliased.verify(against=lft)):
        assert not v and "increasing indices of P11" in v.reason
    body = _paper_l2_body()
    body["beta"] = 1e6
    body["lmi"].update(P={"A": [], "B": [[], []], "C": [[], []], "D": [[0.0, 0.0], [0.0, 0.0]]},
                       X=[], scales=[1.0, 1e6])
    static = _resign(body)
    for v in (static.verify(), static.verify(against=lft)):
        assert not v and "states" in v.reason
    big_D = DiscreteSystem(np.zeros((0, 0)), np.zeros((0, 2)), np.zeros((2, 0)),
                           np.full((2, 2), 50.0))
    v = static.verify(against=big_D)
    assert not v and "fails its solver-free check" in v.reason


def test_a_coupling_hidden_by_underflowing_markov_parameters_is_not_decoupled():
    """Delta_10(z) = -60 z^-4 through gains 1e-300, 1e-300, 1e300, 1e300: every computed Markov
    parameter underflows to 0, but a path exists, so the blocks are coupled."""
    from robust_oco_cert.cli import _decoupled

    n = 5
    A = np.zeros((n, n))
    for i, g in enumerate([1e-300, 1e-300, 1e300, 1e300]):
        A[i + 1, i] = g
    B, C = np.zeros((n, 2)), np.zeros((2, n))
    B[0, 0], C[1, 4] = 1.0, -60.0
    D = DiscreteSystem(A, B, C, np.zeros((2, 2)))
    assert not _decoupled(D[[1], [0]])
    assert _decoupled(D[[0], [1]]) and _decoupled(D[[0], [0]])


def test_an_l2_block_that_owns_no_channel_cannot_raise_delta():
    body = _paper_l2_body()
    L = body["lmi"]
    L["scales"], L["mu"] = [1.0, 100.0, L["scales"][1]], [L["mu"][0], 1.0, L["mu"][1]]
    L["row_of"], L["col_of"] = [0, 2], [0, 2]
    body["delta"], body["d_scales"] = 100.0, [body["d_scales"][0], 1.0, 1.0]
    v = _resign(body).verify()
    assert not v and "owns no channel" in v.reason


def test_known_delta_and_boundary_licences_are_rechecked_for_the_loop():
    """Licences are recomputed for the wrapped loop with their Delta, not trusted: a rewritten
    beta (genuine 16.9, claimed 1000; M_t = -100 gives spectral radius 5.0 with Delta = 0.5)
    or a result of another plant is refused."""
    lft = build_lft((0.9, 0.1), 0.15)
    kd = known_delta_beta(lft, 0.5)
    sb = stability_boundary((0.9, 0.1), 0.15, 0.5, lift=1, n_constant=0, T=10)
    other = stability_boundary((0.5, 0.01), 0.0, 0.5, lift=1, n_constant=0, T=10)
    assert other.beta > 10 * sb.beta
    kw = {"H": 1, "eta": 1e-3, "Q": 1.0, "R": 0.1}
    for good in (kd, sb):
        SafetyFilter.from_certificate(good, H=1).wrap(RLSController((0.9, 0.1), 0.15, H=1))
    for bad in (dataclasses.replace(kd, beta=1e3), dataclasses.replace(sb, beta=1e3), other):
        with pytest.raises(InputError, match="does not hold for this loop"):
            SafetyFilter.from_certificate(bad, H=1).wrap(RLSController((0.9, 0.1), 0.15, H=1))
        with pytest.raises(InputError, match="does not hold for this loop"):
            OCOController.from_certificate(bad, (0.9, 0.1), 0.15, **kw)


def test_a_licence_is_read_from_its_proof_and_a_filter_matches_it():
    """A BetaResult's own beta rewritten (1000 for a proven 0.053), a linf boundary relabelled
    l2, or a filter whose beta is changed after it was built: none licenses more than proven."""
    lft = build_lft((0.9, 0.1), 0.15)
    res = max_beta(lft, 7.33)
    f = SafetyFilter.from_certificate(dataclasses.replace(res, beta=1e3), H=1)
    assert f.beta == res.certificate.beta < 0.06
    kw = {"H": 1, "eta": 1e-3, "Q": 1.0, "R": 0.1}
    assert OCOController.from_certificate(dataclasses.replace(res, beta=1e3), (0.9, 0.1), 0.15,
                                          **kw).beta == res.certificate.beta
    sb = stability_boundary((0.9, 0.1), 0.15, 0.5, lift=1, n_constant=0, T=10)
    relabelled = dataclasses.replace(sb, norm="l2")
    with pytest.raises(InputError, match="a stability boundary bounds"):
        SafetyFilter.from_certificate(relabelled, H=1).wrap(RLSController((0.9, 0.1), 0.15, H=1))
    g = SafetyFilter.from_certificate(res, H=1)
    g.beta = 1e3
    with pytest.raises(InputError, match="is not the set its certificate licenses"):
        g.wrap(RLSController((0.9, 0.1), 0.15, H=1))


@pytest.mark.parametrize("norm", ["linf", "l2"])
@pytest.mark.parametrize("form", ["explicit", "saturation"])
def test_gains_stay_within_beta_on_subnormal_windows(norm, form):
    f = SafetyFilter(9.58, 1, norm=norm, form=form)
    for w in (2.71e-162, 1e-200, 1e-321, 5e-324):
        st = f.filter(np.array([[50.0]]), np.array([w]))
        g = float(np.abs(st.gains).max())
        assert g <= 9.58 * (1 + 4e-16), (w, g)  # the saturation form may exceed by 1 ulp
