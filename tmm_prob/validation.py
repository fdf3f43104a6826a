"""Input checks used at the public boundary of every module.

Each check converts its input (``np.asarray(..., dtype=float)``) and raises a
:class:`~tmm_prob.errors.ValidationError` whose message follows one template:
the field, what it must be, what it got.  Internal code calls these once at
the boundary and then trusts the arrays.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from .errors import InputTypeError, ValidationError

__all__ = [
    "check_array",
    "check_vector",
    "check_covariance",
    "check_pose",
    "check_positive",
    "check_probability",
    "is_finite_vector",
    "is_valid_covariance",
]


def describe(value: Any, limit: int = 60) -> str:
    """A short one-line ``repr`` of an untrusted value for an error message; never raises (a 5000-digit
    int or a very deep list cannot be printed)."""
    try:
        text = " ".join(repr(value).split())
    except (ValueError, RecursionError):
        text = f"<a {type(value).__name__} too large to print>"
    if isinstance(value, np.ndarray):
        text = f"array with shape {value.shape} and values {np.array2string(value, threshold=6)}"
    return text if len(text) <= limit else text[: limit - 3] + "..."


def file_number(value: Any, what: str, lo: float | None = None, hi: float | None = None) -> float:
    """A number read from a file (JSON / YAML) as a finite float, optionally within ``[lo, hi]``.

    Refused with a one-line :class:`~tmm_prob.errors.FormatError` that starts with ``what`` (the file
    and the field): a bool or a string, an integer too large for a float, NaN or infinity, out of range.
    """
    from .errors import FormatError

    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise FormatError(f"{what} must be a number, got {describe(value)}")
    try:
        x = float(value)
    except OverflowError:
        raise FormatError(f"{what} must be a finite number, got an integer too large for a float") from None
    if not math.isfinite(x):
        raise FormatError(f"{what} must be a finite number, got {x!r}")
    if (lo is not None and x < lo) or (hi is not None and x > hi):
        raise FormatError(f"{what} must be in [{lo}, {hi}], got {x!r}")
    return x


def check_array(
    value: Any, name: str, shape: tuple[int | None, ...] | None = None, finite: bool = True
) -> np.ndarray:
    """Return ``value`` as a float array, checking its shape and finiteness.

    Parameters
    ----------
    value : array_like
        The input.
    name : str
        The field name used in the error message.
    shape : tuple of int or None, optional
        Expected shape; ``None`` entries match any size.
    finite : bool
        Reject NaN and infinity.

    Raises
    ------
    InputTypeError
        If ``value`` cannot be converted to a float array.
    ValidationError
        If the shape is wrong or a value is not finite.
    """
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise InputTypeError(f"{name} must be a numeric array, got {describe(value)}") from exc
    if shape is not None:
        ok = arr.ndim == len(shape) and all(s is None or s == a for s, a in zip(shape, arr.shape))
        if not ok:
            want = "(" + ", ".join("N" if s is None else str(s) for s in shape) + ")"
            raise ValidationError(f"{name} must have shape {want}, got shape {arr.shape}")
    if finite and not np.all(np.isfinite(arr)):
        raise ValidationError(f"{name} must be finite, got {describe(arr)}")
    return arr


def check_vector(value: Any, name: str, size: int = 3) -> np.ndarray:
    """Return ``value`` as a finite float vector of length ``size`` (a copy when it was already one)."""
    arr = value if isinstance(value, np.ndarray) and value.dtype == np.float64 else None
    if arr is not None and arr.shape == (size,):
        # fast path for the common case (called for every object of every belief built)
        if all(math.isfinite(x) for x in arr.tolist()):
            return arr
    return check_array(value, name, shape=(size,))


def _sym_pd_3x3(a: list) -> bool | None:
    """Fast verdict for a 3x3 nested list of finite floats: True (well-conditioned SPD), False, or None (ask eigvalsh).

    Sylvester's criterion on the leading minors.  With ``s`` the largest
    diagonal entry, ``λmax <= 3 s`` and ``det <= λmin λmax²``, so a
    determinant above ``3e-11 s³`` guarantees ``λmin > 1e-12 λmax``;
    anything closer to singular is left to the exact check.
    """
    (a00, a01, a02), (a10, a11, a12), (a20, a21, a22) = a
    scale = max(abs(a00), abs(a11), abs(a22))
    tol = 1e-9 + 1e-6 * scale
    if abs(a01 - a10) > tol or abs(a02 - a20) > tol or abs(a12 - a21) > tol:
        return False
    m2 = a00 * a11 - a01 * a01
    m3 = a00 * (a11 * a22 - a12 * a12) - a01 * (a01 * a22 - a12 * a02) + a02 * (a01 * a12 - a11 * a02)
    if a00 <= 0.0 or m2 <= 0.0 or m3 <= 0.0:
        return False
    return True if m3 > 3e-11 * (scale * scale * scale) else None  # products overflow to inf, ** would raise


def is_valid_covariance(cov: np.ndarray, tol: float = 1e-12) -> bool:
    """True when ``cov`` is a finite, symmetric, positive-definite square matrix (condition number < 1/tol).

    Anything that is not a numeric array (a string, an object, a ragged list) is simply not valid."""
    try:
        cov = np.asarray(cov, dtype=float)
    except (TypeError, ValueError, OverflowError):
        return False
    if cov.shape == (3, 3) and tol == 1e-12:
        a = cov.tolist()
        if not all(math.isfinite(x) for row in a for x in row):
            return False
        verdict = _sym_pd_3x3(a)
        if verdict is not None:
            return verdict
    if cov.ndim != 2 or cov.shape[0] != cov.shape[1] or not np.all(np.isfinite(cov)):
        return False
    if not np.all(np.abs(cov - cov.T) <= 1e-9 + 1e-6 * np.abs(cov.T)):  # np.allclose(cov, cov.T), without its overhead
        return False
    try:
        np.linalg.cholesky(cov + 0.0)
    except np.linalg.LinAlgError:
        return False
    lam = np.linalg.eigvalsh(cov)
    return bool(lam[0] > 0.0 and lam[0] > tol * lam[-1])


def is_finite_vector(value: Any, size: int = 3) -> bool:
    """True when ``value`` converts to a finite float vector of length ``size``."""
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        return False
    return arr.shape == (size,) and all(math.isfinite(x) for x in arr.tolist())


def check_covariance(value: Any, name: str, size: int = 3) -> np.ndarray:
    """Return ``value`` as a symmetric positive-definite ``(size, size)`` matrix (symmetrised)."""
    if isinstance(value, np.ndarray) and value.dtype == np.float64 and value.shape == (3, 3) == (size, size):
        a = value.tolist()
        if all(math.isfinite(x) for row in a for x in row) and _sym_pd_3x3(a):
            return 0.5 * (value + value.T)
    cov = check_array(value, name, shape=(size, size))
    if not is_valid_covariance(cov):
        raise ValidationError(
            f"{name} must be symmetric positive definite, got eigenvalues "
            f"{np.array2string(np.linalg.eigvalsh(0.5 * (cov + cov.T)), precision=4)}"
        )
    return 0.5 * (cov + cov.T)


def check_pose(value: Any, name: str) -> np.ndarray:
    """Return ``value`` as a 4x4 rigid transform (rotation orthonormal, det +1)."""
    T = check_array(value, name, shape=(4, 4))
    R = T[:3, :3]
    if not np.allclose(R @ R.T, np.eye(3), atol=1e-5) or np.linalg.det(R) < 0.0:
        raise ValidationError(f"{name} must hold a rotation matrix in its upper-left 3x3 block")
    if not np.allclose(T[3], [0.0, 0.0, 0.0, 1.0]):
        raise ValidationError(f"{name} must have last row [0, 0, 0, 1], got {T[3].tolist()}")
    return T


def check_positive(value: Any, name: str, allow_zero: bool = False) -> float:
    """Return ``value`` as a finite float that is > 0 (or >= 0)."""
    try:
        x = float(value)
    except (TypeError, ValueError) as exc:
        raise InputTypeError(f"{name} must be a number, got {describe(value)}") from exc
    if not np.isfinite(x) or x < 0.0 or (x == 0.0 and not allow_zero):
        bound = ">= 0" if allow_zero else "> 0"
        raise ValidationError(f"{name} must be finite and {bound}, got {value!r}")
    return x


def check_int(value: Any, name: str, minimum: int = 0) -> int:
    """Return ``value`` as an ``int`` >= ``minimum`` (a bool is not an integer here)."""
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < minimum:
        what = {0: "a non-negative integer", 1: "a positive integer"}.get(minimum, f"an integer >= {minimum}")
        raise ValidationError(f"{name} must be {what}, got {value!r}")
    return int(value)


def check_probability(value: Any, name: str) -> float:
    """Return ``value`` as a float in [0, 1]."""
    try:
        x = float(value)
    except (TypeError, ValueError) as exc:
        raise InputTypeError(f"{name} must be a number, got {describe(value)}") from exc
    if not 0.0 <= x <= 1.0:
        raise ValidationError(f"{name} must be in [0, 1], got {value!r}")
    return x
