"""A fast path for small systems: the adaptive loop as generated straight-line Python.

For a system of ``n`` equations whose right-hand side is given in *scalar form*
(``f(t, x) -> list of floats`` with ``x`` a list of floats, see
``Model.scalar_rhs``), NumPy's per-call overhead dominates the cost of a step:
a Dormand–Prince step on 8 states is some 50 NumPy calls on tiny arrays. Here
the whole loop of :mod:`dynalab.solvers.adaptive` is generated once per
``(method, n)`` as plain Python with every stage combination written out
component by component, compiled, and cached. It follows the same rules as the
NumPy driver, step for step (initial step, Kahan time update, error norm,
step-size law, stats), so results agree to round-off and the step sequence is
Octave's; the output rows, interpolant and dense output are built by the same
code as the NumPy path.

Supported: RelTol, AbsTol (scalar or vector), NormControl, InitialStep,
MaxStep, Refine and explicit output times. Events, OutputFcn, Mass and
NonNegative use the NumPy path (:func:`scalar_loop_fits` says which).
"""

from __future__ import annotations

import math
import struct
import warnings

import numpy as np

from ..i18n import _, ngettext
from .._validation import check_options, check_tspan, check_y0, is_failed_evaluation
from ..result import OdeResult
from . import step_control
from .dense import PiecewiseInterpolant
from .loop_dialect import PYTHON, Dialect
from .monitor import RunMonitor, boundary_of
from .step_control import (AdaptiveMethod, SolverWarning, initial_step_scalar, run_settings,
                           step_law, step_stats, stop_message)
from .store import assemble_output, stored_stages, unpack_steps
from .tableaus import DP5_MIDPOINT_WEIGHTS

__all__ = ["scalar_loop_fits", "integrate_scalar", "integrator_source", "compiled_loop",
           "clear_cache", "kernel_function", "MAX_FAST_STATES", "SCALAR_LOOP_REFUSED",
           "scalar_loop_refused"]

#: Above this many equations the NumPy path is as fast (and the generated code long).
MAX_FAST_STATES = 24
#: Why loop="scalar" is refused (ode45, ode23, simulate): what the loop does not take (in
#: English; the message raised is :func:`scalar_loop_refused`, in the user's language).
SCALAR_LOOP_REFUSED = (f"loop='scalar' takes at most {MAX_FAST_STATES} states and no Events, "
                       "OutputFcn, Mass or NonNegative: use loop='auto' or 'numpy'")


def scalar_loop_refused() -> str:
    """:data:`SCALAR_LOOP_REFUSED` in the current language (for the ValueError raised)."""
    return _("loop='scalar' takes at most {n} states and no Events, OutputFcn, Mass or "
             "NonNegative: use loop='auto' or 'numpy'").format(n=MAX_FAST_STATES)

#: Version of the code generator: raise it whenever the generated loop changes in a way
#: the cache key would not see (the key already holds this module's and inline.py's text,
#: the tableaus and the step-law constants).
GENERATOR_VERSION = 2


#: eps(x) for a Python float: what np.spacing gives, without NumPy's call overhead.
_spacing = math.ulp


def scalar_loop_fits(options, n: int) -> bool:
    """True if a run with these options on ``n`` states can take the scalar loop."""
    if n > MAX_FAST_STATES:
        return False
    if options is None:
        return True
    values = dict(options.items())  # (the options set)
    return not any(name in values for name in ("Events", "OutputFcn", "Mass", "NonNegative"))


def _r(value: float) -> str:
    return repr(float(value))


def _names(prefix: str, n: int) -> str:
    """``x0, x1, ...``: the names of a vector's components in the generated loop."""
    return ", ".join(f"{prefix}{i}" for i in range(n))


def _unpack(prefix: str, n: int, value: str) -> str:
    """``x0, x1 = x``: one vector into its component names (``x0, = x`` for one)."""
    return _names(prefix, n) + (f", = {value}" if n == 1 else f" = {value}")


