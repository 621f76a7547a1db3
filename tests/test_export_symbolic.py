"""export-m and compare --octave for models derived from a Lagrangian (issue 5 with issue 4).

The models come from `dynalab.symbolic.from_lagrangian` (built here) and from the TOML
model files in ``examples/models``. Each is exported, all exported scenarios are run by a
single octave-cli call, and each Octave CSV is compared with dynalab's run of the same
scenario through dynalab's dense output. dynalab's ode45 takes Octave 7.3's steps, so the
runs differ only by the round-off of the right-hand sides (Octave's backslash on the
printed M and F vs dynalab's generated LDL solve): about 1e-14 for these non-chaotic runs.
"""

from __future__ import annotations

import os
import re

import numpy as np
import pytest

sp = pytest.importorskip("sympy")
from sympy.physics.mechanics import dynamicsymbols  # noqa: E402

from dynalab import signals  # noqa: E402
from dynalab.cli import main  # noqa: E402
from dynalab.compare import compare_result, read_results  # noqa: E402
from dynalab.export_m import ExportError, export_m, octave_number  # noqa: E402
from dynalab.models import get_model  # noqa: E402
from dynalab.symbolic import from_lagrangian, load_model  # noqa: E402
from helpers import assert_plain_matlab, export_and_run  # noqa: E402
from helpers import dynalab_run as _dynalab_run  # noqa: E402

HERE = os.path.dirname(os.path.abspath(__file__))
EXAMPLES = os.path.join(os.path.dirname(HERE), "examples", "models")
T = dynamicsymbols._t


def _cartpole():
    """Cart-pole with a force on the cart, a time-dependent push on the pole, friction.

    Its names clash with the exported code on purpose: the cart position is ``x`` (the
    state vector's name), its velocity ``dx`` (the result), the cart mass ``M`` and the
    input ``F`` (the mass matrix and the forcing).
    """
    x, th = dynamicsymbols("x th")
    M, m, l, g, bc, bp = sp.symbols("M m l g bc bp", positive=True)
    F = sp.Symbol("F")
    dx, dth = x.diff(T), th.diff(T)
    vx, vy = dx + l * sp.cos(th) * dth, -l * sp.sin(th) * dth
    L = M * dx**2 / 2 + m * (vx**2 + vy**2) / 2 - m * g * l * sp.cos(th)
    return from_lagrangian(
        L, [x, th], params={M: (1.0, "kg"), m: (0.1, "kg"), l: (0.5, "m"), g: 9.81,
                            bc: 0.1, bp: 0.05},
        inputs=[F], forces=[F, 0.01 * sp.sin(3 * T)], dissipation=(bc * dx**2 + bp * dth**2) / 2,
        name="cart-pole", coordinate_units=("m", "rad"), input_units=("N",),
        x0=[0.0, 0.2, 0.0, 0.0])


def _double_pendulum():
    """Double pendulum (absolute angles), moderate amplitude: regular, not chaotic."""
    th1, th2 = dynamicsymbols("th1 th2")
    m1, m2, l1, l2, g = sp.symbols("m1 m2 l1 l2 g", positive=True)
    w1, w2 = th1.diff(T), th2.diff(T)
    T_ = (m1 + m2) * l1**2 * w1**2 / 2 + m2 * l2**2 * w2**2 / 2 \
        + m2 * l1 * l2 * w1 * w2 * sp.cos(th1 - th2)
    V = -(m1 + m2) * g * l1 * sp.cos(th1) - m2 * g * l2 * sp.cos(th2)
    return from_lagrangian(T_ - V, [th1, th2], params={m1: 1.0, m2: 0.5, l1: 1.0, l2: 0.7,
                                                       g: 9.81},
                           name="double_pendulum_l", x0=[0.4, -0.3, 0.0, 0.0])


def _odd_names():
    """A forced oscillator whose names are Octave words: coordinate ``u``, parameters
    ``pi``, ``end`` and ``phi`` (the chirp input's own variable), input ``tau``."""
    q = dynamicsymbols("u")
    mass, stiff, phi, tau = sp.symbols("pi end phi tau")
    dq = q.diff(T)
    return from_lagrangian(mass * dq**2 / 2 - stiff * q**2 / 2, [q],
                           params={mass: 2.0, stiff: 8.0, phi: 0.3}, inputs=[tau],
                           forces=[tau], dissipation=phi * dq**2 / 2, name="odd_names",
                           x0=[1.0, 0.0])


def _toml(name, **params):
    return get_model(os.path.join(EXAMPLES, name + ".toml"), **params)


# name: (model, scenario keywords for export_m/simulate, bound on max_rel_diff)
CASES = {
    "damped": (_toml("damped_pendulum"), {}, 1e-12),
    "damped_sine": (_toml("damped_pendulum"), {"u": "0.5*sin(t)", "tspan": (0, 8)}, 1e-12),
    "spring": (_toml("spring_pendulum"), {}, 1e-11),
    "spring_damped": (_toml("spring_pendulum", c=0.5, k=25.0),
                      {"u": signals.sine(2.0, 0.7), "tspan": (0, 8), "solver": "ode23"}, 1e-11),
    # the upright pole under feedback: round-off grows a little (4.5e-12 measured)
    "cartpole_l": (_cartpole(), {"u": "-2*x - 3*dx + 20*th + 4*dth", "tspan": (0, 6)}, 1e-10),
    "double_l": (_double_pendulum(), {"tspan": (0, 6)}, 1e-11),
    "odd_names": (_odd_names(), {"u": signals.chirp(0.1, 1.0, 5.0), "tspan": (0, 5)}, 1e-12),
}


