"""Argument checks shared by the public functions of qftlab.

Each helper takes the value and the argument's name and returns the value converted (float,
int, numpy array); a value of the wrong kind raises ``TypeError``, a value of the right kind
but outside what is allowed raises ``ValueError``, and both messages name the argument and
say what is expected. The checks run once at a function's entry, never inside vectorised
kernels.
"""

from __future__ import annotations

import numbers
from collections.abc import Mapping

import numpy as np

__all__ = [
    "as_array",
    "callable_arg",
    "choice",
    "complex_array",
    "instance",
    "integer",
    "interval",
    "is_real_number",
    "mapping",
    "real",
    "real_array",
    "selection",
    "sequence",
    "significant_digits",
    "siso_transfer_function",
    "string",
]


def _kind(value) -> str:
    return type(value).__name__


def instance(value, types, name: str, expected: str):
    """``value`` itself if it is an instance of ``types``; otherwise ``TypeError``."""
    if not isinstance(value, types):
        raise TypeError(f"{name} must be {expected}, got {_kind(value)}")
    return value


def string(value, name: str, *, empty: bool = False) -> str:
    """A ``str`` (non-empty unless ``empty``)."""
    if not isinstance(value, str):
        raise TypeError(f"{name} must be a string, got {_kind(value)}")
    if not empty and not value:
        raise ValueError(f"{name} must be a non-empty string")
    return value


def choice(value, name: str, options) -> str:
    """One of the strings ``options``."""
    opts = ", ".join(repr(o) for o in options)
    if not isinstance(value, str):
        raise TypeError(f"{name} must be one of {opts}, got {_kind(value)}")
    if value not in options:
        raise ValueError(f"{name} must be one of {opts}, got {value!r}")
    return value


def callable_arg(value, name: str, how: str = ""):
    """A callable; ``how`` describes the call, e.g. ``"f(s)"``."""
    if not callable(value):
        hint = f" as {how}" if how else ""
        raise TypeError(f"{name} must be callable{hint}, got {_kind(value)}")
    return value


def mapping(value, name: str, expected: str = "a mapping (dict)") -> Mapping:
    """A mapping (``dict``-like)."""
    if not isinstance(value, Mapping):
        raise TypeError(f"{name} must be {expected}, got {_kind(value)}")
    return value


def is_real_number(value) -> bool:
    """A real number (an int, a float or a numpy real scalar), not a bool."""
    return isinstance(value, numbers.Real) and not isinstance(value, (bool, np.bool_))


def real(
    value,
    name: str,
    *,
    positive: bool = False,
    nonnegative: bool = False,
    finite: bool = True,
    allow_inf: bool = False,
    unit: str = "",
) -> float:
    """A real number (not a bool, a string or an array), as ``float``.

    ``finite`` rejects NaN and, unless ``allow_inf``, infinities; ``positive`` and
    ``nonnegative`` restrict the sign.
    """
    if isinstance(value, np.ndarray) and value.ndim == 0:
        value = value[()]
    u = f" {unit}" if unit else ""
    if not is_real_number(value):
        raise TypeError(f"{name} must be a real number{u}, got {_kind(value)}")
    v = float(value)
    if finite and (np.isnan(v) or (np.isinf(v) and not allow_inf)):
        raise ValueError(f"{name} must be a finite number{u}, got {v!r}")
    if positive and not v > 0:
        raise ValueError(f"{name} must be positive{u}, got {v!r}")
    if nonnegative and not v >= 0:
        raise ValueError(f"{name} must be >= 0{u}, got {v!r}")
    return v


def integer(value, name: str, *, minimum: int | None = None) -> int:
    """An integer (an ``int``, a numpy integer, or a float with an integral value)."""
    if isinstance(value, np.ndarray) and value.ndim == 0:
        value = value[()]
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Real):
        raise TypeError(f"{name} must be an integer, got {_kind(value)}")
    if not isinstance(value, numbers.Integral):
        v = float(value)
        if not (np.isfinite(v) and v.is_integer()):
            raise ValueError(f"{name} must be a whole number, got {value!r}")
    out = int(value)
    if minimum is not None and out < minimum:
        raise ValueError(f"{name} must be >= {minimum}, got {out}")
    return out


def sequence(value, name: str, what: str) -> list:
    """The items of a sequence as a list (a string, bytes, a dict or ``None`` is not one);
    ``what`` says what the items are, e.g. ``"numbers (rad/s)"``."""
    if isinstance(value, (str, bytes, dict)) or value is None:
        raise TypeError(f"{name} must be a sequence of {what}, got {type(value).__name__}")
    try:
        return list(value)
    except TypeError:
        raise TypeError(f"{name} must be a sequence of {what}, got "
                        f"{type(value).__name__}") from None


