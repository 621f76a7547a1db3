"""Safe input expressions typed on the command line.

An input expression is *data*, not code.  Students type things like::

    dynalab run scara --u "0.02*sin(2*pi*t)"
    dynalab run scara --u "3, 2*t, 0, 30*exp(-t)"
    dynalab run pendulum --u "-2*th - 0.5*dth"

and this module turns that text into a fast function of ``t`` and of the
model states.  The text is parsed with :mod:`ast`, every node of the tree is
checked against a short whitelist, and the checked tree is compiled into a
plain Python function whose only global names are the whitelisted math
functions (no builtins).  Nothing of the text is ever passed to :func:`eval`.

Allowed:

* numbers (``2``, ``0.5``, ``1e-3``), the variables given by the caller
  (``t`` and the state names), the constants ``pi`` and ``e``;
* ``+ - * / **``, ``^`` as a synonym of ``**`` (MATLAB users), unary ``-``
  and ``+``, parentheses; MATLAB's ``.*``, ``./``, ``.^`` and ``~=`` are
  read as ``*``, ``/``, ``^`` and ``!=``;
* comparisons ``< <= > >= == !=``, which give 1.0 or 0.0 (``t > 1`` is a
  step at t = 1), chained comparisons such as ``1 < t < 2``;
* the functions listed in :data:`FUNCTIONS`.

Powers follow Python, so ``a^b^c`` means ``a^(b^c)`` and ``-2^2`` is -4.
The text is one line of printable ASCII: comments (``#``), ``;``, line breaks,
control characters and anything else outside the grammar are refused with
the character and its column (Python's parser would silently drop a ``#``
comment, so ``1 # 2*t`` would run as ``1``).
Arithmetic is done with floats: overflow gives ``inf``, invalid operations
(``sqrt(-1)``, ``0/0``) give ``nan``, like numpy, never an exception.
"""

from __future__ import annotations

import ast
import keyword
import math

import numpy as np

from . import mathfunctions
from .expression_text import MAX_LENGTH, fail, parse
from .i18n import _, ngettext

__all__ = ["Expression", "compile_expression", "compile_input", "FUNCTIONS",
           "CONSTANTS", "MAX_LENGTH"]

#: Deepest accepted nesting of the expression tree.
MAX_DEPTH = 200

_INTERNAL = "__dl_"  # prefix of the generated names; the user can never type it

#: Named constants.
CONSTANTS = {"pi": math.pi, "e": math.e}


# ---------------------------------------------------------------------------
# Functions (the "input" ones of `dynalab.mathfunctions`).  Each one exists
# twice: a fast version working on Python floats, and a numpy version used only
# when the fast one raised (domain error, overflow, division by zero), which
# gives numpy's inf/nan instead.
# ---------------------------------------------------------------------------

def _fast_floor(x):
    return float(math.floor(x))


def _fast_ceil(x):
    return float(math.ceil(x))


# math.floor and math.ceil return ints; an expression's value is a float
_FAST = {**mathfunctions.python_namespace("input"), "floor": _fast_floor, "ceil": _fast_ceil}

_SLOW = mathfunctions.numpy_namespace("input")

#: Allowed functions and their number of arguments ``(min, max)``;
#: ``max`` is None for any number.
FUNCTIONS = {name: mathfunctions.get(name).arity for name in mathfunctions.names("input")}

_FAST_NS = {"__builtins__": {}, _INTERNAL + "pow": math.pow, _INTERNAL + "bool": float,
            **{_INTERNAL + "f_" + k: v for k, v in _FAST.items()}}
_SLOW_NS = {"__builtins__": {}, _INTERNAL + "pow": np.power,
            _INTERNAL + "bool": np.float64,
            **{_INTERNAL + "f_" + k: v for k, v in _SLOW.items()}}

_REFUSED_BINOPS = {ast.Mod: "%", ast.FloorDiv: "//", ast.MatMult: "@",
                   ast.BitAnd: "&", ast.BitOr: "|", ast.BitXor: "^",
                   ast.LShift: "<<", ast.RShift: ">>"}
_HINTS = {"%": "mod(x, y)", "//": "floor(x/y)"}  # what to write instead (code)
_COMPARES = (ast.Lt, ast.LtE, ast.Gt, ast.GtE, ast.Eq, ast.NotEq)

def _comprehensions():
    return _("comprehensions are not allowed")


def _strings():
    return _("strings are not allowed")


