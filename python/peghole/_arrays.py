"""Argument checks shared by the numpy API: shape, dtype and finiteness, named in the error."""

from __future__ import annotations

import numpy as np


def rows(value: object, name: str, width: int) -> np.ndarray:
    """``value`` as a C-contiguous float64 array of shape ``(N, width)``.

    One row of ``width`` numbers is taken as ``N = 1``. Raises ``ValueError`` naming ``name``
    and the expected shape for another shape, a non-numeric dtype (str, object, complex, bool)
    or a NaN or infinite element.
    """
    array = np.asarray(value)
    if array.dtype.kind not in "iuf":
        raise ValueError(
            f"{name} must be a real numeric array of shape (N, {width}), got dtype {array.dtype}"
        )
    if array.ndim == 1 and array.shape[0] == width:
        array = array.reshape(1, width)
    if array.ndim != 2 or array.shape[1] != width:
        raise ValueError(f"{name} must have shape (N, {width}), got {array.shape}")
    array = np.ascontiguousarray(array, dtype=np.float64)
    bad = ~np.isfinite(array)
    if bad.any():
        row, col = (int(i) for i in np.argwhere(bad)[0])
        raise ValueError(
            f"{name} must be finite: row {row}, column {col} is {array[row, col]} "
            f"(shape (N, {width}) expected, got {array.shape})"
        )
    return array


def vector(value: object, name: str, width: int) -> np.ndarray:
    """``value`` as a finite float64 array of shape ``(width,)``; ``ValueError`` otherwise."""
    array = np.asarray(value)
    if array.dtype.kind not in "iuf":
        raise ValueError(f"{name} must be real numbers of shape ({width},), got dtype {array.dtype}")
    if array.shape != (width,):
        raise ValueError(f"{name} must have shape ({width},), got {array.shape}")
    array = np.ascontiguousarray(array, dtype=np.float64)
    if not np.isfinite(array).all():
        raise ValueError(f"{name} must be finite (shape ({width},)), got {array.tolist()}")
    return array


def finite(value: float, name: str) -> float:
    """``value`` as a finite float; ``ValueError`` naming ``name`` otherwise."""
    try:
        number = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a number, got {value!r}") from None
    if not np.isfinite(number):
        raise ValueError(f"{name} must be finite, got {number}")
    return number