def significant_digits(value, name: str = "digits") -> int:
    """A number of significant digits to print a float with: an integer from 1 to 17 (the
    digits a float holds)."""
    digits = integer(value, name, minimum=1)
    if digits > 17:
        raise ValueError(f"{name} must be at most 17 (a float's), got {digits}")
    return digits


def interval(value, name: str, *, positive: bool = False, unit: str = "") -> tuple[float, float]:
    """A pair ``(lo, hi)`` (a list, tuple or 1-D array of two numbers), finite, ``lo < hi``
    (and ``lo > 0`` if ``positive``), as two floats; ``unit`` is named in the messages, e.g.
    ``" (rad/s)"``."""
    if not isinstance(value, (list, tuple, np.ndarray)) or (isinstance(value, np.ndarray)
                                                             and value.ndim == 0):
        raise TypeError(f"{name} must be a pair (lo, hi){unit}, got {type(value).__name__}")
    if len(value) != 2:
        raise ValueError(f"{name} must be a pair (lo, hi){unit}, got {len(value)} values")
    lo, hi = (real(v, name, unit=unit) for v in value)
    if not (lo < hi and (lo > 0 or not positive)):
        raise ValueError(f"{name} must be (lo, hi) with {'0 < ' if positive else ''}lo < hi"
                         f"{unit}, got {tuple(value)!r}")
    return lo, hi


def _as_array(value, name: str, dtype, what: str) -> np.ndarray:
    if value is None or isinstance(value, (str, bytes, Mapping)):
        raise TypeError(f"{name} must be {what}, got {_kind(value)}")
    try:
        arr = np.asarray(value)
    except (TypeError, ValueError) as exc:  # ragged nested sequences
        raise ValueError(f"{name} must be {what} (a regular, non-ragged array): {exc}") from None
    if arr.dtype == object or arr.dtype.kind in "bUSVMm":
        raise TypeError(f"{name} must be {what}, got an array of {arr.dtype}")
    if dtype is float and arr.dtype.kind == "c":
        raise TypeError(f"{name} must be {what}, got complex values")
    return arr.astype(dtype, copy=False)


def as_array(value, name: str, dtype=float, what: str = "an array of numbers") -> np.ndarray:
    """``np.asarray(value, dtype)``, but a string, ``None``, a mapping, ragged nesting or
    values of another kind (complex for ``float``, text, objects) raise a named error."""
    return _as_array(value, name, dtype, what)


def real_array(
    value,
    name: str,
    *,
    ndim: int | None = None,
    nonempty: bool = True,
    allow_nan: bool = False,
    allow_inf: bool = False,
    what: str = "an array of real numbers",
) -> np.ndarray:
    """A float array; ``ndim`` checks the dimension after ``np.asarray``."""
    arr = _as_array(value, name, float, what)
    if ndim is not None and arr.ndim != ndim:
        raise ValueError(f"{name} must be {what} with {ndim} dimension(s), got shape {arr.shape}")
    if nonempty and arr.size == 0:
        raise ValueError(f"{name} must not be empty; give {what}")
    bad = np.isinf(arr) if allow_nan else ~np.isfinite(arr)
    if allow_inf:
        bad &= ~np.isinf(arr)
    if bad.any():
        raise ValueError(f"{name} contains non-finite values; give {what} (finite)")
    return arr


def complex_array(
    value, name: str, *, nonempty: bool = True, what: str = "an array of complex numbers"
) -> np.ndarray:
    """A finite complex array."""
    arr = _as_array(value, name, complex, what)
    if nonempty and arr.size == 0:
        raise ValueError(f"{name} must not be empty; give {what}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} contains non-finite values; give {what} (finite)")
    return arr


def selection(value, n: int, name: str):
    """``None`` (everything), a slice, or the indices (an index array or a boolean mask) of a
    non-empty selection among ``n`` items, as a 1-D integer array."""
    if value is None or isinstance(value, slice):
        return value
    if isinstance(value, (str, bytes, float, complex, Mapping)):
        raise TypeError(f"{name} must be indices or a boolean mask, got {_kind(value)}")
    try:
        idx = np.atleast_1d(np.arange(n)[value])
    except (IndexError, TypeError, ValueError) as exc:
        raise ValueError(f"{name} must select items in 0..{n - 1}: {exc}") from None
    if idx.ndim != 1 or idx.size == 0:
        raise ValueError(f"{name} must select at least one item, got shape {idx.shape}")
    return idx


def siso_transfer_function(value, name: str, what: str = "a transfer function"):
    """A SISO ``control.TransferFunction`` (``what`` says what it stands for)."""
    # heavy (python-control takes about 2 s to import): the app's server validates its own
    # arguments with this module and never needs it; a caller with a transfer function has
    # imported it already, so this import costs nothing there
    import control

    if not isinstance(value, control.TransferFunction) or value.ninputs != 1 or (
            value.noutputs != 1):
        raise TypeError(f"{name} must be a SISO control.TransferFunction ({what}), got "
                        f"{_kind(value)}")
    return value
