"""Model files: a mechanical or first-order system described as data (TOML), no Python needed.

A model file has one of two forms. The Lagrangian form names the generalized coordinates, the parameters (values and
units), the inputs, and gives the kinetic energy, the potential energy, the
Rayleigh dissipation and the generalized forces as expressions::

    name = "damped_pendulum"
    description = "pendulum with viscous friction and a torque at the pivot"
    kinetic = "m*l^2*dth^2/2"
    potential = "m*g*l*(1 - cos(th))"
    dissipation = "b*dth^2/2"
    x0 = [1.0, 0.0]                 # optional: th, dth

    [coordinates]
    th = { unit = "rad", description = "angle from the downward vertical" }

    [inputs]
    tau = { unit = "N m", default = 0.0 }

    [parameters]
    m = { value = 1.0, unit = "kg", domain = "positive" }
    l = { value = 1.0, unit = "m", domain = "positive" }
    g = { value = 9.81, unit = "m/s^2" }
    b = { value = 0.2, unit = "N m s/rad", domain = "nonnegative" }

    [forces]                         # optional: generalized force on each coordinate
    th = "tau"

The velocity of a coordinate ``th`` is written ``dth`` (the name of its
state). Top-level keys must come before the first ``[table]``, as TOML
wants. A coordinate, input or parameter may also be given in short form:
``th = "rad"`` (its unit), ``m = 1.0`` (a parameter value). The lists
``coordinates = ["x", "y"]`` and ``inputs = ["F"]`` are accepted as well.

The first-order form (circuits, tanks, reactors, epidemics) has a ``[states]``
table instead, each state with its derivative ``d<state>/dt``, and optional
``[outputs]``, named expressions computed after a run (`FirstOrderModel.outputs`);
it is built by `dynalab.symbolic.from_equations`::

    name = "rlc"
    description = "series RLC circuit driven by a voltage"
    x0 = [0.0, 0.0]                  # optional: i, q

    [states]
    i = { unit = "A", derivative = "(v - R*i - q/C)/L", description = "loop current" }
    q = { unit = "C", derivative = "i", description = "capacitor charge" }

    [inputs]
    v = { unit = "V", default = 1.0, description = "source voltage" }

    [parameters]
    R = { value = 10.0, unit = "ohm" }
    L = { value = 0.5, unit = "H" }
    C = { value = 0.01, unit = "F" }

    [outputs]                        # optional; short form: vC = "q/C"
    vC = { unit = "V", expression = "q/C", description = "capacitor voltage" }

Derivatives and outputs may use the states, inputs, parameters and the time
``t``.

Either form may end with a ``[draw]`` table, what the model looks like for
animations (see `dynalab.symbolic.drawing`)::

    [draw]
    points = { pivot = ["0", "0"], bob = ["l*sin(th)", "-l*cos(th)"] }
    links = [["pivot", "bob"]]
    trace = "bob"

Its points are expressions of the states (coordinates and velocities) and the
parameters; the model then has ``geometry(x)``. A file with ``[states]`` and ``kinetic``/``potential``/``[coordinates]``
is refused (one form or the other). A top-level key written after a table
(TOML reads it as a key of that table) is reported as such.

The file is data: each expression is parsed by `ast` and checked against a
whitelist (numbers, ``+ - * / ^ **``, parentheses, the declared names,
``pi``, ``e`` and the functions in `FUNCTIONS`); the sympy expression is then
built from the checked tree node by node (no text is ever evaluated);
anything else (attribute access, ``__import__``, strings, indexing,
lambdas, comments, line breaks...) is refused. Every error names the file,
the line and the key.

Small inputs must not cost much: the file is read up to `MAX_FILE_BYTES`,
at most `MAX_DECLARED` names are declared per table (`MAX_COORDINATES`
coordinates), and an expression is refused before sympy sees it when it is
too long, has too many parts, is nested too deeply, or has a power whose
literal exponent exceeds `MAX_EXPONENT` (``(th + 1)^3000`` would be expanded,
``10^10^10`` computed exactly). Text fields (description, units) are one
line without control characters: they end up in comments of generated code.
"""

from __future__ import annotations

import ast
import math
import os
import re
import unicodedata
from typing import Any

import sympy as sp
from sympy.physics.mechanics import dynamicsymbols

from .. import mathfunctions
from ..models.base import Parameter
from . import drawing
from .arguments import check_name
from .first_order import FirstOrderModel, from_equations
from .lagrangian import LagrangianModel, from_lagrangian

