"""The generated scalar loop (dynalab.solvers.fast) against Octave and the NumPy path."""

from __future__ import annotations

import numpy as np
import pytest

import dynalab
from dynalab.models import DoublePendulum, FurutaPendulum, Scara
from dynalab.models.registry import MODELS
from dynalab.signals import as_input
from dynalab.simulate import simulate
from dynalab.solvers import fast
from dynalab.solvers.loop_choice import choose_loop
from dynalab.solvers.ode23 import ODE23
from dynalab.solvers.ode45 import ODE45
from helpers import edge_kernel as _edge_kernel
from helpers import kernel_writing_x as _kernel_writing_x
from parity_common import PROBLEMS, describe_mismatch, standard_cases

CASES = standard_cases()
METHODS = {"ode45": ODE45, "ode23": ODE23}


def scalar_form(f):
    """A NumPy right-hand side in the fast path's form: lists of floats in and out."""
    return lambda t, x: np.asarray(f(t, np.array(x)), dtype=float).tolist()


def _octave_cases():
    cases = [c.octave_case(solver) for solver in METHODS for c in CASES]
    for case, c in zip(cases, [c for _ in METHODS for c in CASES]):
        case.name = f"{case.solver}:{c.name}"
    return cases


#: The Octave runs this module compares with: the parity modules' standard cases, solved
#: once per test run for all of them (conftest.py).
OCTAVE_CASES = _octave_cases()


@pytest.fixture(scope="module")
def octave_results(octave_references):
    return octave_references.solve(OCTAVE_CASES)


@pytest.mark.parametrize("solver", METHODS)
@pytest.mark.parametrize("case", CASES, ids=[c.name for c in CASES])
def test_fast_path_matches_octave(solver, case, octave_results):
    ref = octave_results[f"{solver}:{case.name}"]
    f = scalar_form(PROBLEMS[case.problem][1])
    sol = fast.integrate_scalar(METHODS[solver], f, case.tspan, case.y0,
                                dynalab.odeset(**case.solver_options()))
    problems = describe_mismatch(case.name, sol.t, sol.y, sol.stats, ref, case.rtol_t,
                                 case.rtol_y)
    assert not problems, "\n".join(problems)


@pytest.mark.parametrize("solver", METHODS)
@pytest.mark.parametrize("opts", [{}, {"RelTol": 1e-7, "AbsTol": 1e-9}, {"NormControl": "on"},
                                  {"Refine": 7}, {"MaxStep": 0.3, "InitialStep": 0.05}])
def test_fast_path_equals_numpy_path_on_the_paper_models(solver, opts):
    for model, u, x0 in ((Scara(), np.array([3.0, 2, 0, 30]), np.zeros(8)),
                         (FurutaPendulum(b0=0.01), np.array([0.0]), np.array([0, 0.1, 0, 0]))):
        numpy_sol = getattr(dynalab, solver)(lambda t, x: model.rhs(t, x, u), [0, 4], x0,
                                             dynalab.odeset(**opts), loop="numpy")
        fast_sol = fast.integrate_scalar(METHODS[solver], model.scalar_rhs(as_input(u, len(u))),
                                         [0, 4], x0, dynalab.odeset(**opts))
        assert fast_sol.stats == numpy_sol.stats
        assert fast_sol.y.shape == numpy_sol.y.shape
        # Round-off (summation order) grows along the run; more steps, more growth.
        bound = 1e-9 if "RelTol" not in opts else 1e-7
        scale = np.max(np.abs(numpy_sol.y), axis=0)
        assert np.max(np.abs(fast_sol.y - numpy_sol.y) / scale) < bound
        tq = np.linspace(0, 4, 101)
        assert np.max(np.abs(fast_sol(tq) - numpy_sol(tq)) / scale) < bound


@pytest.mark.parametrize("model", [cls() for cls in MODELS.values()]
                         + [FurutaPendulum(full=True, b1=0.3), DoublePendulum(b1=0.2, b2=0.1)],
                         ids=[*MODELS, "furuta-full", "double_pendulum-friction"])
