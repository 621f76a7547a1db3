"""The compiled backend: the scalar loop of :mod:`.fast` under ``numba.njit``.

The loop is :func:`dynalab.solvers.fast.integrator_source` in the numba dialect
(:mod:`.loop_dialect`) with the model's kernel pasted in by :mod:`.numba_kernel`: the same
coefficients, stages, error norm, decision and step law as the Python loop, and the same
numbers bit for bit (``tests/test_compiled_parity.py``). It is compiled once per process
and configuration and kept in memory, and on disk by numba's cache under dynalab's rule
(:mod:`.compiled_cache`: every file checked against its keyed tag before numba reads it;
any problem there means a compile in memory).

Backends (``backend=`` of ``simulate``, ``ode45``, ``ode23``), :data:`BACKENDS`:

* "python": the Python loops of today;
* "numba": the compiled loop (compiles it if needed, 2-15 s); one clear error when the
  run cannot take it (no kernel, an input that is Python code: a function ``u(t)`` of the
  user's or a feedback law; an option the scalar loop does not take) or numba is not
  installed. The signals of :mod:`dynalab.signals` run compiled (:mod:`.compiled_signals`);
* "auto" (default): the compiled loop only if ``numba`` is already imported in the process
  and this loop is in memory or verified in the disk cache (:func:`compiled_ready`); else
  the Python loop. So nothing a user did not ask for imports numba or waits for a compile.
"""

from __future__ import annotations

import importlib.util
import sys

from ..i18n import _
from . import compiled_cache, compiled_signals, fast
from .kernel_ir import NotCompilable
from .loop_dialect import CHECK, NUMBA
from .numba_kernel import NumbaInliner, module_globals
from .step_control import STOP_CODES

__all__ = ["BACKENDS", "numba_installed", "numba_imported", "check_backend", "compiled_loop",
           "loop_ready", "compiled_ready", "make_driver", "loop_for", "refuse", "clear_loops", "restore_loops", "INSTALL",
           "check_numba_run", "loop_source", "refuse_function", "signal_of"]

#: The ``backend=`` values.
BACKENDS = ("auto", "numba", "python")
#: How to get numba (said when ``backend="numba"`` finds it missing).
INSTALL = 'pip install "dynalab[fast]"'
#: Rows of the step buffer the compiled loop starts with (it doubles when full).
FIRST_ROWS = 256

_LOOPS: dict = {}
_REFUSED: dict = {}  # (kernel, n) -> why it cannot be compiled, or None


def numba_installed() -> bool:
    """Whether numba can be imported (looked up, never imported)."""
    if "numba" in sys.modules:
        return sys.modules["numba"] is not None
    try:
        return importlib.util.find_spec("numba") is not None
    except (ImportError, ValueError):
        return False


def numba_imported() -> bool:
    """Whether numba is already imported in this process (what "auto" asks first)."""
    return sys.modules.get("numba") is not None


def check_backend(backend) -> str:
    """``backend`` checked against :data:`BACKENDS` (a ValueError naming them)."""
    if not isinstance(backend, str) or backend not in BACKENDS:
        raise ValueError(_("backend must be one of {choices}, got {backend!r}")
                         .format(choices=", ".join(map(repr, BACKENDS)), backend=backend))
    return backend


def refuse(why: str):
    """The one-line error of ``backend="numba"`` for a run the compiled loop does not take."""
    return ValueError(_("backend='numba' cannot run this: {why}; use backend='auto' or "
                        "'python'").format(why=why))


def _require_numba():
    if not numba_installed():
        raise ImportError(_("backend='numba' needs numba, which is not installed: {pip} "
                            "(or apt install python3-numba)").format(pip=INSTALL))


def _key(method, n, normcontrol, explicit, kernel_fn, signal=None) -> tuple:
    return (method.name, n, bool(normcontrol), bool(explicit), kernel_fn,
            None if signal is None else signal.key)


def loop_ready(method, n, normcontrol, explicit, kernel_fn, signal=None) -> bool:
    """Whether this compiled loop is in memory already (no compile would be needed).
    ``signal``: a time-varying input's :class:`~.compiled_signals.CompiledInput`."""
    return _key(method, n, normcontrol, explicit, kernel_fn, signal) in _LOOPS


def _entry(method, n, normcontrol, explicit, kernel_fn, signal) -> str:
    return compiled_cache.entry_for(method, n, normcontrol, explicit, kernel_fn,
                                    "" if signal is None else signal.key)


