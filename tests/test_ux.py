"""Issue 12: what trips a newcomer up in the first hour (pipes, scenario lines, show, help)."""

import json
import math
import os
import subprocess
import sys

import numpy as np
import pytest

import dynalab
from dynalab import signals
from dynalab.cli import describe_input, main

MODEL_FILE = os.path.join(os.path.dirname(__file__), os.pardir, "examples", "models",
                          "damped_pendulum.toml")


def run(capsys, *argv):
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def _env():
    env = dict(os.environ)
    src = os.path.join(os.path.dirname(__file__), os.pardir, "src")
    env["PYTHONPATH"] = os.path.abspath(src) + os.pathsep + env.get("PYTHONPATH", "")
    return env


# -- 1. a closed stdout ends quietly -----------------------------------------------------


def test_closed_pipe_ends_quietly():
    """No reader on stdout at all: every write fails with EPIPE, deterministically."""
    read_end, write_end = os.pipe()
    os.close(read_end)  # closed before dynalab starts: as `| head` that has already left
    try:
        proc = subprocess.run([sys.executable, "-m", "dynalab", "show", "scara"],
                              stdout=write_end, stderr=subprocess.PIPE, text=True,
                              env=_env(), timeout=60)
    finally:
        os.close(write_end)
    assert proc.returncode in (0, 141)
    assert proc.stderr == ""


@pytest.mark.parametrize("command", ["show scara", "list", "show furuta"])
def test_head_of_a_real_pipe(command, tmp_path):
    """`dynalab show scara | head -1`: the first line, no message, exit 0 or 141."""
    err = tmp_path / "err.txt"
    script = (f"'{sys.executable}' -m dynalab {command} 2>'{err}'; echo \"rc=$?\" >&2")
    proc = subprocess.run(["sh", "-c", f"( {script} ) 2>'{tmp_path / 'rc.txt'}' | head -1"],
                          capture_output=True, text=True, env=_env(), timeout=60)
    assert proc.returncode == 0
    assert len(proc.stdout.splitlines()) == 1
    assert err.read_text() == ""
    rc = int((tmp_path / "rc.txt").read_text().strip().split("=")[1])
    assert rc in (0, 141)


# -- 2. every run says its scenario ------------------------------------------------------


def _scenario(out):
    return out.splitlines()[0]


def test_run_says_the_default_drive(capsys, tmp_path):
    code, out, _ = run(capsys, "run", "pendulum", "--x0", "1,0", "--format", "csv",
                       "--out", str(tmp_path))
    assert code == 0
    line = _scenario(out)
    # the pendulum's default drive: 1.5 m g l cos((2/3) sqrt(g/l) t), m = l = 1, g = 9.81
    amplitude, omega = 1.5 * 9.81, 2.0 / 3.0 * math.sqrt(9.81)
    assert f"u = model default: tau = {amplitude:g}*cos({omega:g}*t) [N m]" in line
    assert "ode45, RelTol 1e-3, AbsTol 1e-6" in line
    assert "t = 0 .. 10 s" in line and "x0 = 1, 0" in line
    assert line.startswith("pendulum: ")
    # the CSV's input column is that drive
    rows = np.loadtxt(tmp_path / "pendulum.csv", delimiter=",", skiprows=1)
    np.testing.assert_allclose(rows[:, 3], amplitude * np.cos(omega * rows[:, 0]),
                               rtol=0, atol=1e-12)


def test_run_says_what_was_typed(capsys, tmp_path):
    out_dir = str(tmp_path)
    _, out, _ = run(capsys, "run", "pendulum", "--x0", "1,0", "--u", "0", "--reltol", "1e-6",
                    "--abstol", "1e-9", "--format", "csv", "--out", out_dir)
    assert _scenario(out) == ("pendulum: u = 0; ode45, RelTol 1e-6, AbsTol 1e-9; "
                              "t = 0 .. 10 s, x0 = 1, 0")
    _, out, _ = run(capsys, "run", "scara", "--u", "3,2,0,30", "--refine", "1", "--t", "0,2",
                    "--format", "csv", "--out", out_dir)
    assert _scenario(out) == ("scara: u = 3,2,0,30; ode45, RelTol 1e-3, AbsTol 1e-6, "
                              "Refine 1; t = 0 .. 2 s")
    _, out, _ = run(capsys, "run", "furuta", "--u", "0.02*sin(2*pi*t)", "--solver", "rk4",
                    "--h", "0.01", "--t", "0,1", "--format", "csv", "--out", out_dir)
    assert _scenario(out) == ("furuta: u = 0.02*sin(2*pi*t); rk4, fixed step h = 0.01 s; "
                              "t = 0 .. 1 s")
    _, out, _ = run(capsys, "run", "lorenz", "--t", "0,0.5,1", "--solver", "ode23",
                    "--format", "csv", "--out", out_dir)
    assert _scenario(out) == ("lorenz: no input; ode23, RelTol 1e-3, AbsTol 1e-6; "
                              "t = 0 .. 1 s (3 output times)")


