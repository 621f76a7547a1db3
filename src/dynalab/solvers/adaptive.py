"""The adaptive explicit Runge–Kutta driver behind ``ode45`` and ``ode23``.

It reproduces the step sequence of GNU Octave 7.3's ``ode45``/``ode23`` (see
``docs/octave-ode45.md`` in the shared notes and ``docs/octave-ode23.md``):
the automatic initial step, the max-norm error test, the step-size law with
its constants, the Kahan-compensated time update and Octave's way of counting
function evaluations (all of them from :mod:`.step_control`, shared with the
generated scalar loop of :mod:`.fast` and the sweep). The code is written from the
published methods and from that documented behaviour, not from Octave's sources.

Output follows MATLAB and Octave >= 8: with a two-element ``tspan`` each step
adds ``Refine`` rows at ``linspace(t_old, t_new, Refine + 1)[1:]``; with more
elements the solution is given exactly at those times. Both use the step's
interpolant; ``Refine = 1`` gives Octave 7.3's rows.
"""

from __future__ import annotations

import warnings
import numpy as np

from ..i18n import _
from .._validation import check_options, check_tspan, check_y0, is_failed_evaluation, wrap_rhs
from ..result import OdeResult
from . import compiled, fast
from .dense import PiecewiseInterpolant
from .events import EventTracker
from .monitor import RunMonitor, boundary_of
from .step_control import (EPS, MAX_CONSECUTIVE_REJECTIONS, AdaptiveMethod, SolverWarning,
                           initial_step, run_settings, step_factor, step_law, step_stats,
                           stop_message)
from .store import assemble_output, step_interpolator, step_rows

__all__ = ["AdaptiveMethod", "integrate_adaptive", "SolverWarning", "LOOPS"]

#: The loops ``integrate_adaptive`` can take (its ``loop`` argument): "scalar" is the
#: generated loop of :mod:`dynalab.solvers.fast` (the same rules, step for step; several
#: times less overhead per step), for small systems without Events, OutputFcn, Mass,
#: NonNegative; "numpy" the loop here, for every option; "auto" the first that fits.
LOOPS = ("auto", "numpy", "scalar")


def integrate_adaptive(method: AdaptiveMethod, fun, tspan, y0, options, extra,
                       loop: str = "auto", backend: str = "auto"):
    """Solve ``y' = fun(t, y, *extra)`` with ``method``; see :func:`dynalab.ode45`.

    ``loop``: one of :data:`LOOPS`; both loops take Octave's steps (the same numbers to
    round-off, checked against Octave by the parity tests). ``backend``: one of
    :data:`dynalab.solvers.compiled.BACKENDS`; a Python function ``fun`` always runs the
    Python loops ("numba" says so: the compiled loop runs a model's kernel, ``simulate``).
    """
    if not isinstance(loop, str) or loop not in LOOPS:
        raise ValueError(_("loop must be one of {choices}, got {loop!r}")
                         .format(choices=", ".join(map(repr, LOOPS)), loop=loop))
    if compiled.check_backend(backend) == "numba":
        compiled.refuse_function(method.name)
    opts = check_options(options)
    tspan = check_tspan(tspan)
    x0 = check_y0(y0)
    n = x0.size
    settings = run_settings(method, opts, tspan, n, stacklevel=3)
    nonneg = _nonnegative_indices(opts, n)
    rhs = wrap_rhs(fun, settings.t0, x0, extra, opts.Mass)

    scalar = fast.scalar_loop_fits(opts, n)
    if loop == "scalar" and not scalar:
        raise ValueError(fast.scalar_loop_refused())
    if scalar and loop != "numpy":
        def scalar_rhs(t, x):
            return rhs(t, np.array(x)).tolist()

        return fast.integrate_scalar(method, scalar_rhs, tspan, x0, opts)

    tracker = None
    if opts.Events is not None:
        tracker = EventTracker(opts.Events, settings.t0, x0, extra)
    with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
        run = _numpy_loop(method, rhs, tspan, x0, opts, settings, nonneg, tracker)
    return _numpy_result(method, run, tspan, x0, opts, settings, nonneg, tracker)


def _nonnegative_indices(opts, n):
    """The NonNegative indices as an int array, or None (not set, or ignored with Mass)."""
    if opts.NonNegative is None:
        return None
    bad = [i for i in opts.NonNegative if i >= n]
    if bad:
        raise ValueError(_("NonNegative indices must be below {n} (0-based), got {bad}")
                         .format(n=n, bad=bad))
    if opts.Mass is not None:
        warnings.warn(_("NonNegative is ignored when a Mass matrix is given"), SolverWarning,
                      stacklevel=4)
        return None
    return np.array(opts.NonNegative, dtype=int)


