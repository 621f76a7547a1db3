"""The repeated call of ``simulate(..., backend="numba")`` (``dynalab/simulate_lane.py``).

Reference: the same call with ``backend="python"`` (the generated Python loop and NumPy's
rows, themselves checked against GNU Octave by ``test_fast_path.py`` and
``test_compiled_parity.py``): the repeated call must give the same ``t``, states, inputs,
statistics, message and dense output ``sol(tq)``, bit for bit. That the lane ran is seen
from outside: the full path's solver (``fast.integrate_scalar``) is not entered. Where
the lane must not answer (a stop, a long run, a bad ``x0``, options changed in place, no
compiled sweep function), the full path runs and says what it says with the Python loop.

Compiles the SCARA ode45 loop and sweep function, and a pendulum's ode23 (once per test
process, in this module's own cache folder).
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest

import dynalab
from dynalab.models import DrivenPendulum, Scara
from dynalab.solvers import compiled_sweep, fast
from dynalab.solvers.step_control import SolverWarning
from helpers import SCARA_TAU, compiled_loops_of_this_module, own_cache_folder

_KEPT: dict = {}


@pytest.fixture(scope="module", autouse=True)
def _numba(tmp_path_factory):
    with compiled_loops_of_this_module(_KEPT, tmp_path_factory.mktemp("numba-lane")) as numba:
        yield numba


@pytest.fixture
def full_path(monkeypatch):
    """Counts the calls that enter the full path's solver."""
    calls = []
    real = fast.integrate_scalar

    def counting(*args, **kw):
        calls.append(args[2])
        return real(*args, **kw)

    monkeypatch.setattr(fast, "integrate_scalar", counting)
    return calls


@pytest.fixture(scope="module")
def scara():
    """A SCARA model object whose sweep function is compiled (a sweep of two variants)."""
    model = Scara()
    dynalab.sweep(model, (0, 10), u=np.array([SCARA_TAU, SCARA_TAU]), backend="numba",
                  progress=False)
    return model


def _assert_same(a, b):
    """``a`` (the lane) is ``b`` (the Python loop) bit for bit."""
    assert a.solution.loop == "compiled"
    assert np.array_equal(a.t, b.t) and np.array_equal(a.x, b.x) and np.array_equal(a.u, b.u)
    assert a.stats == b.stats
    assert (a.success, a.message, a.solver, a.lang) == (b.success, b.message, b.solver, b.lang)
    tq = np.random.default_rng(5).uniform(min(b.t[0], b.t[-1]), max(b.t[0], b.t[-1]), 50)
    assert np.array_equal(a.solution(tq), b.solution(tq))
    assert np.array_equal(a.solution(b.t[-1]), b.solution(b.t[-1]))


CALLS = {
    "paper run": dict(),
    "another x0": dict(x0=[0.1, -0.2, 0.3, 0.0, 0.0, 0.5, 0.0, -1.0]),
    "another input": dict(u=[2.0, 1.0, 0.5, 10.0]),
    "tolerance keywords, Refine 1": dict(reltol=1e-7, abstol=1e-9, refine=1),
    "vector AbsTol, MaxStep, InitialStep": dict(options=dynalab.odeset(
        AbsTol=[1e-6, 1e-7, 1e-6, 1e-8, 1e-6, 1e-6, 1e-5, 1e-6], MaxStep=0.05,
        InitialStep=1e-3)),
    "backward, Spanish": dict(tspan=(1.0, 0.0), lang="es"),
}


@pytest.mark.parametrize("case", CALLS)
def test_repeated_call_is_the_python_run_bit_for_bit(scara, full_path, case):
    kw = dict(CALLS[case])
    tspan = kw.pop("tspan", (0, 10))
    kw.setdefault("u", SCARA_TAU)
    reference = dynalab.simulate(scara, tspan, backend="python", **kw)
    first = dynalab.simulate(scara, tspan, backend="numba", **kw)  # (a lane is made)
    entered = len(full_path)
    for _ in range(3):
        _assert_same(dynalab.simulate(scara, tspan, backend="numba", **kw), reference)
    assert len(full_path) == entered  # (the repeated calls take the lane)
    _assert_same(first, reference)


