"""The expressions of model files: checked against a whitelist, then built as sympy.

An expression is data, not code: its text is parsed with `ast`, every node is checked
(numbers, ``+ - * / ^``, declared names, ``pi``, ``e`` and the functions of
`FUNCTIONS`, the ``model`` ones of `dynalab.mathfunctions`), its size, depth and literal
powers are bounded, and the sympy expression is built from the checked tree (no sympy
text parser). `one_line` and `control_character` keep messages and text fields on one
line.
"""

from __future__ import annotations

import ast
import math
import unicodedata
from typing import Any

import sympy as sp

from .. import mathfunctions
from ..i18n import _, ngettext

__all__ = ["parse_expression", "FUNCTIONS", "CONSTANTS", "MAX_EXPRESSION", "MAX_NODES",
           "MAX_DEPTH", "MAX_EXPONENT", "MAX_NUMBER", "CONTROL_CATEGORIES",
           "control_character", "one_line"]

#: Functions an expression may call, with their sympy counterparts.
FUNCTIONS = mathfunctions.sympy_namespace("model")
#: Named constants (a declared name of the same spelling hides them).
CONSTANTS = {"pi": sp.pi, "e": sp.E}
#: Longest accepted expression, in characters.
MAX_EXPRESSION = 5000
#: Most parts (nodes of the syntax tree) of one expression.
MAX_NODES = 2000
#: Deepest nesting of one expression.
MAX_DEPTH = 100
#: Largest literal exponent (in absolute value), also as the product of nested powers.
MAX_EXPONENT = 100
#: Largest literal number (in absolute value).
MAX_NUMBER = 1e300
#: Unicode categories refused in text: control and format characters, line and
#: paragraph separators, surrogates (each could end a comment or a line).
CONTROL_CATEGORIES = frozenset({"Cc", "Cf", "Zl", "Zp", "Cs"})
#: Printable ASCII characters that are no part of an expression.
_FOREIGN = frozenset("#;\\$?`")


def control_character(text: str):
    """Index of the first control character (see `CONTROL_CATEGORIES`) of `text`, or None."""
    for i, ch in enumerate(text):
        if unicodedata.category(ch) in CONTROL_CATEGORIES:
            return i
    return None


def one_line(text: str) -> str:
    """`text` with every control character written as ``U+XXXX`` (messages stay one line)."""
    if control_character(text) is None:
        return text
    return "".join(f"U+{ord(ch):04X}" if unicodedata.category(ch) in CONTROL_CATEGORIES else ch
                   for ch in text)


def _check_tree(node, names: dict, allow: str, depth: int = 0):
    """Raise ValueError for anything outside the whitelist."""
    if depth > MAX_DEPTH:
        raise ValueError(_("expression is too deeply nested (at most {limit} levels)")
                         .format(limit=MAX_DEPTH))
    depth += 1
    if isinstance(node, ast.Expression):
        return _check_tree(node.body, names, allow, depth)
    if isinstance(node, ast.Constant):
        if isinstance(node.value, bool) or not isinstance(node.value, (int, float)):
            raise ValueError(_("{value!r} is not allowed, only numbers").format(value=node.value))
        return
    if isinstance(node, ast.Name):
        if node.id in names or node.id in CONSTANTS:
            return
        if node.id in FUNCTIONS:
            raise ValueError(_("'{name}' is a function, call it as {name}(...)")
                             .format(name=node.id))
        raise ValueError(_("unknown name '{name}' ({allowed})").format(name=node.id, allowed=allow))
    if isinstance(node, ast.BinOp):
        if not isinstance(node.op, (ast.Add, ast.Sub, ast.Mult, ast.Div, ast.Pow)):
            raise ValueError(_("operator {operator} is not allowed (use + - * / ^)")
                             .format(operator=type(node.op).__name__))
        _check_tree(node.left, names, allow, depth)
        _check_tree(node.right, names, allow, depth)
        return
    if isinstance(node, ast.UnaryOp):
        if not isinstance(node.op, (ast.USub, ast.UAdd)):
            raise ValueError(_("operator {operator} is not allowed")
                             .format(operator=type(node.op).__name__))
        _check_tree(node.operand, names, allow, depth)
        return
    if isinstance(node, ast.Call):
        func = node.func
        if isinstance(func, ast.Attribute):
            _check_tree(func.value, names, allow, depth)  # report the innermost problem first
            raise ValueError(_("attribute access '.{attribute}' is not allowed")
                             .format(attribute=func.attr))
        if not isinstance(func, ast.Name):
            raise ValueError(_("only the named functions can be called, e.g. sin(th)"))
        if func.id not in FUNCTIONS:
            if func.id in names:
                raise ValueError(_("'{name}' is not a function").format(name=func.id))
            raise ValueError(_("unknown function '{name}' (functions: {functions})")
                             .format(name=func.id, functions=", ".join(FUNCTIONS)))
        if node.keywords or any(isinstance(a, ast.Starred) for a in node.args):
            raise ValueError(_("{name}() takes plain arguments only").format(name=func.id))
        arity = mathfunctions.get(func.id).arity[0]  # (model functions take a fixed number)
        if len(node.args) != arity:
            raise ValueError(ngettext("{name}() takes {n} argument, got {got}",
                                      "{name}() takes {n} arguments, got {got}", arity)
                             .format(name=func.id, n=arity, got=len(node.args)))
        for a in node.args:
            _check_tree(a, names, allow, depth)
        return
    if isinstance(node, ast.Attribute):
        _check_tree(node.value, names, allow, depth)
        raise ValueError(_("attribute access '.{attribute}' is not allowed")
                         .format(attribute=node.attr))
    kind = type(node).__name__
    raise ValueError(_("{kind} is not allowed in an expression").format(kind=kind))