#: The message of each refused construct, made when it is raised (in the user's language).
_CONSTRUCTS = {
    ast.Subscript: lambda: _("indexing [...] is not allowed"),
    ast.Slice: lambda: _("slices are not allowed"),
    ast.Lambda: lambda: _("lambda is not allowed"),
    ast.ListComp: _comprehensions, ast.SetComp: _comprehensions,
    ast.DictComp: _comprehensions, ast.GeneratorExp: _comprehensions,
    ast.List: lambda: _("lists [...] are not allowed"),
    ast.Tuple: lambda: _("tuples are not allowed"),
    ast.Set: lambda: _("sets are not allowed"),
    ast.Dict: lambda: _("dictionaries are not allowed"),
    ast.IfExp: lambda: _("'if ... else' is not allowed"),
    ast.BoolOp: lambda: _("'and' / 'or' are not allowed"),
    ast.NamedExpr: lambda: _("':=' is not allowed"),
    ast.JoinedStr: _strings, ast.FormattedValue: _strings,
    ast.Starred: lambda: _("starred arguments are not allowed"),
    ast.Await: lambda: _("'await' is not allowed"),
}


class _Builder:
    """Check a parsed tree and build the tree that gets compiled.

    Parameters
    ----------
    variables : sequence of str
        Names the expression may use.
    slow : bool
        Build the numpy fallback (constants as ``numpy.float64``).
    """

    def __init__(self, variables, slow=False):
        self.variables = tuple(variables)
        self.slow = slow
        self.used = set()
        self.constants = {}

    # -- helpers -------------------------------------------------------------
    def _allowed(self):
        return _("allowed: {names}, functions {functions}").format(
            names=", ".join(self.variables + tuple(CONSTANTS)), functions=", ".join(FUNCTIONS))

    def _number(self, value):
        if not self.slow:
            return ast.Constant(float(value))
        name = f"{_INTERNAL}c{len(self.constants)}"
        self.constants[name] = np.float64(value)
        return ast.Name(name, ast.Load())

    @staticmethod
    def _internal(name):
        return ast.Name(_INTERNAL + name, ast.Load())

    # -- walk ----------------------------------------------------------------
    def build(self, node, depth=0):
        if depth > MAX_DEPTH:
            fail(_("expression is too deeply nested"))
        depth += 1
        if isinstance(node, ast.Constant):
            value = node.value
            if isinstance(value, bool) or value is None or value is Ellipsis:
                fail(_("'{value}' is not allowed, use a number").format(value=value))
            if isinstance(value, complex):
                fail(_("complex numbers are not allowed"))
            if isinstance(value, (str, bytes)):
                fail(_("strings are not allowed ({value!r})").format(value=value))
            if not isinstance(value, (int, float)):
                fail(_("{value!r} is not allowed").format(value=value))
            try:
                value = float(value)
            except OverflowError:
                fail(_("number is too large"))
            return self._number(value)

        if isinstance(node, ast.Name):
            name = node.id
            if name in self.variables:
                self.used.add(name)
                return ast.Name(name, ast.Load())
            if name in CONSTANTS:
                return self._number(CONSTANTS[name])
            if name in FUNCTIONS:
                fail(_("'{name}' is a function, call it as {name}(...)").format(name=name))
            fail(_("name '{name}' is not allowed ({allowed})")
                 .format(name=name, allowed=self._allowed()))

        if isinstance(node, ast.BinOp):
            op = type(node.op)
            if op in _REFUSED_BINOPS:
                symbol = _REFUSED_BINOPS[op]
                if symbol in _HINTS:
                    fail(_("operator '{symbol}' is not allowed (use {hint})")
                         .format(symbol=symbol, hint=_HINTS[symbol]))
                fail(_("operator '{symbol}' is not allowed").format(symbol=symbol))
            left = self.build(node.left, depth)
            right = self.build(node.right, depth)
            if op is ast.Pow:
                # math.pow never makes complex numbers nor huge integers
                return ast.Call(self._internal("pow"), [left, right], [])
            return ast.BinOp(left, node.op, right)

        if isinstance(node, ast.UnaryOp):
            if isinstance(node.op, ast.USub):
                return ast.UnaryOp(ast.USub(), self.build(node.operand, depth))
            if isinstance(node.op, ast.UAdd):
                return ast.UnaryOp(ast.UAdd(), self.build(node.operand, depth))
            symbol = "not" if isinstance(node.op, ast.Not) else "~"
            fail(_("operator '{symbol}' is not allowed").format(symbol=symbol))

        if isinstance(node, ast.Compare):
            for op in node.ops:
                if not isinstance(op, _COMPARES):
                    word = {ast.Is: "is", ast.IsNot: "is not", ast.In: "in",
                            ast.NotIn: "not in"}.get(type(op), type(op).__name__)
                    fail(_("operator '{symbol}' is not allowed").format(symbol=word))
            compare = ast.Compare(self.build(node.left, depth), list(node.ops),
                                  [self.build(c, depth) for c in node.comparators])
            return ast.Call(self._internal("bool"), [compare], [])

        if isinstance(node, ast.Call):
            return self._call(node, depth)

        if isinstance(node, ast.Attribute):
            fail(_("attribute access '.{attr}' is not allowed").format(attr=node.attr))
        message = _CONSTRUCTS.get(type(node))
        if message is not None:
            fail(message())
        fail(_("'{construct}' is not allowed").format(construct=type(node).__name__))

    def _call(self, node, depth):
        func = node.func
        if isinstance(func, ast.Attribute):
            fail(_("attribute access '.{attr}' is not allowed").format(attr=func.attr))
        if not isinstance(func, ast.Name):
            fail(_("only named functions can be called, e.g. sin(t)"))
        name = func.id
        if name in self.variables or name in CONSTANTS:
            fail(_("'{name}' is not a function").format(name=name))
        if name not in FUNCTIONS:
            fail(_("name '{name}' is not allowed ({allowed})")
                 .format(name=name, allowed=self._allowed()))
        if node.keywords:
            key = node.keywords[0].arg
            if key:
                fail(_("keyword arguments are not allowed ({name}(..., {key}=...))")
                     .format(name=name, key=key))
            fail(_("'**' arguments are not allowed in {name}()").format(name=name))
        if any(isinstance(a, ast.Starred) for a in node.args):
            fail(_("starred arguments are not allowed in {name}()").format(name=name))
        low, high = FUNCTIONS[name]
        count = len(node.args)
        if count < low or (high is not None and count > high):
            if high is None:
                fail(ngettext("{name}() takes at least {low} argument, got {count}",
                              "{name}() takes at least {low} arguments, got {count}", low)
                     .format(name=name, low=low, count=count))
            fail(ngettext("{name}() takes {low} argument, got {count}",
                          "{name}() takes {low} arguments, got {count}", low)
                 .format(name=name, low=low, count=count))
        args = [self.build(a, depth) for a in node.args]
        return ast.Call(self._internal("f_" + name), args, [])


