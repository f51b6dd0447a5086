"""Input checks shared by every public function (one place, one message style)."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from .exceptions import DimensionError, InputError

__all__ = [
    "read_only",
    "as_matrix",
    "as_finite_array",
    "check_nonnegative",
    "check_positive",
    "check_options",
    "check_count",
]


def read_only(arr: Any, *, dtype: Any = float, copy: bool = True) -> np.ndarray:
    """Return a read-only copy of ``arr`` (``dtype=None`` keeps its type), or ``arr`` itself.

    Examples
    --------
    >>> read_only([1, 2]).flags.writeable
    False
    """
    out = np.array(arr, dtype=dtype, copy=True) if copy else arr
    out.setflags(write=False)
    return out


def as_finite_array(value: Any, name: str, *, ndim: int | None = None) -> np.ndarray:
    """Return ``value`` as a float array, raising if it is non-numeric or not finite.

    Complex input is rejected (numpy would silently drop the imaginary part), and so are
    booleans, strings (numpy would read ``"1.0"`` as a number) and integers too large for a float
    (``OverflowError`` in numpy). A float64 array is returned as is, without a copy.
    """
    if type(value) is np.ndarray and value.dtype == np.float64:
        arr = value  # already real floats: only the shape and finiteness are left to check
    else:
        try:
            if np.iscomplexobj(value):
                raise InputError(f"{name} must be real; found complex values")
            raw = np.asarray(value)
            if raw.dtype.kind == "b":  # True/False read as 1/0 would hide a wrong argument
                raise InputError(f"{name} must be a real numeric array; found boolean values")
            if raw.dtype.kind in "USVMm":  # text, raw bytes, dates and time spans
                raise InputError(
                    f"{name} must be a real numeric array; found {raw.dtype.name} values"
                )
            arr = raw.astype(float, copy=False)
        except (TypeError, ValueError, OverflowError) as exc:
            if isinstance(exc, InputError):
                raise
            raise InputError(
                f"{name} must be a real numeric array; found {type(value).__name__}"
            ) from exc
    if ndim is not None and arr.ndim != ndim:
        raise DimensionError(f"{name} must have {ndim} dimensions; found shape {arr.shape}")
    if not np.isfinite(arr).all():
        raise InputError(f"{name} must contain only finite values; found NaN or inf")
    return arr


def as_matrix(
    value: Any,
    name: str,
    *,
    shape: tuple[int | None, int | None] | None = None,
) -> np.ndarray:
    """Return ``value`` as a finite 2-D float array (scalars become 1x1, vectors columns).

    ``shape`` entries that are ``None`` are not checked.
    """
    arr = as_finite_array(value, name)
    if arr.ndim == 0:
        arr = arr.reshape(1, 1)
    elif arr.ndim == 1:
        arr = arr.reshape(-1, 1) if arr.size else arr.reshape(0, 0)
    elif arr.ndim != 2:
        raise DimensionError(f"{name} must be a matrix (2-D); found shape {arr.shape}")
    if shape is not None:
        for axis, (want, got) in enumerate(zip(shape, arr.shape, strict=True)):
            if want is not None and want != got:
                what = "rows" if axis == 0 else "columns"
                raise DimensionError(
                    f"{name} has the wrong number of {what}; expected {want} instead of {got}"
                )
    return arr


def _as_real(value: Any, name: str) -> float:
    if isinstance(value, str | bytes | bool | np.bool_):  # float("10") reads a string, True 1
        raise InputError(f"{name} must be a real number; found {value!r}")
    try:
        out = float(value)
    except (TypeError, ValueError) as exc:
        raise InputError(f"{name} must be a real number; found {value!r}") from exc
    except OverflowError as exc:  # an int beyond the float range
        raise InputError(f"{name} must be a real number within the float range") from exc
    if math.isnan(out):
        raise InputError(f"{name} must be a real number; found NaN")
    return out


def check_nonnegative(value: Any, name: str, *, allow_inf: bool = False) -> float:
    """Return ``value`` as a float, raising unless it is ``>= 0`` (and finite unless allowed)."""
    out = _as_real(value, name)
    if out < 0:
        raise InputError(f"{name} must be nonnegative; found {out!r}")
    if math.isinf(out) and not allow_inf:
        raise InputError(f"{name} must be finite; found inf")
    return out


def check_positive(value: Any, name: str, *, allow_inf: bool = False) -> float:
    """Return ``value`` as a float, raising unless it is ``> 0`` (and finite unless allowed)."""
    out = _as_real(value, name)
    if not out > 0:
        raise InputError(f"{name} must be positive; found {out!r}")
    if math.isinf(out) and not allow_inf:
        raise InputError(f"{name} must be finite; found inf")
    return out


def check_options(value: str, name: str, allowed: tuple[str, ...]) -> str:
    """Raise unless ``value`` is one of ``allowed``."""
    if value not in allowed:
        raise InputError(f"{name} must be one of {allowed}; found {value!r}")
    return value


def check_count(
    value: Any, name: str, *, minimum: int | None = 1, maximum: int | None = None
) -> int:
    """Return ``value`` as an ``int``, raising unless it is an integer in ``[minimum, maximum]``.

    Integral floats (``10.0``) are accepted; booleans, strings, NaN, inf and non-integral
    numbers are not. ``maximum`` guards against sizes that cannot be allocated or run.
    """
    if isinstance(value, bool | np.bool_) or not isinstance(
        value, int | np.integer | float | np.floating
    ):
        raise InputError(f"{name} must be an integer; found {value!r}")
    if isinstance(value, float | np.floating) and not (math.isfinite(value)
                                                      and float(value).is_integer()):
        raise InputError(f"{name} must be an integer; found {value!r}")
    out = int(value)
    if minimum is not None and out < minimum:
        raise InputError(f"{name} must be an integer >= {minimum}; found {out}")
    if maximum is not None and out > maximum:
        raise InputError(f"{name} = {out} is too large (at most {maximum})")
    return out
