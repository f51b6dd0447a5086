"""Tests of the command line ``robust-oco-cert`` (robust_oco_cert.cli).

Exit codes (module docstring): 0 certified / verified, 1 not certified / not verified, 2 bad
input or error, with one line on stderr and no traceback. ``main`` is called in-process; one
test runs the installed console script.
"""

from __future__ import annotations

import importlib
import json
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path
from typing import Any

import cvxpy
import numpy as np
import pytest
from scipy.signal import tf2ss

from robust_oco_cert import build_lft, max_beta
from robust_oco_cert.certificate import Certificate, content_digest
from robust_oco_cert.cli import load_system_file, main
from robust_oco_cert.exceptions import CertificateFormatError, RobustOCOError

#: The paper's example (Section V): A, B, K of the ``output`` realization and F(z).
PAPER = {"A": [[0.9]], "B": [[0.1]], "K": [[0.15]]}
F_NUM, F_DEN = (0.1185, 0.1145), (1.0, -1.672, 0.9048)


def _run(capsys, *argv):
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def _one_line_error(err: str, *needles: str) -> None:
    assert "Traceback" not in err
    assert err.endswith("\n") and err.count("\n") == 1, err
    assert err.startswith("robust-oco-cert: error: ")
    for n in needles:
        assert n in err


def _paper_delta_matrices():
    Af, Bf, Cf, Df = tf2ss(F_NUM, F_DEN)
    return {"Delta_A": Af.tolist(), "Delta_B": Bf.tolist(), "Delta_C": Cf.tolist(),
            "Delta_D": (Df - 1.0).tolist()}


# ---------------------------------------------------------------------------------------------
# certify --example


def test_certify_example_prints_the_report(capsys):
    code, out, err = _run(capsys, "certify", "--example", "lai-seiler")
    assert code == 0 and err == ""
    assert "Lai & Seiler Section V example, realization 'output'" in out
    assert "status                      : certified" in out
    assert "certified beta (Theorem 2)  : 0.0534369" in out
    assert "known-Delta beta            : 1.17888" in out


def test_certify_example_not_certified_exits_1(capsys):
    code, out, err = _run(capsys, "certify", "--example", "lai-seiler", "--realization", "scaled")
    assert code == 1 and err == ""
    assert "not certified" in out and "no beta >= 0 is certifiable" in out


def test_certify_example_unstable_true_loop_is_not_certified(capsys):
    # realization 'unit': K = 0.15 does not stabilise G F (examples.py): not certified, exit 1,
    # and the report says why
    code, out, err = _run(capsys, "certify", "--example", "lai-seiler", "--realization", "unit")
    assert code == 1 and err == ""
    assert "not certified" in out and "does not stabilise the true plant" in out


@pytest.mark.parametrize("realization,code", [("output", 0), ("scaled", 1)])
def test_certify_json_is_strict_json(capsys, realization, code):
    rc, out, err = _run(capsys, "certify", "--example", "lai-seiler", "--realization",
                        realization, "--json")
    assert rc == code and err == ""

    def reject(constant):  # NaN / Infinity are not JSON (RFC 8259)
        raise ValueError(constant)

    data = json.loads(out, parse_constant=reject)
    assert data["status"] == ("certified" if code == 0 else "not certified")
    if code == 0:
        assert data["beta"] == pytest.approx(0.053437, abs=1e-6)
        assert data["certificate"]["format"] == "robust_oco_cert/certificate/v2"
        assert data["theorem1_beta"] is None  # nan -> null
    else:
        assert data["beta"] is None and data["certificate"] is None


def test_certify_options_method_delta_rtol(capsys):
    betas = {}
    for method in ("perron", "lp", "bisection"):
        code, out, _ = _run(capsys, "certify", "--example", "lai-seiler", "--json", "--method",
                            method, "--delta", "8.0", "--rtol", "1e-8")
        assert code == 1  # delta = 8 > 1 / a: nothing certifiable
        assert json.loads(out)["delta"] == 8.0
    for method in ("perron", "lp", "bisection"):
        code, out, _ = _run(capsys, "certify", "--example", "lai-seiler", "--json", "--method",
                            method)
        betas[method] = json.loads(out)["beta"]
        assert code == 0 and json.loads(out)["method"] == method
    assert max(betas.values()) == pytest.approx(min(betas.values()), rel=1e-8)


# ---------------------------------------------------------------------------------------------
# --out and verify


