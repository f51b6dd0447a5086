"""The certificate record: one checkable small-gain claim (Theorem 1 or 2), in l-inf or l2.

A :class:`Certificate` claims: for every ``Delta`` in the uncertainty class (``||Delta|| <=
delta``, per block when structured, of ``Delta~ = Delta W^{-1}`` when weighted) and every
learned gain sequence with ``||M_LTV|| <= beta``, the loop of paper Section III has finite
gain in the certificate's ``norm``. :meth:`Certificate.verify` re-checks the claim from the
stored numbers without any solver:

* ``norm="linf"``: the scaled row sums of the entrywise bounds ``N_upper`` on ``N`` (entrywise
  l1 norms of the impulse response of ``P11``, eq. P11til), rounded up by ``gamma_n``, must be
  ``< 1``; with ``recompute_norms`` the bounds are recomputed from ``P11``
  (:func:`~robust_oco_cert.norms.linf_induced_norm`) and the check repeated;
* ``norm="l2"``: the KYP LMI with the stored ``X`` and multipliers must pass its
  floating-point check (:class:`~robust_oco_cert.kyp.LMIData`).

:meth:`Certificate.to_json` writes one versioned format with a SHA-256 digest of the content;
the digest detects corruption, not forgery, which is why :meth:`~Certificate.verify` never
trusts it.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from ._json import content_digest, from_json_float, jsonable
from ._validation import as_finite_array, check_nonnegative, check_positive, read_only
from .dscales import DEFAULT_STRICTNESS, block_sums, scaled_row_sums
from .exceptions import CertificateFormatError, InputError, NumericalError
from .kyp import LMIData
from .lft import Interconnection
from .norms import linf_induced_norm
from .rounding import directed, gamma_n
from .structured_linf import scaled_linf_norm
from .systems import DiscreteSystem, as_system

__all__ = ["Certificate", "Verification", "BlockMap", "content_digest", "html_table", "CERTIFIED",
           "NOT_CERTIFIED", "FORMAT"]

CERTIFIED = "certified"
NOT_CERTIFIED = "not certified"
#: Name and version of the JSON format of :meth:`Certificate.to_json`.
FORMAT = "robust_oco_cert/certificate/v2"
NORMS = ("linf", "l2")


@dataclass(frozen=True)
class Verification:
    """Outcome of :meth:`Certificate.verify` (truthy when the claim holds).

    Attributes
    ----------
    ok : bool
        Whether every check passed.
    scaled_norm_upper : float
        The largest certified bound on ``||P~11||`` among the checks made (``nan`` in l2, where
        the check is the LMI itself).
    reason : str
        Why a check failed (empty when ``ok``).
    """

    ok: bool
    scaled_norm_upper: float
    reason: str

    def __bool__(self) -> bool:
        return self.ok


@dataclass(frozen=True, eq=False)
class BlockMap:
    """Block structure of an l-inf certificate with several blocks or a weight.

    Attributes
    ----------
    row_of, col_of : ndarray of int
        Block of each row and column of ``N`` (``P11``); the last block is ``M_LTV``.
    scales : ndarray
        Bound ``delta_b`` of each uncertainty block.
    """

    row_of: np.ndarray
    col_of: np.ndarray
    scales: np.ndarray

    @property
    def k(self) -> int:
        """Number of blocks of ``Gamma``."""
        return int(self.scales.size) + 1

    def blocks(self, of: np.ndarray) -> list[np.ndarray]:
        """Return the indices of each block in ``of`` (``row_of`` or ``col_of``)."""
        return [np.flatnonzero(of == b) for b in range(self.k)]

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready lists."""
        return {"row_of": self.row_of.tolist(), "col_of": self.col_of.tolist(),
                "scales": self.scales.tolist()}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> BlockMap:
        """Inverse of :meth:`to_dict`."""
        return cls(read_only(np.asarray(d["row_of"], dtype=int).ravel(), dtype=int),
                   read_only(np.asarray(d["col_of"], dtype=int).ravel(), dtype=int),
                   read_only(as_finite_array(d["scales"], "scales").ravel()))


