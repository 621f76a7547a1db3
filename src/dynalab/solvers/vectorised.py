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

from ..i18n import _
from . import fast
from .libm_arrays import combine
from .step_control import (EPS, MAX_CONSECUTIVE_REJECTIONS, STOP_CODES, initial_step_columns,
                           run_settings, step_factor_columns, step_law)
from .store import StepColumns, stored_stages

__all__ = ["BLOCK", "integrate_columns", "ColumnsRun", "SCALAR_TAIL"]

#: When this few variants are left, each one finishes in the scalar loop of
#: :mod:`dynalab.solvers.fast` (the arithmetic of the vectorised loop, operation for
#: operation: the same steps and values). 0: the vectorised loop to the end.
SCALAR_TAIL = 24
#: The most variants in the loop's arrays at once: more wait and come in as others
#: finish (arrays that fit the cores' caches; per variant, 2048-4096 ran fastest here).
BLOCK = 4096


@dataclass
class ColumnsRun:
    """What the vectorised loop leaves: the steps and, per variant, how its run ended.

    ``attempts``, ``accepted`` (int arrays), ``final_t`` (s), ``x_final`` (the state at
    ``final_t``, shape (size, n)), ``k_final`` (the first stage after the last step, shape
    (size, n)), ``stop`` (an index into ``STOP_CODES``); ``store`` None when the loop was
    asked to keep no steps (``keep_steps=False``: only the ends are wanted).
    """

    store: StepColumns | None
    kept: tuple
    attempts: np.ndarray
    accepted: np.ndarray
    final_t: np.ndarray
    x_final: np.ndarray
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


class _Active:
    """The variants still in the vectorised loop: their indices, times (s), step sizes
    (s), counters (arrays of shape (k,)), states, ``|x|`` and first stages (n, k), and
    the kernel's constants and inputs (lists of (k,) arrays)."""

    __slots__ = ("idx", "t_old", "t_last", "comp", "dt", "attempts", "accepted", "rejected",
                 "x", "ax", "k0", "C", "Uc")

    def __init__(self, x, k0, dt, t0, C, Uc, first=0):
        size = x.shape[1]
        self.idx = np.arange(first, first + size)
        self.t_old = np.full(size, t0)
        self.t_last = self.t_old.copy()
        self.comp = np.zeros(size)
        self.dt = dt
        self.attempts = np.zeros(size, dtype=np.int64)
        self.accepted = np.zeros(size, dtype=np.int64)
        self.rejected = np.zeros(size, dtype=np.int64)
        self.x, self.ax, self.k0 = x, np.abs(x), k0
        self.C, self.Uc = C, Uc

    def keep(self, positions):
        """Only the variants at ``positions`` stay."""
        for name in ("idx", "t_old", "t_last", "comp", "dt", "attempts", "accepted",
                     "rejected"):
            setattr(self, name, getattr(self, name)[positions])
        self.x, self.ax, self.k0 = (self.x[:, positions], self.ax[:, positions],
                                    self.k0[:, positions])
        self.C = [a[positions] for a in self.C]
        self.Uc = [a[positions] for a in self.Uc]

    def extend(self, other: "_Active") -> None:
        """The variants of ``other`` join (after these)."""
        for name in ("idx", "t_old", "t_last", "comp", "dt", "attempts", "accepted",
                     "rejected"):
            setattr(self, name, np.concatenate((getattr(self, name), getattr(other, name))))
        for name in ("x", "ax", "k0"):
            setattr(self, name, np.concatenate((getattr(self, name), getattr(other, name)),
                                               axis=1))
        self.C = [np.concatenate(pair) for pair in zip(self.C, other.C)]
        self.Uc = [np.concatenate(pair) for pair in zip(self.Uc, other.Uc)]


def _scalar_loop(method, n, normcontrol, explicit, kernel):
    """The scalar loop for the tail: ``(integrate, inlined)``."""
    from .inline import NotInlinable

    try:
        return fast.compiled_loop(method, n, normcontrol, explicit, kernel, False), True
    except NotInlinable:
        return fast.compiled_loop(method, n, normcontrol, explicit), False