def test_out_then_verify(capsys, tmp_path):
    cert = tmp_path / "cert.json"
    code, out, _ = _run(capsys, "certify", "--example", "lai-seiler", "--out", str(cert))
    assert code == 0 and f"certificate written to {cert}" in out
    assert Certificate.from_json(cert.read_text()).verify()
    code, out, err = _run(capsys, "verify", str(cert))
    assert code == 0 and err == ""
    assert out.startswith("verified (for the P11 it stores): Certificate(certified")
    code, out, _ = _run(capsys, "verify", str(cert), "--example", "lai-seiler")
    assert code == 0
    assert out.startswith("verified for Lai & Seiler Section V example, realization 'output'")
    code, out, _ = _run(capsys, "verify", str(cert), "--example", "lai-seiler",
                        "--realization", "scaled")
    assert code == 1 and "recomputed from your P11" in out
    # --out with --json writes the same kind of file
    cert2 = tmp_path / "cert2.json"
    assert _run(capsys, "certify", "--example", "lai-seiler", "--json", "--out", str(cert2))[0] == 0
    assert _run(capsys, "verify", str(cert2))[0] == 0


@pytest.mark.parametrize("system, code, needle", [
    ({"A": [[0.9]], "B": [[0.1]], "K": [[0.15]], "delta": 7.0}, 0, "verified for system file"),
    ({"A": [[0.9]], "B": [[0.1]], "K": [[0.15]], "delta": 8.0}, 1,
     "the certificate covers ||Delta|| <= 7.32732343256673, but"),
    ({"A": [[0.9]], "B": [[0.1]], "K": [[0.15]], "Delta_A": [[0.5]], "Delta_B": [[1.0]],
      "Delta_C": [[0.1]], "Delta_D": [[0.0]]}, 0, "verified for system file"),
    ({"A": [[0.95]], "B": [[0.1]], "K": [[0.15]], "delta": 7.0}, 1, "recomputed from your P11"),
    ({"A": [[0.9, 0.0], [0.0, 0.5]], "B": [[0.1], [1.0]], "K": [[0.15, 0.0]], "delta": 1.0}, 1,
     "yours has 3 and 2"),
])
def test_verify_against_a_system_file(capsys, tmp_path, system, code, needle):
    cert = tmp_path / "cert.json"
    assert _run(capsys, "certify", "--example", "lai-seiler", "--out", str(cert))[0] == 0
    path = tmp_path / "plant.json"
    path.write_text(json.dumps(system))
    got, out, err = _run(capsys, "verify", str(cert), "--system", str(path))
    assert got == code and needle in out and err == ""


def test_tampered_certificate_file(capsys, tmp_path):
    from robust_oco_cert.certificate import content_digest as _digest

    cert = tmp_path / "cert.json"
    assert _run(capsys, "certify", "--example", "lai-seiler", "--out", str(cert))[0] == 0
    body = json.loads(cert.read_text())
    # altered number, digest left alone: format error, exit 2
    bad = dict(body, beta=body["beta"] * 1.5)
    cert.write_text(json.dumps(bad))
    code, _, err = _run(capsys, "verify", str(cert))
    assert code == 2
    _one_line_error(err, "sha256 digest")
    # altered number with a recomputed digest: parses, fails verification, exit 1
    body.pop("sha256")
    body["beta"] *= 1.5
    body["sha256"] = _digest(body)
    cert.write_text(json.dumps(body))
    code, out, err = _run(capsys, "verify", str(cert))
    assert code == 1 and err == "" and out.startswith("NOT verified: stored data give")


@pytest.mark.parametrize("content,needle", [
    ("{not json", "not valid JSON"),
    ('{"format": "other"}', "not a certificate"),
    (None, "does not exist"),
])
def test_verify_bad_files(capsys, tmp_path, content, needle):
    path = tmp_path / "c.json"
    if content is not None:
        path.write_text(content)
    code, _, err = _run(capsys, "verify", str(path))
    assert code == 2
    _one_line_error(err, needle)


# ---------------------------------------------------------------------------------------------
# certify --system


def test_system_json_with_delta(capsys, tmp_path):
    path = tmp_path / "sys.json"
    path.write_text(json.dumps({**PAPER, "delta": 1.0, "method": "lp"}))
    code, out, err = _run(capsys, "certify", "--system", str(path))
    assert code == 0 and err == ""
    assert f"system file {path}" in out and "(given)" in out
    assert "certified beta (Theorem 2)  : 7.6923\n" in out  # (1 - a) / (b c), a = 3/23, delta = 1


def test_system_json_and_npz_with_Delta_agree(capsys, tmp_path):
    dmat = _paper_delta_matrices()
    pj = tmp_path / "sys.json"
    pj.write_text(json.dumps({**PAPER, **dmat}))
    pz = tmp_path / "sys.npz"
    np.savez(pz, **{k: np.asarray(v) for k, v in {**PAPER, **dmat}.items()})
    outs = []
    for p in (pj, pz):
        code, out, err = _run(capsys, "certify", "--system", str(p), "--json")
        assert code == 0 and err == ""
        outs.append(json.loads(out))
    ex_code, ex_out, _ = _run(capsys, "certify", "--example", "lai-seiler", "--json")
    for o in outs:
        assert o["beta"] == json.loads(ex_out)["beta"]
        assert o["known_delta"]["beta"] == pytest.approx(1.17889, abs=1e-5)


