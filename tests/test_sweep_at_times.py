"""``SweepResult.at_times()``: every variant's states at the explicit output times at once.

The references are independent of ``solvers/column_output.py``: ``batch[i].x`` built the
old way (``batch.py``'s ``build``, ``assemble_output``) padded with NaN beyond the times
variant i reached, and ``dynalab.simulate`` of variant i alone with the same tspan. The
comparisons are bit for bit (``np.array_equal``, NaN equal to NaN).
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest

import dynalab
from dynalab import dist
from dynalab.ensembles import Summary
from dynalab.models import DrivenPendulum, FurutaPendulum, MassSpringDamper, Scara
from dynalab.solvers import column_output, vectorised
from dynalab.solvers.step_control import SolverWarning

B = 40  # more than vectorised.SCALAR_TAIL: the vectorised loop takes steps


def _padded(batch, T):
    """``batch[i].x`` stacked, NaN rows after the last time variant i reached."""
    n = batch.model.n_states
    out = np.full((len(batch), T, n), np.nan)
    for i in range(len(batch)):
        out[i, :len(batch[i].t)] = batch[i].x
    return out


def _spread(lo, hi):
    return np.linspace(lo, hi, B)


def _cases():
    """name -> (model, tspan, sweep keywords, solver, variant i -> simulate keywords)."""
    u_scara = np.column_stack([_spread(1, 5), _spread(1.5, 2.5), _spread(-0.2, 0.2),
                               np.full(B, 30.0)])
    x0_fur = np.column_stack([np.zeros(B), _spread(0.1, 0.8), np.zeros(B), np.zeros(B)])
    masses = _spread(0.05, 0.15)
    x0_pend = np.column_stack([_spread(0.2, 3.0), np.zeros(B)])
    irregular = np.array([0.0, 0.013, 0.1, 0.37, 0.5, 0.9, 1.3, 1.77, 2.0])
    return {
        "scara-ode45-grid": (Scara(), np.linspace(0, 2, 41), {"u": u_scara}, "ode45",
                             lambda i: dict(model=Scara(), u=u_scara[i])),
        "scara-ode45-irregular": (Scara(), irregular, {"u": u_scara}, "ode45",
                                  lambda i: dict(model=Scara(), u=u_scara[i])),
        "furuta-ode45": (FurutaPendulum(b0=0.01), np.linspace(0, 2, 33),
                         {"x0": x0_fur, "u": [0.0], "params": {"m1": masses}}, "ode45",
                         lambda i: dict(model=FurutaPendulum(b0=0.01, m1=masses[i]),
                                        x0=x0_fur[i], u=[0.0])),
        "furuta-ode45-backward": (FurutaPendulum(b0=0.01), np.linspace(1, -1, 17),
                                  {"x0": x0_fur, "u": [0.0]}, "ode45",
                                  lambda i: dict(model=FurutaPendulum(b0=0.01), x0=x0_fur[i],
                                                 u=[0.0])),
        "pendulum-ode23": (DrivenPendulum(), np.linspace(0, 5, 26), {"x0": x0_pend, "u": [0.0]},
                           "ode23", lambda i: dict(model=DrivenPendulum(), x0=x0_pend[i],
                                                   u=[0.0])),
        "pendulum-ode23-irregular": (DrivenPendulum(), np.array([0.0, 0.001, 0.7, 2.2, 4.999, 5.0]),
                                     {"x0": x0_pend, "u": [0.0]}, "ode23",
                                     lambda i: dict(model=DrivenPendulum(), x0=x0_pend[i],
                                                    u=[0.0])),
    }


CASES = _cases()


@pytest.mark.parametrize("tail", [vectorised.SCALAR_TAIL, 0],
                         ids=["with-scalar-tail", "all-vectorised"])
@pytest.mark.parametrize("name", CASES)
def test_at_times_is_each_built_run_and_each_single_run_bit_for_bit(name, tail):
    model, tspan, kw, solver, single = CASES[name]
    batch = dynalab.sweep(model, tspan, solver=solver, scalar_tail=tail, **kw)
    assert batch.vectorised
    X = batch.at_times()
    assert X.shape == (B, len(tspan), model.n_states)
    assert np.array_equal(X, _padded(batch, len(tspan)), equal_nan=True)
    for i in (0, B // 2, B - 1):
        alone = dynalab.simulate(tspan=tspan, solver=solver, **single(i))
        assert np.array_equal(alone.t, tspan)
        assert np.array_equal(X[i], alone.x)


@pytest.mark.parametrize("name", ["scara-ode45-grid", "pendulum-ode23", "stopping"])
def test_blocks_of_pairs_do_not_change_a_bit(monkeypatch, name):
    """The pairs taken a few at a time (blocks that end inside a variant, or hold variants
    without steps): the interpolant's matmul products give the same bits."""
    if name == "stopping":
        batch, times, _k = _stopping_sweep(600)
    else:
        model, times, kw, solver, _single = CASES[name]
        batch = dynalab.sweep(model, times, solver=solver, **kw)
    whole = batch.at_times()
    assert np.array_equal(whole, _padded(batch, len(times)), equal_nan=True)
    for floats in (1, 100, 200, 3000):  # blocks of 1 pair, a few pairs, ~50 pairs
        monkeypatch.setattr(column_output, "BLOCK_FLOATS", floats)
        assert np.array_equal(batch.at_times(), whole, equal_nan=True)


