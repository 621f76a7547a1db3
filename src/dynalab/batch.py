"""``dynalab.sweep`` (module ``dynalab.batch``): many variants of one model in one call.

Any of ``x0``, ``u`` or a parameter given with a leading batch axis makes that
many variants (``u`` of shape ``(1000, 4)``, ``params={"m1": masses}``). For
models with a scalar kernel (``model.has_kernel``) all variants are integrated
together by :mod:`dynalab.solvers.vectorised` (the adaptive loop on NumPy arrays,
one column per variant), and every variant keeps its own step size, its own
accept/reject decisions and its own statistics. Each variant therefore takes
the steps its own single run takes (``simulate`` on that variant), with values
equal to round-off. Other models, and options the vectorised loop does not
handle (Events, OutputFcn, Mass, NonNegative), run the variants one by one.

A parameter, an entry of ``x0`` or of a constant ``u`` may be a distribution
(``dynalab.dist``): ``n=`` variants are drawn from ``seed=``
(:mod:`dynalab.ensembles.sampling`), the same values whatever the chunking.
``chunk=`` and ``output=`` run them in chunks and keep whole runs, final states or
numbers (:mod:`dynalab.ensembles.chunks`, :mod:`dynalab.ensembles.outputs`).
"""

from __future__ import annotations

import sys
import time
from typing import Any, Mapping

import numpy as np

from ._progress import Progress
from .compiled_batch import background_hint, compiled_signal, compiled_sweep, takes_compiled
from .i18n import _, check_language, language
from ._validation import check_options, check_tspan
from .ensembles.chunks import ChunkSpec, check_chunk, run_ensemble
from .ensembles.distributed import check_client
from .ensembles.outputs import check_output
from .ensembles.sampling import check_n, check_seed, draw_variants, fresh_seed, split_random
from .ensembles.summary import Summary
from .result import OdeResult
from .signals import as_input
from .simulate import SimulationResult, options_from_keywords, resolve_model, simulate
from .solvers.array_kernel import ArrayKernel, NotCompilable
from .solvers.compiled import check_backend
from .solvers.column_output import states_at_times
from .solvers.dense import PiecewiseInterpolant
from .solvers.libm_arrays import array_lib
from .solvers.loop_choice import choose_loop
from .solvers.step_control import STOP_CODES, step_stats, stop_message
from .solvers.store import assemble_output
from .solvers.vectorised import SCALAR_TAIL, integrate_columns
from .sweep_result import SweepResult, warn_stopped

__all__ = ["sweep", "SweepResult", "STAGE_SUMS"]

#: The ways the vectorised loop may sum its stages (the same numbers either way): "auto",
#: einsum where it rounds each product as the scalar loop does, else multiply and add;
#: "multiply-add" always (what builds whose einsum fuses take, NumPy's aarch64 wheels).
STAGE_SUMS = ("auto", "multiply-add")


def _batch_size(name, value, current):
    if current is not None and value != current:
        raise ValueError(_("{name} makes {value} variants but another argument makes {current}")
                         .format(name=name, value=value, current=current))
    return value


