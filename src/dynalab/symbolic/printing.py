"""Printing sympy expressions as the Python of generated code, and its safety rules.

What every generator of the symbolic package (`codegen`, `codegen_first_order`,
`kernel_form`, `drawing`) shares: the namespace the generated code runs in
(`NAMESPACE`, its math functions from `dynalab.mathfunctions`), the printer (`code`:
floats at full precision, small powers as products), the renaming of every symbol that
cannot be printed under its own name (`rename_unsafe`, `checked_expression`), the
hoisting of parameter-only subexpressions (`Constants`), common subexpressions
(`cse_assignments`), the pieces of the emitted text (`Assignment`, `GeneratedFunction`,
`unpack_line`, `tuple_code`) and the check of the compiled code's names (`check_names`,
`run_generated`).

No text from outside reaches the source unchecked: a symbol is printed by its
name only when the name is a plain ASCII identifier that is no Python keyword
and no name of the generated code (`GENERATED_NAMES`); any other symbol is
renamed ``_n0, _n1, ...`` (the user's names never start with ``_``). Numbers
are printed from floats, the functions are sympy's own (an undefined function
is refused), and the title goes into a comment as printable ASCII only.
"""

from __future__ import annotations

import keyword
import math
import re
from dataclasses import dataclass, field
from typing import Sequence

import numpy as np
import sympy as sp
from sympy.printing.pycode import PythonCodePrinter

from .. import mathfunctions
from ..i18n import _
from ..models.spd import not_spd_error, solve_spd

__all__ = ["NAMESPACE", "FUNCTION_NAMES", "GENERATED_NAMES", "python_comment_text", "code",
           "Constants", "Assignment", "assignment_lines", "GeneratedFunction", "unpack_line",
           "cse_assignments", "tuple_code", "rename_unsafe", "checked_expression",
           "check_names", "run_generated", "rhs_functions", "factory_source",
           "compile_factory"]


def _heaviside(x, h0=0.5):
    return 1.0 if x > 0 else (0.0 if x < 0 else h0)


#: The names the generated code may call (besides its own locals).
NAMESPACE: dict[str, object] = {
    **mathfunctions.python_namespace("code"),
    # what the printer writes for Abs, Max, Min, Heaviside and numbers
    "abs": abs, "min": min, "max": max, "float": float, "Heaviside": _heaviside,
    "_array": np.array, "_ndarray": np.ndarray, "_not_spd": not_spd_error, "_solve_spd": solve_spd,
    "_empty": np.empty,
}

#: Names a user symbol may not take (they would hide a function of the generated code).
FUNCTION_NAMES = frozenset(NAMESPACE) | {"make", "t"}

#: Every name the generated code defines or calls besides the ``_``-prefixed ones; a
#: symbol of one of these names is renamed in the code (``f`` would hide the scalar rhs).
GENERATED_NAMES = FUNCTION_NAMES | {
    "f", "rhs", "scalar_rhs", "mass_matrix", "energy", "potential_energy", "gravity",
    "friction", "input_forces", "coriolis", "kernel", "kernel_constants", "dtype", "outputs"}

#: What a symbol printed by its own name looks like (internal names start with ``_``).
_PRINTABLE_NAME = re.compile(r"_?[A-Za-z][A-Za-z0-9_]*")
_USER_NAME = re.compile(r"[A-Za-z][A-Za-z0-9_]*")


def python_comment_text(text) -> str:
    """`text` for one Python comment line: printable ASCII only, anything else as ``?``."""
    return "".join(ch if " " <= ch <= "~" else "?" for ch in str(text))[:200]


def _code_name(name: str) -> bool:
    """True when a user symbol can be printed under its own name."""
    return (bool(_USER_NAME.fullmatch(name)) and not keyword.iskeyword(name)
            and name not in GENERATED_NAMES)