try:  # Python 3.11+
    import tomllib as _toml
except ModuleNotFoundError:  # pragma: no cover - Python 3.10
    import tomli as _toml  # type: ignore[no-redef]

__all__ = ["load_model", "parse_model_text", "parse_expression", "ModelFileError", "FUNCTIONS",
           "CONSTANTS", "MAX_EXPRESSION", "MAX_FILE_BYTES", "MAX_DECLARED", "MAX_COORDINATES",
           "MAX_STATES",
           "MAX_NODES", "MAX_EXPONENT"]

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
#: Largest model file, in bytes (a model file is a page of text).
MAX_FILE_BYTES = 1 << 20
#: Most entries of one table (parameters, inputs).
MAX_DECLARED = 1000
#: Most generalized coordinates (the derivation grows fast with their number).
MAX_COORDINATES = 50
#: Longest text field (description, unit), in characters.
MAX_TEXT = 200

#: Unicode categories refused in text: control and format characters, line and
#: paragraph separators, surrogates (each could end a comment or a line).
_CONTROL_CATEGORIES = frozenset({"Cc", "Cf", "Zl", "Zp", "Cs"})
#: Printable ASCII characters that are no part of an expression.
_FOREIGN = frozenset("#;\\$?`")

_TOP_KEYS = ("name", "description", "coordinates", "states", "parameters", "inputs", "outputs",
             "kinetic", "potential", "dissipation", "forces", "x0", "draw")
#: Keys of a Lagrangian model file only (with [coordinates]).
_LAGRANGIAN_KEYS = ("coordinates", "kinetic", "potential", "dissipation", "forces")
#: Keys of a first-order model file only (with [states]).
_FIRST_ORDER_KEYS = ("states", "outputs")
#: Top-level keys whose value is one line of TOML (not a table), with the type it has:
#: found inside a table they were written after that table's header.
_TOP_VALUE_TYPES = {"name": str, "description": str, "x0": list, "kinetic": str,
                    "potential": str, "dissipation": str, "coordinates": list, "inputs": list}
#: Most states of a first-order model file.
MAX_STATES = 100
_DOMAINS = ("real", "positive", "nonnegative")


class ModelFileError(ValueError):
    """A model file is not valid; the message names the file, line and key."""


def _control_character(text: str):
    """Index of the first control character (see `_CONTROL_CATEGORIES`) of `text`, or None."""
    for i, ch in enumerate(text):
        if unicodedata.category(ch) in _CONTROL_CATEGORIES:
            return i
    return None


def _one_line(text: str) -> str:
    """`text` with every control character written as ``U+XXXX`` (messages stay one line)."""
    if _control_character(text) is None:
        return text
    return "".join(f"U+{ord(ch):04X}" if unicodedata.category(ch) in _CONTROL_CATEGORIES else ch
                   for ch in text)


# -- line numbers --------------------------------------------------------------------------

_HEADER = re.compile(r"^\s*\[\s*([^\[\]]+?)\s*\]\s*(#.*)?$")


def _key_pattern(key: str) -> re.Pattern:
    k = re.escape(key)
    return re.compile(rf"^\s*(?:{k}|\"{k}\"|'{k}')\s*(?:=|\.)")


def _find_line(text: str, table: str | None, key: str | None) -> int | None:
    """Line number (1-based) of ``key`` in ``[table]`` (None: the top level) of `text`."""
    current = None
    first = None
    for number, line in enumerate(text.splitlines(), start=1):
        header = _HEADER.match(line)
        if header:
            current = header.group(1).strip().strip("\"'")
            if key is None and current == table:
                return number
            continue
        if key is None:
            continue
        if _key_pattern(key).match(line):
            if current == table:
                return number
            first = first or number
        elif table is not None and current is None and re.match(
                rf"^\s*{re.escape(table)}\s*=", line) and re.search(rf"\b{re.escape(key)}\b", line):
            return number  # inline table: coordinates = { th = ... }
        elif table is not None and re.match(rf"^\s*{re.escape(table)}\.{re.escape(key)}\s*=", line):
            return number  # dotted key: parameters.m = 1.0
    if key is not None and table is not None:
        return _find_line(text, table, None) or first
    return first


