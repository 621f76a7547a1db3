"""sweep(): every variant equals its own single run (same steps, values to round-off)."""

import numpy as np
import pytest

import dynalab
from dynalab import odeset, simulate, sweep
from dynalab.models import FurutaPendulum, Scara
from dynalab.models.registry import MODELS


def assert_same_run(batch_run, single):
    # Same steps; values to round-off (NumPy's vectorised sin/cos may differ from math's
    # by an ulp, which grows along a sensitive run).
    assert batch_run.stats == single.stats
    assert batch_run.x.shape == single.x.shape
    np.testing.assert_allclose(batch_run.t, single.t, rtol=1e-9, atol=0)
    scale = np.max(np.abs(single.x), axis=0)
    assert np.max(np.abs(batch_run.x - single.x) / scale) < 1e-9


def test_sweep_over_inputs_equals_single_runs():
    rng = np.random.default_rng(3)
    B = 40
    U = np.column_stack([rng.uniform(1, 5, B), rng.uniform(0, 3, B), np.zeros(B),
                         rng.uniform(29, 31, B)])
    batch = sweep(Scara(), (0, 10), u=U)
    assert len(batch) == B and batch.vectorised
    # Different torques give different step sequences: the test covers per-variant control.
    assert len({s.nsteps for s in batch.stats}) > 3
    for i in range(0, B, 3):
        assert_same_run(batch[i], simulate(Scara(), (0, 10), u=U[i]))
    np.testing.assert_array_equal(batch[5]["tau1"], U[5, 0])


@pytest.mark.parametrize("opts", [{}, {"RelTol": 1e-7, "AbsTol": 1e-9}, {"NormControl": "on"},
                                  {"Refine": 1, "MaxStep": 0.2, "InitialStep": 1e-3}])
def test_sweep_over_parameters_and_initial_states(opts):
    masses = np.linspace(0.2, 0.4, 7)
    x0 = np.column_stack([np.zeros(7), np.linspace(0.3, 1.0, 7), np.zeros(7), np.zeros(7)])
    # 2 s: the pendulum falls over; longer runs amplify the ulps of sin/cos (NumPy 1.24).
    batch = sweep(FurutaPendulum(b0=0.01), (0, 2), x0=x0, u=[0.0], params={"m1": masses},
                  options=odeset(**opts))
    for i in range(7):
        single = simulate(FurutaPendulum(b0=0.01, m1=masses[i]), (0, 2), x0=x0[i], u=[0.0],
                          options=odeset(**opts))
        assert_same_run(batch[i], single)
        assert batch[i].model.params["m1"] == masses[i]


def test_sweep_with_explicit_times_backward_and_ode23():
    times = np.linspace(3, 0, 13)
    x0 = np.array([[0.0, 0.2, 0.0, 0.0], [0.1, -0.3, 0.5, 0.0]])
    for solver in ("ode45", "ode23"):
        batch = sweep(FurutaPendulum(), times, x0=x0, u=[0.0], solver=solver)
        for i in range(2):
            single = simulate(FurutaPendulum(), times, x0=x0[i], u=[0.0], solver=solver)
            assert_same_run(batch[i], single)
            np.testing.assert_array_equal(batch[i].t, times)


class _NoKernel(dynalab.models.Model):
    """A model with a NumPy rhs only."""

    name = "no_kernel"
    description = "x' = -a x"
    equations = "x' = -a x"
    state_names = ("x",)
    state_units = ("1",)
    parameters = (dynalab.models.Parameter("a", 1.0, "1/s", "rate"),)

    @property
    def default_x0(self):
        return np.array([1.0])

    def rhs(self, t, x, u):
        return -self.params["a"] * x


