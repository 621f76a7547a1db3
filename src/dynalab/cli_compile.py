"""``dynalab compile``: the compiled loops (numba) made ahead of time, into dynalab's cache.

``dynalab compile [MODEL ...] [--solver ode45,ode23] [--sweep] [--check]``: for each model (default:
every built-in model with a kernel) and solver, the loop a run with the model's default
input (a constant, or a signal of :mod:`dynalab.signals`: the Furuta pendulum's pulse) and
the default options takes is compiled (2-15 s each) into the verified disk cache
(:mod:`dynalab.solvers.compiled_cache`), one line each: the model, the solver, the time
taken, and whether it was cached or why it failed. ``--sweep`` also compiles the compiled
sweep's functions (``sweep(..., backend="numba")``, serial and ``prange``: what a sweep
of constant inputs with the default options runs; the serial one also runs the repeated
calls of ``simulate(..., backend="numba")``, :mod:`dynalab.simulate_lane`). ``--check``
says what is cached (every file matching its tag) and compiles nothing. Without numba: one line naming the
install, exit code 2. Exit code 1 when an entry failed.
"""

from __future__ import annotations

import os
import sys

from .cli_common import MODEL_HELP, CliError, model_from_args, one_line
from .i18n import _

__all__ = ["add_compile_parser", "cmd_compile", "SOLVERS"]

#: The solvers the compiled loop runs.
SOLVERS = ("ode45", "ode23")


def add_compile_parser(sub) -> None:
    """The ``compile`` sub-command (registered by :mod:`dynalab.cli`)."""
    p = sub.add_parser("compile", help=_("compile the ode45/ode23 loops with numba into the "
                                         "cache, once (needs dynalab[fast])"),
                       description=_("Compile the loops of ode45 and ode23 with numba "
                                     "(dynalab[fast]) into dynalab's cache folder, so that "
                                     "backend='numba' (and 'auto', once numba is imported) "
                                     "finds them. Exit code 0: all cached; 1: some failed; "
                                     "2: an error."))
    p.add_argument("models", nargs="*", metavar=_("MODEL"),
                   help=_(MODEL_HELP) + " " + _("(default: every built-in model with a "
                                                 "kernel)"))
    p.add_argument("--solver", default="ode45,ode23",
                   help=_("ode45, ode23 or both, comma-separated (default ode45,ode23)"))
    p.add_argument("--sweep", action="store_true",
                   help=_("also compile the functions of dynalab.sweep (serial and "
                          "parallel; repeated simulate(..., backend=\"numba\") calls on a "
                          "model run them too)"))
    p.add_argument("--check", action="store_true",
                   help=_("only say which loops are cached (verified); compile nothing"))
    p.set_defaults(func=cmd_compile)


def _solvers(text: str) -> list:
    names = [name.strip().lower() for name in str(text).split(",")]
    if not names or any(name not in SOLVERS for name in names):
        raise CliError(_("--solver takes ode45 and/or ode23, comma-separated, got {got!r}")
                       .format(got=text))
    return list(dict.fromkeys(names))


def _default_input(model):
    """The model's default input, or zeros where it is a function the loop cannot compile."""
    import numpy as np

    from .signals import Signal

    u = model.default_u
    return np.zeros(model.n_inputs) if callable(u) and not isinstance(u, Signal) else u


def _loop_of(model, solver: str):
    """``(method, n, kernel_fn)`` of the loop a run of ``model`` takes, or a reason."""
    from .signals import as_input
    from .solvers import compiled
    from .solvers.loop_choice import LOOP_METHODS

    u = as_input(_default_input(model), model.n_inputs)
    spec = model.kernel_spec(u) if hasattr(model, "kernel_spec") else None
    if spec is None or model.scalar_rhs(u) is None:
        spec = None
    try:
        compiled.check_numba_run(spec, model.n_states, True)
    except ValueError as exc:
        return one_line(exc)
    signal = compiled.signal_of(spec)
    return LOOP_METHODS[solver], model.n_states, spec[0], "" if signal is None else signal.key


def _size(entry: str) -> str:
    from .solvers import compiled_cache

    return f"{compiled_cache.cached_bytes(entry) / 1024:.0f}"


def _compile_one(name: str, model, solver: str) -> tuple:
    """``(line, ok)`` after compiling (or loading) one loop into the cache."""
    import contextlib
    import io
    import time

    from . import simulate
    from .solvers import compiled_cache

    loop = _loop_of(model, solver)
    if isinstance(loop, str):
        return _("{model} {solver}: failed: {reason}").format(model=name, solver=solver,
                                                              reason=loop), False
    entry = compiled_cache.entry_for(loop[0], loop[1], False, False, loop[2], loop[3])
    was_cached = compiled_cache.verified(entry)
    start = time.perf_counter()
    try:
        with contextlib.redirect_stderr(io.StringIO()):  # (its "compiling ..." line: ours)
            res = simulate(model, (0.0, 1e-3), u=_default_input(model), solver=solver,
                           backend="numba")
    except (ValueError, ArithmeticError, ImportError, RuntimeError) as exc:
        return _("{model} {solver}: failed: {reason}").format(
            model=name, solver=solver, reason=one_line(exc)), False
    seconds = time.perf_counter() - start
    if res.solution.loop != "compiled":
        return _("{model} {solver}: failed: {reason}").format(
            model=name, solver=solver, reason=res.solution.loop), False
    if not compiled_cache.verified(entry):
        return _("{model} {solver}: compiled in {seconds:.1f} s, in memory only (the cache "
                 "folder cannot be used)").format(model=name, solver=solver,
                                                  seconds=seconds), False
    if was_cached:
        return _("{model} {solver}: already cached ({size} kB), loaded in {seconds:.1f} s"
                 ).format(model=name, solver=solver, size=_size(entry), seconds=seconds), True
    return _("{model} {solver}: compiled in {seconds:.1f} s, cached ({size} kB)").format(
        model=name, solver=solver, seconds=seconds, size=_size(entry)), True


