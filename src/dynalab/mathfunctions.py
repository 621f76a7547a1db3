"""The math functions of the lab: one record per function, every list a view of it.

A function appears in several places: typed in a CLI input expression
(:mod:`dynalab.expressions`), in a model file (:mod:`dynalab.symbolic.model_file`), in
the code generated from sympy (:mod:`dynalab.symbolic.codegen`, its kernels), in the
arrays of a sweep (:mod:`dynalab.solvers.libm_arrays`) and in exported Octave/MATLAB
code (:mod:`dynalab.export_m`). Each of those asks this table which names it accepts
(`names`) and which implementation to call (`python_namespace`, `numpy_namespace`,
`sympy_namespace`, `octave_name`). The table's order is the order users see in
messages ("functions: sin, cos, ...").

sympy is not imported here (the CLI starts without it): a record holds the name of its
sympy function, resolved by `sympy_namespace`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

import numpy as np

from .i18n import _

__all__ = ["MathFunction", "TABLE", "USES", "NAMES", "names", "get", "python_namespace",
           "numpy_namespace", "sympy_namespace", "sympy_class_names", "octave_name"]

#: Where a function may be used: ``input`` (CLI input expressions), ``model`` (model
#: file expressions), ``code`` (the namespace of code generated from sympy), ``kernel``
#: (called as ``lib.<name>`` by a generated kernel: math on floats, NumPy on arrays).
USES = ("input", "model", "code", "kernel")


@dataclass(frozen=True)
class MathFunction:
    """One math function of the lab.

    Attributes
    ----------
    name : str
        The name as users write it (``asin``, not ``arcsin``).
    arity : tuple of (int, int or None)
        Fewest and most arguments; most is None for any number.
    python : callable
        On Python floats: the function of :mod:`math` of that name where there is one
        (``math.floor`` returns an int), else the lab's definition.
    numpy : callable
        On arrays and ``numpy.float64``: NumPy's ufunc of the same meaning, else the
        lab's definition on ``numpy.float64``.
    sympy : str or None
        Name of the sympy function (``"Abs"``, ``"ceiling"``), None where sympy has none.
        sympy's ``Heaviside(0)`` is 1/2; the lab's ``heaviside(0)`` is 1.
    octave : str or None
        The Octave/MATLAB function computing the same for every accepted arity; None
        where there is none (the export writes its own code).
    domain : str
        Where the function is real and finite, as the libm check of
        :mod:`dynalab.solvers.libm_arrays` samples it: ``real``, ``positive``,
        ``open unit`` (-1, 1), ``from one`` [1, inf), ``above minus one`` (-1, inf),
        ``pair`` (two real arguments), ``power`` (positive base, any exponent).
    uses : frozenset of str
        Where the function is accepted (see `USES`).
    """

    name: str
    arity: tuple
    python: Callable
    numpy: Callable
    sympy: str | None
    octave: str | None
    domain: str
    uses: frozenset


def _lab_definitions(F):
    """The functions the lab defines itself (MATLAB's meaning), returning floats of type `F`."""
    one, zero, minus_one = F(1.0), F(0.0), F(-1.0)

    def sign(x):
        if x > 0:
            return one
        if x < 0:
            return minus_one
        return x if x != x else zero

    def heaviside(x):
        if x >= 0:
            return one
        if x < 0:
            return zero
        return x  # nan

    def mod(x, y):
        # MATLAB: mod(x, y) = x - floor(x/y)*y, with mod(x, 0) = x.
        # Python's floored % has the same definition and is exact.
        if y == 0:
            return x
        return x % y

    def fmin(*args):
        # MATLAB: NaN are ignored unless every argument is NaN.
        result = args[0]
        for a in args[1:]:
            if a < result or result != result:
                result = a
        return result

    def fmax(*args):
        result = args[0]
        for a in args[1:]:
            if a > result or result != result:
                result = a
        return result

    def clip(x, lo, hi):
        if x < lo:
            return lo
        if x > hi:
            return hi
        return x

    return {"sign": sign, "heaviside": heaviside, "mod": mod, "min": fmin, "max": fmax,
            "clip": clip}


_ON_FLOATS = _lab_definitions(float)
_ON_NUMPY = _lab_definitions(np.float64)

_ONE = (1, 1)
_TWO = (2, 2)
_ALL = frozenset(USES)
_GENERATED = frozenset({"code", "kernel"})
_TYPED = frozenset({"input"})
_CODE = frozenset({"code"})


def _math(name, numpy, sympy, octave, domain="real", arity=_ONE, uses=_ALL):
    return MathFunction(name, arity, getattr(math, name), numpy, sympy, octave, domain,
                        uses)


def _lab(name, definition, arity, sympy, octave, uses=_TYPED):
    return MathFunction(name, arity, _ON_FLOATS[definition], _ON_NUMPY[definition], sympy,
                        octave, "real", uses)


#: Every math function of the lab, in the order messages list them.
TABLE: tuple[MathFunction, ...] = (
    _math("sin", np.sin, "sin", "sin"),
    _math("cos", np.cos, "cos", "cos"),
    _math("tan", np.tan, "tan", "tan"),
    _math("asin", np.arcsin, "asin", "asin", "open unit"),
    _math("acos", np.arccos, "acos", "acos", "open unit"),
    _math("atan", np.arctan, "atan", "atan"),
    _math("atan2", np.arctan2, "atan2", "atan2", "pair", _TWO),
    _math("sinh", np.sinh, "sinh", "sinh"),
    _math("cosh", np.cosh, "cosh", "cosh"),
    _math("tanh", np.tanh, "tanh", "tanh"),
    _math("asinh", np.arcsinh, "asinh", "asinh", uses=_GENERATED),
    _math("acosh", np.arccosh, "acosh", "acosh", "from one", uses=_GENERATED),
    _math("atanh", np.arctanh, "atanh", "atanh", "open unit", uses=_GENERATED),
    _math("exp", np.exp, "exp", "exp"),
    _math("log", np.log, "log", "log", "positive"),
    _math("log10", np.log10, None, "log10", "positive", uses=_GENERATED | _TYPED),
    _math("log2", np.log2, None, "log2", "positive", uses=_GENERATED),
    _math("expm1", np.expm1, None, "expm1", uses=_GENERATED),
    _math("log1p", np.log1p, None, "log1p", "above minus one", uses=_GENERATED),
    _math("sqrt", np.sqrt, "sqrt", "sqrt", "positive"),
    MathFunction("abs", _ONE, math.fabs, np.abs, "Abs", "abs", "real", _TYPED),
    _lab("sign", "sign", _ONE, "sign", "sign"),
    _math("floor", np.floor, "floor", "floor", uses=_CODE | _TYPED),
    _math("ceil", np.ceil, "ceiling", "ceil", uses=_CODE | _TYPED),
    _math("copysign", np.copysign, None, None, "pair", _TWO, uses=_GENERATED),
    _math("hypot", np.hypot, None, "hypot", "pair", _TWO, uses=_GENERATED),
    _lab("min", "min", (2, None), "Min", None),
    _lab("max", "max", (2, None), "Max", None),
    _lab("mod", "mod", _TWO, "Mod", "mod"),
    _lab("heaviside", "heaviside", _ONE, "Heaviside", None),
    _lab("step", "heaviside", _ONE, "Heaviside", None),
    _lab("sat", "clip", (3, 3), None, None),
    _lab("clip", "clip", (3, 3), None, None),
    # only the hand-written kernels call it (lib.pow); expressions and generated code write **
    _math("pow", np.power, "Pow", "power", "power", _TWO, uses=frozenset()),
)

_BY_NAME = {f.name: f for f in TABLE}
assert len(_BY_NAME) == len(TABLE), "a name is listed twice"

#: Every name of the table.
NAMES: tuple[str, ...] = tuple(_BY_NAME)


def get(name: str) -> MathFunction | None:
    """The record of `name`, or None when the lab has no function of that name."""
    return _BY_NAME.get(name)


def names(use: str | None = None) -> tuple[str, ...]:
    """The names accepted in `use` (one of `USES`; None: every name), in table order."""
    if use is None:
        return NAMES
    if use not in USES:
        raise ValueError(_("use: expected one of {choices}, got {use!r}")
                         .format(choices=", ".join(USES), use=use))
    return tuple(f.name for f in TABLE if use in f.uses)


def python_namespace(use: str | None = None) -> dict[str, Callable]:
    """``{name: function on Python floats}`` for the names of `use`."""
    return {name: _BY_NAME[name].python for name in names(use)}


def numpy_namespace(use: str | None = None) -> dict[str, Callable]:
    """``{name: function on arrays}`` for the names of `use`."""
    return {name: _BY_NAME[name].numpy for name in names(use)}


def sympy_namespace(use: str | None = None) -> dict[str, Callable]:
    """``{name: sympy function}`` for the names of `use` that sympy has (imports sympy)."""
    import sympy

    return {name: getattr(sympy, _BY_NAME[name].sympy) for name in names(use)
            if _BY_NAME[name].sympy is not None}


#: sympy writes these as powers (``sqrt(x)`` is ``x**(1/2)``): no function class of their own.
_SYMPY_POWERS = frozenset({"sqrt", "Pow"})


def sympy_class_names() -> frozenset[str]:
    """The names of the sympy function classes of the table (``Abs``, ``Heaviside``, ...),
    as ``type(expr.func).__name__`` gives them (sympy not imported)."""
    return frozenset(f.sympy for f in TABLE
                     if f.sympy is not None and f.sympy not in _SYMPY_POWERS)


def octave_name(name: str) -> str | None:
    """The Octave/MATLAB spelling of `name`, or None when Octave has no function of the
    same meaning (or the lab has no function `name`)."""
    record = _BY_NAME.get(name)
    return None if record is None else record.octave