class _NumpyRun:
    """What the NumPy loop leaves: per accepted step its start time, end time, size,
    start and end state and stages; the events found; the counters and the stop."""

    __slots__ = ("t_olds", "t_news", "hs", "x_olds", "x_news", "stage_list", "events_found",
                 "attempts", "accepted", "t_old", "stop_reason", "terminal_event")

    def __init__(self, t0):
        self.t_olds, self.t_news, self.hs, self.x_olds, self.x_news = [], [], [], [], []
        self.stage_list, self.events_found = [], []
        self.attempts = self.accepted = 0
        self.t_old = t0
        self.stop_reason = self.terminal_event = None

    def record(self, t_old, t_new, h, x_old, x_new, K):
        """Keep an accepted step."""
        self.t_olds.append(t_old)
        self.t_news.append(t_new)
        self.hs.append(h)
        self.x_olds.append(x_old)
        self.x_news.append(x_new)
        self.stage_list.append(K)


def _first_step(rhs, method, t0, x0, opts, settings):
    """The first slope and the first step (s, signed): ``f0, dt``."""
    f0 = rhs(t0, x0)
    if opts.InitialStep is None:
        h = initial_step(rhs, t0, x0, f0, method.pair.order, settings.rtol, settings.atol,
                         settings.normcontrol, is_failed_evaluation)
    else:
        h = opts.InitialStep
    return f0, settings.direction * min(abs(h), settings.maxstep)


def _stages(rhs, K, t_old, t_new, dt, x_old, a, b, b_hat, c, last):
    """One attempt's stages (into ``K``), solution and error estimate: ``x_new, x_est``."""
    dot = np.dot
    A = dt * a
    try:
        for i in range(1, last):
            K[i] = rhs(t_old + dt * c[i], x_old + dot(A[i, :i], K[:i]))
        x_new = x_old + dot(dt * b, K[:last])
        K[last] = rhs(t_new, x_new)
    except Exception as exc:
        if not is_failed_evaluation(exc):
            raise
        K[1:] = np.nan  # a failed evaluation: the step is rejected and shrinks
        x_new = x_old + np.nan
    return x_new, x_old + dot(dt * b_hat, K)


def _error_norm(x_new, x_est, x_old, abs_old, rtol, atol, normcontrol):
    """Octave's error of an attempt and ``|x_new|`` (None with NormControl)."""
    if normcontrol:
        d = x_new - x_est
        err = np.sqrt(d @ d) / max(np.max(atol), rtol * max(np.sqrt(x_new @ x_new),
                                                            np.sqrt(x_old @ x_old)))
        return err, None
    abs_new = np.abs(x_new)
    scale = np.maximum(abs_new, abs_old)
    scale *= rtol
    np.maximum(scale, atol, out=scale)
    d = x_new - x_est
    np.abs(d, out=d)
    d /= scale
    return d.max(), abs_new


def _step_hooks(method, run, tracker, output_fcn, t_old, t_new, step_h, x_old, x_new, K,
                refine, times, out_index, direction):
    """Events and OutputFcn after an accepted step: ``(out_index, stopped by OutputFcn)``
    (a terminal event is left in ``run.terminal_event``)."""
    if tracker is not None:
        found = tracker.check_step(
            t_old, t_new, x_new, step_interpolator(method.kernel, t_old, step_h, x_old, x_new, K))
        run.events_found.extend(found)
        if found and found[-1][3]:
            run.terminal_event = found[-1]
    if output_fcn is None:
        return out_index, False
    t_end_step = t_new if run.terminal_event is None else run.terminal_event[0]
    rows_t, rows_y = step_rows(method.kernel, t_old, step_h, x_old, x_new, K, refine, times,
                               out_index, t_end_step, direction)
    if times is not None:
        out_index += rows_t.size
    return out_index, bool(rows_t.size and output_fcn(rows_t, rows_y, ""))


