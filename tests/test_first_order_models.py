"""First-order models (issue 12): ``[states]`` model files and `from_equations`.

References: the same systems written by hand as plain Python right-hand sides given to
`dynalab.ode45` (the same solver, so the same steps; values equal to round-off, the
generated code hoists parameter terms), closed forms (the RLC step response, a linear
first-order lag), a first integral (Lotka-Volterra), GNU Octave running the files of
``dynalab export-m``, the loop that calls the right-hand side instead of inlining the
kernel (bit for bit) and each variant's own run for a sweep (bit for bit).
"""

from __future__ import annotations

import json
import math
import os

import numpy as np
import pytest

sp = pytest.importorskip("sympy")

import dynalab  # noqa: E402
from dynalab.cli import main  # noqa: E402
from dynalab.compare import compare_result, read_results  # noqa: E402
from dynalab.export_m import export_m, octave_number  # noqa: E402
from dynalab.models import get_model  # noqa: E402
from dynalab.signals import as_input  # noqa: E402
from dynalab.solvers import fast  # noqa: E402
from dynalab.solvers.ode45 import ODE45  # noqa: E402
from dynalab.symbolic import FirstOrderModel, from_equations, parse_model_text  # noqa: E402
from helpers import assert_plain_matlab, export_and_run  # noqa: E402
from helpers import dynalab_run as _dynalab_run  # noqa: E402

HERE = os.path.dirname(os.path.abspath(__file__))
EXAMPLES = os.path.join(os.path.dirname(HERE), "examples", "models")
RLC = os.path.join(EXAMPLES, "rlc_circuit.toml")
SIR = os.path.join(EXAMPLES, "sir_epidemic.toml")
PREY = os.path.join(EXAMPLES, "predator_prey.toml")


def _plain_rlc(v=1.0, R=10.0, L=0.5, C=0.01):
    def f(t, x):
        i, q = x
        return [(v - R * i - q / C) / L, i]
    return f


def _plain_sir(nu=0.0, beta=0.3, gamma=0.1, N=1000.0):
    def f(t, x):
        S, I, R = x
        return [-beta * S * I / N - nu * S, beta * S * I / N - gamma * I, gamma * I + nu * S]
    return f


def _plain_prey(a=1.1, b=0.4, c=0.4, d=0.1):
    def f(t, x):
        prey, pred = x
        return [a * prey - b * prey * pred, d * prey * pred - c * pred]
    return f


# file, overrides, input, plain rhs, tspan
PLAIN = {
    "rlc": (RLC, {}, None, _plain_rlc(), (0, 1)),
    "rlc_low_R": (RLC, {"R": 2.0}, [5.0], _plain_rlc(v=5.0, R=2.0), (0, 2)),
    "sir": (SIR, {}, None, _plain_sir(), (0, 160)),
    "sir_vaccine": (SIR, {"beta": 0.25}, [0.01], _plain_sir(nu=0.01, beta=0.25), (0, 160)),
    "prey": (PREY, {}, None, _plain_prey(), (0, 30)),
}


@pytest.mark.parametrize("name", PLAIN)
def test_examples_equal_a_plain_python_rhs(name):
    path, overrides, u, f, tspan = PLAIN[name]
    model = get_model(path, **overrides)
    assert isinstance(model, FirstOrderModel) and model.has_kernel
    res = dynalab.simulate(model, tspan, u=u)
    ref = dynalab.ode45(f, tspan, model.default_x0)
    assert res.stats == ref.stats  # the same steps
    # round-off of the hoisted constants moves the step sizes by ~1e-13 (measured 2e-13)
    assert np.abs(res.t - ref.t).max() <= 1e-12 * tspan[1]
    scale = np.abs(ref.y).max()
    assert np.abs(res.x - ref.y).max() <= 1e-11 * scale  # measured 1.3e-12 (prey, 30 s)
    assert np.ptp(res.x, axis=0).max() > 0.01 * scale.max()  # the run moves