@dataclass(frozen=True, eq=False)
class Certificate:
    """A checkable small-gain certificate (Theorem 1 or 2) in the induced l-inf or l2 norm.

    Attributes
    ----------
    status : {"certified", "not certified"}
    reason : str
        Why it is not certified (empty when certified).
    theorem : {"theorem1", "theorem2"}
    delta : float
        Bound on the uncertainty (the largest block bound when structured).
    beta : float
        Bound on ``||M_LTV||``: row sums of every ``M_t`` in l-inf (Theorem 3); the l2 gain of
        the FIR operator in l2 (``||M_t||_2 <= beta / sqrt(H)``).
    d_scales : tuple of float
        One D-scale per block of ``Gamma``, the last (``M_LTV``) normalised to 1.
    scaled_norm_upper : float
        Certified upper bound on ``||P~11||`` (eq. P11til), rounding included (l-inf; the
        H-infinity bracket top of the scaled system in l2, for information).
    N_upper : ndarray or None
        l-inf: certified entrywise upper bounds on ``N`` that the claim rests on.
    nu : int
        Size of the ``q`` and ``u_oco`` channels.
    strictness : float
        ``eps`` of ``||P~11|| <= 1 - eps`` used by the search.
    P11 : DiscreteSystem or None
        The system the claim is about (weighted when ``weighted``), so :meth:`verify` can
        recompute the bounds.
    norm_rtol : float or None
        Tolerance with which :meth:`verify` recomputes ``N`` (``None``: the tightest
        certifiable bracket).
    method : str
        How the D-scales were found.
    norm : {"linf", "l2"}
    blocks : BlockMap or None
        l-inf with several blocks or a weight: the block structure.
    lmi : LMIData or None
        l2: the KYP LMI data.
    weighted : bool
        Whether ``P11`` carries a frequency weight.

    Examples
    --------
    >>> from robust_oco_cert import build_lft, certify
    >>> cert = certify(build_lft((0.9, 0.1), 0.15), delta=7.33, beta=0.05)
    >>> cert.status, cert.theorem, round(cert.scaled_norm_upper, 6)
    ('certified', 'theorem2', 0.997616)
    >>> Certificate.from_json(cert.to_json()).verify().ok   # re-checked from the stored data
    True
    """

    status: str
    reason: str
    theorem: str
    delta: float
    beta: float
    d_scales: tuple[float, ...]
    scaled_norm_upper: float
    N_upper: np.ndarray | None
    nu: int
    strictness: float = DEFAULT_STRICTNESS
    P11: DiscreteSystem | None = None
    norm_rtol: float | None = None
    method: str = "perron"
    norm: str = "linf"
    blocks: BlockMap | None = None
    lmi: LMIData | None = None
    weighted: bool = False

    @property
    def certified(self) -> bool:
        """Whether the status is ``"certified"``."""
        return self.status == CERTIFIED

    def uncertainty_blocks(self) -> tuple[tuple[tuple[int, ...], float], ...]:
        """Return the block structure of ``Delta`` the claim holds for: ``(channels, bound)``.

        ``channels`` are the indices of the ``q``/``p`` channels of the block (``Delta`` is
        block diagonal), ``bound`` the bound on its norm (``delta_b``). An unstructured
        certificate has one block of all ``nu`` channels with bound ``delta``; in l2, channels
        removed with a block of bound zero form blocks of bound zero.
        """
        nu = self.nu
        if self.norm == "l2" and self.lmi is not None:
            bad = _invalid_claim(self)
            if bad:
                raise CertificateFormatError(f"the certificate's structure is invalid: {bad}")
            assert self.P11 is not None
            maps = _l2_maps(self.lmi, self.P11.noutputs, self.P11.ninputs)
            assert not isinstance(maps, str)
            owner, bounds = maps[0][:nu], self.lmi.scales
        elif self.blocks is not None:
            owner, bounds = np.asarray(self.blocks.row_of[:nu]), self.blocks.scales
        else:
            return ((tuple(range(nu)), float(self.delta)),)
        out = [(tuple(int(i) for i in np.flatnonzero(owner == b)), float(bounds[b]))
               for b in sorted(set(owner.tolist()) - {-1})]
        out += [((int(i),), 0.0) for i in np.flatnonzero(owner == -1)]
        return tuple(sorted(out))

    @property
    def margin(self) -> float:
        """``1 - scaled_norm_upper``: how far the certified bound stays below 1."""
        return 1.0 - self.scaled_norm_upper

    def verify(self, *, recompute_norms: bool = True, against: Any = None) -> Verification:
        """Recheck the claim from the stored data, without any solver.

        l-inf: the scaled row sums are recomputed from ``N_upper``, ``delta``, ``beta`` and the
        D-scales and rounded up by ``gamma_n``; the claim holds if they stay ``< 1``. With
        ``recompute_norms`` the bounds on ``N`` are recomputed from ``P11`` as well and the
        check is repeated with them, so a tampered ``N_upper`` is caught; a certificate without
        ``P11`` then fails. l2: the KYP LMI with the stored ``X`` and multipliers is checked
        (always from the matrices, so ``recompute_norms`` changes nothing). Claims that are not
        claims of Theorems 1-2 fail too: negative or NaN ``delta``/``beta``, D-scales that are
        not positive and finite, bounds of the wrong shape, a ``beta`` or ``delta`` other than
        the one the stored data prove.

        Parameters
        ----------
        recompute_norms : bool
            Recompute the bounds on ``N`` (default). ``False`` checks the stored numbers only.
        against : Interconnection or system, optional
            *Your* plant: its interconnection (:func:`~robust_oco_cert.build_lft`) or its
            ``P11`` (weighted, for a weighted certificate). The check is then made for this
            ``P11`` instead of the stored one, so the answer says whether the claim holds for
            your plant, whatever ``P11`` the certificate carries.

        Returns
        -------
        Verification
            Truthy when the claim holds; ``reason`` says why a check failed.
        """
        if not self.certified:
            return Verification(False, self.scaled_norm_upper, "certificate claims nothing")
        bad = _invalid_claim(self)
        if bad:
            return Verification(False, math.inf, bad)
        P11, whose = self.P11, "the stored P11"
        if against is not None:
            if isinstance(against, Interconnection):
                if self.weighted:
                    return Verification(False, math.inf, "the certificate is for a weighted "
                                        "P11: pass that P11 (weighted_P11) as against=")
                P11 = against.P11
            else:
                P11 = as_system(against, "against")
            whose = "your P11"
        if self.norm == "l2":
            assert self.lmi is not None
            assert P11 is not None  # _invalid_claim: an l2 certificate stores its P11
            why = self.lmi.verify(P11)  # the LMI on the stored or your P11
            why = why or _l2_layout_error(self, P11.noutputs, P11.ninputs)
            return Verification(not why, math.nan, why)
        assert self.N_upper is not None
        gamma = _certified_scaled_norm(self, self.N_upper)
        if not gamma < 1.0:
            return Verification(False, gamma, f"stored data give ||P~11|| <= {gamma:.12g}, not < 1")
        if against is not None and (P11.noutputs, P11.ninputs) != self.N_upper.shape:
            return Verification(
                False, math.inf, f"the certificate is for a P11 with {self.N_upper.shape[0]} "
                f"outputs and {self.N_upper.shape[1]} inputs; yours has {P11.noutputs} and "
                f"{P11.ninputs}"
            )
        if recompute_norms and against is None and P11 is None:
            return Verification(
                False, gamma, "no P11 stored: the bounds on N cannot be recomputed (use "
                "recompute_norms=False to check the stored data only)"
            )
        if (recompute_norms or against is not None) and P11 is not None:
            tail = "common" if self.blocks is None else "per_row"
            try:
                nb = linf_induced_norm(P11, rtol=self.norm_rtol, tail=tail)
            except (InputError, NumericalError, ValueError) as exc:
                return Verification(False, math.inf, f"the bounds on N cannot be recomputed "
                                    f"from {whose} with norm_rtol = {self.norm_rtol!r}: {exc}")
            fresh = _certified_scaled_norm(self, nb.entrywise_upper)
            if not fresh < 1.0:
                return Verification(
                    False, fresh, f"bounds on N recomputed from {whose} give ||P~11|| <= "
                    f"{fresh:.12g}, not < 1"
                )
            gamma = max(gamma, fresh)
        return Verification(True, gamma, "")

    def to_dict(self) -> dict[str, Any]:
        """Plain-Python representation (JSON-ready: non-finite numbers encoded)."""
        out: dict[str, Any] = {
            "format": FORMAT,
            "norm": self.norm,
            "status": self.status,
            "reason": self.reason,
            "theorem": self.theorem,
            "delta": self.delta,
            "beta": self.beta,
            "d_scales": list(self.d_scales),
            "scaled_norm_upper": self.scaled_norm_upper,
            "margin": self.margin,
            "N_upper": None if self.N_upper is None else self.N_upper.tolist(),
            "nu": self.nu,
            "strictness": self.strictness,
            "norm_rtol": self.norm_rtol,
            "method": self.method,
            "weighted": self.weighted,
            "P11": None if self.P11 is None else {k: getattr(self.P11, k).tolist()
                                                  for k in "ABCD"},
            "blocks": None if self.blocks is None else self.blocks.to_dict(),
            "lmi": None if self.lmi is None else self.lmi.to_dict(),
        }
        return jsonable(out)

    def to_json(self, **kwargs: Any) -> str:
        """JSON text with a SHA-256 digest of the content (checked by :meth:`from_json`)."""
        body = self.to_dict()
        body["sha256"] = content_digest(body)
        return json.dumps(body, allow_nan=False, **kwargs)

    @classmethod
    def from_json(cls, text: str) -> Certificate:
        """Parse :meth:`to_json` output; malformed or altered content raises."""
        try:
            body = json.loads(text)
        except (json.JSONDecodeError, TypeError) as exc:
            raise CertificateFormatError(f"certificate is not valid JSON: {exc}") from exc
        except RecursionError as exc:  # hostile nesting depth
            raise CertificateFormatError("certificate JSON is nested too deeply") from exc
        if not isinstance(body, dict) or body.get("format") != FORMAT:
            raise CertificateFormatError(f"not a certificate: expected format {FORMAT!r}")
        digest = body.pop("sha256", None)
        if digest != content_digest(body):
            raise CertificateFormatError(
                "certificate content does not match its sha256 digest (altered or corrupted)"
            )
        try:
            P = body["P11"]
            P11 = None if P is None else DiscreteSystem(P["A"], P["B"], P["C"], P["D"])
            N = body["N_upper"]
            d = body["d_scales"]
            if not isinstance(d, list) or len(d) < 2:
                raise CertificateFormatError(f"d_scales must list at least two scales; found "
                                             f"{d!r}")
            return cls(
                status=_choice(body["status"], "status", (CERTIFIED, NOT_CERTIFIED)),
                reason=str(body["reason"]),
                theorem=_choice(body["theorem"], "theorem", ("theorem1", "theorem2")),
                delta=check_nonnegative(body["delta"], "delta"),
                beta=check_nonnegative(from_json_float(body["beta"]), "beta", allow_inf=True),
                d_scales=tuple(check_positive(v, f"d{i + 1}", allow_inf=False)
                               for i, v in enumerate(d)),
                scaled_norm_upper=from_json_float(body["scaled_norm_upper"]),
                N_upper=None if N is None else as_finite_array(N, "N_upper", ndim=2),
                nu=_count(body["nu"], "nu"),
                strictness=float(body["strictness"]),
                P11=P11,
                norm_rtol=None if body["norm_rtol"] is None else float(body["norm_rtol"]),
                method=str(body["method"]),
                norm=_choice(body["norm"], "norm", NORMS),
                blocks=None if body["blocks"] is None else BlockMap.from_dict(body["blocks"]),
                lmi=None if body["lmi"] is None else LMIData.from_dict(body["lmi"]),
                weighted=bool(body["weighted"]),
            )
        except (KeyError, TypeError, IndexError, ValueError) as exc:
            raise CertificateFormatError(f"malformed certificate: {exc!r}") from exc

    def __repr__(self) -> str:
        # beta rounded down and the norm bound up (claims kept true); delta exactly
        d = self.d_scales
        if self.norm == "l2":  # the proof is the LMI; the H-inf bracket top is for information
            bound = "||P~11||_inf < 1 (KYP LMI)" if self.certified else "KYP LMI not met"
        else:
            digits = 9  # enough digits that a bound below 1 does not print as 1
            while digits < 17 and directed(self.scaled_norm_upper, digits, up=True) == "1" \
                    and self.scaled_norm_upper < 1:
                digits += 2
            bound = f"||P~11|| <= {directed(self.scaled_norm_upper, digits, up=True)}"
        return (
            f"Certificate({self.status}, {self.norm}, {self.theorem}, "
            f"delta={float(self.delta)!r}, beta={directed(self.beta, 6, up=False)}, {bound}, "
            f"D-scales d/d_M={[round(x / d[-1], 6) for x in d[:-1]]}{self._blocks_text()})"
        )

    def _blocks_text(self) -> str:
        """``, blocks: channels (0,) <= 100.0, (1,) <= 0.0`` when ``Delta`` is structured."""
        blocks = self.uncertainty_blocks()
        if len(blocks) <= 1 and not self.weighted:
            return ""
        text = ", ".join(f"{ch} <= {b!r}" for ch, b in blocks)
        return f", blocks: channels {text}" + (", weighted" if self.weighted else "")

    def _repr_pretty_(self, p: Any, cycle: bool) -> None:
        p.text(repr(self))

    def _repr_html_(self) -> str:
        rows = [("status", self.status + (f" ({self.reason})" if self.reason else "")),
                ("norm", self.norm), ("theorem", self.theorem),
                ("delta", f"{self.delta:.6g}"), ("beta", f"{self.beta:.6g}"),
                ("D-scales", ", ".join(f"{x:.6g}" for x in self.d_scales)),
                ("||P~11|| <=", f"{self.scaled_norm_upper:.12g}")]
        return html_table("Certificate", rows)