class _Printer(PythonCodePrinter):
    """Python printer: floats at full precision, small powers as products."""

    def __init__(self):
        super().__init__({"fully_qualified_modules": False, "standard": "python3"})

    def _print_Float(self, expr):
        return repr(float(expr))

    def _print_Rational(self, expr):
        return repr(float(expr.p) / float(expr.q))

    def _print_Half(self, expr):
        return "0.5"

    def _print_Pi(self, expr):
        return repr(math.pi)

    def _print_Exp1(self, expr):
        return repr(math.e)

    def _print_Pow(self, expr, rational=False):
        base, exp = expr.args
        if exp.is_Integer and 2 <= int(exp) <= 4:
            b = self.parenthesize(base, 50)  # precedence of Mul
            return "(" + "*".join([b] * int(exp)) + ")"
        if exp.is_Integer and -4 <= int(exp) <= -1:
            b = self.parenthesize(base, 50)
            return "(1.0/" + ("*".join([b] * -int(exp)) if int(exp) == -1 else
                              "(" + "*".join([b] * -int(exp)) + ")") + ")"
        if exp == sp.S.Half:
            return f"sqrt({self._print(base)})"
        if exp == -sp.S.Half:
            return f"(1.0/sqrt({self._print(base)}))"
        return super()._print_Pow(expr, rational=rational)

    def _print_Symbol(self, expr):
        # `generate` renamed every other symbol: a name reaching here is one token
        if not _PRINTABLE_NAME.fullmatch(expr.name) or keyword.iskeyword(expr.name):
            raise ValueError(_("cannot print the symbol {name!r} as Python code")
                             .format(name=expr.name))
        return expr.name


_PRINTER = _Printer()


def code(expr) -> str:
    """`expr` as one Python expression of the generated code (see `_Printer`)."""
    return _PRINTER.doprint(expr)


# -- hoisting of parameter-only subexpressions --------------------------------------------


class Constants:
    """Parameter-only subexpressions, numbered in order of discovery."""

    def __init__(self, params: Sequence[sp.Symbol]):
        self.params = frozenset(params)
        self.table: dict = {}
        self.lines: list[tuple[sp.Symbol, sp.Expr]] = []

    def symbol(self, expr):
        if expr.is_Atom:
            return expr
        sym = self.table.get(expr)
        if sym is None:
            sym = sp.Symbol(f"_c{len(self.lines)}")
            self.table[expr] = sym
            self.lines.append((sym, expr))
        return sym

    def is_constant(self, expr) -> bool:
        return expr.free_symbols <= self.params

    def hoist(self, expr):
        """`expr` with its maximal parameter-only subexpressions replaced by constants."""
        if expr.is_Atom:
            return expr
        if self.is_constant(expr):
            return self.symbol(expr)
        if expr.is_Add or expr.is_Mul:
            const = [a for a in expr.args if self.is_constant(a)]
            rest = [self.hoist(a) for a in expr.args if not self.is_constant(a)]
            if const:
                rest.insert(0, self.symbol(expr.func(*const)))
            return expr.func(*rest)
        return expr.func(*[self.hoist(a) for a in expr.args])


# -- emitters -----------------------------------------------------------------------------


@dataclass(frozen=True)
class Assignment:
    """``target = value`` in the generated code; `positive` adds the check ``target > 0``
    (a pivot of the mass matrix's factorization: ``raise _not_spd()`` otherwise)."""

    target: str
    value: str
    positive: bool = False

    def lines(self, checked: bool = True) -> list[str]:
        """The assignment's lines, with its check unless `checked` is False."""
        lines = [f"{self.target} = {self.value}"]
        if checked and self.positive:
            lines += [f"if not {self.target} > 0.0:", "    raise _not_spd()"]
        return lines


def assignment_lines(assignments, checked: bool = True) -> list[str]:
    """The lines of every assignment in order (see `Assignment.lines`)."""
    return [line for a in assignments for line in a.lines(checked)]


