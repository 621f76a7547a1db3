"""``dynalab.sweep(..., backend=)``: the variants through the compiled sweep.

:mod:`dynalab.solvers.compiled_sweep` runs the variants one after the other in compiled
code, each in the compiled scalar loop (the loop ``simulate(..., backend="numba")`` runs);
here its rows become a :class:`~dynalab.SweepResult` of the same kind as the vectorised
loop's (runs built on demand, ``final_states``, ``ends``, messages), each run's ``loop``
saying "compiled". Which backend a sweep takes (:func:`takes_compiled`):

* "python": the vectorised loop (as before the compiled backend);
* "numba": the compiled sweep wherever the vectorised loop runs (a model's kernel, a
  constant input, ode45 or ode23); one line why not elsewhere or without numba
  (:func:`dynalab.solvers.loop_choice.choose_loop`'s checks);
* "auto": the compiled sweep only when it runs without a compile: numba is already
  imported and this sweep's function is compiled in memory or verified in the disk cache,
  or a background compile this process started for it has finished
  (:func:`compile_later`, :mod:`dynalab.solvers.background_compile`); never a compile in
  the sweep's own process unasked.
"""

from __future__ import annotations

import functools

import numpy as np

from ._progress import Progress
from .i18n import _
from .result import OdeResult
from .simulation_result import SimulationResult
from .signals import as_input
from .solvers import background_compile, compiled
from .solvers.compiled_sweep import (SweepBlock, parallel_pays, run_sweep, sweep_key,
                                     sweep_ready)
from .solvers.dense import PiecewiseInterpolant
from .solvers.kernel_ir import NotCompilable
from .solvers.step_control import STOP_CODES, run_settings, step_stats, stop_message
from .solvers.store import assemble_output, unpack_steps
from .sweep_result import SweepResult, warn_stopped

__all__ = ["takes_compiled", "compiled_sweep", "sweep_block", "compiled_signal",
           "variant_constants",
           "background_hint", "compile_later"]


def variant_constants(model, P, size):
    """The kernel's constants of every variant, shape (size, nc), as the vectorised loop
    makes them (the swept parameters as arrays)."""
    params = dict(model.params)
    params.update(P)
    values = [np.broadcast_to(np.asarray(v, dtype=float), (size,))
              for v in model.kernel_constants(params)]
    return np.column_stack(values) if values else np.empty((size, 0))


def sweep_block(model, method, opts, explicit: bool, signal=None) -> SweepBlock:
    """The compiled sweep's configuration for this model, solver and options (``signal``:
    a time-varying input's :class:`~dynalab.solvers.compiled_signals.CompiledInput`)."""
    normcontrol = bool(dict(opts.items()).get("NormControl"))  # (as run_settings reads it)
    return SweepBlock(method, model.n_states, normcontrol, bool(explicit), type(model).kernel,
                      len(model.kernel_constants()), model.n_inputs, signal)


def compiled_signal(choice):
    """The compiled form of the time-varying input of a run (``choice``: its
    :class:`LoopChoice`) the compiled sweep can take, or None (a constant input, no kernel,
    an input that is Python code)."""
    if choice.loop != "scalar" or choice.kernel is None or choice.kernel[3] is None:
        return None
    try:
        return compiled.signal_of(choice.kernel)
    except NotCompilable:
        return None


def takes_compiled(backend: str, choice, model, opts, tspan, signal=None) -> bool:
    """Whether a vectorisable sweep (``choice``: its runs' :class:`LoopChoice`) runs in the
    compiled sweep: always for "numba" (``choose_loop`` checked it can); for "auto" if
    its function runs without a compile (see the module's docstring)."""
    if backend == "numba":
        return True
    if backend != "auto":
        return False
    block = sweep_block(model, choice.method, opts, len(tspan) > 2, signal)
    if not compiled.numba_imported() and not background_compile.finished(sweep_key(block)):
        return False
    return sweep_ready(block)


def background_hint(model, solver, opts, tspan, U, signal, output, backend):
    """For an "auto" sweep: ``later(seconds, bar=None)``, which starts the background
    compile of its compiled function when ``seconds`` of work are left
    (:func:`compile_later`); None for other backends."""
    if backend != "auto":
        return None
    ends_only = isinstance(output, str) and output == "final"
    return functools.partial(compile_later, model, solver, opts, tspan,
                             signal if U is None else U[0], ends_only)


def compile_later(model, solver, opts, tspan, u, ends_only: bool, seconds: float,
                  bar=None) -> bool:
    """For an "auto" sweep expected to run ``seconds`` more without its compiled function
    (``u``: its first variant's constant input, or the signal its variants share): that
    function made by a background process when that pays
    (:data:`~dynalab.solvers.background_compile.BACKGROUND_SECONDS`), numba is installed
    and the compiled sweep can take the sweep; one line says so (through ``bar``, above a
    progress bar). Whether a background compile runs (or ran) for it."""
    from .solvers.loop_choice import choose_loop

    if seconds < background_compile.BACKGROUND_SECONDS or not compiled.numba_installed():
        return False
    try:
        choice = choose_loop(model, solver, opts, as_input(u, model.n_inputs),
                             backend="numba")
    except (ValueError, ImportError):
        return False  # (the compiled sweep cannot take it)
    signal = compiled_signal(choice)
    if not (choice.vectorisable or signal is not None):
        return False
    explicit = len(tspan) > 2
    key = sweep_key(sweep_block(model, choice.method, opts, explicit, signal))
    if background_compile.started(key):
        return True
    if not background_compile.start(key, model, choice.method.name, opts, explicit,
                                    ends_only, u if signal is not None else None):
        return False
    line = _("compiling the sweep's loop with numba in the background (once; cached for "
             "the next chunks and sweeps)")
    if bar is not None and bar.enabled:
        bar.note(line)
    else:
        import sys

        print(line, file=sys.stderr)
    return True


