"""Nonlinear problems against scipy's DOP853 at rtol 1e-12 (an independent reference)."""

import numpy as np
import pytest
from scipy.integrate import solve_ivp

import dynalab


def van_der_pol(t, y):
    return np.array([y[1], (1 - y[0] ** 2) * y[1] - y[0]])


def pendulum(t, y):
    # Damped driven pendulum, g/l = 9.81, damping 0.2, drive 0.5 cos(t)
    return np.array([y[1], -9.81 * np.sin(y[0]) - 0.2 * y[1] + 0.5 * np.cos(t)])


def lorenz(t, y):
    return np.array([10 * (y[1] - y[0]), y[0] * (28 - y[2]) - y[1], y[0] * y[1] - 8 / 3 * y[2]])


PROBLEMS = {
    "van_der_pol": (van_der_pol, [0, 20], [2.0, 0.0]),
    "pendulum": (pendulum, [0, 10], [2.5, 0.0]),
    "lorenz": (lorenz, [0, 5], [1.0, 1.0, 1.0]),
}


def reference(name, t):
    f, tspan, y0 = PROBLEMS[name]
    sol = solve_ivp(f, tspan, y0, method="DOP853", rtol=1e-12, atol=1e-12, t_eval=t)
    return sol.y.T


# Global error of an adaptive solver scales with the tolerance but is not bounded by it;
# the factor allows for error growth along the run (Lorenz is chaotic, and 5 time units
# amplify errors by about e^(0.9*5) ~ 90).
GROWTH = {"van_der_pol": 30, "pendulum": 30, "lorenz": 3000}


@pytest.mark.parametrize("name", PROBLEMS)
@pytest.mark.parametrize("solver, rtol", [(dynalab.ode45, 1e-6), (dynalab.ode45, 1e-9),
                                          (dynalab.ode23, 1e-6)])
def test_against_dop853(name, solver, rtol):
    f, tspan, y0 = PROBLEMS[name]
    sol = solver(f, tspan, y0, dynalab.odeset(RelTol=rtol, AbsTol=rtol * 1e-3))
    ref = reference(name, sol.t)
    scale = np.max(np.abs(ref), axis=0)
    error = np.max(np.abs(sol.y - ref) / scale)
    assert error < GROWTH[name] * rtol, error
    # and not absurdly better than asked either: the test must be able to fail.
    assert error > 1e-4 * rtol


@pytest.mark.parametrize("name", PROBLEMS)
def test_dense_output_against_dop853(name):
    f, tspan, y0 = PROBLEMS[name]
    sol = dynalab.ode45(f, tspan, y0, dynalab.odeset(RelTol=1e-9, AbsTol=1e-12))
    tq = np.linspace(tspan[0], tspan[1], 777)
    ref = reference(name, tq)
    error = np.max(np.abs(sol(tq) - ref) / np.max(np.abs(ref), axis=0))
    assert error < GROWTH[name] * 1e-9


def test_explicit_times_are_interpolated_from_the_same_steps():
    f, tspan, y0 = PROBLEMS["van_der_pol"]
    opts = dynalab.odeset(RelTol=1e-7, AbsTol=1e-10)
    times = np.linspace(0, 20, 41)
    at_times = dynalab.ode45(f, times, y0, opts)
    full = dynalab.ode45(f, tspan, y0, opts)
    np.testing.assert_array_equal(at_times.t, times)
    assert at_times.stats == full.stats
    np.testing.assert_allclose(at_times.y, full(times), rtol=0, atol=1e-13)
    ref = reference("van_der_pol", times)
    assert np.max(np.abs(at_times.y - ref)) < 30 * 1e-7


def test_backward_in_time_returns_to_start():
    f, _, y0 = PROBLEMS["pendulum"]
    opts = dynalab.odeset(RelTol=1e-10, AbsTol=1e-12)
    forward = dynalab.ode45(f, [0, 3], y0, opts)
    back = dynalab.ode45(f, [3, 0], forward.y[-1], opts)
    assert np.all(np.diff(back.t) < 0)
    np.testing.assert_allclose(back.y[-1], y0, atol=1e-7)


def test_mass_matrix_equals_solving_for_the_derivative():
    mass = np.array([[2.0, 0.5], [0.5, 1.0]])
    f = PROBLEMS["van_der_pol"][0]
    opts = dynalab.odeset(RelTol=1e-8, AbsTol=1e-10)
    with_mass = dynalab.ode45(f, [0, 5], [2.0, 0.0], dynalab.odeset(opts, Mass=mass))
    explicit = dynalab.ode45(lambda t, y: np.linalg.solve(mass, f(t, y)), [0, 5], [2.0, 0.0], opts)
    # Same steps; values differ only by round-off (Cholesky vs LU solves) grown along the run.
    assert with_mass.stats == explicit.stats
    np.testing.assert_allclose(with_mass.y, explicit.y, rtol=0, atol=1e-7)
    state_dependent = dynalab.ode45(f, [0, 5], [2.0, 0.0],
                                    dynalab.odeset(opts, Mass=lambda t, y: mass))
    assert state_dependent.stats == explicit.stats
    np.testing.assert_allclose(state_dependent.y, explicit.y, rtol=0, atol=1e-7)


def test_extra_arguments_are_passed():
    def vdp(t, y, mu):
        return [y[1], mu * (1 - y[0] ** 2) * y[1] - y[0]]
    a = dynalab.ode45(vdp, [0, 5], [2.0, 0.0], None, 1.0)
    b = dynalab.ode45(van_der_pol, [0, 5], [2.0, 0.0])
    np.testing.assert_array_equal(a.y, b.y)


def test_nonnegative_keeps_component_nonnegative():
    # y' = -|y| - 1e-3 crosses zero at a finite time; NonNegative clamps it at 0 (abs()).
    f = lambda t, y: [-abs(y[0]) - 1e-3]  # noqa: E731
    sol = dynalab.ode45(f, [0, 10], [1.0], dynalab.odeset(NonNegative=[0]))
    assert np.all(sol.y[:, 0] >= 0)
    free = dynalab.ode45(f, [0, 10], [1.0])
    assert np.min(free.y) < -0.01  # without it the solution goes negative


@pytest.mark.parametrize("solver", [dynalab.ode15s, dynalab.ode23s])
def test_stiff_solvers_on_robertson(solver):
    def robertson(t, y):
        return [-0.04 * y[0] + 1e4 * y[1] * y[2],
                0.04 * y[0] - 1e4 * y[1] * y[2] - 3e7 * y[1] ** 2,
                3e7 * y[1] ** 2]
    sol = solver(robertson, [0, 40], [1.0, 0.0, 0.0], dynalab.odeset(RelTol=1e-6, AbsTol=1e-10))
    ref = solve_ivp(robertson, [0, 40], [1, 0, 0], method="Radau", rtol=1e-12, atol=1e-14,
                    dense_output=True)
    assert sol.success and sol.stats.nsteps < 1000  # an explicit solver needs ~1e5 steps
    np.testing.assert_allclose(sol.y[-1], ref.sol(40.0), rtol=1e-4, atol=1e-9)
    np.testing.assert_allclose(np.sum(sol.y, axis=1), 1.0, atol=1e-6)  # mass conservation
    np.testing.assert_allclose(sol(20.0), ref.sol(20.0), rtol=1e-3, atol=1e-9)