def integrator_source(method: AdaptiveMethod, n: int, normcontrol: bool, explicit: bool,
                      inliner=None, time_varying_u: bool = False, dialect: Dialect = PYTHON) -> str:
    """Python source of the adaptive loop for ``method`` on ``n`` states.

    ``explicit``: output at given times (``times``, direction-aware), which only
    changes ``t_last``, the last output time used by the step-collapse test.
    ``inliner``: a :class:`~dynalab.solvers.inline.KernelInliner` whose kernel body
    is pasted into each stage instead of calling ``f``.
    ``dialect``: :data:`~dynalab.solvers.loop_dialect.PYTHON` (this module's loop) or
    ``NUMBA`` (the compiled loop of :mod:`dynalab.solvers.compiled`): the lines that differ.
    """
    def call(t_expr, inputs, outputs):
        """A stage: ``f`` called, or the kernel's body pasted in."""
        if inliner is None:
            lhs = ", ".join(outputs) + ("," if n == 1 else "")
            return [f"{lhs} = f({t_expr}, [{', '.join(inputs)}])"]
        return inliner.stage_lines(t_expr, inputs, outputs, time_varying_u)

    out = _prologue_source(method, n, normcontrol, inliner, time_varying_u, dialect)
    out.append("    while direction * t_old < direction * tf:")
    out.append("        y_ = dt - comp; t_new = t_old + y_; comp = (t_new - t_old) - y_")
    out += _coefficients_source(method.pair)
    out += dialect.guarded(_stages_source(method.pair, n, call) + _error_source(n, normcontrol))
    out.append("        attempts += 1")
    out += _decision_source(method, n, normcontrol, explicit, dialect)
    out += _step_size_source(n, dialect)
    return "\n".join(out) + "\n"


def _prologue_source(method, n, normcontrol, inliner, time_varying_u, dialect) -> list:
    """The loop's signature and what it sets up before the first attempt."""
    # comp, rejected, next_out: to resume a run (dynalab.sweep hands over its last variants).
    # max_attempts, max_accepted: the work limits (step_control.work_limits), counted per call.
    out = [dialect.signature(),
           "    " + _unpack("x", n, "x"), "    " + _unpack("k0_", n, "k0"),
           "    " + _unpack("at", n, "atol")]
    if not normcontrol:
        out.append("    " + _names("ax", n) + " = " + ", ".join(f"abs(x{i})" for i in range(n)))
    out.append("    t_old = t0; t_last = times[next_out - 1]; n_times = len(times)")
    if normcontrol:
        out.append("    atmax = max(atol)")
    out.append("    " + dialect.counters())
    # Each accepted step is packed to bytes at once: list.append of a struct is some
    # 5x cheaper than array.extend of a tuple, which converts the floats one by one.
    width = 1 + n + len(stored_stages(method)) * n
    out.append("    " + dialect.steps_setup(width))
    # (the step law's constants are read from step_control at generation time: the cache
    # key holds their values, so a changed constant makes a new loop)
    exponent, fac = step_law(method.pair.order)
    out.append(f"    exponent = {_r(exponent)}; fac = {_r(fac)}")
    if inliner is not None:
        out += ["    " + line for line in inliner.setup_lines(time_varying_u)]
    return out


def _coefficients_source(pair) -> list:
    """Pre-multiplied coefficients, as Octave: A = dt*a, B = dt*b, B* = dt*b*."""
    s, a, b, bh = pair.stages, pair.a, pair.b, pair.b_hat
    out = [f"        A{i}{j} = dt * {_r(a[i, j])}"
           for i in range(1, s) for j in range(i) if a[i, j] != 0]
    for j in range(s):
        if b[j] != 0:
            out.append(f"        B{j} = dt * {_r(b[j])}")
        if bh[j] != 0:
            out.append(f"        E{j} = dt * {_r(bh[j])}")
    return out


