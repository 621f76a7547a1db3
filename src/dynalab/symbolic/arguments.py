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

from ..i18n import _, ngettext
from ..models.base import Parameter
from .printing import FUNCTION_NAMES

__all__ = ["name_of", "check_name", "kind_name", "MAX_NAMES", "expression", "one_line_text", "parameter",
           "domain", "units", "class_name", "sstr", "defaults"]


def name_of(sym) -> str:
    """The name of a sympy symbol or dynamicsymbol (``q(t)`` -> ``"q"``)."""
    if isinstance(sym, sp.Symbol):
        return sym.name
    if isinstance(sym, sp.core.function.AppliedUndef):
        return sym.func.__name__
    raise TypeError(_("expected a sympy symbol or dynamicsymbol, got {got!r}").format(got=sym))


def check_name(name: str, what: str, model_class: type) -> None:
    """A plain identifier, not ``_``-prefixed, not a name of the generated code nor an
    attribute of `model_class` (a parameter ``rhs`` would be hidden by the method)."""
    if not name.isidentifier() or keyword.iskeyword(name):
        # Translators: {what} is a noun: "coordinate", "parameter", "state"...
        raise ValueError(_("{what} name {name!r} is not a valid identifier")
                         .format(what=kind_name(what), name=name))
    if name.startswith("_"):
        raise ValueError(_("{what} name {name!r} must not start with '_'")
                         .format(what=kind_name(what), name=name))
    if name in FUNCTION_NAMES or hasattr(model_class, name) or name == "geometry":
        raise ValueError(_("{what} name {name!r} is reserved; choose another name")
                         .format(what=kind_name(what), name=name))


def kind_name(kind: str) -> str:
    """The noun of a kind of name (``"parameter"``) in the current language."""
    nouns = {"coordinate": _("coordinate"), "velocity": _("velocity"), "input": _("input"),
             "parameter": _("parameter"), "state": _("state"), "output": _("output")}
    return nouns.get(kind, kind)


#: Most coordinates, inputs and parameters of one model (each table).
MAX_NAMES = 1000

#: Unicode categories refused in text fields (they could end a comment in generated code).
_CONTROL_CATEGORIES = frozenset({"Cc", "Cf", "Zl", "Zp", "Cs"})


def expression(value, what: str):
    """`value` as a sympy expression; text is refused (sympify would evaluate it as Python)."""
    if isinstance(value, str):
        raise TypeError(_("{what}: expected a sympy expression, got a string; build it from "
                          "sympy symbols (a model written as text is a TOML model file: "
                          "dynalab.symbolic.load_model)").format(what=what))
    try:
        expr = sp.sympify(value, strict=True)
    except (sp.SympifyError, TypeError, ValueError):
        raise TypeError(_("{what}: expected a sympy expression or a number, got {type}")
                        .format(what=what, type=type(value).__name__)) from None
    if not isinstance(expr, sp.Expr):
        raise TypeError(_("{what}: expected a scalar sympy expression, got {type}")
                        .format(what=what, type=type(expr).__name__))
    return expr


def one_line_text(value: Any, what: str) -> str:
    """A text field (description, unit): a string of one line without control characters."""
    if not isinstance(value, str):
        raise TypeError(_("{what}: expected text (str), got {type}")
                        .format(what=what, type=type(value).__name__))
    for i, ch in enumerate(value):
        if unicodedata.category(ch) in _CONTROL_CATEGORIES:
            raise ValueError(_("{what}: control character U+{code:04X} at position {position}; "
                               "text fields are one line without control characters")
                             .format(what=what, code=ord(ch), position=i + 1))
    return value


def parameter(sym_name: str, value: Any, domain: str) -> Parameter:
    """A `Parameter` from a value, ``(value, unit)``, ``(value, unit, description)`` or a
    `Parameter` of the same name."""
    if isinstance(value, Parameter):
        if value.name != sym_name:
            raise ValueError(_("parameter {name!r}: its Parameter is named {other!r}")
                             .format(name=sym_name, other=value.name))
        one_line_text(value.unit, _("parameter {name!r}: unit").format(name=sym_name))
        one_line_text(value.description, _("parameter {name!r}: description").format(name=sym_name))
        return value
    unit, description = "", _("parameter {name}").format(name=sym_name)
    if isinstance(value, (tuple, list)):
        if not 1 <= len(value) <= 3:
            raise ValueError(_("parameter {name!r}: expected value, (value, unit) or "
                               "(value, unit, description), got {got!r}")
                             .format(name=sym_name, got=value))
        value, *rest = value
        if rest:
            unit = one_line_text(rest[0], _("parameter {name!r}: unit").format(name=sym_name))
        if len(rest) > 1:
            description = one_line_text(rest[1], _("parameter {name!r}: description").format(name=sym_name))
    if isinstance(value, sp.Basic):
        if not value.is_number:
            raise ValueError(_("parameter {name!r}: value must be a number, got {got}")
                             .format(name=sym_name, got=value))
        value = float(value)
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise ValueError(_("parameter {name!r}: value must be a real number, got {got!r}")
                         .format(name=sym_name, got=value))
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
        raise ValueError(ngettext("{what}: expected {n} unit, got {got}",
                                  "{what}: expected {n} units, got {got}", count)
                         .format(what=what, n=count, got=len(values)))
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
        raise ValueError(ngettext("{what}: expected {n} value, got {got}",
                                  "{what}: expected {n} values, got {got}", count)
                         .format(what=what, n=count, got=len(values)))
    if not all(np.isfinite(values)):
        raise ValueError(_("{what}: values must be finite").format(what=what))
    return values