def test_rlc_step_response_equals_its_closed_form():
    model = get_model(RLC)
    assert model.state_names == ("i", "q") and model.state_units == ("A", "C")
    assert model.input_names == ("v",) and model.input_units == ("V",)
    assert model.default_u.tolist() == [1.0] and model.default_x0.tolist() == [0.0, 0.0]
    assert model.output_names == ("vC", "vR", "P") and model.output_units == ("V", "V", "W")
    R, L, C, V = 10.0, 0.5, 0.01, 1.0
    alpha, wd = R / (2 * L), math.sqrt(1 / (L * C) - (R / (2 * L)) ** 2)  # 10 1/s, 10 rad/s
    opts = dynalab.odeset(RelTol=1e-10, AbsTol=1e-13)
    res = dynalab.simulate(model, (0, 1), options=opts)
    t = res.t
    decay = np.exp(-alpha * t)
    q = C * V * (1 - decay * (np.cos(wd * t) + alpha / wd * np.sin(wd * t)))
    i = C * V * (alpha**2 + wd**2) / wd * decay * np.sin(wd * t)
    assert np.abs(res.x[:, 0] - i).max() < 1e-10  # i peaks at 0.064 A
    assert np.abs(res.x[:, 1] - q).max() < 1e-11
    y = model.outputs(res)
    assert y.shape == (len(t), 3)
    np.testing.assert_allclose(y[:, 0], res.x[:, 1] / C, rtol=1e-15)  # vC = q/C
    assert np.abs(y[:, 0] - q / C).max() < 1e-9
    np.testing.assert_array_equal(y[:, 2], res.x[:, 0] * 1.0)  # P = v i


def test_linear_lag_from_equations_equals_its_closed_form():
    x, u, a, b = sp.symbols("x u a b")
    model = from_equations({x: -a * x + b * u}, params={a: (2.0, "1/s"), b: (3.0, "m/s/V")},
                           inputs=[u], name="lag", state_units=["m"], input_units=["V"],
                           x0=[1.5], outputs={"rate": (-a * x + b * u, "m/s")})
    assert model.has_kernel and model.state_units == ("m",)
    opts = dynalab.odeset(RelTol=1e-10, AbsTol=1e-12)
    res = dynalab.simulate(model, (0, 4), u=[0.5], options=opts)
    exact = 1.5 * np.exp(-2 * res.t) + 0.75 * (1 - np.exp(-2 * res.t))
    assert np.abs(res.x[:, 0] - exact).max() < 1e-10
    rate = model.outputs(res.x, [0.5])[:, 0]
    np.testing.assert_allclose(rate, -2 * (1.5 - 0.75) * np.exp(-2 * res.t), atol=1e-9)
    # with_params and overrides as for the built-in models
    fast_lag = model.with_params(a=4.0)
    assert fast_lag.params["a"] == 4.0 and model.params["a"] == 2.0
    assert fast_lag.rhs(0.0, [1.0], [0.0]).tolist() == [-4.0]


def test_first_integral_of_predator_prey_is_kept():
    model = get_model(PREY)
    assert model.n_inputs == 0
    res = dynalab.simulate(model, (0, 30), options=dynalab.odeset(RelTol=1e-9, AbsTol=1e-12))
    V = model.outputs(res)[:, 0]
    a, b, c, d = 1.1, 0.4, 0.4, 0.1
    prey, pred = res.x.T
    np.testing.assert_allclose(V, d * prey - c * np.log(prey) + b * pred - a * np.log(pred),
                               rtol=1e-14)
    assert np.ptp(V) < 1e-8 and np.ptp(prey) > 5  # a few cycles, V constant


def test_sir_keeps_the_population():
    model = get_model(SIR)
    res = dynalab.simulate(model, (0, 160), u=[0.01])
    np.testing.assert_allclose(res.x.sum(axis=1), 1000.0, rtol=1e-13)
    infected, reff = model.outputs(res).T
    np.testing.assert_allclose(infected, res.x[:, 1] / 10, rtol=1e-15)
    assert reff[0] == pytest.approx(0.3 * 999 / (0.1 * 1000))


@pytest.mark.parametrize("path", [RLC, SIR, PREY])
def test_kernel_is_inlined_and_gives_the_numbers_of_rhs(path, monkeypatch):
    model = get_model(path)
    c = model.kernel_constants()
    rng = np.random.default_rng(7)
    for _ in range(30):
        x = rng.uniform(0.1, 20, model.n_states)
        u = rng.uniform(0, 2, model.n_inputs)
        got = type(model).kernel(x.tolist(), u.tolist(), c, math)
        np.testing.assert_array_equal(got, model.rhs(0.0, x, u))
    res = dynalab.simulate(model, (0, 5))
    assert res.solution.loop == "scalar-kernel"  # pasted into the loop
    called = fast.integrate_scalar(ODE45, model.scalar_rhs(as_input(model.default_u,
                                                                     model.n_inputs)),
                                   (0, 5), model.default_x0)
    assert res.stats == called.stats
    np.testing.assert_array_equal(res.t, called.t)
    np.testing.assert_array_equal(res.x, called.y)