def html_table(title: str, rows: list[tuple[str, str]]) -> str:
    """Render a small HTML table for notebook reprs (values escaped)."""
    from html import escape

    body = "".join(f"<tr><th style='text-align:left'>{escape(k)}</th><td>{escape(v)}</td></tr>"
                   for k, v in rows)
    return f"<table><caption>{escape(title)}</caption>{body}</table>"


def _count(value: Any, name: str) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < 1:
        raise CertificateFormatError(f"{name} must be a positive integer; found {value!r}")
    return value


def _choice(value: Any, name: str, allowed: tuple[str, ...]) -> str:
    if value not in allowed:
        raise CertificateFormatError(f"{name} must be one of {allowed}; found {value!r}")
    return str(value)


def _invalid_claim(cert: Certificate) -> str:
    """Why the stored numbers are not a claim of Theorem 1 or 2 at all (empty if they are)."""
    nu = cert.nu
    if cert.theorem not in ("theorem1", "theorem2"):
        return f"unknown theorem {cert.theorem!r}"
    if cert.norm not in NORMS:
        return f"unknown norm {cert.norm!r}"
    if not (cert.delta >= 0 and math.isfinite(cert.delta) and cert.beta >= 0):
        return f"delta = {cert.delta!r} and beta = {cert.beta!r} must be nonnegative numbers"
    if len(cert.d_scales) < 2 or not all(x > 0 and math.isfinite(x) for x in cert.d_scales):
        return f"D-scales {cert.d_scales!r} must be positive and finite"
    if cert.norm == "l2":
        lmi = cert.lmi
        if lmi is None:
            return "an l2 certificate needs its LMI data"
        if not (lmi.scales.size >= 2 and lmi.scales[-1] == cert.beta
                and float(np.max(lmi.scales[:-1])) == cert.delta):
            return (f"beta = {cert.beta!r} and delta = {cert.delta!r} are not the bounds the "
                    f"stored LMI proves ({lmi.scales.tolist()})")
        if cert.P11 is None:
            return "an l2 certificate needs the P11 its LMI was solved for"
        return _l2_layout_error(cert, cert.P11.noutputs, cert.P11.ninputs)
    if cert.N_upper is None:
        return "an l-inf certificate needs N_upper"
    N = np.asarray(cert.N_upper, dtype=float)
    if not (np.all(np.isfinite(N)) and np.all(N >= 0)):
        return "N_upper must be finite and entrywise nonnegative"
    if cert.P11 is not None and (cert.P11.noutputs, cert.P11.ninputs) != N.shape:
        return f"P11 is {cert.P11.noutputs} x {cert.P11.ninputs} but N_upper is {N.shape}"
    bm = cert.blocks
    if bm is None:
        if not (isinstance(nu, int | np.integer) and nu >= 1 and N.ndim == 2
                and N.shape[0] > nu and N.shape[1] == 2 * nu):
            return f"N_upper has shape {N.shape}, not (nu + nx, 2 nu) with nu = {nu!r}"
        if len(cert.d_scales) != 2:
            return f"D-scales {cert.d_scales!r}: one per block (2) expected"
        return ""
    if N.ndim != 2 or bm.row_of.size != N.shape[0] or bm.col_of.size != N.shape[1]:
        return f"N_upper has shape {N.shape}, not that of the block structure"
    if len(cert.d_scales) != bm.k or not set(bm.row_of.tolist()) == set(range(bm.k)) \
            or not set(bm.col_of.tolist()) == set(range(bm.k)):
        return "the block structure does not cover every block exactly once per D-scale"
    if not (np.all(bm.scales >= 0) and float(np.max(bm.scales)) == cert.delta):
        return f"delta = {cert.delta!r} is not the largest block bound {bm.scales.tolist()}"
    return _layout_error(nu, bm.row_of, bm.col_of, bm.k)


