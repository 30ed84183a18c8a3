"""Checks of user-supplied numbers and arrays, shared by every package.

Each check returns the value converted (``float``, ``int`` or a float64
array) or raises a :class:`ValueError` whose message names the argument,
says what was expected and what was found, and, where one is given, the
remedy. ``bool`` is refused wherever a number is expected: ``True`` is an
``int`` to Python but never a meaningful gain, size or tolerance.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

__all__ = [
    "boolean",
    "distinct_choices",
    "finite_float",
    "positive_float",
    "positive_int",
    "real_array",
    "one_of",
]


def _describe(value: Any) -> str:
    """``value`` as shown in a message: its repr, cut short, and its type."""
    text = repr(value)
    if len(text) > 60:
        text = text[:57] + "..."
    return f"{text} ({type(value).__name__})"


def _fail(name: str, expected: str, value: Any, remedy: str | None) -> ValueError:
    tail = f"; {remedy}" if remedy else ""
    return ValueError(f"{name} must be {expected}; found {_describe(value)}{tail}")


def _is_real_scalar(value: Any) -> bool:
    return isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(
        value, (bool, np.bool_)
    )


def finite_float(value: Any, name: str, *, remedy: str | None = None) -> float:
    """``value`` as a float, refusing non-numbers, bool, complex, NaN and inf.

    Parameters
    ----------
    value : object
    name : str
        The argument's name, as the user wrote it.
    remedy : str, optional
        What to do instead, appended to the message.

    Returns
    -------
    float
    """
    if not _is_real_scalar(value) or not math.isfinite(float(value)):
        raise _fail(name, "a finite real number", value, remedy)
    return float(value)


def positive_float(
    value: Any,
    name: str,
    *,
    allow_zero: bool = False,
    maximum: float | None = None,
    remedy: str | None = None,
) -> float:
    """``value`` as a float in ``(0, maximum]`` (``[0, maximum]`` with ``allow_zero``).

    Parameters
    ----------
    value : object
    name : str
    allow_zero : bool
        Accept 0.
    maximum : float, optional
        Largest accepted value (inclusive).
    remedy : str, optional

    Returns
    -------
    float
    """
    bound = ">= 0" if allow_zero else "> 0"
    expected = f"a finite number {bound}" + ("" if maximum is None else f" and <= {maximum:g}")
    if not _is_real_scalar(value):
        raise _fail(name, expected, value, remedy)
    number = float(value)
    ok = math.isfinite(number) and (number >= 0 if allow_zero else number > 0)
    if not ok or (maximum is not None and number > maximum):
        raise _fail(name, expected, value, remedy)
    return number


def positive_int(
    value: Any,
    name: str,
    *,
    minimum: int = 1,
    maximum: int | None = None,
    remedy: str | None = None,
) -> int:
    """``value`` as an int in ``[minimum, maximum]``; floats such as ``2.0`` are refused.

    Parameters
    ----------
    value : object
    name : str
    minimum : int
        Smallest accepted value (default 1).
    maximum : int, optional
        Largest accepted value (inclusive).
    remedy : str, optional

    Returns
    -------
    int
    """
    expected = f"an integer >= {minimum}" + ("" if maximum is None else f" and <= {maximum}")
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)):
        raise _fail(name, expected, value, remedy)
    if value < minimum or (maximum is not None and value > maximum):
        raise _fail(name, expected, value, remedy)
    return int(value)


def real_array(
    value: Any,
    name: str,
    *,
    finite: bool = True,
    copy: bool = True,
    remedy: str | None = None,
) -> NDArray[np.float64]:
    """``value`` as a float64 array, refusing bool, complex, str and objects.

    The one array check of the package: the SPD geometry calls it with
    ``copy=False`` (inner loops) and ``finite=False`` where it reports a
    non-finite entry itself (with the index of the matrix) or, as
    :func:`spd_envs.manifold.is_spd`, answers ``False`` for it.

    Parameters
    ----------
    value : array_like
    name : str
    finite : bool
        Refuse NaN and inf.
    copy : bool
        Return a new array (never a view of ``value``); with False, a float64
        ndarray is returned as it is.
    remedy : str, optional

    Returns
    -------
    ndarray of float64
    """
    tail = f"; {remedy}" if remedy else ""
    if type(value) is np.ndarray and value.dtype.kind in "iuf":
        arr = value
    else:
        try:
            arr = np.asarray(value)
        except (TypeError, ValueError):
            raise ValueError(
                f"{name} must be an array of real numbers; found a ragged or unconvertible "
                f"{type(value).__name__}{tail}"
            ) from None
        if arr.dtype.kind not in "iuf":
            kinds = {"b": "booleans", "c": "complex numbers (pass x.real if the imaginary "
                     "part is zero)", "U": "strings", "S": "bytes"}
            found = kinds.get(arr.dtype.kind, f"dtype {arr.dtype}")
            raise ValueError(f"{name} must be an array of real numbers; found {found}{tail}")
    out = np.array(arr, dtype=np.float64) if copy else arr.astype(np.float64, copy=False)
    if finite and not np.all(np.isfinite(out)):
        bad = int(np.size(out) - np.count_nonzero(np.isfinite(out)))
        raise ValueError(
            f"{name} must be finite; found {bad} NaN or inf entr{'y' if bad == 1 else 'ies'}"
            f"{tail}"
        )
    return out


def one_of(value: Any, name: str, options: tuple[Any, ...]) -> Any:
    """``value`` if it is one of ``options`` (compared with ``==``, type-checked)."""
    for option in options:
        if type(value) is type(option) and value == option:
            return value
    raise _fail(name, f"one of {list(options)}", value, None)


def distinct_choices(
    values: Any, allowed: Sequence[Any], name: str, default: Sequence[Any] | None = None
) -> list:
    """``values`` as a list of distinct members of ``allowed``; ``default`` (all of
    ``allowed`` when not given) for None. A bare string is refused, not split."""
    if values is None:
        return list(allowed if default is None else default)
    if isinstance(values, str):
        raise ValueError(f"{name} must be a sequence of names, not the string {values!r}")
    values = list(values)
    bad = [v for v in values if v not in allowed]
    if not values or bad or len(set(values)) != len(values):
        raise ValueError(
            f"{name} must be distinct values from {list(allowed)}; found {values!r}"
            + (f" (unknown: {bad})" if bad else "")
        )
    return values


def boolean(value: Any, name: str) -> bool:
    """``value`` if it is ``True`` or ``False`` (a Python or numpy bool), as a ``bool``.

    Unlike the number checks, ``0``, ``1``, ``"yes"`` or None are refused: a
    switch is set explicitly.
    """
    if not isinstance(value, (bool, np.bool_)):
        raise ValueError(f"{name} must be True or False; found {value!r}")
    return bool(value)