def _stages_source(pair, n, call) -> list:
    """The stages, the solution ``n<m>`` and the error estimate ``e<m>`` (unindented)."""
    s, a, b, bh, c = pair.stages, pair.a, pair.b, pair.b_hat, pair.c
    out = []
    for i in range(1, s - 1):
        args = []
        for m in range(n):
            terms = [f"k{j}_{m}*A{i}{j}" for j in range(i) if a[i, j] != 0]
            args.append(f"x{m} + ({' + '.join(terms)})" if terms else f"x{m}")
        out += call(f"t_old + dt * {_r(c[i])}", args, [f"k{i}_{m}" for m in range(n)])
    for m in range(n):
        terms = [f"k{j}_{m}*B{j}" for j in range(s - 1) if b[j] != 0]
        out.append(f"n{m} = x{m} + ({' + '.join(terms)})")
    out += call("t_new", [f"n{m}" for m in range(n)], [f"k{s - 1}_{m}" for m in range(n)])
    for m in range(n):
        terms = [f"k{j}_{m}*E{j}" for j in range(s) if bh[j] != 0]
        out.append(f"e{m} = x{m} + ({' + '.join(terms)})")
    return out


def _error_source(n, normcontrol) -> list:
    """Octave's error norm of the attempt, ``err`` (unindented)."""
    comps = range(n)
    if normcontrol:
        out = [f"d{m} = n{m} - e{m}" for m in comps]
        out.append("dn = sqrt(" + " + ".join(f"d{m}*d{m}" for m in comps) + ")")
        out.append("nn = sqrt(" + " + ".join(f"n{m}*n{m}" for m in comps) + ")")
        out.append("no = sqrt(" + " + ".join(f"x{m}*x{m}" for m in comps) + ")")
        out.append("sc = rtol * (nn if nn > no else no)")
        out.append("err = dn / (sc if sc > atmax else atmax)")
        out.append("if err != err or " + " or ".join(f"n{m} - n{m} != 0.0" for m in comps)
                   + ": err = __nan")
        return out
    out = ["err = 0.0"]
    for m in comps:
        out.append(f"an{m} = abs(n{m}); sc = rtol * (an{m} if an{m} > ax{m} else ax{m})")
        out.append(f"q = abs(n{m} - e{m}) / (sc if sc > at{m} else at{m})")
        # NaN wins (as NumPy's max): a non-finite solution is never accepted.
        out.append("if q > err or q != q: err = q")
    return out


def _decision_source(method, n, normcontrol, explicit, dialect) -> list:
    """Accept (store the step, move on) or reject the attempt."""
    comps = range(n)
    last = method.pair.stages - 1
    out = ["        if err <= 1.0:", "            accepted += 1; rejected = 0"]
    # One flat row per accepted step: t_new, x_new (n), and the stages the interpolant
    # needs except the last (it is the next step's first: FSAL). t_old and x_old are the
    # previous row's; see store.unpack_steps.
    flat = ["t_new"] + [f"n{m}" for m in comps] \
        + [f"k{j}_{m}" for j in stored_stages(method) for m in comps]
    out += dialect.store_step(flat, "            ")
    if explicit:
        out.append("            while next_out < n_times and direction * times[next_out] <= direction * t_new:")
        out.append("                next_out += 1")
        out.append("            t_old = t_new; t_last = times[next_out - 1]")
    else:
        out.append("            t_old = t_new; t_last = t_new")
    out.append("            " + _names("x", n) + " = " + _names("n", n))
    if not normcontrol:
        out.append("            " + _names("ax", n) + " = " + _names("an", n))
    out.append("            " + _names("k0_", n) + " = " + _names(f"k{last}_", n))
    out.append("            if accepted >= max_accepted and direction * t_old < direction * tf:")
    out.append(f"                stop = {dialect.stop('maxrows')}; break")
    out.append("        else:")
    out.append("            rejected += 1")
    out.append(f"            if rejected >= {step_control.MAX_CONSECUTIVE_REJECTIONS}:")
    out.append(f"                stop = {dialect.stop('rejections')}; break")
    return out