def test_sweep_over_a_parameter_is_vectorised_and_equals_single_runs():
    model = get_model(RLC)
    resistances = np.linspace(1.0, 30.0, 9)
    batch = dynalab.sweep(model, (0, 1), params={"R": resistances})
    assert batch.vectorised
    for k in (0, 4, 8):
        single = dynalab.simulate(model.with_params(R=resistances[k]), (0, 1))
        assert batch[k].stats == single.stats
        np.testing.assert_array_equal(batch[k].t, single.t)
        np.testing.assert_array_equal(batch[k].x, single.x)


def test_explicit_time_runs_without_a_kernel():
    text = open(RLC).read().replace('"(v - R*i - q/C)/L"', '"(v*cos(5*t) - R*i - q/C)/L"')
    model = parse_model_text(text, "forced.toml")
    assert not model.has_kernel
    res = dynalab.simulate(model, (0, 1))

    def f(t, x):
        i, q = x
        return [(math.cos(5 * t) - 10 * i - q / 0.01) / 0.5, i]

    ref = dynalab.ode45(f, (0, 1), [0.0, 0.0])
    assert res.stats == ref.stats
    assert np.abs(res.x - ref.y).max() <= 1e-11 * np.abs(ref.y).max()


def test_outputs_api_shapes_and_errors():
    model = get_model(RLC)
    one = model.outputs([0.1, 0.002], [2.0])
    np.testing.assert_allclose(one, [0.2, 1.0, 0.2])
    assert model.outputs(np.zeros((4, 2))).shape == (4, 3)
    with pytest.raises(ValueError, match=r"x must have shape \(2,\)"):
        model.outputs([1.0, 2.0, 3.0])
    with pytest.raises(ValueError, match="u must have shape"):
        model.outputs(np.zeros((4, 2)), np.zeros((3, 1)))


def test_from_equations_refuses_bad_arguments_clearly():
    x, k, z = sp.symbols("x k z")
    with pytest.raises(ValueError, match="symbol 'z' is neither a state"):
        from_equations({x: -k * x + z}, params={k: 1.0})
    with pytest.raises(TypeError, match="got a string"):
        from_equations({x: "-k*x"}, params={k: 1.0})
    with pytest.raises(ValueError, match="'x' is used twice"):
        from_equations({x: -k * x}, params={k: 1.0, "x": 2.0})
    with pytest.raises(ValueError, match="reserved"):
        from_equations({sp.Symbol("rhs"): -k}, params={k: 1.0})
    with pytest.raises(ValueError, match="give at least one state"):
        from_equations({}, params={})


# -- hostile and mistaken files ----------------------------------------------------------

BASE = open(RLC).read()


def _line_of(text, fragment):
    return next(n for n, line in enumerate(text.splitlines(), 1) if fragment in line)


@pytest.mark.parametrize("old, new, fragment, words", [
    ('"(v - R*i - q/C)/L"', '"(v - R*i - q/C)/L + k"', "i = {", ["states.i", "unknown name 'k'"]),
    ('derivative = "i", ', "", "q = {", ["states.q", "give its derivative dq/dt"]),
    ('L = { value', 'i = { value', "i = { value", ["parameters.i", "already used (a state)"]),
    ("loop current", "loop\\u0007current", "i = {", ["states.i", "control character U+0007"]),
    ("loop current", "loop\\u2028current", "i = {", ["states.i", "control character U+2028"]),
    ('"q/C"', '"__import__(\'os\').system(\'x\')"', "vC = {", ["outputs.vC", "__import__"]),
    ('"i"', '"i.real"', "q = {", ["states.q", "attribute access"]),
    ('derivative = "i"', 'derivative = "i", initial = 0', "q = {", ["states.q", "unknown field"]),
    ('R = { value', 'outputs = { value', "outputs = {", ["parameters.outputs", "reserved"]),
    ("x0 = [0.0, 0.0]", "x0 = [0.0]", "x0 =", ["x0", "expected 2 numbers (i, q)"]),
    ('q = { unit = "C", derivative = "i", description = "charge of the capacitor" }', 'q = "i"',
     'q = "i"', ["states.q", "expected { derivative"]),
])
def test_bad_state_files_are_one_line_naming_file_line_and_key(tmp_path, old, new, fragment,
                                                               words):
    assert old in BASE
    text = BASE.replace(old, new)
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(ValueError) as info:
        get_model(str(path))
    message = str(info.value)
    assert "\n" not in message
    assert message.startswith(f"{path}, line {_line_of(text, fragment)}: "), message
    for word in words:
        assert word in message, message