class _Source:
    """The text of a model file and how to point into it."""

    def __init__(self, text: str, path: str):
        self.text = text
        self.path = path

    def error(self, table, key, message) -> ModelFileError:
        line = _find_line(self.text, table, key)
        where = f"{self.path}, line {line}" if line else self.path
        label = ".".join(k for k in (table, key) if k)
        text = f"{where}: {label}: {message}" if label else f"{where}: {message}"
        return ModelFileError(_one_line(text))


# -- expressions -----------------------------------------------------------------------------


def _check_tree(node, names: dict, allow: str, depth: int = 0):
    """Raise ValueError for anything outside the whitelist."""
    if depth > MAX_DEPTH:
        raise ValueError(f"expression is too deeply nested (at most {MAX_DEPTH} levels)")
    depth += 1
    if isinstance(node, ast.Expression):
        return _check_tree(node.body, names, allow, depth)
    if isinstance(node, ast.Constant):
        if isinstance(node.value, bool) or not isinstance(node.value, (int, float)):
            raise ValueError(f"{node.value!r} is not allowed, only numbers")
        return
    if isinstance(node, ast.Name):
        if node.id in names or node.id in CONSTANTS:
            return
        if node.id in FUNCTIONS:
            raise ValueError(f"'{node.id}' is a function, call it as {node.id}(...)")
        raise ValueError(f"unknown name '{node.id}' ({allow})")
    if isinstance(node, ast.BinOp):
        if not isinstance(node.op, (ast.Add, ast.Sub, ast.Mult, ast.Div, ast.Pow)):
            raise ValueError(f"operator {type(node.op).__name__} is not allowed (use + - * / ^)")
        _check_tree(node.left, names, allow, depth)
        _check_tree(node.right, names, allow, depth)
        return
    if isinstance(node, ast.UnaryOp):
        if not isinstance(node.op, (ast.USub, ast.UAdd)):
            raise ValueError(f"operator {type(node.op).__name__} is not allowed")
        _check_tree(node.operand, names, allow, depth)
        return
    if isinstance(node, ast.Call):
        func = node.func
        if isinstance(func, ast.Attribute):
            _check_tree(func.value, names, allow, depth)  # report the innermost problem first
            raise ValueError(f"attribute access '.{func.attr}' is not allowed")
        if not isinstance(func, ast.Name):
            raise ValueError("only the named functions can be called, e.g. sin(th)")
        if func.id not in FUNCTIONS:
            if func.id in names:
                raise ValueError(f"'{func.id}' is not a function")
            raise ValueError(f"unknown function '{func.id}' (functions: {', '.join(FUNCTIONS)})")
        if node.keywords or any(isinstance(a, ast.Starred) for a in node.args):
            raise ValueError(f"{func.id}() takes plain arguments only")
        arity = mathfunctions.get(func.id).arity[0]  # (model functions take a fixed number)
        if len(node.args) != arity:
            raise ValueError(f"{func.id}() takes {arity} argument{'s' if arity > 1 else ''}, "
                             f"got {len(node.args)}")
        for a in node.args:
            _check_tree(a, names, allow, depth)
        return
    if isinstance(node, ast.Attribute):
        _check_tree(node.value, names, allow, depth)
        raise ValueError(f"attribute access '.{node.attr}' is not allowed")
    kind = type(node).__name__
    raise ValueError(f"{kind} is not allowed in an expression")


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
                raise ValueError(f"number too large (at most {MAX_NUMBER:g} in absolute value)")
        elif isinstance(node, ast.BinOp) and isinstance(node.op, ast.Pow):
            exponent = _literal(node.right)
            if exponent is not None and not abs(exponent) <= MAX_EXPONENT:
                raise ValueError(f"exponent {exponent:g} is too large (at most {MAX_EXPONENT} "
                                 "in absolute value)")
            if _power_scale(node) > MAX_EXPONENT:
                raise ValueError("nested powers with exponents multiplying to more than "
                                 f"{MAX_EXPONENT}")
            value = _literal(node)
            if value is not None and not abs(value) <= MAX_NUMBER and not math.isnan(value):
                raise ValueError(f"number too large (at most {MAX_NUMBER:g} in absolute value)")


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
    raise ValueError(f"{type(node).__name__} is not allowed in an expression")  # checked before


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
        raise ValueError(f"expected an expression in quotes, got {type(text).__name__}")
    if len(text) > MAX_EXPRESSION:
        raise ValueError(f"expression too long ({len(text)} characters, at most {MAX_EXPRESSION})")
    if not text.strip(" \t\r\n"):
        raise ValueError("empty expression")
    for i, ch in enumerate(text):
        if not (" " <= ch <= "~") or ch in _FOREIGN:
            what, why = ((repr(ch), " (no comments)" if ch == "#" else "") if " " < ch <= "~"
                         else (f"U+{ord(ch):04X}", " (one line of ASCII text)"))
            raise ValueError(f"character {what} at column {i + 1} is not allowed{why}")
    source = text.strip().replace("^", "**")
    try:
        tree = ast.parse(source, mode="eval")
    except SyntaxError as exc:
        col = f" at column {exc.offset}" if exc.offset else ""
        raise ValueError(f"invalid syntax{col} in {text.strip()!r}") from None
    except (ValueError, RecursionError, MemoryError):
        raise ValueError(f"cannot read {text.strip()[:40]!r}") from None
    size = sum(1 for _ in ast.walk(tree))
    if size > MAX_NODES:
        raise ValueError(f"expression too large ({size} parts, at most {MAX_NODES})")
    _check_tree(tree, names, allow)
    _check_numbers(tree)
    # Only numbers, operators, declared names and whitelisted calls are left: the sympy
    # expression is built from the checked tree (the same objects sympy's parser makes).
    try:
        expr = _build(tree.body, source, {**CONSTANTS, **names})
    except (TypeError, ValueError, ZeroDivisionError, OverflowError, RecursionError) as exc:
        raise ValueError(f"cannot read {text.strip()!r} ({_one_line(str(exc))[:80]})") from None
    if not isinstance(expr, sp.Expr):
        raise ValueError(f"{text.strip()!r} is not a scalar expression")
    if expr.has(sp.zoo, sp.nan, sp.oo, -sp.oo) or expr.has(sp.I):
        raise ValueError(f"{text.strip()!r} is not a finite real expression")
    return expr