def _literal(node):
    """The value of a subtree made of numbers and operators only (float, maybe inf/nan), or None."""
    if isinstance(node, ast.Constant):
        return float(node.value)
    if isinstance(node, ast.UnaryOp):
        value = _literal(node.operand)
        return None if value is None else (-value if isinstance(node.op, ast.USub) else value)
    if isinstance(node, ast.BinOp):
        a, b = _literal(node.left), _literal(node.right)
        if a is None or b is None:
            return None
        try:
            if isinstance(node.op, ast.Pow):
                return math.pow(a, b)
            if isinstance(node.op, ast.Div):
                return a / b
            return {ast.Add: a + b, ast.Sub: a - b, ast.Mult: a * b}[type(node.op)]
        except OverflowError:
            return math.inf
        except (ValueError, ZeroDivisionError):
            return math.nan
    return None


def _power_scale(node) -> float:
    """Product of the literal exponents of directly nested powers: ``(a^b)^c`` is ``a^(b c)``."""
    while isinstance(node, ast.UnaryOp):
        node = node.operand
    if isinstance(node, ast.BinOp) and isinstance(node.op, ast.Pow):
        exponent = _literal(node.right)
        if exponent is not None and math.isfinite(exponent):
            return abs(exponent) * _power_scale(node.left)
    return 1.0


def _check_numbers(tree) -> None:
    """Refuse the small texts sympy would spend minutes or gigabytes on.

    Literal numbers above `MAX_NUMBER`; powers whose literal exponent (also as the
    product of nested powers, or a tower ``10^10^10``) exceeds `MAX_EXPONENT` in
    absolute value: sympy expands ``(th + 1)^3000`` and computes ``10^10^10`` exactly.
    """
    for node in ast.walk(tree):
        if isinstance(node, ast.Constant):
            value = node.value
            if (abs(value) > 10 ** 300) if isinstance(value, int) else not abs(value) <= MAX_NUMBER:
                raise ValueError(_("number too large (at most {limit:g} in absolute value)")
                                 .format(limit=MAX_NUMBER))
        elif isinstance(node, ast.BinOp) and isinstance(node.op, ast.Pow):
            exponent = _literal(node.right)
            if exponent is not None and not abs(exponent) <= MAX_EXPONENT:
                raise ValueError(_("exponent {exponent:g} is too large (at most {limit} in "
                                   "absolute value)").format(exponent=exponent,
                                                             limit=MAX_EXPONENT))
            if _power_scale(node) > MAX_EXPONENT:
                raise ValueError(_("nested powers with exponents multiplying to more than "
                                   "{limit}").format(limit=MAX_EXPONENT))
            value = _literal(node)
            if value is not None and not abs(value) <= MAX_NUMBER and not math.isnan(value):
                raise ValueError(_("number too large (at most {limit:g} in absolute value)")
                                 .format(limit=MAX_NUMBER))


_BINARY = {ast.Add: lambda a, b: a + b, ast.Sub: lambda a, b: a - b,
           ast.Mult: lambda a, b: a * b, ast.Div: lambda a, b: a / b,
           ast.Pow: lambda a, b: a ** b}