def test_duplicate_state_is_refused_by_toml_with_its_line(tmp_path):
    path = tmp_path / "dup.toml"
    text = BASE.replace("[inputs]", 'q = { derivative = "-q" }\n\n[inputs]')
    path.write_text(text)
    line = _line_of(text, 'q = { derivative = "-q" }')
    with pytest.raises(ValueError, match=rf"dup.toml: not valid TOML: .*line {line}\b"):
        get_model(str(path))


@pytest.mark.parametrize("extra, label", [
    ('kinetic = "m*dth^2/2"\n', "kinetic"),
    ('potential = "q^2"\n', "potential"),
])
def test_states_mixed_with_a_lagrangian_is_refused(tmp_path, extra, label, capsys):
    path = tmp_path / "mixed.toml"
    path.write_text(extra + BASE)
    assert main(["show", str(path)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "mixed.toml, line 1" in err
    assert f"{label}: a model file with [states]" in err and "Lagrangian model file" in err
    path.write_text(BASE + '\n[coordinates]\nth = "rad"\n')
    with pytest.raises(ValueError, match=r"line \d+: coordinates: a model file with \[states\]"):
        get_model(str(path))


def test_top_level_key_after_a_table_says_where_it_belongs(tmp_path):
    from test_model_files import GOOD

    lagrangian = GOOD.replace("x0 = [0.5, 0.0]\n", "") + "x0 = [0.5, 0.0]\n"
    with pytest.raises(ValueError) as info:
        parse_model_text(lagrangian, "pend.toml")
    message = str(info.value)
    line = len(lagrangian.splitlines())
    assert message.startswith(f"pend.toml, line {line}: forces.x0: 'x0' is a top-level key: "
                              "move it above [coordinates]"), message
    assert "not a coordinate" not in message
    first_order = BASE.replace('description = "series RLC circuit driven by a source voltage"',
                               "") + 'description = "RLC"\n'
    with pytest.raises(ValueError, match=r"outputs.description: 'description' is a top-level "
                                         r"key: move it above \[states\]"):
        parse_model_text(first_order, "rlc.toml")


def test_a_refused_file_is_never_executed(tmp_path):
    marker = tmp_path / "hacked"
    payload = f"__import__('pathlib').Path({str(marker)!r}).touch()".replace('"', "'")
    with pytest.raises(ValueError, match="line"):
        parse_model_text(BASE.replace('"i"', '"' + payload + '"'), "evil.toml")
    assert not marker.exists()


# -- GNU Octave ----------------------------------------------------------------------------

def _time_forced():
    x, y, w, k = sp.symbols("x y w k")
    t = sp.Symbol("t")
    return from_equations({x: y, y: -k * x - 0.2 * y + sp.sin(w * t)},
                          params={w: 1.3, k: 4.0}, name="forced-osc", x0=[1.0, 0.0])


# measured max_rel_diff vs Octave 7.3: 0.8e-15 to 4e-15 (the same steps, rhs round-off only)
CASES = {
    "rlc": (get_model(RLC), {"tspan": (0, 1)}, 1e-13),
    "rlc_sine": (get_model(RLC, R=2.0), {"u": "sin(10*t)", "tspan": (0, 2)}, 1e-13),
    "sir": (get_model(SIR), {"u": [0.01], "tspan": (0, 160)}, 1e-13),
    "prey": (get_model(PREY), {"tspan": (0, 30), "solver": "ode23"}, 1e-13),
    "forced_osc": (_time_forced(), {"tspan": (0, 10)}, 1e-13),
}


@pytest.fixture(scope="module")
def exported(tmp_path_factory, requires_octave):
    return export_and_run(CASES, tmp_path_factory.mktemp("export_first_order"), requires_octave)


@pytest.mark.parametrize("name", list(CASES))
def test_exported_run_agrees_with_dynalab(exported, name):
    model, scenario, bound = CASES[name]
    t, x = read_results(exported / f"{name}_octave.csv", model)
    res = _dynalab_run(model, scenario)
    assert len(t) == res.stats.nsteps + 1  # the same steps
    cmp = compare_result(res, t, x, "octave")
    assert cmp.max_rel_diff < bound, cmp.table()


@pytest.mark.parametrize("name", list(CASES))
def test_exported_files_are_plain_matlab(tmp_path, name):
    model, scenario, _ = CASES[name]
    files = export_m(model, tmp_path, name=name, **scenario)
    for path in (files.rhs, files.run):
        assert_plain_matlab(path, also_forbidden=r"\.\*|\./|\.\^")
    rhs = open(files.rhs).read()
    for p in model.parameters:
        assert f"\n{p.name} = {octave_number(model.params[p.name])};" in rhs, p.name
    assert f"dx = zeros({model.n_states}, 1);" in rhs


def test_rlc_export_reads_well(tmp_path):
    rhs = open(export_m(get_model(RLC), tmp_path).rhs).read()
    for piece in ("R = 10;", "% resistance [ohm]", "i_ = x(1);", "% state i [A]: loop current",
                  "q = x(2);", "v = u(1);", "dx(1) = (-R*i_ + v - q/C)/L;", "dx(2) = i_;",
                  "% di/dt [A/s]"):
        assert piece in rhs, piece


@pytest.mark.requires_octave
def test_cli_export_and_compare_on_a_states_file(tmp_path, capsys):
    assert main(["export-m", RLC, "--out", str(tmp_path / "exp")]) == 0
    assert {"rlc_circuit_rhs.m", "rlc_circuit_run.m"} <= set(os.listdir(tmp_path / "exp"))
    out = tmp_path / "cmp"
    code = main(["compare", SIR, "--octave", "--out", str(out), "--t", "0,100", "--u", "0.005"])
    text = capsys.readouterr().out
    assert code == 0, text
    data = json.loads((out / "compare.json").read_text())
    assert data["model"] == "sir_epidemic" and data["reference"].startswith("GNU Octave")
    assert set(data["max_abs_diff"]) == {"S", "I", "R"}
    assert data["n_points"] > 20 and data["max_rel_diff"] < 1e-12


def test_cli_run_writes_the_states(tmp_path, capsys):
    code = main(["run", RLC, "--t", "0,1", "--set", "R=2", "--format", "csv", "--out",
                 str(tmp_path)])
    assert code == 0, capsys.readouterr().err
    header = (tmp_path / "rlc_circuit.csv").read_text().splitlines()[0]
    assert header == "t,i,q,v"
    assert main(["show", SIR]) == 0
    out = capsys.readouterr().out
    assert "dS/dt = " in out and "[1/day]" in out and "infected = 100*I/N [%]" in out


def test_short_forms_caps_and_constant_derivatives():
    text = ('name = "edge"\nx0 = [1.0, 0.0, 0.0]\n[states]\na = { derivative = "0" }\n'
            'b = { derivative = "k" }\nc = { derivative = "-c + 2" }\n[parameters]\nk = 2.0\n'
            '[outputs]\ny = "3"\nz = "k*t"\n')
    model = parse_model_text(text, "edge.toml")
    assert model.has_kernel and model.output_names == ("y", "z")
    np.testing.assert_array_equal(model.rhs(0.0, [1.0, 2.0, 3.0], []), [0.0, 2.0, -1.0])
    np.testing.assert_array_equal(model.outputs([1.0, 2.0, 3.0], t=2.0), [3.0, 4.0])
    batch = dynalab.sweep(model, (0, 1), params={"k": np.array([1.0, 3.0])})
    assert batch.vectorised
    np.testing.assert_allclose(batch[1].x[-1], [1.0, 3.0, 2 - 2 * math.exp(-1)], rtol=1e-6)
    many = "[states]\n" + "".join(f'x{k} = {{ derivative = "-x{k}" }}\n' for k in range(101))
    with pytest.raises(ValueError, match=r"many.toml, line 1: states: 101 entries, at most 100"):
        parse_model_text(many, "many.toml")
    with pytest.raises(ValueError, match=r"empty.toml, line 1: states: declare at least one"):
        parse_model_text("[states]\n", "empty.toml")
    with pytest.raises(ValueError, match=r"line 1: states: expected a table \[states\]"):
        parse_model_text('states = "x"\n', "text.toml")
