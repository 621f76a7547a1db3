"""Bad input gets a clear error naming the argument; a blow-up returns promptly."""

import time
import warnings

import numpy as np
import pytest

import dynalab

SOLVERS = [dynalab.ode45, dynalab.ode23, dynalab.ode15s, dynalab.ode23s]


def decay(t, y):
    return -y


@pytest.mark.parametrize("solver", SOLVERS)
@pytest.mark.parametrize("tspan, pattern", [
    ([0], "at least 2"), (5.0, "tspan"), ([1, 1], "different start and end"),
    ([0, np.inf], "finite"), ("0:10", "tspan"), ([0, 2, 1], "increasing or strictly decreasing"),
    ([[0, 1]], "at least 2 elements"),
])
def test_bad_tspan(solver, tspan, pattern):
    with pytest.raises(ValueError, match=pattern):
        solver(decay, tspan, [1.0])


@pytest.mark.parametrize("solver", SOLVERS)
@pytest.mark.parametrize("y0", [[np.nan], [1, np.inf], "abc", [], [1 + 2j], [None]])
def test_bad_y0(solver, y0):
    with pytest.raises(ValueError, match="y0"):
        solver(decay, [0, 1], y0)


@pytest.mark.parametrize("solver", SOLVERS)
def test_f_wrong_length(solver):
    with pytest.raises(ValueError, match=r"f\(t, y\) must return 2 values.*got 3"):
        solver(lambda t, y: [1.0, 2.0, 3.0], [0, 1], [1.0, 1.0])


@pytest.mark.parametrize("solver", SOLVERS)
def test_f_nonfinite_at_start(solver):
    with pytest.raises(ValueError, match="non-finite"):
        solver(lambda t, y: [1.0 / (y[0] - 1.0) if y[0] != 1 else np.inf], [0, 1], [1.0])


@pytest.mark.parametrize("solver", SOLVERS)
def test_f_not_callable_and_not_numeric(solver):
    with pytest.raises(TypeError, match="f must be a function"):
        solver("decay", [0, 1], [1.0])
    with pytest.raises(ValueError, match="vector of 1 numbers"):
        solver(lambda t, y: ["fast"], [0, 1], [1.0])


@pytest.mark.parametrize("solver", SOLVERS)
def test_abstol_wrong_length(solver):
    with pytest.raises(ValueError, match="AbsTol must be a scalar or have 2 entries"):
        solver(lambda t, y: -y, [0, 1], [1.0, 2.0], dynalab.odeset(AbsTol=[1e-6, 1e-6, 1e-6]))


def test_nonnegative_index_out_of_range():
    with pytest.raises(ValueError, match="NonNegative"):
        dynalab.ode45(decay, [0, 1], [1.0], dynalab.odeset(NonNegative=[3]))


def test_mass_wrong_shape():
    with pytest.raises(ValueError, match="Mass must be a 1x1"):
        dynalab.ode45(decay, [0, 1], [1.0], dynalab.odeset(Mass=np.eye(2)))


@pytest.mark.parametrize("solver", [dynalab.euler, dynalab.heun, dynalab.rk4])
def test_fixed_step_bad_h(solver):
    for h in (0, -0.1, np.nan, "0.1"):
        with pytest.raises(ValueError, match="h must be a positive"):
            solver(decay, [0, 1], [1.0], h)
    with pytest.raises(ValueError, match="choose a larger h"):
        solver(decay, [0, 1e3], [1.0], 1e-6)


@pytest.mark.parametrize("solver", [dynalab.ode45, dynalab.ode23])
def test_blow_up_returns_partial_solution(solver):
    # y' = y^2, y(0) = 1 has the solution 1/(1 - t), which blows up at t = 1.
    start = time.perf_counter()
    with pytest.warns(dynalab.SolverWarning, match="step size became too small"):
        sol = solver(lambda t, y: y ** 2, [0, 2], [1.0])
    elapsed = time.perf_counter() - start
    assert elapsed < 30  # "promptly": seconds, not a hang (generous for a noisy machine)
    assert not sol.success
    assert "too small" in sol.message
    # Octave 7.3 stops at the same times: 0.99997590976729678 (ode45), 1.0011417075900366
    # (ode23 steps just past the pole before its step collapses).
    assert 0.99 < sol.t[-1] < 1.01
    # What was computed is right: compare with the closed form away from the pole.
    ok = sol.t < 0.9
    np.testing.assert_allclose(sol.y[ok, 0], 1 / (1 - sol.t[ok]), rtol=1e-2)


def test_blow_up_fixed_step_reports_nonfinite():
    with pytest.warns(dynalab.SolverWarning, match="non-finite"):
        sol = dynalab.euler(lambda t, y: y ** 2, [0, 50], [1.0], 0.5)
    assert not sol.success


def test_no_warning_on_normal_run():
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        sol = dynalab.ode45(decay, [0, 1], [1.0])
    assert sol.success and sol.message == "integration reached tf"
