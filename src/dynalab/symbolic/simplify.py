"""Simplification of the derived expressions before code generation (`reduce_expression`).

Each expression is brought into the form ``sum_k c_k(params) * m_k(q, dq, u)``
(trigonometric products expanded, ``sin^2`` reduced to ``1 - cos^2``), so that the
parameter coefficients ``c_k`` become constants computed when the model is made
(`dynalab.symbolic.printing.Constants`) and the state-dependent parts are shared by
`sympy.cse`. Large expressions are left as they are (expanding could blow up).
"""

from __future__ import annotations

import math
from typing import Sequence

import sympy as sp

__all__ = ["reduce_expression", "MAX_SIMPLIFY_OPS", "MAX_EXPANDED_TERMS", "MAX_EXPANDED_POWER"]

#: Expressions with more operations than this are not expanded by `reduce_expression`.
MAX_SIMPLIFY_OPS = 4000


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
