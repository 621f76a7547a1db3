"""Plain Python source for the numeric functions of a derived model.

`generate` turns the symbolic mass matrix ``M(q)``, forcing ``F(q, dq, u)``
and energies of a Lagrangian model into the source text of one factory
function::

    def make(m1, m2, ...):          # the parameter values, in parameter order
        _c0 = ...                   # parameter-only subexpressions, once per model
        def rhs(t, x, u):
            q1, q2, dq1, dq2 = ...  # Python floats
            _s0 = cos(q2)           # common subexpressions (sympy.cse)
            ...
            # M ddq = F by an LDL^T factorization unrolled for this M,
            # structural zeros skipped, constant entries factored once
            return _array((dq1, dq2, _a0, _a1))
        def mass_matrix(q): ...
        ...
        return {"rhs": rhs, "mass_matrix": mass_matrix, ...}

which is compiled once (`compile` of this generated text, never of user
text) and called once per parameter set. Each expression is first brought
into the form ``sum_k c_k(params) * m_k(q, dq, u)`` (trigonometric products
expanded, ``sin^2`` reduced to ``1 - cos^2``), so that the parameter
coefficients ``c_k`` become constants computed when the model is made, and
the state-dependent parts are shared by `sympy.cse`. The text depends only
on the symbolic model, never on the parameter values, and is the same from
one run to the next.

No text from outside reaches the source unchecked: a symbol is printed by its
name only when the name is a plain ASCII identifier that is no Python keyword
and no name of the generated code (`GENERATED_NAMES`); any other symbol is
renamed ``_n0, _n1, ...`` (the user's names never start with ``_``). Numbers
are printed from floats, the functions are sympy's own (an undefined function
is refused), and the title goes into a comment as printable ASCII only.
"""

from __future__ import annotations

import ast
import keyword
import math
import re
from dataclasses import dataclass, field
from typing import Callable, Sequence

import numpy as np
import sympy as sp
from sympy.printing.pycode import PythonCodePrinter

from .. import mathfunctions
from ..models.base import _not_spd, _solve_spd

__all__ = ["generate", "generate_first_order", "FirstOrderSpec", "reduce_expression",
           "FUNCTION_NAMES", "MAX_UNROLLED"]

#: Largest number of coordinates whose solve is unrolled; above it the
#: generated code calls a Cholesky solve on an array.
MAX_UNROLLED = 8


#: Expressions with more operations than this are not expanded by `reduce_expression`.
MAX_SIMPLIFY_OPS = 4000


def _heaviside(x, h0=0.5):
    return 1.0 if x > 0 else (0.0 if x < 0 else h0)


