"""Regression tests: every bug the soundness campaign (issue 7) found, one test each.

Each test names the bug, how it was found and what the fix was; it fails on the code before
the fix.
"""

from __future__ import annotations

import dataclasses
import json
import math

import cvxpy as cp
import numpy as np
import pytest

from robust_oco_cert import Certificate, build_lft, certify, max_beta
from robust_oco_cert.certify import _digest
from robust_oco_cert.cli import main

#: Largest beta Theorem 2 can certify for the plant (0.9, 0.1, 0.15) at delta = 1 (the top of
#: the bracket of max_beta, rounded up): no certificate may claim more.
LAI_SEILER_BETA_TOP = 7.6923077


@pytest.fixture(scope="module")
def cert() -> Certificate:
    return max_beta(build_lft(0.9, 0.1, 0.15), 1.0).certificate


def _forged_json(cert: Certificate, **changes) -> str:
    """A certificate file edited by hand with a recomputed digest (the digest is integrity,
    not authenticity: anyone can recompute it)."""
    body = cert.to_dict()
    body.update(changes)
    body["sha256"] = _digest(body)
    return json.dumps(body)


# Bug 1 (campaign, solver-failure injection): a solver that returns a negative scale s made
# certify() return a "certified" certificate for beta = 100 (Theorem 2 allows at most 7.69),
# and verify() accepted it: with s < 0 the scaled row sums delta a + beta b / s are negative.
# Fix: the certified scaled norm is inf unless delta, beta >= 0 and the D-scales are positive
# and finite; verify() checks the same.
def test_bug1_negative_scale_from_a_broken_solver_certifies_nothing(monkeypatch):
    real = cp.Problem.solve

    def broken(self, *args, **kwargs):
        real(self, *args, **kwargs)
        for v in self.variables():
            v.save_value(np.array(-1.0))  # bypasses cvxpy's sign check, like a buggy solver

    monkeypatch.setattr(cp.Problem, "solve", broken)
    lft = build_lft(0.9, 0.1, 0.15)
    c = certify(lft, 1.0, 100.0, method="lp")
    assert not c.certified and not c.verify()
    res = max_beta(lft, 1.0, method="lp")
    assert not (res.status == "certified" and not res.beta >= 0)
    if res.status == "certified":
        assert 0 <= res.beta <= LAI_SEILER_BETA_TOP and res.certificate.verify()


@pytest.mark.parametrize("changes", [
    {"d_scales": (-1e-9, 1.0)},
    {"d_scales": (1.0, -1.0)},
    {"d_scales": (0.0, 1.0)},
    {"d_scales": (math.inf, 1.0)},
    {"beta": -5.0},
    {"delta": -100.0},
    {"beta": 100.0, "d_scales": (-1e-9, 1.0)},
    {"nu": 2},
    {"theorem": "theorem3"},
])
def test_bug1_verify_rejects_claims_outside_theorem2(cert, changes):
    forged = dataclasses.replace(cert, **changes)
    v = forged.verify()
    assert not v and v.reason


# Bug 2 (campaign, tampering): a certificate file without P11 and with N_upper scaled down
# "verified" at beta = 100, also through the CLI: verify() skipped the recomputation of the
# bounds on N silently when P11 was absent. Fix: with recompute_norms (the default) a
# certificate without P11 fails, with a reason.
def test_bug2_certificate_without_P11_does_not_verify(cert, tmp_path, capsys):
    text = _forged_json(cert, P11=None, beta=100.0,
                        N_upper=(np.asarray(cert.N_upper) * 0.01).tolist())
    forged = Certificate.from_json(text)
    assert forged.verify(recompute_norms=False)  # the stored numbers are consistent ...
    v = forged.verify()
    assert not v and "no P11" in v.reason  # ... but nothing ties them to a system
    path = tmp_path / "forged.json"
    path.write_text(text)
    assert main(["verify", str(path)]) == 1
    assert "NOT verified" in capsys.readouterr().out
