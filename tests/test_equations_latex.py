"""`dynalab.symbolic.equations_latex`: every model's equations as LaTeX, from its sympy source.

References: the textbook equations written by hand for the pendulum and the
mass-spring-damper; the vendored KaTeX (run in Node.js) for "every string
renders"; the structure of each model (one equation per coordinate or state,
every coordinate's second derivative, every state's first derivative).
"""

from __future__ import annotations

import json
import re
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

sp = pytest.importorskip("sympy")

from dynalab.models import FurutaPendulum, Model, Parameter, get_model  # noqa: E402
from dynalab.models.registry import MODELS  # noqa: E402
from dynalab.symbolic import equations_latex, from_equations, load_model  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
KATEX = ROOT / "src" / "dynalab" / "lab" / "static" / "vendor" / "katex" / "katex.min.js"
FILES = sorted((ROOT / "examples" / "models").glob("*.toml"))


LABELS = [*MODELS, "furuta-full", *(path.name for path in FILES)]


def _make(label):
    """The model a label names: built-in, the full Furuta pendulum, or an example file."""
    if label == "furuta-full":
        return FurutaPendulum(full=True)
    if label.endswith(".toml"):
        return load_model(ROOT / "examples" / "models" / label)
    return get_model(label)


GREEK = {"alpha", "beta", "gamma", "delta", "theta", "mu", "nu", "rho", "sigma", "tau"}


def _latex_name(name: str) -> str:
    """How a name should print, by the rule written out: ``th`` angles as theta, Greek names
    and single letters as sympy prints them, multi-letter words as one italic word."""
    if re.fullmatch(r"th\d*", name):
        name = "theta" + name[2:]
    word = re.fullmatch(r"([A-Za-z]+)(\d*)", name)
    if word and len(word.group(1)) > 1 and word.group(1) not in GREEK:
        return rf"\mathit{{{word.group(1)}}}" + (f"_{{{word.group(2)}}}" if word.group(2) else "")
    return sp.latex(sp.Symbol(name))


def test_names_print_as_symbols():
    cartpole = equations_latex(get_model("cartpole"))
    assert cartpole[0].startswith(r"\left(\mathit{mc} + \mathit{mp}\right) \ddot{x} + ")
    assert r"\mathit{lc}_{2}" in equations_latex(get_model("scara"))[0]
    assert equations_latex(get_model("dc_motor"))[0] == r"\dot{\theta} = w"


def test_textbook_equations_by_hand():
    """m l^2 ddth + b dth + m g l sin th = tau and m ddx + c dx + k x = F (sympy's factor order)."""
    assert equations_latex(get_model("pendulum")) == [
        r"l^{2} m \ddot{\theta} + b \dot{\theta} + g l m \sin{\left(\theta \right)} = \tau"]
    assert equations_latex(get_model("mass_spring_damper")) == [r"m \ddot{x} + c \dot{x} + k x = F"]


@pytest.mark.parametrize("label", LABELS)
def test_one_equation_per_coordinate_or_state_with_its_derivative(label):
    model = _make(label)
    rows = equations_latex(model)
    mechanical = hasattr(model, "coordinates") and model.coordinates
    names = model.coordinates if mechanical else model.state_names
    assert len(rows) == len(names)
    for row, name in zip(rows, names):
        assert row.count("=") == 1, row
        base = _latex_name(name)
        if mechanical:  # every coordinate's acceleration appears (sympy: \ddot{\theta}_{1})
            head, _, sub = base.partition("_")
            assert any(rf"\ddot{{{head}}}{'_' + sub if sub else ''}" in r for r in rows), rows
        else:
            assert row.startswith(rf"\dot{{{base}}} = "), row
    for p in model.parameters:
        used = any(p.name in str(s) for s in _free_names(model))
        if used:
            assert any(_latex_name(p.name) in r for r in rows), (p.name, rows)


def _free_names(model):
    """Names in the model's symbolic source (to know which parameters the equations use)."""
    from dynalab.models.symbolic_forms import symbolic_form

    form = symbolic_form(model)
    if form is not None:
        exprs = form.derivatives if form.kind == "first_order" else (
            form.kinetic, form.potential, form.dissipation, form.power)
    elif hasattr(model, "derivation"):
        exprs = (*model.derivation.mass_matrix, *model.derivation.forcing)
    else:
        exprs = model.system.derivatives
    return set().union(*(sp.sympify(e).free_symbols for e in exprs))


def test_the_full_furuta_option_reaches_the_equations():
    paper, full = equations_latex(FurutaPendulum()), equations_latex(FurutaPendulum(full=True))
    assert r"I_{1} \sin^{2}" not in paper[0]
    assert r"I_{1} \sin^{2}" in full[0]


def test_first_order_lines_follow_the_given_expressions():
    a, b, x, y = sp.symbols("a b x y")
    model = from_equations({"x": a * x - b * x * y, "y": b * x * y - y},
                           params={"a": 1.0, "b": 0.5})
    assert equations_latex(model) == [rf"\dot{{x}} = {sp.latex(a * x - b * x * y)}",
                                      rf"\dot{{y}} = {sp.latex(b * x * y - y)}"]


def test_a_model_without_symbolic_source_gives_none():
    class Decay(Model):
        name = "decay"
        description = "exponential decay"
        equations = "dx/dt = -k x"
        state_names = ("x",)
        state_units = ("1",)
        parameters = (Parameter("k", 1.0, "1/s", "rate"),)

        def rhs(self, t, x, u):
            return np.array([-self.params["k"] * x[0]])

    assert equations_latex(Decay()) is None


@pytest.mark.skipif(shutil.which("node") is None, reason="Node.js is not installed")
def test_every_string_renders_in_the_vendored_katex():
    rows = [r for label in LABELS for r in equations_latex(_make(label))]
    script = (
        "const katex = require(process.argv[1]);"
        "const rows = JSON.parse(require('fs').readFileSync(0, 'utf8'));"
        "const bad = [];"
        "for (const r of rows) { try { katex.renderToString(r, {throwOnError: true, displayMode: false}); }"
        " catch (e) { bad.push(r + ': ' + e.message); } }"
        "console.log(JSON.stringify({n: rows.length, bad}));"
    )
    done = subprocess.run(["node", "-e", script, str(KATEX)], input=json.dumps(rows),
                          capture_output=True, text=True, timeout=60, check=True)
    report = json.loads(done.stdout)
    assert report == {"n": len(rows), "bad": []}