# -- the file --------------------------------------------------------------------------------


def _entries(src: _Source, data: dict, table: str, field_names: tuple, short: str | None):
    """Entries of a declaration table as ``[(name, {field: value})]``, in file order."""
    value = data.get(table, {})
    limit = MAX_COORDINATES if table == "coordinates" else MAX_DECLARED
    if isinstance(value, (list, dict)) and len(value) > limit:
        raise src.error(table, None, f"{len(value)} entries, at most {limit} {table}")
    if isinstance(value, list):
        out = []
        for item in value:
            if not isinstance(item, str):
                raise src.error(None, table, f"expected names in quotes, got {item!r}")
            out.append((item, {}))
        return out
    if not isinstance(value, dict):
        raise src.error(None, table, "expected a table [" + table + "] or a list of names")
    out = []
    for name, spec in value.items():
        if isinstance(spec, dict):
            unknown = [k for k in spec if k not in field_names]
            if unknown:
                raise src.error(table, name, f"unknown field {unknown[0]!r} "
                                f"(fields: {', '.join(field_names)})")
            out.append((name, dict(spec)))
        elif short is not None and not isinstance(spec, (dict, list, bool)):
            out.append((name, {short: spec}))
        else:
            raise src.error(table, name, f"expected a table of {', '.join(field_names)}, "
                            f"got {spec!r}")
    return out


def _number(src, table, key, value, what):
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise src.error(table, key, f"{what} must be a number, got {value!r}")
    return float(value)


def _string(src, table, key, value, what):
    """A text field: one line, no control characters (it is written into generated code)."""
    if not isinstance(value, str):
        raise src.error(table, key, f"{what} must be text in quotes, got {value!r}")
    bad = _control_character(value)
    if bad is not None:
        raise src.error(table, key, f"{what} has the control character U+{ord(value[bad]):04X} "
                        f"at position {bad + 1}; write it on one line without control characters")
    if len(value) > MAX_TEXT:
        raise src.error(table, key, f"{what} is too long ({len(value)} characters, "
                        f"at most {MAX_TEXT})")
    return value


