"""The adaptive explicit Runge–Kutta driver behind ``ode45`` and ``ode23``.

It reproduces the step sequence of GNU Octave 7.3's ``ode45``/``ode23`` (see
``docs/octave-ode45.md`` in the shared notes and ``docs/octave-ode23.md``):
the automatic initial step, the max-norm error test, the step-size law with
its constants, the Kahan-compensated time update and Octave's way of counting
function evaluations. The code is written from the published methods and from
that documented behaviour, not from Octave's sources.

Output follows MATLAB and Octave >= 8: with a two-element ``tspan`` each step
adds ``Refine`` rows at ``linspace(t_old, t_new, Refine + 1)[1:]``; with more
elements the solution is given exactly at those times. Both use the step's
interpolant; ``Refine = 1`` gives Octave 7.3's rows.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass
from typing import Callable

import numpy as np

from .._validation import check_options, check_tspan, check_y0, is_failed_evaluation, wrap_rhs
from ..options import MAX_ROWS_DEFAULT, MAX_STEPS_DEFAULT
from ..result import OdeResult, OdeStats
from .dense import PiecewiseInterpolant, dp5_quartic
from .events import EventTracker
from .tableaus import EmbeddedPair

__all__ = ["AdaptiveMethod", "integrate_adaptive", "SolverWarning", "work_limits",
           "stop_message", "is_failed_evaluation"]

_EPS = np.finfo(float).eps

#: Step-size law (Octave's constants): new factor = clip(FAC * (1/err)^(1/(p+1)), FACMIN, FACMAX).
FACMIN, FACMAX, SAFETY_ERR = 0.8, 1.5, 0.38
MAX_CONSECUTIVE_REJECTIONS = 5000

#: Solve small systems with simple options through the generated scalar loop of
#: dynalab.solvers.fast (the same rules, step for step; several times less overhead per
#: step than this NumPy loop). Tests switch it off to check this loop against Octave too.
PREFER_SCALAR_LOOP = True


class SolverWarning(UserWarning):
    """The integration stopped before the end of tspan."""


def work_limits(opts, t0: float, tf: float, maxstep: float, refine: int, explicit: bool):
    """Most step attempts and most accepted steps of a run (options MaxSteps, MaxRows).

    A run that cannot fit them even at its largest steps (``MaxStep``) is refused
    before it starts, so that a typo such as ``MaxStep = 1e-12`` or
    ``Refine = 1e8`` is answered at once instead of filling memory. With explicit
    output times the rows are the caller's, and only MaxSteps applies.

    Returns
    -------
    max_attempts, max_accepted : int
    """
    max_steps = MAX_STEPS_DEFAULT if opts.MaxSteps is None else opts.MaxSteps
    max_rows = MAX_ROWS_DEFAULT if opts.MaxRows is None else opts.MaxRows
    least = math.ceil(abs(tf - t0) / maxstep)  # steps needed at MaxStep
    if least > max_steps:
        raise ValueError(f"MaxStep = {maxstep:g} s needs at least {least:.3g} steps over tspan, "
                         f"more than MaxSteps = {max_steps}: take a larger MaxStep, or raise "
                         "MaxSteps")
    if explicit:
        return max_steps, max_steps
    if 1 + refine * least > max_rows:
        raise ValueError(f"Refine = {refine} gives at least {1 + refine * least:.3g} output rows, "
                         f"more than MaxRows = {max_rows}: lower Refine, or raise MaxRows")
    return max_steps, (max_rows - 1) // refine


def stop_message(why: str, t: float, tf: float, opts) -> str:
    """The message of a run that stopped early, for every loop (``why`` is its reason code).

    Codes: ``"rejections"``, ``"small"`` (step size collapsed), ``"maxsteps"``,
    ``"maxrows"``; ``opts`` gives the limits named in the last two.
    """
    max_attempts = MAX_STEPS_DEFAULT if opts.MaxSteps is None else opts.MaxSteps
    max_rows = MAX_ROWS_DEFAULT if opts.MaxRows is None else opts.MaxRows
    if why == "rejections":
        reason = (f"{MAX_CONSECUTIVE_REJECTIONS} consecutive step rejections at t = {t:.17g}: "
                  "the problem may be stiff (try ode15s) or singular")
    elif why == "small":
        reason = (f"step size became too small at t = {t:.17g} (a singularity or blow-up? "
                  "if the problem is stiff, try ode15s)")
    elif why == "maxsteps":
        reason = (f"{max_attempts} step attempts (MaxSteps) reached at t = {t:.6g}: raise "
                  "MaxSteps, or check the model (if it is stiff, try ode15s)")
    elif why == "maxrows":
        reason = (f"the output reached MaxRows = {max_rows} rows at t = {t:.6g}: lower "
                  "Refine, give output times in tspan, or raise MaxRows")
    else:  # pragma: no cover - the loops only make the codes above
        raise AssertionError(why)
    return f"integration stopped before tf = {tf:g}: {reason}"


@dataclass(frozen=True)
class AdaptiveMethod:
    """An embedded pair with what the driver needs to know about it."""

    name: str
    pair: EmbeddedPair
    kernel: Callable  # interpolant inside a step, see dense.py
    refine_default: int


def _norm_scaled(v, w, rtol, atol, normcontrol):
    """Octave's N(v, w): the error of v measured against the size of w."""
    if normcontrol:
        nv = np.sqrt(v @ v)
        return nv / max(np.max(atol), rtol * max(nv, np.sqrt(w @ w)))
    return np.max(np.abs(v) / np.maximum(atol, rtol * np.maximum(np.abs(v), np.abs(w))))