def test_paper_says_the_furuta_pulse(capsys, tmp_path):
    code, out, _ = run(capsys, "paper", "--out", str(tmp_path))
    assert code == 0
    lines = out.splitlines()
    assert "scara: u = 3, 2, 0, 30; ode45, RelTol 1e-3, AbsTol 1e-6; t = 0 .. 10 s" in lines
    assert ("furuta: u = model default: tau = 0.01 for 0 <= t < 0.1 s, else 0 [N m]; ode45, "
            "RelTol 1e-3, AbsTol 1e-6; t = 0 .. 10 s") in lines


def test_describe_input_of_each_signal():
    assert describe_input(np.array([3.0, 2.0, 0.0, 30.0]), 4) == ["3", "2", "0", "30"]
    assert describe_input(2.5, 1) == ["2.5"]
    assert describe_input(signals.step(1.0, 2.0), 1) == ["2 from t = 1 s, 0 before"]
    assert describe_input(signals.step(1.0, [1, 2], offset=0.5), 2) == [
        "0.5, 1.5 from t = 1 s", "0.5, 2.5 from t = 1 s"]
    assert describe_input(signals.pulse(0.0, 0.1, 0.01), 1) == [
        "0.01 for 0 <= t < 0.1 s, else 0"]
    assert describe_input(signals.pulse(1.0, 0.5, 2.0, period=3.0), 1) == [
        "2 for 1 <= t < 1.5 s, else 0, repeated every 3 s"]
    assert describe_input(signals.ramp(0.0, 2.0), 1) == ["2*t"]
    assert describe_input(signals.ramp(1.0, 2.0, offset=1.0), 1) == ["1 + 2*max(t - 1, 0)"]
    # sine(A, f): A sin(2 pi f t); frequency 1/(2 pi) Hz is 1 rad/s
    assert describe_input(signals.sine(3.0, 1 / (2 * math.pi)), 1) == ["3*sin(1*t)"]
    assert describe_input(signals.sine(0.5, 1.2 / (2 * math.pi), phase=math.pi / 2), 1) == [
        "0.5*cos(1.2*t)"]
    assert describe_input(signals.sine(1.0, 1.0, phase=0.25, offset=2.0), 1) == [
        f"2 + 1*sin({2 * math.pi:g}*t + 0.25)"]
    assert "4 times" in describe_input(signals.sampled([0, 1, 2, 3], [1, 2, 3, 4]), 1)

    def my_law(t, x):
        return [0.0]
    assert describe_input(my_law, 1) == "the Python function my_law"


# -- 3. show: descriptions, and the default input in numbers -----------------------------


def test_show_prints_descriptions_of_a_model_file(capsys):
    code, out, _ = run(capsys, "show", MODEL_FILE)
    assert code == 0
    lines = out.splitlines()
    th = next(ln for ln in lines if ln.split()[:1] == ["th"])
    tau = next(ln for ln in lines if ln.split()[:1] == ["tau"])
    assert th.endswith("angle from the downward vertical")
    assert tau.endswith("torque at the pivot")
    assert "  default: tau = 0 [N m]" in lines
    dth = next(ln for ln in lines if ln.split()[:1] == ["dth"])
    assert dth.split() == ["dth", "[rad/s]", "initial", "0"]  # no description: nothing


@pytest.mark.parametrize("name", [n for n, _ in dynalab.models.list_models()])
def test_show_default_input_is_plain(capsys, name):
    code, out, _ = run(capsys, "show", name)
    assert code == 0
    assert "array(" not in out and "Sine(" not in out and "Pulse(" not in out


def test_show_scara_default_in_numbers_with_units(capsys):
    _, out, _ = run(capsys, "show", "scara")
    assert ("  default: tau1 = 3 [N m], tau2 = 2 [N m], tau3 = 0 [N m], tau4 = 30 [N]"
            in out.splitlines())
    _, out, _ = run(capsys, "show", "double_pendulum")
    assert "  default: tau1 = 0 [N m], tau2 = 0 [N m]" in out.splitlines()