def test_system_npz_with_delta(capsys, tmp_path):
    path = tmp_path / "sys.npz"
    np.savez(path, A=np.array([[0.9]]), B=np.array([[0.1]]), K=np.array([[0.15]]),
             delta=np.array(1.0))
    code, out, _ = _run(capsys, "certify", "--system", str(path))
    assert code == 0 and "7.69231" in out
    assert load_system_file(path)["delta"] == 1.0


def _write(tmp_path, name, payload):
    path = tmp_path / name
    if isinstance(payload, str | dict) and not name.endswith(".npz"):
        path.write_text(payload if isinstance(payload, str) else json.dumps(payload))
    elif isinstance(payload, bytes):
        path.write_bytes(payload)
    else:
        np.savez(path, **payload)
    return path


@pytest.mark.parametrize("name,payload,needle", [
    ("wrong.json", {**PAPER, "delta": 1.0, "gain": 3}, "unknown keys in wrong.json: ['gain']"),
    ("missing.json", {"A": [[0.9]], "delta": 1.0}, "lacks required keys ['B']"),
    ("nok.json", {"A": [[0.9]], "B": [[0.1]], "delta": 1.0}, "either as K (a static gain)"),
    ("bothk.json", {**PAPER, "delta": 1.0, "K_A": [[0.5]], "K_B": [[1.0]], "K_C": [[0.075]],
                    "K_D": [[0.0]]}, "not both or neither"),
    ("partialk.json", {"A": [[0.9]], "B": [[0.1]], "K_A": [[0.5]], "delta": 1.0},
     "give all of K_A, K_B, K_C, K_D"),
    ("unstablek.json", {"A": [[0.9]], "B": [[0.1]], "K_A": [[0.5]], "K_B": [[1.0]],
                        "K_C": [[-5.0]], "K_D": [[0.0]], "delta": 1.0}, "does not stabilise"),
    ("nodelta.json", PAPER, "must give delta or Delta_A..Delta_D"),
    ("partial.json", {**PAPER, "Delta_A": [[0.5]]}, "give all of Delta_A"),
    ("text.json", {**PAPER, "A": [["a"]], "delta": 1.0}, "A must be a numeric array"),
    ("bool.json", {**PAPER, "delta": True}, "delta must be a numeric array; found dtype bool"),
    ("null.json", {**PAPER, "K": None, "delta": 1.0}, "K must be a numeric array"),
    ("vector.json", {**PAPER, "delta": [1.0, 2.0]}, "delta must be one number"),
    ("ragged.json", {**PAPER, "A": [[0.9, 0.1], [0.2]], "delta": 1.0}, "inhomogeneous"),
    ("nan.json", '{"A": [[NaN]], "B": [[0.1]], "K": [[0.15]], "delta": 1}', "finite"),
    ("negative.json", {**PAPER, "delta": -1.0}, "delta must be nonnegative"),
    ("shape.json", {**PAPER, "B": [[0.1, 0.2]], "delta": 1.0}, "K must map"),
    ("unstable.json", {**PAPER, "K": [[-5.0]], "delta": 1.0}, "does not stabilise"),
    ("method.json", {**PAPER, "delta": 1.0, "method": "simplex"}, "method must be one of"),
    ("list.json", "[1, 2]", "must hold a JSON object"),
    ("broken.json", '{"A": ', "is not valid JSON"),
    ("object.npz", {"A": np.array([[0.9]]), "B": np.array([None], dtype=object),
                    "K": np.array([[0.15]]), "delta": np.array(1.0)}, "Object arrays cannot"),
    ("notzip.npz", b"this is not an npz file", "notzip.npz is not a valid .npz file"),
    ("sys.txt", "A B K", "must be .json or .npz"),
])
def test_malformed_system_files_exit_2_with_one_line(capsys, tmp_path, name, payload, needle):
    path = _write(tmp_path, name, payload)
    code, out, err = _run(capsys, "certify", "--system", str(path))
    assert code == 2 and out == ""
    _one_line_error(err, needle)


def test_npy_saved_as_npz_and_missing_file(capsys, tmp_path):
    path = tmp_path / "array.npz"
    with open(path, "wb") as fh:
        np.save(fh, np.eye(2))
    code, _, err = _run(capsys, "certify", "--system", str(path))
    assert code == 2
    _one_line_error(err, "is not an .npz archive")
    code, _, err = _run(capsys, "certify", "--system", str(tmp_path / "none.json"))
    assert code == 2
    _one_line_error(err, "does not exist")


def test_unwritable_out_exits_2(capsys, tmp_path):
    code, _, err = _run(capsys, "certify", "--example", "lai-seiler", "--out",
                        str(tmp_path / "no" / "such" / "dir" / "c.json"))
    assert code == 2
    _one_line_error(err, "No such file or directory")


