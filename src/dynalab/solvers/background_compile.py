"""A sweep's compiled function made by a process of its own while the sweep runs.

``sweep(..., backend="auto")`` never waits for a compile (issue 19). A sweep that will run
long in the vectorised loop (:data:`BACKGROUND_SECONDS` or more: estimated from its first
chunk, or measured after an unchunked run) starts one child process,
``python -m dynalab.solvers.background_compile``, which compiles the compiled sweep's
function (and its ``prange`` one, for a sweep that keeps only the ends) into the verified
disk cache (:mod:`.compiled_cache`) and exits. The child:

* runs on a core of its own, not in the sweep's thread (numba's compiler is Python code:
  a thread would hold the lock the vectorised loop needs), at a lower priority (``nice``
  10: on a busy machine the sweep keeps its core);
* is detached (its own session, no terminal output): it finishes, and the cache is
  written, even if the sweep's process ends first;
* receives only what this process made, pickled through its stdin: the model (built-in,
  Lagrangian and model-file models pickle as the call that made them), the solver's name,
  the options and whether the times are explicit; nothing is read from a file.

``DYNALAB_NO_BACKGROUND_COMPILE=1`` turns it off. At most one child per configuration
per process. Two processes sweeping at once may each start one: the second child waits
for the first's compile (:func:`.compiled_cache.compile_lock`), then loads its files
from the cache instead of compiling and writing them again.

Once the child has exited with success, the sweep's later chunks (and later sweeps of
this process) take the compiled function from the disk cache: numba is imported then,
in the sweep's process, and what is loaded is checked against its tags as always.
"""

from __future__ import annotations

import os
import pickle
import subprocess
import sys

__all__ = ["BACKGROUND_SECONDS", "start", "finished", "started", "children", "forget"]

#: An "auto" sweep expected to run at least this long (s) in the vectorised loop has its
#: compiled function made in the background (a compile takes 5-20 s here, under
#: emulation minutes).
BACKGROUND_SECONDS = 20.0

_CHILDREN: dict = {}  # the sweep's configuration key -> its child process


def started(key) -> bool:
    """Whether this process started a child for ``key`` (finished or not)."""
    return key in _CHILDREN


def finished(key) -> bool:
    """Whether this process's child for ``key`` has exited with success."""
    child = _CHILDREN.get(key)
    return child is not None and child.poll() == 0


def children() -> list:
    """The child processes this process started (``subprocess.Popen``)."""
    return list(_CHILDREN.values())


def forget() -> dict:
    """Forget the children started (as a new process would start); returns them."""
    children = dict(_CHILDREN)
    _CHILDREN.clear()
    return children


def start(key, model, solver: str, opts, explicit: bool, ends_only: bool,
          signal=None) -> bool:
    """The child for ``key`` started (once per process); False if it could not start.
    ``signal``: the time-varying input the sweep's variants share (None: constant)."""
    if key in _CHILDREN:
        return True
    if os.environ.get("DYNALAB_NO_BACKGROUND_COMPILE", "").strip() not in ("", "0"):
        return False
    try:
        payload = pickle.dumps((model, solver, opts, bool(explicit), bool(ends_only),
                                signal))
    except (pickle.PicklingError, TypeError, AttributeError):
        return False  # (a model class that cannot travel: no background compile)
    # (the child imports this dynalab, wherever it was imported from)
    here = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    path = os.pathsep.join(p for p in (here, os.environ.get("PYTHONPATH", "")) if p)
    try:
        child = subprocess.Popen(
            [sys.executable, "-m", __name__], stdin=subprocess.PIPE,
            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True,
            env=dict(os.environ, PYTHONWARNINGS="ignore", PYTHONPATH=path))
        child.stdin.write(payload)
        child.stdin.close()
    except OSError:
        return False
    _CHILDREN[key] = child
    return True


def compile_sweep(model, solver: str, opts, explicit: bool, ends_only: bool,
                  signal=None) -> None:
    """The compiled sweep's functions of this configuration compiled (or loaded) and run
    once on one variant (numba compiles for the argument types of a first call);
    ``signal``: a time-varying input the variants share (None: constant inputs)."""
    import numpy as np

    from ..compiled_batch import compiled_signal, sweep_block, variant_constants
    from ..signals import as_input
    from . import compiled_cache
    from .compiled_sweep import parallel_supported, run_sweep, sweep_entry
    from .loop_choice import LOOP_METHODS, choose_loop
    from .step_control import run_settings

    method = LOOP_METHODS[solver]
    compiled_u = None
    if signal is not None:
        compiled_u = compiled_signal(choose_loop(model, solver, opts,
                                                 as_input(signal, model.n_inputs),
                                                 backend="numba"))
    block = sweep_block(model, method, opts, explicit, compiled_u)
    tspan = np.array([0.0, 5e-4, 1e-3]) if explicit else np.array([0.0, 1e-3])
    settings = run_settings(method, opts, tspan, model.n_states)
    times = tspan if explicit else np.array([settings.t0])
    x0 = np.asarray(model.default_x0, dtype=float)[None, :]
    u = compiled_u.params if compiled_u is not None else np.zeros((1, model.n_inputs))
    h_given = 0.0 if opts.InitialStep is None else float(opts.InitialStep)
    # (one compile of an entry at a time: a second process waits, then loads it)
    with compiled_cache.compile_lock(sweep_entry(block)), np.errstate(all="ignore"):
        for parallel in (False, True) if ends_only and parallel_supported() else (False,):
            run_sweep(block, x0, variant_constants(model, {}, 1), u, settings, times, h_given,
                      keep_steps=False, parallel=parallel)


def _main() -> int:
    try:
        os.nice(10)
    except (AttributeError, OSError):  # (not on this system: the default priority)
        pass
    model, solver, opts, explicit, ends_only, signal = pickle.loads(sys.stdin.buffer.read())
    compile_sweep(model, solver, opts, explicit, ends_only, signal)
    return 0


if __name__ == "__main__":
    sys.exit(_main())