def _step_size_source(n, dialect) -> list:
    """The work limits, the monitor, the next step size and the loop's return."""
    # One test per attempt serves both the step cap and the monitor (solvers/monitor.py).
    out = ["        if attempts >= checkpoint:",
           "            if attempts >= max_attempts and direction * t_old < direction * tf:",
           f"                stop = {dialect.stop('maxsteps')}; break",
           dialect.checkpoint(n)]
    out += step_control.step_factor_source("        ", dialect.power())
    out += ["        dt = dt * factor",
            "        adt = abs(dt)",
            "        if adt > maxstep: adt = maxstep",
            "        dt = direction * adt",
            f"        if not adt > {dialect.spacing()}(abs(t_last)):",
            f"            stop = {dialect.stop('small')}; break",
            "        rest = abs(tf - t_old)",
            "        if adt > rest: dt = direction * rest"]
    return out + dialect.end_of_attempt() + [dialect.returned(n)]


def kernel_function(spec):
    """``f(t, x) -> list`` from a kernel spec ``(kernel, c, u, ufun)`` (see integrate_scalar)."""
    kernel, c, u, ufun = spec
    if ufun is None:
        return lambda t, x: kernel(x, u, c, math)
    return lambda t, x: kernel(x, ufun(t, x), c, math)


_CACHE: dict = {}


def clear_cache() -> None:
    """Forget the compiled loops held in memory, as a new process would start.

    The disk cache (:mod:`dynalab.solvers.code_cache`) stays: the next run loads its
    loop from there, or generates it if the entry is missing or damaged.
    """
    _CACHE.clear()


def _step_law() -> tuple:
    """The step-law constants the generated loop bakes in (read where they are defined)."""
    return (step_control.FACMIN, step_control.FACMAX, step_control.SAFETY_ERR,
            step_control.MAX_CONSECUTIVE_REJECTIONS, step_control.EPS)


def compiled_loop(method: AdaptiveMethod, n: int, normcontrol: bool, explicit: bool,
                  kernel=None, time_varying_u: bool = False):
    """The compiled loop, generated once per (method, n, NormControl, explicit times, kernel).

    The compiled code is also kept on disk (:mod:`dynalab.solvers.code_cache`, under a name
    made from everything generation reads: :func:`_generation_inputs`), so that a new
    process (``dynalab run ...``) does not pay for generating it again.
    """
    key = (method.name, n, normcontrol, explicit, kernel, time_varying_u, _step_law())
    if key in _CACHE:
        return _CACHE[key]
    from . import code_cache

    namespace: dict = {"sqrt": math.sqrt, "Struct": struct.Struct, "__nan": math.nan,
                       "__failed": is_failed_evaluation}
    entry = code_cache.entry_name(_generation_inputs(method, n, normcontrol, explicit, kernel,
                                                     time_varying_u))
    code = code_cache.load(entry)
    if kernel is not None:
        namespace.update({f"__lib_{name}": getattr(math, name) for name in dir(math)
                          if not name.startswith("_")})
    if code is None:
        inliner = None
        if kernel is not None:
            from .inline import KernelInliner

            inliner = KernelInliner(kernel, n)
        source = integrator_source(method, n, normcontrol, explicit, inliner, time_varying_u)
        code = compile(source, f"<dynalab {method.name} n={n}>", "exec")
        code_cache.store(entry, code)
    exec(code, namespace)
    _CACHE[key] = namespace["integrate"]
    return _CACHE[key]


_GENERATOR_SOURCES: list = []


