"""`as_input`: any input (None, a constant vector, a signal ``u(t)``, a feedback law
``u(t, x)``) as one callable ``u(t, x)`` of checked length (`Input`)."""

from __future__ import annotations

import inspect
import numbers
from typing import Any, Callable

import numpy as np

from ..i18n import _, ngettext
from .shapes import Signal

__all__ = ["Input", "as_input", "call_arity"]


class Input:
    """Uniform input ``u(t, x)`` returning shape ``(n_inputs,)``; built by `as_input`.

    Attributes
    ----------
    kind : {"constant", "time", "feedback"}
        What was wrapped: a constant vector, a signal ``u(t)`` or a feedback
        law ``u(t, x)``.
    n_inputs : int
        Length of the returned array.
    source : object
        The wrapped constant array or callable.
    """

    __slots__ = ("kind", "n_inputs", "source", "name", "_call")

    def __init__(self, kind: str, n_inputs: int, source: Any, name: str, call: Callable[[float, Any], np.ndarray]):
        self.kind, self.n_inputs, self.source, self.name, self._call = kind, n_inputs, source, name, call

    def __call__(self, t: float, x: Any) -> np.ndarray:
        return self._call(t, x)

    def values_list(self, t: float, x: Any) -> list:
        """``u(t, x)`` as a list of floats (what the scalar loops take; the compiled loop
        finds the signal behind it as ``ufun.__self__.source``)."""
        return self._call(t, x).tolist()

    def __repr__(self) -> str:
        return f"Input(kind={self.kind!r}, n_inputs={self.n_inputs}, source={self.source!r})"


def call_arity(func: Callable[..., Any], name: str) -> int:
    """1 for ``u(t)``, 2 for ``u(t, x)``, from the signature of `func`."""
    try:
        sig = inspect.signature(func)
    except (TypeError, ValueError):
        return 1  # builtins without a signature (e.g. numpy ufuncs) take one argument
    kinds = (inspect.Parameter.POSITIONAL_ONLY, inspect.Parameter.POSITIONAL_OR_KEYWORD)
    positional = [p for p in sig.parameters.values() if p.kind in kinds]
    required = [p for p in positional if p.default is inspect.Parameter.empty]
    required_kw = [
        p.name
        for p in sig.parameters.values()
        if p.kind is inspect.Parameter.KEYWORD_ONLY and p.default is inspect.Parameter.empty
    ]
    var = any(p.kind is inspect.Parameter.VAR_POSITIONAL for p in sig.parameters.values())
    if required_kw:
        raise TypeError(_("`{name}` must be called as {name}(t) or {name}(t, x); it requires keyword {kw!r}.")
                        .format(name=name, kw=required_kw[0]))
    if len(required) > 2:
        raise TypeError(_("`{name}` must take (t) or (t, x), but it requires {n} arguments.")
                        .format(name=name, n=len(required)))
    if required:
        return len(required)
    if len(positional) >= 2 or (var and not positional):
        return 2
    if len(positional) == 1:
        return 1
    raise TypeError(_("`{name}` must take (t) or (t, x), but it takes no positional argument.")
                    .format(name=name))


def _constant_vector(u: Any, n_inputs: int, name: str) -> np.ndarray:
    try:
        arr = np.array(u, dtype=float)
    except (TypeError, ValueError):
        raise TypeError(
            _("`{name}` must be None, a constant vector, {name}(t) or {name}(t, x), got {got}.")
            .format(name=name, got=type(u).__name__)
        ) from None
    if arr.ndim > 1:
        raise ValueError(ngettext("`{name}` must be a 1-D vector of {n} value, got shape {shape}.",
                                  "`{name}` must be a 1-D vector of {n} values, got shape {shape}.",
                                  n_inputs).format(name=name, n=n_inputs, shape=arr.shape))
    arr = arr.reshape(-1)
    if arr.size != n_inputs:
        raise ValueError(ngettext("`{name}` must have {n} value (one per input), got {got}.",
                                  "`{name}` must have {n} values (one per input), got {got}.",
                                  n_inputs).format(name=name, n=n_inputs, got=arr.size))
    if not np.all(np.isfinite(arr)):
        raise ValueError(_("`{name}` must be finite, got {got!r}.").format(name=name, got=u))
    return arr


def as_input(u: Any, n_inputs: int, *, name: str = "u") -> Input:
    """Turn any supported input into a uniform callable ``u(t, x)``.

    Parameters
    ----------
    u : None, float, array_like, callable u(t) or callable u(t, x)
        * None: zero input (also the only choice for ``n_inputs = 0``
          besides an empty vector);
        * a number or vector of `n_inputs` values: constant input;
        * ``u(t)``, e.g. a `Signal`: time-varying input;
        * ``u(t, x)``: state feedback (``x`` is the current state).

        Callables are told apart by their signature: one required
        positional parameter means ``u(t)``, two mean ``u(t, x)``.
    n_inputs : int
        Number of inputs of the model (``len(model.input_names)``).
    name : str, optional, keyword-only
        Name of the argument in error messages. Default ``"u"``.

    Returns
    -------
    Input
        Callable ``(t, x) -> ndarray, shape (n_inputs,)``. A constant input
        returns the same read-only array at every call (no allocation); a
        callable's value is checked at every call and a wrong length raises
        `ValueError` naming `name` and the time.

    Raises
    ------
    TypeError
        `u` is of an unsupported type, or a callable takes neither ``(t)``
        nor ``(t, x)``.
    ValueError
        A constant has the wrong length or is not finite.

    Examples
    --------
    >>> import numpy as np
    >>> f = as_input(lambda t, x: -2.0 * x[:1], 1)
    >>> f.kind, f(0.0, np.array([3.0, 0.0]))
    ('feedback', array([-6.]))
    >>> as_input(None, 2)(0.0, None)
    array([0., 0.])
    """
    if isinstance(n_inputs, (bool, np.bool_)) or not isinstance(n_inputs, numbers.Integral) or n_inputs < 0:
        raise ValueError(_("`n_inputs` must be an integer >= 0, got {got!r}.").format(got=n_inputs))
    n_inputs = int(n_inputs)

    if u is None:
        value = np.zeros(n_inputs)
        value.flags.writeable = False
        return Input("constant", n_inputs, value, name, lambda t, x: value)

    if callable(u):
        arity = call_arity(u, name)
        size = getattr(u, "size", None) if isinstance(u, Signal) else None
        if size is not None and size != n_inputs:
            raise ValueError(_("`{name}` gives {values} but the model has {inputs}.").format(
                name=name, values=ngettext("{n} value", "{n} values", size).format(n=size),
                inputs=ngettext("{n} input", "{n} inputs", n_inputs).format(n=n_inputs)))

        def checked(out: Any, t: float) -> np.ndarray:
            arr = np.asarray(out, dtype=float)
            if arr.shape != (n_inputs,):
                if arr.size == n_inputs and arr.ndim <= 1:
                    return arr.reshape(n_inputs)
                raise ValueError(ngettext("`{name}` must return {n} value, got shape {shape} at t = {t!r}.",
                                          "`{name}` must return {n} values, got shape {shape} at t = {t!r}.",
                                          n_inputs).format(name=name, n=n_inputs, shape=arr.shape, t=t))
            return arr

        if arity == 1:
            return Input("time", n_inputs, u, name, lambda t, x: checked(u(t), t))
        return Input("feedback", n_inputs, u, name, lambda t, x: checked(u(t, x), t))

    value = _constant_vector(u, n_inputs, name)
    value.flags.writeable = False
    return Input("constant", n_inputs, value, name, lambda t, x: value)