def _prepare(model, x0, u, params, count=None):
    """Batch the arguments: returns size, X0 (B, n), U (B, m) or signal, params arrays.

    Distributions are left to :func:`draw_variants` (zeros in X0 / U, absent from params)."""
    x0, u, params, randoms = split_random(x0, u, params)
    count = None if count is None else check_n(count)  # sweep(n=)
    size = None
    n, m = model.n_states, model.n_inputs
    x0 = model.default_x0 if x0 is None else x0
    try:
        x0_arr = np.asarray(x0, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(_("x0 must be numbers, shape ({n},) or (variants, {n})")
                         .format(n=n)) from None
    if x0_arr.ndim == 2:
        size = _batch_size("x0", x0_arr.shape[0], size)
    if x0_arr.shape[-1:] != (n,) or x0_arr.ndim > 2 or not np.all(np.isfinite(x0_arr)):
        raise ValueError(_("x0 must have shape ({n},) or (variants, {n}) with finite values "
                           "({names}), got shape {shape}")
                         .format(n=n, names=", ".join(model.state_names), shape=x0_arr.shape))
    signal = None
    u = model.default_u if u is None else u
    if callable(u):
        signal = u
        u_arr = None
    else:
        try:
            u_arr = np.asarray(u, dtype=float)
        except (TypeError, ValueError):
            raise ValueError(_("u must be numbers of shape ({m},) or (variants, {m}), or a "
                               "signal u(t)").format(m=m)) from None
        if u_arr.ndim == 0 and m == 1:
            u_arr = u_arr.reshape(1)
        if u_arr.ndim == 2:
            size = _batch_size("u", u_arr.shape[0], size)
        if u_arr.shape[-1:] != (m,) or u_arr.ndim > 2 or not np.all(np.isfinite(u_arr)):
            raise ValueError(_("u must have shape ({m},) or (variants, {m}) with finite "
                               "values ({names}), got shape {shape}")
                             .format(m=m, names=", ".join(model.input_names),
                                     shape=u_arr.shape))
    swept: dict[str, np.ndarray] = {}
    valid = {p.name: p for p in model.parameters}
    for name, value in (params or {}).items():
        if name not in valid:
            raise TypeError(_("params: {model} has no parameter {name!r}; valid: {valid}")
                            .format(model=type(model).__name__, name=name,
                                    valid=", ".join(valid)))
        arr = np.asarray(value, dtype=float)
        if arr.ndim > 1:
            raise ValueError(_("params[{name!r}] must be a number or a 1-D array of values")
                             .format(name=name))
        if arr.ndim == 1:
            size = _batch_size(f"params[{name!r}]", arr.shape[0], size)
        for v in np.unique(arr):
            _value, problem = valid[name].check(float(v))
            if problem:
                raise ValueError(_("params[{name!r}]: {problem}").format(name=name,
                                                                         problem=problem))
        swept[name] = arr
    if count is not None:
        size = _batch_size("n", count, size)
    if size is None and randoms:
        raise ValueError(_("a distribution needs n= (the number of variants), as "
                           "sweep(..., params={{'m1': dist.normal(1, 0.1)}}, n=100)"))
    size = 1 if size is None else size
    if size == 0:
        raise ValueError(_("the sweep has no variants (a batch axis of length 0)"))
    # Read-only views: a shared value stays one row (memory flat in the number of variants)
    X0 = np.broadcast_to(x0_arr, (size, n))
    U = None if u_arr is None else np.broadcast_to(u_arr, (size, m))
    P = {name: np.broadcast_to(arr, (size,)) for name, arr in swept.items()}
    for _stream, where, key, _dist in randoms:
        if where == "params" and key not in valid:
            raise TypeError(_("params: {model} has no parameter {name!r}; valid: {valid}")
                            .format(model=type(model).__name__, name=key,
                                    valid=", ".join(valid)))
    return size, X0, U, signal, P, randoms


def _variant_model(model, P, i):
    if not P:
        return model
    return model.with_params(**{name: float(arr[i]) for name, arr in P.items()})


def sweep(model, tspan, x0=None, u=None, params: Mapping[str, Any] | None = None,
          options=None, solver="ode45", progress=None, *, reltol=None, abstol=None,
          refine=None, max_step=None, initial_step=None, max_steps=None,
          max_rows=None, scalar_tail=SCALAR_TAIL, stage_sums="auto",
          lang=None, n=None, seed=None, chunk=None, output="full", client=None,
          store=None, backend="auto"):
    """Simulate many variants of ``model`` at once.

    Parameters
    ----------
    model : Model or str
    tspan : array_like
        Shared by all variants (s).
    x0 : array_like, optional
        Shape ``(n_states,)`` (shared) or ``(variants, n_states)``; or a sequence of
        ``n_states`` entries, each a number or a distribution (``dynalab.dist``).
    u : array_like or callable, optional
        Constant input, shape ``(n_inputs,)`` (shared) or ``(variants, n_inputs)``,
        or a sequence of numbers and distributions, or one signal ``u(t)`` shared by
        all variants.
    params : dict, optional
        Parameter name -> a number (shared), a 1-D array (one value per variant, e.g.
        from :func:`dynalab.grid`) or a distribution (``dist.normal(0.2866, 0.02)``).
    options : OdeOptions, optional
    solver : {"ode45", "ode23"} or any name :func:`simulate` takes
        The vectorised loop serves ode45 and ode23; other solvers run one by one.
    progress : bool, optional
        Show progress on stderr (default: when stderr is a terminal and there
        are at least 100 variants).
    reltol, abstol, refine, max_step, initial_step, max_steps, max_rows : optional
        Shortcuts for ``options=odeset(RelTol=..., ...)``, as in :func:`simulate`
        (keyword only; refused together with `options`).
    scalar_tail : int, optional
        When this few variants are left, each finishes in the scalar loop (0: the
        vectorised loop to the end). Neither this nor `stage_sums` changes a number.
    stage_sums : {"auto", "multiply-add"}, optional
        How the vectorised loop sums its stages (:data:`STAGE_SUMS`).
    lang : {"en", "es"} or None, optional
        The language of the messages, warnings and progress (keyword only; None: the
        current one). The result keeps it (``batch.lang``); each ``batch[i]`` is made
        in it and draws in it. The numbers do not depend on it.
    n : int, optional
        The number of variants (keyword only): needed with distributions when no array
        gives it; must agree with the arrays' batch axis.
    seed : int, optional
        The seed of the random values (keyword only, an integer >= 0); None: fresh
        entropy, recorded in ``batch.seed``. Variant ``i`` draws the same values whatever
        ``n`` or the chunking (``docs/ensembles-design.md``). A sampled value outside a
        parameter's domain (a negative mass) stops a "full" sweep with one line naming
        the variant; with the other outputs it marks that variant failed.
    chunk : int, optional
        Variants per chunk (keyword only, >= 1): each chunk draws and runs its variants
        on its own, the same numbers bit for bit. None: one chunk for output "full",
        chunks of ``DEFAULT_CHUNK`` (4096) variants for the other outputs.
    output : {"full", "final", "summary"}, callable or Summary, optional
        What is kept (keyword only): "full" the runs (a SweepResult); "final" an
        `EnsembleFinal` (``t_final``, ``x_final``, ``success``, ``messages``, ``to_csv``);
        ``f(res_i)`` returning a number or a 1-D sequence of numbers per variant, an
        `EnsembleValues` (``values``); "summary" (or ``dynalab.ensembles.Summary(times,
        quantiles, capacity)``) an `EnsembleSummary` on a common time grid (default: the
        tspan's times if it lists more than 2, else 101 times): ``mean``, ``std``, ``min``,
        ``max``, ``quantiles`` (5/50/95 %), ``count`` per time, ``to_csv``, ``plot`` (the
        bands), in memory flat in n. With these a failing variant (its run stops early,
        ``f`` raises) is marked failed with its message and the others go on.
    client : None, "local", distributed.Client or str, optional
        Where the chunks run (keyword only): None, here in this process; "local", a
        ``distributed.LocalCluster`` of one single-threaded worker process per core
        (no dashboard), started and closed by the call; a ``distributed.Client``, used
        as it is (its dashboard's address is shown with the progress); or a scheduler's
        address (``"tcp://HOST:8786"``, ``docs/cluster.md``), connected within
        ``CONNECT_TIMEOUT`` (10) s. The same numbers as here, variant by variant, bit for
        bit. With ``chunk=None``: output "full" in 16 chunks (at least 256 variants
        each); "final" and callables in chunks of 1 s down to 0.1 s of work each, the
        smaller last (timed on the first 512 variants, run here). A worker lost mid-sweep has its chunks run again; a chunk
        that keeps failing stops the sweep with one line naming it. Needs
        ``pip install "dynalab[cluster]"``.
    store : str, path-like or dynalab.ensembles.store.Store, optional
        A folder that receives every variant's run, chunk by chunk as the chunks complete
        (keyword only), whatever the `output` (:mod:`dynalab.ensembles.store`): one file
        per chunk (``variants-000000-004095.npz``), the long table of columns ``variant``,
        ``t``, the states and the inputs by name, written atomically, and a
        ``manifest.json`` of the run and the chunks done. A name ending in ``.parquet``
        (or ``Store(path, format="parquet")``) writes Parquet (``dynalab[parquet]``;
        MATLAB: ``parquetread``). The folder must be new or empty. Read it back with
        ``dynalab.ensembles.store.load_store(path)`` (``variant(i)``, ``table()``,
        ``to_csv(i, path)`` for Octave).
    backend : {"auto", "numba", "python"}, optional
        Who runs the variants (keyword only): "python", the vectorised loop; "numba", the
        compiled sweep (``pip install "dynalab[fast]"``: each variant in the compiled loop
        of ``simulate(..., backend="numba")``, one after the other, the same numbers bit
        for bit; compiled once, 2-15 s, and cached on disk), for ode45/ode23 on a model's
        kernel with a constant input or a built-in signal every variant shares (one line
        why not elsewhere); "auto", the compiled sweep only where it runs without a
        compile here (numba imported and the code in memory or in the verified cache),
        else the vectorised loop; an "auto" sweep with 20 s or more of work left compiles
        it in a background process (``DYNALAB_NO_BACKGROUND_COMPILE=1``: never) and takes
        it for its later chunks. Runs in chunks and on a cluster too (each worker compiles
        or loads once).

    Returns
    -------
    SweepResult, EnsembleFinal or EnsembleValues
        ``batch[i]`` equals ``simulate`` of variant ``i`` (same steps and
        statistics, values to round-off).

    Examples
    --------
    >>> import numpy as np, dynalab
    >>> from dynalab.models import Scara
    >>> torques = np.column_stack([np.linspace(1, 5, 50), np.full(50, 2.0),
    ...                            np.zeros(50), np.full(50, 30.0)])
    >>> batch = dynalab.sweep(Scara(), (0, 10), u=torques)
    >>> len(batch), batch[0].stats.nsteps > 0
    (50, True)

    Each variant takes the steps of its own `simulate` run (here the fifth torque,
    with a tighter tolerance given as a keyword):

    >>> tight = dynalab.sweep(Scara(), (0, 1), u=torques[:5], reltol=1e-6)
    >>> alone = dynalab.simulate(Scara(), (0, 1), u=torques[4], reltol=1e-6)
    >>> tight[4].stats.nsteps == alone.stats.nsteps, bool(abs(tight[4].x - alone.x).max() < 1e-12)
    (True, True)

    Random masses, repeatable by their seed:

    >>> from dynalab import dist
    >>> mc = dynalab.sweep(Scara(), (0, 1), u=torques[0], n=20, seed=1,
    ...                    params={"m1": dist.normal(15.0, 0.5)})
    >>> mc.seed, mc.samples["params.m1"].shape
    (1, (20,))

    Only the final states, in chunks of 8 variants (the same numbers):

    >>> end = dynalab.sweep(Scara(), (0, 10), u=torques, output="final", chunk=8)
    >>> end.x_final.shape, bool((end.x_final == batch.final_states()).all())
    ((50, 8), True)
    """
    lang = None if lang is None else check_language(lang, "lang")
    with language(lang):
        result = _sweep(model, tspan, x0, u, params, options, solver, progress,
                        scalar_tail, stage_sums, reltol=reltol, abstol=abstol, refine=refine,
                        max_step=max_step, initial_step=initial_step, max_steps=max_steps,
                        max_rows=max_rows, n=n, seed=seed, chunk=chunk, output=output,
                        client=client, store=store, backend=backend)
    result.lang = lang
    return result


def _sweep(model, tspan, x0, u, params, options, solver, progress, scalar_tail, stage_sums,
           n=None, seed=None, chunk=None, output="full", client=None, store=None,
           backend="auto", **keywords):
    """:func:`sweep` in the language chosen (``keywords``: the option shortcuts)."""
    seed = None if seed is None else check_seed(seed)
    chunk, output = check_chunk(chunk), check_output(output)
    client = check_client(client)
    model = resolve_model(model)
    options = options_from_keywords(options, solver, **keywords)
    tuning = _vectorised_tuning(scalar_tail, stage_sums, backend)
    tuning["parallel"] = client is None  # (a cluster's workers share the cores already)
    tspan_arr = check_tspan(tspan)
    opts = check_options(options)
    if isinstance(output, Summary):  # its time grid, where the chunks' runs give output
        output = output.on(tspan_arr)
        tspan_arr = output.run_tspan
    size, X0, U, signal, P, randoms = _prepare(model, x0, u, params, n)
    samples = {}
    if randoms:
        seed = fresh_seed() if seed is None else seed
    if chunk is not None or client is not None or store is not None \
            or not (isinstance(output, str) and output == "full"):
        spec = ChunkSpec(model, solver, tspan_arr, opts, X0, U, signal, P, randoms, seed,
                         tuning, _run, output, store=store)
        if store is not None:  # a folder of another run is refused before any work
            from .ensembles.store import open_store

            spec.store = open_store(store, spec)
        later = None if client is not None else background_hint(
            model, solver, opts, tspan_arr, U, signal, output, tuning["backend"])
        return run_ensemble(spec, chunk, progress, client, later=later)
    # one run of all the variants: arrays of their own (X0, U, P are broadcast views)
    X0, U = X0.copy(), None if U is None else U.copy()
    P = {name: arr.copy() for name, arr in P.items()}
    if randoms:
        samples = draw_variants(model.parameters, randoms, seed, X0, U, P)
    later = background_hint(model, solver, opts, tspan_arr, U, signal, output,
                            tuning["backend"])
    start = time.perf_counter()
    result = _run(model, solver, tspan_arr, opts, size, X0, U, signal, P, progress, tuning)
    if later is not None:  # (for the next sweeps: this one is done)
        later(time.perf_counter() - start)
    result.seed, result.samples = seed, samples
    return result


def _run(model, solver, tspan_arr, opts, size, X0, U, signal, P, progress, tuning):
    """The variants run, together where their own runs take the vectorised loop."""
    if progress is None:
        progress = size >= 100 and hasattr(sys.stderr, "isatty") and sys.stderr.isatty()
    # Together exactly where each variant's own run takes the scalar loop with the kernel:
    # the vectorised loop has that loop's arithmetic, so the same steps and values.
    tuning = dict(tuning)
    backend, parallel = tuning.pop("backend", "auto"), tuning.pop("parallel", True)
    # (backend="numba": choose_loop says why the compiled sweep cannot take the runs)
    choice = choose_loop(model, solver, opts,
                         as_input(signal if U is None else U[0], model.n_inputs),
                         backend=backend)
    keep = tuning.get("keep_steps", True)
    if signal is not None:  # a signal every variant shares: compiled, or one by one
        compiled_u = compiled_signal(choice)
        if compiled_u is not None and takes_compiled(backend, choice, model, opts, tspan_arr,
                                                     compiled_u):
            return compiled_sweep(model, choice.method, tspan_arr, X0, U, P, opts, progress,
                                  keep, backend, parallel, compiled_u, signal)
        return _one_by_one(model, tspan_arr, X0, U, signal, P, opts, solver, progress, backend)
    if not choice.vectorisable:
        return _one_by_one(model, tspan_arr, X0, U, signal, P, opts, solver, progress, backend)
    if takes_compiled(backend, choice, model, opts, tspan_arr):
        return compiled_sweep(model, choice.method, tspan_arr, X0, U, P, opts, progress,
                              keep, backend, parallel)
    return _vectorised(model, choice.method, tspan_arr, X0, U, P, opts, progress, tuning)


def _vectorised_tuning(scalar_tail, stage_sums, backend="auto") -> dict:
    """The keywords `scalar_tail`, `stage_sums` and `backend` checked: integrate_columns'
    keywords, and the backend (picklable: a chunk's runner reads it)."""
    if isinstance(scalar_tail, bool) or not isinstance(scalar_tail, (int, np.integer)) \
            or scalar_tail < 0:
        raise ValueError(_("scalar_tail must be an integer >= 0 (a number of variants), "
                           "got {got!r}").format(got=scalar_tail))
    if not isinstance(stage_sums, str) or stage_sums not in STAGE_SUMS:
        raise ValueError(_("stage_sums must be one of {choices}, got {got!r}")
                         .format(choices=", ".join(map(repr, STAGE_SUMS)), got=stage_sums))
    return {"scalar_tail": int(scalar_tail), "multiply_add": stage_sums == "multiply-add",
            "backend": check_backend(backend)}


def _one_by_one(model, tspan, X0, U, signal, P, opts, solver, progress, backend="auto"):
    results = []
    bar = Progress(len(X0), progress)
    for i in range(len(X0)):
        u_i = signal if U is None else U[i]
        results.append(simulate(_variant_model(model, P, i), tspan, x0=X0[i], u=u_i,
                                solver=solver, options=opts, backend=backend))
        bar.update(i + 1)
    bar.close()
    return SweepResult(model, len(X0), X0, U, P, lambda i: results[i],
                       [r.stats for r in results], np.array([r.success for r in results]),
                       vectorised=False)


_ARRAY_KERNELS: dict = {}


def _array_kernel(kernel, n, lib):
    """The kernel as ufunc calls into buffers of their own (the same numbers, faster), or
    None if it cannot be translated; made once per kernel."""
    key = (kernel, n)
    if key not in _ARRAY_KERNELS:
        try:
            _ARRAY_KERNELS[key] = ArrayKernel(kernel, n, lib)
        except NotCompilable:
            _ARRAY_KERNELS[key] = None
    return _ARRAY_KERNELS[key]


def _vectorised(model, method, tspan, X0, U, P, opts, progress, tuning):
    n, size = model.n_states, len(X0)
    kernel = type(model).kernel
    params = dict(model.params)
    params.update(P)
    # One array per constant and input, even where all variants share the value: NumPy
    # takes an array operand faster than a Python float.
    C = [np.broadcast_to(np.asarray(v, dtype=float), (size,)).copy()
         for v in model.kernel_constants(params)]
    Uc = [U[:, j].copy() for j in range(model.n_inputs)] if U is not None else []
    lib = array_lib()
    compiled, bound = _array_kernel(kernel, n, lib), {}

    def f(x, cc, uu, result=None):
        k = x.shape[1]
        if result is None:
            result = np.empty((n, k))
        if compiled is not None:
            evaluate = bound.get(k)
            if evaluate is None:
                evaluate = bound[k] = compiled.bind(k)
            return evaluate(x, uu, cc, result)
        out = kernel(x, uu, cc, lib)
        for m, value in enumerate(out):  # (a component may come back as a plain number)
            result[m] = value
        return result

    bar = Progress(size, progress)
    run = integrate_columns(method, kernel, f, X0, C, Uc, tspan, opts, bar, **tuning)
    bar.close()
    return _collect(model, method, tspan, X0, U, P, run, opts)


def _collect(model, method, tspan, X0, U, P, run, opts):
    """The SweepResult of a vectorised run: each variant's rows gathered on demand."""
    size, n = X0.shape
    kept, k_final, final_t, stop = run.kept, run.k_final, run.final_t, run.stop
    attempts, accepted = run.attempts, run.accepted
    refine, direction, explicit = run.refine, run.direction, run.explicit
    stages = method.pair.stages
    if run.store is None:  # only the ends were kept (keep_steps=False)
        var, data = np.empty(0, dtype=np.intp), np.empty((2 + n * (1 + len(kept)), 0))
    else:
        var, data = run.store.columns()
    # per variant, in time order (rejected, -1, first); 16-bit keys sort by radix
    order = np.argsort(var.astype(np.int16) if size < 2 ** 15 else var, kind="stable")
    bounds = np.searchsorted(var[order], np.arange(size + 1))
    T_OLD, H, XN = data[0], data[1], data[2:2 + n]
    KS = [data[2 + n * (1 + j):2 + n * (2 + j)] for j in kept]
    # Each variant's rows are gathered when batch[i] is asked for (most sweeps only need
    # a few runs, or the final states, which come straight from the loop's ends).
    def all_stats():
        return [step_stats(stages, a, t) for a, t in zip(accepted.tolist(), attempts.tolist())]

    def stats_of(i):
        return step_stats(stages, int(accepted[i]), int(attempts[i]))
    success = stop == 0
    warn_stopped(success, stacklevel=3)
    t0, tf = float(tspan[0]), float(tspan[-1])

    def build(i):
        if run.store is None:
            raise RuntimeError("no steps kept (keep_steps=False)")  # i18n: not translated (internal)
        lo, hi = bounds[i], bounds[i + 1]
        rows = order[lo:hi]
        t_olds, hs, x_news = T_OLD[rows], H[rows], XN[:, rows].T
        ks = np.zeros((hi - lo, stages, n))
        for slot, j in enumerate(kept):
            ks[:, j] = KS[slot][:, rows].T
        if hi > lo:
            ks[:-1, -1] = ks[1:, 0]  # first same as last
            ks[-1, -1] = k_final[i]
        x_olds = np.empty_like(x_news)
        interpolant = t_news = None
        if hi > lo:
            x_olds[0] = X0[i]      # a step starts where the previous one ended
            x_olds[1:] = x_news[:-1]
            t_news = np.append(t_olds[1:], final_t[i])  # exactly: t_old = t_new in the loop
            interpolant = PiecewiseInterpolant(t_olds, hs, x_olds, x_news, ks, method.kernel,
                                               final_t[i])
        t_out, y_out = assemble_output(method.kernel, t0, X0[i], t_olds, hs, x_olds, x_news,
                                       ks, interpolant, refine, tspan if explicit else None,
                                       direction, None, t_news)
        message = stop_message(STOP_CODES[stop[i]], final_t[i], tf, opts)
        solution = OdeResult(t=t_out, y=y_out, stats=stats_of(i), success=bool(success[i]),
                             message=message, solver=method.name, interpolant=interpolant,
                             loop="vectorised")
        variant = _variant_model(model, P, i)
        if model.n_inputs:
            u_hist = np.repeat(U[i][None, :], len(t_out), axis=0)
        else:
            u_hist = np.empty((len(t_out), 0))
        return SimulationResult(variant, solution, u_hist, method.name)

    final_states = run.x_final
    # The last output row is the last step's end unless output times were asked for
    ends = None if explicit else (final_t.astype(float), final_states)
    at_times = None if not explicit else lambda: states_at_times(  # all variants at once
        method.kernel, tspan, X0, order, bounds, T_OLD, H, XN, KS, kept, stages, k_final,
        direction)
    return SweepResult(model, size, X0, U, P, build, all_stats, success, vectorised=True,
                       final_states=final_states, ends=ends, at_times=at_times,
                       message_of=lambda i: stop_message(STOP_CODES[stop[i]], final_t[i], tf,
                                                         opts))