def _generation_inputs(method, n, normcontrol, explicit, kernel, time_varying_u) -> list:
    """Everything the generated loop depends on, as bytes: the cache entry's name."""
    import marshal
    import os
    import sys

    from .. import __version__

    if not _GENERATOR_SOURCES:  # the generator's own text (this module, the inliner, the law)
        here = os.path.dirname(__file__)
        for module in ("fast.py", "inline.py", "kernel_ir.py", "step_control.py"):
            try:
                with open(os.path.join(here, module), "rb") as handle:
                    _GENERATOR_SOURCES.append(handle.read())
            except OSError:  # (no source next to the bytecode: its version must do)
                _GENERATOR_SOURCES.append(b"")
    pair = method.pair
    parts = [repr((GENERATOR_VERSION, __version__, sys.version, method.name, n, normcontrol,
                   explicit, time_varying_u, _step_law(), pair.order,
                   getattr(method.kernel, "__qualname__", ""), stored_stages(method))).encode(),
             pair.a.tobytes(), pair.b.tobytes(), pair.b_hat.tobytes(), pair.c.tobytes(),
             DP5_MIDPOINT_WEIGHTS.tobytes(), *_GENERATOR_SOURCES]
    if kernel is not None:
        parts.append(marshal.dumps(kernel.__code__))
        parts.append(getattr(kernel, "__dynalab_source__", "").encode())
    return parts


def generation_inputs(method, n, normcontrol, explicit, kernel, time_varying_u=False) -> list:
    """Everything the generated loop depends on, as bytes (what cache entries are named
    from: :mod:`.code_cache`, :mod:`.compiled_cache`)."""
    return _generation_inputs(method, n, normcontrol, explicit, kernel, time_varying_u)


def integrate_scalar(method: AdaptiveMethod, f, tspan, y0, options=None,
                     kernel=None, loop_for=None) -> OdeResult:
    """Solve ``y' = f(t, y)`` with ``f`` in scalar form (lists of floats in and out).

    Same rules, result and messages as :func:`dynalab.solvers.adaptive.integrate_adaptive`
    (the options listed in the module docstring).

    ``kernel``: optionally ``(kernel, c, u, ufun)`` of a model (see
    ``Model.scalar_rhs``): its body is pasted into the loop
    (:mod:`dynalab.solvers.inline`) and ``f`` serves only the initial step. ``u``
    is the constant input tuple, or None with ``ufun(t, x) -> list`` for a
    time-varying one. Falls back to calling ``f`` if the kernel cannot be inlined.
    The result's ``loop`` says which: "scalar-kernel" (pasted in) or "scalar".
    ``loop_for``: ``(method, n, normcontrol, explicit, kernel) -> (integrate, extra)`` or
    None, another loop with this one's signature (:func:`dynalab.solvers.compiled.loop_for`:
    the compiled loop, then ``loop`` is "compiled").
    """
    opts = check_options(options)
    tspan = check_tspan(tspan)
    x0 = check_y0(y0)
    n = x0.size
    if not scalar_loop_fits(opts, n):
        raise ValueError(  # dynalab's own call (simulate, ode45 choose the loop), never the user's
            "these options need the NumPy path (integrate_adaptive)")  # i18n: not translated (internal)
    settings = run_settings(method, opts, tspan, n, stacklevel=3)
    (t0, tf, direction, rtol, atol, normcontrol, maxstep, refine, explicit_times,
     max_attempts, max_accepted) = settings
    atol_list = atol.tolist() if isinstance(atol, np.ndarray) else [float(atol)] * n
    values = dict(opts.items())  # (plain dict reads: solves are short)
    if f is None:
        if kernel is None:
            raise TypeError(  # dynalab's own call: simulate passes one of them
                "integrate_scalar needs f or a kernel")  # i18n: not translated (internal)
        f = kernel_function(kernel)
    x0_list = x0.tolist()
    # (plain floats from here: no NumPy error state to manage)
    f0 = _first_slope(f, t0, x0_list, n)
    if values.get("InitialStep") is None:
        h = initial_step_scalar(f, t0, x0_list, f0, method.pair.order, rtol, atol_list,
                                normcontrol, is_failed_evaluation)
    else:
        h = values["InitialStep"]
    dt = direction * min(abs(h), maxstep)
    chosen = None if loop_for is None else loop_for(method, n, normcontrol, explicit_times,
                                                     kernel)
    integrate, extra = chosen or _loop_for(method, n, normcontrol, explicit_times, kernel)
    times = tspan.tolist() if explicit_times else [t0]
    monitor = RunMonitor(method.name, t0, tf, max_attempts, f, boundary_of(method))
    try:
        steps, attempts, accepted, stop, t_old, k_last = integrate(
            f, t0, tf, x0_list, f0, dt, direction, rtol, atol_list, maxstep, _spacing, times,
            max_attempts=max_attempts, max_accepted=max_accepted, monitor=monitor,
            checkpoint=monitor.first_check(), **extra)
    except ValueError as exc:
        if "values to unpack" not in str(exc):
            raise
        # (the loop unpacks f's list into n names: a length that changed is said here)
        raise ValueError(ngettext("f(t, y) must return {n} value at every call, as at t0; "
                                  "later it did not ({exc})",
                                  "f(t, y) must return {n} values at every call, as at t0; "
                                  "later it did not ({exc})", n)
                         .format(n=n, exc=exc)) from None
    finally:
        monitor.close()
    result = _scalar_result(method, steps, k_last, t0, x0, t_old, refine,
                            tspan if explicit_times else None, direction,
                            step_stats(method.pair.stages, accepted, attempts))
    result.loop = "compiled" if chosen else "scalar-kernel" if extra else "scalar"
    result.success = stop is None
    result.message = stop_message(stop, t_old, tf, opts)
    if stop is not None:
        warnings.warn(_("{solver}: {message}").format(solver=method.name,
                                                      message=result.message),
                      SolverWarning, stacklevel=3)
    if values.get("Stats"):
        print(result.stats.report())
    return result