def _numpy_loop(method, rhs, tspan, x0, opts, settings, nonneg, tracker) -> _NumpyRun:
    """Octave's step sequence on NumPy vectors, with the hooks between steps."""
    (t0, tf, direction, rtol, atol, normcontrol, maxstep, refine, explicit_times,
     max_attempts, max_accepted) = settings
    pair = method.pair
    stages = pair.stages
    a, b, b_hat = pair.a, pair.b[:-1], pair.b_hat
    c = [float(ci) for ci in pair.c]  # Python floats: cheaper scalar arithmetic per stage
    last = stages - 1
    n = x0.size
    exponent, fac = step_law(pair.order)
    times = tspan if explicit_times else None
    output_fcn = opts.OutputFcn
    f0, dt = _first_step(rhs, method, t0, x0, opts, settings)
    run = _NumpyRun(t0)
    rejected_in_row = 0
    t_old, x_old, abs_old, comp, t_last = t0, x0, np.abs(x0), 0.0, t0
    K = np.empty((stages, n))
    K[0] = f0
    out_index = 1  # next explicit output time to fill (explicit-tspan mode)
    if output_fcn is not None:
        output_fcn(np.array([t0, tf]), x0[None, :].copy(), "init")
    monitor = RunMonitor(method.name, t0, tf, max_attempts,
                         lambda t, x: rhs(t, np.array(x)).tolist(), boundary_of(method))
    checkpoint = monitor.first_check()
    while direction * t_old < direction * tf:
        y_ = dt - comp  # Kahan-compensated time update, on every attempt
        t_new = t_old + y_
        comp = (t_new - t_old) - y_
        x_new, x_est = _stages(rhs, K, t_old, t_new, dt, x_old, a, b, b_hat, c, last)
        run.attempts += 1
        if nonneg is not None:
            x_new[nonneg] = np.abs(x_new[nonneg])
            x_est[nonneg] = np.abs(x_est[nonneg])
        err, abs_new = _error_norm(x_new, x_est, x_old, abs_old, rtol, atol, normcontrol)
        if err <= 1:
            run.accepted += 1
            rejected_in_row = 0
            step_h = t_new - t_old
            run.record(t_old, t_new, step_h, x_old, x_new, K)
            K_next = np.empty((stages, n))
            K_next[0] = K[-1]
            out_index, stopped = _step_hooks(method, run, tracker, output_fcn, t_old, t_new,
                                             step_h, x_old, x_new, K, refine, times,
                                             out_index, direction)
            if stopped:
                run.stop_reason = "stopped by OutputFcn"
            t_old, x_old, abs_old, K = t_new, x_new, abs_new, K_next
            if explicit_times:
                t_last = tspan[np.flatnonzero(direction * tspan <= direction * t_new)[-1]]
            else:
                t_last = t_new
            if run.terminal_event is not None:
                run.stop_reason = "terminal event"
                break
            if run.stop_reason is not None:
                break
            if run.accepted >= max_accepted and direction * t_old < direction * tf:
                run.stop_reason = "maxrows"
                break
        else:
            rejected_in_row += 1
            if rejected_in_row >= MAX_CONSECUTIVE_REJECTIONS:
                run.stop_reason = "rejections"
                break
        if run.attempts >= checkpoint:  # the step cap and the monitor, as in fast.py
            if run.attempts >= max_attempts and direction * t_old < direction * tf:
                run.stop_reason = "maxsteps"
                break
            checkpoint = monitor(t_old, run.accepted, run.attempts, dt, x_old.tolist())
        # New step size, after accepted and rejected attempts alike.
        dt = dt * step_factor(err + EPS, exponent, fac)
        dt = direction * min(abs(dt), maxstep)
        if not abs(dt) > np.spacing(abs(t_last)):
            run.stop_reason = "small"
            break
        dt = direction * min(abs(dt), abs(tf - t_old))
    monitor.close()
    run.t_old = t_old
    return run


def _numpy_result(method, run, tspan, x0, opts, settings, nonneg, tracker) -> OdeResult:
    """The OdeResult of a NumPy-loop run: rows, interpolant, message, events."""
    t0, tf, direction, refine, explicit_times = (settings.t0, settings.tf, settings.direction,
                                                 settings.refine, settings.explicit)
    n = x0.size
    terminal_event = run.terminal_event
    stats = step_stats(method.pair.stages, run.accepted, run.attempts)
    interpolant = None
    if run.accepted:
        interpolant = PiecewiseInterpolant(
            np.array(run.t_olds), np.array(run.hs), np.array(run.x_olds), np.array(run.x_news),
            np.array(run.stage_list), method.kernel,
            run.t_old if terminal_event is None else terminal_event[0])
    t_out, y_out = assemble_output(method.kernel, t0, x0, run.t_olds, run.hs, run.x_olds,
                                   run.x_news, run.stage_list, interpolant, refine,
                                   tspan if explicit_times else None, direction,
                                   terminal_event, run.t_news)
    if nonneg is not None:
        # Interpolated rows too: a component declared non-negative never shows below 0.
        y_out[:, nonneg] = np.abs(y_out[:, nonneg])
    success = True
    if terminal_event is not None:
        message = _("stopped by a terminal event at t = {t:.17g}").format(t=terminal_event[0])
    elif run.stop_reason == "stopped by OutputFcn":
        message = _("stopped by OutputFcn")
    elif run.stop_reason is not None:
        success = False
        message = stop_message(run.stop_reason, run.t_old, tf, opts)
        warnings.warn(_("{solver}: {message}").format(solver=method.name, message=message),
                      SolverWarning, stacklevel=4)
    else:
        message = stop_message(None, run.t_old, tf, opts)
    if opts.OutputFcn is not None:
        opts.OutputFcn(np.empty(0), np.empty((0, n)), "done")
    result = OdeResult(t=t_out, y=y_out, stats=stats, success=success, message=message,
                       solver=method.name, terminated_by_event=terminal_event is not None,
                       interpolant=interpolant, loop="numpy")
    if tracker is not None:
        events = run.events_found
        result.te = np.array([e[0] for e in events], dtype=float)
        result.ye = np.array([e[1] for e in events], dtype=float).reshape(-1, n)
        result.ie = np.array([e[2] for e in events], dtype=int)
    if opts.Stats:
        print(stats.report())
    return result