def compiled_ready(method, n, normcontrol, explicit, kernel_fn, signal=None) -> bool:
    """Whether this loop runs without a compile: in memory, or verified in the disk cache
    (reads the cache's files; imports numba: call it only when numba is imported)."""
    if loop_ready(method, n, normcontrol, explicit, kernel_fn, signal):
        return True
    try:
        return compiled_cache.verified(_entry(method, n, normcontrol, explicit, kernel_fn,
                                              signal))
    except (OSError, ValueError):
        return False


def clear_loops() -> dict:
    """Forget the compiled loops (as a new process would start); returns them, for
    :func:`restore_loops` (tests that must not leave a loop to "auto")."""
    forgotten = dict(_LOOPS)
    _LOOPS.clear()
    return forgotten


def restore_loops(loops: dict) -> None:
    """Keep again loops :func:`clear_loops` returned (no new compile)."""
    _LOOPS.update(loops)


def loop_source(method, n, normcontrol, explicit, kernel_fn, signal=None) -> str:
    """The compiled loop's Python source (numba dialect, kernel pasted in; with ``signal``,
    a time-varying input's lines in each stage)."""
    inliner = NumbaInliner(kernel_fn, n, signal)
    return fast.integrator_source(method, n, normcontrol, explicit, inliner,
                                  signal is not None, NUMBA)


def compiled_loop(method, n, normcontrol, explicit, kernel_fn, signal=None):
    """The ``numba.njit`` loop for this configuration, once per process: from the verified
    disk cache (:mod:`.compiled_cache`), else compiled (and cached; in memory only when the
    cache cannot be used).

    Raises ``NotCompilable`` for a kernel the compiled loop does not take. The compile (or
    the load from the cache) happens at the first call (numba compiles for the argument
    types it sees). ``signal``: a time-varying input's
    :class:`~.compiled_signals.CompiledInput` (its parameters are the loop's ``__u``).
    """
    key = _key(method, n, normcontrol, explicit, kernel_fn, signal)
    if key in _LOOPS:
        return _LOOPS[key]
    import numba

    source = loop_source(method, n, normcontrol, explicit, kernel_fn, signal)
    namespace = module_globals()
    jit = None
    try:
        jit = compiled_cache.load(_entry(method, n, normcontrol, explicit, kernel_fn, signal),
                                  source, namespace)
    except (OSError, ValueError, ImportError, AttributeError):
        jit = None  # (any cache problem: a compile in memory)
    if jit is None:
        exec(compile(source, f"<dynalab numba {method.name} n={n}>", "exec"), namespace)
        # error_model="numpy": 1/0 gives inf (as IEEE), no exception; never fastmath.
        jit = numba.njit(namespace["integrate"], error_model="numpy", cache=False)
    _LOOPS[key] = jit
    return jit


def _say_compiling(method, n, normcontrol, explicit, kernel_fn, signal=None) -> None:
    """One line on stderr before a compile the user asked for (2-15 s)."""
    if compiled_ready(method, n, normcontrol, explicit, kernel_fn, signal):
        return
    model = getattr(kernel_fn, "__qualname__", "").split(".")[0] or "?"
    if signal is not None:  # (a time-varying input: its shape, e.g. "Pulse[1]")
        model = f"{model} ({signal.key})"
    where = compiled_cache.folder(create=True)
    if where is None:
        text = _("compiling the {solver} loop for {model} (once per process: no usable "
                 "cache folder)")
    else:
        text = _("compiling the {solver} loop for {model} (once; cached in {folder})")
    print(text.format(solver=method.name, model=model, folder=where), file=sys.stderr,
          flush=True)