def initial_step(rhs, t0, x0, f0, direction, order, rtol, atol, normcontrol):
    """Octave's automatic first step (two probe evaluations of f, one of them ``f0``).

    Returns the unsigned step and the number of extra f calls made (1).
    """
    d0 = _norm_scaled(x0, x0, rtol, atol, normcontrol)
    d1 = _norm_scaled(f0, f0, rtol, atol, normcontrol)
    h0 = 1e-6 if (d0 < 1e-5 or d1 < 1e-5) else 0.01 * (d0 / d1)
    # The probe always goes forward, also when integrating backward.
    try:
        f1 = rhs(t0 + h0, x0 + h0 * f0)
        df = f1 - f0
        d2 = (1 / h0) * _norm_scaled(df, df, rtol, atol, normcontrol)
    except Exception as exc:  # an overflow in the probe: inf, as IEEE arithmetic gives
        if not is_failed_evaluation(exc):
            raise
        d2 = np.inf
    if max(d1, d2) <= 1e-15:
        h1 = max(1e-6, h0 * 1e-3)
    else:
        h1 = (0.01 / max(d1, d2)) ** (1 / (order + 1))
    return min(100 * h0, h1)


def _tolerances(opts, n):
    rtol = 1e-3 if opts.RelTol is None else opts.RelTol
    atol = 1e-6 if opts.AbsTol is None else opts.AbsTol
    if isinstance(atol, np.ndarray) and atol.size != n:
        raise ValueError(f"AbsTol must be a scalar or have {n} entries (one per component), "
                         f"got {atol.size}")
    if rtol < 100 * _EPS:
        warnings.warn(f"RelTol = {rtol:g} is below 100*eps; results may be dominated by "
                      "round-off", SolverWarning, stacklevel=4)
    return rtol, atol