def _layout_error(nu: Any, row_of: np.ndarray, col_of: np.ndarray, k: int) -> str:
    """Why a block map is not one of ``P11 = [q; w_hat] <- [p; u_oco]`` (empty if it is).

    The uncertainty blocks pair the ``q`` rows and ``p`` columns (the first ``nu`` of each)
    one to one, ``Delta`` being block diagonal; the ``M_LTV`` block (the last, ``k - 1``) is
    exactly the ``w_hat`` rows and ``u_oco`` columns. Any other map would let a stored
    structure drop or rescale channels of ``M``. ``-1`` marks a channel removed with its
    block of bound zero.
    """
    if not (isinstance(nu, int | np.integer) and 1 <= nu < row_of.size and col_of.size == 2 * nu):
        return (f"the block map has {row_of.size} rows and {col_of.size} columns, not "
                f"(nu + nx, 2 nu) with nu = {nu!r}")
    last = k - 1
    q, p = row_of[:nu], col_of[:nu]
    if not (np.all(row_of[nu:] == row_of[nu]) and np.all(col_of[nu:] == row_of[nu])
            and row_of[nu] in (last, -1)):
        return ("the block map does not give the M_LTV block exactly the w_hat rows and u_oco "
                "columns of P11")
    if not (np.array_equal(q, p) and np.all(q < last) and np.all(q >= -1)):
        return ("the block map does not pair the q rows and p columns of the uncertainty blocks "
                "one to one (Delta block diagonal)")
    return ""