def _build(node, source: str, scope: dict):
    """The sympy expression of a checked tree (what sympy's parser would make of the text).

    Numbers become `sympy.Integer` / `sympy.Float` of their text, as sympy's
    ``auto_number`` makes them; operators act on sympy objects.
    """
    if isinstance(node, ast.Constant):
        if isinstance(node.value, int):
            return sp.Integer(node.value)
        token = (ast.get_source_segment(source, node) or repr(node.value)).replace("_", "")
        return sp.Float(token)
    if isinstance(node, ast.Name):
        return scope[node.id]
    if isinstance(node, ast.BinOp):
        return _BINARY[type(node.op)](_build(node.left, source, scope),
                                      _build(node.right, source, scope))
    if isinstance(node, ast.UnaryOp):
        operand = _build(node.operand, source, scope)
        return -operand if isinstance(node.op, ast.USub) else operand
    if isinstance(node, ast.Call):
        return FUNCTIONS[node.func.id](*[_build(a, source, scope) for a in node.args])
    raise ValueError(_("{kind} is not allowed in an expression")  # checked before
                     .format(kind=type(node).__name__))


def parse_expression(text: Any, names: dict, allow: str):
    """Check `text` against the whitelist, then parse it with sympy.

    Parameters
    ----------
    text : str
        The expression; ``^`` is a power, as ``**``.
    names : dict
        Declared names to sympy objects.
    allow : str
        What may be used, for the error message.

    Returns
    -------
    sympy.Expr

    Raises
    ------
    ValueError
        The text is not a string, is empty, too long or too large, not valid
        syntax, has a character outside the grammar (``#``, a line break...),
        an exponent above `MAX_EXPONENT` or a number above `MAX_NUMBER`, or
        uses anything outside the whitelist.
    """
    if isinstance(text, (int, float)) and not isinstance(text, bool):
        text = repr(text)
    if not isinstance(text, str):
        raise ValueError(_("expected an expression in quotes, got {type}")
                         .format(type=type(text).__name__))
    if len(text) > MAX_EXPRESSION:
        raise ValueError(_("expression too long ({n} characters, at most {limit})")
                         .format(n=len(text), limit=MAX_EXPRESSION))
    if not text.strip(" \t\r\n"):
        raise ValueError(_("empty expression"))
    for i, ch in enumerate(text):
        if not (" " <= ch <= "~") or ch in _FOREIGN:
            raise ValueError(_character_error(ch, i + 1))
    source = text.strip().replace("^", "**")
    try:
        tree = ast.parse(source, mode="eval")
    except SyntaxError as exc:
        if exc.offset:
            raise ValueError(_("invalid syntax at column {column} in {text!r}")
                             .format(column=exc.offset, text=text.strip())) from None
        raise ValueError(_("invalid syntax in {text!r}").format(text=text.strip())) from None
    except (ValueError, RecursionError, MemoryError):
        raise ValueError(_("cannot read {text!r}").format(text=text.strip()[:40])) from None
    size = sum(1 for _node in ast.walk(tree))
    if size > MAX_NODES:
        raise ValueError(_("expression too large ({n} parts, at most {limit})")
                         .format(n=size, limit=MAX_NODES))
    _check_tree(tree, names, allow)
    _check_numbers(tree)
    # Only numbers, operators, declared names and whitelisted calls are left: the sympy
    # expression is built from the checked tree (the same objects sympy's parser makes).
    try:
        expr = _build(tree.body, source, {**CONSTANTS, **names})
    except (TypeError, ValueError, ZeroDivisionError, OverflowError, RecursionError) as exc:
        raise ValueError(_("cannot read {text!r} ({error})")
                         .format(text=text.strip(), error=one_line(str(exc))[:80])) from None
    if not isinstance(expr, sp.Expr):
        raise ValueError(_("{text!r} is not a scalar expression").format(text=text.strip()))
    if expr.has(sp.zoo, sp.nan, sp.oo, -sp.oo) or expr.has(sp.I):
        raise ValueError(_("{text!r} is not a finite real expression").format(text=text.strip()))
    return expr


def _character_error(ch: str, column: int) -> str:
    """The message for a character outside an expression's grammar at `column`."""
    if ch == "#":
        return _("character {char} at column {column} is not allowed (no comments)") \
            .format(char=repr(ch), column=column)
    if " " < ch <= "~":
        return _("character {char} at column {column} is not allowed") \
            .format(char=repr(ch), column=column)
    return _("character U+{code:04X} at column {column} is not allowed (one line of ASCII "
             "text)").format(code=ord(ch), column=column)
