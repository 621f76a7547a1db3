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


def _display_name(name: str) -> str:
    match = _ANGLE.fullmatch(name)
    return "theta" + match.group(1) if match else name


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

    names = {s: _latex_name(s.name) for s in states}
    return [f"\\dot{{{names[s]}}} = {sp.latex(f, symbol_names=names)}"
            for s, f in zip(states, derivatives)]


def _latex_name(name: str) -> str:
    import sympy as sp

    return sp.latex(sp.Symbol(_display_name(name)))


def _lagrangian_rows(derivation) -> list[str]:
    from sympy.physics.mechanics import dynamicsymbols

    rename = {q: dynamicsymbols(_display_name(q.func.__name__)) for q in derivation.coordinates}
    M = derivation.mass_matrix.xreplace(rename)
    F = derivation.forcing.xreplace(rename)
    coordinates = [rename[q] for q in derivation.coordinates]
    return [_row(M, coordinates, i, None, F[i]) for i in range(len(coordinates))]


def _built_in_mechanical_rows(form) -> list[str]:
    import sympy as sp
    from sympy.physics.mechanics import dynamicsymbols

    t = dynamicsymbols._t
    coordinates = [dynamicsymbols(_display_name(s.name)) for s in form.q]
    to_dynamic = {}
    for s, v, a, c in zip(form.q, form.dq, form.ddq, coordinates):
        to_dynamic.update({s: c, v: c.diff(t), a: c.diff(t, 2)})
    M = form.mass_matrix().xreplace(to_dynamic)
    rest = (form.coriolis() * sp.Matrix(form.dq) + form.friction() + form.gravity())
    Q = form.input_forces().xreplace(to_dynamic)
    return [_row(M, coordinates, i, sp.factor_terms(rest[i]).xreplace(to_dynamic), Q[i])
            for i in range(len(coordinates))]


def _row(M, coordinates, i, rest, rhs) -> str:
    """``sum_j (M_ij) \\ddot q_j [+ rest] = rhs`` as LaTeX, the inertial terms first."""
    import sympy as sp
    from sympy.physics.mechanics import dynamicsymbols
    from sympy.physics.vector import vlatex

    t = dynamicsymbols._t
    terms = []
    for j, c in enumerate(coordinates):
        entry = sp.factor(M[i, j])
        if entry == 0:
            continue
        text = vlatex(entry)
        if isinstance(entry, sp.Add):
            text = f"\\left({text}\\right)"
        elif entry == 1:
            text = ""
        terms.append(f"{text} {vlatex(c.diff(t, 2))}".strip())
    lhs = " + ".join(terms)
    if rest is not None and rest != 0:
        text = vlatex(rest)
        lhs += f" {text}" if text.startswith("-") else f" + {text}"
    return f"{lhs} = {vlatex(rhs)}"
