"""The Octave form of the symbolic models: Lagrangian models (`dynalab.symbolic.from_lagrangian`,
TOML model files) and first-order models (`dynalab.symbolic.from_equations`), printed
from their sympy equations."""

from __future__ import annotations

import re
from typing import Sequence

from .. import mathfunctions
from ..i18n import _
from ..models import Model
from .octave_text import OCTAVE_KEYWORDS, ExportError, octave_comment_text

__all__ = ["is_lagrangian", "is_first_order", "lagrangian_equations", "first_order_equations"]


# Lagrangian models
#
# A model made by `dynalab.symbolic.from_lagrangian` (or read from a TOML model file)
# keeps its sympy derivation M(q) ddq = F(q, dq, u, t). Its Octave form is printed from
# those expressions with sympy's Octave printer: the states and inputs are bound by
# name, common subexpressions become w1, w2, ..., and ddq = M \ F.


#: Built-in names the exported code may use; a model symbol of these names is renamed.
_OCTAVE_BUILTINS = frozenset("""
    pi e i j Inf inf NaN nan eps true false double sin cos tan asin acos atan atan2 sinh cosh
    tanh asinh acosh atanh exp log sqrt abs sign floor ceil mod min max interp1 zeros""".split())

#: The arguments of the rhs function and its result: a model symbol of these names is renamed.
_FIXED_NAMES = frozenset({"t", "x", "u", "dx"})

#: sympy functions whose Octave spelling (by sympy's printer) is core MATLAB too.
_SYMPY_FUNCTIONS = mathfunctions.sympy_class_names() | {"Piecewise"}

_IDENTIFIER = r"[A-Za-z][A-Za-z0-9_]{0,62}"


def is_lagrangian(model: Model) -> bool:
    """True for a model made by `dynalab.symbolic.from_lagrangian` (sympy not imported here)."""
    import sys

    module = sys.modules.get("dynalab.symbolic.lagrangian")
    return (module is not None and isinstance(model, module.LagrangianModel)
            and "derivation" in type(model).__dict__)  # a further subclass may change rhs


def _octave_printer():
    """sympy's Octave printer, with the few spellings MATLAB does not share replaced."""
    from sympy.printing.octave import OctaveCodePrinter

    class Printer(OctaveCodePrinter):
        def _print_Relational(self, expr):  # ~= (MATLAB), not != (Octave only)
            op = {"!=": "~=", "==": "=="}.get(expr.rel_op, expr.rel_op)
            return f"{self.parenthesize(expr.lhs, 40)} {op} {self.parenthesize(expr.rhs, 40)}"

        def _print_Heaviside(self, expr):  # heaviside() is not core MATLAB/Octave
            arg = self._print(expr.args[0])
            h0 = expr.args[1] if len(expr.args) > 1 else 0.5
            return f"(double({arg} > 0) + {self._print(h0)}*double({arg} == 0))"

    return Printer({"precision": 17, "human": True})


def _octave_expression(printer, expr) -> str:
    """One scalar expression in Octave; scalar operators (``*``, ``/``, ``^``) for readability."""
    import sympy as sp

    for fn in expr.atoms(sp.Function):
        if type(fn).__name__ not in _SYMPY_FUNCTIONS:
            raise ExportError(_("the function {function} has no MATLAB/Octave form here")
                              .format(function=type(fn).__name__))
    text = printer.doprint(expr)
    if getattr(printer, "_not_supported", None):
        raise ExportError(_("cannot print {expr} in Octave")
                          .format(expr=sorted(map(str, printer._not_supported))[0]))
    # every operand is a scalar, so the element-wise operators are the scalar ones
    return text.replace(".*", "*").replace("./", "/").replace(".^", "^")


def _rename_for_octave(names: Sequence[str], reserved: set[str]) -> dict[str, str]:
    """Octave variable name of each model symbol: itself, or with ``_`` appended on a clash."""
    out: dict[str, str] = {}
    taken = set(reserved) | set(names)
    for name in names:
        if not re.fullmatch(_IDENTIFIER, name):
            raise ExportError(_("the name {name!r} is not an Octave identifier (ASCII letters, "
                                "digits and '_', starting with a letter); rename it to export")
                              .format(name=name))
        new = name
        if name in reserved:
            while new in taken:
                new += "_"
            taken.add(new)
        out[name] = new
    return out


def _fresh(base: str, taken: set[str]) -> str:
    name = base
    while name in taken:
        name += "_"
    taken.add(name)
    return name