@pytest.mark.parametrize("extra, needle", [
    (("--H", "5"), "--H applies to --norm l2 only"),
    (("--norm", "l2", "--H", "0"), "H must be an integer >= 1"),
    (("--norm", "l2", "--rtol", "2"), "rtol must be in (0, 1)"),
])
def test_meaningless_options_exit_2(capsys, extra, needle):
    code, _, err = _run(capsys, "certify", "--example", "lai-seiler", *extra)
    assert code == 2
    _one_line_error(err, needle)


def test_a_closed_pipe_is_not_an_error(monkeypatch):
    cli = importlib.import_module("robust_oco_cert.cli")

    def closed(args):
        raise BrokenPipeError(32, "Broken pipe")

    monkeypatch.setattr(cli, "_cmd_certify", closed)
    monkeypatch.setattr(cli.os, "dup2", lambda *a: None)  # keep pytest's stdout
    assert main(["certify", "--example", "lai-seiler"]) == 0


def test_internal_errors_exit_2_not_1(capsys, monkeypatch):
    # the module that defines certify_margin
    certify_module = importlib.import_module("robust_oco_cert.report")

    def broken(*args, **kwargs):
        raise KeyError("oops")

    monkeypatch.setattr(certify_module, "certify_margin", broken)
    code, _, err = _run(capsys, "certify", "--example", "lai-seiler")
    assert code == 2 and "Traceback" not in err and err.count("\n") == 1
    assert err.startswith("robust-oco-cert: internal error: KeyError")


def test_usage_errors_exit_2(capsys):
    for argv in ([], ["certify"], ["certify", "--example", "other"],
                 ["certify", "--example", "lai-seiler", "--system", "x.json"],
                 ["verify"], ["certify", "--example", "lai-seiler", "--delta", "abc"]):
        with pytest.raises(SystemExit) as exc:
            main(argv)
        assert exc.value.code == 2
        err = capsys.readouterr().err
        assert "Traceback" not in err and "robust-oco-cert: error:" in err


def test_version(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["--version"])
    assert exc.value.code == 0 and capsys.readouterr().out.startswith("robust-oco-cert 0.")


@pytest.mark.skipif(shutil.which("robust-oco-cert") is None,
                    reason="console script robust-oco-cert not installed on PATH")
