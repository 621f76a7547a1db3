"""LaTeX of a model's equations, derived from its one symbolic source (issues 15 and 16).

Derived models hold their sympy equations (a Lagrangian model its
``derivation``, a first-order model its ``system``); a built-in model's
equations come from `dynalab.models.symbolic_forms`. Nothing here is typed
twice: the lab's rendered equations are printed from those expressions.
"""

from __future__ import annotations

import re

__all__ = ["equations_latex"]

#: dynalab's short name for an angle, printed as the Greek letter (``th1`` -> theta_1).
_ANGLE = re.compile(r"th(\d*)")
#: A name as letters then digits (``lc2``): multi-letter bases print upright-italic as one word.
_WORD = re.compile(r"([A-Za-z]+)(\d*)")


def _display_name(name: str, taken=frozenset()) -> str:
    match = _ANGLE.fullmatch(name)
    shown = "theta" + match.group(1) if match else name
    return name if shown in taken else shown  # a model naming both th and theta keeps th


def _symbol_latex(name: str, taken=frozenset()) -> str:
    """LaTeX of a symbol name: Greek letters and subscripts as sympy prints them; a
    multi-letter word (``mc``, ``prey``) as one italic word, not a product of letters."""
    import sympy as sp
    from sympy.printing.latex import translate

    name = _display_name(name, taken)
    match = _WORD.fullmatch(name)
    if match and len(match.group(1)) > 1 and translate(match.group(1)) == match.group(1):
        digits = match.group(2)
        return f"\\mathit{{{match.group(1)}}}" + (f"_{{{digits}}}" if digits else "")
    return sp.latex(sp.Symbol(name))


def _symbol_names(exprs, taken) -> dict:
    """``{Symbol: LaTeX}`` for the plain symbols of `exprs` (the printers' ``symbol_names``)."""
    import sympy as sp

    found = set().union(*(sp.sympify(e).free_symbols for e in exprs))
    return {s: _symbol_latex(s.name, taken) for s in found if isinstance(s, sp.Symbol)}


def equations_latex(model) -> list[str] | None:
    """The model's equations as LaTeX, one string per equation.

    Mechanical models (built-in or from a Lagrangian) give their equations of
    motion, ``M(q) ddq`` with dots for time derivatives; first-order models one
    ``\\dot x_i = f_i(x, u)`` line per state. States, inputs and parameters are
    printed by name (``th1`` as theta_1).

    Parameters
    ----------
    model : Model
        A built-in model or one made by `from_lagrangian`, `from_equations` or
        `load_model`.

    Returns
    -------
    list of str or None
        None for a model without a symbolic source (a user's own `Model`
        subclass).
    """
    derivation = getattr(model, "derivation", None)
    if derivation is not None and hasattr(derivation, "forcing"):
        return _lagrangian_rows(derivation)
    system = getattr(model, "system", None)
    if system is not None and hasattr(system, "derivatives"):
        return _first_order_rows(system.states, system.derivatives)
    from ..models.symbolic_forms import symbolic_form

    form = symbolic_form(model)
    if form is None:
        return None
    if form.kind == "first_order":
        return _first_order_rows(form.x, form.derivatives)
    return _built_in_mechanical_rows(form)


def _first_order_rows(states, derivatives) -> list[str]:
    import sympy as sp

    taken = {str(s) for s in (*states, *set().union(*(f.free_symbols for f in derivatives)))}
    names = _symbol_names((*states, *derivatives), taken)
    return [f"\\dot{{{names[s]}}} = {sp.latex(f, symbol_names=names)}"
            for s, f in zip(states, derivatives)]


def _lagrangian_rows(derivation) -> list[str]:
    from sympy.physics.mechanics import dynamicsymbols

    M, F = derivation.mass_matrix, derivation.forcing
    taken = {q.func.__name__ for q in derivation.coordinates} | {
        str(s) for s in (*M.free_symbols, *F.free_symbols)}
    rename = {q: dynamicsymbols(_display_name(q.func.__name__, taken))
              for q in derivation.coordinates}
    M, F = M.xreplace(rename), F.xreplace(rename)
    coordinates = [rename[q] for q in derivation.coordinates]
    names = _symbol_names((*M, *F), taken)
    return [_row(M, coordinates, i, None, F[i], names) for i in range(len(coordinates))]


def _built_in_mechanical_rows(form) -> list[str]:
    import sympy as sp
    from sympy.physics.mechanics import dynamicsymbols

    t = dynamicsymbols._t
    taken = {s.name for s in (*form.q, *form.dq, *form.u, *form.params.values())}
    coordinates = [dynamicsymbols(_display_name(s.name, taken)) for s in form.q]
    to_dynamic = {}
    for s, v, a, c in zip(form.q, form.dq, form.ddq, coordinates):
        to_dynamic.update({s: c, v: c.diff(t), a: c.diff(t, 2)})
    M = form.mass_matrix().xreplace(to_dynamic)
    rest = (form.coriolis() * sp.Matrix(form.dq) + form.friction() + form.gravity())
    rest = [sp.expand(e).xreplace(to_dynamic) for e in rest]
    Q = form.input_forces().xreplace(to_dynamic)
    names = _symbol_names((*M, *rest, *Q), taken)
    return [_row(M, coordinates, i, rest[i], Q[i], names) for i in range(len(coordinates))]


def _row(M, coordinates, i, rest, rhs, names) -> str:
    """``sum_j (M_ij) \\ddot q_j [+ rest] = rhs`` as LaTeX, the inertial terms first."""
    import sympy as sp
    from sympy.physics.mechanics import dynamicsymbols
    from sympy.physics.vector import vlatex

    def tex(expr):
        return vlatex(expr, symbol_names=names)

    t = dynamicsymbols._t
    terms = []
    for j, c in enumerate(coordinates):
        entry = sp.factor(M[i, j])
        if entry == 0:
            continue
        text = tex(entry)
        if isinstance(entry, sp.Add):
            text = f"\\left({text}\\right)"
        elif entry == 1:
            text = ""
        terms.append(f"{text} {tex(c.diff(t, 2))}".strip())
    lhs = " + ".join(terms)
    if rest is not None and rest != 0:
        text = tex(rest)
        lhs += f" {text}" if text.startswith("-") else f" + {text}"
    return f"{lhs} = {tex(rhs)}"