def make_driver(jit):
    """A callable with the Python loop's signature and return value (``fast``'s
    ``integrate``) that runs ``jit`` and calls the monitor in Python at each checkpoint."""
    import numpy as np

    first = [True]

    def integrate(f, t0, tf, x, k0, dt, direction, rtol, atol, maxstep, spacing, times,
                  __c=None, __u=None, ufun=None, comp=0.0, rejected=0, next_out=1,
                  max_attempts=1000000, max_accepted=1000000, monitor=None, checkpoint=0):
        chunks, attempts, accepted = [], 0, 0
        times_a = np.asarray(times, dtype=float)
        x, k0, atol = tuple(map(float, x)), tuple(map(float, k0)), tuple(map(float, atol))
        t0, dt, direction = float(t0), float(dt), float(direction)
        while True:
            (steps, m, att, acc, stop, t0, dt, comp, rejected, next_out, h_seen, x,
             k0) = jit(t0, float(tf), x, k0, dt, direction, float(rtol), atol, float(maxstep),
                       times_a, __c, __u, comp, rejected, next_out, max_attempts - attempts,
                       max_accepted - accepted, checkpoint - attempts, FIRST_ROWS)
            if first[0]:  # (numba has compiled or loaded it now: tag what it wrote)
                first[0] = False
                compiled_cache.after_first_call(jit)
            chunks.append(steps[:m].tobytes())
            attempts += att
            accepted += acc
            if stop != CHECK:
                if h_seen != 0.0 and monitor is not None:
                    # (the last attempt reached a checkpoint, then the loop stopped: the
                    # Python loop called the monitor there before stopping)
                    monitor(t0, accepted, attempts, h_seen, x)
                return chunks, attempts, accepted, STOP_CODES[stop], t0, k0
            checkpoint = (max_attempts if monitor is None
                          else monitor(t0, accepted, attempts, h_seen, x))

    return integrate


def signal_of(kernel):
    """The compiled form of a kernel spec's time-varying input (None for a constant one);
    ``NotCompilable`` with the reason for an input that is Python code."""
    if kernel[2] is not None:
        return None
    return compiled_signals.compiled_input(kernel[3])


def _why_not(kernel, n) -> str | None:
    """Why the compiled loop cannot run this (None: it can)."""
    if kernel is None:
        return _("the model has no kernel (the compiled loop runs a model's kernel)")
    try:
        signal = signal_of(kernel)
    except NotCompilable as exc:
        return _("its input cannot be compiled ({reason})").format(reason=str(exc))
    key = (kernel[0], n, None if signal is None else signal.key)
    if key not in _REFUSED:  # (reading a kernel costs milliseconds: once per process)
        try:
            NumbaInliner(kernel[0], n, signal)
            _REFUSED[key] = None
        except NotCompilable as exc:
            _REFUSED[key] = str(exc)
    if _REFUSED[key] is not None:
        return _("its kernel cannot be compiled ({reason})").format(reason=_REFUSED[key])
    return None


def loop_for(backend: str):
    """What ``fast.integrate_scalar`` takes as ``loop_for``: ``(method, n, normcontrol,
    explicit, kernel) -> (integrate, extra)`` or None for the Python loop."""
    def choose(method, n, normcontrol, explicit, kernel):
        if backend == "python":
            return None
        if backend == "auto":
            if not (numba_imported() and kernel is not None and _why_not(kernel, n) is None
                    and compiled_ready(method, n, normcontrol, explicit, kernel[0],
                                       signal_of(kernel))):
                return None
        else:
            _require_numba()
            why = _why_not(kernel, n)
            if why is not None:
                raise refuse(why)
        signal = signal_of(kernel)
        if backend != "auto":
            _say_compiling(method, n, normcontrol, explicit, kernel[0], signal)
        jit = compiled_loop(method, n, normcontrol, explicit, kernel[0], signal)
        # (a time-varying input: the loop's __u is the signal's parameters, one array)
        u = tuple(map(float, kernel[2])) if signal is None else signal.params
        return make_driver(jit), {"__c": tuple(map(float, kernel[1])), "__u": u}

    return choose


def refuse_function(solver: str) -> None:
    """``backend="numba"`` for ``ode45``/``ode23`` of a Python function: one line why not."""
    _require_numba()
    raise refuse(_("{solver} of a Python function runs the Python loop (the compiled loop "
                   "runs a model's kernel: dynalab.simulate(model, ..., backend='numba'))")
                 .format(solver=solver))


def check_numba_run(kernel, n, fits: bool, solver_fits: bool = True) -> None:
    """Raise the one-line reason why ``backend="numba"`` cannot take a run (before it runs):
    numba missing, not ode45/ode23 (``solver_fits``), options or a size the scalar loop
    does not take (``fits``), no kernel, an input that is Python code, a kernel it cannot
    compile."""
    _require_numba()
    if not solver_fits:
        raise refuse(_("the compiled loop runs ode45 and ode23"))
    if not fits:
        raise refuse(_("the compiled loop takes at most {n} states and no Events, OutputFcn, "
                       "Mass or NonNegative, with loop='auto' or 'scalar'")
                     .format(n=fast.MAX_FAST_STATES))
    why = _why_not(kernel, n)
    if why is not None:
        raise refuse(why)

