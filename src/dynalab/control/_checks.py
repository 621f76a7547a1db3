"""Argument checks shared by the control modules (one-line errors naming the argument)."""

from __future__ import annotations

import math
import numbers
from typing import Any, Sequence

import numpy as np

from ..i18n import _, ngettext


def matrix(value: Any, name: str, *, rows: int | None = None, cols: int | None = None,
           allow_empty: bool = False) -> np.ndarray:
    """`value` as a finite 2-D float array; scalars are 1 x 1, 1-D arrays one row.

    Raises a one-line `ValueError` naming `name` and the expected shape otherwise.
    """
    try:
        arr = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise TypeError(_("`{name}` must be a real matrix, got {got}.")
                        .format(name=name, got=type(value).__name__)) from None
    if arr.ndim == 0:
        arr = arr.reshape(1, 1)
    elif arr.ndim == 1:
        arr = arr.reshape(1, -1)
    elif arr.ndim > 2:
        raise ValueError(_("`{name}` must be a matrix (2-D), got shape {shape}.")
                         .format(name=name, shape=arr.shape))
    want = (rows if rows is not None else arr.shape[0], cols if cols is not None else arr.shape[1])
    if arr.shape != want:
        if arr.size == 0 and 0 in want and allow_empty:
            return np.zeros(want)
        raise ValueError(_("`{name}` must have shape {rows} x {cols}, got {got_rows} x {got_cols}.")
                         .format(name=name, rows=want[0], cols=want[1], got_rows=arr.shape[0],
                                 got_cols=arr.shape[1]))
    if not np.all(np.isfinite(arr)):
        raise ValueError(_("`{name}` must be finite (no inf or nan).").format(name=name))
    return arr


def square(value: Any, name: str, n: int | None = None) -> np.ndarray:
    arr = matrix(value, name)
    if arr.shape[0] != arr.shape[1]:
        raise ValueError(_("`{name}` must be square, got {got_rows} x {got_cols}.")
                         .format(name=name, got_rows=arr.shape[0], got_cols=arr.shape[1]))
    if n is not None and arr.shape[0] != n:
        raise ValueError(_("`{name}` must have shape {rows} x {cols}, got {got_rows} x {got_cols}.")
                         .format(name=name, rows=n, cols=n, got_rows=arr.shape[0],
                                 got_cols=arr.shape[1]))
    return arr


def symmetric(value: Any, name: str, n: int) -> np.ndarray:
    arr = square(value, name, n)
    scale = max(1.0, float(np.max(np.abs(arr))))
    if not np.allclose(arr, arr.T, rtol=0.0, atol=1e-10 * scale):
        raise ValueError(_("`{name}` must be symmetric.").format(name=name))
    return 0.5 * (arr + arr.T)  # exactly symmetric for the Riccati solvers


def vector(value: Any, name: str, n: int) -> np.ndarray:
    """A finite 1-D float vector of length `n` (a scalar broadcasts)."""
    try:
        arr = np.array(value, dtype=float)
    except (TypeError, ValueError):
        # the English text stays plural for n = 1 (its tests read it so); Spanish picks the form
        raise TypeError(ngettext("`{name}` must be a number or a vector of {n} numbers, got {got}.",
                                 "`{name}` must be a number or a vector of {n} numbers, got {got}.",
                                 int(n)).format(name=name, n=n, got=type(value).__name__)) from None
    if arr.ndim == 0:
        arr = np.full(n, float(arr))
    arr = arr.reshape(-1) if arr.ndim == 2 and 1 in arr.shape else arr
    if arr.ndim != 1 or arr.size != n:
        raise ValueError(ngettext("`{name}` must have {n} values, got shape {shape}.",
                                  "`{name}` must have {n} values, got shape {shape}.", int(n))
                         .format(name=name, n=n, shape=np.shape(value)))
    if not np.all(np.isfinite(arr)):
        raise ValueError(_("`{name}` must be finite (no inf or nan).").format(name=name))
    return arr


def indices(value: Any, names: Sequence[str], name: str, what: str) -> tuple[int, ...]:
    """0-based indices from indices or names (``what``: "state", "input")."""
    if value is None:
        return ()
    if isinstance(value, (str, numbers.Integral)) and not isinstance(value, bool):
        value = [value]
    out = []
    for item in value:
        if isinstance(item, str):
            if item not in names:
                valid = ", ".join(names) if names else _("(none)")
                text = (_("`{name}`: {item!r} is not an input name; valid: {valid}.")
                        if what == "input" else
                        _("`{name}`: {item!r} is not a state name; valid: {valid}."))
                raise ValueError(text.format(name=name, item=item, valid=valid))
            out.append(list(names).index(item))
        elif isinstance(item, numbers.Integral) and not isinstance(item, bool):
            k = int(item)
            if not 0 <= k < len(names):
                text = (_("`{name}`: input index {k} out of range 0..{last}.") if what == "input"
                        else _("`{name}`: state index {k} out of range 0..{last}."))
                raise ValueError(text.format(name=name, k=k, last=len(names) - 1))
            out.append(k)
        else:
            text = (_("`{name}` must hold input names or 0-based indices, got {item!r}.")
                    if what == "input" else
                    _("`{name}` must hold state names or 0-based indices, got {item!r}."))
            raise TypeError(text.format(name=name, item=item))
    if len(set(out)) != len(out):
        raise ValueError((_("`{name}` names an input twice.") if what == "input" else
                          _("`{name}` names a state twice.")).format(name=name))
    return tuple(sorted(out))


def span(tspan: Any) -> tuple[float, float]:
    """``(t0, tf)`` as floats, finite, with ``tf > t0`` (s)."""
    try:
        t0, tf = (float(v) for v in tspan)
    except (TypeError, ValueError):
        raise ValueError(_("`tspan` must be (t0, tf) in s, got {tspan!r}.").format(tspan=tspan)) from None
    if not (math.isfinite(t0) and math.isfinite(tf) and tf > t0):
        raise ValueError(_("`tspan` must be finite with tf > t0, got {tspan!r}.").format(tspan=tspan))
    return t0, tf


def number(value: Any, name: str, *, positive: bool = False) -> float:
    """`value` as a float: finite (and > 0 with `positive`), else one line naming `name`."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real) or not math.isfinite(value):
        raise ValueError(_("`{name}` must be a finite number, got {value!r}.").format(name=name, value=value))
    if positive and value <= 0:
        raise ValueError(_("`{name}` must be > 0, got {value!r}.").format(name=name, value=value))
    return float(value)


def state_names(state_names: Any) -> tuple[str, ...]:
    """The state names of `state_names` (a sequence, or a model's ``state_names``)."""
    names = getattr(state_names, "state_names", state_names)  # a model gives its names
    if names is None:
        raise ValueError(_("`state_names` is needed (e.g. model.state_names, or the model)."))
    return tuple(names)