def _l2_maps(lmi: Any, n_out: int, n_in: int) -> tuple[np.ndarray, np.ndarray] | str:
    """Block of every row and column of the full ``P11`` (``-1``: removed) from the LMI data.

    Returns the reason instead when the kept indices are not strictly increasing indices of a
    ``P11`` of this size, or do not match the block maps.
    """
    active = np.flatnonzero(lmi.scales > 0)
    for keep, of, n in ((lmi.keep_rows, lmi.row_of, n_out), (lmi.keep_cols, lmi.col_of, n_in)):
        if keep.size != of.size or (keep.size and not (keep[0] >= 0 and keep[-1] < n
                                                       and np.all(np.diff(keep) > 0))):
            return ("the LMI's kept rows and columns are not increasing indices of P11 that "
                    "match its block maps")
        if of.size and not (of.min() >= 0 and of.max() < active.size):
            return "the LMI's block maps name blocks it does not have"
    rows, cols = np.full(n_out, -1), np.full(n_in, -1)
    rows[lmi.keep_rows] = active[lmi.row_of]
    cols[lmi.keep_cols] = active[lmi.col_of]
    return rows, cols


def _l2_layout_error(cert: Certificate, n_out: int, n_in: int) -> str:
    """:func:`_layout_error` for the LMI data of an l2 certificate on a ``P11`` of this size."""
    lmi = cert.lmi
    assert lmi is not None
    k = lmi.scales.size
    maps = _l2_maps(lmi, n_out, n_in)
    if isinstance(maps, str):
        return maps
    rows, cols = maps
    owned = set(rows[: cert.nu].tolist()) & set(cols[: cert.nu].tolist())
    if any(b not in owned for b in np.flatnonzero(lmi.scales[:-1] > 0)):
        return "an uncertainty block of the LMI owns no channel of P11 (its bound proves nothing)"
    if lmi.scales[-1] > 0 and not (np.all(rows[cert.nu:] == k - 1)
                                   and np.all(cols[cert.nu:] == k - 1)):
        return ("the LMI does not keep every w_hat row and u_oco column of P11 in the M_LTV "
                "block")
    return _layout_error(cert.nu, rows, cols, k)