def parse_model_text(text: str, path: str = "<model file>", **params: float
                     ) -> LagrangianModel | FirstOrderModel:
    """Build a model from the text of a model file.

    Parameters
    ----------
    text : str
        TOML text (see the module docstring for the format).
    path : str, optional
        File name for the messages; its stem is the default model name.
    **params : float
        Parameter overrides.

    Returns
    -------
    LagrangianModel or FirstOrderModel
        The second for a file with a ``[states]`` table.

    Raises
    ------
    ModelFileError
        (a `ValueError`) with the file, line and key of the problem.
    """
    if not isinstance(text, str):
        raise TypeError(f"text: expected the model file's text as str, got {type(text).__name__}")
    if len(text) > MAX_FILE_BYTES:
        raise ModelFileError(f"{_one_line(path)}: too large ({len(text)} characters, a model "
                             f"file has at most {MAX_FILE_BYTES} bytes)")
    path = _one_line(path)
    src = _Source(text, path)
    try:
        data = _toml.loads(text)
    except _toml.TOMLDecodeError as exc:
        raise ModelFileError(_one_line(f"{path}: not valid TOML: {exc}")) from None
    for key in data:
        if key not in _TOP_KEYS:
            raise src.error(None, key, f"unknown key (keys: {', '.join(_TOP_KEYS)})")
    first_order = "states" in data
    _check_misplaced(src, data, first_order)
    if first_order:
        mixed = [k for k in _LAGRANGIAN_KEYS if k in data]
        if mixed:
            raise _top_error(src, data, mixed[0], "a model file with [states] gives dx/dt of each "
                            "state; kinetic, potential, dissipation, [coordinates] and [forces] "
                            "belong to a Lagrangian model file: write one form or the other")
    else:
        stray = [k for k in _FIRST_ORDER_KEYS if k in data]
        if stray:
            raise _top_error(src, data, stray[0], "[outputs] belong to a first-order model file, one "
                            "with a [states] table of derivatives")

    stem = os.path.splitext(os.path.basename(path))[0]
    name = data.get("name", stem)
    if not isinstance(name, str) or not re.fullmatch(r"[A-Za-z][A-Za-z0-9_\-]*", name):
        raise src.error(None, "name", f"must be letters, digits, '_' or '-', starting with a letter, "
                        f"got {name!r}")
    description = data.get("description", f"model file {os.path.basename(path)}")
    _string(src, None, "description", description, "description")
    if "\n" in description.strip() or not description.strip():
        raise src.error(None, "description", "must be one non-empty line")

    if first_order:
        coords = []
    else:
        coords = _entries(src, data, "coordinates", ("unit", "description"), "unit")
    if not coords and not first_order:
        raise src.error(None, "coordinates", "declare at least one coordinate") if "coordinates" in data \
            else ModelFileError(f"{path}: no [coordinates] or [states] table: declare the "
                                "generalized coordinates (Lagrangian form) or the states with "
                                "their derivatives (first-order form)")
    inputs = _entries(src, data, "inputs", ("unit", "description", "default"), "unit")
    param_entries = _entries(src, data, "parameters", ("value", "unit", "description", "domain"),
                             "value")

    # declared names -> sympy objects
    t = dynamicsymbols._t
    names: dict = {}
    declared: dict = {}

    def declare(table, key, obj, what):
        if not re.fullmatch(r"[A-Za-z][A-Za-z0-9_]*", key):
            raise src.error(table, key, f"{what} names are letters, digits and '_', "
                            "starting with a letter")
        if key in declared:
            raise src.error(table, key, f"the name {key!r} is already used ({declared[key]})")
        if key in FUNCTIONS:
            raise src.error(table, key, f"{key!r} is a function name")
        if key == "t":
            raise src.error(table, key, "'t' is the time; choose another name")
        try:
            check_name(key, what.split()[-1], FirstOrderModel if first_order else LagrangianModel)
        except ValueError as exc:
            raise src.error(table, key, str(exc)) from None
        declared[key] = what
        names[key] = obj

    q = []
    units = []
    for key, spec in coords:
        qi = dynamicsymbols(key)
        declare("coordinates", key, qi, "a coordinate")
        declare("coordinates", "d" + key, qi.diff(t), f"the velocity of {key}")
        q.append(qi)
        units.append(_string(src, "coordinates", key, spec.get("unit", ""), "unit"))
        _string(src, "coordinates", key, spec.get("description", ""), "description")
    state_entries = _state_entries(src, data) if first_order else []
    for key, _ in state_entries:
        declare("states", key, sp.Symbol(key, real=True), "a state")
    u_syms, u_units, u_default = [], [], []
    for key, spec in inputs:
        ui = sp.Symbol(key, real=True)
        declare("inputs", key, ui, "an input")
        u_syms.append(ui)
        u_units.append(_string(src, "inputs", key, spec.get("unit", ""), "unit"))
        _string(src, "inputs", key, spec.get("description", ""), "description")
        u_default.append(_number(src, "inputs", key, spec.get("default", 0.0), "default"))
    pvalues = {}
    for key, spec in param_entries:
        if "value" not in spec:
            raise src.error("parameters", key, "give its value, e.g. { value = 1.0, unit = \"kg\" }")
        domain = spec.get("domain", "real")
        if domain not in _DOMAINS:
            raise src.error("parameters", key, f"domain must be one of {', '.join(_DOMAINS)}")
        sym = sp.Symbol(key, real=True)
        declare("parameters", key, sym, "a parameter")
        value = _number(src, "parameters", key, spec["value"], "value")
        unit = _string(src, "parameters", key, spec.get("unit", ""), "unit")
        text_d = _string(src, "parameters", key, spec.get("description", f"parameter {key}"),
                         "description")
        param = Parameter(key, value, unit, text_d, domain)
        _, problem = param.check(value)
        if problem:
            raise src.error("parameters", key, problem)
        pvalues[sym] = param
    if first_order:
        return _first_order_model(src, data, params, name, description, state_entries, names,
                                  declare, u_syms, u_units, u_default, inputs, pvalues)

    qnames = [str(k) for k, _ in coords]
    base_allow = (f"coordinates: {', '.join(qnames)}; velocities: {', '.join('d' + k for k in qnames)}; "
                  f"parameters: {', '.join(k for k, _ in param_entries) or '(none)'}")
    input_allow = f"; inputs: {', '.join(k for k, _ in inputs) or '(none)'}"
    energy_names = {k: v for k, v in names.items() if declared[k] != "an input"}

    def expr(table, key, value, allow_inputs):
        scope = dict(names) if allow_inputs else energy_names
        allow = base_allow + (input_allow + "; time: t" if allow_inputs else "")
        if allow_inputs and "t" not in declared:
            scope["t"] = t
        try:
            return parse_expression(value, scope, allow)
        except ValueError as exc:
            raise src.error(table, key, str(exc)) from None

    if "kinetic" not in data:
        raise ModelFileError(f"{path}: no kinetic energy: add kinetic = \"...\" (before any [table])")
    T = expr(None, "kinetic", data["kinetic"], False)
    V = expr(None, "potential", data["potential"], False) if "potential" in data else sp.S.Zero
    R = expr(None, "dissipation", data["dissipation"], False) if "dissipation" in data else sp.S.Zero
    forces = [sp.S.Zero] * len(q)
    table = data.get("forces", {})
    if not isinstance(table, dict):
        raise src.error(None, "forces", "expected a table [forces] of coordinate = \"expression\"")
    for key, value in table.items():
        if key not in qnames:
            raise src.error("forces", key, f"not a coordinate ({', '.join(qnames)})")
        forces[qnames.index(key)] = expr("forces", key, value, True)

    x0 = data.get("x0")
    if x0 is not None:
        if not isinstance(x0, list) or len(x0) != 2 * len(q):
            states = [*qnames, *("d" + k for k in qnames)]
            raise src.error(None, "x0", f"expected {2 * len(q)} numbers ({', '.join(states)})")
        x0 = [_number(src, None, "x0", v, "x0") for v in x0]

    draw = _read_draw(src, data, energy_names, base_allow)
    try:
        model = from_lagrangian(
            T - V, q, params=pvalues, inputs=u_syms, forces=forces, dissipation=R, name=name,
            description=description, coordinate_units=units, input_units=u_units, x0=x0,
            u0=u_default or None, draw=draw)
    except drawing.DrawError as exc:
        raise _draw_error(src, exc) from None
    except ValueError as exc:
        raise src.error(None, "kinetic", str(exc)) from None
    if params:
        try:
            model = type(model)(**params)
        except ValueError as exc:
            raise ModelFileError(f"{path}: {exc}") from None
    return model


