"""A model's equations as LaTeX and as plain text, derived from its one symbolic source
(issues 15 and 16).

Derived models hold their sympy equations (a Lagrangian model its
``derivation``, a first-order model its ``system``); a built-in model's
equations come from `dynalab.models.symbolic_forms`. Nothing here is typed
twice: the lab's rendered equations and the text ``dynalab show`` prints are
printed from those expressions, in the same rows and the same order.
"""

from __future__ import annotations

import re

__all__ = ["equations_latex", "equations_text", "equations_paragraphs"]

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
    kind, source = _symbolic_source(model)
    if kind == "lagrangian":
        return _lagrangian_rows(source)
    if kind == "first_order":
        return _first_order_rows(*source)
    if kind == "mechanical":
        return _built_in_mechanical_rows(source)
    return None


def _symbolic_source(model) -> tuple:
    """``(kind, source)`` of the model's one symbolic source, ``(None, None)`` without one.

    ``("lagrangian", Derivation)``, ``("first_order", (states, derivatives))`` or
    ``("mechanical", MechanicalForm)`` (a built-in model's `symbolic_form`).
    """
    derivation = getattr(model, "derivation", None)
    if derivation is not None and hasattr(derivation, "forcing"):
        return "lagrangian", derivation
    system = getattr(model, "system", None)
    if system is not None and hasattr(system, "derivatives"):
        return "first_order", (system.states, system.derivatives)
    from ..models.symbolic_forms import symbolic_form

    form = symbolic_form(model)
    if form is None:
        return None, None
    if form.kind == "first_order":
        return "first_order", (form.x, form.derivatives)
    return "mechanical", form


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


def equations_text(model) -> list[str] | None:
    """The model's equations as plain one-line text, one string per equation.

    The rows of `equations_latex`, in the same order, as a MATLAB user writes
    them: ``^`` for powers, ``*`` for products, ``sin(th1)``. Mechanical models
    give ``sum_j M_ij ddq_j + ... = Q_i`` with ``dd``/``d`` names for the second
    and first time derivatives (``ddth0``, ``dth1``); first-order models one
    ``dx/dt = f(x, u)`` line per state.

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
    kind, source = _symbolic_source(model)
    if kind == "lagrangian":
        return _lagrangian_text(source)
    if kind == "first_order":
        states, derivatives = source
        return [f"d{s}/dt = {_plain(f)}" for s, f in zip(states, derivatives)]
    if kind == "mechanical":
        import sympy as sp

        rest = source.coriolis() * sp.Matrix(source.dq) + source.friction() + source.gravity()
        Q = source.input_forces()
        return [_text_row(source.mass_matrix(), source.ddq, i, sp.expand(rest[i]), Q[i])
                for i in range(len(source.q))]
    return None


def equations_paragraphs(model, derived=None) -> list[str]:
    """What ``dynalab show`` prints: the derived equations, then the notes (current language).

    Parameters
    ----------
    model : Model
        Any model; its ``equations`` class text holds the notes (what the
        symbols mean, options, the default scenario), or for a model without a
        symbolic source its own equations.
    derived : list of str, optional
        The model's `equations_text`, when the caller already has it.

    Returns
    -------
    list of str
        One paragraph per entry, each on one line (whitespace collapsed).
    """
    rows = equations_text(model) if derived is None else derived
    notes = [" ".join(p.split()) for p in (model.notes() or "").strip().split("\n\n")]
    return [*(rows or []), *(p for p in notes if p)]


def _plain(expr) -> str:
    """``expr`` as one line of text: sympy's `sstr` with ``^`` for ``**``."""
    from sympy.printing.str import StrPrinter

    class CaretPrinter(StrPrinter):
        def _print_Pow(self, power, rational=False):
            return super()._print_Pow(power, rational).replace("**", "^")

    return CaretPrinter().doprint(expr)


def _lagrangian_text(derivation) -> list[str]:
    """``M(q) ddq = F`` rows with the coordinates' time derivatives as ``dd``/``d`` symbols."""
    import sympy as sp
    from sympy.physics.mechanics import dynamicsymbols

    t = dynamicsymbols._t
    plain = {}
    for q in derivation.coordinates:
        name = q.func.__name__
        plain.update({q.diff(t, 2): sp.Symbol("dd" + name), q.diff(t): sp.Symbol("d" + name),
                      q: sp.Symbol(name)})
    M, F = derivation.mass_matrix.xreplace(plain), derivation.forcing.xreplace(plain)
    accelerations = [plain[q.diff(t, 2)] for q in derivation.coordinates]
    return [_text_row(M, accelerations, i, None, F[i]) for i in range(len(accelerations))]


def _text_row(M, accelerations, i, rest, rhs) -> str:
    """``sum_j (M_ij)*ddq_j [+ rest] = rhs``, the inertial terms first (as `_row`)."""
    import sympy as sp

    terms = []
    for j, acceleration in enumerate(accelerations):
        entry = sp.factor(M[i, j])
        if entry == 0:
            continue
        text = _plain(entry)
        if isinstance(entry, sp.Add):
            text = f"({text})"
        terms.append(acceleration.name if entry == 1 else f"{text}*{acceleration.name}")
    lhs = " + ".join(terms)
    if rest is not None and rest != 0:
        text = _plain(rest)
        lhs += f" - {text[1:]}" if text.startswith("-") else f" + {text}"
    return f"{lhs} = {_plain(rhs)}"
