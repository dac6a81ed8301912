"""Checks at the boundary: every value a user gives is a number of the right kind, or a one-line error.

Every function raises :class:`~nhtrack.errors.ParameterError` (a ``ValueError``)
whose message names the field and says what to pass.

Examples
--------
>>> finite("Gains", "k2", 5)
5.0
>>> parse_floats("1, 5,25,10", 4, "--gains")
(1.0, 5.0, 25.0, 10.0)
>>> finite("AUVParams", "m", "3.5")
Traceback (most recent call last):
...
nhtrack.errors.ParameterError: AUVParams.m must be a real number (got '3.5'); pass a float
"""
from __future__ import annotations

import math
from typing import Any

import numpy as np

from .errors import ParameterError

__all__ = ["is_real", "finite", "positive", "integer", "integer_in", "parse_floats", "vector", "real_array", "all_finite"]


def is_real(value: Any) -> bool:
    """A real number that is not a bool or a string (``"3.5"`` and ``true`` are typos, not numbers)."""
    return not isinstance(value, (bool, np.bool_)) and isinstance(value, (int, float, np.integer, np.floating))


def _label(owner: str, name: str) -> str:
    """``owner.name``, or ``name`` alone for an empty owner (a CLI option: ``--fps``)."""
    return f"{owner}.{name}" if owner else name


def finite(owner: str, name: str, value: Any) -> float:
    """``value`` as a finite float, or an error naming ``owner.name`` (``name`` alone when ``owner`` is "")."""
    if not is_real(value):
        raise ParameterError(f"{_label(owner, name)} must be a real number (got {value!r}); pass a float")
    try:
        x = float(value)
    except OverflowError:                    # an int beyond a double
        x = math.inf
    if not math.isfinite(x):
        raise ParameterError(f"{_label(owner, name)} must be finite (got {x}); pass a finite float")
    return x


def positive(owner: str, name: str, value: Any, why: str = "pass a positive number") -> float:
    """A finite float > 0."""
    x = finite(owner, name, value)
    if x <= 0:
        raise ParameterError(f"{_label(owner, name)} must be > 0 (got {x}); {why}")
    return x


def integer(owner: str, name: str, value: Any, minimum: int = 1, maximum: int | None = None) -> int:
    """An integer (not a bool, not a float) ``>= minimum`` (and ``<= maximum``), or an error naming ``owner.name``."""
    return integer_in(_label(owner, name), value, minimum, maximum)


def integer_in(label: str, value: Any, minimum: int, maximum: int | None = None) -> int:
    """:func:`integer` with the field's label as the message gives it (``"compare mc_runs"``)."""
    low = isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)) or value < minimum
    if maximum is None:
        if low:
            raise ParameterError(f"{label} must be an integer >= {minimum} (got {value!r})")
    elif low or value > maximum:
        raise ParameterError(f"{label} must be an integer in [{minimum}, {maximum}] (got {value!r})")
    return int(value)


def parse_floats(text: str, n: int, name: str) -> tuple[float, ...]:
    """Parse ``"a,b,c"`` into ``n`` finite floats, naming ``name`` on error."""
    parts = [s.strip() for s in str(text).split(",")]
    if len(parts) != n:
        raise ParameterError(f"{name} needs {n} comma-separated numbers (got {len(parts)}: {text!r})")
    out = []
    for s in parts:
        try:
            x = float(s)
        except ValueError:
            raise ParameterError(f"{name}: {s!r} is not a number") from None
        if not math.isfinite(x):
            raise ParameterError(f"{name}: {s!r} is not finite")
        out.append(x)
    return tuple(out)


def all_finite(a: np.ndarray) -> bool:
    """Every entry of the float array ``a`` is finite: its sum first (a NaN or an inf anywhere makes the sum one),
    the entries only when the sum is not finite (an overflow of finite entries)."""
    return math.isfinite(a.sum()) or bool(np.all(np.isfinite(a)))


def real_array(value: Any, what: str) -> np.ndarray:
    """``value`` as an array of floats, or a one-line error naming ``what``: only real numbers (integers and
    floats), not strings, booleans, complex numbers or None, which NumPy would convert or mangle."""
    try:
        raw = np.asarray(value)
    except (TypeError, ValueError):
        raw = np.asarray(None)
    if raw.dtype.kind not in "iuf":
        raise ParameterError(f"{what}: must be real numbers (got {_short(value)})")
    return raw.astype(float)


def _short(value: Any) -> str:
    """``repr(value)`` on one line, at most 80 characters."""
    text = " ".join(repr(value).split())
    return text if len(text) <= 80 else text[:77] + "..."


def vector(value: Any, what: str) -> np.ndarray:
    """``value`` as a flat array of floats (a list or a 1-D array), or a one-line error naming ``what``: a
    nested list, a 2-D array or a scalar is refused, not flattened."""
    a = real_array(value, what)
    if a.ndim != 1:
        raise ParameterError(f"{what}: must be a flat list of numbers (got {a.ndim}-D, shape {a.shape})")
    return a