def _top_error(src: _Source, data: dict, key: str, message: str) -> ModelFileError:
    """An error at a top-level key, or at its ``[table]`` header line when it is a table."""
    return src.error(key, None, message) if isinstance(data.get(key), dict) \
        else src.error(None, key, message)


def _check_misplaced(src: _Source, data: dict, first_order: bool) -> None:
    """A top-level key written after a ``[table]`` line is, for TOML, a key of that table:
    say so instead of "not a coordinate" (``[forces]`` then ``x0 = [...]``)."""
    own = _FIRST_ORDER_KEYS if first_order else _LAGRANGIAN_KEYS
    expected = {k: v for k, v in _TOP_VALUE_TYPES.items()
                if k in own or k not in _LAGRANGIAN_KEYS + _FIRST_ORDER_KEYS}
    first = next((m.group(1).strip().strip("\"'") for m in map(_HEADER.match, src.text.splitlines())
                  if m), None)
    for table, value in data.items():
        if not isinstance(value, dict):
            continue
        for key, item in value.items():
            if key in expected and isinstance(item, expected[key]):
                where = f"[{first}]" if first else "the first [table]"
                raise src.error(table, key, f"{key!r} is a top-level key: move it above {where}"
                                f" (TOML reads a key written after a [table] line as part of "
                                f"that table)")


