"""The right-hand side of a derived model in the kernel form of the built-in models.

``kernel_constants(params...)`` and ``kernel(_x, _u, _c, _lib)`` (see
`dynalab.models.base`): the kernel runs on floats with ``_lib = math`` (the fast solver
path pastes it into its loop) and on one array per component with NumPy
(`dynalab.sweep`). Its body is the rhs's own assignments (the same lines, so the same
numbers), its constants the parameter-only terms and the constant part of the
factorization. Not made when the body calls something else than a math function of
`KERNEL_FUNCTIONS` (``Heaviside``, ``min``) or is not pure arithmetic.
"""

from __future__ import annotations

import ast
from typing import Sequence

from .. import mathfunctions
from .printing import Assignment, Constants, assignment_lines, code, tuple_code

__all__ = ["KERNEL_FUNCTIONS", "kernel_source"]

#: The functions a kernel may call (as ``_lib.<name>``: math on floats, NumPy on arrays).
KERNEL_FUNCTIONS = frozenset(mathfunctions.names("kernel"))


class _NoKernel(Exception):
    pass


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


def kernel_source(params: Sequence, states: Sequence[str], inputs: Sequence[str],
                  body: Sequence[Assignment], consts: Constants,
                  prelude: Sequence[Assignment], results: Sequence[str]):
    """Source of ``kernel_constants`` and of ``kernel``, or None when there is no kernel.

    Parameters
    ----------
    params : sequence of sympy.Symbol
        The parameters, in the order of ``kernel_constants``'s arguments.
    states, inputs : sequence of str
        The names of ``_x[k]`` and ``_u[k]`` in the body.
    body : sequence of Assignment
        The rhs's assignments; the checks of varying pivots (an ``if`` on a float) cannot
        run on arrays and are left out (the constant ones are in ``kernel_constants``).
    consts : Constants
        The parameter-only subexpressions of the model.
    prelude : sequence of Assignment
        The constant part of the factorization (computed once, checked).
    results : sequence of str
        The components of the derivative.

    Returns
    -------
    tuple of (str, str) or None
        ``(kernel_constants source, kernel source)``.
    """
    # the parameters themselves (a lone parameter is not hoisted), then what is made of them
    const_names = ([sym.name for sym in params] + [sym.name for sym, _ in consts.lines]
                   + [a.target for a in prelude])
    constants = [f"def kernel_constants({', '.join(s.name for s in params)}):",
                 '    """Constants of `kernel` from the parameter values (generated)."""']
    constants += [f"    {sym.name} = {code(value)}" for sym, value in consts.lines]
    constants += ["    " + line for line in assignment_lines(prelude)]
    constants.append(f"    return {tuple_code(const_names)}")
    lines = []
    if const_names:
        lines.append(f"{', '.join(const_names)}{',' if len(const_names) == 1 else ''} = _c")
    lines += [f"{name} = _x[{k}]" for k, name in enumerate(states)]
    lines += [f"{name} = _u[{k}]" for k, name in enumerate(inputs)]
    lines += assignment_lines(body, checked=False)
    lines.append(f"return [{', '.join(results)}]")
    text = "def kernel(_x, _u, _c, _lib):\n" \
        + '    """State derivative in kernel form (generated)."""\n' \
        + "\n".join("    " + line for line in lines)
    try:
        tree = _KernelCalls().visit(ast.parse(text))
    except _NoKernel:
        return None
    return "\n".join(constants), ast.unparse(tree) + "\n"
