"""Checks of the arguments shared by `from_lagrangian` and `from_equations`.

Names (identifiers, not ``_``-prefixed, not reserved), sympy expressions (never text),
one-line text fields, parameters with units, units, default values, and the class name
and plain text made from them.
"""

from __future__ import annotations

import keyword
import numbers
import re
import unicodedata
from typing import Any

import numpy as np
import sympy as sp

from .._text import count as _count
from ..models.base import Parameter
from .printing import FUNCTION_NAMES

__all__ = ["name_of", "check_name", "MAX_NAMES", "expression", "one_line_text", "parameter",
           "domain", "units", "class_name", "sstr", "defaults"]


def name_of(sym) -> str:
    """The name of a sympy symbol or dynamicsymbol (``q(t)`` -> ``"q"``)."""
    if isinstance(sym, sp.Symbol):
        return sym.name
    if isinstance(sym, sp.core.function.AppliedUndef):
        return sym.func.__name__
    raise TypeError(f"expected a sympy symbol or dynamicsymbol, got {sym!r}")


def check_name(name: str, what: str, model_class: type) -> None:
    """A plain identifier, not ``_``-prefixed, not a name of the generated code nor an
    attribute of `model_class` (a parameter ``rhs`` would be hidden by the method)."""
    if not name.isidentifier() or keyword.iskeyword(name):
        raise ValueError(f"{what} name {name!r} is not a valid identifier")
    if name.startswith("_"):
        raise ValueError(f"{what} name {name!r} must not start with '_'")
    if name in FUNCTION_NAMES or hasattr(model_class, name) or name == "geometry":
        raise ValueError(f"{what} name {name!r} is reserved; choose another name")


#: Most coordinates, inputs and parameters of one model (each table).
MAX_NAMES = 1000

#: Unicode categories refused in text fields (they could end a comment in generated code).
_CONTROL_CATEGORIES = frozenset({"Cc", "Cf", "Zl", "Zp", "Cs"})


def expression(value, what: str):
    """`value` as a sympy expression; text is refused (sympify would evaluate it as Python)."""
    if isinstance(value, str):
        raise TypeError(f"{what}: expected a sympy expression, got a string; build it from "
                        "sympy symbols (a model written as text is a TOML model file: "
                        "dynalab.symbolic.load_model)")
    try:
        expr = sp.sympify(value, strict=True)
    except (sp.SympifyError, TypeError, ValueError):
        raise TypeError(f"{what}: expected a sympy expression or a number, got "
                        f"{type(value).__name__}") from None
    if not isinstance(expr, sp.Expr):
        raise TypeError(f"{what}: expected a scalar sympy expression, got {type(expr).__name__}")
    return expr


def one_line_text(value: Any, what: str) -> str:
    """A text field (description, unit): a string of one line without control characters."""
    if not isinstance(value, str):
        raise TypeError(f"{what}: expected text (str), got {type(value).__name__}")
    for i, ch in enumerate(value):
        if unicodedata.category(ch) in _CONTROL_CATEGORIES:
            raise ValueError(f"{what}: control character U+{ord(ch):04X} at position {i + 1}; "
                             "text fields are one line without control characters")
    return value


def parameter(sym_name: str, value: Any, domain: str) -> Parameter:
    """A `Parameter` from a value, ``(value, unit)``, ``(value, unit, description)`` or a
    `Parameter` of the same name."""
    if isinstance(value, Parameter):
        if value.name != sym_name:
            raise ValueError(f"parameter {sym_name!r}: its Parameter is named {value.name!r}")
        one_line_text(value.unit, f"parameter {sym_name!r}: unit")
        one_line_text(value.description, f"parameter {sym_name!r}: description")
        return value
    unit, description = "", f"parameter {sym_name}"
    if isinstance(value, (tuple, list)):
        if not 1 <= len(value) <= 3:
            raise ValueError(f"parameter {sym_name!r}: expected value, (value, unit) or "
                             f"(value, unit, description), got {value!r}")
        value, *rest = value
        if rest:
            unit = one_line_text(rest[0], f"parameter {sym_name!r}: unit")
        if len(rest) > 1:
            description = one_line_text(rest[1], f"parameter {sym_name!r}: description")
    if isinstance(value, sp.Basic):
        if not value.is_number:
            raise ValueError(f"parameter {sym_name!r}: value must be a number, got {value}")
        value = float(value)
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise ValueError(f"parameter {sym_name!r}: value must be a real number, got {value!r}")
    return Parameter(sym_name, float(value), unit, description, domain)


def domain(sym) -> str:
    """A parameter's domain from its sympy assumptions (positive, nonnegative, real)."""
    if getattr(sym, "is_positive", None):
        return "positive"
    if getattr(sym, "is_nonnegative", None):
        return "nonnegative"
    return "real"


def units(values, count: int, what: str) -> tuple:
    """`count` one-line texts (units or descriptions; None: empty ones), `what` names them."""
    if values is None:
        return ("",) * count
    values = (values,) if isinstance(values, str) else tuple(values)
    if len(values) != count:
        raise ValueError(f"{what}: expected {_count(count, 'unit')}, got {len(values)}")
    return tuple(one_line_text(v, f"{what}[{k}]") for k, v in enumerate(values))


def class_name(name: str) -> str:
    """A class name from a model name (``"double pendulum"`` -> ``DoublePendulum``)."""
    parts = [p for p in re.split(r"[^0-9A-Za-z]+", name) if p]
    text = "".join(p[:1].upper() + p[1:] for p in parts)
    return text if text.isidentifier() else "DerivedModel"


def sstr(expr) -> str:
    """`expr` as plain text for ``dynalab show`` (``^`` for powers)."""
    return sp.sstr(expr).replace("**", "^")


def defaults(values, count, what) -> tuple:
    """`count` finite floats (x0, u0 given when the model is made), or () for None."""
    if values is None:
        return ()
    values = tuple(float(v) for v in np.ravel(np.asarray(values, dtype=float)))
    if len(values) != count:
        raise ValueError(f"{what}: expected {_count(count, 'value')}, got {len(values)}")
    if not all(np.isfinite(values)):
        raise ValueError(f"{what}: values must be finite")
    return values
