"""Command-line interface ``robust-oco-cert`` (a thin layer over the public functions).

Commands
--------
``certify --example lai-seiler [--realization R]`` or ``certify --system FILE``
    Certify the largest beta; prints the report (``--json`` for JSON), ``--out`` saves the
    certificate.
``verify CERT.json [--example lai-seiler [--realization R] | --system FILE]``
    Re-check a saved certificate without any solver (bounds on ``N`` recomputed from ``P11``).
    With ``--example``/``--system`` they are recomputed from *that* plant's ``P11`` instead of
    the stored one, and its ``delta`` must not exceed the certificate's.
``reproduce --out DIR [--experiment paper|safety-filter]``
    Reproduce the paper's Section V (figures, summary.json, claims table), or the
    safety-filter experiment (RLS-based AFDR with and without the filter:
    ``safety_filter.png`` and ``summary.json``).

System files (``--system``): ``.json`` or ``.npz`` with keys ``A``, ``B``, the baseline as ``K``
(a static gain) or as ``K_A``, ``K_B``, ``K_C``, ``K_D`` (an LTI controller ``K(z)`` from ``x``
to ``u_base = -K(z) x``), and either ``delta`` (a number) or the uncertainty as ``Delta_A``,
``Delta_B``, ``Delta_C``, ``Delta_D``; optional ``method``. ``.npz`` files are read with
``allow_pickle=False``.

Exit codes: 0 certified (or verified, or done), 1 not certified (or verification failed),
2 bad input or error (one readable line on stderr, no traceback).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import zipfile
from pathlib import Path
from typing import Any

import numpy as np

from . import __version__
from .exceptions import CertificateFormatError, InputError, RobustOCOError

__all__ = ["main", "load_system_file"]

EXIT_OK, EXIT_NOT_CERTIFIED, EXIT_ERROR = 0, 1, 2
_SYSTEM_KEYS = {"A", "B", "K", "K_A", "K_B", "K_C", "K_D", "delta", "Delta_A", "Delta_B",
                "Delta_C", "Delta_D", "method"}


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> Any:  # argparse exits 2 with usage: keep that, one line
        self.exit(EXIT_ERROR, f"robust-oco-cert: error: {message}\n")


def load_system_file(path: str | Path) -> dict[str, Any]:
    """Read a ``--system`` file (format in the module docstring) into keyword arguments."""
    path = Path(path)
    if not path.is_file():
        raise CertificateFormatError(f"system file {str(path)!r} does not exist")
    if path.suffix == ".npz":
        try:
            with np.load(path, allow_pickle=False) as data:
                raw: dict[str, Any] = {k: data[k] for k in data.files}
        except (ValueError, OSError, EOFError, zipfile.BadZipFile) as exc:
            # EOFError: empty file; BadZipFile: truncated or corrupted archive. numpy takes
            # bytes that are neither a zip archive nor .npy for a pickle and advises
            # allow_pickle=True, which would be wrong advice here
            if isinstance(exc, EOFError | zipfile.BadZipFile) or "pickled" in str(exc):
                raise CertificateFormatError(
                    f"{path.name} is not a valid .npz file (a zip archive of arrays written by "
                    "numpy.savez(path, A=..., B=..., K=..., delta=...))"
                ) from exc
            raise CertificateFormatError(f"cannot read {path.name} as .npz: {exc}") from exc
        except (TypeError, AttributeError) as exc:  # a bare .npy array is no context manager
            raise CertificateFormatError(
                f"{path.name} is not an .npz archive (a single .npy array?): save it with "
                "numpy.savez(path, A=..., B=..., K=..., delta=...)"
            ) from exc
    elif path.suffix == ".json":
        try:
            raw = json.loads(path.read_text())
        except (json.JSONDecodeError, UnicodeDecodeError) as exc:
            raise CertificateFormatError(f"{path.name} is not valid JSON: {exc}") from exc
        except RecursionError as exc:  # hostile nesting depth
            raise CertificateFormatError(f"{path.name}: JSON nested too deeply") from exc
        if not isinstance(raw, dict):
            raise CertificateFormatError(f"{path.name} must hold a JSON object")
    else:
        raise CertificateFormatError(f"system file must be .json or .npz; found {path.name!r}")
    unknown = set(raw) - _SYSTEM_KEYS
    if unknown:
        raise CertificateFormatError(f"unknown keys in {path.name}: {sorted(unknown)}")
    missing = {"A", "B"} - set(raw)
    if missing:
        raise CertificateFormatError(f"{path.name} lacks required keys {sorted(missing)}")
    out: dict[str, Any] = {key: _numeric(raw[key], key, path.name) for key in ("A", "B")}
    Kz = _state_space(raw, "K", path.name)
    if ("K" in raw) == (Kz is not None):
        raise CertificateFormatError(
            f"{path.name} must give the baseline either as K (a static gain) or as K_A, K_B, "
            "K_C, K_D (an LTI controller K(z) from x to u_base = -K(z) x), not both or neither"
        )
    out["K"] = _numeric(raw["K"], "K", path.name) if Kz is None else Kz
    Delta = _state_space(raw, "Delta", path.name)
    if Delta is not None:
        out["Delta"] = Delta
    if "delta" in raw:
        delta = _numeric(raw["delta"], "delta", path.name)
        if delta.size != 1:
            raise CertificateFormatError(
                f"{path.name}: delta must be one number; found shape {delta.shape}"
            )
        out["delta"] = float(delta.reshape(()))
    if "delta" not in out and "Delta" not in out:
        raise CertificateFormatError(f"{path.name} must give delta or Delta_A..Delta_D")
    if "method" in raw:
        out["method"] = str(np.asarray(raw["method"]).item())
    return out


def _state_space(raw: dict[str, Any], prefix: str, name: str) -> tuple[np.ndarray, ...] | None:
    """Read ``(A, B, C, D)`` from the keys ``prefix_A`` .. ``prefix_D`` (all four or none)."""
    keys = [f"{prefix}_{m}" for m in "ABCD"]
    present = [k for k in keys if k in raw]
    if not present:
        return None
    if len(present) != 4:
        raise CertificateFormatError(f"{name}: give all of {', '.join(keys)}")
    return tuple(_numeric(raw[k], k, name) for k in keys)


def _numeric(value: Any, key: str, name: str) -> np.ndarray:
    arr = np.asarray(value)
    if arr.dtype.kind not in "iuf":
        raise CertificateFormatError(
            f"{name}: {key} must be a numeric array; found dtype {arr.dtype}"
        )
    return arr.astype(float)


def _load_plant(args: argparse.Namespace) -> tuple[dict[str, Any], str]:
    """Keyword arguments ``A, B, K, delta | Delta`` of ``--example``/``--system``, and a title."""
    from .examples import lai_seiler

    if args.example:
        ex = lai_seiler(args.realization)
        kwargs: dict[str, Any] = {"A": ex.A, "B": ex.B, "K": ex.K, "Delta": ex.Delta}
        return kwargs, f"Lai & Seiler Section V example, realization {args.realization!r}"
    return load_system_file(args.system), f"system file {args.system}"


def _cmd_certify(args: argparse.Namespace) -> int:
    from .report import certify_margin

    kwargs, title = _load_plant(args)
    if args.delta is not None:
        kwargs["delta"] = args.delta
    if args.method:
        kwargs["method"] = args.method
    plant, K = (kwargs.pop("A"), kwargs.pop("B")), kwargs.pop("K")
    if args.norm == "l2" and "delta" in kwargs:
        given = float(kwargs["delta"])
        kwargs["delta"] = _hinf_from_linf(given, _n_inputs(plant[1]))
        if kwargs["delta"] != given:
            title += (f" (l2: ||Delta||_Hinf <= sqrt(nu) ||Delta||_inf->inf = "
                      f"{kwargs['delta']!r} from delta = {given!r})")
    if "Delta" in kwargs:
        kwargs["uncertainty"] = kwargs.pop("Delta")
    if args.norm == "linf" and args.H is not None:
        raise InputError("--H applies to --norm l2 only (the l-inf certificate bounds "
                         "||M_t||_{inf->inf}, which covers every FIR length)")
    report = certify_margin(plant, K, rtol=args.rtol, norm=args.norm, H=args.H, **kwargs)
    if args.out and report.certificate is not None:
        Path(args.out).write_text(report.certificate.to_json(indent=1))
    elif args.out:
        print(f"robust-oco-cert: not certified, so no certificate was written to {args.out}",
              file=sys.stderr)
    if args.json:
        print(json.dumps(report.to_dict(), indent=1, allow_nan=False))
    else:
        print(title)
        print(report)
        if args.out and report.certificate is not None:
            print(f"certificate written to {args.out} "
                  f"(check it: robust-oco-cert verify {args.out})")
    return EXIT_OK if report.certified else EXIT_NOT_CERTIFIED


def _cmd_verify(args: argparse.Namespace) -> int:
    from .certificate import Certificate

    path = Path(args.certificate)
    if not path.is_file():
        raise CertificateFormatError(f"certificate file {str(path)!r} does not exist")
    cert = Certificate.from_json(path.read_text())
    plant, title, kw = _verify_target(args)
    result = cert.verify(against=plant)
    why = _uncovered(cert, kw, title) if result and kw is not None else ""
    if why:
        print(f"NOT verified for {title}: {why}")
        return EXIT_NOT_CERTIFIED
    if result:
        where = f" for {title}" if plant is not None else " (for the P11 it stores)"
        bound = ("the KYP LMI holds" if cert.norm == "l2" else
                 f"||P~11|| <= {result.scaled_norm_upper:.12g} < 1")
        print(f"verified{where}: {cert!r}; {bound}")
        return EXIT_OK
    print(f"NOT verified{' for ' + title if plant is not None else ''}: {result.reason}")
    return EXIT_NOT_CERTIFIED


def _verify_target(args: argparse.Namespace) -> tuple[Any, str, dict[str, Any] | None]:
    """Return the plant of ``verify --example/--system``: interconnection, title and keys."""
    from .lft import build_lft

    if not (args.example or args.system):
        return None, "", None
    kw, title = _load_plant(args)
    return build_lft((kw["A"], kw["B"]), kw["K"]), title, kw


def _n_inputs(B: Any) -> int:
    return int(np.atleast_2d(np.asarray(B, dtype=float)).shape[1])


def _hinf_from_linf(delta: float, nu: int) -> float:
    """Return an H-inf bound from ``||Delta||_{inf->inf} <= delta`` (``nu`` channels).

    ``|Delta_ij(e^{jw})| <= ||delta_ij||_1 =: a_ij``, so ``||Delta||_Hinf <= ||a||_2 <=
    sqrt(||a||_1 ||a||_inf) <= sqrt(nu) ||a||_inf = sqrt(nu) ||Delta||_{inf->inf}``; equal
    bounds for ``nu = 1``.
    """
    if nu == 1:
        return float(delta)
    return math.nextafter(math.sqrt(nu) * float(delta), math.inf)


def _uncovered(cert: Any, kw: dict[str, Any], title: str) -> str:
    """Why the uncertainty stated by a plant file is not covered by ``cert`` (``""`` if it is).

    The certificate holds for block-diagonal ``Delta`` with its blocks' bounds
    (:meth:`~robust_oco_cert.Certificate.uncertainty_blocks`): a given ``Delta`` must be
    decoupled between blocks (structurally: no path from one block's inputs to another's
    outputs, :func:`_decoupled`) with each block's certified norm within its bound; a scalar
    ``delta`` says nothing of a structure and covers only an unstructured certificate. In l2 a
    ``delta`` (an l-inf bound) is converted by :func:`_hinf_from_linf`.
    """
    from .systems import as_system

    blocks = cert.uncertainty_blocks()
    if cert.weighted:
        return ("the certificate is for a weighted P11 (Delta W^-1 bounded); a plant file has no "
                "weight to check it with")
    if "Delta" in kw:
        D = as_system(kw["Delta"], "Delta")
        for i, (rows, _) in enumerate(blocks):
            for j, (cols, _) in enumerate(blocks):
                if i != j and not _decoupled(D[list(rows), list(cols)]):
                    return (f"its Delta couples channels {rows} and {cols}, which the "
                            "certificate's block structure keeps apart")
        for ch, bound in blocks:
            need = _delta_bound(D[list(ch), list(ch)], cert.norm)
            if not need <= bound:
                return (f"the certificate covers ||Delta|| <= {bound!r} on channels {ch}, but "
                        f"{title} needs {need!r} there")
    if "delta" in kw:
        need = float(kw["delta"])
        if cert.norm == "l2":
            need = _hinf_from_linf(need, cert.nu)
        if len(blocks) > 1:
            return ("the certificate is for a block-diagonal Delta (channels "
                    + ", ".join(f"{ch} <= {b!r}" for ch, b in blocks)
                    + "); a scalar delta does not say that Delta has this structure: give "
                    "Delta_A, Delta_B, Delta_C, Delta_D")
        if not need <= blocks[0][1]:
            return (f"the certificate covers ||Delta|| <= {float(cert.delta)!r}, but {title} "
                    f"needs delta = {need!r}")
    return ""


def _decoupled(D: Any) -> bool:
    """Return whether the sub-system ``D`` is structurally zero.

    Zero feedthrough and no path from its inputs through the states to its outputs: a property
    of the nonzero pattern, so no rounding (an underflowing Markov parameter) hides a coupling.
    """
    if np.any(D.D):
        return False
    reach = np.any(D.B != 0, axis=1)  # states an input reaches
    step = D.A != 0
    for _ in range(D.nstates):
        grown = reach | np.any(step[:, reach], axis=1)
        if np.array_equal(grown, reach):
            break
        reach = grown
    return not np.any(D.C[:, reach] != 0)


def _cmd_reproduce(args: argparse.Namespace) -> int:
    if args.experiment == "safety-filter":
        from .safety_experiment import safety_filter_experiment

        realization = "scaled" if args.realization == "all" else args.realization
        exp = safety_filter_experiment(realization=realization)
        paths = exp.write(args.out)
        print(f"unfiltered RLS: {exp.unfiltered!r}\nfiltered at beta = {exp.beta_filter:.6g}: "
              f"{exp.filtered!r}\na-priori bound on |x|: {exp.bound:.6g}")
        print(f"wrote {paths['figure']} and {paths['summary']}")
        return EXIT_OK
    from .examples import REALIZATIONS, lai_seiler
    from .exceptions import UnstableSystemError
    from .report import certify_margin
    from .reproduce import reproduce

    names = REALIZATIONS if args.realization == "all" else (args.realization,)
    certified: dict[str, float] = {}
    known: dict[str, float] = {}
    for name in names:
        ex = lai_seiler(name)
        try:
            rep = certify_margin(ex.plant, ex.K, uncertainty=ex.Delta)
        except UnstableSystemError:  # the baseline does not stabilise the true plant
            rep = certify_margin(ex.plant, ex.K, delta=_delta_bound(ex.Delta))
        if rep.certified:
            certified[name] = rep.beta
        if rep.known_delta is not None:
            known[name] = rep.known_delta.beta
    result = reproduce(args.out, realization=args.realization, ideal_index=args.ideal_index,
                       certified_beta=certified, known_delta_beta=known,
                       progress=not args.quiet)
    print(result.claims_table)
    print(f"wrote the Section V reproduction to {args.out}")
    return EXIT_OK


def _delta_bound(Delta: Any, norm: str = "linf") -> float:
    from .hinf import hinf_norm
    from .norms import linf_induced_norm

    return (hinf_norm(Delta) if norm == "l2" else linf_induced_norm(Delta)).upper


def _build_parser() -> argparse.ArgumentParser:
    from .dscales import DSCALE_METHODS
    from .examples import DEFAULT_REALIZATION, REALIZATIONS
    from .oco import IDEAL_INDICES

    parser = _Parser(prog="robust-oco-cert",
                     description="Certified robustness margins for OCO controllers.")
    parser.add_argument("--version", action="version", version=f"robust-oco-cert {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)

    c = sub.add_parser("certify", help="certify the largest beta")
    src = c.add_mutually_exclusive_group(required=True)
    src.add_argument("--example", choices=["lai-seiler"], help="the paper's Section V example")
    src.add_argument("--system", metavar="FILE", help=".json/.npz with A, B, K, delta or Delta")
    c.add_argument("--realization", choices=REALIZATIONS, default=DEFAULT_REALIZATION)
    c.add_argument("--delta", type=float, help="override the uncertainty bound")
    c.add_argument("--method", choices=DSCALE_METHODS)
    c.add_argument("--norm", choices=("linf", "l2"), default="linf",
                   help="induced norm of the certificate (l2: KYP LMI, H-inf bound of Delta)")
    c.add_argument("--H", type=int, default=None,
                   help="FIR length of the OCO gains (--norm l2 only; default 1)")
    c.add_argument("--rtol", type=float, default=None,
                   help="l-inf: relative gap of the norm bounds (default: the tightest "
                        "certifiable, aiming at 1e-9); l2: of the bisection on beta")
    c.add_argument("--json", action="store_true", help="print the report as JSON")
    c.add_argument("--out", metavar="CERT.json", help="save the certificate")
    c.set_defaults(func=_cmd_certify)

    v = sub.add_parser("verify", help="re-check a saved certificate without any solver")
    v.add_argument("certificate", metavar="CERT.json")
    plant = v.add_mutually_exclusive_group()
    plant.add_argument("--example", choices=["lai-seiler"],
                       help="check the certificate against the paper's example")
    plant.add_argument("--system", metavar="FILE",
                       help="check it against your plant (.json/.npz as for certify)")
    v.add_argument("--realization", choices=REALIZATIONS, default=DEFAULT_REALIZATION)
    v.set_defaults(func=_cmd_verify)

    r = sub.add_parser("reproduce", help="reproduce the paper's Section V")
    r.add_argument("--out", required=True, metavar="DIR")
    r.add_argument("--experiment", default="paper", choices=("paper", "safety-filter"),
                   help="the paper's Section V (default) or the safety-filter experiment "
                        "(RLS-based AFDR; realization 'scaled' unless given)")
    r.add_argument("--realization", default="all", choices=("all", *REALIZATIONS))
    r.add_argument("--ideal-index", choices=IDEAL_INDICES, default="consistent",
                   help="OPGD's ideal-cost index: consistent (w_hat[tau]) or paper (w_hat[tau-1])")
    r.add_argument("--quiet", action="store_true", help="no progress bar (drawn on a terminal)")
    r.set_defaults(func=_cmd_reproduce)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Run the command line; return the exit code."""
    args = _build_parser().parse_args(argv)
    try:
        return int(args.func(args))
    except BrokenPipeError:  # the reader stopped early (e.g. `| head`): not an error of ours
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0
    except (RobustOCOError, ValueError, OSError) as exc:
        print(f"robust-oco-cert: error: {exc}", file=sys.stderr)
        return EXIT_ERROR
    except Exception as exc:  # an uncaught exception would exit 1, i.e. "not certified"
        print(f"robust-oco-cert: internal error: {type(exc).__name__}: {exc} (please report)",
              file=sys.stderr)
        return EXIT_ERROR