def _check_variables(variables):
    variables = tuple(variables)
    for name in variables:
        if (not isinstance(name, str) or not name.isidentifier() or keyword.iskeyword(name)
                or name.startswith(_INTERNAL)):
            raise ValueError(_("input expression: invalid variable name {name!r}")
                             .format(name=name))
    if len(set(variables)) != len(variables):
        raise ValueError(_("input expression: duplicate variable names in {variables}")
                         .format(variables=variables))
    return variables


def _lambda(body, positional=(), keyword_only=(), required=()):
    """Make ``lambda <positional>, *, <keyword_only>: body`` as an AST."""
    args = ast.arguments(
        posonlyargs=[], args=[ast.arg(arg=a) for a in positional], vararg=None,
        kwonlyargs=[ast.arg(arg=a) for a in keyword_only],
        kw_defaults=[None if a in required else ast.Constant(None) for a in keyword_only],
        kwarg=None, defaults=[])
    tree = ast.Expression(ast.Lambda(args, body))
    return ast.fix_missing_locations(tree)


def _make_function(tree, namespace, constants):
    code = compile(tree, "<input expression>", "eval")
    return eval(code, {**namespace, **constants})  # only checked, generated nodes


def _build_pair(nodes, variables, make_body, make_lambda):
    """Build the fast and the numpy functions for checked ``nodes``."""
    functions, used = [], set()
    for slow, namespace in ((False, _FAST_NS), (True, _SLOW_NS)):
        builder = _Builder(variables, slow=slow)
        body = make_body([builder.build(n) for n in nodes])
        try:
            functions.append(_make_function(make_lambda(body, builder.used), namespace,
                                            builder.constants))
        except (RecursionError, MemoryError, SyntaxError, ValueError):
            fail(_("expression is too complex"))
        used = builder.used
    return functions[0], functions[1], used


# ---------------------------------------------------------------------------
# Public API
# ---------------------------------------------------------------------------

class Expression:
    """A checked, compiled input expression.

    Do not build it directly, use :func:`compile_expression`.

    Attributes
    ----------
    text : str
        The text as typed.
    variables : tuple of str
        The variables the expression may use.
    names : tuple of str
        The variables it does use, in the order of ``variables``.

    Examples
    --------
    >>> f = compile_expression("0.5*sin(2*pi*t)")
    >>> round(f(t=0.25), 12)
    0.5
    """

    __slots__ = ("text", "variables", "names", "_fast", "_slow")

    def __init__(self, text, variables, names, fast, slow):
        self.text = text
        self.variables = variables
        self.names = names
        self._fast = fast
        self._slow = slow

    def __call__(self, **values):
        """Evaluate with the variables given by name; return a float."""
        try:
            return float(self._fast(**values))
        except (ArithmeticError, ValueError, TypeError):
            return self._fallback(values)

    evaluate = __call__

    def _fallback(self, values):
        missing = [n for n in self.names if n not in values]
        if missing:
            raise TypeError(_("input expression: missing value for {names}")
                            .format(names=", ".join(missing)))
        unknown = [n for n in values if n not in self.variables]
        if unknown:
            raise TypeError(_("input expression: unknown variable {names} (variables: "
                              "{variables})").format(names=", ".join(unknown),
                                                     variables=", ".join(self.variables)))
        with np.errstate(all="ignore"):
            return float(self._slow(**{k: np.float64(v) for k, v in values.items()}))

    def __repr__(self):
        return f"Expression({self.text!r})"