def test_x0_changes_from_call_to_call(scara, full_path):
    rng = np.random.default_rng(19)
    dynalab.simulate(scara, (0, 2), u=SCARA_TAU, backend="numba")
    entered = len(full_path)
    for _ in range(5):
        x0 = rng.normal(scale=0.3, size=8)
        lane = dynalab.simulate(scara, (0, 2), x0=x0, u=SCARA_TAU, backend="numba")
        _assert_same(lane, dynalab.simulate(scara, (0, 2), x0=x0, u=SCARA_TAU,
                                            backend="python"))
    assert len(full_path) == entered + 5  # (only the Python references)


def test_options_changed_in_place_are_another_call(scara):
    opts = dynalab.odeset(RelTol=1e-6)
    for _ in range(2):
        loose = dynalab.simulate(scara, (0, 10), u=SCARA_TAU, options=opts, backend="numba")
    opts.RelTol, opts.AbsTol = 1e-9, 1e-11
    lane = dynalab.simulate(scara, (0, 10), u=SCARA_TAU, options=opts, backend="numba")
    reference = dynalab.simulate(scara, (0, 10), u=SCARA_TAU, options=opts, backend="python")
    _assert_same(lane, reference)
    assert reference.stats.nsteps > 2 * loose.stats.nsteps  # (the tighter tolerances)


def _both_warned(call):
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        res = call()
    return res, [str(w.message) for w in caught if issubclass(w.category, SolverWarning)]


def test_a_run_that_stops_is_run_by_the_full_path(scara, full_path):
    for _ in range(3):
        res, said = _both_warned(lambda: dynalab.simulate(scara, (0, 10), u=SCARA_TAU,
                                                          max_steps=20, backend="numba"))
        assert not res.success and len(said) == 1 and "MaxSteps" in said[0]
    ref, said_ref = _both_warned(lambda: dynalab.simulate(scara, (0, 10), u=SCARA_TAU,
                                                          max_steps=20, backend="python"))
    assert said == said_ref and res.message == ref.message
    assert np.array_equal(res.x, ref.x) and res.stats == ref.stats
    assert len(full_path) == 4  # (every call: the lane returns only runs that reach tf)


def test_a_long_run_is_run_by_the_full_path(scara, full_path):
    """More than 2047 attempts: the monitor's first look would come, so the full path."""
    kw = dict(u=SCARA_TAU, reltol=1e-12, abstol=1e-14, backend="numba")
    runs = [dynalab.simulate(scara, (0, 40), **kw) for _ in range(2)]
    assert len(full_path) == 2 and runs[1].stats.nsteps + runs[1].stats.nfailed > 2047
    _assert_same(runs[1], dynalab.simulate(scara, (0, 40), u=SCARA_TAU, reltol=1e-12,
                                           abstol=1e-14, backend="python"))


@pytest.mark.parametrize("x0,said", [([np.nan] + [0.0] * 7, "finite"),
                                     ([0.0] * 7, "x0 must have 8 values")])
def test_a_bad_x0_gets_the_full_paths_message(scara, x0, said):
    dynalab.simulate(scara, (0, 1), u=SCARA_TAU, backend="numba")
    for backend in ("numba", "python"):
        with pytest.raises(ValueError, match=said):
            dynalab.simulate(scara, (0, 1), x0=x0, u=SCARA_TAU, backend=backend)


def test_no_lane_without_the_sweep_function_nor_for_auto(scara, full_path, tmp_path):
    forgotten = compiled_sweep.clear_sweeps()
    try:
        with own_cache_folder(tmp_path):  # (nor in the disk cache)
            for _ in range(3):
                res = dynalab.simulate(scara, (0, 3), u=SCARA_TAU, backend="numba")
        assert len(full_path) == 3  # (the lane never compiles the sweep's function)
    finally:
        compiled_sweep.restore_sweeps(forgotten)
    for _ in range(2):
        auto = dynalab.simulate(scara, (0, 3), u=SCARA_TAU)  # ("auto": always the full path)
    assert len(full_path) == 5
    _assert_same(res, auto)
    dynalab.simulate(scara, (0, 3), u=SCARA_TAU, backend="numba")
    dynalab.simulate(scara, (0, 3), u=SCARA_TAU, backend="numba")
    assert len(full_path) == 6  # (once the sweep's function is back: the lane)