def test_scalar_rhs_equals_rhs(model):
    assert model.has_kernel
    rng = np.random.default_rng(7)
    for _ in range(100):
        x = rng.normal(scale=2.0, size=model.n_states)
        u = rng.normal(size=model.n_inputs)
        expected = model.rhs(0.3, x, u)
        got = np.array(model.scalar_rhs(as_input(u, model.n_inputs))(0.3, x.tolist()))
        np.testing.assert_allclose(got, expected, rtol=1e-12, atol=1e-12 * np.max(np.abs(expected)))
    # Time-varying input: the signal is called with t.
    f = model.scalar_rhs(as_input(lambda t: np.full(model.n_inputs, np.sin(t)), model.n_inputs))
    x = rng.normal(size=model.n_states)
    np.testing.assert_allclose(f(1.2, x.tolist()),
                               model.rhs(1.2, x, np.full(model.n_inputs, np.sin(1.2))),
                               rtol=1e-12, atol=1e-14)


INLINED = [(Scara.kernel, Scara().kernel_constants(), (3.0, 2.0, 0.0, 30.0), np.zeros(8)),
           (FurutaPendulum.kernel, FurutaPendulum(b0=0.01).kernel_constants(), (0.2,),
            np.array([0, 0.1, 0, 0])),
           (FurutaPendulum.kernel, FurutaPendulum(full=True, b1=0.3).kernel_constants(), (0.2,),
            np.array([0, 0.1, 0, 0])),
           (_edge_kernel, (0.7,), (0.3,), np.array([0.1, 1.0, -0.5, 0.2, 0.0, 1.0])),
           (_kernel_writing_x, (2.0,), (0.5,), np.array([1.0, 0.0]))]


@pytest.mark.parametrize("solver", METHODS)
@pytest.mark.parametrize("opts", [{}, {"NormControl": "on", "RelTol": 1e-6}])
@pytest.mark.parametrize("case", INLINED, ids=["scara", "furuta", "furuta-full", "edge", "writes-x"])
def test_inlined_kernel_gives_the_numbers_of_calling_it(solver, opts, case):
    kernel, c, u, x0 = case
    ufun = lambda t, x: [u[0] * np.cos(t)] + list(u[1:])  # noqa: E731
    for spec in ((kernel, tuple(c), u, None), (kernel, tuple(c), None, ufun)):
        options = dynalab.odeset(**opts)
        inlined = fast.integrate_scalar(METHODS[solver], None, [0, 3], x0, options, kernel=spec)
        assert inlined.loop == "scalar-kernel"  # the body was pasted in
        called = fast.integrate_scalar(METHODS[solver], fast.kernel_function(spec), [0, 3], x0,
                                       options)
        assert called.loop == "scalar"
        assert inlined.stats == called.stats
        np.testing.assert_array_equal(inlined.t, called.t)
        np.testing.assert_array_equal(inlined.y, called.y)


def test_blow_up_in_the_fast_path():
    with pytest.warns(dynalab.SolverWarning, match="step size became too small"):
        sol = fast.integrate_scalar(ODE45, lambda t, y: [y[0] * y[0]], [0, 2], [1.0])
    with pytest.warns(dynalab.SolverWarning):
        ref = dynalab.ode45(lambda t, y: y ** 2, [0, 2], [1.0], loop="numpy")
    assert not sol.success and sol.stats == ref.stats
    assert sol.t[-1] == pytest.approx(ref.t[-1], rel=1e-12)


def test_simulate_uses_the_numpy_path_when_options_need_it():
    model = FurutaPendulum()
    with_events = simulate(model, (0, 5), options=dynalab.odeset(
        Events=lambda t, x: (abs(x[1]) - 1.0, True, 1)))
    assert with_events.solution.terminated_by_event
    assert with_events.t[-1] == pytest.approx(with_events.solution.te[0])
    plain = simulate(model, (0, 5))
    assert plain.stats.nsteps > with_events.stats.nsteps
    assert with_events.solution.loop == "numpy" and plain.solution.loop == "scalar-kernel"
    assert not fast.scalar_loop_fits(dynalab.odeset(Mass=np.eye(4)), 4)
    assert not fast.scalar_loop_fits(None, fast.MAX_FAST_STATES + 1)


