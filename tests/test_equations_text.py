"""`dynalab.symbolic.equations_text`: every model's equations as plain text, from its sympy source.

References: the textbook equations written by hand for the pendulum and the
mass-spring-damper; for every other model, sympy itself: each printed line
parsed back (`parse_expr`, ``^`` read as a power) must equal the model's
symbolic form (`dynalab.models.symbolic_forms`) or its derivation, the
difference simplifying to zero.
"""

from __future__ import annotations

import re
from pathlib import Path

import pytest

sp = pytest.importorskip("sympy")

from sympy.parsing.sympy_parser import parse_expr  # noqa: E402

from dynalab import cli  # noqa: E402
from dynalab.models import FurutaPendulum, Model, Parameter, get_model  # noqa: E402
from dynalab.models.registry import MODELS  # noqa: E402
from dynalab.models.symbolic_forms import symbolic_form  # noqa: E402
from dynalab.symbolic import (  # noqa: E402
    equations_latex, equations_paragraphs, equations_text, load_model)  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
FILES = sorted((ROOT / "examples" / "models").glob("*.toml"))


def _read(text: str, symbols) -> sp.Expr:
    """One side of a printed equation as sympy, its names bound to the model's symbols."""
    names = {s.name: s for s in symbols}
    found = set(re.findall(r"[A-Za-z_]\w*", text)) - {"sin", "cos", "tan", "exp", "sqrt", "log"}
    names.update({n: sp.Symbol(n) for n in found - names.keys()})
    return parse_expr(text.replace("^", "**"), local_dict=names)


def _sides(row: str, symbols):
    assert row.count("=") == 1, row
    lhs, rhs = row.split("=")
    return _read(lhs, symbols), _read(rhs, symbols)


def _form_symbols(form):
    if form.kind == "first_order":
        return (*form.x, *form.u, *form.params.values())
    return (*form.q, *form.dq, *form.ddq, *form.u, *form.params.values())


def _built_in(label):
    return FurutaPendulum(full=True) if label == "furuta-full" else get_model(label)


@pytest.mark.parametrize("label", [*MODELS, "furuta-full"])
def test_text_parses_back_to_the_symbolic_form(label):
    model = _built_in(label)
    form = symbolic_form(model)
    rows = equations_text(model)
    symbols = _form_symbols(form)
    if form.kind == "first_order":
        assert len(rows) == len(form.x)
        for row, (state, derivative) in zip(rows, form.equations()):
            lhs, rhs = row.split(" = ")
            assert lhs == f"d{state.name}/dt"
            assert sp.simplify(_read(rhs, symbols) - derivative) == 0, row
        return
    equations = form.equations()
    assert len(rows) == len(equations) == len(form.q)
    for row, eq, acceleration in zip(rows, equations, form.ddq):
        lhs, rhs = _sides(row, symbols)
        assert sp.simplify((lhs - rhs) - (eq.lhs - eq.rhs)) == 0, row
        assert acceleration.name in row  # dd-names, as the hand texts wrote them


@pytest.mark.parametrize("path", FILES, ids=[p.name for p in FILES])
def test_model_file_text_parses_back_to_its_derivation(path):
    """A file's Lagrangian rows are M(q) ddq = F; a first-order file's rows its derivatives."""
    from sympy.physics.mechanics import dynamicsymbols

    model = load_model(path)
    rows = equations_text(model)
    derivation = getattr(model, "derivation", None)
    if derivation is None:
        system = model.system
        for row, state, f in zip(rows, system.states, system.derivatives, strict=True):
            lhs, rhs = row.split(" = ")
            assert lhs == f"d{state}/dt"
            assert sp.simplify(_read(rhs, f.free_symbols) - f) == 0, row
        return
    t = dynamicsymbols._t
    plain, names = {}, set()
    for q in derivation.coordinates:
        n = q.func.__name__
        plain.update({q.diff(t, 2): sp.Symbol("dd" + n), q.diff(t): sp.Symbol("d" + n),
                      q: sp.Symbol(n)})
    M, F = derivation.mass_matrix.xreplace(plain), derivation.forcing.xreplace(plain)
    ddq = sp.Matrix([plain[q.diff(t, 2)] for q in derivation.coordinates])
    names = (*M.free_symbols, *F.free_symbols, *ddq)
    residual = M * ddq - F
    assert len(rows) == len(derivation.coordinates)
    for row, expected in zip(rows, residual):
        lhs, rhs = _sides(row, names)
        assert sp.simplify(lhs - rhs - expected) == 0, row


def test_textbook_equations_by_hand():
    """m l^2 ddth + b dth + m g l sin th = tau (pendulum), m ddx + c dx + k x = F (spring)."""
    m, l, b, g, th, dth, ddth, tau = sp.symbols("m l b g th dth ddth tau", real=True)
    (row,) = equations_text(get_model("pendulum"))
    lhs, rhs = _sides(row, (m, l, b, g, th, dth, ddth, tau))
    assert sp.simplify(lhs - (m * l**2 * ddth + b * dth + m * g * l * sp.sin(th))) == 0
    assert rhs == tau
    assert "^" in row and "**" not in row and "sin(th)" in row

    m, c, k, x, dx, ddx, F = sp.symbols("m c k x dx ddx F", real=True)
    (row,) = equations_text(get_model("mass_spring_damper"))
    lhs, rhs = _sides(row, (m, c, k, x, dx, ddx, F))
    assert sp.simplify(lhs - (m * ddx + c * dx + k * x)) == 0 and rhs == F
    assert row == "m*ddx + c*dx + k*x = F"  # one line, * for products, inertia first


@pytest.mark.parametrize("label", [*MODELS, "furuta-full"])
def test_rows_match_the_latex_rows(label):
    """Same source, same rows: one text line per LaTeX line, no unicode."""
    model = _built_in(label)
    rows = equations_text(model)
    assert len(rows) == len(equations_latex(model))
    assert all(row.isascii() and "\n" not in row and "**" not in row for row in rows)


def test_a_model_without_a_symbolic_source_keeps_its_own_text():
    class Own(Model):
        name = "own"
        description = "a user's model"
        equations = "dx/dt = -a x, typed by its author."
        state_names = ("x",)
        state_units = ("m",)
        parameters = (Parameter("a", 1.0, "1/s", "rate"),)
        default_x0 = (1.0,)

        def rhs(self, t, x, u=None):
            return -self.params["a"] * x

    assert equations_text(Own()) is None
    assert equations_paragraphs(Own()) == ["dx/dt = -a x, typed by its author."]


def test_show_prints_the_derived_equations_then_the_notes(capsys):
    assert cli.main(["show", "furuta"]) == 0
    out = capsys.readouterr().out
    shown = out.split("\nequations:\n", 1)[1]
    joined = " ".join(shown.split())
    for row in equations_text(get_model("furuta")):
        assert " ".join(row.split()) in joined
    assert joined.index("ddth0") < joined.index("arm angle") < joined.index("pulse")
    # the hand-typed equations are gone: each equation appears once
    assert joined.count("= tau") == 1 and joined.count("= 0") == 1


def test_show_of_a_model_file_prints_its_derived_equations(capsys):
    path = next(p for p in FILES if getattr(load_model(p), "derivation", None) is not None)
    assert cli.main(["show", str(path)]) == 0
    out = capsys.readouterr().out
    first = equations_text(load_model(path))[0]
    assert " ".join(first.split()) in " ".join(out.split("\nequations:\n", 1)[1].split())