def _named_subexpressions(entries, taken: set[str]):
    """Common subexpressions of `entries` worth a name (a function call or a few
    operations), named ``w1, w2, ...`` (a prefix no model name uses); the rest inlined.

    Returns ``(subs, reduced)``: the ``(symbol, expression)`` pairs in order and the
    entries in terms of them.
    """
    import sympy as sp

    prefix = "w"
    while any(re.fullmatch(rf"{prefix}\d+", s) for s in taken):
        prefix += "w"
    subs, reduced = sp.cse(entries, symbols=sp.numbered_symbols("_cse", start=1),
                           optimizations=None, order="canonical")
    kept, inline = [], {}
    for s, e in subs:
        e = e.xreplace(inline)
        if e.has(sp.Function) or sp.count_ops(e) > 2:
            kept.append((s, e))
        else:
            inline[s] = e
    rename = {s: sp.Symbol(f"{prefix}{k + 1}") for k, (s, _) in enumerate(kept)}
    subs = [(rename[s], e.xreplace(rename)) for s, e in kept]
    reduced = [e.xreplace(inline).xreplace(rename) for e in reduced]
    return subs, reduced


def _reserved_names(u_lines: Sequence[str]) -> set[str]:
    """Names no model symbol may keep: the rhs arguments, Octave's words and built-ins,
    and the names the input block (`u_lines`) assigns or calls."""
    used_by_input = set(re.findall(r"[A-Za-z]\w*", " ".join(line.split("%", 1)[0]
                                                         for line in u_lines)))
    return set(_FIXED_NAMES) | OCTAVE_KEYWORDS | _OCTAVE_BUILTINS | used_by_input


def _aligned(pairs) -> list[str]:
    """``(statement, comment)`` pairs as lines, the comments in one column."""
    width = max(len(s) for s, _ in pairs)
    return [f"{s:<{width}}  % {octave_comment_text(c)}" if c else s for s, c in pairs]


def _subexpression_lines(subs, code) -> list[str]:
    """The statements ``w1 = ...;`` of the named common subexpressions (none: no lines)."""
    if not subs:
        return []
    return ["", "% Common subexpressions"] + [f"{s} = {code(e)};" for s, e in subs]


def _matrix(name: str, rows: Sequence[str]) -> list[str]:
    """``name = [row; row];`` one row a line (a scalar without brackets)."""
    if len(rows) == 1 and ", " not in rows[0]:
        return [f"{name} = {rows[0]};"]
    pad = " " * (len(name) + 4)
    return [f"{name} = [" + (";\n" + pad).join(rows) + "];"]


def _lagrangian_matrices(model: Model, oct_name: dict[str, str]):
    """``M(q)`` and ``F(q, dq, u, t)`` of the derivation in plain symbols named as in Octave."""
    import sympy as sp
    from sympy.physics.mechanics import dynamicsymbols

    d = model.derivation
    n = len(d.coordinates)
    # the derivation is in the dynamic symbols q(t), q(t)', the inputs and parameter symbols
    t = dynamicsymbols._t
    plain = {}
    for qi, a, b in zip(d.coordinates, model.coordinates, model.state_names[n:]):
        plain[qi.diff(t)] = sp.Symbol(oct_name[b])
        plain[qi] = sp.Symbol(oct_name[a])
    for ui, a in zip(d.inputs, model.input_names):
        plain[ui] = sp.Symbol(oct_name[a])
    for pi_, p in zip(d.parameters, model.parameters):
        plain[pi_] = sp.Symbol(oct_name[p.name])
    plain[t] = sp.Symbol("t")
    M = sp.Matrix(d.mass_matrix).xreplace(plain)
    F = sp.Matrix(d.forcing).xreplace(plain)
    known = set(plain.values())
    stray = (M.free_symbols | F.free_symbols) - known
    if stray or M.has(sp.Derivative) or F.has(sp.Derivative):
        raise ExportError(_("the derivation has symbols that are neither states, inputs nor "
                            "parameters: {symbols}")
                          .format(symbols=", ".join(sorted(map(str, stray))) or _("derivatives")))
    return M, F


