"""The uncertainty's structure: diagonal blocks ``Delta = diag(Delta_1, ..., Delta_k)`` and weights.

Block ``b`` of ``Gamma = diag(Delta_1, ..., Delta_k, M_LTV)`` reads the rows ``r(b)`` of
``P11``'s output and drives the columns ``c(b)`` of its input, with norm bound ``s_b``
(``delta_b``, and ``beta`` for ``M_LTV``). A frequency weight ``Delta = Delta~ W_Delta(z)``,
``||Delta~|| <= 1``, is absorbed into ``P`` on the ``p`` channel (:func:`weighted_P11`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from ._validation import as_finite_array
from .exceptions import DimensionError, InputError
from .lft import Interconnection
from .systems import DiscreteSystem, as_system, series
from .weights import UncertaintyWeight

__all__ = ["Structure", "structure_of", "block_diagonal", "weighted_P11", "check_interconnection"]


def block_diagonal(systems: Sequence[Any]) -> DiscreteSystem:
    """Block-diagonal system ``diag(G_1, ..., G_k)`` in state space (states stacked).

    Examples
    --------
    >>> block_diagonal([2.0, ([[0.5]], [[1.0]], [[1.0]], [[0.0]])]).D.tolist()
    [[2.0, 0.0], [0.0, 0.0]]
    """
    Gs = [as_system(g, f"systems[{i}]") for i, g in enumerate(systems)]
    if not Gs:
        raise InputError("block_diagonal needs at least one system")
    from scipy.linalg import block_diag

    def bd(mats: list[np.ndarray]) -> np.ndarray:
        return block_diag(*mats) if mats else np.zeros((0, 0))

    A = bd([g.A for g in Gs])
    B = bd([g.B for g in Gs])
    C = bd([g.C for g in Gs])
    D = bd([g.D for g in Gs])
    n = sum(g.nstates for g in Gs)
    B = B.reshape(n, sum(g.ninputs for g in Gs))
    C = C.reshape(sum(g.noutputs for g in Gs), n)
    dts = [g.dt for g in Gs if not isinstance(g.dt, bool)]
    if len(set(dts)) > 1:
        raise InputError(f"block_diagonal: sampling times differ ({sorted(set(dts))})")
    return DiscreteSystem(A, B, C, D, dts[0] if dts else True)


def _block_sizes(blocks: Any, nu: int) -> tuple[int, ...]:
    if blocks is None:
        return (nu,)
    try:
        sizes = tuple(int(b) for b in blocks)
    except (TypeError, ValueError) as exc:
        raise InputError(f"blocks must be a sequence of block sizes; found {blocks!r}") from exc
    if not sizes or any(b < 1 for b in sizes) or sum(sizes) != nu:
        raise DimensionError(
            f"blocks must be positive sizes that sum to nu = {nu}; found {list(sizes)}"
        )
    return sizes


def _block_bounds(delta: Any, k: int, name: str) -> np.ndarray:
    arr = np.atleast_1d(as_finite_array(delta, name)).astype(float).ravel()
    if arr.size == 1 and k > 1:
        arr = np.full(k, float(arr[0]))
    if arr.size != k:
        raise DimensionError(f"{name} needs one bound per block ({k}); found {arr.size}")
    if np.any(arr < 0):
        raise InputError(f"{name} must be nonnegative; found {arr.tolist()}")
    return arr


def _weight_system(weight: Any, sizes: tuple[int, ...], norm: str | None
                   ) -> DiscreteSystem | None:
    if weight is None:
        return None
    for w in weight if isinstance(weight, list | tuple) else [weight]:
        if norm is not None and isinstance(w, UncertaintyWeight) and w.norm != norm:
            raise InputError(
                f"the weight was fitted in the {w.norm} norm (||Delta W^-1|| <= 1 there), but "
                f"the certificate is in {norm}: fit it with fit_uncertainty_weight(..., "
                f"norm={norm!r})"
            )
    if isinstance(weight, UncertaintyWeight):
        weight = weight.weight
    if isinstance(weight, list | tuple) and len(sizes) > 1 and len(weight) == len(sizes):
        parts = [w.weight if isinstance(w, UncertaintyWeight) else w for w in weight]
        W = block_diagonal(parts)
        for i, (g, nb) in enumerate(zip(parts, sizes, strict=True)):
            Gi = as_system(g, f"weight[{i}]")
            if Gi.ninputs != nb or Gi.noutputs != nb:
                raise DimensionError(
                    f"weight[{i}] must be {nb} x {nb} (block {i}); found "
                    f"{Gi.noutputs} x {Gi.ninputs}"
                )
    else:
        if len(sizes) > 1:
            raise InputError(
                "with several uncertainty blocks pass one weight per block (a list), so that "
                "the weighted uncertainty stays block diagonal"
            )
        W = as_system(weight, "weight")
    nu = sum(sizes)
    if W.ninputs != nu or W.noutputs != nu:
        raise DimensionError(f"weight must be nu x nu = {nu} x {nu}; found {W.noutputs} x "
                             f"{W.ninputs}")
    W.check_stable("weight W_Delta")
    return W


def weighted_P11(lft: Interconnection, weight: Any) -> DiscreteSystem:
    """``P11`` with the frequency weight on the ``p`` channel: ``[W_Delta p; w_hat]``.

    With ``Delta = Delta~ W_Delta`` the loop ``q = Delta p = Delta~ (W_Delta p)`` is the LFT of
    this system with ``Gamma~ = diag(Delta~, M_LTV)`` (series connection in state space; states
    ``[x; x^e; x_K; x_W]``).

    Parameters
    ----------
    lft : Interconnection
        From :func:`~robust_oco_cert.lft.build_lft`.
    weight : system
        Stable ``nu x nu`` weight ``W_Delta``.
    """
    check_interconnection(lft)
    W = _weight_system(weight, (lft.nu,), None)
    assert W is not None
    return _apply_weight(lft, W)


def _apply_weight(lft: Interconnection, W: DiscreteSystem) -> DiscreteSystem:
    I_w = DiscreteSystem(np.zeros((0, 0)), np.zeros((0, lft.nx)), np.zeros((lft.nx, 0)),
                         np.eye(lft.nx))
    return series(lft.P11, block_diagonal([W, I_w]))


def check_interconnection(lft: Any) -> Interconnection:
    """``lft`` itself if it is an :class:`~robust_oco_cert.lft.Interconnection`; else InputError."""
    if not isinstance(lft, Interconnection):
        raise InputError(
            f"lft must be an Interconnection from build_lft(plant, K); found "
            f"{type(lft).__name__}"
        )
    return lft


@dataclass(frozen=True, eq=False)
class Structure:
    """``P11`` (weighted or not) and the blocks of ``Gamma``; the last block is ``M_LTV``.

    Attributes
    ----------
    P11 : DiscreteSystem
        ``P11``, with the weight on the ``p`` channel when one is given.
    row_of, col_of : ndarray of int
        Block index of each output row and each input column of ``P11``.
    delta : ndarray
        Bounds of the uncertainty blocks.
    sizes : tuple of int
        Sizes of the uncertainty blocks.
    weighted : bool
        Whether a frequency weight was absorbed.
    """

    P11: DiscreteSystem
    row_of: np.ndarray  # block index of each P11 output row
    col_of: np.ndarray  # block index of each P11 input column
    delta: np.ndarray  # bounds of the uncertainty blocks
    sizes: tuple[int, ...]
    weighted: bool

    @property
    def k(self) -> int:
        """Number of blocks of ``Gamma`` (uncertainty blocks and ``M_LTV``)."""
        return len(self.sizes) + 1

    def scales(self, beta: float) -> np.ndarray:
        """Bounds of every block of ``Gamma`` for ``||M_LTV|| <= beta``."""
        return np.append(self.delta, beta)

    def row_blocks(self) -> list[np.ndarray]:
        """Output rows of ``P11`` of each block."""
        return [np.flatnonzero(self.row_of == b) for b in range(self.k)]

    def col_blocks(self) -> list[np.ndarray]:
        """Input columns of ``P11`` of each block."""
        return [np.flatnonzero(self.col_of == b) for b in range(self.k)]


def structure_of(lft: Any, delta: Any, blocks: Any, weight: Any, name: str, *, norm: str
                 ) -> Structure:
    """Return the :class:`Structure` of ``lft`` for per-block bounds ``delta`` (named ``name``).

    ``norm`` is that of the certificate: a fitted :class:`UncertaintyWeight` must bound
    ``||Delta W^{-1}||`` in it.
    """
    check_interconnection(lft)
    nu, nx = lft.nu, lft.nx
    sizes = _block_sizes(blocks, nu)
    dl = _block_bounds(delta, len(sizes), name)
    W = _weight_system(weight, sizes, norm)
    P = lft.P11 if W is None else _apply_weight(lft, W)
    ids = np.repeat(np.arange(len(sizes)), sizes)
    M = len(sizes)
    row_of = np.concatenate([ids, np.full(nx, M)])
    col_of = np.concatenate([ids, np.full(nu, M)])
    return Structure(P11=P, row_of=row_of, col_of=col_of, delta=dl, sizes=sizes,
                      weighted=W is not None)
