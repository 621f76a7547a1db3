"""Kernels of the models derived from a Lagrangian: fast path and vectorised sweeps.

A derived model gets the kernel form of the built-in models (``kernel(x, u, c, lib)``,
generated from the same lines as its ``rhs``), so that ``simulate`` pastes it into the
scalar loop and ``sweep`` runs all variants together. References: the model's own
generated ``rhs`` (the same arithmetic, so equal bit for bit), the solver loop that
calls the right-hand side instead of inlining it, and each variant's own single run.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import sympy as sp
from sympy.physics.mechanics import dynamicsymbols

import dynalab
from dynalab.signals import as_input
from dynalab.solvers import fast
from dynalab.solvers.ode45 import ODE45
from dynalab.symbolic import from_lagrangian, load_model
from helpers import DERIVED_MODELS as MODELS
from helpers import derived_double_pendulum, derived_furuta, derived_scara
from helpers import time_derivative as _d



@pytest.mark.parametrize("name", MODELS)
def test_kernel_gives_the_numbers_of_rhs(name):
    factory, _ = MODELS[name]
    model = factory()
    assert model.has_kernel
    c = model.kernel_constants()
    rng = np.random.default_rng(4)
    for _ in range(50):
        x = rng.uniform(-2, 2, model.n_states)
        x[0] = abs(x[0]) + 0.5  # the spring pendulum's length
        u = rng.uniform(-1, 1, model.n_inputs)
        got = type(model).kernel(x.tolist(), u.tolist(), c, math)
        np.testing.assert_array_equal(got, model.rhs(0.0, x, u))


@pytest.mark.parametrize("name", MODELS)
def test_simulate_pastes_the_kernel_into_the_loop(name, monkeypatch):
    factory, u = MODELS[name]
    model = factory()
    res = dynalab.simulate(model, (0, 3), u=u)
    assert res.solution.loop == "scalar-kernel"
    # the loop that calls the generated scalar rhs: the same numbers
    u_in = as_input(model.default_u if u is None else u, model.n_inputs)
    called = fast.integrate_scalar(ODE45, model.scalar_rhs(u_in), (0, 3), model.default_x0)
    assert res.stats == called.stats
    np.testing.assert_array_equal(res.t, called.t)
    np.testing.assert_array_equal(res.x, called.y)


def test_sweep_of_a_derived_model_is_vectorised_and_equals_single_runs():
    model = derived_double_pendulum()
    masses = np.linspace(0.3, 2.0, 7)
    x0 = np.array([1.0, -0.5, 0.0, 0.0])
    batch = dynalab.sweep(model, (0, 5), x0=x0, params={"m2": masses})
    assert batch.vectorised
    for i in (0, 3, 6):
        single = dynalab.simulate(model.with_params(m2=masses[i]), (0, 5), x0=x0)
        assert batch[i].stats == single.stats
        np.testing.assert_array_equal(batch[i].t, single.t)
        np.testing.assert_array_equal(batch[i].x, single.x)
    scara = derived_scara()
    u = np.array([3.0, 2.0, 0.0, 30.0]) + np.outer(np.linspace(-1, 1, 40), [1.0, 0.5, 0.2, 5.0])
    batch = dynalab.sweep(scara, (0, 10), u=u)
    assert batch.vectorised
    for i in (0, 17, 39):
        single = dynalab.simulate(scara, (0, 10), u=u[i])
        assert batch[i].stats == single.stats
        np.testing.assert_array_equal(batch[i].x, single.x)


def test_no_kernel_for_time_or_other_functions_and_those_still_run():
    th = dynamicsymbols("th")
    m, g, w = sp.symbols("m g w", positive=True)
    t = dynamicsymbols._t
    L = m * _d(th) ** 2 / 2 + m * g * sp.cos(th)
    timed = from_lagrangian(L, th, params={m: 1.0, g: 9.81, w: 2.0},
                            forces=[sp.sin(w * t)], name="forced_pendulum")
    stepped = from_lagrangian(L, th, params={m: 1.0, g: 9.81, w: 2.0},
                              forces=[sp.Heaviside(th)], name="kicked_pendulum")
    for model in (timed, stepped):
        assert not model.has_kernel
        res = dynalab.simulate(model, (0, 2), x0=[0.3, 0.0])
        ref = dynalab.ode45(lambda tt, x, model=model: model.rhs(tt, x, None), (0, 2),
                            [0.3, 0.0])
        assert res.stats == ref.stats
        np.testing.assert_allclose(res.x, ref.y, rtol=1e-12, atol=1e-12)


def test_mass_matrix_not_positive_definite_at_x0_is_still_reported():
    y = dynamicsymbols("y")
    m = sp.Symbol("m")
    model = from_lagrangian(m * (1 + y) * _d(y) ** 2 / 2, [y], params={m: 1.0})
    assert model.has_kernel
    with pytest.raises(np.linalg.LinAlgError, match="positive definite"):
        dynalab.simulate(model, (0, 1), x0=[-2.0, 0.0])
