"""Generated numeric code of a first-order system ``dx/dt = f(t, x, u)`` (`from_equations`).

The factory has the shape of `dynalab.symbolic.codegen.generate`'s: ``make(*params)``
computes the parameter-only subexpressions once and returns ``rhs``, ``scalar_rhs`` and
``outputs``; the kernel form comes from `dynalab.symbolic.kernel_form`.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Callable

import sympy as sp

from ..i18n import _
from .kernel_form import kernel_source
from .printing import (Assignment, Constants, GeneratedFunction, assignment_lines,
                       checked_expression, code, compile_factory, cse_assignments,
                       factory_source, python_comment_text, rename_unsafe, rhs_functions,
                       tuple_code, unpack_line)

__all__ = ["FirstOrderSpec", "generate_first_order"]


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
    (the rules of `dynalab.symbolic.codegen`); stray symbols and undefined functions are refused."""
    rename, changes, known = rename_unsafe(
        {"params": spec.params, "x": spec.x, "u": spec.u}, spec.t,
        _("states, inputs, parameters"))
    for key in ("f", "outputs"):
        changes[key] = tuple(checked_expression(key, value, known, rename)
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
    consts = Constants(spec.params)
    xn = [s.name for s in spec.x]
    un = [s.name for s in spec.u]
    body, results = _derivative_body(spec, consts)
    lines = assignment_lines(body)
    functions = rhs_functions(xn, un, lines, f"return _array({tuple_code(results)}, dtype=float)",
                              f"return [{', '.join(results)}]",
                              "State derivative dx/dt (generated).")
    functions.append(_outputs_function(spec, consts, xn, un))
    source = factory_source(title, spec.params, consts, [], functions)
    kernel_texts = None
    if not any(spec.t in e.free_symbols for e in spec.f):
        kernel_texts = kernel_source(spec.params, xn, un, body, consts, [], results)
    return compile_factory(source, title, kernel_texts)


def _derivative_body(spec: FirstOrderSpec, consts: Constants):
    """The assignments computing ``dx/dt`` and the name of each component: a state or a
    local is used as it is (``dq/dt = i``), anything else gets its ``_f<k>``."""
    body, reduced = cse_assignments(list(spec.f), consts, "_s")
    states = set(spec.x)
    results = []
    for k, e in enumerate(reduced):
        if isinstance(e, sp.Symbol) and (e in states or e.name.startswith("_")):
            results.append(e.name)
        else:
            body.append(Assignment(f"_f{k}", code(e)))
            results.append(f"_f{k}")
    return body, results


def _outputs_function(spec: FirstOrderSpec, consts: Constants, xn, un) -> GeneratedFunction:
    """``outputs(t, _x, _u)``: the named outputs as a list of floats."""
    out = GeneratedFunction("outputs", "t, _x, _u", "The outputs y(t, x, u) as a list (generated).")
    if not spec.outputs:
        out.lines.append("return []")
        return out
    out.lines.append(unpack_line(xn, "_x"))
    if un:
        out.lines.append(unpack_line(un, "_u"))
    assignments, reduced = cse_assignments(list(spec.outputs), consts, "_s")
    out.lines += assignment_lines(assignments)
    out.lines.append(f"return [{', '.join(f'float({code(e)})' for e in reduced)}]")
    return out