def compile_expression(text, variables=("t",)):
    """Check and compile one input expression.

    Parameters
    ----------
    text : str
        The expression, e.g. ``"0.02*sin(2*pi*t)"`` or ``"-2*th - 0.5*dth"``.
    variables : sequence of str, optional
        Names the expression may use.  They hide the constants of the same
        name.

    Returns
    -------
    Expression
        Call it with the variables by name: ``expr(t=1.0)`` or
        ``expr.evaluate(t=1.0)``; it returns a float.

    Raises
    ------
    ValueError
        If the text is not a valid expression, or uses anything outside the
        allowed names, functions and operators.
    """
    variables = _check_variables(variables)
    tree = parse(text)
    fast, slow, used = _build_pair(
        [tree.body], variables, lambda bodies: bodies[0],
        lambda body, used: _lambda(body, keyword_only=variables, required=used))
    names = tuple(v for v in variables if v in used)
    return Expression(text, variables, names, fast, slow)


def compile_input(text, input_names, state_names, label="--u"):
    """Compile a comma-separated list of expressions into an input function.

    Parameters
    ----------
    text : str
        One expression per input, separated by commas, e.g.
        ``"3, 2*t, 0, 30*exp(-t)"``.  Commas inside function calls
        (``atan2(t, 1)``) do not separate inputs.  The expressions may use
        ``t`` and the state names.
    input_names : sequence of str or int
        Names of the model inputs (used in messages), or their number.
    state_names : sequence of str
        Names of the states, bound by position from ``x``.
    label : str, optional
        Name of the option in messages, ``"--u"`` by default.

    Returns
    -------
    callable
        ``u(t, x)`` returning a numpy array of shape ``(len(input_names),)``.

    Raises
    ------
    ValueError
        If an expression is invalid or the number of expressions is not the
        number of inputs.
    """
    if isinstance(input_names, int):
        input_names = tuple(f"u{i + 1}" for i in range(input_names))
    input_names = tuple(input_names)
    n_inputs = len(input_names)
    state_names = _check_variables(state_names)
    if "t" in state_names:
        raise ValueError(_("input expression: a state cannot be named 't'"))
    variables = ("t",) + state_names
    tree = parse(text)
    body = tree.body
    nodes = list(body.elts) if isinstance(body, ast.Tuple) else [body]
    if len(nodes) != n_inputs:
        count = len(nodes)
        if n_inputs == 0:
            raise ValueError(ngettext("{label}: this model has no inputs, got {count} value",
                                      "{label}: this model has no inputs, got {count} values",
                                      count).format(label=label, count=count))
        raise ValueError(ngettext("{label} needs {n} value ({names}), got {count}",
                                  "{label} needs {n} values ({names}), got {count}", n_inputs)
                         .format(label=label, n=n_inputs, names=", ".join(input_names),
                                 count=count))
    fast, slow, used = _build_pair(
        nodes, variables, lambda bodies: ast.Tuple(bodies, ast.Load()),
        lambda body, used: _lambda(body, positional=variables))
    n_states = len(state_names)

    if not used:  # constant input: evaluate once
        with np.errstate(all="ignore"):
            value = np.array(slow(*[np.float64(0.0)] * (n_states + 1)), dtype=float)

        def u(t, x=None):
            return value.copy()
    else:
        def u(t, x=()):
            values = x.tolist() if isinstance(x, np.ndarray) else list(x)
            try:
                return np.array(fast(float(t), *values), dtype=float)
            except (ArithmeticError, ValueError, TypeError):
                if len(values) != n_states:
                    raise ValueError(_("{label}: expected {n} state values ({names}), "
                                       "got {got}")
                                     .format(label=label, n=n_states,
                                             names=", ".join(state_names),
                                             got=len(values))) from None
                with np.errstate(all="ignore"):
                    return np.array(slow(np.float64(t), *map(np.float64, values)),
                                    dtype=float)

    u.text = text
    u.names = tuple(v for v in variables if v in used)
    u.__doc__ = f"Input u(t, x) = [{text}]."
    return u