def integrate_adaptive(method: AdaptiveMethod, fun, tspan, y0, options, extra):
    """Solve ``y' = fun(t, y, *extra)`` with ``method``; see :func:`dynalab.ode45`."""
    opts = check_options(options)
    tspan = check_tspan(tspan)
    x0 = check_y0(y0)
    n = x0.size
    t0, tf = float(tspan[0]), float(tspan[-1])
    direction = 1.0 if tf > t0 else -1.0
    rtol, atol = _tolerances(opts, n)
    normcontrol = bool(opts.NormControl)
    maxstep = 0.1 * abs(tf - t0) if opts.MaxStep is None else opts.MaxStep
    refine = method.refine_default if opts.Refine is None else opts.Refine
    explicit_times = tspan.size > 2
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
    max_attempts, max_accepted = work_limits(opts, t0, tf, maxstep, refine, explicit_times)
    rhs = wrap_rhs(fun, t0, x0, extra, opts.Mass)

    from . import fast  # (fast imports this module)

    if PREFER_SCALAR_LOOP and fast.use_fast_path(opts, n):
        def scalar_rhs(t, x):
            return rhs(t, np.array(x)).tolist()

        return fast.integrate_scalar(method, scalar_rhs, tspan, x0, opts)

    pair = method.pair
    stages = pair.stages
    a, b, b_hat = pair.a, pair.b[:-1], pair.b_hat
    c = [float(ci) for ci in pair.c]  # Python floats: cheaper scalar arithmetic per stage
    last = stages - 1
    dot = np.dot
    exponent = 1 / (pair.order + 1)
    fac = SAFETY_ERR ** exponent

    tracker = None
    if opts.Events is not None:
        tracker = EventTracker(opts.Events, t0, x0, extra)
    output_fcn = opts.OutputFcn

    with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
        f0 = rhs(t0, x0)
        if opts.InitialStep is None:
            h = initial_step(rhs, t0, x0, f0, direction, pair.order, rtol, atol, normcontrol)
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
        from .monitor import RunMonitor, boundary_of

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
                        _step_interpolator(method.kernel, t_old, step_h, x_old, x_new, K))
                    events_found.extend(found)
                    if found and found[-1][3]:
                        terminal_event = found[-1]
                if output_fcn is not None:
                    t_end_step = t_new if terminal_event is None else terminal_event[0]
                    rows_t, rows_y = _step_rows(method.kernel, t_old, step_h, x_old, x_new, K,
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
            err += _EPS
            dt = dt * min(FACMAX, max(FACMIN, fac * (1 / err) ** exponent))
            dt = direction * min(abs(dt), maxstep)
            if not abs(dt) > np.spacing(abs(t_last)):
                stop_reason = "small"
                break
            dt = direction * min(abs(dt), abs(tf - t_old))

    monitor.close()
    stats = OdeStats(nsteps=accepted, nfailed=attempts - accepted, nfevals=(stages - 1) * attempts + 1)
    t_end = t_old if terminal_event is None else terminal_event[0]
    interpolant = None
    if accepted:
        interpolant = PiecewiseInterpolant(
            np.array(t_olds), np.array(hs), np.array(x_olds), np.array(x_news),
            np.array(stage_list), method.kernel, t_end)
    t_out, y_out = _assemble_output(method.kernel, t0, x0, t_olds, hs, x_olds, x_news,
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
        message = "integration reached tf"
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


def _step_interpolator(kernel, t_old, h, x_old, x_new, K):
    """Interpolant of one step as a function of time (for event location)."""
    x_old_b, x_new_b, K_b, h_b = x_old[None], x_new[None], K[None], np.array([h])

    def interpolate(t):
        s = np.array([[(t - t_old) / h]])
        return kernel(x_old_b, x_new_b, K_b, h_b, s)[0, 0]

    return interpolate


def _refine_fractions(refine):
    # Positions of the refined rows inside a step, as fractions; the last is the step end.
    return np.arange(1, refine + 1) / refine


def _step_rows(kernel, t_old, h, x_old, x_new, K, refine, times, out_index, t_end, direction):
    """Output rows of one accepted step (for OutputFcn)."""
    t_new = t_old + h
    if times is None:
        tq = t_old + h * _refine_fractions(refine)
        tq[-1] = t_new
    else:
        later = times[out_index:]
        tq = later[direction * later <= direction * t_new]
    tq = tq[direction * tq <= direction * t_end]
    if t_end != t_new and (tq.size == 0 or tq[-1] != t_end):
        tq = np.append(tq, t_end)
    s = ((tq - t_old) / h)[None, :]
    y = kernel(x_old[None], x_new[None], K[None], np.array([h]), s)[0]
    y[tq == t_new] = x_new
    return tq, y


def _assemble_output(*args):
    """Build the output rows from the stored steps, vectorised over the steps.

    (Under NumPy's "ignore": a run near the overflow limit has steps whose interpolant
    overflows, and inf is then the value, as the loop itself computes it.)
    """
    with np.errstate(over="ignore", invalid="ignore"):
        return _assemble_rows(*args)


def _assemble_rows(kernel, t0, x0, t_olds, hs, x_olds, x_news, stage_list, interpolant,
                   refine, times, direction, terminal_event, t_news=None):
    n = x0.size
    m = len(t_olds)
    if times is not None:
        t_reach = terminal_event[0] if terminal_event is not None else (
            t_olds[-1] + hs[-1] if m else t0)
        later = times[1:]
        tq = later[direction * later <= direction * t_reach]
        if terminal_event is not None and (tq.size == 0 or tq[-1] != t_reach):
            tq = np.append(tq, t_reach)
        if tq.size == 0:
            return times[:1].copy(), x0[None, :].copy()
        idx = interpolant.step_index(tq)
        t_old_a = np.asarray(t_olds)[idx]
        h_a = np.asarray(hs)[idx]
        x_new_a = np.asarray(x_news)[idx]
        s = ((tq - t_old_a) / h_a)[:, None]
        y = kernel(np.asarray(x_olds)[idx], x_new_a, np.asarray(stage_list)[idx], h_a, s)[:, 0]
        at_end = tq == t_old_a + h_a
        y[at_end] = x_new_a[at_end]
        if terminal_event is not None:
            y[-1] = terminal_event[1]
        return np.concatenate(([t0], tq)), np.vstack((x0[None, :], y))

    if m == 0:
        return np.array([t0]), x0[None, :].copy()
    t_old_a = np.asarray(t_olds)
    h_a = np.asarray(hs)
    x_new_a = np.asarray(x_news)
    # The step ends as computed by the loop (t_old + h can differ from t_new by an ulp).
    t_end_a = t_old_a + h_a if t_news is None else np.asarray(t_news)
    rows = 1 + refine * m
    t_out = np.empty(rows)
    y_out = np.empty((rows, n))
    t_out[0] = t0
    y_out[0] = x0
    if refine == 1:
        t_out[1:] = t_end_a
        y_out[1:] = x_new_a
    else:
        frac = _refine_fractions(refine)
        # The same points as linspace(t_old, t_new, refine + 1)[1:] in each step.
        t_grid = t_out[1:].reshape(m, refine)
        np.multiply(h_a[:, None], frac[None, :-1], out=t_grid[:, :-1])
        t_grid[:, :-1] += t_old_a[:, None]
        t_grid[:, -1] = t_end_a
        s = frac[:-1] if kernel is dp5_quartic else np.broadcast_to(frac[:-1], (m, refine - 1))
        y_grid = y_out[1:].reshape(m, refine, n)
        y_grid[:, :-1] = kernel(np.asarray(x_olds), x_new_a, np.asarray(stage_list), h_a, s)
        y_grid[:, -1] = x_new_a
    if terminal_event is not None:
        te, ye = terminal_event[0], terminal_event[1]
        keep = np.concatenate(([True], direction * t_out[1:] < direction * te))
        t_out = np.append(t_out[keep], te)
        y_out = np.vstack((y_out[keep], ye[None, :]))
    return t_out, y_out
