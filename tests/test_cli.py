"""The dynalab command end to end, in a temporary folder: files written and read back."""

import csv
import subprocess
import sys

import numpy as np
import pytest

import dynalab
from dynalab.cli import main
from dynalab.models import Scara


def run(capsys, *argv):
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def read_csv(path):
    with open(path) as handle:
        rows = list(csv.reader(handle))
    return rows[0], np.array(rows[1:], dtype=float)


def test_list_and_show(capsys):
    code, out, _ = run(capsys, "list")
    assert code == 0
    names = [line.split()[0] for line in out.splitlines()]
    for name in ("scara", "furuta", "pendulum", "double_pendulum", "cartpole",
                 "mass_spring_damper", "duffing", "vanderpol", "lorenz", "dc_motor"):
        assert name in names
    code, out, _ = run(capsys, "show", "scara")
    assert code == 0
    assert "m1" in out and "[kg]" in out and "q4" in out and "tau4" in out
    code, out, _ = run(capsys, "show", "furuta")
    assert "pulse" in out.lower()  # the default scenario is explained


def test_run_writes_csv_mat_png_equal_to_the_api(tmp_path, capsys):
    code, out, err = run(capsys, "run", "scara", "--u", "3,2,0,30", "--t", "0,10",
                         "--format", "csv,mat,png", "--out", str(tmp_path))
    assert code == 0, err
    assert "48 steps" in out and "final state" in out
    header, data = read_csv(tmp_path / "scara.csv")
    assert header[:9] == ["t", "q1", "q2", "q3", "q4", "dq1", "dq2", "dq3", "dq4"]
    model = Scara()
    sol = dynalab.ode45(lambda t, x: model.rhs(t, x, np.array([3.0, 2, 0, 30])), [0, 10],
                        np.zeros(8))
    # Same steps and rows as ode45 on the NumPy rhs; values to round-off (dynalab solves
    # the built-in models through the scalar fast path, see dynalab.solvers.fast).
    assert data.shape == (len(sol.t), 13)
    np.testing.assert_allclose(data[:, 0], sol.t, rtol=1e-12)
    np.testing.assert_allclose(data[:, 1:9], sol.y, rtol=1e-10, atol=1e-12)
    from scipy.io import loadmat

    np.testing.assert_array_equal(loadmat(tmp_path / "scara.mat")["x"], data[:, 1:9])
    assert (tmp_path / "scara.png").stat().st_size > 20000


def test_run_with_options_parameters_and_expression(tmp_path, capsys):
    code, out, err = run(capsys, "run", "pendulum", "--t", "0,5", "--x0", "1,0",
                         "--set", "m=2", "--reltol", "1e-6", "--abstol", "1e-9",
                         "--refine", "1", "--u", "0.1*sin(2*pi*t)", "--out", str(tmp_path))
    assert code == 0, err
    header, data = read_csv(tmp_path / "pendulum.csv")
    from dynalab.models import get_model
    from dynalab.simulate import simulate

    model = get_model("pendulum", m=2.0)
    ref = simulate(model, (0, 5), x0=[1, 0], u=lambda t: [0.1 * np.sin(2 * np.pi * t)],
                   options=dynalab.odeset(RelTol=1e-6, AbsTol=1e-9, Refine=1))
    # The expression uses math.sin, the reference np.sin: ulps apart on some platforms,
    # which shifts the step sizes by round-off only.
    assert data.shape == (len(ref.t), 4)
    np.testing.assert_allclose(data[:, 0], ref.t, rtol=1e-9)
    np.testing.assert_allclose(data[:, 1:3], ref.x, rtol=1e-8, atol=1e-10)
    np.testing.assert_allclose(data[:, 3], 0.1 * np.sin(2 * np.pi * data[:, 0]), atol=1e-15)


def test_paper_writes_its_four_files(tmp_path, capsys):
    code, out, err = run(capsys, "paper", "--out", str(tmp_path))
    assert code == 0, err
    for name in ("scara.csv", "scara.png", "furuta.csv", "furuta.png"):
        assert (tmp_path / name).stat().st_size > 1000
    header, data = read_csv(tmp_path / "furuta.csv")
    assert header[:5] == ["t", "th0", "th1", "dth0", "dth1"]
    assert data[-1, 0] == 10.0
    assert np.ptp(data[:, 2]) > 1.0  # the pendulum does fall: the scenario shows dynamics


@pytest.mark.parametrize("argv, message", [
    (["run", "nosuchmodel"], "unknown model"),
    (["run", "scara", "--set", "m9=1"], "unknown parameter 'm9'"),
    (["run", "scara", "--set", "m1=heavy"], "--set m1: expected a number"),
    (["run", "scara", "--set", "m1"], "NAME=VALUE"),
    (["run", "scara", "--u", "1,2"], "--u needs 4 values"),
    (["run", "scara", "--x0", "0,0"], "--x0 needs 8 values"),
    (["run", "scara", "--x0", "a,b"], "--x0: expected numbers"),
    (["run", "scara", "--t", "5"], "--t: expected at least two"),
    (["run", "scara", "--t", "0,x"], "--t: expected numbers"),
    (["run", "scara", "--reltol", "-1"], "RelTol must be a positive"),
    (["run", "scara", "--reltol", "abc"], "invalid float value"),
    (["run", "scara", "--format", "xls"], "unknown format 'xls'"),
    (["run", "scara", "--solver", "ode113"], "invalid choice"),
    (["run", "scara", "--solver", "rk4"], "give the step size h"),
    (["run", "furuta", "--u", "__import__('os').system('echo hi')"], "not allowed"),
    (["run", "furuta", "--u", "().__class__"], "input expression"),
    (["nosuchcommand"], "invalid choice"),
])
def test_bad_flags_exit_nonzero_with_one_line(capsys, tmp_path, argv, message):
    code, out, err = run(capsys, *argv, *(["--out", str(tmp_path)] if argv[0] == "run" else []))
    assert code == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("dynalab: error:"), err
    assert message in lines[0]
    assert "Traceback" not in err


def test_command_as_a_process_has_no_traceback(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "dynalab", "run", "scara", "--u", "1,2,3",
                           "--out", str(tmp_path)], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2
    assert proc.stderr.strip() == "dynalab: error: --u needs 4 values (tau1, tau2, tau3, tau4), got 3"
