"""Time-varying inputs in the compiled loop (issue 19): the signals as compiled code.

References: each shape's scalar ``__call__`` (``dynalab.signals.shapes``), compared bit for
bit with its compiled form (``solvers/compiled_signals.py``) on seeded samples, the
switching instants and their neighbours 1 and 2 ulp away; ``backend="python"`` (the
generated Python loop, itself checked against Octave), compared with ``backend="numba"``
bit for bit (t, x, stats, message) on the Furuta pendulum's default pulse (the paper's run),
SCARA with a step and with a sine, a logarithmic chirp, a linearly interpolated sampled
input and a pulse train under ode23; Octave's ode45 on the exported Furuta run (same steps, values within the bound of
``test_export_m.py``). Seven compiles in all: one for every shape at once, six loops, none
for a second pulse of other parameters.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import dynalab
from dynalab import signals
from dynalab.models import FurutaPendulum, Scara
from dynalab.solvers import compiled, compiled_cache
from dynalab.solvers.compiled_signals import compiled_input
from dynalab.solvers.kernel_ir import NotCompilable
from dynalab.solvers.loop_choice import LOOP_METHODS
from dynalab.solvers.numba_kernel import module_globals
from helpers import (SCARA_TAU, compiled_loops_of_this_module, export_and_run,
                     reload_in_process_crashes, require_numba)

_KEPT: dict = {}


@pytest.fixture(scope="module", autouse=True)
def _numba(tmp_path_factory):
    with compiled_loops_of_this_module(_KEPT, tmp_path_factory.mktemp("numba-signals")) as numba:
        yield numba


# ------------------------------------------------------------------ each shape, bit for bit

#: Every shape and flag, several channels where a shape has them.
SIGNALS = {
    "constant": signals.constant([3.0, -2.5, 0.1]),
    "step": signals.step(0.3, [2.0, -1.0], offset=[0.5, 1e-3]),
    "pulse": signals.pulse(0.0, 0.1, 0.01),
    "pulse train": signals.pulse(0.25, 0.3, [1.5, -2.0], offset=[0.1, 0.0], period=0.7),
    "ramp": signals.ramp(0.4, [2.0, -0.3], offset=[-1.0, 0.25]),
    "sine": signals.sine([2.0, 0.5, 1e-3], [0.5, 3.3, 0.0], phase=[0.3, -1.0, 2.0],
                         offset=[0.1, 0.0, -4.0]),
    "chirp": signals.chirp(0.1, 2.0, 10.0, amplitude=[2.0, 0.01], offset=[1.0, 0.0],
                           phase=[0.0, 0.4]),
    "chirp log": signals.chirp(0.1, 2.0, 10.0, amplitude=1.5, method="logarithmic"),
    "chirp log flat": signals.chirp(0.7, 0.7, 3.0, method="logarithmic"),
    "sampled hold": signals.sampled([0.0, 0.3, 1.0, 2.5], [[0.0, 1.0], [1.0, -2.0],
                                                           [-1.0, 3.0], [0.5, 0.5]]),
    "sampled linear": signals.sampled([0.1, 0.3, 1.0, 2.5, 2.6], [0.0, 1.0, -1.0, 0.5, 7.0],
                                      hold=False),
}


def _instants(signal) -> list:
    """The times where the shape switches (or interpolates between samples)."""
    kind = type(signal).__name__
    if kind in ("Step", "Ramp"):
        return [signal.t0]
    if kind == "Pulse":
        ends = [signal.t0, signal.t0 + signal.width]
        if signal.period is not None:
            ends += [signal.t0 + k * signal.period + d for k in range(1, 15)
                     for d in (0.0, signal.width)]
        return ends
    if kind == "Sampled":
        return list(signal.times)
    return [0.0, getattr(signal, "t1", 1.0)]


def _times(signal, rng) -> np.ndarray:
    near = []
    for t in _instants(signal):
        for side in (-math.inf, math.inf):
            a = b = t
            for _step in range(2):
                a = math.nextafter(a, side)
                near.append(a)
            near.append(b)
    spread = np.concatenate([rng.uniform(-1.0, 12.0, 2000), rng.uniform(0.0, 1e-3, 200),
                             np.linspace(-0.5, 11.0, 1001), [0.0, -0.0]])
    return np.concatenate([np.array(near), spread])


def _probe():
    """One compiled function computing every signal of SIGNALS at the given times."""
    numba = require_numba()
    forms = {name: compiled_input(signals.as_input(sig, sig.size).values_list)
             for name, sig in SIGNALS.items()}
    params = ", ".join(f"p{i}" for i in range(len(forms)))
    lines, col = [f"def probe(ts, {params}):",
                  f"    out = np.empty((ts.shape[0], {sum(f.size for f in forms.values())}))",
                  "    for i in range(ts.shape[0]):"], 0
    for i, form in enumerate(forms.values()):
        lines.append(f"        __u = p{i}")
        lines += ["        " + line for line in form.lines("ts[i]")[:-1]]  # (not the tuple)
        lines += [f"        out[i, {col + j}] = __uv{j}" for j in range(form.size)]
        col += form.size
    lines.append("    return out")
    namespace = module_globals()
    exec("\n".join(lines), namespace)
    jit = numba.njit(namespace["probe"], error_model="numpy")
    return forms, jit


def test_every_shape_is_compiled_bit_for_bit():
    assert {type(s).__name__ for s in SIGNALS.values()} == {
        name for name in signals.__all__ if name[0].isupper()} - {"Signal", "Input"}
    rng = np.random.default_rng(19)
    forms, probe = _probe()
    times = {name: _times(sig, rng) for name, sig in SIGNALS.items()}
    ts = np.concatenate(list(times.values()))
    got = probe(ts, *[form.params for form in forms.values()])
    col = 0
    for name, sig in SIGNALS.items():
        expected = np.array([sig(t) for t in ts.tolist()])
        mine = got[:, col:col + sig.size]
        col += sig.size
        # (the bits: -0.0 is not 0.0 here)
        unequal = np.count_nonzero(mine.view(np.int64) != expected.view(np.int64))
        print(f"{name}: {ts.size} times, {unequal} values not bit-equal")  # i18n: not translated (test log)
        assert unequal == 0, name


def test_parameters_are_arguments_and_the_shape_names_the_entry():
    a = compiled_input(signals.as_input(signals.pulse(0.0, 0.1, 0.01), 1).values_list)
    b = compiled_input(signals.as_input(signals.pulse(2.0, 0.5, -3.0), 1).values_list)
    c = compiled_input(signals.as_input(signals.pulse(2.0, 0.5, -3.0, period=1.0), 1)
                       .values_list)
    assert a.key == b.key == "Pulse[1]" and c.key == "Pulse[1]+periodic"
    np.testing.assert_array_equal(b.params, [2.0, 0.5, 0.0, -3.0, 0.0])
    method, kernel = LOOP_METHODS["ode45"], FurutaPendulum.kernel
    names = {key: compiled_cache.entry_for(method, 4, False, False, kernel, key)
             for key in ("", a.key, c.key, "Sine[1]")}
    assert len(set(names.values())) == 4


# ------------------------------------------------------------------ runs, compiled vs Python


def _compare(name, a, b):
    sa, sb = a.solution, b.solution
    assert (sa.loop, sb.loop) == ("scalar-kernel", "compiled"), name
    assert (sa.stats.nsteps, sa.stats.nfailed, sa.stats.nfevals) == \
        (sb.stats.nsteps, sb.stats.nfailed, sb.stats.nfevals), name
    assert np.array_equal(sa.t, sb.t), name
    assert sa.y.shape == sb.y.shape and np.array_equal(sa.y, sb.y), name
    assert (sa.success, sa.message) == (sb.success, sb.message), name
    np.testing.assert_array_equal(a.u, b.u)
    print(f"{name}: {sa.stats.nsteps}/{sa.stats.nfailed}/{sa.stats.nfevals}, "  # i18n: not translated (test log)
          "bit-equal")


RUNS = {
    "furuta pulse (the paper's run)": ("furuta", (0, 10), None),
    "scara step": ("scara", (0, 10), signals.step(1.0, SCARA_TAU, offset=[0.5, 0.0, 0.0, 29.0])),
    "scara sine": ("scara", (0, 10), signals.sine([3.0, 2.0, 0.0, 1.0], [0.5, 0.2, 1.0, 2.0],
                                                  phase=[0.0, 1.0, 0.0, 0.5],
                                                  offset=[0.0, 0.0, 0.0, 30.0])),
    "furuta chirp log": ("furuta", (0, 5), signals.chirp(0.2, 3.0, 5.0, amplitude=0.02,
                                                         method="logarithmic")),
    "furuta sampled linear": ("furuta", (0, 5), signals.sampled(
        [0.0, 0.5, 1.0, 2.5, 4.0], [0.0, 0.01, -0.02, 0.005, 0.0], hold=False)),
    "furuta pulse train, ode23": ("furuta", (0, 5), signals.pulse(0.1, 0.2, 0.01, period=0.9),
                                  "ode23"),
}


@pytest.mark.parametrize("case", RUNS)
def test_compiled_run_equals_python_loop(case):
    model, tspan, u, *solver = RUNS[case]
    kw = {"solver": solver[0]} if solver else {}
    a = dynalab.simulate(model, tspan, u=u, backend="python", **kw)
    b = dynalab.simulate(model, tspan, u=u, backend="numba", **kw)
    _compare(case, a, b)


def test_other_parameters_reuse_the_loop_and_auto_takes_it():
    method = LOOP_METHODS["ode45"]
    dynalab.simulate("furuta", (0, 0.1), backend="numba")  # the default pulse's loop
    u = signals.pulse(0.5, 0.3, -0.02)
    spec = FurutaPendulum().kernel_spec(signals.as_input(u, 1))
    assert compiled.loop_ready(method, 4, False, False, spec[0], compiled.signal_of(spec))
    a = dynalab.simulate("furuta", (0, 4), u=u, backend="python")
    b = dynalab.simulate("furuta", (0, 4), u=u)  # "auto": numba imported, loop in memory
    _compare("furuta other pulse, auto", a, b)
    if reload_in_process_crashes():
        return  # (numba < 0.57 on aarch64 crashes on it: helpers.reload_in_process_crashes)
    loops = compiled.clear_loops()  # (as a new process: the loop only in the disk cache)
    try:
        assert compiled.compiled_ready(method, 4, False, False, spec[0],
                                       compiled.signal_of(spec))
        assert not compiled.compiled_ready(method, 4, False, False, spec[0], compiled_input(
            signals.as_input(signals.ramp(0.0, 1.0), 1).values_list))
        _compare("furuta other pulse, auto from the cache", a,
                 dynalab.simulate("furuta", (0, 4), u=u))
    finally:
        compiled.restore_loops(loops)


@pytest.mark.parametrize("which", ["furuta pulse", "scara sine, explicit times"])
def test_a_sweep_with_a_signal_input_runs_in_the_compiled_sweep(which):
    # sweep(backend="numba") with one signal for every variant: the compiled sweep (the
    # signal's parameters are its input), each variant bit for bit its own Python run
    # (steps, values, the input it records), the ends of output "final" too
    if which == "furuta pulse":
        model, tspan, u = FurutaPendulum(), (0, 2), signals.pulse(0.5, 0.3, -0.02)
        params = {"m1": np.linspace(0.05, 0.12, 3)}
    else:
        model, tspan = Scara(), np.linspace(0, 2, 41)
        u = signals.sine(2.0, [1.0, 0.5, 0.0, 3.0], offset=SCARA_TAU)
        params = {"m1": np.linspace(14.0, 16.0, 3)}
    swept = dynalab.sweep(model, tspan, u=u, params=params, backend="numba")
    ends = dynalab.sweep(model, tspan, u=u, params=params, backend="numba", output="final")
    auto = dynalab.sweep(model, tspan, u=u, params=params)   # (in memory now)
    (name, values), = params.items()
    for i, value in enumerate(values):
        alone = dynalab.simulate(model.with_params(**{name: value}), tspan, u=u,
                                 backend="python")
        _compare(f"{which}: sweep variant {i}", alone, swept[i])
        assert auto[i].solution.loop == "compiled"
        np.testing.assert_array_equal(ends.x_final[i], alone.x[-1])
        assert ends.t_final[i] == alone.t[-1]


# ------------------------------------------------------------------ refusals


def test_a_function_of_the_user_is_refused_in_one_line():
    def u(t):
        return [0.01 if t < 0.1 else 0.0]

    with pytest.raises(ValueError) as info:
        dynalab.simulate("furuta", (0, 1), u=u, backend="numba")
    text = str(info.value)
    assert "\n" not in text and "u(t)" in text and "dynalab.signals" in text
    assert dynalab.simulate("furuta", (0, 1), u=u).solution.loop == "scalar-kernel"
    with pytest.raises(ValueError, match=r"u\(t, x\)"):
        dynalab.simulate("furuta", (0, 1), u=lambda t, x: [-0.1 * x[1]], backend="numba")


def test_a_subclass_of_a_shape_is_refused():
    class Doubled(signals.Step):
        def __call__(self, t):
            return 2.0 * super().__call__(t)

    with pytest.raises(NotCompilable):
        compiled_input(signals.as_input(Doubled(0.0, 1.0, 0.0), 1).values_list)


def test_the_refusal_in_spanish():
    with pytest.raises(ValueError) as info:
        dynalab.simulate("furuta", (0, 1), u=lambda t: [0.0], backend="numba", lang="es")
    text = str(info.value)
    if "of your own" in text:  # (before the lead merges /work/po-parts/csignal.po)
        pytest.skip("the Spanish catalog does not have this part's messages yet")
    assert "\n" not in text
    assert ("su entrada no se puede compilar (una entrada que varía con el tiempo dada como "
            "función u(t) propia: código de Python") in text


# ------------------------------------------------------------------ against Octave


@pytest.mark.requires_octave
def test_furuta_paper_run_matches_octave(tmp_path, requires_octave):
    from dynalab.compare import compare_result, read_results

    model = FurutaPendulum()
    folder = export_and_run({"furuta": (model, {}, 1e-7)}, tmp_path, requires_octave)
    t, x = read_results(folder / "furuta_octave.csv", model)
    res = dynalab.simulate(model, (0, 10), backend="numba")
    assert res.solution.loop == "compiled"
    assert len(t) == res.stats.nsteps + 1  # Octave 7.3: one row per step, the same steps
    cmp = compare_result(res, t, x, "octave")
    assert cmp.max_rel_diff < 1e-7, cmp.table()  # (test_export_m.py's bound: it falls over)


def test_dynalab_compile_takes_the_default_input(capsys):
    from dynalab.cli import main

    dynalab.simulate("furuta", (0, 0.1), backend="numba")  # (its pulse's loop, on disk)
    assert main(["compile", "furuta", "--solver", "ode45", "--check"]) == 0
    assert capsys.readouterr().out.splitlines()[-1].startswith("furuta ode45: cached (")


def test_a_long_auto_sweep_with_a_signal_compiles_it_in_the_background(monkeypatch, capsys):
    # compile_later hands the child the shared signal; what the child then runs
    # (compile_sweep) makes the function "auto" takes (here in this process: the child's
    # own process is tested in test_compiled_sweep_cache.py)
    from dynalab.options import OdeOptions
    from dynalab.solvers import background_compile

    asked = []
    monkeypatch.setattr(background_compile, "start",
                        lambda key, *args: asked.append((key, args)) or True)
    monkeypatch.setattr(background_compile, "BACKGROUND_SECONDS", 0.0)
    u = signals.pulse(0.2, 0.3, 0.01)
    dynalab.sweep("furuta", (0, 1), u=u, x0=np.zeros((2, 4)), backend="auto", chunk=1)
    ((key, args),) = asked
    model, solver, opts, explicit, ends_only, signal = args
    assert (solver, explicit, ends_only, signal) == ("ode45", False, False, u)
    assert key[-1] == "Pulse[1]"
    assert "compiling the sweep's loop with numba in the background" in capsys.readouterr().err
    background_compile.compile_sweep(model, solver, OdeOptions(), explicit, ends_only, signal)
    swept = dynalab.sweep("furuta", (0, 1), u=u, params={"m1": [0.06, 0.08]})
    for i, m1 in enumerate((0.06, 0.08)):
        _compare(f"auto after the background compile, variant {i}",
                 dynalab.simulate(FurutaPendulum().with_params(m1=m1), (0, 1), u=u,
                                  backend="python"), swept[i])