def integrate_columns(method, kernel, f, X0, C, Uc, tspan, opts, bar, *,
                      scalar_tail: int = SCALAR_TAIL, multiply_add: bool = False,
                      keep_steps: bool = True, block: int | None = None) -> ColumnsRun:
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
    scalar_tail : int
        When this few variants are left, each finishes in the scalar loop (0: never).
    multiply_add : bool
        Stage sums by multiply and add even where einsum rounds as the scalar loop
        (:func:`~.libm_arrays.combine`). Neither changes a number.
    keep_steps : bool
        False: no step is stored, only each variant's end (``x_final``, ``final_t``, the
        statistics): what a sweep's "final" output needs, without the memory and the
        copies of every step.
    block : int, optional
        The most variants in the arrays at once (None: :data:`BLOCK`); the others wait and
        come in as variants finish. No number depends on it.
    """
    size, n = X0.shape
    settings = run_settings(method, opts, tspan, n, stacklevel=4)
    kept = stored_stages(method)
    # Stages the interpolant needs, but the last (it is the next step's first): 0..depth-1.
    depth = max(kept) + 1
    store = StepColumns(n, depth, size * 64) if keep_steps else None  # 64 steps each at first
    run = ColumnsRun(store=store, kept=kept, attempts=np.zeros(size, dtype=np.int64),
                     accepted=np.zeros(size, dtype=np.int64), final_t=np.full(size, settings.t0),
                     x_final=np.array(X0, dtype=float), k_final=np.zeros((size, n)),
                     stop=np.zeros(size, dtype=np.int8),
                     refine=settings.refine, direction=settings.direction,
                     explicit=settings.explicit)
    block = max(1, min(BLOCK if block is None else block, size))
    with np.errstate(all="ignore"):
        act = _first_columns(method, f, X0, C, Uc, opts, settings, 0, block)
        waiting = block  # the first variant not yet in the arrays
        step = _ColumnStep(method, f, settings, tspan, n, block, depth, multiply_add)
        tail = (_scalar_loop(method, n, settings.normcontrol, settings.explicit, kernel)
                if scalar_tail else None)
        done_count = 0
        while act.idx.size or waiting < size:
            if waiting < size and act.idx.size <= block // 2:  # more come in
                more = min(size - waiting, block - act.idx.size)
                act.extend(_first_columns(method, f, X0, C, Uc, opts, settings, waiting,
                                          waiting + more))
                waiting += more
            if tail is not None and waiting == size and act.idx.size <= scalar_tail:
                left = _hand_over(run, tail, kernel, act, settings, step.times)
                done_count += act.idx.size - left.size
                bar.update(done_count)
                tail = None
                if not left.size:
                    break
                act.keep(left)
            finished = step.take(act, run.store)
            if finished is not None:
                done_count += _retire(run, act, *finished)
                bar.update(done_count)
    return run


def _first_columns(method, f, X0, C, Uc, opts, settings, first, stop) -> _Active:
    """The first slopes and steps of variants ``first .. stop - 1`` (a right-hand side
    that is not finite at t0 is one ValueError naming the first such variant)."""
    X0 = X0[first:stop]
    C, Uc = [c[first:stop] for c in C], [u[first:stop] for u in Uc]
    size, n = X0.shape
    atol = np.broadcast_to(np.asarray(settings.atol, dtype=float), (n,)).copy()
    x = X0.T.copy()                      # (n, k): one column per variant
    k0 = f(x, C, Uc)
    bad = ~np.all(np.isfinite(k0), axis=0)
    if bad.any():
        raise ValueError(_("the right-hand side is not finite at t0 for variant {i}")
                         .format(i=first + int(np.argmax(bad))))
    if opts.InitialStep is None:
        h = initial_step_columns(lambda xx: f(xx, C, Uc), x, k0, method.pair.order,
                                 settings.rtol, atol, settings.normcontrol)
    else:
        h = np.full(size, float(opts.InitialStep))
    dt = settings.direction * np.minimum(np.abs(h), settings.maxstep)
    return _Active(x, k0, dt, settings.t0, C, Uc, first)


class _ColumnStep:
    """One attempt of every active variant, and what it decides: the constants of a run
    (tableau weights, tolerances, law) and the work arrays, made once."""

    def __init__(self, method, f, settings, tspan, n, size, depth, multiply_add):
        self.f, self.settings, self.depth, self.multiply_add = f, settings, depth, multiply_add
        self.s, self.n = method.pair.stages, n
        self.weights, self.rows = _stage_weights(method.pair)
        self.exponent, self.fac = step_law(method.pair.order)
        self.times = tspan if settings.explicit else None
        self.atol = np.broadcast_to(np.asarray(settings.atol, dtype=float), (n,)).copy()
        # AbsTol as a full (n, size) array: a broadcast column would send NumPy's ufunc
        # down its buffered path. Its columns are all alike, so the first k serve k variants.
        self.atol_full = np.repeat(self.atol[:, None], size, axis=1)
        self.work = _WorkArrays(size)

    def take(self, act, store):
        """One attempt: the stages, the error, accepted steps stored and taken, the next
        step sizes. Returns ``(finished, small, over, limit, too_many, going)`` (masks
        over the active variants) when some finish, else None."""
        t_new, W, K, x_new, err, an = self.attempt(act)
        ok = err <= 1.0
        if ok.any():
            self.accept(act, store, ok, t_new, W, K, x_new, an)
        return self.next_step(act, ok, err)

    def attempt(self, act):
        """The Kahan time update, the stages, the solution and Octave's error."""
        f, s, rows, n, x = self.f, self.s, self.rows, self.n, act.x
        y_ = act.dt - act.comp
        t_new = act.t_old + y_
        act.comp = (t_new - act.t_old) - y_
        # x_new and the stages side by side, so that a step is stored by one copy; not
        # where the state is (x_new and the last stage become the state when accepted).
        k = act.idx.size
        work = self.work
        W = work.away_from("stages", (1 + s, n, k), act.x, act.k0)
        K = W[1:]
        K[0] = act.k0
        coefs = work.get("coefs", (len(self.weights), k))
        stage_x, x_est = work.get("stage_x", (n, k)), work.get("x_est", (n, k))
        np.multiply.outer(self.weights, act.dt, out=coefs)  # every dt*a_ij, dt*b_j, dt*b*_j
        C, Uc, fused = act.C, act.Uc, self.multiply_add
        for i in range(1, s - 1):
            f(combine(x, K, coefs[rows[i - 1]], i, out=stage_x, multiply_add=fused), C, Uc,
              K[i])
        x_new = combine(x, K, coefs[rows[s - 2]], s - 1, out=W[0], multiply_add=fused)
        f(x_new, C, Uc, K[s - 1])
        combine(x, K, coefs[rows[s - 1]], s, out=x_est, multiply_add=fused)
        act.attempts += 1
        err, an = _error_columns(x_new, x_est, x, act.ax, self.settings, self.atol,
                                 self.atol_full[:, :k], work)
        return t_new, W, K, x_new, err, an

    def accept(self, act, store, ok, t_new, W, K, x_new, an):
        """Store the accepted attempts; they become those variants' state."""
        explicit = self.settings.explicit
        all_ok = ok.all()
        if store is not None:
            store.add(act.idx if all_ok else np.where(ok, act.idx, -1), act.t_old,
                      t_new - act.t_old, W[:1 + self.depth])
        if explicit:
            direction, times = self.settings.direction, self.times
            reached = np.searchsorted(direction * times, direction * t_new, side="right")
            act.t_last = np.where(ok, times[np.maximum(reached, 1) - 1], act.t_last)
        if all_ok:  # the new arrays become the state (W is fresh each attempt)
            act.t_old = t_new
            if not explicit:
                act.t_last = t_new
            act.x, act.k0 = x_new, K[-1]
            if an is not None:
                act.ax = an
            act.accepted += 1
            return
        act.t_old = np.where(ok, t_new, act.t_old)
        if not explicit:
            act.t_last = np.where(ok, t_new, act.t_last)
        # The new arrays become the state, with the few rejected columns put back
        # (cheaper than a masked copy of every column); W was stored above.
        back = np.flatnonzero(~ok)
        x_new[:, back] = act.x[:, back]
        K[-1][:, back] = act.k0[:, back]
        act.x, act.k0 = x_new, K[-1]
        if an is not None:
            an[:, back] = act.ax[:, back]
            act.ax = an
        act.accepted += ok

    def next_step(self, act, ok, err):
        """The rejection count, the work limits and the next step size of each variant;
        the masks of :meth:`take` when some variants finish."""
        settings = self.settings
        direction, tf, maxstep = settings.direction, settings.tf, settings.maxstep
        act.rejected = np.where(ok, 0, act.rejected + 1)
        too_many = act.rejected >= MAX_CONSECUTIVE_REJECTIONS
        # the work limits, as the scalar loop tests them (rows first: on an accepted step)
        accepted = act.accepted
        over = (act.attempts >= settings.max_attempts) | (accepted >= settings.max_accepted)
        limit = np.where(ok & (accepted >= settings.max_accepted), 4, 3)

        factor = step_factor_columns(err + EPS, self.exponent, self.fac)
        dt = act.dt * factor
        adt = np.minimum(np.abs(dt), maxstep)
        dt = direction * adt
        small = ~(adt > np.spacing(np.abs(act.t_last)))
        rest = np.abs(tf - act.t_old)
        act.dt = np.where(adt > rest, direction * rest, dt)

        going = direction * act.t_old < direction * tf
        finished = ~going | too_many | small | over
        if finished.any():
            return finished, small, over, limit, too_many, going
        return None