def compiled_sweep(model, method, tspan, X0, U, P, opts, progress, keep_steps=True,
                   backend="numba", parallel=True, signal=None, u_signal=None):
    """The variants through the compiled sweep: a :class:`SweepResult`. Only the ends
    kept (``keep_steps=False``) and enough variants: over ``prange`` where it pays
    (:func:`~dynalab.solvers.compiled_sweep.parallel_pays`; with "auto", if that function
    is compiled already; never with ``parallel=False``: a cluster's chunk). ``signal``: the
    compiled form of ``u_signal``, a time-varying input every variant shares."""
    size, n = X0.shape
    settings = run_settings(method, opts, tspan, n, stacklevel=5)
    block = sweep_block(model, method, opts, settings.explicit, signal)
    times = tspan if settings.explicit else np.array([settings.t0])
    h_given = 0.0 if opts.InitialStep is None else float(opts.InitialStep)
    Uc = signal.params if signal is not None else np.empty((size, 0)) if U is None else U
    parallel = parallel and parallel_pays(size, keep_steps)
    if backend == "auto":
        parallel = parallel and sweep_ready(block, parallel=True)
    if backend == "numba" and not sweep_ready(block, parallel and not keep_steps):
        _say_compiling(block)
    bar = Progress(size, progress)
    with np.errstate(all="ignore"):
        run = run_sweep(block, X0, variant_constants(model, P, size), Uc, settings, times, h_given,
                        keep_steps, bar, parallel)
    bar.close()
    bad = np.flatnonzero(run.stop < 0)
    if bad.size:  # (the vectorised loop's line)
        raise ValueError(_("the right-hand side is not finite at t0 for variant {i}")
                         .format(i=int(bad[0])))
    return _result(model, method, tspan, X0, U, P, run, opts, settings, keep_steps, u_signal)


def _say_compiling(block) -> None:
    """One line on stderr before the compile ``backend="numba"`` asked for (5-20 s)."""
    import sys

    from .solvers import compiled_cache

    model = getattr(block.kernel, "__qualname__", "").split(".")[0] or "?"
    if block.signal is not None:
        model = f"{model} ({block.signal.key})"
    print(_("compiling the sweep's {solver} loop for {model} (once; cached in {folder})")
          .format(solver=block.method.name, model=model,
                  folder=compiled_cache.folder(create=True) or "-"), file=sys.stderr,
          flush=True)


def _variant(model, P, i):
    if not P:
        return model
    return model.with_params(**{name: float(arr[i]) for name, arr in P.items()})


def _solution(method, run, i, x0, tspan, settings, keep_steps):
    """Variant ``i``'s OdeResult from its rows (as ``fast.integrate_scalar`` makes it)."""
    if not keep_steps:
        raise RuntimeError("no steps kept (keep_steps=False)")  # i18n: not translated (internal)
    n = len(x0)
    rows = run.rows[run.offsets[i]:run.offsets[i + 1]]
    t0, t_end = settings.t0, float(run.final_t[i])
    if len(rows):
        t_olds, hs, x_olds, x_news, stages, t_news = unpack_steps(
            method, [rows.tobytes()], t0, x0, run.k_final[i], n)
        interpolant = PiecewiseInterpolant(t_olds, hs, x_olds, x_news, stages, method.kernel,
                                           t_end)
    else:
        t_olds = hs = x_olds = x_news = stages = t_news = []
        interpolant = None
    t_out, y_out = assemble_output(method.kernel, t0, x0, t_olds, hs, x_olds, x_news, stages,
                                   interpolant, settings.refine,
                                   tspan if settings.explicit else None, settings.direction,
                                   None, t_news)
    return OdeResult(t=t_out, y=y_out, stats=step_stats(method.pair.stages,
                                                        int(run.accepted[i]),
                                                        int(run.attempts[i])),
                     solver=method.name, interpolant=interpolant, loop="compiled")


def _result(model, method, tspan, X0, U, P, run, opts, settings, keep_steps, u_signal=None):
    size = len(X0)
    stages, tf = method.pair.stages, settings.tf
    success = run.stop == 0
    warn_stopped(success, stacklevel=5)

    def message_of(i):
        return stop_message(STOP_CODES[run.stop[i]], run.final_t[i], tf, opts)

    def build(i):
        solution = _solution(method, run, i, X0[i], tspan, settings, keep_steps)
        solution.success, solution.message = bool(success[i]), message_of(i)
        if model.n_inputs and u_signal is not None:  # (as simulate records it)
            u_fun = as_input(u_signal, model.n_inputs)
            u_hist = np.array([u_fun(t, x) for t, x in zip(solution.t, solution.y)],
                              dtype=float).reshape(len(solution.t), model.n_inputs)
        elif model.n_inputs:
            u_hist = np.repeat(U[i][None, :], len(solution.t), axis=0)
        else:
            u_hist = np.empty((len(solution.t), 0))
        return SimulationResult(_variant(model, P, i), solution, u_hist, method.name)

    def all_stats():
        return [step_stats(stages, a, t) for a, t in zip(run.accepted.tolist(),
                                                          run.attempts.tolist())]

    ends = None if settings.explicit else (run.final_t.astype(float), run.x_final)
    return SweepResult(model, size, X0, U, P, build, all_stats, success, vectorised=True,
                       final_states=run.x_final, ends=ends, message_of=message_of)