def test_ode23_on_a_pendulum(full_path):
    model = DrivenPendulum()
    tspan, kw = (0, 6), dict(x0=[2.5, 0.0], u=0.3, solver="ode23")
    dynalab.sweep(model, tspan, u=np.array([[0.3], [0.2]]), x0=kw["x0"], solver="ode23",
                  backend="numba", progress=False)
    runs = [dynalab.simulate(model, tspan, backend="numba", **kw) for _ in range(3)]
    assert len(full_path) == 1
    _assert_same(runs[2], dynalab.simulate(model, tspan, backend="python", **kw))


def test_repeated_calls_by_name(scara, full_path):
    """``simulate("scara", ...)``: the registry name stands for one default model."""
    runs = [dynalab.simulate("scara", (0, 10), u=SCARA_TAU, backend="numba") for _ in range(3)]
    assert len(full_path) <= 1  # (none if an earlier call by name left the lane)
    assert runs[1].model is runs[2].model and runs[2].model.params == Scara().params
    _assert_same(runs[2], dynalab.simulate("scara", (0, 10), u=SCARA_TAU, backend="python"))
    other = dynalab.simulate("SCARA", (0, 10), u=SCARA_TAU, backend="numba")  # (a new model)
    assert other.model is not runs[2].model and np.array_equal(other.x, runs[2].x)


def test_inputs_change_from_call_to_call(scara, full_path):
    """One lane serves every constant input given as numbers (a loop over a torque)."""
    dynalab.simulate(scara, (0, 5), u=SCARA_TAU, backend="numba")
    entered = len(full_path)
    for tau in ([1.0, 2.0, 0.0, 30.0], (3.0, 1.5, 0.2, 25.0), np.array([4, 2, 0, 35])):
        lane = dynalab.simulate(scara, (0, 5), u=tau, backend="numba")
        _assert_same(lane, dynalab.simulate(scara, (0, 5), u=tau, backend="python"))
    assert len(full_path) == entered + 3  # (only the Python references)
    for bad, said in (([1.0, 2.0, 0.0], "4 values"), ([1.0, np.inf, 0.0, 1.0], "finite")):
        for backend in ("numba", "python"):  # (the full path's messages, both backends)
            with pytest.raises(ValueError, match=said):
                dynalab.simulate(scara, (0, 5), u=bad, backend=backend)


def test_keys_tell_types_and_shapes_apart(scara, full_path):
    """A keyword's type is part of the call (odeset reads refine=4.0 on its own), a bad
    one gets odeset's message, and a one-input model takes a number or a 0-d array."""
    for _ in range(2):
        dynalab.simulate(scara, (0, 2), u=SCARA_TAU, refine=4, backend="numba")
    for _ in range(2):
        _assert_same(dynalab.simulate(scara, (0, 2), u=SCARA_TAU, refine=4.0, backend="numba"),
                     dynalab.simulate(scara, (0, 2), u=SCARA_TAU, refine=4.0, backend="python"))
    for backend in ("numba", "python"):
        with pytest.raises(ValueError, match="Refine"):
            dynalab.simulate(scara, (0, 2), u=SCARA_TAU, refine=4.5, backend=backend)
    model = DrivenPendulum()
    kw = dict(x0=[2.5, 0.0], solver="ode23")
    for u in (0.3, np.array(0.3), np.array([0.3]), [0.3]):
        _assert_same(dynalab.simulate(model, (0, 6), u=u, backend="numba", **kw),
                     dynalab.simulate(model, (0, 6), u=0.3, backend="python", **kw))


def test_a_lane_result_pickles_and_copies(scara):
    import copy
    import pickle

    for _ in range(2):
        res = dynalab.simulate(scara, (0, 10), u=SCARA_TAU, backend="numba")
    reference = dynalab.simulate(scara, (0, 10), u=SCARA_TAU, backend="python")
    for again in (pickle.loads(pickle.dumps(res)), copy.deepcopy(res)):
        _assert_same(again, reference)