def test_generated_source_is_deterministic_and_readable():
    a = fast.integrator_source(ODE45, 3, False, False)
    b = fast.integrator_source(ODE45, 3, False, False)
    assert a == b
    compile(a, "<test>", "exec")
    assert "comp = (t_new - t_old) - y_" in a  # the Kahan time update


def test_compiled_loop_is_cached_on_disk(tmp_path, monkeypatch):
    monkeypatch.setenv("DYNALAB_CACHE_DIR", str(tmp_path))
    fast.clear_cache()
    first = simulate(Scara(), (0, 2), u=[3.0, 2.0, 0.0, 30.0])
    files = list(tmp_path.glob("loop-*.marshal"))
    assert len(files) == 1
    fast.clear_cache()  # as a new process: load from disk
    again = simulate(Scara(), (0, 2), u=[3.0, 2.0, 0.0, 30.0])
    np.testing.assert_array_equal(first.x, again.x)
    files[0].write_bytes(b"not marshal data")  # a damaged cache file is regenerated
    fast.clear_cache()
    np.testing.assert_array_equal(simulate(Scara(), (0, 2), u=[3.0, 2.0, 0.0, 30.0]).x, first.x)


def test_command_line_run_imports_neither_scipy_nor_matplotlib(tmp_path):
    import subprocess
    import sys

    code = ("import sys; from dynalab.cli import main; "
            f"main(['run', 'scara', '--format', 'csv', '--out', {str(tmp_path)!r}]); "
            "print(sorted(m for m in ('scipy', 'matplotlib', 'sympy') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=120, check=True).stdout
    assert out.strip().splitlines()[-1] == "[]"


def test_one_decision_names_the_loop_of_each_run():
    """``choose_loop`` decides once; ``simulate(loop=)`` runs it and the result says which
    loop ran. Both loops give the steps of ode45's NumPy loop on ``model.rhs`` (the loop
    the parity tests hold against Octave)."""
    model = FurutaPendulum()
    u = as_input([0.2], 1)
    events = dynalab.odeset(Events=lambda t, x: (x[1] - 1.0, True, 1))
    assert choose_loop(model, "ode45", None, u).loop == "scalar"
    assert choose_loop(model, "ode45", None, u).vectorisable
    assert choose_loop(model, "ode45", events, u).loop == "numpy"
    assert choose_loop(model, "ode15s", None, u).loop == "solver"
    assert not choose_loop(model, "ode45", None, as_input(lambda t: [0.2 * t], 1)).vectorisable
    reference = dynalab.ode45(lambda t, x: model.rhs(t, x, np.array([0.2])), (0, 5),
                              model.default_x0, loop="numpy")
    numpy_run = simulate(model, (0, 5), u=[0.2], loop="numpy")
    scalar_run = simulate(model, (0, 5), u=[0.2], loop="scalar")
    assert (numpy_run.solution.loop, scalar_run.solution.loop) == ("numpy", "scalar-kernel")
    assert numpy_run.stats == reference.stats == scalar_run.stats
    np.testing.assert_array_equal(numpy_run.x, reference.y)
    # (the kernel rounds as rhs does to within an ulp; 5 s of the pendulum grow that)
    np.testing.assert_allclose(scalar_run.x, reference.y, rtol=1e-9, atol=1e-9)


@pytest.mark.parametrize("kwargs, words", [
    ({"loop": "fast"}, "loop must be one of 'auto', 'numpy', 'scalar', got 'fast'"),
    ({"loop": "scalar", "options": dynalab.odeset(Events=lambda t, x: (x[1], True, 1))},
     "loop='scalar' takes at most 24 states and no Events"),
    ({"loop": "numpy", "solver": "ode15s"}, "loop='numpy' is for ode45 and ode23, not 'ode15s'"),
], ids=["unknown", "scalar-with-events", "numpy-for-ode15s"])
def test_a_loop_that_cannot_run_is_one_clear_line(kwargs, words):
    with pytest.raises(ValueError, match=words) as info:
        simulate(FurutaPendulum(), (0, 1), **kwargs)
    assert "\n" not in str(info.value)
