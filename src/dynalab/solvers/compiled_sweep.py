"""The compiled sweep: a block of variants run one after the other inside compiled code.

One ``numba.njit`` function per configuration (method, states, NormControl, explicit
times, kernel, and the kernel's numbers of constants and inputs) runs, per variant: its
first slope, Octave's initial step, the compiled scalar loop of :mod:`.compiled` (the
same dispatcher ``simulate(..., backend="numba")`` runs: one Dormand-Prince text for
every loop), and stores the variant's rows into its part of one output array (or, with
``keep_steps=False``, only its end state), its counts, end time and stop code.

The first slope and the initial step's probe are the kernel's lines as the compiled loop
pastes them into its stages (:class:`~.numba_kernel.NumbaInliner`); the initial step is
:func:`.step_control.initial_step_scalar`'s operations in its order, written out by
:func:`initial_step_source` (``(0.01 / dmax) ** exponent`` through libm's ``pow``). One
difference: where the Python probe raises (1/0, overflow, a math domain error) its
estimate is inf; compiled code sees IEEE values, so a probe slope that is not finite is
taken as that inf (a probe that is not finite without raising in Python would differ;
no built-in model has one).

Kept on disk as the loop is (:mod:`.compiled_cache`: the module
``<cache>/numba/nbs_<hash>.py``, numba's files beside it, every file checked against its
keyed tag before numba reads it; the entry's name covers the loop's entry and the
sweep's source); in memory only where the cache cannot be used.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

import threading

from . import code_cache, compiled, compiled_cache
from .loop_dialect import CHECK
from .numba_kernel import NumbaInliner, module_globals
from .step_control import step_law
from .store import stored_stages

__all__ = ["SweepBlock", "sweep_key", "sweep_ready", "sweep_cached", "sweep_entry",
           "sweep_function", "sweep_source",
           "initial_step_source", "run_sweep", "clear_sweeps", "restore_sweeps",
           "BLOCK_CALL", "BlockRun", "threads", "parallel_pays", "parallel_supported",
           "PARALLEL_PER_THREAD", "serial_in_memory", "sweeps_in_memory", "after_serial_call",
           "shared_arguments"]

#: Variants per call of the compiled function when the progress is shown (updated between
#: calls; else one call for all).
BLOCK_CALL = 1024
#: Rows the loop's own step buffer starts with when only the ends are kept (it doubles).
END_ROWS = 16
#: The prange sweep runs from 2 x threads x this many variants (design, "the sweep").
PARALLEL_PER_THREAD = 64

_SWEEPS: dict = {}
_ENTRIES: dict = {}       # sweep_key -> the disk cache's entry name (hashing: once)
_LOCK = threading.RLock()  # (sweeps in threads of the user's share _SWEEPS)


@dataclass(frozen=True)
class SweepBlock:
    """A configuration of the compiled sweep (what one compiled function serves).
    ``signal``: a time-varying input shared by the variants
    (:class:`~.compiled_signals.CompiledInput`; its parameters are the sweep's ``U``), or
    None for constant inputs (one row of ``U`` per variant)."""

    method: object
    n: int
    normcontrol: bool
    explicit: bool
    kernel: object
    n_constants: int
    n_inputs: int
    signal: object = field(default=None, compare=False)

    @property
    def signal_key(self) -> str:
        return "" if self.signal is None else self.signal.key


def sweep_key(block: SweepBlock) -> tuple:
    return (block.method.name, block.n, bool(block.normcontrol), bool(block.explicit),
            block.kernel, block.n_constants, block.n_inputs, block.signal_key)


def sweep_ready(block: SweepBlock, parallel: bool = False) -> bool:
    """Whether this configuration's (serial or ``prange``) function runs without a
    compile: compiled in memory, or in the verified disk cache (:func:`sweep_cached`).
    What "auto" asks (only once numba is imported)."""
    entry = _SWEEPS.get(sweep_key(block))
    if entry is not None and parallel in entry["ran"]:
        return True
    return sweep_cached(block, parallel)


def serial_in_memory(key: tuple):
    """The serial block function of the configuration ``key`` (:func:`sweep_key`) if it is
    in memory now, else None (a dict lookup: what a repeated ``simulate`` asks per call)."""
    entry = _SWEEPS.get(key)
    return None if entry is None else entry.get(False)


def sweeps_in_memory() -> int:
    """How many configurations are in memory (changes when one is made or forgotten)."""
    return len(_SWEEPS)


def after_serial_call(block: SweepBlock) -> None:
    """After a call of the serial function made outside :func:`run_sweep`: tag what numba
    saved, once (the function's files and the loop's, compiled as its callee)."""
    entry = _SWEEPS[sweep_key(block)]
    if False not in entry["ran"]:
        entry["ran"].add(False)
        compiled_cache.after_first_call(entry[False])
        compiled_cache.after_first_call(entry["namespace"]["integrate"])


def clear_sweeps() -> dict:
    """Forget the compiled sweeps (as a new process would start); returns them."""
    forgotten = dict(_SWEEPS)
    _SWEEPS.clear()
    return forgotten


def restore_sweeps(sweeps: dict) -> None:
    """Keep again what :func:`clear_sweeps` returned."""
    _SWEEPS.update(sweeps)


def _names(prefix: str, n: int) -> str:
    return ", ".join(f"{prefix}{i}" for i in range(n))


def _tuple(names: str, n: int) -> str:
    return "(" + names + ("," if n else "") + ")"


def _unpack(prefix: str, n: int, value: str) -> str:
    return _names(prefix, n) + (", = " if n == 1 else " = ") + value


def _norm_lines(prefix: str, n: int, normcontrol: bool, out: str) -> list:
    """:func:`.step_control.norm_vv_scalar` of the components ``<prefix>0..`` into ``out``
    (the same operations in the same order; ``at<m>`` the tolerances)."""
    if normcontrol:
        squares = " + ".join(f"{prefix}{m} * {prefix}{m}" for m in range(n))
        lines = [f"nv = sqrt({squares})", "amax = at0"]
        lines += [f"if at{m} > amax: amax = at{m}" for m in range(1, n)]
        return lines + ["sc = rtol * nv", f"{out} = nv / (sc if sc > amax else amax)"]
    lines = ["worst = 0.0"]
    for m in range(n):
        lines += [f"av = abs({prefix}{m}); sc = rtol * av",
                  f"q = av / (sc if sc > at{m} else at{m})",
                  "if q > worst or q != q: worst = q"]
    return lines + [f"{out} = worst"]


def initial_step_source(n: int, normcontrol: bool, order: int) -> list:
    """``initial(t0, x, f0, rtol, atol, __c, __u)``: Octave's automatic first step,
    :func:`.step_control.initial_step_scalar` written out for ``n`` states (``slope`` is
    the kernel's function)."""
    exponent = step_law(order)[0]
    body = [_unpack("x", n, "x"), _unpack("f", n, "f0"), _unpack("at", n, "atol")]
    body += _norm_lines("x", n, normcontrol, "d0") + _norm_lines("f", n, normcontrol, "d1")
    body.append("h0 = 1e-06 if (d0 < 1e-05 or d1 < 1e-05) else 0.01 * (d0 / d1)")
    probe = ", ".join(f"x{m} + h0 * f{m}" for m in range(n))
    body.append(_unpack("p", n, f"slope(t0 + h0, {_tuple(probe, n)}, __c, __u)"))
    body.append("if " + " or ".join(f"p{m} - p{m} != 0.0" for m in range(n)) + ":")
    body.append("    d2 = np.inf  # (the Python probe raised: its estimate is inf)")
    body.append("else:")
    body += ["    " + line for line in [f"g{m} = p{m} - f{m}" for m in range(n)]
             + _norm_lines("g", n, normcontrol, "dg") + ["d2 = (1.0 / h0) * dg"]]
    body += ["dmax = d1 if d1 > d2 else d2",
             "if dmax <= 1e-15:",
             "    h1 = h0 * 0.001",
             "    if not h1 > 1e-06: h1 = 1e-06",
             "else:",
             f"    h1 = __libm_pow(0.01 / dmax, {exponent!r})",
             "big = 100.0 * h0",
             "return h1 if h1 < big else big"]
    return (["def initial(t0, x, f0, rtol, atol, __c, __u):"]
            + ["    " + line for line in body])


def _slope_source(inliner, n: int, varying: bool) -> list:
    """``slope(t, x, __c, __u)``: the kernel's lines (as the loop's stages paste them;
    ``varying``: with the signal's lines, ``__u`` its parameters)."""
    lines = [_unpack("x", n, "x")] + inliner.setup_lines(varying)
    lines += inliner.stage_lines("t", [f"x{m}" for m in range(n)],
                                 [f"o{m}" for m in range(n)], varying)
    lines.append("return " + _tuple(_names("o", n), n))
    return ["def slope(t, x, __c, __u):"] + ["    " + line for line in lines]


#: The arguments every variant's run takes (the block functions hand them on).
_SHARED = ("X, C, U, t0, tf, h_given, direction, rtol, atol, maxstep, times, max_attempts,"
           " max_accepted, rows")


def _variant_source(block: SweepBlock, width: int) -> list:
    """``one(i, ..., stats, ends)``: variant ``i``'s run; its counts and end into ``stats``
    and ``ends``, its rows returned (the loop's buffer and how many rows it holds)."""
    n, nc, nu = block.n, block.n_constants, block.n_inputs
    row = lambda name, k: _tuple(", ".join(f"{name}[i, {j}]" for j in range(k)), k)  # noqa: E731
    inputs = "U" if block.signal is not None else row("U", nu)  # (a signal's parameters)
    body = [
        f"x = {row('X', n)}; __c = {row('C', nc)}; __u = {inputs}",
        "f0 = slope(t0, x, __c, __u)",
        "if " + " or ".join(f"f0[{m}] - f0[{m}] != 0.0" for m in range(n)) + ":",
        f"    stats[i, 2] = -1; return np.empty((0, {width})), 0",
        "h = h_given if h_given > 0.0 else initial(t0, x, f0, rtol, atol, __c, __u)",
        "ah = abs(h)",
        "dt = direction * (maxstep if maxstep < ah else ah)",
        "(steps, m, att, acc, stop, t_end, dt, comp, rejected, next_out, h_seen, x_end,",
        " k_last) = integrate(t0, tf, x, f0, dt, direction, rtol, atol, maxstep, times,",
        "                     __c, __u, 0.0, 0, 1, max_attempts, max_accepted,",
        "                     max_attempts, rows)",
        f"if stop == {CHECK}: stop = 0  # (tf reached at the MaxSteps-th attempt)",
        "stats[i, 0] = att; stats[i, 1] = acc; stats[i, 2] = stop",
        "ends[i, 0] = t_end",
        f"for j in range({n}):",
        "    ends[i, 1 + j] = x_end[j]",
        f"    ends[i, {1 + n} + j] = k_last[j]",
        "return steps, m"]
    return ([f"def one(i, {_SHARED}, stats, ends):"] + ["    " + line for line in body])


def _block_source(block: SweepBlock, width: int) -> list:
    """``run_block(...)``: the variants of ``X`` one after the other, their rows into one
    array; ``run_parallel(...)``: the same runs over ``prange`` (only their ends)."""
    setup = ["k = X.shape[0]",
             "stats = np.zeros((k, 3), dtype=np.int64)  # attempts, accepted, stop",
             f"ends = np.empty((k, {2 * block.n + 1}))  # t_end, x_end, k_last"]
    serial = setup + [
        "offsets = np.zeros(k + 1, dtype=np.int64)",
        f"out = np.empty((cap if keep else 0, {width})); used = 0",
        "for i in range(k):",
        f"    steps, m = one(i, {_SHARED}, stats, ends)",
        "    if keep:",
        "        if used + m > out.shape[0]:",
        "            bigger = np.empty((max(2 * out.shape[0], used + m), out.shape[1]))",
        "            bigger[:used] = out[:used]; out = bigger",
        "        out[used:used + m] = steps[:m]",
        "        used += m",
        "    offsets[i + 1] = used",
        "return stats, ends, offsets, out[:used]"]
    parallel = setup + ["for i in prange(k):",
                        f"    one(i, {_SHARED}, stats, ends)",
                        "return stats, ends"]
    return ([f"def run_block({_SHARED}, keep, cap):"] + ["    " + line for line in serial]
            + ["", f"def run_parallel({_SHARED}):"] + ["    " + line for line in parallel])


def sweep_source(block: SweepBlock) -> str:
    """The compiled sweep's source: the kernel's slope, the initial step, the block loop
    (the loop itself is :func:`.compiled.compiled_loop`'s, a global ``integrate``)."""
    inliner = NumbaInliner(block.kernel, block.n, block.signal)
    width = 1 + block.n + len(stored_stages(block.method)) * block.n
    lines = (_slope_source(inliner, block.n, block.signal is not None) + [""]
             + initial_step_source(block.n, block.normcontrol, block.method.pair.order)
             + [""] + _variant_source(block, width) + [""] + _block_source(block, width))
    return "\n".join(lines) + "\n"


def sweep_entry(block: SweepBlock) -> str:
    """The disk cache's entry of this configuration's functions (``nbs_<hash>``: the
    loop's own entry, which names numba's version and the generator, and the sweep's
    source; imports numba)."""
    key = sweep_key(block)
    if key not in _ENTRIES:
        loop = compiled_cache.entry_for(block.method, block.n, block.normcontrol,
                                        block.explicit, block.kernel, block.signal_key)
        _ENTRIES[key] = "nbs_" + code_cache.digest([loop.encode(),
                                                    sweep_source(block).encode()])
    return _ENTRIES[key]


def sweep_cached(block: SweepBlock, parallel: bool = False) -> bool:
    """Whether this configuration's (serial or ``prange``) function is in the verified
    disk cache (reads the cache's files; imports numba)."""
    try:
        return compiled_cache.verified(sweep_entry(block),
                                       "run_parallel" if parallel else "run_block")
    except (OSError, ValueError, ImportError, AttributeError):
        return False


def _namespace(block: SweepBlock) -> dict:
    import numba

    namespace = module_globals()
    namespace["prange"] = numba.prange
    namespace["integrate"] = compiled.compiled_loop(block.method, block.n, block.normcontrol,
                                                    block.explicit, block.kernel, block.signal)
    return namespace


def _from_disk(block: SweepBlock):
    """The functions from the disk cache's module (checked; numba compiles and saves them
    at their first call if they are not there): a dict, or None (cache not usable)."""
    try:
        module = compiled_cache.load_module(sweep_entry(block), sweep_source(block),
                                            _namespace(block), "the compiled sweep")
        if module is None:
            return None
        for name in ("slope", "initial", "one"):
            jit = compiled_cache.cached_jit(module, name)
            if jit is None:
                return None
            setattr(module, name, jit)
        serial = compiled_cache.cached_jit(module, "run_block")
    except (OSError, ValueError, ImportError, AttributeError):
        return None
    if serial is None:
        return None
    return {"module": module, "namespace": module.__dict__, False: serial}


def _in_memory(block: SweepBlock) -> dict:
    import numba

    namespace = _namespace(block)
    exec(compile(sweep_source(block),
                 f"<dynalab numba sweep {block.method.name} n={block.n}>", "exec"), namespace)
    for name in ("slope", "initial", "one"):
        namespace[name] = numba.njit(namespace[name], error_model="numpy", cache=False)
    return {"module": None, "namespace": namespace,
            False: numba.njit(namespace["run_block"], error_model="numpy", cache=False)}


def sweep_function(block: SweepBlock, parallel: bool = False):
    """The ``numba.njit`` block function of this configuration (``parallel``: the
    ``prange`` one, ends only), made once per process: from the verified disk cache
    (:mod:`.compiled_cache`; compiled and saved there at its first call if it is not
    there), in memory where the cache cannot be used. Thread-safe (sweeps in threads of
    the user's; the background compile is a process of its own)."""
    key = sweep_key(block)
    with _LOCK:
        entry = _SWEEPS.get(key)
        if entry is None:
            entry = _from_disk(block) or _in_memory(block)
            entry["ran"] = set()
            _SWEEPS[key] = entry
        if parallel not in entry:
            jit = None
            if entry["module"] is not None:
                jit = compiled_cache.cached_jit(entry["module"], "run_parallel",
                                                parallel=True)
            if jit is None:
                import numba

                jit = numba.njit(entry["namespace"]["run_parallel"], error_model="numpy",
                                 cache=False, parallel=True)
            entry[parallel] = jit
        return entry[parallel]


def threads() -> int:
    """The threads a ``prange`` sweep would use here (numba's, at most the usable cores)."""
    import os

    import numba

    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    return max(1, min(numba.get_num_threads(), cores or 1))


def parallel_supported() -> bool:
    """Whether this numba runs the ``prange`` function here: not numba older than 0.57 on
    aarch64. Debian 12's python3-numba 0.56.4 (the Raspberry Pi OS path) crashes in the
    ``prange`` sweep on aarch64 (a segmentation fault at its first call, in a fresh process:
    measured in the arm64 stand-in, 2026-12-17); PyPI's 0.68 runs it there. Where it is not
    supported, the sweep runs the serial compiled function: the same numbers."""
    import platform

    import numba

    if platform.machine().lower() not in ("aarch64", "arm64"):
        return True
    major, minor = (int(part) for part in numba.__version__.split(".")[:2])
    return (major, minor) >= (0, 57)


def parallel_pays(size: int, keep_steps: bool) -> bool:
    """Whether the ``prange`` function runs a sweep of ``size`` variants: only their ends
    kept, more than one thread, and at least :data:`PARALLEL_PER_THREAD` x 2 variants per
    thread (the design's rule), where this numba runs it (:func:`parallel_supported`)."""
    if keep_steps or not parallel_supported():
        return False
    count = threads()
    return count > 1 and size >= 2 * count * PARALLEL_PER_THREAD


@dataclass
class BlockRun:
    """What the compiled sweep leaves: per variant ``attempts``, ``accepted``, ``stop``
    (an index into ``STOP_CODES``; -1: its first slope is not finite), ``final_t``,
    ``x_final``, ``k_final`` (the first stage after its last step); its rows
    ``rows[offsets[i]:offsets[i + 1]]`` (the loop's packed rows: ``store.unpack_steps``),
    empty when no steps were kept."""

    attempts: np.ndarray
    accepted: np.ndarray
    stop: np.ndarray
    final_t: np.ndarray
    x_final: np.ndarray
    k_final: np.ndarray
    offsets: np.ndarray
    rows: np.ndarray


def shared_arguments(block: SweepBlock, settings, times, h_given, keep_steps=True,
                     max_attempts=None) -> tuple:
    """The arguments every variant of a block function's call shares, after ``X, C, U``
    and before ``keep, cap`` (``max_attempts``: a lower cap than the options' MaxSteps)."""
    atol = np.broadcast_to(np.asarray(settings.atol, dtype=float), (block.n,))
    attempts = int(settings.max_attempts)
    if max_attempts is not None:
        attempts = min(attempts, int(max_attempts))
    return (float(settings.t0), float(settings.tf), float(h_given),
            float(settings.direction), float(settings.rtol),
            tuple(float(a) for a in atol), float(settings.maxstep),
            np.asarray(times, dtype=float), attempts,
            int(settings.max_accepted), compiled.FIRST_ROWS if keep_steps else END_ROWS)


def run_sweep(block: SweepBlock, X0, C, U, settings, times, h_given, keep_steps=True,
              bar=None, parallel=None) -> BlockRun:
    """All the variants (``X0`` (k, n), ``C`` (k, nc), ``U`` (k, nu), or a signal's
    parameters (``block.signal``)) through the compiled
    function (:data:`BLOCK_CALL` per call when ``bar`` shows the progress); ``settings``:
    :class:`.step_control.RunSettings`; ``h_given``: the option InitialStep (0.0: Octave's
    automatic step); ``parallel``: the ``prange`` function (only with ``keep_steps=False``;
    None: where :func:`parallel_pays`)."""
    if parallel is None:
        parallel = parallel_pays(len(X0), keep_steps)
    parallel = bool(parallel and not keep_steps)
    jit = sweep_function(block, parallel)
    n, size = block.n, len(X0)
    shared = shared_arguments(block, settings, times, h_given, keep_steps)
    entry = _SWEEPS[sweep_key(block)]
    parts = []
    # (one call unless a progress bar is shown: no copy of the rows to join the parts)
    per_call = BLOCK_CALL if bar is not None and bar.enabled else size
    for lo in range(0, size, per_call):
        hi = min(lo + per_call, size)
        arrays = [np.ascontiguousarray(a[lo:hi], dtype=float) for a in (X0, C)]
        # (a signal's parameters are every variant's)
        arrays.append(np.ascontiguousarray(U if block.signal is not None else U[lo:hi],
                                           dtype=float))
        if parallel:
            stats, ends = jit(*arrays, *shared)
            parts.append((stats, ends, np.zeros(hi - lo + 1, dtype=np.int64),
                          np.empty((0, 0))))
        else:
            parts.append(jit(*arrays, *shared, bool(keep_steps),
                             64 * (hi - lo) if keep_steps else 0))
        if bar is not None:
            bar.update(hi)
    entry["ran"].add(parallel)
    # tag what numba saved (once): this function's files, and the loop's, compiled as
    # its callee
    compiled_cache.after_first_call(jit)
    compiled_cache.after_first_call(entry["namespace"]["integrate"])
    stats = np.concatenate([p[0] for p in parts])
    ends = np.concatenate([p[1] for p in parts])
    offsets, start = [np.zeros(1, dtype=np.int64)], 0
    for p in parts:
        offsets.append(p[2][1:] + start)
        start += len(p[3])
    rows = np.concatenate([p[3] for p in parts]) if len(parts) > 1 else parts[0][3]
    return BlockRun(stats[:, 0], stats[:, 1], stats[:, 2], ends[:, 0], ends[:, 1:1 + n],
                    ends[:, 1 + n:], np.concatenate(offsets), rows)