@dataclass
class GeneratedFunction:
    """Lines of one generated inner function."""

    name: str
    args: str
    doc: str
    lines: list[str] = field(default_factory=list)

    def definition(self) -> list[str]:
        """The ``def`` and its body, not indented (the def at column 0)."""
        return ([f"def {self.name}({self.args}):", f'    """{self.doc}"""']
                + ["    " + line for line in self.lines])

    def text(self) -> str:
        """The function as an inner function of ``make`` (indented once)."""
        return "\n".join("    " + line for line in self.definition())


def unpack_line(names: Sequence[str], source: str) -> str:
    """``a, b = _x.tolist() if _x.__class__ is _ndarray else _x`` (no line for no names)."""
    if not names:
        return ""
    target = ", ".join(names) + ("," if len(names) == 1 else "")
    return f"{target} = {source}.tolist() if {source}.__class__ is _ndarray else {source}"


def cse_assignments(exprs: list, consts: Constants, prefix: str):
    """cse of the hoisted `exprs`: (`Assignment` list of the subexpressions, reduced
    expressions)."""
    hoisted = [consts.hoist(sp.sympify(e)) for e in exprs]
    replacements, reduced = sp.cse(hoisted, symbols=sp.numbered_symbols(prefix), order="canonical")
    return [Assignment(sym.name, code(value)) for sym, value in replacements], reduced


def tuple_code(items: Sequence[str]) -> str:
    """A tuple display of the code `items` (``(a,)`` for one)."""
    return "(" + ", ".join(items) + ("," if len(items) == 1 else "") + ")"


# -- safety of names --------------------------------------------------------------------


def rename_unsafe(groups: dict, t, what: str):
    """The renaming of every symbol the code cannot print under its own name.

    A name is kept when it is an ASCII identifier, no keyword and no name the generated
    code uses (`GENERATED_NAMES`: a parameter ``f`` would be hidden by the scalar rhs
    ``f``); others become ``_n0, _n1, ...``; time is always ``t``. ``groups`` maps a spec
    field to its symbols; ``what`` names them for the message on duplicates.

    Returns
    -------
    rename : dict
        Symbol -> symbol, for `xreplace`.
    changes : dict
        The renamed groups (and ``"t"``), for `dataclasses.replace`.
    known : set
        The symbols an expression may hold.
    """
    symbols = [s for g in groups.values() for s in g]
    if len(set(symbols)) != len(symbols) or t in symbols:
        raise ValueError(_("the {symbols} and time must be different symbols").format(symbols=what))
    rename, k = {}, 0
    for s in symbols:
        if not isinstance(s, sp.Symbol):
            raise TypeError(_("expected sympy symbols in the spec, got {got!r}").format(got=s))
        if not _code_name(s.name):
            rename[s] = sp.Symbol(f"_n{k}")
            k += 1
    if t.name != "t":
        rename[t] = sp.Symbol("t")
    changes: dict = {key: tuple(rename.get(s, s) for s in g) for key, g in groups.items()}
    changes["t"] = rename.get(t, t)
    return rename, changes, set(symbols) | {t}


def checked_expression(key: str, value, known: set, rename: dict):
    """``value`` as a sympy expression of ``known`` symbols only, renamed for printing."""
    value = sp.sympify(value, strict=True)
    stray = value.free_symbols - known
    if stray:
        raise ValueError(_("{key}: symbols that are neither states, inputs, parameters nor "
                           "time: {symbols}").format(key=key,
                                                     symbols=", ".join(sorted(map(str, stray)))))
    undefined = value.atoms(sp.core.function.AppliedUndef)
    if undefined:
        raise ValueError(_("{key}: undefined functions cannot be generated: {functions}")
                         .format(key=key, functions=", ".join(sorted(map(str, undefined)))))
    return value.xreplace(rename) if rename else value


