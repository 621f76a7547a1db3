"""Model files (TOML): valid ones simulate through the API and the CLI, bad ones are refused.

A model file is data. Its expressions are checked against a whitelist before
sympy reads them; a mistake is reported with the file, the line and the key.
"""

from __future__ import annotations

import csv
import math
import os
import subprocess
import sys
import textwrap

import numpy as np
import pytest

import dynalab
from dynalab.cli import main
from dynalab.models import get_model

EXAMPLES = os.path.join(os.path.dirname(__file__), os.pardir, "examples", "models")
PENDULUM = os.path.join(EXAMPLES, "damped_pendulum.toml")
SPRING = os.path.join(EXAMPLES, "spring_pendulum.toml")

GOOD = """\
# a damped pendulum
name = "pend"
description = "test pendulum"
kinetic = "m*l^2*dth^2/2"
potential = "m*g*l*(1 - cos(th))"
dissipation = "b*dth**2/2"
x0 = [0.5, 0.0]

[coordinates]
th = { unit = "rad" }

[inputs]
tau = "N m"

[parameters]
m = { value = 2.0, unit = "kg", domain = "positive" }
l = 0.5
g = { value = 9.81, unit = "m/s^2" }
b = { value = 0.3, unit = "N m s/rad", description = "pivot friction" }

[forces]
th = "tau + 0.1*sin(t)"
"""


def write(tmp_path, text, name="model.toml"):
    path = tmp_path / name
    path.write_text(textwrap.dedent(text))
    return str(path)


def test_example_pendulum_equals_its_closed_form():
    model = get_model(PENDULUM)
    assert model.name == "damped_pendulum"
    assert model.state_names == ("th", "dth") and model.state_units == ("rad", "rad/s")
    assert model.input_names == ("tau",) and model.input_units == ("N m",)
    assert [p.unit for p in model.parameters] == ["kg", "m", "m/s^2", "N m s/rad"]
    m, l, g, b = (model.params[k] for k in "mlgb")
    rng = np.random.default_rng(0)
    for _ in range(10):
        x, u = rng.uniform(-3, 3, 2), rng.uniform(-1, 1, 1)
        want = (u[0] - b * x[1] - m * g * l * math.sin(x[0])) / (m * l * l)
        np.testing.assert_allclose(model.rhs(0.0, x, u), [x[1], want], rtol=1e-13)
        energy = m * l * l * x[1] ** 2 / 2 + m * g * l * (1 - math.cos(x[0]))
        assert model.energy(x) == pytest.approx(energy, rel=1e-13, abs=1e-15)


def test_a_valid_file_simulates(tmp_path):
    path = write(tmp_path, GOOD)
    model = get_model(path, m=3.0)
    assert model.params["m"] == 3.0 and model.params["l"] == 0.5
    assert model.parameters[3].description == "pivot friction"
    res = dynalab.simulate(model, (0, 3), u=[0.2])
    assert res.success and res.x.shape[1] == 2
    # against scipy on the closed form
    from scipy.integrate import solve_ivp

    def f(t, x):
        return [x[1], (0.2 + 0.1 * math.sin(t) - 0.3 * x[1] - 3.0 * 9.81 * 0.5 * math.sin(x[0]))
                / (3.0 * 0.25)]

    ref = solve_ivp(f, (0, 3), [0.5, 0.0], method="DOP853", rtol=1e-12, atol=1e-12, dense_output=True)
    np.testing.assert_allclose(res.x[-1], ref.sol(res.t[-1]), atol=2e-3)
    with pytest.raises(ValueError, match="m must be positive"):
        get_model(path, m=-1.0)
    with pytest.raises(TypeError, match="unknown parameter"):
        get_model(path, mass=1.0)


def test_cli_run_and_show(tmp_path, capsys):
    code = main(["run", SPRING, "--t", "0,2", "--out", str(tmp_path)])
    out, err = capsys.readouterr()
    assert code == 0, err
    assert "spring_pendulum" in out
    with open(tmp_path / "spring_pendulum.csv") as handle:
        header = next(csv.reader(handle))
    assert header == ["t", "r", "th", "dr", "dth", "F"]
    assert (tmp_path / "spring_pendulum.png").exists()
    code = main(["run", PENDULUM, "--u=-0.5*dth", "--set", "b=0", "--format", "csv", "--out",
                 str(tmp_path)])
    assert code == 0, capsys.readouterr().err
    code = main(["show", PENDULUM])
    out, _ = capsys.readouterr()
    assert code == 0
    assert "dth" in out and "[N m s/rad]" in out and "M11 = l^2*m" in out


def test_spring_pendulum_conserves_energy():
    model = get_model(SPRING)
    opts = dynalab.odeset(RelTol=1e-9, AbsTol=1e-12)
    res = dynalab.simulate(model, (0, 5), u=[0.0], options=opts)
    energy = res.energy()
    assert np.ptp(energy) < 1e-6 * (abs(energy).max() + 1)


