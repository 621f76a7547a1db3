"""Long runs (issue 12): the stiffness warning and the progress line.

References: Van der Pol at mu = 1000 is the classic stiff problem (Hairer & Wanner,
Solving ODEs II, sec. IV.1); Robertson's kinetics likewise. Lorenz and a fast linear
oscillator take many steps without being stiff, and must not be called stiff. The stability
boundaries (3.307 for DP5(4), 2.513 for BS3(2)) are those of Hairer & Wanner, Fig. IV.2.1.
"""

from __future__ import annotations

import contextlib
import io
import re
import warnings

import numpy as np
import pytest

import dynalab
from dynalab.cli import main
from dynalab.solvers import monitor
from dynalab.solvers.step_control import SolverWarning


def _vdp(mu):
    return lambda t, y: [y[1], mu * (1 - y[0] ** 2) * y[1] - y[0]]


def _robertson(t, y):
    return [-0.04 * y[0] + 1e4 * y[1] * y[2],
            0.04 * y[0] - 1e4 * y[1] * y[2] - 3e7 * y[1] ** 2, 3e7 * y[1] ** 2]


@pytest.mark.parametrize("solver", [dynalab.ode45, dynalab.ode23])
@pytest.mark.parametrize("f, span, y0", [(_vdp(1000.0), (0, 30), [2.0, 0.0]),
                                         (_robertson, (0, 40), [1.0, 0.0, 0.0])])
def test_stiff_problem_is_named_with_ode15s(both_loops, solver, f, span, y0):
    with pytest.warns(SolverWarning, match=r"looks stiff at t = .*edge of the method.s stability.*try ode15s") as record:
        sol = solver(f, span, y0, loop=both_loops)
    assert sol.success  # a warning, not a stop
    assert sum("looks stiff" in str(w.message) for w in record) == 1  # once per run


@pytest.mark.parametrize("f, span, y0, opts", [
    (lambda t, y: [10 * (y[1] - y[0]), y[0] * (28 - y[2]) - y[1], y[0] * y[1] - 8 / 3 * y[2]],
     (0, 200), [1.0, 1.0, 1.0], dict(RelTol=1e-8, AbsTol=1e-10)),
    (lambda t, y: [y[1], -1e6 * y[0]], (0, 20), [1.0, 0.0], {}),
])
def test_long_non_stiff_runs_are_not_called_stiff(both_loops, f, span, y0, opts):
    with warnings.catch_warnings():
        warnings.simplefilter("error", SolverWarning)
        sol = dynalab.ode45(f, span, y0, dynalab.odeset(**opts), loop=both_loops)
    assert sol.stats.nsteps > 10 * monitor.CHECK_EVERY  # the monitor did look, often


def test_simulate_warns_too():
    model = dynalab.models.get_model("vanderpol", mu=1000.0)
    with pytest.warns(SolverWarning, match="try ode15s"):
        dynalab.simulate(model, (0, 30), x0=[2.0, 0.0])


def test_progress_lines_after_the_delay(both_loops, monkeypatch):
    monkeypatch.setattr(monitor, "PROGRESS_AFTER", 0.0)
    monkeypatch.setattr(monitor, "PROGRESS_EVERY", 0.0)
    stream = io.StringIO()
    with monitor.reporting(stream), warnings.catch_warnings():
        warnings.simplefilter("ignore", SolverWarning)
        sol = dynalab.ode45(_vdp(100.0), (0, 300), [2.0, 0.0], loop=both_loops)
    lines = stream.getvalue().splitlines()
    assert len(lines) >= sol.stats.nsteps // monitor.CHECK_EVERY // 2
    pattern = re.compile(r"ode45: t = (\S+) of 300 s, (\d+) steps \((\d+) failed\), "
                         r"[\d,]+ steps/s, \d+ s")
    values = [pattern.fullmatch(line) for line in lines]
    assert all(values), lines[:3]
    times = [float(m.group(1)) for m in values]
    steps = [int(m.group(2)) for m in values]
    assert times == sorted(times) and 0 < times[0] and times[-1] <= 300
    assert steps == sorted(steps) and steps[-1] <= sol.stats.nsteps


def test_no_progress_for_a_short_run_or_without_a_reporter(capsys):
    stream = io.StringIO()
    with monitor.reporting(stream):
        dynalab.ode45(_vdp(1.0), (0, 20), [2.0, 0.0])  # milliseconds: below the 2 s delay
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", SolverWarning)
        dynalab.ode45(_vdp(100.0), (0, 300), [2.0, 0.0])  # no reporter installed
    assert stream.getvalue() == ""
    assert capsys.readouterr() == ("", "")


def test_cli_shows_progress_and_the_stiffness_warning(tmp_path, monkeypatch):
    monkeypatch.setattr(monitor, "PROGRESS_AFTER", 0.0)
    monkeypatch.setattr(monitor, "PROGRESS_EVERY", 0.0)
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main(["run", "vanderpol", "--set", "mu=1000", "--t", "0,30", "--format", "csv",
                     "--out", str(tmp_path)])
    assert code == 0, err.getvalue()
    lines = err.getvalue().splitlines()
    assert any(line.startswith("dynalab: warning: ode45: the problem looks stiff")
               and "try ode15s" in line for line in lines), lines
    assert any(re.match(r"ode45: t = \S+ of 30 s, \d+ steps", line) for line in lines), lines
    assert "Traceback" not in err.getvalue()
    # the scenario line comes before the run, so a long run says what it is at once
    assert out.getvalue().splitlines()[0].startswith("vanderpol: no input; ode45")
    data = np.loadtxt(tmp_path / "vanderpol.csv", delimiter=",", skiprows=1)
    assert data[-1, 0] == 30.0


def test_stability_boundaries_of_the_pairs():
    """Real stability intervals: DP5(4) about 3.31, BS3(2) about 2.51 (Hairer & Wanner II)."""
    from dynalab.solvers.ode23 import ODE23
    from dynalab.solvers.ode45 import ODE45

    assert monitor.real_stability_boundary(ODE45.pair) == pytest.approx(3.307, abs=2e-3)
    assert monitor.real_stability_boundary(ODE23.pair) == pytest.approx(2.513, abs=2e-3)
    # classic RK4 has the same R(z) as any 4-stage order-4 method: 2.785
    from dynalab.solvers.tableaus import RK4
    assert monitor.real_stability_boundary(RK4) == pytest.approx(2.785, abs=2e-3)


def test_spectral_radius_estimate_of_a_linear_system():
    A = np.array([[-1000.0, 1.0], [0.0, -0.5]])
    rho = monitor.spectral_radius_estimate(lambda t, x: list(A @ np.array(x)), 0.0, [1.0, 2.0])
    assert rho == pytest.approx(1000.0, rel=1e-3)