def _stopping_sweep(max_steps, **kw):
    """Mass-spring variants, every other one stiff: stopped by MaxSteps, some before any step."""
    k = np.tile([20.0, 1e10, 20.0, 1e6], B // 4)
    times = np.linspace(0, 1, 21)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", SolverWarning)
        batch = dynalab.sweep(MassSpringDamper(), times, x0=[1.0, 0.0], params={"k": k},
                              max_steps=max_steps, max_step=1.0, **kw)
    return batch, times, k


@pytest.mark.parametrize("max_steps", [1, 5, 600])
def test_variants_stopped_by_maxsteps_nan_beyond_their_last_output_time(max_steps):
    batch, times, k = _stopping_sweep(max_steps)
    X = batch.at_times()
    assert not batch.success.all()
    assert np.array_equal(X, _padded(batch, len(times)), equal_nan=True)
    if max_steps <= 5:
        assert any(s.nsteps == 0 for s in batch.stats)  # some took no step at all
    else:  # some took steps but reached no output time after t0
        assert any(s.nsteps > 0 and np.isnan(X[i, 1:]).all()
                   for i, s in enumerate(batch.stats))
    for i in range(4):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", SolverWarning)
            alone = dynalab.simulate(MassSpringDamper(k=k[i]), times, x0=[1.0, 0.0],
                                     max_steps=max_steps, max_step=1.0)
        reached = len(alone.t)
        assert np.array_equal(X[i, :reached], alone.x)
        assert np.isnan(X[i, reached:]).all()
        assert np.array_equal(X[i, 0], [1.0, 0.0])  # the first row, even without a step


def test_sampled_parameters():
    times = np.linspace(0, 1, 26)
    u = [3.0, 2.0, 0.0, 30.0]
    batch = dynalab.sweep(Scara(), times, u=u, n=B, seed=3,
                          params={"m1": dist.normal(15.0, 0.5)})
    X = batch.at_times()
    assert np.array_equal(X, _padded(batch, len(times)), equal_nan=True)
    masses = batch.samples["params.m1"]
    for i in (0, 17, B - 1):
        alone = dynalab.simulate(Scara(m1=masses[i]), times, u=u)
        assert np.array_equal(X[i], alone.x)


def test_without_explicit_times_or_run_one_by_one_it_builds_the_runs():
    u = np.column_stack([_spread(1, 5), np.full(B, 2.0), np.zeros(B), np.full(B, 30.0)])
    ends = dynalab.sweep(Scara(), (0, 1), u=u)  # no explicit times: the runs' own rows
    X = ends.at_times((0.0, 1.0))
    assert np.array_equal(X[:, 0], ends.x0) and np.array_equal(X[:, 1], ends.final_states())
    times = np.linspace(0, 1, 11)
    alone = dynalab.sweep(Scara(), times, u=u[:3], solver="ode15s")  # one by one
    assert not alone.vectorised
    expected = _padded(alone, len(times))
    assert np.array_equal(alone.at_times(times), expected, equal_nan=True)
    assert np.array_equal(alone.at_times(), expected, equal_nan=True)


@pytest.mark.parametrize("grid", [np.linspace(0, 1, 11), np.linspace(0.05, 0.95, 7),
                                  np.array([0.0, 0.33, 0.5]), np.array([0.5, 0.8, 1.0])],
                         ids=["with-t0-and-tf", "without-t0-and-tf", "with-t0", "with-tf"])
def test_summary_from_at_times_equals_the_built_runs(grid):
    """The summary's exact statistics (min, max, exact quantiles, count) against the full
    sweep's runs at the summary's time grid (t0 and tf added to the runs' tspan)."""
    batch, _times, k = _stopping_sweep(600)
    run_tspan = np.unique(np.concatenate([[0.0], grid, [1.0]]))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", SolverWarning)
        full = dynalab.sweep(MassSpringDamper(), run_tspan, x0=[1.0, 0.0], params={"k": k},
                             max_steps=600, max_step=1.0)
        res = dynalab.sweep(MassSpringDamper(), (0, 1), x0=[1.0, 0.0], params={"k": k},
                            max_steps=600, max_step=1.0, output=Summary(grid), chunk=9)
    rows = _padded(full, len(run_tspan))[:, np.searchsorted(run_tspan, grid)]
    reached = ~np.isnan(rows[:, :, 0])
    np.testing.assert_array_equal(res.count, reached.sum(axis=0))
    np.testing.assert_array_equal(res.min, np.nanmin(rows, axis=0))
    np.testing.assert_array_equal(res.max, np.nanmax(rows, axis=0))
    for t in range(len(grid)):
        np.testing.assert_array_equal(res.quantiles[:, t],
                                      np.quantile(rows[reached[:, t], t], res.quantile_levels,
                                                  axis=0, method="linear"))
    assert res.failed == int(np.sum(~full.success))
    assert all("MaxSteps" in message for _i, message in res.messages)