# -- 5. messages: singular and plural, the right column ----------------------------------


def test_needs_one_value_singular(capsys, tmp_path):
    code, _, err = run(capsys, "run", "pendulum", "--u", "1,2", "--out", str(tmp_path))
    assert code == 2
    assert "--u needs 1 value (tau), got 2" in err
    code, _, err = run(capsys, "run", "pendulum", "--x0", "1", "--out", str(tmp_path))
    assert "--x0 needs 2 values (th, dth), got 1" in err
    code, _, err = run(capsys, "export-m", "pendulum", "--u", "1,2", "--out", str(tmp_path))
    assert code == 2 and "--u needs 1 value (tau), got 2" in err
    with pytest.raises(ValueError, match=r"x0 must have 3 values"):
        dynalab.simulate("dc_motor", (0, 1), x0=[1.0])


def test_compare_file_messages_singular(tmp_path, capsys):
    bad = tmp_path / "bad.csv"
    bad.write_text("t,th,dth\n0,1,0\n1\n")
    code, _, err = run(capsys, "compare", "pendulum", "--with", str(bad), "--out",
                       str(tmp_path / "cmp"))
    assert code == 2 and "line 3: 1 value, expected 3" in err


@pytest.mark.parametrize("text, message", [
    # the ')' is missing at the end: Python's parser points at the '('
    ("sin(t", "invalid syntax at the end of 'sin(t': the '(' at column 4 is never closed: "
              "add ')'"),
    ("2*(t+1", "at the end of '2*(t+1': the '(' at column 3 is never closed"),
    ("sin(2*(t", "at the end of 'sin(2*(t': the '(' at column 7 is never closed"),
    ("((t)", "the '(' at column 1 is never closed"),
    ("sin(t^2", "the '(' at column 4 is never closed"),  # '^' -> '**' keeps columns
    ("[t", "the '[' at column 1 is never closed: add ']'"),
    ("sin(t))", "invalid syntax at column 7 in 'sin(t))': this ')' closes nothing"),
    ("t^2 + )", "invalid syntax at column 7 in"),
    ("sin(t]", "invalid syntax at column 6 in 'sin(t]': ']' does not match the '(' at "
               "column 4"),
    ("sin(t) +", "invalid syntax at the end of 'sin(t) +'"),
    ("t^", "invalid syntax at the end of 't^'"),
    ("3 4", "invalid syntax at column 3 in '3 4'"),
    ("1+*2", "invalid syntax at column 3 in '1+*2'"),
    ("t .^ * 2", "invalid syntax at column 6 in 't .^ * 2'"),  # the dot is dropped
])
def test_syntax_error_columns(text, message):
    from dynalab.expressions import compile_input

    with pytest.raises(ValueError) as info:
        compile_input(text, ("tau",), ("th", "dth"))
    assert message in str(info.value)
    assert str(info.value).startswith("input expression: invalid syntax at ")


# -- 4. simulate and sweep take the option keywords --------------------------------------


KEYWORDS = dict(reltol=1e-7, abstol=1e-9, refine=2, max_step=0.3, initial_step=1e-3,
                max_steps=50000, max_rows=100000)
ODESET = dict(RelTol=1e-7, AbsTol=1e-9, Refine=2, MaxStep=0.3, InitialStep=1e-3,
              MaxSteps=50000, MaxRows=100000)


def test_simulate_keywords_are_odeset():
    by_keywords = dynalab.simulate("scara", (0, 3), **KEYWORDS)
    by_options = dynalab.simulate("scara", (0, 3), options=dynalab.odeset(**ODESET))
    assert by_keywords.stats.nsteps == by_options.stats.nsteps
    np.testing.assert_array_equal(by_keywords.t, by_options.t)
    np.testing.assert_array_equal(by_keywords.x, by_options.x)
    # each keyword on its own means its option (a step limit is really applied)
    assert np.max(np.diff(dynalab.simulate("scara", (0, 3), max_step=0.05).t)) <= 0.05 + 1e-15
    one = dynalab.simulate("scara", (0, 3), refine=1)
    assert len(one.t) == one.stats.nsteps + 1