@pytest.fixture(scope="module")
def exported(tmp_path_factory, requires_octave):
    return export_and_run(CASES, tmp_path_factory.mktemp("export_symbolic"), requires_octave)


@pytest.mark.parametrize("name", list(CASES))
def test_exported_run_agrees_with_dynalab(exported, name):
    model, scenario, bound = CASES[name]
    t, x = read_results(exported / f"{name}_octave.csv", model)
    res = _dynalab_run(model, scenario)
    assert len(t) == res.stats.nsteps + 1  # the same steps: Octave 7.3 returns one row per step
    cmp = compare_result(res, t, x, "octave")
    assert cmp.max_rel_diff < bound, cmp.table()
    assert np.ptp(x, axis=0).max() > 0.1  # the runs move


@pytest.mark.parametrize("name", list(CASES))
def test_files_are_plain_matlab_syntax(tmp_path, name):
    model, scenario, _ = CASES[name]
    files = export_m(model, tmp_path, name=name, **scenario)
    for path in (files.rhs, files.run):
        assert_plain_matlab(path, also_forbidden=r"\.\*|\./|\.\^")  # scalar operators only
    rhs = open(files.rhs).read()
    assert rhs.startswith(f"function dx = {name}_rhs(t, x)\n")
    for p in model.parameters:  # every parameter with its value, under its name or name_
        assert re.search(rf"^{p.name}_* = {re.escape(octave_number(model.params[p.name]))};",
                         rhs, re.M), p.name
    assert "dx = [dq; ddq];" in rhs and re.search(r"^ddq = M_* \\ F_*;$", rhs, re.M)


def test_spring_pendulum_file_reads_well(tmp_path):
    rhs = open(export_m(_toml("spring_pendulum"), tmp_path).rhs).read()
    for piece in ("m = 1;     % mass [kg]", "r = x(1);", "dth = x(4);", "F = u(1);",
                  "dq = [dr; dth];", "M = [m, 0;\n     0, m*r^2];",
                  "F_ = [F - c*dr + dth^2*m*r + g*m*cos(th) - k*r + k*r0;",
                  "ddq = M \\ F_;"):
        assert piece in rhs, piece


def test_clashing_names_are_renamed(tmp_path):
    rhs = open(export_m(_cartpole(), tmp_path).rhs).read()  # name "cart-pole" -> cart_pole
    assert os.path.basename(tmp_path / "cart_pole_rhs.m") in os.listdir(tmp_path)
    for piece in ("x_ = x(1);", "dx_ = x(3);", "F = u(1);", "M = 1;", "dq = [dx_; dth];",
                  "M_ = [", "F_ = [", "ddq = M_ \\ F_;", "sin(3*t)"):
        assert piece in rhs, piece
    odd = open(export_m(_odd_names(), tmp_path, u=signals.chirp(0.1, 1.0, 5.0)).rhs).read()
    for piece in ("pi_ = 2;", "end_ = 8;", "phi_ = 0.3;", "u_ = x(1);", "du = x(2);",
                  "tau = u(1);"):
        assert piece in odd, piece


def test_parameter_overrides_and_determinism(tmp_path):
    model = load_model(os.path.join(EXAMPLES, "damped_pendulum.toml"))
    a = open(export_m(model, tmp_path / "a").rhs).read()
    assert a == open(export_m(model, tmp_path / "b").rhs).read()
    changed = open(export_m(model.with_params(b=0.1 * 3), tmp_path / "c").rhs).read()
    assert "b = 0.30000000000000004;" in changed  # the current value, exactly


def test_unexportable_models_are_refused_in_one_line(tmp_path, capsys):
    th = dynamicsymbols("θ")  # a valid Python name, not an Octave one
    m = sp.Symbol("m", positive=True)
    model = from_lagrangian(m * th.diff(T) ** 2 / 2 - m * th**2 / 2, [th], params={m: 1.0},
                            name="greek")
    with pytest.raises(ExportError, match="not an Octave identifier") as info:
        export_m(model, tmp_path / "g")
    assert "\n" not in str(info.value) and "θ" in str(info.value)
    assert not os.path.exists(tmp_path / "g")  # nothing half written

    class Changed(type(_toml("damped_pendulum"))):  # a subclass may change the equations
        pass

    with pytest.raises(ExportError, match="no Octave form of its equations"):
        export_m(Changed(), tmp_path)


@pytest.mark.requires_octave
def test_cli_export_and_compare_on_a_model_file(tmp_path, capsys):
    toml = os.path.join(EXAMPLES, "damped_pendulum.toml")
    assert main(["export-m", toml, "--out", str(tmp_path / "exp")]) == 0
    assert {"damped_pendulum_rhs.m", "damped_pendulum_run.m"} <= set(os.listdir(tmp_path / "exp"))
    out = tmp_path / "cmp"
    code = main(["compare", os.path.join(EXAMPLES, "spring_pendulum.toml"), "--octave",
                 "--out", str(out), "--t", "0,5", "--u", "0.3*cos(2*t)"])
    text = capsys.readouterr().out
    assert code == 0, text
    import json

    data = json.loads((out / "compare.json").read_text())
    assert data["model"] == "spring_pendulum" and data["reference"].startswith("GNU Octave")
    assert set(data["max_abs_diff"]) == {"r", "th", "dr", "dth"}
    assert data["n_points"] > 20 and data["max_rel_diff"] < 1e-12
    assert "max_rel_diff" in text and (out / "compare.png").is_file()