def check_names(code) -> None:
    """Every global name the generated code uses is in `NAMESPACE` (else a printer gap)."""
    allowed = set(NAMESPACE) | {"make", "kernel", "kernel_constants"}
    stack = [code]
    while stack:
        c = stack.pop()
        for const in c.co_consts:
            if hasattr(const, "co_names"):
                stack.append(const)
        # co_names holds globals and attribute names; attributes are only .tolist/.__class__
        unknown = set(c.co_names) - allowed - {"tolist", "__class__", "dtype"}
        if unknown:
            raise ValueError("the generated code needs unsupported functions: "  # i18n: not translated (a printer gap)
                             + ", ".join(sorted(unknown)))


def run_generated(source: str, title: str) -> dict:
    """Compile our own generated `source`, check its global names (`check_names`) and run
    it in a copy of `NAMESPACE`; return that namespace (``make``, ...)."""
    namespace = dict(NAMESPACE)
    compiled = compile(source, f"<dynalab generated: {title}>", "exec")
    check_names(compiled)
    exec(compiled, namespace)  # our own generated text, checked above
    return namespace


# -- the factory's shape, shared by the generators -----------------------------------------


def rhs_functions(states: Sequence[str], inputs: Sequence[str], body: Sequence[str],
                  array_return: str, list_return: str, doc: str) -> list[GeneratedFunction]:
    """``rhs(t, _x, _u)`` (an array) and ``scalar_rhs(_uf, _uc)`` (returning ``f(t, _x)``,
    a list: the scalar form of the fast solver path; ``_uf(t, x)`` is the input, or
    ``_uc`` a constant one), both on the same `body` lines, so the same numbers."""
    rhs = GeneratedFunction("rhs", "t, _x, _u", doc)
    rhs.lines.append(unpack_line(states, "_x"))
    if inputs:
        rhs.lines.append(unpack_line(inputs, "_u"))
    rhs.lines += list(body) + [array_return]
    listed = GeneratedFunction("f", "t, _x", "State derivative as a list (generated).")
    listed.lines.append(unpack_line(states, "_x"))
    if inputs:
        listed.lines += ["if _uf is None:", "    " + unpack_line(inputs, "_uc"), "else:",
                         "    _u = _uf(t, _x)", "    " + unpack_line(inputs, "_u")]
    listed.lines += list(body) + [list_return]
    scalar = GeneratedFunction("scalar_rhs", "_uf, _uc",
                               "The scalar form f(t, x) -> list (generated).")
    scalar.lines = listed.definition() + ["return f"]
    return [rhs, scalar]


def factory_source(title: str, params: Sequence, consts: Constants, prelude: Sequence[str],
                   functions: Sequence[GeneratedFunction]) -> str:
    """The source of ``make(*params)``: the constants, the `prelude` lines, the functions,
    and the dict of the functions it returns. `title` is already comment text."""
    head = [f"# Generated by dynalab.symbolic for {title!s}; do not edit.",
            f"def make({', '.join(s.name for s in params)}):"]
    const_lines = [f"    {sym.name} = {code(value)}" for sym, value in consts.lines]
    pre = ["    " + line for line in prelude]
    names = ", ".join(f'"{g.name}": {g.name}' for g in functions)
    return "\n".join(head + const_lines + pre + [g.text() for g in functions]
                     + [f"    return {{{names}}}", ""])


def compile_factory(source: str, title: str, kernel_texts):
    """``(source, make, kernel)``: `source` with the kernel's text appended, compiled.

    `kernel_texts` is ``(kernel_constants source, kernel source)`` or None; ``kernel`` is
    then ``(kernel, kernel_constants)`` (the kernel carries its own source for the
    inliner of the fast solver path) or None.
    """
    if kernel_texts is not None:
        source += "\n\n" + kernel_texts[0] + "\n\n\n" + kernel_texts[1]
    namespace = run_generated(source, title)
    kernel = None
    if kernel_texts is not None:
        kernel = namespace["kernel"], namespace["kernel_constants"]
        kernel[0].__dynalab_source__ = kernel_texts[1]
    return source, namespace["make"], kernel