def test_simulate_keyword_closed_form():
    """Tight keywords reach the closed-form step response of the mass-spring-damper."""
    res = dynalab.simulate("mass_spring_damper", (0, 3), reltol=1e-10, abstol=1e-12)
    wd, a = math.sqrt(20.0 - 0.25), 0.5
    t = res.t
    exact = (1 - np.exp(-a * t) * (np.cos(wd * t) + a / wd * np.sin(wd * t))) / 20.0
    assert np.max(np.abs(res["x"] - exact)) < 1e-10


def test_keywords_and_options_refused_together():
    with pytest.raises(ValueError, match=r"either as keywords \(reltol=\) or as "
                                         r"options=odeset\(\.\.\.\), not both"):
        dynalab.simulate("pendulum", (0, 1), reltol=1e-6, options=dynalab.odeset(AbsTol=1e-9))
    with pytest.raises(ValueError, match="not both"):
        dynalab.sweep("pendulum", (0, 1), x0=[[1, 0], [2, 0]], refine=1,
                      options=dynalab.odeset(AbsTol=1e-9))


def test_keywords_refused_with_fixed_step():
    with pytest.raises(ValueError, match="reltol= is not used by the fixed-step solver 'rk4'"):
        dynalab.simulate("pendulum", (0, 1), solver="rk4", h=0.01, reltol=1e-6)
    with pytest.raises(ValueError, match="refine=, max_step= are not used by the fixed-step"):
        dynalab.simulate("pendulum", (0, 1), solver="euler", h=0.01, refine=1, max_step=0.1)
    with pytest.raises(ValueError, match="RelTol must be a positive"):
        dynalab.simulate("pendulum", (0, 1), reltol=-1.0)


def test_sweep_keywords_are_odeset():
    x0 = np.column_stack([np.linspace(0.5, 2.0, 6), np.zeros(6)])
    by_keywords = dynalab.sweep("pendulum", (0, 2), x0=x0, u=0.0, reltol=1e-6, refine=1)
    by_options = dynalab.sweep("pendulum", (0, 2), x0=x0, u=0.0,
                               options=dynalab.odeset(RelTol=1e-6, Refine=1))
    for i in range(6):
        np.testing.assert_array_equal(by_keywords[i].x, by_options[i].x)
    alone = dynalab.simulate("pendulum", (0, 2), x0=x0[3], u=0.0, reltol=1e-6, refine=1)
    assert by_keywords[3].stats.nsteps == alone.stats.nsteps


@pytest.mark.parametrize("module", ["dynalab.simulate", "dynalab.batch"])
def test_examples_in_docstrings_run(module):
    import doctest
    import importlib

    result = doctest.testmod(importlib.import_module(module),
                             optionflags=doctest.NORMALIZE_WHITESPACE)
    assert result.attempted >= 5 and result.failed == 0


def test_help_of_simulate_has_an_example():
    assert "Examples" in dynalab.simulate.__doc__ and "reltol=" in dynalab.simulate.__doc__
    assert "Examples" in dynalab.sweep.__doc__ and "reltol=" in dynalab.sweep.__doc__


# -- 6. an input that reaches no equation is refused -------------------------------------


def _pendulum_lagrangian():
    sp = pytest.importorskip("sympy")
    from sympy.physics.mechanics import dynamicsymbols

    th = dynamicsymbols("th")
    m, l, g = sp.symbols("m l g", positive=True)
    dth = th.diff(dynamicsymbols._t)
    L = m * l**2 * dth**2 / 2 - m * g * l * (1 - sp.cos(th))
    return sp, th, L, {m: 1.0, l: 1.0, g: 9.81}


def test_from_lagrangian_refuses_an_unused_input():
    from dynalab.symbolic import from_lagrangian

    sp, th, L, params = _pendulum_lagrangian()
    tau, F = sp.Symbol("tau"), sp.Symbol("F")
    with pytest.raises(ValueError, match=r"input tau reaches no equation: give forces=\[\.\.\.\]"):
        from_lagrangian(L, [th], params=params, inputs=[tau])
    with pytest.raises(ValueError, match="input tau reaches no equation"):
        from_lagrangian(L, [th], params=params, inputs=[tau], forces=[0])
    with pytest.raises(ValueError, match="input F reaches no equation"):
        from_lagrangian(L, [th], params=params, inputs=[tau, F], forces=[tau])
    # with the force, the input acts: th'' = tau - g sin(th) at th = 0 is tau
    model = from_lagrangian(L, [th], params=params, inputs=[tau], forces=[tau])
    assert float(model.rhs(0.0, np.array([0.0, 0.0]), np.array([2.5]))[1]) == pytest.approx(2.5)
    # no inputs and no forces: a free system is fine
    assert from_lagrangian(L, [th], params=params).n_inputs == 0