def test_models_without_kernel_and_signals_run_one_by_one():
    batch = sweep(_NoKernel(), (0, 5), params={"a": [0.5, 1.0, 2.0]})
    assert not batch.vectorised and len(batch) == 3
    for i, a in enumerate([0.5, 1.0, 2.0]):
        single = simulate(_NoKernel(a=a), (0, 5))
        np.testing.assert_array_equal(batch[i].x, single.x)
        np.testing.assert_allclose(batch[i].x[:, 0], np.exp(-a * batch[i].t), rtol=1e-3, atol=1e-5)
    shared_signal = sweep(FurutaPendulum(), (0, 2), x0=np.zeros((2, 4)))  # default pulse input
    assert not shared_signal.vectorised
    assert_same_run(shared_signal[1], simulate(FurutaPendulum(), (0, 2)))


def test_failed_variants_are_reported():
    # A huge torque on one variant is fine; a non-finite parameter is refused up front.
    with pytest.raises(ValueError, match="params\\['m1'\\]"):
        sweep(Scara(), (0, 1), params={"m1": [1.0, np.nan]})
    with pytest.raises(ValueError, match="another argument makes"):
        sweep(Scara(), (0, 1), u=np.zeros((3, 4)), params={"m1": [1.0, 2.0]})
    with pytest.raises(ValueError, match="u must have shape"):
        sweep(Scara(), (0, 1), u=np.zeros((3, 5)))
    with pytest.raises(TypeError, match="no parameter 'mass'"):
        sweep(Scara(), (0, 1), params={"mass": [1.0]})
    with pytest.raises(IndexError):
        sweep(Scara(), (0, 1), u=np.zeros((2, 4)))[2]


def test_progress_is_written_when_asked(capsys):
    sweep(Scara(), (0, 1), u=np.zeros((5, 4)), progress=True)
    assert "sweep: 5/5 variants done" in capsys.readouterr().err


def test_final_states_are_each_runs_last_row():
    U = np.array([[3.0, 2.0, 0.0, 30.0], [1.0, 0.0, 0.0, 29.0], [0.0, 0.0, 0.0, 29.43]])
    batch = sweep(Scara(), (0, 2), u=U)
    expected = np.array([simulate(Scara(), (0, 2), u=row).x[-1] for row in U])
    np.testing.assert_allclose(batch.final_states(), expected, rtol=1e-12, atol=1e-14)


@pytest.mark.parametrize("name", sorted(MODELS))
def test_every_builtin_model_sweeps_vectorised(name):
    """Each built-in model's first parameter varied by +-10 %: all variants at once."""
    model = MODELS[name]()
    first = model.parameters[0].name
    values = model.params[first] * np.linspace(0.9, 1.1, 5)
    u = np.full(model.n_inputs, 0.5)
    x0 = np.asarray(model.default_x0, dtype=float) + 0.1
    batch = sweep(model, (0, 2), x0=x0, u=u, params={first: values})
    assert batch.vectorised
    for i in (0, 2, 4):
        single = simulate(type(model)(**{first: values[i]}), (0, 2), x0=x0, u=u)
        assert batch[i].stats == single.stats
        np.testing.assert_array_equal(batch[i].t, single.t)
        np.testing.assert_array_equal(batch[i].x, single.x)


def test_step_law_power_is_libms():
    """The sweep's pow (NumPy's where it agrees with libm) equals Python's float pow."""
    from dynalab.solvers.step_control import pow_libm, step_factor_columns

    values = np.random.default_rng(5).uniform(1e-3, 1e3, 5000)
    for exponent in (1 / 5, 1 / 4, 1 / 3):
        np.testing.assert_array_equal(pow_libm(values, exponent),
                                      [v ** exponent for v in values.tolist()])
    err = np.concatenate([values, [0.0, np.inf, np.nan]])
    fac = 0.9 ** 0.2
    expected = [min(max(f, 0.8), 1.5) if f == f else 0.8
                for f in (fac * (1.0 / (e + 2.220446049250313e-16)) ** 0.2 if e == e else np.nan
                          for e in err.tolist())]
    np.testing.assert_array_equal(step_factor_columns(err + 2.220446049250313e-16, 0.2, fac),
                                  expected)
