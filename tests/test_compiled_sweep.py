"""The compiled sweep (``sweep(..., backend="numba")``) against the Python loops, bit for bit.

References: each variant's own ``simulate(..., backend="python")`` (the generated Python
loop, itself checked against Octave by ``test_fast_path.py`` and ``test_parity_models.py``):
the same ``t``, every value, ``stats``, success and message; and the vectorised sweep
(``sweep(..., backend="python")``): every variant's final state and end time. Cases: the
built-in SCARA and the Furuta pendulum with a constant torque, a Lagrangian model with a
swept parameter, a model file, ode45 and ode23 (with NormControl), explicit output times,
MaxSteps stops, output "final" through ``run_chunk`` (``keep_steps=False``, the spec
pickled as a Dask worker gets it). Plus the backend's selection and its messages.

Each compiled configuration (method, states, NormControl, explicit times, kernel) compiles
once per test process (2-15 s here); the cases share them.
"""

from __future__ import annotations

import pickle
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import dynalab
from dynalab import batch
from dynalab.ensembles.chunks import ChunkSpec, run_chunk
from dynalab.models import FurutaPendulum, Scara
from dynalab.solvers import compiled, compiled_sweep
from dynalab.symbolic import load_model
from helpers import compiled_loops_of_this_module, derived_double_pendulum

EXAMPLES = Path(__file__).resolve().parent.parent / "examples" / "models"
B = 40
U_SCARA = np.asarray([3.0, 2.0, 0.0, 30.0]) + np.outer(np.linspace(-1, 1, B),
                                                       [1.0, 0.5, 0.2, 5.0])
MASSES = np.linspace(0.3, 2.0, B)
X0_PEND = np.column_stack([np.linspace(0.2, 3.0, B), np.zeros(B)])
U_FURUTA = np.linspace(-0.02, 0.02, B)[:, None]

#: name -> (model factory, tspan, sweep keyword arguments, single-run arguments of i)
CASES = {
    "builtin-scara": (Scara, (0, 10), {"u": U_SCARA},
                      lambda m, i: dict(model=m, u=U_SCARA[i])),
    "furuta-constant-torque": (FurutaPendulum, (0, 5), {"u": U_FURUTA},
                               lambda m, i: dict(model=m, u=U_FURUTA[i])),
    "lagrangian-double-pendulum": (
        derived_double_pendulum, (0, 5), {"x0": [1.0, -0.5, 0.0, 0.0], "params": {"m2": MASSES}},
        lambda m, i: dict(model=m.with_params(m2=MASSES[i]), x0=[1.0, -0.5, 0.0, 0.0])),
    "toml-damped-pendulum": (
        lambda: load_model(EXAMPLES / "damped_pendulum.toml"), (0, 10), {"x0": X0_PEND},
        lambda m, i: dict(model=m, x0=X0_PEND[i])),
}
CHECKED = (0, 7, 17, 26, 39)

_KEPT: dict = {}


@pytest.fixture(scope="module", autouse=True)
def _numba(tmp_path_factory):
    # (backend="auto" runs what is in memory or cached: other modules must not find these)
    folder = _KEPT.setdefault("folder", tmp_path_factory.mktemp("compiled-sweep-cache"))
    compiled_sweep.restore_sweeps(_KEPT.get("sweeps", {}))
    with compiled_loops_of_this_module(_KEPT.setdefault("loops", {}), folder) as numba:
        yield numba
    _KEPT["sweeps"] = compiled_sweep.clear_sweeps()


def _assert_same_run(run, single, what):
    assert run.solution.loop == "compiled", what
    assert run.stats == single.stats, what
    np.testing.assert_array_equal(run.t, single.t, err_msg=what)
    np.testing.assert_array_equal(run.x, single.x, err_msg=what)
    np.testing.assert_array_equal(run.u, single.u, err_msg=what)
    assert (run.success, run.message) == (single.success, single.message), what


def _check(name, checked=CHECKED, **extra):
    factory, tspan, kwargs, single_args = CASES[name]
    model = factory()
    fast = dynalab.sweep(model, tspan, **kwargs, backend="numba", **extra)
    slow = dynalab.sweep(model, tspan, **kwargs, backend="python", **extra)
    assert len(fast) == B and fast.vectorised
    np.testing.assert_array_equal(fast.final_states(), slow.final_states(), err_msg=name)
    for a, b in zip(fast.ends(), slow.ends()):
        np.testing.assert_array_equal(a, b, err_msg=name)
    np.testing.assert_array_equal(fast.success, slow.success)
    assert [fast.message(i) for i in range(B)] == [slow.message(i) for i in range(B)]
    for i in checked:
        args = single_args(model, i)
        single = dynalab.simulate(args.pop("model"), tspan, backend="python", **args, **extra)
        _assert_same_run(fast[i], single, f"{name} variant {i}")
    return fast