def _certified_scaled_norm(cert: Certificate, N: np.ndarray) -> float:
    """Upper bound (rounding included) on the scaled l-inf norm from entrywise bounds ``N``.

    ``inf`` unless ``delta, beta >= 0`` and the D-scales are positive and finite: Theorem 2
    says nothing for other values, and a negative scale would make the row sums negative.
    """
    delta, beta, d = cert.delta, cert.beta, cert.d_scales
    if not (delta >= 0 and beta >= 0 and all(x > 0 and math.isfinite(x) for x in d)):
        return math.inf
    N = np.asarray(N, dtype=float)
    if cert.blocks is not None:
        bm = cert.blocks
        if beta == math.inf:
            return math.inf
        s = np.append(bm.scales, beta)
        return scaled_linf_norm(N, bm.blocks(bm.row_of), bm.blocks(bm.col_of), s,
                                np.asarray(d, dtype=float))
    if cert.theorem == "theorem1":
        if beta == math.inf:
            return math.inf
        val = float(N.sum(axis=1).max()) * max(delta, beta)
    else:
        bs = block_sums(N, cert.nu)
        if beta == math.inf and (np.any(bs.b1 > 0) or np.any(bs.b2 > 0)):
            return math.inf
        val = float(np.max(scaled_row_sums(bs, delta, beta, d[0] / d[1])))
    return val * (1.0 + gamma_n(N.shape[1] + 6))