class _WorkArrays:
    """The loop's work arrays, allocated once for the chunk's size and taken as
    contiguous views of their first elements for the k variants still active.

    Not for speed alone: an allocator that gives memory back to the system eagerly (what
    Dask sets in its workers, ``MALLOC_TRIM_THRESHOLD_=65536``, which also fixes glibc's
    mmap threshold at 128 KiB) would map and fault fresh pages for every attempt's arrays
    (measured: twice the CPU time per variant)."""

    def __init__(self, size: int):
        self.size = size
        self.arrays: dict = {}

    def _flat(self, name, count, shape):
        flat = self.arrays.get(name)
        if flat is None or flat.size < count:
            # capacity for the chunk's size (k only shrinks), what a shape asks at least
            full = count * self.size // shape[-1] if shape[-1] else count
            flat = self.arrays[name] = np.empty(max(full, count))
        return flat

    def get(self, name, shape):
        """A work array of ``shape`` (its values left over from earlier attempts)."""
        count = math.prod(shape)
        return self._flat(name, count, shape)[:count].reshape(shape)

    def away_from(self, name, shape, *held):
        """Like :meth:`get`, from one of two arrays: the one none of ``held`` is in."""
        first = self.get(name + "/0", shape)
        if not any(np.may_share_memory(first, h) for h in held):
            return first
        return self.get(name + "/1", shape)


