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

from .._validation import check_options, check_tspan, check_y0, is_failed_evaluation, wrap_rhs
from ..result import OdeResult
from . import fast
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
                       loop: str = "auto"):
    """Solve ``y' = fun(t, y, *extra)`` with ``method``; see :func:`dynalab.ode45`.

    ``loop``: one of :data:`LOOPS`; both loops take Octave's steps (the same numbers to
    round-off, checked against Octave by the parity tests).
    """
    if not isinstance(loop, str) or loop not in LOOPS:
        raise ValueError(f"loop must be one of {', '.join(map(repr, LOOPS))}, got {loop!r}")
    opts = check_options(options)
    tspan = check_tspan(tspan)
    x0 = check_y0(y0)
    n = x0.size
    (t0, tf, direction, rtol, atol, normcontrol, maxstep, refine, explicit_times,
     max_attempts, max_accepted) = run_settings(method, opts, tspan, n, stacklevel=3)
    nonneg = None
    if opts.NonNegative is not None:
        bad = [i for i in opts.NonNegative if i >= n]
        if bad:
            raise ValueError(f"NonNegative indices must be below {n} (0-based), got {bad}")
        if opts.Mass is not None:
            warnings.warn("NonNegative is ignored when a Mass matrix is given", SolverWarning,
                          stacklevel=3)
        else:
            nonneg = np.array(opts.NonNegative, dtype=int)
    rhs = wrap_rhs(fun, t0, x0, extra, opts.Mass)

    scalar = fast.use_fast_path(opts, n)
    if loop == "scalar" and not scalar:
        raise ValueError(f"loop='scalar' takes at most {fast.MAX_FAST_STATES} states and no "
                         "Events, OutputFcn, Mass or NonNegative: use loop='auto' or 'numpy'")
    if scalar and loop != "numpy":
        def scalar_rhs(t, x):
            return rhs(t, np.array(x)).tolist()

        return fast.integrate_scalar(method, scalar_rhs, tspan, x0, opts)

    pair = method.pair
    stages = pair.stages
    a, b, b_hat = pair.a, pair.b[:-1], pair.b_hat
    c = [float(ci) for ci in pair.c]  # Python floats: cheaper scalar arithmetic per stage
    last = stages - 1
    dot = np.dot
    exponent, fac = step_law(pair.order)

    tracker = None
    if opts.Events is not None:
        tracker = EventTracker(opts.Events, t0, x0, extra)
    output_fcn = opts.OutputFcn

    with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
        f0 = rhs(t0, x0)
        if opts.InitialStep is None:
            h = initial_step(rhs, t0, x0, f0, pair.order, rtol, atol, normcontrol,
                             is_failed_evaluation)
        else:
            h = opts.InitialStep
        dt = direction * min(abs(h), maxstep)

        # Per accepted step: start time, size, start/end state, stages.
        t_olds, t_news, hs, x_olds, x_news, stage_list = [], [], [], [], [], []
        events_found = []
        attempts = accepted = rejected_in_row = 0
        t_old, x_old = t0, x0
        abs_old = np.abs(x0)
        comp = 0.0
        t_last = t0
        K = np.empty((stages, n))
        K[0] = f0
        stop_reason = None
        terminal_event = None
        out_index = 1  # next explicit output time to fill (explicit-tspan mode)

        if output_fcn is not None:
            output_fcn(np.array([t0, tf]), x0[None, :].copy(), "init")
        monitor = RunMonitor(method.name, t0, tf, max_attempts,
                             lambda t, x: rhs(t, np.array(x)).tolist(), boundary_of(method))
        checkpoint = monitor.first_check()

        while direction * t_old < direction * tf:
            # Kahan-compensated time update, on every attempt.
            y_ = dt - comp
            t_new = t_old + y_
            comp = (t_new - t_old) - y_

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
            x_est = x_old + dot(dt * b_hat, K)
            attempts += 1
            if nonneg is not None:
                x_new[nonneg] = np.abs(x_new[nonneg])
                x_est[nonneg] = np.abs(x_est[nonneg])

            if normcontrol:
                d = x_new - x_est
                err = np.sqrt(d @ d) / max(np.max(atol), rtol * max(np.sqrt(x_new @ x_new),
                                                                    np.sqrt(x_old @ x_old)))
            else:
                abs_new = np.abs(x_new)
                scale = np.maximum(abs_new, abs_old)
                scale *= rtol
                np.maximum(scale, atol, out=scale)
                d = x_new - x_est
                np.abs(d, out=d)
                d /= scale
                err = d.max()

            if err <= 1:
                accepted += 1
                rejected_in_row = 0
                step_h = t_new - t_old
                t_olds.append(t_old)
                t_news.append(t_new)
                hs.append(step_h)
                x_olds.append(x_old)
                x_news.append(x_new)
                stage_list.append(K)
                K_next = np.empty((stages, n))
                K_next[0] = K[-1]

                if tracker is not None:
                    found = tracker.check_step(
                        t_old, t_new, x_new,
                        step_interpolator(method.kernel, t_old, step_h, x_old, x_new, K))
                    events_found.extend(found)
                    if found and found[-1][3]:
                        terminal_event = found[-1]
                if output_fcn is not None:
                    t_end_step = t_new if terminal_event is None else terminal_event[0]
                    rows_t, rows_y = step_rows(method.kernel, t_old, step_h, x_old, x_new, K,
                                                refine, tspan if explicit_times else None,
                                                out_index, t_end_step, direction)
                    if explicit_times:
                        out_index += rows_t.size
                    if rows_t.size and output_fcn(rows_t, rows_y, ""):
                        stop_reason = "stopped by OutputFcn"
                t_old, x_old = t_new, x_new
                abs_old = abs_new if not normcontrol else None
                K = K_next
                if explicit_times:
                    reached = np.flatnonzero(direction * tspan <= direction * t_new)
                    t_last = tspan[reached[-1]]
                else:
                    t_last = t_new
                if terminal_event is not None:
                    stop_reason = "terminal event"
                    break
                if stop_reason is not None:
                    break
                if accepted >= max_accepted and direction * t_old < direction * tf:
                    stop_reason = "maxrows"
                    break
            else:
                rejected_in_row += 1
                if rejected_in_row >= MAX_CONSECUTIVE_REJECTIONS:
                    stop_reason = "rejections"
                    break
            if attempts >= checkpoint:  # the step cap and the monitor, as in fast.py
                if attempts >= max_attempts and direction * t_old < direction * tf:
                    stop_reason = "maxsteps"
                    break
                checkpoint = monitor(t_old, accepted, attempts, dt, x_old.tolist())

            # New step size, after accepted and rejected attempts alike.
            dt = dt * step_factor(err + EPS, exponent, fac)
            dt = direction * min(abs(dt), maxstep)
            if not abs(dt) > np.spacing(abs(t_last)):
                stop_reason = "small"
                break
            dt = direction * min(abs(dt), abs(tf - t_old))

    monitor.close()
    stats = step_stats(stages, accepted, attempts)
    t_end = t_old if terminal_event is None else terminal_event[0]
    interpolant = None
    if accepted:
        interpolant = PiecewiseInterpolant(
            np.array(t_olds), np.array(hs), np.array(x_olds), np.array(x_news),
            np.array(stage_list), method.kernel, t_end)
    t_out, y_out = assemble_output(method.kernel, t0, x0, t_olds, hs, x_olds, x_news,
                                   stage_list, interpolant, refine,
                                   tspan if explicit_times else None, direction,
                                   terminal_event, t_news)
    if nonneg is not None:
        # Interpolated rows too: a component declared non-negative never shows below 0.
        y_out[:, nonneg] = np.abs(y_out[:, nonneg])

    success = True
    if terminal_event is not None:
        message = f"stopped by a terminal event at t = {terminal_event[0]:.17g}"
    elif stop_reason == "stopped by OutputFcn":
        message = "stopped by OutputFcn"
    elif stop_reason is not None:
        success = False
        message = stop_message(stop_reason, t_old, tf, opts)
        warnings.warn(f"{method.name}: {message}", SolverWarning, stacklevel=3)
    else:
        message = stop_message(None, t_old, tf, opts)
    if output_fcn is not None:
        output_fcn(np.empty(0), np.empty((0, n)), "done")

    result = OdeResult(t=t_out, y=y_out, stats=stats, success=success, message=message,
                       solver=method.name, terminated_by_event=terminal_event is not None,
                       interpolant=interpolant)
    if tracker is not None:
        result.te = np.array([e[0] for e in events_found], dtype=float)
        result.ye = np.array([e[1] for e in events_found], dtype=float).reshape(-1, n)
        result.ie = np.array([e[2] for e in events_found], dtype=int)
    if opts.Stats:
        print(stats.report())
    return result