def _check_one(name: str, model, solver: str) -> tuple:
    """``(line, ok)``: whether one loop is cached and verified (nothing compiled)."""
    from .solvers import compiled_cache

    loop = _loop_of(model, solver)
    if isinstance(loop, str):
        return _("{model} {solver}: cannot be compiled: {reason}").format(
            model=name, solver=solver, reason=loop), False
    entry = compiled_cache.entry_for(loop[0], loop[1], False, False, loop[2], loop[3])
    if compiled_cache.verified(entry):
        return _("{model} {solver}: cached ({size} kB)").format(
            model=name, solver=solver, size=_size(entry)), True
    return _("{model} {solver}: not cached").format(model=name, solver=solver), False


def _sweep_one(name: str, model, solver: str, check: bool) -> tuple:
    """``(line, ok)`` for the compiled sweep's functions of one model and solver: compiled
    (or loaded) into the cache, or with ``check`` only whether they are cached."""
    import time

    from ._validation import check_options
    from .compiled_batch import sweep_block
    from .solvers import background_compile, compiled_cache
    from .solvers.compiled_sweep import parallel_supported, sweep_cached, sweep_entry
    from .solvers.loop_choice import LOOP_METHODS

    block = sweep_block(model, LOOP_METHODS[solver], check_options(None), False)
    entry = sweep_entry(block)
    # (the prange function too, where this numba runs it: compiled_sweep.parallel_supported)
    both = parallel_supported()
    cached = sweep_cached(block) and (not both or sweep_cached(block, parallel=True))
    size = f"{compiled_cache.cached_bytes(entry) / 1024:.0f}"
    if check:
        line = (_("{model} {solver} sweep: cached ({size} kB)") if cached
                else _("{model} {solver} sweep: not cached"))
        return line.format(model=name, solver=solver, size=size), cached
    start = time.perf_counter()
    try:
        background_compile.compile_sweep(model, solver, check_options(None), False, True)
    except (ValueError, ArithmeticError, ImportError, RuntimeError) as exc:
        return _("{model} {solver} sweep: failed: {reason}").format(
            model=name, solver=solver, reason=one_line(exc)), False
    seconds = time.perf_counter() - start
    if not (sweep_cached(block) and (not both or sweep_cached(block, parallel=True))):
        return _("{model} {solver} sweep: compiled in {seconds:.1f} s, in memory only (the "
                 "cache folder cannot be used)").format(model=name, solver=solver,
                                                        seconds=seconds), False
    size = f"{compiled_cache.cached_bytes(entry) / 1024:.0f}"
    if cached:
        return _("{model} {solver} sweep: already cached ({size} kB), loaded in "
                 "{seconds:.1f} s").format(model=name, solver=solver, size=size,
                                           seconds=seconds), True
    return _("{model} {solver} sweep: compiled in {seconds:.1f} s, cached ({size} kB)").format(
        model=name, solver=solver, seconds=seconds, size=size), True


def cmd_compile(args) -> int:
    """``dynalab compile``: compile (or ``--check``) each model's loops; one line each."""
    from .models.registry import MODELS
    from .solvers import code_cache, compiled, compiled_cache

    solvers = _solvers(args.solver)
    names = list(args.models) or list(MODELS)
    models = [(name, model_from_args(name, None)) for name in names]
    if not compiled.numba_installed():
        raise CliError(_("dynalab compile needs numba, which is not installed: {pip} (or apt "
                         "install python3-numba)").format(pip=compiled.INSTALL))
    where = compiled_cache.folder(create=not args.check)
    expected = os.path.join(code_cache.cache_folder(), compiled_cache.SUBFOLDER)
    if where is None and (not args.check or os.path.lexists(expected)):
        print(_("no usable cache folder (it must be a folder of this user, not a link): "
                "loops are compiled in memory only"), file=sys.stderr)
    else:
        print(_("cache folder: {folder}").format(folder=where or expected))
    failed = False
    for name, model in models:
        for solver in solvers:
            line, ok = (_check_one if args.check else _compile_one)(name, model, solver)
            print(line, flush=True)
            failed = failed or not ok
            if args.sweep and (ok or args.check):
                line, ok = _sweep_one(name, model, solver, args.check)
                print(line, flush=True)
                failed = failed or not ok
    return 1 if failed and not args.check else 0