def _read_draw(src: _Source, data: dict, scope: dict, allow: str):
    """The ``[draw]`` table checked and parsed (`dynalab.symbolic.drawing.read_draw`), or None.

    Its coordinates may use `scope` (the states, or coordinates and velocities, and the
    parameters: no inputs, no time), through `parse_expression` like every expression.
    """
    if "draw" not in data:
        return None
    if not isinstance(data["draw"], dict):
        raise src.error(None, "draw", 'expected a table [draw] with points = { name = '
                        '["x", "y"], ... }')
    try:
        return drawing.read_draw(data["draw"], drawing.expression_parser(scope, allow))
    except drawing.DrawError as exc:
        raise _draw_error(src, exc) from None


def _draw_error(src: _Source, exc) -> ModelFileError:
    """A `DrawError` as one line naming the file, the line and ``draw.<key>``."""
    parts = exc.key.split(".")
    line = None
    if parts[0] == "points" and len(parts) > 1 and _find_line(src.text, "draw.points", None):
        line = _find_line(src.text, "draw.points", parts[1])  # a [draw.points] table
    line = line or _find_line(src.text, "draw", parts[0]) or _find_line(src.text, "draw", None)
    where = f"{src.path}, line {line}" if line else src.path
    return ModelFileError(_one_line(f"{where}: draw.{exc.key}: {exc.detail}"))


def _state_entries(src: _Source, data: dict):
    """The ``[states]`` table as ``[(name, {unit, derivative, description})]``."""
    value = data["states"]
    if not isinstance(value, dict):
        raise src.error(None, "states", 'expected a table [states] of name = { derivative = '
                        '"...", unit = "..." }')
    if len(value) > MAX_STATES:
        raise src.error("states", None, f"{len(value)} entries, at most {MAX_STATES} states")
    if not value:
        raise src.error("states", None, "declare at least one state with its derivative")
    fields = ("derivative", "unit", "description")
    for key, spec in value.items():
        if not isinstance(spec, dict):
            raise src.error("states", key, f'expected {{ derivative = "...", unit = "..." }}, '
                            f"got {spec!r}")
        unknown = [k for k in spec if k not in fields]
        if unknown:
            raise src.error("states", key, f"unknown field {unknown[0]!r} (fields: "
                            f"{', '.join(fields)})")
        if "derivative" not in spec:
            raise src.error("states", key, f'give its derivative d{key}/dt, e.g. '
                            f'{{ derivative = "-a*{key}", unit = "..." }}')
    return list(value.items())