def lagrangian_equations(model: Model, u_lines: Sequence[str]) -> tuple[list[str], dict[str, str]]:
    """Octave statements of ``dx = [dq; M(q) \\ F(q, dq, u, t)]`` from the sympy derivation.

    Returns the statements and the Octave variable name of each parameter (its own
    name unless it would hide a name the exported code uses).
    """
    import sympy as sp

    n = len(model.derivation.coordinates)
    qn = list(model.coordinates)
    dqn = list(model.state_names[n:])
    un = list(model.input_names)
    pn = [p.name for p in model.parameters]
    reserved = _reserved_names(u_lines)
    oct_name = _rename_for_octave(qn + dqn + un + pn, reserved)
    M, F = _lagrangian_matrices(model, oct_name)

    taken = reserved | set(oct_name.values())
    names = {key: _fresh(key, taken) for key in ("dq", "M", "F", "ddq")}
    # common subexpressions over M (both triangles) and F, named w1, w2, ...
    subs, reduced = _named_subexpressions(list(M) + list(F), taken)
    Mr = sp.Matrix(n, n, reduced[:n * n])
    Fr = reduced[n * n:]
    printer = _octave_printer()
    code = lambda e: _octave_expression(printer, e)  # noqa: E731

    def unit(text):
        return f" [{text}]" if text else ""

    lines = ["% The states and inputs, by name"]
    pairs = []
    for k, (a, un_) in enumerate(zip(qn, model.coordinate_units)):
        pairs.append((f"{oct_name[a]} = x({k + 1});", f"coordinate {a}{unit(un_)}"))
    for k, (b, un_) in enumerate(zip(dqn, model.state_units[n:])):
        pairs.append((f"{oct_name[b]} = x({n + k + 1});", f"velocity of {qn[k]}{unit(un_)}"))
    for k, (a, un_) in enumerate(zip(un, model.input_units)):
        pairs.append((f"{oct_name[a]} = u({k + 1});", f"input {a}{unit(un_)}"))
    velocities = "; ".join(oct_name[b] for b in dqn)
    pairs.append((f"{names['dq']} = {velocities if n == 1 else '[' + velocities + ']'};",
                  "the velocities, a column"))
    lines += _aligned(pairs)
    lines += _subexpression_lines(subs, code)
    lines += ["", "% Mass matrix M(q), symmetric: M(q) ddq = F(q, dq, u, t) (sympy's LagrangesMethod)"]
    lines += _matrix(names["M"], [", ".join(code(Mr[i, j]) for j in range(n)) for i in range(n)])
    lines += ["", "% Forcing F(q, dq, u, t): the forcing of the Lagrangian, the generalized forces",
              "% and the friction forces -dR/ddq of the Rayleigh dissipation R"]
    lines += _matrix(names["F"], [code(e) for e in Fr])
    lines += ["", "% Solve M(q) ddq = F for the accelerations with backslash",
              f"{names['ddq']} = {names['M']} \\ {names['F']};",
              f"dx = [{names['dq']}; {names['ddq']}];"]
    return [piece for line in lines for piece in line.split("\n")], {p: oct_name[p] for p in pn}


# ----------------------------------------------------------------------------- first-order models
#
# A model made by `dynalab.symbolic.from_equations` (or read from a TOML model file with
# a [states] table) keeps its derivatives dx/dt = f(t, x, u) as sympy expressions: they
# are printed as the user wrote them (after sympy's parsing), one line per state.


def is_first_order(model: Model) -> bool:
    """True for a model made by `dynalab.symbolic.from_equations` (sympy not imported here)."""
    import sys

    module = sys.modules.get("dynalab.symbolic.first_order")
    return (module is not None and isinstance(model, module.FirstOrderModel)
            and "system" in type(model).__dict__)  # a further subclass may change rhs


def first_order_equations(model: Model, u_lines: Sequence[str]
                          ) -> tuple[list[str], dict[str, str]]:
    """Octave statements of ``dx = f(t, x, u)`` from the model's sympy derivatives.

    Returns the statements and the Octave variable name of each parameter.
    """
    import sympy as sp

    system = model.system
    xn = list(model.state_names)
    un = list(model.input_names)
    pn = [p.name for p in model.parameters]
    reserved = _reserved_names(u_lines)
    oct_name = _rename_for_octave(xn + un + pn, reserved)
    plain = {s: sp.Symbol(oct_name[s.name]) for s in (*system.states, *system.inputs,
                                                       *system.parameters)}
    plain[system.time] = sp.Symbol("t")
    f = [sp.sympify(e).xreplace(plain) for e in system.derivatives]
    stray = set().union(*(e.free_symbols for e in f)) - set(plain.values())
    if stray:
        raise ExportError(_("the derivatives have symbols that are neither states, inputs nor "
                            "parameters: {symbols}").format(symbols=", ".join(sorted(map(str, stray)))))
    taken = reserved | set(oct_name.values())
    subs, reduced = _named_subexpressions(f, taken)
    printer = _octave_printer()
    code = lambda e: _octave_expression(printer, e)  # noqa: E731

    def about(kind, name, unit, text):
        return f"{kind} {name}" + (f" [{unit}]" if unit else "") + (f": {text}" if text else "")

    sdesc = getattr(model, "state_descriptions", ()) or ("",) * len(xn)
    idesc = getattr(model, "input_descriptions", ()) or ("",) * len(un)
    lines = ["% The states and inputs, by name"]
    pairs = [(f"{oct_name[a]} = x({k + 1});", about("state", a, unit, text))
             for k, (a, unit, text) in enumerate(zip(xn, model.state_units, sdesc))]
    pairs += [(f"{oct_name[a]} = u({k + 1});", about("input", a, unit, text))
              for k, (a, unit, text) in enumerate(zip(un, model.input_units, idesc))]
    lines += _aligned(pairs)
    lines += _subexpression_lines(subs, code)
    lines += ["", "% The derivatives dx/dt = f(t, x, u), one per state",
              f"dx = zeros({len(xn)}, 1);"]
    rate = [f"d{a}/dt" + (f" [{unit}/s]" if unit else "") for a, unit in zip(xn, model.state_units)]
    lines += _aligned([(f"dx({k + 1}) = {code(e)};", rate[k]) for k, e in enumerate(reduced)])
    return lines, {p: oct_name[p] for p in pn}