def test_installed_console_script(tmp_path):
    cert = tmp_path / "c.json"
    proc = subprocess.run(["robust-oco-cert", "certify", "--example", "lai-seiler", "--out",
                           str(cert)], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert "certified beta (Theorem 2)  : 0.0534369" in proc.stdout
    proc = subprocess.run(["robust-oco-cert", "verify", str(cert)], capture_output=True,
                          text=True, timeout=120)
    assert proc.returncode == 0 and proc.stdout.startswith("verified (for the P11 it stores):")


def test_system_file_with_an_lti_baseline(capsys, tmp_path):
    # K(z) = 0.075 / (z - 0.5) from x, as in the tutorial "Your own estimator and an LTI
    # baseline K(z)": the CLI must give the Python API's numbers, and verify --system must
    # check the certificate against that K(z)
    from robust_oco_cert import certify_margin, lai_seiler

    ex = lai_seiler()
    Kz = ([[0.5]], [[1.0]], [[0.075]], [[0.0]])
    system = {"A": ex.A.tolist(), "B": ex.B.tolist(), "delta": 2.0,
              **{f"K_{m}": v for m, v in zip("ABCD", Kz, strict=True)}}
    path = tmp_path / "kz.json"
    path.write_text(json.dumps(system))
    cert = tmp_path / "cert.json"
    code, out, _ = _run(capsys, "certify", "--system", str(path), "--json", "--out", str(cert))
    rep = certify_margin(ex.plant, Kz, delta=2.0)
    assert rep.certified and code == 0
    assert json.loads(out)["beta"] == pytest.approx(rep.beta, rel=1e-12)
    code, out, _ = _run(capsys, "verify", str(cert), "--system", str(path))
    assert code == 0 and "verified for system file" in out
    # a slower plant with the static K = 0.15 certifies only beta = 2.19 < 3.27 at delta = 2
    other = tmp_path / "other.json"
    other.write_text(json.dumps({"A": [[0.95]], "B": [[0.1]], "K": [[0.15]], "delta": 2.0}))
    code, out, _ = _run(capsys, "verify", str(cert), "--system", str(other))
    assert code == 1 and "NOT verified" in out


# --------------------------------------------------------------------------------------------
# hostile input: system files, options, command lines and certificate files

VALID_SYSTEM = {"A": [[0.9]], "B": [[0.1]], "K": [[0.15]], "delta": 1.0}


def _json_file(tmp: Path, name: str, content: Any, *, raw: bool = False) -> Path:
    path = tmp / name
    if isinstance(content, bytes):
        path.write_bytes(content)
    else:
        path.write_text(content if raw else json.dumps(content))
    return path


def _npz_file(tmp: Path, name: str, **arrays: Any) -> Path:
    path = tmp / name
    with open(path, "wb") as fh:
        np.savez(fh, **arrays)
    return path


def _with(**changes: Any) -> dict[str, Any]:
    out = dict(VALID_SYSTEM)
    for k, v in changes.items():
        if v is _DROP:
            out.pop(k)
        else:
            out[k] = v
    return out


_DROP = object()

#: Hostile ``--system`` JSON files: (id, content, raw text?).
HOSTILE_JSON: list[tuple[str, Any, bool]] = [
    ("not-json", "{A: [[0.9]]", True),
    ("empty-file", "", True),
    ("json-list", [1, 2, 3], False),
    ("json-null", None, False),
    ("json-string", "A", False),
    ("binary", b"\x89PNG\r\n\x1a\n\x00\xff\xfe", False),
    ("utf16", '{"A": 1}'.encode("utf-16"), False),
    ("deep-nesting", "[" * 100_000 + "]" * 100_000, True),
    ("deep-nesting-in-A", '{"A": ' + "[" * 50_000 + "]" * 50_000 + ', "B": 1, "K": 1, '
                          '"delta": 1}', True),
    ("missing-A", _with(A=_DROP), False),
    ("missing-delta-and-Delta", _with(delta=_DROP), False),
    ("unknown-key", _with(evil="rm -rf /"), False),
    ("A-string", _with(A="[[0.9]]"), False),
    ("A-dict", _with(A={"x": 1}), False),
    ("A-ragged", _with(A=[[0.9, 0.1], [0.2]]), False),
    ("A-bool", _with(A=[[True]]), False),
    ("A-null", _with(A=None), False),
    ("A-NaN-literal", '{"A": [[NaN]], "B": [[0.1]], "K": [[0.15]], "delta": 1}', True),
    ("A-Infinity-literal", '{"A": [[Infinity]], "B": [[0.1]], "K": [[0.15]], "delta": 1}', True),
    ("A-1e400", '{"A": [[1e400]], "B": [[0.1]], "K": [[0.15]], "delta": 1}', True),
    ("A-huge-int", '{"A": [[' + "9" * 500 + ']], "B": [[0.1]], "K": [[0.15]], "delta": 1}',
     True),
    ("A-unstable-K-not-stabilising", _with(A=[[2.0]], K=[[0.0]]), False),
    ("A-not-square", _with(A=[[0.9, 0.1]]), False),
    ("B-wrong-rows", _with(B=[[0.1], [0.2]]), False),
    ("K-wrong-shape", _with(K=[[0.1, 0.2]]), False),
    ("delta-negative", _with(delta=-1.0), False),
    ("delta-string", _with(delta="1.0"), False),
    ("delta-list", _with(delta=[1.0, 2.0]), False),
    ("delta-NaN", '{"A": [[0.9]], "B": [[0.1]], "K": [[0.15]], "delta": NaN}', True),
    ("delta-inf", '{"A": [[0.9]], "B": [[0.1]], "K": [[0.15]], "delta": Infinity}', True),
    ("method-unknown", _with(method="simplex"), False),
    ("method-list", _with(method=["lp", "perron"]), False),
    ("method-dict", _with(method={"x": 1}), False),
    ("Delta-partial", _with(delta=_DROP, Delta_A=[[0.5]]), False),
    ("Delta-unstable", _with(delta=_DROP, Delta_A=[[1.5]], Delta_B=[[1.0]], Delta_C=[[1.0]],
                             Delta_D=[[0.0]]), False),
    ("Delta-wrong-dims", _with(delta=_DROP, Delta_A=[[0.5]], Delta_B=[[1.0, 1.0]],
                               Delta_C=[[1.0]], Delta_D=[[0.0]]), False),
]


def _run_cli(argv: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str, str]:
    try:
        code = main(argv)
    except SystemExit as exc:  # argparse exits by itself on a bad command line
        code = int(exc.code) if exc.code is not None else 0
    out, err = capsys.readouterr()
    return code, out, err


def _assert_clean_error(code: int, err: str, *, expect: int = 2) -> None:
    assert code == expect, err
    assert "Traceback" not in err
    assert "internal error" not in err, f"a foreign exception reached the CLI: {err}"
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("robust-oco-cert: error:"), err


@pytest.mark.parametrize("name, content, raw", HOSTILE_JSON, ids=[h[0] for h in HOSTILE_JSON])
def test_cli_certify_hostile_json(name, content, raw, tmp_path, capsys):
    path = _json_file(tmp_path, "system.json", content, raw=raw)
    code, out, err = _run_cli(["certify", "--system", str(path)], capsys)
    _assert_clean_error(code, err)


def _hostile_npz(tmp: Path, name: str) -> Path:
    ok = {k: np.asarray(v, dtype=float) for k, v in VALID_SYSTEM.items()}
    if name == "object-array":
        return _npz_file(tmp, "s.npz", **{**ok, "A": np.array([[0.9]], dtype=object)})
    if name == "pickled-object":
        return _npz_file(tmp, "s.npz", **{**ok, "A": np.array([{"x": 1}], dtype=object)})
    if name == "string-array":
        return _npz_file(tmp, "s.npz", **{**ok, "A": np.array([["0.9"]])})
    if name == "bool-array":
        return _npz_file(tmp, "s.npz", **{**ok, "A": np.array([[True]])})
    if name == "complex-array":
        return _npz_file(tmp, "s.npz", **{**ok, "A": np.array([[0.9 + 1j]])})
    if name == "datetime-array":
        return _npz_file(tmp, "s.npz", **{**ok, "A": np.array(["2020-01-01"],
                                                              dtype="datetime64[D]")})
    if name == "structured-array":
        return _npz_file(tmp, "s.npz", **{**ok, "A": np.zeros(1, dtype=[("a", float)])})
    if name == "nan-array":
        return _npz_file(tmp, "s.npz", **{**ok, "A": np.array([[np.nan]])})
    if name == "wrong-key":
        return _npz_file(tmp, "s.npz", **{**ok, "evil": np.zeros(1)})
    if name == "missing-key":
        return _npz_file(tmp, "s.npz", **{k: v for k, v in ok.items() if k != "K"})
    if name == "delta-array":
        return _npz_file(tmp, "s.npz", **{**ok, "delta": np.ones(3)})
    if name == "method-bytes":
        return _npz_file(tmp, "s.npz", **{**ok, "method": np.array([b"lp"])})
    if name == "npy-renamed":
        path = tmp / "s.npz"
        with open(path, "wb") as fh:
            np.save(fh, np.eye(2))
        return path
    if name == "garbage-zip":
        path = tmp / "s.npz"
        with zipfile.ZipFile(path, "w") as zf:
            zf.writestr("A.npy", b"not an npy file at all")
        return path
    if name == "truncated":
        path = _npz_file(tmp, "s.npz", **ok)
        path.write_bytes(path.read_bytes()[:40])
        return path
    if name == "empty-file":
        path = tmp / "s.npz"
        path.write_bytes(b"")
        return path
    if name == "directory":
        path = tmp / "dir.npz"
        path.mkdir()
        return path
    raise AssertionError(name)


HOSTILE_NPZ = ["object-array", "pickled-object", "string-array", "bool-array", "complex-array",
               "datetime-array", "structured-array", "nan-array", "wrong-key", "missing-key",
               "delta-array", "method-bytes", "npy-renamed", "garbage-zip", "truncated",
               "empty-file", "directory"]


@pytest.mark.parametrize("name", HOSTILE_NPZ)
def test_cli_certify_hostile_npz(name, tmp_path, capsys):
    path = _hostile_npz(tmp_path, name)
    code, out, err = _run_cli(["certify", "--system", str(path)], capsys)
    _assert_clean_error(code, err)


def test_npz_object_arrays_are_never_unpickled(tmp_path, monkeypatch):
    # allow_pickle=False: loading must refuse object arrays before anything is unpickled
    import pickle

    calls = []
    monkeypatch.setattr(pickle, "loads", lambda *a, **k: calls.append(a) or None)
    path = _hostile_npz(tmp_path, "pickled-object")
    with pytest.raises(CertificateFormatError):
        load_system_file(path)
    assert not calls


@pytest.mark.parametrize("argv_tail", [
    ["--delta", "nan"], ["--delta", "-1"], ["--delta", "inf"], ["--delta", "abc"],
    ["--delta", "1e999"], ["--rtol", "nan"], ["--rtol", "0"], ["--rtol", "2"],
    ["--rtol", "-1e-9"], ["--rtol", "abc"], ["--method", "simplex"], ["--realization", "x"],
    ["--bogus"],
], ids=lambda a: " ".join(a))
def test_cli_certify_hostile_options(argv_tail, capsys):
    code, out, err = _run_cli(["certify", "--example", "lai-seiler", *argv_tail], capsys)
    _assert_clean_error(code, err)


@pytest.mark.parametrize("argv", [
    [], ["nonsense"], ["certify"], ["certify", "--system"], ["verify"],
    ["certify", "--example", "lai-seiler", "--system", "x.json"],
    ["certify", "--system", "/nonexistent/system.json"],
    ["certify", "--system", "system.txt"],
    ["verify", "/nonexistent/cert.json"],
    ["reproduce"],
], ids=lambda a: " ".join(a) or "no-arguments")
def test_cli_bad_command_lines(argv, capsys):
    code, out, err = _run_cli(argv, capsys)
    _assert_clean_error(code, err)


#: A genuine certificate of the paper's example (delta = 1).
CERT = max_beta(build_lft((0.9, 0.1), 0.15), 1.0).certificate


def _cert_body(**changes: Any) -> dict[str, Any]:
    body = CERT.to_dict()
    body.update(changes)
    return body


#: Hostile certificate files: (id, text, expected exit code). 2 = refused as malformed,
#: 1 = parsed but NOT verified, 12 = either (the field is checked by from_json or by verify).
#: Forged files carry a recomputed digest (the digest is only an integrity check), so they
#: reach the field checks and verify().
def _forged(**changes: Any) -> str:
    body = _cert_body(**changes)
    body["sha256"] = content_digest(body)
    return json.dumps(body)


HOSTILE_CERTS: list[tuple[str, str, int]] = [
    ("not-json", "{", 2),
    ("json-list", "[]", 2),
    ("deep-nesting", "[" * 100_000 + "]" * 100_000, 2),
    ("wrong-format", json.dumps({"format": "something/else"}), 2),
    ("stale-digest", json.dumps(_cert_body(beta=1000.0) | {"sha256": CERT.to_dict().get(
        "sha256", "0" * 64)}), 2),
    ("no-digest", json.dumps(_cert_body(beta=1000.0)), 2),
    ("forged-beta", _forged(beta=1000.0), 1),
    ("forged-beta-and-N", _forged(beta=1000.0, N_upper=(np.asarray(CERT.N_upper) * 1e-4
                                                        ).tolist()), 1),
    ("forged-no-P11", _forged(P11=None, beta=1000.0,
                              N_upper=(np.asarray(CERT.N_upper) * 1e-4).tolist()), 1),
    ("forged-negative-scale", _forged(d_scales=[-1e-9, 1.0], beta=1000.0), 12),
    ("forged-zero-scale", _forged(d_scales=[0.0, 1.0]), 12),
    ("forged-negative-beta", _forged(beta=-1.0), 12),
    ("forged-negative-delta", _forged(delta=-1.0), 12),
    ("forged-nu", _forged(nu=5), 12),
    ("forged-nu-float", _forged(nu=1.7), 12),
    ("forged-N-shape", _forged(N_upper=[[1.0]]), 12),
    ("forged-N-negative", _forged(N_upper=(-np.asarray(CERT.N_upper)).tolist()), 12),
    ("forged-N-nan", _forged(N_upper=[[None, None], [None, None]]), 12),
    ("forged-theorem", _forged(theorem="theorem3"), 12),
    ("forged-status", _forged(status="certified!"), 12),
    ("forged-P11-unstable", _forged(P11={"A": [[1.5, 0.0], [0.0, 0.0]], "B": [[1.0, 1.0],
                                         [0.0, 0.0]], "C": [[1.0, 0.0], [0.0, 1.0]],
                                         "D": [[0.0, 1.0], [0.0, 0.0]]}), 12),
    ("forged-P11-shape", _forged(P11={"A": [[0.5]], "B": [[1.0]], "C": [[1.0]],
                                      "D": [[0.0]]}), 12),
    ("forged-P11-string", _forged(P11="x"), 12),
    ("forged-rtol", _forged(norm_rtol=5.0), 12),
    ("forged-strictness", _forged(strictness="abc"), 12),
    ("forged-d-scales-short", _forged(d_scales=[1.0]), 12),
]


@pytest.mark.parametrize("name, text, expect", HOSTILE_CERTS, ids=[h[0] for h in HOSTILE_CERTS])
def test_cli_verify_hostile_certificates(name, text, expect, tmp_path, capsys):
    path = tmp_path / "cert.json"
    path.write_text(text)
    code, out, err = _run_cli(["verify", str(path)], capsys)
    if expect == 1 or (expect == 12 and code == 1):
        assert code == 1 and "NOT verified" in out and not err, (code, out, err)
    else:
        _assert_clean_error(code, err)
    # the library says the same: never a verified certificate (a refusal may also be an error
    # of ours, e.g. an unstable P11 has no norm to recompute)
    try:
        assert not Certificate.from_json(text).verify()
    except RobustOCOError as exc:
        assert str(exc).strip()


def test_cli_genuine_certificate_round_trip(tmp_path, capsys):
    out_file = tmp_path / "cert.json"
    code, out, err = _run_cli(["certify", "--example", "lai-seiler", "--out", str(out_file)],
                              capsys)
    assert code == 0 and not err
    code, out, err = _run_cli(["verify", str(out_file)], capsys)
    assert code == 0 and out.startswith("verified")


def test_cli_unwritable_outputs(tmp_path, capsys):
    code, out, err = _run_cli(["certify", "--example", "lai-seiler", "--out",
                               str(tmp_path / "missing-dir" / "c.json")], capsys)
    _assert_clean_error(code, err)
    blocker = tmp_path / "file"
    blocker.write_text("x")
    code, out, err = _run_cli(["reproduce", "--out", str(blocker / "sub"), "--quiet"], capsys)
    _assert_clean_error(code, err)


def test_cli_solver_failure_is_a_clean_error(monkeypatch, capsys):
    def fail(self, *args, **kwargs):
        raise cvxpy.error.SolverError("injected failure")

    monkeypatch.setattr(cvxpy.Problem, "solve", fail)
    code, out, err = _run_cli(["certify", "--example", "lai-seiler", "--method", "lp"], capsys)
    _assert_clean_error(code, err)
    assert "solver" in err.lower()


@pytest.mark.parametrize("argv", [
    ["certify", "--system", "/nonexistent.json"],
    ["verify", "-"],
    ["certify", "--example", "lai-seiler", "--delta", "nan"],
])
def test_cli_subprocess_never_prints_a_traceback(argv):
    proc = subprocess.run([sys.executable, "-m", "robust_oco_cert", *argv],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2, proc.stderr
    assert "Traceback" not in proc.stderr and "Traceback" not in proc.stdout


@pytest.mark.parametrize("name, content", [
    ("s.npz", b""),
    ("s.npz", b"PK\x03\x04" + b"\x00" * 30),
    ("s.json", ("[" * 100_000 + "]" * 100_000).encode()),
])
def test_broken_system_files_are_format_errors_not_internal_errors(name, content, tmp_path, capsys):
    path = tmp_path / name
    path.write_bytes(content)
    with pytest.raises(CertificateFormatError):
        load_system_file(path)
    assert main(["certify", "--system", str(path)]) == 2
    err = capsys.readouterr().err
    assert "internal error" not in err and "Traceback" not in err


def test_verify_checks_the_block_structure_of_a_structured_certificate(capsys, tmp_path):
    """A certificate for Delta = diag(Delta_1, Delta_2), ||Delta_1|| <= 100, Delta_2 = 0, covers
    neither a file's Delta = diag(0, -8) (unstable already with M = 0) nor a scalar delta (which
    says nothing of the structure); a decoupled Delta within the block bounds it covers."""
    A, B, K = np.diag([0.5, 0.9]), np.diag([0.01, 0.1]), np.diag([0.0, 0.15])
    cert = max_beta(build_lft((A, B), K), [100.0, 0.0], blocks=[1, 1]).certificate
    path = tmp_path / "cert.json"
    path.write_text(cert.to_json())
    base = {"A": A.tolist(), "B": B.tolist(), "K": K.tolist()}

    def delta_file(D):
        return _write(tmp_path, f"plant{abs(hash(str(D)))}.json",
                      {**base, "Delta_A": [], "Delta_B": [[], []], "Delta_C": [[], []],
                       "Delta_D": D})

    for plant, needle in [
        (delta_file([[0.0, 0.0], [0.0, -8.0]]), "covers ||Delta|| <= 0.0 on channels (1,)"),
        (delta_file([[50.0, 0.0], [1e-3, 0.0]]), "couples channels (1,) and (0,)"),
        (_write(tmp_path, "plant.json", {**base, "delta": 8.0}), "a scalar delta does not say"),
    ]:
        code, out, _ = _run(capsys, "verify", str(path), "--system", str(plant))
        assert code == 1 and needle in out
    code, out, _ = _run(capsys, "verify", str(path), "--system",
                        str(delta_file([[-50.0, 0.0], [0.0, 0.0]])))
    assert code == 0 and "verified for system file" in out
    assert "blocks: channels (0,) <= 100.0, (1,) <= 0.0" in repr(cert)


def test_an_l2_certificate_reads_a_files_delta_as_an_linf_bound(capsys, tmp_path):
    """The file's delta bounds ||Delta||_inf->inf; for l2 the sound H-inf bound is sqrt(nu)
    delta. Reference case: P_pq(1) = [[1, 1], [0, 0]] has ||P_pq||_Hinf = sqrt(2), and
    Delta = [[d, 0], [d, 0]] with ||Delta||_inf->inf = d = 0.95 / sqrt(2) destabilises the
    loop with M = 0 (eigenvalue 1.0859): reading d as the H-inf bound certified it."""
    A, B, K = 0.5 * np.eye(2), np.eye(2), np.array([[-0.25, -0.25], [0.0, 0.0]])
    d = 0.95 / np.sqrt(2.0)
    D = np.array([[d, 0.0], [d, 0.0]])
    assert np.abs(D).sum(axis=1).max() <= d and max(abs(np.linalg.eigvals(
        A - B @ (np.eye(2) + D) @ K))) > 1.08
    plant = _write(tmp_path, "plant.json", {"A": A.tolist(), "B": B.tolist(), "K": K.tolist(),
                                            "delta": d})
    code, out, _ = _run(capsys, "certify", "--system", str(plant), "--norm", "l2")
    assert code == 1 and "sqrt(nu) ||Delta||_inf->inf" in out