def _first_order_model(src, data, params, name, description, state_entries, names, declare,
                       u_syms, u_units, u_default, inputs, pvalues):
    """The model of a file with ``[states]``, built by `from_equations`."""
    snames = [k for k, _ in state_entries]
    outputs = _entries(src, data, "outputs", ("expression", "unit", "description"), "expression")
    for key, _ in outputs:
        declare("outputs", key, sp.Symbol(key, real=True), "an output")
    scope = {k: v for k, v in names.items() if k not in dict(outputs)}
    if "t" not in scope:
        scope["t"] = sp.Symbol("t", real=True)
    allow = (f"states: {', '.join(snames)}; inputs: {', '.join(k for k, _ in inputs) or '(none)'};"
             f" parameters: {', '.join(p.name for p in pvalues.values()) or '(none)'}; time: t")

    def expr(table, key, value):
        try:
            return parse_expression(value, scope, allow)
        except ValueError as exc:
            raise src.error(table, key, str(exc)) from None

    units, texts, derivatives = [], [], {}
    for key, spec in state_entries:
        units.append(_string(src, "states", key, spec.get("unit", ""), "unit"))
        texts.append(_string(src, "states", key, spec.get("description", ""), "description"))
        derivatives[names[key]] = expr("states", key, spec["derivative"])
    out = {}
    for key, spec in outputs:
        if "expression" not in spec:
            raise src.error("outputs", key, 'give its expression, e.g. { expression = "q/C", '
                            'unit = "V" }')
        unit = _string(src, "outputs", key, spec.get("unit", ""), "unit")
        text = _string(src, "outputs", key, spec.get("description", ""), "description")
        out[key] = (expr("outputs", key, spec["expression"]), unit, text)
    x0 = data.get("x0")
    if x0 is not None:
        if not isinstance(x0, list) or len(x0) != len(snames):
            raise src.error(None, "x0", f"expected {len(snames)} numbers ({', '.join(snames)})")
        x0 = [_number(src, None, "x0", v, "x0") for v in x0]
    input_texts = [_string(src, "inputs", k, spec.get("description", ""), "description")
                   for k, spec in inputs]
    draw_scope = {k: names[k] for k in snames}
    draw_scope.update({p.name: sym for sym, p in pvalues.items()})
    draw = _read_draw(src, data, draw_scope, f"states: {', '.join(snames)}; parameters: "
                      f"{', '.join(p.name for p in pvalues.values()) or '(none)'}")
    try:
        model = from_equations(
            derivatives, params=pvalues, inputs=u_syms, outputs=out, name=name,
            description=description, state_units=units, input_units=u_units, x0=x0,
            u0=u_default or None, state_descriptions=texts, input_descriptions=input_texts,
            draw=draw)
    except drawing.DrawError as exc:
        raise _draw_error(src, exc) from None
    except ValueError as exc:
        raise src.error("states", None, str(exc)) from None
    if params:
        try:
            model = type(model)(**params)
        except ValueError as exc:
            raise ModelFileError(f"{src.path}: {exc}") from None
    return model


_CACHE: dict = {}


def read_model_text(path) -> str:
    """The text of a model file, read with a size cap and decoded as UTF-8.

    At most ``MAX_FILE_BYTES + 1`` bytes are read, so an endless or huge file
    (``/dev/zero``) is refused at once instead of filling the memory.

    Raises
    ------
    ModelFileError
        The file is larger than `MAX_FILE_BYTES` or not UTF-8 text (the
        message names the file).
    OSError
        The file cannot be read.
    """
    path = os.fspath(path)
    shown = _one_line(path)
    with open(path, "rb") as handle:
        data = handle.read(MAX_FILE_BYTES + 1)
    if len(data) > MAX_FILE_BYTES:
        raise ModelFileError(f"{shown}: too large (more than {MAX_FILE_BYTES} bytes; a model "
                             "file is a page of text)")
    try:
        return data.decode("utf-8-sig")  # a byte-order mark (Windows editors) is dropped
    except UnicodeDecodeError as exc:
        raise ModelFileError(f"{shown}: not UTF-8 text (byte {exc.start + 1} is "
                             f"0x{data[exc.start]:02x}); save the model file as UTF-8") from None


def load_model(path, **params: float) -> LagrangianModel | FirstOrderModel:
    """Read a model file and return its model.

    The derivation is done once per file content (later calls with the same
    text only apply the parameter overrides).

    Parameters
    ----------
    path : str or os.PathLike
        The ``.toml`` file.
    **params : float
        Parameter overrides (``--set m=2`` on the command line).

    Returns
    -------
    LagrangianModel or FirstOrderModel
        The second for a file with a ``[states]`` table.

    Raises
    ------
    ModelFileError
        (a `ValueError`) naming the line and key of the problem.
    OSError
        The file cannot be read.
    TypeError
        An unknown parameter override.

    Examples
    --------
    >>> from dynalab.models import get_model
    >>> model = get_model("examples/models/damped_pendulum.toml")  # doctest: +SKIP
    """
    path = os.fspath(path)
    text = read_model_text(path)
    key = (os.path.abspath(path), text)
    cls = _CACHE.get(key)
    if cls is None:
        cls = type(parse_model_text(text, path))
        if len(_CACHE) > 32:
            _CACHE.clear()
        _CACHE[key] = cls
    try:
        return cls(**params)
    except ValueError as exc:
        raise ModelFileError(f"{path}: {exc}") from None
