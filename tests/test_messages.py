"""Messages a newcomer meets name the argument at fault, in the words of the docs.

Each test feeds one common mistake (through the command line, whose input format is stable, or
the function that owns the check) and matches the message.
"""

from __future__ import annotations

import json
import re
from pathlib import Path

import control
import numpy as np
import pytest

from robust_oco_cert import DiscreteSystem, UnstableSystemError, as_system
from robust_oco_cert.cli import load_system_file, main
from robust_oco_cert.exceptions import CertificateFormatError, ContinuousTimeError
from robust_oco_cert.systems import continuous_time_hint

PAPER = {"A": [[0.9]], "B": [[0.1]], "K": [[0.15]]}


def _certify(capsys: pytest.CaptureFixture[str], tmp_path: Path, system: dict) -> tuple[int, str]:
    path = tmp_path / "plant.json"
    path.write_text(json.dumps(system))
    code = main(["certify", "--system", str(path)])
    return code, capsys.readouterr().err


def test_wrong_B_shape_is_not_only_blamed_on_K(capsys, tmp_path):
    # the user meant B = [[1], [1]] (one input) and typed a 2 x 2 B
    code, err = _certify(capsys, tmp_path, {"A": [[0.5, 0.0], [0.0, 0.5]],
                                            "B": [[1.0, 0.0], [0.0, 1.0]],
                                            "K": [[0.1, 0.1]], "delta": 0.1})
    assert code == 2
    assert re.search(r"nu the number of columns of B, which has shape \(2, 2\): if K is right, "
                     r"B has the wrong shape", err), err


def test_unstable_Delta_is_named(capsys, tmp_path):
    code, err = _certify(capsys, tmp_path, {**PAPER, "Delta_A": [[1.5]], "Delta_B": [[1.0]],
                                            "Delta_C": [[1.0]], "Delta_D": [[0.0]]})
    assert code == 2
    assert "the uncertainty Delta is not stable: eigenvalue 1.5 of its state matrix A" in err
    assert "of A has modulus" not in err


@pytest.mark.parametrize("A, B, K", [
    ([[-1.0, 0.0], [0.0, -2.0]], [[1.0], [1.0]], [[0.0, 0.0]]),   # Hurwitz A, K = 0
    ([[0.0, 1.0], [-2.0, -3.0]], [[0.0], [1.0]], [[1.0, 1.0]]),   # Hurwitz A - B K
])
def test_hurwitz_A_gets_a_continuous_time_hint(capsys, tmp_path, A, B, K):
    code, err = _certify(capsys, tmp_path, {"A": A, "B": B, "K": K, "delta": 0.1})
    assert code == 2
    assert re.search(r"K does not stabilise the nominal plant.*is Hurwitz \(every eigenvalue has "
                     r"negative real part\) but not Schur stable: if it comes from a "
                     r"continuous-time model.*control\.sample_system", err), err


def test_a_sampled_plant_with_too_aggressive_a_gain_gets_no_continuous_time_hint(capsys, tmp_path):
    # A = 0.9 (Schur, right half-plane) and A - B K = -1.6: a discrete plant, K too large
    code, err = _certify(capsys, tmp_path, {"A": [[0.9]], "B": [[0.1]], "K": [[25.0]],
                                            "delta": 0.1})
    assert code == 2 and "eigenvalue -1.6 of A - B K" in err and "Hurwitz" not in err


def test_hurwitz_hint_on_an_unstable_system():
    with pytest.raises(UnstableSystemError,
                       match=r"Delta is not stable.*Delta's A is Hurwitz.*cont2discrete"):
        DiscreteSystem([[-3.0]], [[1.0]], [[1.0]], [[0.0]]).check_stable("Delta")
    # a discrete-time unstable matrix that is not Hurwitz gets no such hint
    assert continuous_time_hint([[1.5]]) == ""
    assert continuous_time_hint([[-0.5]]) == ""  # Schur stable: nothing to explain


def test_dt_none_is_called_unspecified_not_continuous():
    # python-control 0.10: dt=None is an unspecified timebase, dt=0 continuous, dt=True discrete
    sys = control.ss([[-1.0]], [[1.0]], [[1.0]], [[0.0]], None)
    with pytest.raises(ContinuousTimeError,
                       match=r"sys has dt=None, which python-control reads as an unspecified "
                             r"timebase \(neither continuous nor discrete\).*dt=True"):
        as_system(sys, "sys")
    with pytest.raises(ContinuousTimeError, match=r"continuous-time \(dt=0\)"):
        as_system(control.ss([[-1.0]], [[1.0]], [[1.0]], [[0.0]], 0), "sys")


def test_random_bytes_npz_is_not_given_pickle_advice(tmp_path):
    path = tmp_path / "plant.npz"
    path.write_bytes(np.random.default_rng(0).bytes(300))
    with pytest.raises(CertificateFormatError,
                       match=r"plant\.npz is not a valid \.npz file .*numpy\.savez") as info:
        load_system_file(path)
    assert "pickle" not in str(info.value)


def test_out_on_a_not_certified_plant_says_so(capsys, tmp_path):
    out = tmp_path / "cert.json"
    code = main(["certify", "--example", "lai-seiler", "--realization", "scaled",
                 "--out", str(out)])
    err = capsys.readouterr().err
    assert code == 1 and not out.exists()
    assert f"not certified, so no certificate was written to {out}" in err


def test_not_certified_report_defines_its_terms(capsys):
    assert main(["certify", "--example", "lai-seiler", "--realization", "scaled"]) == 1
    text = capsys.readouterr().out
    assert "a_0" not in text and "top of bracket" not in text
    assert re.search(r"where a =\s+0\.272727 is the l-inf\s+gain of P11 from q \(the output of "
                     r"Delta\)\s+to p\[0\] \(the plant input\)", text), text
    assert "no certificate above        : n/a  (nothing certified: see status)" in text
    assert max(len(line) for line in text.splitlines()[:6]) <= 100
