"""The vectorised loop of ``dynalab.sweep``: Octave's step control on k variants at once.

The states of all active variants are the columns of arrays of shape ``(n, k)``; each
variant keeps its own step size, accept/reject decisions, work limits and statistics
(the law of :mod:`.step_control` on columns), and the arithmetic of each column is the
scalar loop's, operation for operation (:mod:`.libm_arrays`), so that each variant
takes the steps of its own single run with the same values, bit for bit. A variant
that finishes leaves the arrays; when :data:`SCALAR_TAIL` are left, each finishes in
the scalar loop of :mod:`.fast` (resumed where it stands), cheaper than NumPy
iterations on so few. Every attempt goes to a :class:`~.store.StepColumns`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from . import fast
from .libm_arrays import combine
from .step_control import (EPS, MAX_CONSECUTIVE_REJECTIONS, STOP_CODES, initial_step_columns,
                           run_settings, step_factor_columns, step_law)
from .store import StepColumns, stored_stages

__all__ = ["integrate_columns", "ColumnsRun", "SCALAR_TAIL"]

#: When this few variants are left, each one finishes in the scalar loop of
#: :mod:`dynalab.solvers.fast` (the arithmetic of the vectorised loop, operation for
#: operation: the same steps and values). 0: the vectorised loop to the end.
SCALAR_TAIL = 24


@dataclass
class ColumnsRun:
    """What the vectorised loop leaves: the steps and, per variant, how its run ended.

    ``attempts``, ``accepted`` (int arrays), ``final_t`` (s), ``k_final`` (the first stage
    after the last step, shape (size, n)), ``stop`` (an index into ``STOP_CODES``).
    """

    store: StepColumns
    kept: tuple
    attempts: np.ndarray
    accepted: np.ndarray
    final_t: np.ndarray
    k_final: np.ndarray
    stop: np.ndarray
    refine: int
    direction: float
    explicit: bool


def _stage_weights(pair):
    """The weights of the stages 1 .. s-2, the solution and the error estimate, one after
    the other (a_i0 .. a_i,i-1, then b_0 .. b_s-2, then b*_0 .. b*_s-1); ``rows[r]`` slices
    them."""
    s, a = pair.stages, pair.a
    lines = [a[i, :i] for i in range(1, s - 1)] + [pair.b[:s - 1], pair.b_hat[:s]]
    ends = np.cumsum([len(w) for w in lines])
    return np.concatenate(lines), [slice(end - len(w), end) for end, w in zip(ends, lines)]


def _select(keep, vectors, columns, lists):
    """The active variants' entries at positions ``keep``: of 1-D arrays, of the columns of
    (n, k) arrays, of each array in lists of arrays."""
    return ([v[keep] for v in vectors], [c[:, keep] for c in columns],
            [[a[keep] for a in group] for group in lists])


def _scalar_loop(method, n, normcontrol, explicit, kernel):
    """The scalar loop for the tail: ``(integrate, inlined)``."""
    from .inline import NotInlinable

    try:
        return fast.compiled_loop(method, n, normcontrol, explicit, kernel, False), True
    except NotInlinable:
        return fast.compiled_loop(method, n, normcontrol, explicit), False


def integrate_columns(method, kernel, f, X0, C, Uc, tspan, opts, bar) -> ColumnsRun:
    """Integrate every variant of a sweep together.

    Parameters
    ----------
    method : AdaptiveMethod
    kernel : callable
        The model's ``kernel(x, u, c, lib)`` (for the scalar tail).
    f : callable
        ``f(x, C, Uc, out=None) -> (n, k)``: the kernel on columns (libm's rounding).
    X0 : ndarray, shape (size, n)
    C, Uc : list of ndarray, shape (size,)
        The kernel's constants and the constant inputs, one value per variant.
    tspan : ndarray
    opts : OdeOptions
    bar : dynalab._progress.Progress
    """
    size, n = X0.shape
    (t0, tf, direction, rtol, atol, normcontrol, maxstep, refine, explicit, max_attempts,
     max_accepted) = run_settings(method, opts, tspan, n, stacklevel=4)
    atol = np.broadcast_to(np.asarray(atol, dtype=float), (n,)).copy()
    # (no stage times: a kernel sees time only through u, constant in a vectorised sweep)
    s = method.pair.stages
    weights, rows = _stage_weights(method.pair)
    exponent, fac = step_law(method.pair.order)
    kept = stored_stages(method)
    # Stages the interpolant needs, but the last (it is the next step's first): 0..depth-1.
    depth = max(kept) + 1
    run = ColumnsRun(store=StepColumns(n, depth, size * 64),  # (64 steps each at first)
                     kept=kept, attempts=np.zeros(size, dtype=np.int64),
                     accepted=np.zeros(size, dtype=np.int64), final_t=np.full(size, t0),
                     k_final=np.zeros((size, n)), stop=np.zeros(size, dtype=np.int8),
                     refine=refine, direction=direction, explicit=explicit)
    store = run.store
    times = tspan if explicit else None

    with np.errstate(all="ignore"):
        x = X0.T.copy()                      # (n, k): one column per variant
        k0 = f(x, C, Uc)
        bad = ~np.all(np.isfinite(k0), axis=0)
        if bad.any():
            raise ValueError(f"the right-hand side is not finite at t0 for variant "
                             f"{int(np.argmax(bad))}")
        if opts.InitialStep is None:
            h = initial_step_columns(lambda xx: f(xx, C, Uc), x, k0, method.pair.order, rtol,
                                     atol, normcontrol)
        else:
            h = np.full(size, float(opts.InitialStep))
        dt = direction * np.minimum(np.abs(h), maxstep)

        # AbsTol as a full (n, size) array: a broadcast column would send NumPy's ufunc
        # down its buffered path. Its columns are all alike, so the first k serve k variants.
        atol_full = np.repeat(atol[:, None], size, axis=1)
        idx = np.arange(size)
        t_old = np.full(size, t0)
        t_last = t_old.copy()
        comp = np.zeros(size)
        ax = np.abs(x)
        attempts = np.zeros(size, dtype=np.int64)
        accepted = np.zeros(size, dtype=np.int64)
        rejected = np.zeros(size, dtype=np.int64)
        done_count = 0

        tail = _scalar_loop(method, n, normcontrol, explicit, kernel) if SCALAR_TAIL else None
        scratch: dict = {}
        while idx.size:
            if tail is not None and idx.size <= SCALAR_TAIL:
                left = _hand_over(run, tail, kernel, idx, t_old, dt, comp, rejected, attempts,
                                  accepted, x, k0, C, Uc, tf, rtol, atol, maxstep, times,
                                  max_attempts, max_accepted)
                done_count += idx.size - left.size
                bar.update(done_count)
                tail = None
                if not left.size:
                    break
                (idx, t_old, t_last, comp, dt, attempts, accepted, rejected), (x, ax, k0), \
                    (C, Uc) = _select(left, (idx, t_old, t_last, comp, dt, attempts, accepted,
                                             rejected), (x, ax, k0), (C, Uc))
            y_ = dt - comp
            t_new = t_old + y_
            comp = (t_new - t_old) - y_
            # x_new and the stages side by side, so that a step is stored by one copy.
            W = np.empty((1 + s,) + x.shape)
            K = W[1:]
            K[0] = k0
            k = idx.size
            if k not in scratch:  # work arrays for k variants, reused while k stays
                scratch.clear()
                scratch[k] = (np.empty((len(weights), k)), np.empty((n, k)), np.empty((n, k)))
            coefs, stage_x, x_est = scratch[k]
            np.multiply.outer(weights, dt, out=coefs)  # every dt * a_ij, dt * b_j, dt * b*_j
            for i in range(1, s - 1):
                f(combine(x, K, coefs[rows[i - 1]], i, out=stage_x), C, Uc, K[i])
            x_new = combine(x, K, coefs[rows[s - 2]], s - 1, out=W[0])
            f(x_new, C, Uc, K[s - 1])
            combine(x, K, coefs[rows[s - 1]], s, out=x_est)
            attempts += 1
            if normcontrol:
                d = x_new - x_est
                dn = np.sqrt(np.sum(d * d, axis=0))
                nn = np.sqrt(np.sum(x_new * x_new, axis=0))
                no = np.sqrt(np.sum(x * x, axis=0))
                err = dn / np.maximum(rtol * np.maximum(nn, no), np.max(atol))
                an = None
            else:
                an = np.abs(x_new)
                sc = np.maximum(an, ax)
                sc *= rtol
                np.maximum(sc, atol_full[:, :idx.size], out=sc)
                d = np.subtract(x_new, x_est, out=x_est)
                np.abs(d, out=d)
                d /= sc
                # NaN propagates through the max: a non-finite solution is never accepted.
                err = d.max(axis=0)
            if normcontrol:
                err = np.where(np.all(np.isfinite(x_new), axis=0), err, np.nan)
            ok = err <= 1.0
            if ok.any():
                all_ok = ok.all()
                store.add(idx if all_ok else np.where(ok, idx, -1), t_old, t_new - t_old,
                          W[:1 + depth])
                if explicit:
                    reached = np.searchsorted(direction * times, direction * t_new, side="right")
                    t_last = np.where(ok, times[np.maximum(reached, 1) - 1], t_last)
                if all_ok:  # the new arrays become the state (W is fresh each attempt)
                    t_old = t_new
                    if not explicit:
                        t_last = t_new
                    x, k0 = x_new, K[-1]
                    if an is not None:
                        ax = an
                    accepted += 1
                else:
                    t_old = np.where(ok, t_new, t_old)
                    if not explicit:
                        t_last = np.where(ok, t_new, t_last)
                    # The new arrays become the state, with the few rejected columns put
                    # back (cheaper than a masked copy of every column); W was stored above.
                    back = np.flatnonzero(~ok)
                    x_new[:, back] = x[:, back]
                    K[-1][:, back] = k0[:, back]
                    x, k0 = x_new, K[-1]
                    if an is not None:
                        an[:, back] = ax[:, back]
                        ax = an
                    accepted += ok
            rejected = np.where(ok, 0, rejected + 1)
            too_many = rejected >= MAX_CONSECUTIVE_REJECTIONS
            # the work limits, as the scalar loop tests them (rows first: on an accepted step)
            over = (attempts >= max_attempts) | (accepted >= max_accepted)
            limit = np.where(ok & (accepted >= max_accepted), 4, 3)

            factor = step_factor_columns(err + EPS, exponent, fac)
            dt = dt * factor
            adt = np.minimum(np.abs(dt), maxstep)
            dt = direction * adt
            small = ~(adt > np.spacing(np.abs(t_last)))
            rest = np.abs(tf - t_old)
            dt = np.where(adt > rest, direction * rest, dt)

            going = direction * t_old < direction * tf
            finished = ~going | too_many | small | over
            if finished.any():
                gone = np.flatnonzero(finished)
                g = idx[gone]
                run.attempts[g] = attempts[gone]
                run.accepted[g] = accepted[gone]
                run.final_t[g] = t_old[gone]
                run.k_final[g] = k0[:, gone].T
                # In the scalar loop's order: tf reached, rejections, limits, collapse.
                reason = np.where(small[gone], 1, 0)
                reason = np.where(over[gone], limit[gone], reason)
                reason = np.where(too_many[gone], 2, reason)
                reason = np.where(~going[gone], 0, reason)
                run.stop[g] = reason
                (idx, t_old, t_last, comp, dt, attempts, accepted, rejected), (x, ax, k0), \
                    (C, Uc) = _select(np.flatnonzero(~finished),
                                      (idx, t_old, t_last, comp, dt, attempts, accepted,
                                       rejected), (x, ax, k0), (C, Uc))
                done_count += gone.size
                bar.update(done_count)
    return run


def _hand_over(run, tail, kernel, idx, t_old, dt, comp, rejected, attempts, accepted, x, k0,
               C, Uc, tf, rtol, atol, maxstep, times, max_attempts, max_accepted):
    """Finish the active variants in the scalar loop; returns the positions of those that
    stay in the vectorised loop (the scalar loop met 1/0 or an overflow)."""
    left = []
    for pos, outcome in enumerate(_finish_in_scalar_loop(
            tail, kernel, t_old, dt, comp, rejected, x, k0, C, Uc, tf, run.direction, rtol,
            atol, maxstep, times, max_attempts - attempts, max_accepted - accepted)):
        if outcome is None:
            left.append(pos)
            continue
        rows, more_attempts, more_accepted, why, t_end, k_last = outcome
        var = idx[pos]
        if rows:
            run.store.add_rows(var, t_old[pos], rows, run.kept)
        run.attempts[var] = attempts[pos] + more_attempts
        run.accepted[var] = accepted[pos] + more_accepted
        run.final_t[var] = t_end
        run.k_final[var] = k_last
        run.stop[var] = STOP_CODES.index(why)
    return np.array(left, dtype=np.intp)


def _finish_in_scalar_loop(tail, kernel, t_old, dt, comp, rejected, x, k0, C, Uc, tf,
                           direction, rtol, atol, maxstep, times, attempts_left,
                           accepted_left):
    """Run each active variant to its end in the scalar loop, from where it stands.

    Yields, per variant, what the loop returns (or None if it raised on 1/0 or an
    overflow, where NumPy gives inf or nan: that variant stays in the vectorised loop).
    """
    integrate, inlined = tail
    atol_list = atol.tolist()
    consts = [cc.tolist() for cc in C]
    inputs = [uu.tolist() for uu in Uc]
    states, firsts = x.T.tolist(), k0.T.tolist()
    if times is not None:
        times_list = times.tolist()
        # the next output time, as the loop counts it (t_last = times[next_out - 1])
        next_outs = np.maximum(np.searchsorted(direction * times, direction * t_old,
                                               side="right"), 1).tolist()
    for pos, (t_j, dt_j, comp_j, rejected_j, attempts_j, accepted_j) in enumerate(zip(
            t_old.tolist(), dt.tolist(), comp.tolist(), rejected.tolist(),
            attempts_left.tolist(), accepted_left.tolist())):
        c_j = tuple(col[pos] for col in consts)
        u_j = tuple(col[pos] for col in inputs)
        if times is None:
            times_j, next_out = [t_j], 1
        else:
            times_j, next_out = times_list, next_outs[pos]
        if inlined:
            f, extra = None, {"__c": c_j, "__u": u_j}
        else:
            f, extra = (lambda t, xx, c=c_j, u=u_j: kernel(xx, u, c, math)), {}
        try:
            yield integrate(f, t_j, tf, states[pos], firsts[pos], dt_j, direction, rtol,
                            atol_list, maxstep, math.ulp, times_j, comp=comp_j,
                            rejected=rejected_j, next_out=next_out, max_attempts=attempts_j,
                            max_accepted=accepted_j, **extra)
        except (OverflowError, ZeroDivisionError):  # (the loop rejects such steps itself)
            yield None