def _error_columns(x_new, x_est, x, ax, settings, atol, atol_full, work):
    """Octave's error of each variant's attempt and ``|x_new|`` (None with NormControl);
    overwrites ``x_est``; ``|x_new|`` and the scale in ``work`` (:class:`_WorkArrays`)."""
    rtol = settings.rtol
    if settings.normcontrol:
        d = x_new - x_est
        dn = np.sqrt(np.sum(d * d, axis=0))
        nn = np.sqrt(np.sum(x_new * x_new, axis=0))
        no = np.sqrt(np.sum(x * x, axis=0))
        err = dn / np.maximum(rtol * np.maximum(nn, no), np.max(atol))
        return np.where(np.all(np.isfinite(x_new), axis=0), err, np.nan), None
    an = np.abs(x_new, out=work.away_from("abs", x_new.shape, ax))
    sc = np.maximum(an, ax, out=work.get("scale", x_new.shape))
    sc *= rtol
    np.maximum(sc, atol_full, out=sc)
    d = np.subtract(x_new, x_est, out=x_est)
    np.abs(d, out=d)
    d /= sc
    # NaN propagates through the max: a non-finite solution is never accepted.
    return d.max(axis=0), an


def _retire(run, act, finished, small, over, limit, too_many, going) -> int:
    """Record how the finished variants ended and drop them; returns how many."""
    gone = np.flatnonzero(finished)
    g = act.idx[gone]
    run.attempts[g] = act.attempts[gone]
    run.accepted[g] = act.accepted[gone]
    run.final_t[g] = act.t_old[gone]
    run.x_final[g] = act.x[:, gone].T
    run.k_final[g] = act.k0[:, gone].T
    # In the scalar loop's order: tf reached, rejections, limits, collapse.
    reason = np.where(small[gone], 1, 0)
    reason = np.where(over[gone], limit[gone], reason)
    reason = np.where(too_many[gone], 2, reason)
    reason = np.where(~going[gone], 0, reason)
    run.stop[g] = reason
    act.keep(np.flatnonzero(~finished))
    return gone.size


def _hand_over(run, tail, kernel, act, settings, times):
    """Finish the active variants in the scalar loop; returns the positions of those that
    stay in the vectorised loop (the scalar loop met 1/0 or an overflow)."""
    n = act.x.shape[0]
    atol = np.broadcast_to(np.asarray(settings.atol, dtype=float), (n,)).copy()
    idx, t_old, attempts, accepted = act.idx, act.t_old, act.attempts, act.accepted
    left = []
    for pos, outcome in enumerate(_finish_in_scalar_loop(
            tail, kernel, t_old, act.dt, act.comp, act.rejected, act.x, act.k0, act.C,
            act.Uc, settings.tf, run.direction, settings.rtol, atol, settings.maxstep, times,
            settings.max_attempts - attempts, settings.max_accepted - accepted)):
        if outcome is None:
            left.append(pos)
            continue
        rows, more_attempts, more_accepted, why, t_end, k_last = outcome
        var = idx[pos]
        if rows:
            if run.store is not None:
                run.store.add_rows(var, t_old[pos], rows, run.kept)
            run.x_final[var] = np.frombuffer(rows[-1], dtype=float)[1:1 + n]  # t_new, x_new, ..
        else:
            run.x_final[var] = act.x[:, pos]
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