#: The names the generated code may call (besides its own locals).
NAMESPACE: dict[str, object] = {
    **mathfunctions.python_namespace("code"),
    # what the printer writes for Abs, Max, Min, Heaviside and numbers
    "abs": abs, "min": min, "max": max, "float": float, "Heaviside": _heaviside,
    "_array": np.array, "_ndarray": np.ndarray, "_not_spd": _not_spd, "_solve_spd": _solve_spd,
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
            raise ValueError(f"cannot print the symbol {expr.name!r} as Python code")
        return expr.name


_PRINTER = _Printer()


def _code(expr) -> str:
    return _PRINTER.doprint(expr)


# -- simplification ----------------------------------------------------------------------


def _reduce_pythagoras(expr):
    """Replace ``sin(a)**k`` (k >= 2) by ``(1 - cos(a)**2)**(k//2) * sin(a)**(k%2)``."""

    def is_sin_power(p):
        return (p.is_Pow and isinstance(p.base, sp.sin) and p.exp.is_Integer and int(p.exp) >= 2)

    def rewrite(p):
        k = int(p.exp)
        a = p.base.args[0]
        return (1 - sp.cos(a) ** 2) ** (k // 2) * sp.sin(a) ** (k % 2)

    return expr.replace(is_sin_power, rewrite)


def _split(term, constants: frozenset):
    """``(coefficient, monomial)`` of a product: parameter-only factors and the others."""
    coeff, mono = [], []
    for factor in sp.Mul.make_args(term):
        (coeff if factor.free_symbols <= constants else mono).append(factor)
    return sp.Mul(*coeff), sp.Mul(*mono)


def _collect(expr, constants: frozenset):
    """``sum_k c_k * m_k``: terms grouped by their state-dependent monomial ``m_k``."""
    groups: dict = {}
    for term in sp.Add.make_args(expr):
        coeff, mono = _split(term, constants)
        groups[mono] = groups.get(mono, 0) + coeff
    return sp.Add(*[sp.factor_terms(c) * m for m, c in groups.items() if c != 0])


#: Expressions whose expansion would have more terms than this are not expanded.
MAX_EXPANDED_TERMS = 2000
#: Sums raised to a larger integer power are not expanded.
MAX_EXPANDED_POWER = 24


def _expanded_terms(expr, cap: float = 1e12) -> float:
    """An upper bound of the number of terms of ``expand(expr)`` (cheap, no expansion).

    ``(a + b)^3000`` has 3001 terms with huge coefficients and ``(a + b + c + d)^100``
    176851: `sympy.expand` would take minutes for a text of a dozen characters.
    """
    if expr.is_Atom:
        return 1.0
    if expr.is_Add:
        return min(cap, sum(_expanded_terms(a, cap) for a in expr.args))
    if expr.is_Mul:
        out = 1.0
        for a in expr.args:
            out = min(cap, out * _expanded_terms(a, cap))
        return out
    if expr.is_Pow:
        base = _expanded_terms(expr.base, cap)
        if expr.exp.is_Integer and base > 1:
            if abs(expr.exp) > MAX_EXPANDED_POWER:
                return cap  # its coefficients alone would be huge numbers
            n = abs(int(expr.exp))
            k = min(base, 10**6)
            # multinomial terms: C(n + k - 1, k - 1), bounded without big numbers
            return min(cap, math.exp(math.lgamma(n + k) - math.lgamma(k) - math.lgamma(n + 1)))
        return min(cap, base + _expanded_terms(expr.exp, cap))
    return min(cap, sum(_expanded_terms(a, cap) for a in expr.args) or 1.0)


def reduce_expression(expr, constants: Sequence[sp.Symbol], simplify: bool = True):
    """A fast-to-evaluate form of `expr`, equal to it as a function.

    The trigonometric functions of sums are expanded, products expanded,
    ``sin^2 a`` replaced by ``1 - cos^2 a`` and the terms grouped by their
    state-dependent part; the result is kept only when it has fewer
    operations than `expr` (`sympy.count_ops`).

    Parameters
    ----------
    expr : sympy.Expr
    constants : sequence of sympy.Symbol
        The parameter symbols (everything else is a state, input or time).
    simplify : bool, optional
        False returns `expr` unchanged (only its terms grouped).

    Returns
    -------
    sympy.Expr
    """
    expr = sp.sympify(expr, strict=True)
    consts = frozenset(constants)
    if expr.free_symbols <= consts:
        return expr
    if (not simplify or sp.count_ops(expr, visual=False) > MAX_SIMPLIFY_OPS
            or _expanded_terms(expr) > MAX_EXPANDED_TERMS):
        return expr  # large expressions go to cse as they are (expanding could blow up)
    plain = _collect(sp.expand(expr), consts)
    reduced = _collect(sp.expand(_reduce_pythagoras(sp.expand(sp.expand_trig(expr)))), consts)
    candidates = [reduced, plain, expr]
    costs = [sp.count_ops(c, visual=False) for c in candidates]
    return candidates[costs.index(min(costs))]


# -- hoisting of parameter-only subexpressions --------------------------------------------


class _Constants:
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


@dataclass
class _Function:
    """Lines of one generated inner function."""

    name: str
    args: str
    doc: str
    lines: list[str] = field(default_factory=list)

    def text(self) -> str:
        body = [f"    def {self.name}({self.args}):", f'        """{self.doc}"""']
        body += ["        " + line for line in self.lines]
        return "\n".join(body)


def _unpack(names: Sequence[str], source: str) -> str:
    if not names:
        return ""
    target = ", ".join(names) + ("," if len(names) == 1 else "")
    return f"{target} = {source}.tolist() if {source}.__class__ is _ndarray else {source}"


def _cse_lines(exprs: list, consts: _Constants, prefix: str):
    """cse of the hoisted `exprs`: (assignment lines, reduced expressions)."""
    hoisted = [consts.hoist(sp.sympify(e)) for e in exprs]
    replacements, reduced = sp.cse(hoisted, symbols=sp.numbered_symbols(prefix), order="canonical")
    lines = [f"{sym.name} = {_code(value)}" for sym, value in replacements]
    return lines, reduced


def _tuple(items: Sequence[str]) -> str:
    return "(" + ", ".join(items) + ("," if len(items) == 1 else "") + ")"


def _ldl_solve(n: int, M: list, F: list, prelude: list[str]):
    """Lines solving ``M a = F`` by an unrolled LDL^T factorization.

    `M` holds the lower triangle entries as code strings or None for a
    structural zero, with a flag per entry telling whether it is constant.
    Constant parts of the factorization go to `prelude` (computed once).

    Returns
    -------
    lines : list of str
    names : list of str
        The names holding the accelerations.
    """
    lines: list[str] = []
    # kind of each value: None (zero), "c" (constant), "v" (varies)
    L: dict = {}
    W: dict = {}
    D: dict = {}

    def emit(name, text, kind, check=False):
        target = prelude if kind == "c" else lines
        target.append(f"{name} = {text}")
        if check:
            target.append(f"if not {name} > 0.0:")
            target.append("    raise _not_spd()")

    def kind_of(*kinds):
        return "v" if "v" in kinds else "c"

    for i in range(n):
        for j in range(i):
            m_text, m_kind = M[i][j]
            terms, kinds = [], []
            for k in range(j):
                if W.get((i, k)) and L.get((j, k)):
                    terms.append(f"_W{i}_{k}*_L{j}_{k}")
                    kinds += [W[(i, k)], L[(j, k)]]
            if m_text is None and not terms:
                continue
            text = (m_text if m_text is not None else "0.0") + "".join(" - " + t for t in terms)
            kind = kind_of(*(kinds + ([m_kind] if m_text is not None else [])))
            emit(f"_W{i}_{j}", text, kind)
            W[(i, j)] = kind
            L[(i, j)] = kind_of(kind, D[j])
            emit(f"_L{i}_{j}", f"_W{i}_{j}*_iD{j}", L[(i, j)])
        m_text, m_kind = M[i][i]
        terms, kinds = [], [m_kind]
        for k in range(i):
            if W.get((i, k)):
                terms.append(f"_W{i}_{k}*_L{i}_{k}")
                kinds += [W[(i, k)], L[(i, k)]]
        kind = kind_of(*kinds)
        emit(f"_D{i}", (m_text if m_text is not None else "0.0") + "".join(" - " + t for t in terms),
             kind, check=True)
        D[i] = kind
        emit(f"_iD{i}", f"1.0/_D{i}", kind)
    # forward substitution L y = F, then z = y / D, then back substitution L^T a = z
    for i in range(n):
        terms = [f"_L{i}_{k}*_y{k}" for k in range(i) if L.get((i, k))]
        lines.append(f"_y{i} = {F[i]}" + "".join(" - " + t for t in terms))
    for i in reversed(range(n)):
        terms = [f"_L{k}_{i}*_a{k}" for k in range(i + 1, n) if L.get((k, i))]
        if terms:
            lines.append(f"_a{i} = _y{i}*_iD{i} - " + " - ".join(terms))
        else:
            lines.append(f"_a{i} = _y{i}*_iD{i}")
    return lines, [f"_a{i}" for i in range(n)]


@dataclass
class Spec:
    """What `generate` needs, in plain (non-dynamic) symbols.

    Attributes
    ----------
    params : tuple of sympy.Symbol
        Parameters, in the order of the factory's arguments.
    q, dq : tuple of sympy.Symbol
        Coordinates and velocities.
    u : tuple of sympy.Symbol
        Inputs.
    t : sympy.Symbol
        Time (may appear in the forcing).
    M : sympy.Matrix
        Mass matrix (n x n, symmetric; the lower triangle is used).
    F : sympy.Matrix
        Forcing (n x 1): ``M ddq = F``.
    energy, potential : sympy.Expr
        Total energy ``h(q, dq)`` and potential energy ``V(q)``.
    gravity : sympy.Matrix
        ``dV/dq``.
    friction, input_forces : sympy.Matrix or None
        Generalized friction forces (functions of ``dq``) and input forces
        (functions of ``u``), None when they depend on other variables.
    coriolis : sympy.Matrix or None
        Christoffel-form Coriolis matrix, None when not defined.
    """

    params: tuple
    q: tuple
    dq: tuple
    u: tuple
    t: sp.Symbol
    M: sp.Matrix
    F: sp.Matrix
    energy: sp.Expr
    potential: sp.Expr
    gravity: sp.Matrix
    friction: sp.Matrix | None = None
    input_forces: sp.Matrix | None = None
    coriolis: sp.Matrix | None = None


def generate(spec: Spec, title: str = "model") -> tuple[str, Callable, tuple | None]:
    """Source text and compiled factory of the numeric functions of `spec`.

    Parameters
    ----------
    spec : Spec
        The symbolic model, already reduced (see `reduce_expression`).
    title : str, optional
        Name written in the header comment.

    Returns
    -------
    source : str
        The generated Python source (deterministic).
    make : callable
        ``make(*param_values)`` returns a dict of the functions ``rhs``,
        ``scalar_rhs`` (``scalar_rhs(u_function, u_constant)`` gives the same
        as ``f(t, x) -> list``), ``mass_matrix``, ``energy``, ``potential_energy``, ``gravity`` and,
        when defined, ``friction``, ``input_forces``, ``coriolis``.
    kernel : tuple or None
        ``(kernel, kernel_constants)``: the right-hand side in the kernel form of the
        built-in models (see `_kernel_source`), or None when it cannot have that form
        (more than `MAX_UNROLLED` coordinates, explicit time, other functions).
    """
    spec = _safe_names(spec)
    title = python_comment_text(title)
    n = len(spec.q)
    consts = _Constants(spec.params)
    qn = [s.name for s in spec.q]
    dqn = [s.name for s in spec.dq]
    un = [s.name for s in spec.u]
    prelude: list[str] = []
    functions: list[_Function] = []

    # rhs: M ddq = F
    f = _Function("rhs", "t, _x, _u", "State derivative [dq, ddq] (generated).")
    f.lines.append(_unpack(qn + dqn, "_x"))
    if un:
        f.lines.append(_unpack(un, "_u"))
    lower = [(i, j) for i in range(n) for j in range(i + 1)]
    m_exprs = [spec.M[i, j] for i, j in lower]
    unrolled = n <= MAX_UNROLLED
    # constant entries of M are hoisted whole; the others go through cse with F
    m_const = [e.free_symbols <= consts.params for e in m_exprs]
    var_idx = [k for k, c in enumerate(m_const) if not c and m_exprs[k] != 0]
    lines, reduced = _cse_lines([m_exprs[k] for k in var_idx] + list(spec.F), consts, "_s")
    f.lines += lines
    entry: dict = {}
    for k, (i, j) in enumerate(lower):
        if m_exprs[k] == 0:
            entry[(i, j)] = (None, "c")
        elif m_const[k]:
            entry[(i, j)] = (_code(consts.hoist(m_exprs[k])), "c")
    for r, k in enumerate(var_idx):
        i, j = lower[k]
        name = f"_M{i}_{j}"
        f.lines.append(f"{name} = {_code(reduced[r])}")
        entry[(i, j)] = (name, "v")
    F_codes = []
    for i, e in enumerate(reduced[len(var_idx):]):
        f.lines.append(f"_F{i} = {_code(e)}")
        F_codes.append(f"_F{i}")
    if unrolled:
        Mtab = [[entry[(i, j)] if j <= i else None for j in range(n)] for i in range(n)]
        solve_lines, acc = _ldl_solve(n, Mtab, F_codes, prelude)
        f.lines += solve_lines
        f.lines.append(f"return _array({_tuple(dqn + acc)})")
        listed = f"return [{', '.join(dqn + acc)}]"
    else:
        rows = []
        for i in range(n):
            row = []
            for j in range(n):
                a, b = (i, j) if j <= i else (j, i)
                row.append(entry[(a, b)][0] or "0.0")
            rows.append(_tuple(row))
        f.lines.append(f"_a = _solve_spd(_array({_tuple(rows)}), _array({_tuple(F_codes)}))")
        f.lines.append("_out = _empty(" + str(2 * n) + ")")
        f.lines.append(f"_out[:{n}] = {_tuple(dqn)}")
        f.lines.append(f"_out[{n}:] = _a")
        f.lines.append("return _out")
        listed = "return _out.tolist()"
    functions.append(f)
    # the same body returning a list of floats: the scalar form of the fast solver path
    # The same body as a closure over the input, returning a list of floats: the scalar
    # form of the fast solver path. ``_uf(t, x)`` is the input, or ``_uc`` a constant one.
    g = _Function("f", "t, _x", "State derivative as a list (generated).")
    g.lines.append(_unpack(qn + dqn, "_x"))
    if un:
        g.lines += ["if _uf is None:", "    " + _unpack(un, "_uc"), "else:",
                    "    _u = _uf(t, _x)", "    " + _unpack(un, "_u")]
    start = 2 if un else 1
    g.lines += f.lines[start:-1] + [listed]
    scalar = _Function("scalar_rhs", "_uf, _uc", "The scalar form f(t, x) -> list (generated).")
    scalar.lines = [line for line in g.text().splitlines()]
    scalar.lines = [line[4:] for line in scalar.lines] + ["return f"]
    functions.append(scalar)

    def simple(name, args, doc, unpacks, exprs, shape):
        g = _Function(name, args, doc)
        for names, source in unpacks:
            if names:
                g.lines.append(_unpack(names, source))
        lines, red = _cse_lines(list(exprs), consts, "_s")
        g.lines += lines
        codes = [_code(e) for e in red]
        if shape == "scalar":
            g.lines.append(f"return float({codes[0]})")
        elif shape == "vector":
            g.lines.append(f"return _array({_tuple(codes)}, dtype=float)")
        else:
            rows = [_tuple(codes[i * n:(i + 1) * n]) for i in range(n)]
            g.lines.append(f"return _array({_tuple(rows)}, dtype=float)")
        functions.append(g)

    full = [spec.M[max(i, j), min(i, j)] for i in range(n) for j in range(n)]
    simple("mass_matrix", "_q", "Mass matrix M(q) (generated).", [(qn, "_q")], full, "matrix")
    simple("energy", "_x", "Total energy of one state (generated).", [(qn + dqn, "_x")],
           [spec.energy], "scalar")
    simple("potential_energy", "_q", "Potential energy V(q) (generated).", [(qn, "_q")],
           [spec.potential], "scalar")
    simple("gravity", "_q", "Potential forces dV/dq (generated).", [(qn, "_q")], list(spec.gravity),
           "vector")
    if spec.friction is not None:
        simple("friction", "_dq", "Generalized friction forces (generated).", [(dqn, "_dq")],
               list(spec.friction), "vector")
    if spec.input_forces is not None:
        simple("input_forces", "_u", "Generalized forces of the inputs (generated).", [(un, "_u")],
               list(spec.input_forces), "vector")
    if spec.coriolis is not None:
        simple("coriolis", "_q, _dq", "Coriolis matrix C(q, dq), Christoffel form (generated).",
               [(qn, "_q"), (dqn, "_dq")], list(spec.coriolis), "matrix")

    # constants are known only now (every function has been hoisted)
    head = [f"# Generated by dynalab.symbolic for {title!s}; do not edit.",
            f"def make({', '.join(s.name for s in spec.params)}):"]
    const_lines = [f"    {sym.name} = {_code(value)}" for sym, value in consts.lines]
    pre = []
    for line in prelude:
        pre.append("    " + line)
    names = ", ".join(f'"{g.name}": {g.name}' for g in functions)
    source = "\n".join(head + const_lines + pre + [g.text() for g in functions]
                       + [f"    return {{{names}}}", ""])
    kernel_text = None
    if unrolled and not _depends_on_time(spec):
        kernel_text = _kernel_source(spec, qn, dqn, un, f.lines[start:-1], consts, prelude,
                                     dqn + acc)
    if kernel_text is not None:
        source += "\n\n" + kernel_text
    namespace = dict(NAMESPACE)
    code = compile(source, f"<dynalab generated: {title}>", "exec")
    _check_names(code)
    exec(code, namespace)  # our own generated text, checked above
    kernel = None
    if kernel_text is not None:
        kernel = namespace["kernel"], namespace["kernel_constants"]
        # the inliner of the fast solver path reads the kernel's source
        kernel[0].__dynalab_source__ = kernel_text.split("\n\n\n")[-1]
    return source, namespace["make"], kernel


def _rename_unsafe(groups: dict, t, what: str):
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
        raise ValueError(f"the {what} and time must be different symbols")
    rename, k = {}, 0
    for s in symbols:
        if not isinstance(s, sp.Symbol):
            raise TypeError(f"expected sympy symbols in the spec, got {s!r}")
        if not _code_name(s.name):
            rename[s] = sp.Symbol(f"_n{k}")
            k += 1
    if t.name != "t":
        rename[t] = sp.Symbol("t")
    changes: dict = {key: tuple(rename.get(s, s) for s in g) for key, g in groups.items()}
    changes["t"] = rename.get(t, t)
    return rename, changes, set(symbols) | {t}


def _checked_expression(key: str, value, known: set, rename: dict):
    """``value`` as a sympy expression of ``known`` symbols only, renamed for printing."""
    value = sp.sympify(value, strict=True)
    stray = value.free_symbols - known
    if stray:
        raise ValueError(f"{key}: symbols that are neither states, inputs, parameters nor "
                         f"time: {', '.join(sorted(map(str, stray)))}")
    undefined = value.atoms(sp.core.function.AppliedUndef)
    if undefined:
        raise ValueError(f"{key}: undefined functions cannot be generated: "
                         f"{', '.join(sorted(map(str, undefined)))}")
    return value.xreplace(rename) if rename else value


def _safe_names(spec: Spec) -> Spec:
    """`spec` with every symbol the code cannot print under its own name renamed
    (`_rename_unsafe`); stray symbols and undefined functions are refused."""
    import dataclasses

    rename, changes, known = _rename_unsafe(
        {"params": spec.params, "q": spec.q, "dq": spec.dq, "u": spec.u}, spec.t,
        "coordinates, velocities, inputs, parameters")
    for key in ("M", "F", "energy", "potential", "gravity", "friction", "input_forces",
                "coriolis"):
        value = getattr(spec, key)
        if value is not None:
            changes[key] = _checked_expression(key, value, known, rename)
    return dataclasses.replace(spec, **changes)


def _depends_on_time(spec: Spec) -> bool:
    return any(spec.t in e.free_symbols for e in list(spec.M) + list(spec.F))


#: The functions a kernel may call (as ``_lib.<name>``: math on floats, NumPy on arrays).
KERNEL_FUNCTIONS = frozenset(mathfunctions.names("kernel"))


class _KernelCalls(ast.NodeTransformer):
    """``cos(a)`` -> ``_lib.cos(a)``; any other call, or anything but arithmetic (a
    conditional expression, a comparison), makes the body no kernel: it must run on
    arrays as well as on floats."""

    ALLOWED = (ast.Module, ast.FunctionDef, ast.arguments, ast.arg, ast.Expr, ast.Assign,
               ast.Return, ast.Name, ast.Constant, ast.BinOp, ast.UnaryOp, ast.Call,
               ast.Attribute, ast.Subscript, ast.Tuple, ast.List, ast.Load, ast.Store,
               ast.Add, ast.Sub, ast.Mult, ast.Div, ast.Pow, ast.USub, ast.UAdd)

    def generic_visit(self, node):
        if not isinstance(node, self.ALLOWED):
            raise _NoKernel(type(node).__name__)
        return super().generic_visit(node)

    def visit_Call(self, node):
        self.generic_visit(node)
        if isinstance(node.func, ast.Name) and node.func.id in KERNEL_FUNCTIONS:
            node.func = ast.Attribute(value=ast.Name(id="_lib", ctx=ast.Load()),
                                      attr=node.func.id, ctx=ast.Load())
            return node
        if isinstance(node.func, ast.Name) and node.func.id == "abs":
            return node
        raise _NoKernel(ast.unparse(node.func))


class _NoKernel(Exception):
    pass


def _kernel_source(spec, qn, dqn, un, rhs_lines, consts, prelude, results):
    """Source of ``kernel_constants(params...)`` and ``kernel(_x, _u, _c, _lib)``, or None.

    The kernel is the body of ``rhs`` (the same lines, so the same numbers) in the form of
    the built-in models' ``kernel`` (see `dynalab.models.base`): it runs on floats with
    ``_lib = math`` (the fast solver path pastes it into its loop) and on one array per
    component with NumPy (`dynalab.sweep`). Its constants (parameter-only terms, the
    constant part of the factorization) come from ``kernel_constants``. Not made when
    the body calls something else than a math function (``Heaviside``, ``min``).
    """
    # the parameters themselves (a lone parameter is not hoisted), then what is made of them
    const_names = [sym.name for sym in spec.params] + [sym.name for sym, _ in consts.lines]
    const_names += [line.split(" = ")[0] for line in prelude if " = " in line
                    and not line.startswith(("if ", " "))]
    constants = [f"def kernel_constants({', '.join(s.name for s in spec.params)}):",
                 '    """Constants of `kernel` from the parameter values (generated)."""']
    constants += [f"    {sym.name} = {_code(value)}" for sym, value in consts.lines]
    constants += ["    " + line for line in prelude]
    constants.append(f"    return {_tuple(const_names)}")
    body = []
    if const_names:
        body.append(f"{', '.join(const_names)}{',' if len(const_names) == 1 else ''} = _c")
    body += [f"{name} = _x[{k}]" for k, name in enumerate(qn + dqn)]
    body += [f"{name} = _u[{k}]" for k, name in enumerate(un)]
    skip = False
    for line in rhs_lines:
        # The check of a varying pivot (an if on a float) cannot run on arrays: the
        # kernel leaves it out (the constant ones are in kernel_constants).
        if line.startswith("if not ") and line.endswith(" > 0.0:"):
            skip = True
            continue
        if skip and line.strip() == "raise _not_spd()":
            skip = False
            continue
        body.append(line)
    body.append(f"return [{', '.join(results)}]")
    text = "def kernel(_x, _u, _c, _lib):\n" \
        + '    """State derivative in kernel form (generated)."""\n' \
        + "\n".join("    " + line for line in body)
    try:
        tree = _KernelCalls().visit(ast.parse(text))
    except _NoKernel:
        return None
    return "\n".join(constants) + "\n\n\n" + ast.unparse(tree) + "\n"


def _check_names(code) -> None:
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
            raise ValueError("the generated code needs unsupported functions: "
                             + ", ".join(sorted(unknown)))


# -- first-order systems dx/dt = f(t, x, u) ------------------------------------------------


@dataclass
class FirstOrderSpec:
    """What `generate_first_order` needs, in plain symbols.

    Attributes
    ----------
    params : tuple of sympy.Symbol
        Parameters, in the order of the factory's arguments.
    x : tuple of sympy.Symbol
        The states, in state order.
    u : tuple of sympy.Symbol
        The inputs, in input order.
    t : sympy.Symbol
        Time (may appear in the derivatives and outputs).
    f : tuple of sympy.Expr
        ``dx/dt``, one expression per state (already reduced).
    outputs : tuple of sympy.Expr
        Named outputs ``y(t, x, u)`` computed after a run (may be empty).
    """

    params: tuple
    x: tuple
    u: tuple
    t: sp.Symbol
    f: tuple
    outputs: tuple = ()


def _safe_first_order(spec: FirstOrderSpec) -> FirstOrderSpec:
    """`spec` with every symbol the code cannot print under its own name renamed
    (the rules of `_safe_names`); stray symbols and undefined functions are refused."""
    import dataclasses

    rename, changes, known = _rename_unsafe(
        {"params": spec.params, "x": spec.x, "u": spec.u}, spec.t, "states, inputs, parameters")
    for key in ("f", "outputs"):
        changes[key] = tuple(_checked_expression(key, value, known, rename)
                             for value in getattr(spec, key))
    return dataclasses.replace(spec, **changes)


def generate_first_order(spec: FirstOrderSpec, title: str = "model"
                         ) -> tuple[str, Callable, tuple | None]:
    """Source text and compiled factory of a first-order system ``dx/dt = f(t, x, u)``.

    The generated factory has the shape of `generate`'s: ``make(*param_values)``
    computes the parameter-only subexpressions once and returns the functions
    ``rhs(t, x, u)`` (an array), ``scalar_rhs(u_function, u_constant)`` (``f(t, x) ->
    list`` for the fast solver path) and ``outputs(t, x, u)`` (a list of floats).

    Parameters
    ----------
    spec : FirstOrderSpec
        The symbolic system, already reduced (see `reduce_expression`).
    title : str, optional
        Name written in the header comment.

    Returns
    -------
    source : str
        The generated Python source (deterministic).
    make : callable
        The factory.
    kernel : tuple or None
        ``(kernel, kernel_constants)`` in the kernel form of the built-in models, or
        None when the derivatives depend on time explicitly (a kernel has no ``t``).
    """
    spec = _safe_first_order(spec)
    title = python_comment_text(title)
    consts = _Constants(spec.params)
    xn = [s.name for s in spec.x]
    un = [s.name for s in spec.u]
    functions: list[_Function] = []

    f = _Function("rhs", "t, _x, _u", "State derivative dx/dt (generated).")
    f.lines.append(_unpack(xn, "_x"))
    if un:
        f.lines.append(_unpack(un, "_u"))
    lines, reduced = _cse_lines(list(spec.f), consts, "_s")
    body = list(lines)
    results = []
    for k, e in enumerate(reduced):
        code = _code(e)
        if _PRINTABLE_NAME.fullmatch(code) and (code in xn or code.startswith("_")):
            results.append(code)  # a state or a local as it is (dq/dt = i)
        else:
            body.append(f"_f{k} = {code}")
            results.append(f"_f{k}")
    f.lines += body + [f"return _array({_tuple(results)}, dtype=float)"]
    functions.append(f)

    g = _Function("f", "t, _x", "State derivative as a list (generated).")
    g.lines.append(_unpack(xn, "_x"))
    if un:
        g.lines += ["if _uf is None:", "    " + _unpack(un, "_uc"), "else:",
                    "    _u = _uf(t, _x)", "    " + _unpack(un, "_u")]
    g.lines += body + [f"return [{', '.join(results)}]"]
    scalar = _Function("scalar_rhs", "_uf, _uc", "The scalar form f(t, x) -> list (generated).")
    scalar.lines = [line[4:] for line in g.text().splitlines()] + ["return f"]
    functions.append(scalar)

    out = _Function("outputs", "t, _x, _u", "The outputs y(t, x, u) as a list (generated).")
    if spec.outputs:
        out.lines.append(_unpack(xn, "_x"))
        if un:
            out.lines.append(_unpack(un, "_u"))
        lines, red = _cse_lines(list(spec.outputs), consts, "_s")
        out.lines += lines
        out.lines.append(f"return [{', '.join(f'float({_code(e)})' for e in red)}]")
    else:
        out.lines.append("return []")
    functions.append(out)

    head = [f"# Generated by dynalab.symbolic for {title!s}; do not edit.",
            f"def make({', '.join(s.name for s in spec.params)}):"]
    const_lines = [f"    {sym.name} = {_code(value)}" for sym, value in consts.lines]
    names = ", ".join(f'"{fn.name}": {fn.name}' for fn in functions)
    source = "\n".join(head + const_lines + [fn.text() for fn in functions]
                       + [f"    return {{{names}}}", ""])
    kernel_text = None
    if not any(spec.t in e.free_symbols for e in spec.f):
        kernel_text = _kernel_source(spec, xn, [], un, body, consts, [], results)
    if kernel_text is not None:
        source += "\n\n" + kernel_text
    namespace = dict(NAMESPACE)
    code = compile(source, f"<dynalab generated: {title}>", "exec")
    _check_names(code)
    exec(code, namespace)  # our own generated text, checked above
    kernel = None
    if kernel_text is not None:
        kernel = namespace["kernel"], namespace["kernel_constants"]
        kernel[0].__dynalab_source__ = kernel_text.split("\n\n\n")[-1]
    return source, namespace["make"], kernel