def _first_slope(f, t0, x0_list, n) -> list:
    """``f(t0, x0)`` as a list of n finite floats, or one clear ValueError."""
    try:
        f0 = [float(v) for v in f(t0, x0_list)]
    except Exception as exc:
        if not is_failed_evaluation(exc):
            raise
        raise ValueError(_("f(t0, y0) cannot be evaluated: no finite value ({exc})")
                         .format(exc=exc)) from None
    if len(f0) != n:
        raise ValueError(ngettext("{name}(t, y) must return {n} value (one per component of "
                                  "y0), got {got}",
                                  "{name}(t, y) must return {n} values (one per component of "
                                  "y0), got {got}", n).format(name="f", n=n, got=len(f0)))
    if not all(v - v == 0.0 for v in f0):
        raise ValueError(_("{name}(t0, y0) returned non-finite values {values!r}")
                         .format(name="f", values=f0))
    return f0


def _loop_for(method, n, normcontrol, explicit, kernel):
    """The compiled loop for a run and its extra arguments: ``(integrate, extra)``, with
    ``extra`` empty when the loop calls ``f`` (no kernel, or one that cannot be inlined)."""
    if kernel is not None:
        kernel_fn, c_values, u_values, ufun = kernel
        from .inline import NotInlinable

        try:
            integrate = compiled_loop(method, n, normcontrol, explicit, kernel_fn,
                                      u_values is None)
            return integrate, {"__c": tuple(c_values), "__u": u_values, "ufun": ufun}
        except NotInlinable:
            pass
    return compiled_loop(method, n, normcontrol, explicit), {}


def _scalar_result(method, steps, k_last, t0, x0, t_end, refine, times, direction,
                   stats) -> OdeResult:
    """The rows and the interpolant of the generated loop's packed steps."""
    if steps:
        t_olds, hs, x_olds, x_news, stage_arr, t_news = unpack_steps(method, steps, t0, x0,
                                                                     k_last, x0.size)
        interpolant = PiecewiseInterpolant(t_olds, hs, x_olds, x_news, stage_arr,
                                           method.kernel, t_end)
    else:
        t_olds = hs = x_olds = x_news = stage_arr = t_news = []
        interpolant = None
    t_out, y_out = assemble_output(method.kernel, t0, x0, t_olds, hs, x_olds, x_news,
                                   stage_arr, interpolant, refine, times, direction, None,
                                   t_news)
    return OdeResult(t=t_out, y=y_out, stats=stats, solver=method.name,
                     interpolant=interpolant)