MODEL_WITHOUT_FORCE = """\
name = "lost_torque"
kinetic = "m*dth^2/2"
potential = "m*g*(1 - cos(th))"

[coordinates]
th = { unit = "rad" }

[inputs]
tau = { unit = "N m", description = "torque at the pivot" }

[parameters]
m = 1.0
g = 9.81
"""


def test_model_file_with_an_unused_input_refused(tmp_path, capsys):
    pytest.importorskip("sympy")
    path = tmp_path / "lost.toml"
    path.write_text(MODEL_WITHOUT_FORCE)
    with pytest.raises(ValueError, match="input tau reaches no equation.*\\[forces\\]"):
        dynalab.models.get_model(str(path))
    code, out, err = run(capsys, "run", str(path), "--out", str(tmp_path / "out"))
    assert code == 2 and out == ""
    assert len(err.splitlines()) == 1 and "input tau reaches no equation" in err
    assert not (tmp_path / "out").exists()


# -- 7. compare: the per-state relative difference ---------------------------------------


def test_compare_per_state_against_hand_computation(tmp_path, capsys):
    """A reference made of dynalab's own rows plus known offsets: the per-state figures are
    those offsets over each state's range in the reference, and the global one is the
    largest offset over the largest |state|."""
    res = dynalab.simulate("mass_spring_damper", (0, 2), refine=1)
    t, x = res.t, res.x.copy()
    ref = x.copy()
    spike = 1e-3                      # on x, one row
    ref[7, 0] += spike
    shift = 2e-4                      # on dx, every row
    ref[:, 1] += shift
    path = tmp_path / "ref.csv"
    with open(path, "w") as fh:
        fh.write("t,x,dx\n")
        for row in np.column_stack([t, ref]):
            fh.write(",".join(f"{v:.17g}" for v in row) + "\n")
    range_x = ref[:, 0].max() - ref[:, 0].min()
    range_dx = ref[:, 1].max() - ref[:, 1].min()
    largest = max(np.abs(ref).max(), np.abs(x).max())

    code, out, _ = run(capsys, "compare", "mass_spring_damper", "--with", str(path),
                       "--refine", "1", "--out", str(tmp_path / "cmp"))
    assert code == 0
    data = json.loads((tmp_path / "cmp" / "compare.json").read_text())
    # dynalab's dense output at its own rows is those rows to round-off (1e-16 of 1e-3)
    assert data["per_state_rel_diff"]["x"] == pytest.approx(spike / range_x, rel=1e-9)
    assert data["per_state_rel_diff"]["dx"] == pytest.approx(shift / range_dx, rel=1e-9)
    assert data["state_range"]["x"] == pytest.approx(range_x, rel=1e-15)
    assert data["max_per_state_rel_diff"] == pytest.approx(
        max(spike / range_x, shift / range_dx), rel=1e-9)
    assert data["max_rel_diff"] == pytest.approx(spike / largest, rel=1e-9)
    # the printed table has the same numbers
    row_x = next(ln.split() for ln in out.splitlines() if ln.split()[:1] == ["x"])
    assert float(row_x[3]) == pytest.approx(range_x, rel=1e-4)
    assert float(row_x[4]) == pytest.approx(spike / range_x, rel=1e-2)
    worst = "x" if spike / range_x > shift / range_dx else "dx"
    assert (f"per state: largest difference {max(spike / range_x, shift / range_dx):.2e} "
            f"of that state's range ({worst};") in out


def test_compare_state_that_does_not_move(tmp_path):
    """A state constant in the reference is measured against its |value| (no 0/0)."""
    from dynalab.compare import compare_result

    res = dynalab.simulate("mass_spring_damper", (0, 1), x0=[0.05, 0.0], u=1.0, refine=1)
    # x0 = F/k is the equilibrium: x stays 0.05, dx stays 0
    ref = res.x.copy()
    ref[:, 0] += 1e-6
    cmp = compare_result(res, res.t, ref, "synthetic")
    per_state = cmp.per_state_rel_diff
    assert per_state["x"] == pytest.approx(1e-6 / (0.05 + 1e-6), rel=1e-6)
    assert per_state["dx"] == pytest.approx(0.0, abs=1e-15)


# -- 5. help texts and the README --------------------------------------------------------


README = os.path.join(os.path.dirname(__file__), os.pardir, "README.md")


