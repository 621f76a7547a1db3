"""Convergence orders measured on problems with closed-form solutions."""

import numpy as np
import pytest

import dynalab
from dynalab.solvers.tableaus import BOGACKI_SHAMPINE_32, DORMAND_PRINCE_54


def f_exp_sin(t, y):
    # y' = y cos t, y(0) = 1  ->  y = exp(sin t)
    return y * np.cos(t)


def f_rotation(t, y):
    # Harmonic oscillator: y = [cos t, -sin t]
    return np.array([y[1], -y[0]])


T_END = 3.0


def exact(t):
    return np.exp(np.sin(t))


def observed_order(errors, steps):
    slopes = np.diff(np.log(errors)) / np.diff(np.log(steps))
    return slopes


def forced_fixed_step(h):
    # Huge tolerances accept every step; InitialStep = MaxStep = h then fixes the step.
    return dynalab.odeset(RelTol=1e6, AbsTol=1e6, InitialStep=h, MaxStep=h, Refine=1)


@pytest.mark.parametrize("solver, order, steps", [
    (dynalab.ode45, 5, [0.3, 0.15, 0.075, 0.0375]),
    (dynalab.ode23, 3, [0.1, 0.05, 0.025, 0.0125]),
])
def test_adaptive_pairs_order(solver, order, steps):
    errors = []
    for h in steps:
        sol = solver(f_exp_sin, [0, T_END], [1.0], forced_fixed_step(h))
        assert sol.stats.nsteps == int(np.ceil(T_END / h - 1e-9))
        errors.append(abs(sol.y[-1, 0] - exact(T_END)))
    slopes = observed_order(errors, steps)
    assert np.all(np.abs(slopes - order) < 0.35), slopes


def _rk_run(a, weights, c, h, n_steps, f, y0):
    """An independent textbook RK loop (used to check the embedded weights)."""
    y, t = np.array(y0, dtype=float), 0.0
    s = len(c)
    for _ in range(n_steps):
        k = np.zeros((s, y.size))
        for i in range(s):
            k[i] = f(t + c[i] * h, y + h * sum(a[i, j] * k[j] for j in range(i)))
        y = y + h * sum(weights[i] * k[i] for i in range(s))
        t += h
    return y


@pytest.mark.parametrize("pair, order", [(DORMAND_PRINCE_54, 4), (BOGACKI_SHAMPINE_32, 2)])
def test_embedded_solution_order(pair, order):
    counts = np.array([20, 40, 80, 160])
    end = np.array([np.cos(T_END), -np.sin(T_END)])
    errors = [np.max(np.abs(_rk_run(pair.a, pair.b_hat, pair.c, T_END / m, m, f_rotation,
                                    [1.0, 0.0]) - end)) for m in counts]
    slopes = observed_order(errors, T_END / counts)
    assert np.all(np.abs(slopes - order) < 0.3), slopes


@pytest.mark.parametrize("solver, order", [
    (dynalab.euler, 1), (dynalab.heun, 2), (dynalab.rk4, 4),
])
def test_fixed_step_order(solver, order):
    steps = np.array([0.1, 0.05, 0.025, 0.0125])
    errors = []
    for h in steps:
        sol = solver(f_rotation, [0, T_END], [1.0, 0.0], h)
        assert sol.stats.nsteps == int(np.ceil(T_END / h - 1e-9))
        errors.append(np.max(np.abs(sol.y[-1] - [np.cos(T_END), -np.sin(T_END)])))
    slopes = observed_order(errors, steps)
    assert np.all(np.abs(slopes - order) < 0.2), slopes


def test_dp5_interpolant_order():
    # Dense output between steps: the quartic is 4th-order accurate (error ~ h^5 locally).
    steps = np.array([0.3, 0.15, 0.075])
    errors = []
    for h in steps:
        sol = dynalab.ode45(f_exp_sin, [0, T_END], [1.0], forced_fixed_step(h))
        tq = np.arange(h / 3, T_END, h)  # inside the steps, never at their ends
        errors.append(np.max(np.abs(sol(tq)[:, 0] - exact(tq))))
    slopes = observed_order(errors, steps)
    assert np.all(slopes > 3.7), slopes


def test_refined_rows_lie_on_the_solution():
    sol = dynalab.ode45(f_exp_sin, [0, T_END], [1.0], dynalab.odeset(RelTol=1e-8, AbsTol=1e-10))
    t, y = sol
    assert len(t) == 4 * sol.stats.nsteps + 1
    np.testing.assert_allclose(y[:, 0], exact(t), rtol=1e-7)