@pytest.mark.parametrize("name", CASES)
def test_variants_equal_single_runs_and_the_vectorised_sweep(name):
    _check(name)


@pytest.mark.parametrize("solver, keywords", [
    ("ode23", {"options": dynalab.odeset(NormControl="on")}),
    ("ode45", {"reltol": 1e-7, "abstol": 1e-9, "initial_step": 1e-3}),
], ids=["ode23-normcontrol", "ode45-tolerances-initial-step"])
def test_scara_solvers_and_options(solver, keywords):
    _check("builtin-scara", solver=solver, **keywords)


def test_explicit_output_times():
    factory, _tspan, kwargs, single_args = CASES["builtin-scara"]
    times = np.linspace(0, 10, 21)
    model = factory()
    fast = dynalab.sweep(model, times, **kwargs, backend="numba")
    slow = dynalab.sweep(model, times, **kwargs, backend="python")
    np.testing.assert_array_equal(fast.final_states(), slow.final_states())
    np.testing.assert_array_equal(fast.at_times(), slow.at_times())
    for i in CHECKED:
        single = dynalab.simulate(model, times, u=U_SCARA[i], backend="python")
        _assert_same_run(fast[i], single, f"explicit times variant {i}")


def _half_stopping():
    """A MaxSteps between the fewest and the most attempts a SCARA variant takes."""
    full = dynalab.sweep(Scara(), (0, 10), u=U_SCARA, backend="python")
    steps = sorted(r.stats.nsteps + r.stats.nfailed for r in full)
    return dynalab.odeset(MaxSteps=steps[B // 2])


@pytest.mark.filterwarnings("ignore:.*stopped:dynalab.solvers.step_control.SolverWarning")
def test_max_steps_stops_some_variants():
    options = _half_stopping()
    with pytest.warns(dynalab.SolverWarning, match="stopped before the end"):
        fast = _check("builtin-scara", checked=range(B), options=options)
    assert 0 < int(np.sum(~fast.success)) < B


def _spec(output, backend, options=None):
    size, X0, U, signal, P, randoms = batch._prepare(Scara(), None, U_SCARA, None)
    opts = dynalab.odeset() if options is None else options
    return ChunkSpec(Scara(), "ode45", np.array([0.0, 10.0]), opts, X0, U, signal, P,
                     randoms, None, batch._vectorised_tuning(24, "auto", backend),
                     batch._run, output)


@pytest.mark.filterwarnings("ignore:.*(stopped|failed):dynalab.solvers.step_control.SolverWarning")
def test_final_output_through_run_chunk_keeps_no_steps():
    """output "final" keeps only each variant's end (keep_steps=False); the spec travels
    pickled (as to a Dask worker) with its backend, and MaxSteps stops some variants."""
    options = _half_stopping()
    fast = run_chunk(pickle.loads(pickle.dumps(_spec("final", "numba", options))), 0, B)
    slow = run_chunk(_spec("final", "python", options), 0, B)
    for key in ("t_final", "x_final", "success"):
        np.testing.assert_array_equal(fast[key], slow[key], err_msg=key)
    assert 0 < int(np.sum(~fast["success"])) < B
    for i in (0, 20, 39):
        single = dynalab.simulate(Scara(), (0, 10), u=U_SCARA[i], options=options,
                                  backend="python")
        assert fast["t_final"][i] == single.t[-1]
        np.testing.assert_array_equal(fast["x_final"][i], single.x[-1])
    ends = dynalab.sweep(Scara(), (0, 10), u=U_SCARA, options=options, output="final",
                         chunk=16, backend="numba")
    np.testing.assert_array_equal(ends.x_final, slow["x_final"])


def test_auto_takes_the_compiled_sweep_only_once_in_memory_or_cached(tmp_path, monkeypatch):
    kept = compiled_sweep.clear_sweeps()
    try:
        with monkeypatch.context() as env:
            env.setenv("DYNALAB_CACHE_DIR", str(tmp_path))  # (an empty cache)
            assert dynalab.sweep(Scara(), (0, 10), u=U_SCARA)[0].solution.loop == "vectorised"
    finally:
        compiled_sweep.restore_sweeps(kept)
    dynalab.sweep(Scara(), (0, 10), u=U_SCARA[:2], backend="numba")  # (compiled already)
    auto = dynalab.sweep(Scara(), (0, 10), u=U_SCARA)
    assert auto[3].solution.loop == "compiled"
    python = dynalab.sweep(Scara(), (0, 10), u=U_SCARA, backend="python")
    assert python[3].solution.loop == "vectorised"
    np.testing.assert_array_equal(auto.final_states(), python.final_states())


def test_auto_never_imports_numba():
    code = ("import sys, dynalab; b = dynalab.sweep('scara', (0, 1), u=[[3, 2, 0, 30]] * 3);"
            "print(b[0].solution.loop, 'numba' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True)
    assert out.stdout.split() == ["vectorised", "False"]


def test_bad_backend_one_line():
    with pytest.raises(ValueError, match=r"backend must be one of 'auto', 'numba', "
                                         r"'python', got 'fast'"):
        dynalab.sweep(Scara(), (0, 1), u=U_SCARA[:2], backend="fast")


def test_what_the_compiled_sweep_does_not_take():
    with pytest.raises(ValueError, match="a time-varying input"):
        dynalab.sweep(Scara(), (0, 1), u=lambda t: [3, 2, 0, 30], x0=np.zeros((2, 8)),
                      backend="numba")
    with pytest.raises(ValueError, match="runs ode45 and ode23"):
        dynalab.sweep(Scara(), (0, 1), u=U_SCARA[:2], solver="ode15s", backend="numba")
    with pytest.raises(ValueError, match="no Events"):
        dynalab.sweep(Scara(), (0, 1), u=U_SCARA[:2], backend="numba",
                      options=dynalab.odeset(Events=lambda t, x: (x[0], True, 0)))


def test_without_numba_the_install_hint(monkeypatch):
    monkeypatch.setattr(compiled, "numba_installed", lambda: False)
    with pytest.raises(ImportError, match=r'needs numba, which is not installed: pip install '
                                          r'"dynalab\[fast\]"'):
        dynalab.sweep(Scara(), (0, 1), u=U_SCARA[:2], backend="numba")


@pytest.mark.filterwarnings("ignore:barrido:dynalab.solvers.step_control.SolverWarning")
def test_spanish_warning_and_messages():
    """lang="es": the sweep's warning and each variant's message, from the compiled sweep."""
    options = _half_stopping()
    with pytest.warns(dynalab.SolverWarning, match="barrido: .* de 40 variantes se detuvieron"):
        fast = dynalab.sweep(Scara(), (0, 10), u=U_SCARA, options=options, backend="numba",
                             lang="es")
    slow = dynalab.sweep(Scara(), (0, 10), u=U_SCARA, options=options, backend="python",
                         lang="es")
    stopped = int(np.flatnonzero(~fast.success)[0])
    assert fast.message(stopped) == slow.message(stopped) == fast[stopped].message
    assert fast.message(stopped).startswith("la integración")


@pytest.mark.filterwarnings("ignore:.*(stopped|failed):dynalab.solvers.step_control.SolverWarning")
def test_prange_sweep_equals_the_serial_one(monkeypatch):
    """The prange function (output "final", ends only) gives the serial one's numbers bit
    for bit, MaxSteps stops included."""
    from dynalab import compiled_batch
    from dynalab.solvers.compiled_sweep import parallel_supported

    if not parallel_supported():
        pytest.skip("this numba crashes in prange code here (numba < 0.57 on aarch64: "
                    "compiled_sweep.parallel_supported); sweeps run the serial function")
    u = np.repeat(U_SCARA, 8, axis=0)  # 320 variants: one chunk
    options = _half_stopping()
    runs = {}
    for parallel in (False, True):
        monkeypatch.setattr(compiled_batch, "parallel_pays", lambda size, keep: parallel)
        runs[parallel] = dynalab.sweep(Scara(), (0, 10), u=u, options=options, chunk=len(u),
                                       output="final", backend="numba")
    for key in ("t_final", "x_final", "success"):
        np.testing.assert_array_equal(getattr(runs[True], key), getattr(runs[False], key))
    assert list(runs[True].messages) == list(runs[False].messages)
    assert 0 < int(np.sum(~runs[True].success)) < len(u)


@pytest.mark.parametrize("machine, version, supported", [
    ("aarch64", "0.56.4", False), ("aarch64", "0.57.0", True), ("aarch64", "0.68.1", True),
    ("x86_64", "0.56.4", True), ("arm64", "0.56.4", False)])
def test_prange_only_where_this_numba_runs_it(monkeypatch, machine, version, supported):
    """Debian 12's numba 0.56.4 segfaults in the prange sweep on aarch64 (measured in the
    arm64 stand-in): there the sweep never picks it, and the serial function runs."""
    import platform

    import numba

    from dynalab.solvers import compiled_sweep

    monkeypatch.setattr(platform, "machine", lambda: machine)
    monkeypatch.setattr(numba, "__version__", version)
    assert compiled_sweep.parallel_supported() is supported
    monkeypatch.setattr(compiled_sweep, "threads", lambda: 4)
    assert compiled_sweep.parallel_pays(10_000, keep_steps=False) is supported
    assert compiled_sweep.parallel_pays(10_000, keep_steps=True) is False