@pytest.mark.parametrize("command", ["run", "show", "export-m", "compare"])
def test_help_says_a_model_file_works(capsys, command):
    code, out, _ = run(capsys, command, "--help")
    assert code == 0
    assert ".toml" in out and "dynalab list" in out


def test_run_help_shows_defaults(capsys):
    _, out, _ = run(capsys, "run", "--help")
    text = " ".join(out.split())
    assert "(default csv,png)" in text and "need --h" in text and "141" in text
    _, out, _ = run(capsys, "--help")
    assert "Van der Pol" in " ".join(out.split())


def test_readme_names_the_solvers_and_the_free_pendulum():
    with open(README, encoding="utf-8") as fh:
        text = fh.read()
    for word in ("dynalab demo", "ode15s", "ode23s", "euler", "heun", "rk4", "--h 0.01",
                 "per_state_rel_diff"):
        assert word in text
    free = text.index("dynalab run pendulum --x0 1,0 --u 0")
    driven = text.index("dynalab run pendulum --x0 1,0    ")
    assert free < driven and "DRIVEN" in text[driven:driven + 120]
    assert "3e-15 of each state's range" not in text  # the old, friendlier claim


@pytest.mark.requires_octave
def test_readme_scara_figure_is_measured(tmp_path, capsys):
    """The README's per-state figure for the paper's SCARA run is what compare measures."""
    import re

    code, _, _ = run(capsys, "compare", "scara", "--octave", "--out", str(tmp_path))
    assert code == 0
    data = json.loads((tmp_path / "compare.json").read_text())
    with open(README, encoding="utf-8") as fh:
        row = next(ln for ln in fh if ln.startswith("| `scara`"))
    stated = float(re.search(r"\| ([0-9.]+e-\d+) \((\w+)\)", row).group(1))
    worst = max(data["per_state_rel_diff"], key=data["per_state_rel_diff"].get)
    assert f"({worst})" in row
    # round-off figures: the same to a few per cent on the same Octave and libm
    assert data["max_per_state_rel_diff"] == pytest.approx(stated, rel=0.25)


# -- negative numbers after every numeric flag (issue 12) ------------------------------------

@pytest.mark.parametrize("argv, first_row", [
    (["run", "furuta", "--x0", "-0.1,0,0,0", "--u", "0", "--t", "0,0.5"], [0.0, -0.1, 0, 0, 0]),
    (["run", "pendulum", "--u", "-5*th", "--x0", "1,0", "--t", "0,0.5"], [0.0, 1.0, 0.0]),
    (["run", "pendulum", "--t", "-5,-1", "--u", "0", "--x0", "0.5,0"], [-5.0, 0.5, 0.0]),
    (["run", "pendulum", "--t", "-1", "--u", "0"], None),  # one time only: refused
])
def test_negative_values_are_values(tmp_path, argv, first_row):
    import contextlib
    import io

    from dynalab.cli import main

    err = io.StringIO()
    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(err):
        code = main(argv + ["--format", "csv", "--out", str(tmp_path)])
    assert "expected one argument" not in err.getvalue()
    if first_row is None:
        assert code == 2 and "--t" in err.getvalue()
        return
    assert code == 0, err.getvalue()
    name = argv[1]
    data = np.loadtxt(tmp_path / f"{name}.csv", delimiter=",", skiprows=1)
    np.testing.assert_array_equal(data[0, :len(first_row)], first_row)


@pytest.mark.parametrize("flag", ["--reltol", "--abstol", "--refine", "--maxstep", "--initialstep",
                                  "--maxsteps", "--maxrows", "--h"])
def test_negative_option_values_are_refused_by_name(tmp_path, flag):
    import contextlib
    import io

    from dynalab.cli import main

    err = io.StringIO()
    solver = ["--solver", "rk4"] if flag == "--h" else []
    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(err):
        code = main(["run", "pendulum", flag, "-2", *solver, "--out", str(tmp_path)])
    lines = err.getvalue().strip().splitlines()
    assert code == 2 and len(lines) == 1, lines
    assert "expected one argument" not in lines[0]
    option = {"--reltol": "RelTol", "--abstol": "AbsTol", "--refine": "Refine",
              "--maxstep": "MaxStep", "--initialstep": "InitialStep", "--maxsteps": "MaxSteps",
              "--maxrows": "MaxRows", "--h": "--h"}[flag]
    assert flag in lines[0] or option in lines[0], lines[0]