def test_cli_errors_are_one_line(tmp_path, capsys):
    missing = str(tmp_path / "nope.toml")
    assert main(["run", missing, "--out", str(tmp_path)]) == 2
    assert "nope.toml" in capsys.readouterr().err
    bad = write(tmp_path, GOOD.replace('"m*l^2*dth^2/2"', '"m*l^2*dth^2/2 + k"'))
    assert main(["show", bad]) == 2
    err = capsys.readouterr().err
    assert err.startswith("dynalab: error:") and "line 4" in err and "'k'" in err
    assert len(err.strip().splitlines()) == 1


def _error(tmp_path, text):
    path = write(tmp_path, text)
    with pytest.raises(ValueError) as info:
        get_model(path)
    return str(info.value)


@pytest.mark.parametrize("old, new, line, words", [
    ('"m*l^2*dth^2/2"', '"m*l^2*dth^2/2 + k*th"', 4, ["kinetic", "unknown name 'k'"]),
    ('"m*g*l*(1 - cos(th))"', '"m*g*l*(1 - cos(th)"', 5, ["potential", "invalid syntax"]),
    ('"b*dth**2/2"', '"__import__(\'os\').system(\'echo hi\')"', 6, ["dissipation", "__import__"]),
    ('"b*dth**2/2"', '"b.__class__"', 6, ["dissipation", "attribute access"]),
    ('"b*dth**2/2"', '"lambda: 1"', 6, ["dissipation", "Lambda is not allowed"]),
    ('"b*dth**2/2"', '"[b][0]"', 6, ["dissipation", "not allowed"]),
    ('"b*dth**2/2"', '"open(b)"', 6, ["dissipation", "unknown function 'open'"]),
    ('"b*dth**2/2"', '"sin(dth, b)"', 6, ["dissipation", "sin() takes 1 argument"]),
    ('"b*dth**2/2"', '"b*tau"', 6, ["dissipation", "unknown name 'tau'"]),
    ('"b*dth**2/2"', '"\'text\'"', 6, ["dissipation", "only numbers"]),
    ('"tau + 0.1*sin(t)"', '"tau + q"', 22, ["forces.th", "unknown name 'q'"]),
    ('x0 = [0.5, 0.0]', 'x0 = [0.5]', 7, ["x0", "expected 2 numbers"]),
    ('l = 0.5', 'l = "long"', 17, ["parameters.l", "must be a number"]),
    ('b = { value = 0.3,', 'b = { value = 0.3, units = "x",', 19, ["parameters.b", "unknown field 'units'"]),
    ('m = { value = 2.0, unit = "kg", domain = "positive" }',
     'm = { value = -2.0, unit = "kg", domain = "positive" }', 16, ["parameters.m", "positive"]),
    ('[forces]\nth =', '[forces]\nphi =', 22, ["forces.phi", "not a coordinate"]),
    ('l = 0.5', 'dth = 0.5', 17, ["parameters.dth", "already used"]),
    ('l = 0.5', 'l = 0.5\nsin = 1.0', 18, ["parameters.sin", "function name"]),
    ('name = "pend"', 'name = "pend"\nkinetik = "1"', 3, ["kinetik", "unknown key"]),
])
def test_bad_files_name_the_line(tmp_path, old, new, line, words):
    assert old in GOOD
    message = _error(tmp_path, GOOD.replace(old, new))
    assert f"model.toml, line {line}:" in message, message
    for word in words:
        assert word in message, message


def test_toml_syntax_error_and_missing_parts(tmp_path):
    message = _error(tmp_path, GOOD.replace('l = 0.5', 'l = = 0.5'))
    assert "not valid TOML" in message and "line 17" in message
    message = _error(tmp_path, GOOD.replace('kinetic = "m*l^2*dth^2/2"\n', ""))
    assert "no kinetic energy" in message
    message = _error(tmp_path, "kinetic = \"1\"\n")
    assert "no [coordinates]" in message


def test_quadratic_check_points_at_the_kinetic_energy(tmp_path):
    message = _error(tmp_path, GOOD.replace('"m*l^2*dth^2/2"', '"m*l^2*dth^4/2"'))
    assert "line 4" in message and "quadratic in the velocities" in message


def test_the_file_is_never_executed(tmp_path):
    """A refused expression has no side effect (the whitelist runs before sympy's parser)."""
    marker = tmp_path / "hacked"
    payload = f"__import__('pathlib').Path({str(marker)!r}).touch()"
    message = _error(tmp_path, GOOD.replace('"b*dth**2/2"', '"' + payload.replace('"', "'") + '"'))
    assert "line 6" in message
    assert not marker.exists()


def test_model_files_do_not_import_sympy_for_builtin_models():
    """get_model imports sympy only for a .toml path."""
    code = ("import sys; from dynalab.models import get_model; import dynalab.cli; "
            "get_model('scara'); print('sympy' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "False"
