"""The repeated call of ``simulate(..., backend="numba")``: one compiled call and its rows.

A course script calls ``simulate`` in a loop: a gain by hand, a figure per value, a
Monte Carlo by ``for``. With the compiled loop, the run itself takes about 13 us on the
paper's SCARA; the Python around it (checking the arguments, choosing the loop, reading
the options, the first slope and initial step, the rows) took about 120 us more, at
every call. This lane keeps what the first call decided, per model object, and runs
the next identical calls as two compiled calls:

* the compiled sweep's block function (:mod:`.solvers.compiled_sweep`) for one variant:
  the first slope, Octave's initial step and the compiled loop, arrays in;
* the compiled Refine rows (:mod:`.solvers.compiled_rows`).

Identical means the same model object (models are immutable), solver, options (by
value), option keywords and ``(t0, tf)``, and a constant input (the model's default, or
given as numbers); ``x0`` and the input's values may differ from call to call. The numbers are the full path's, bit for bit: the sweep's variant
takes ``simulate``'s steps with the same operations (``tests/test_sweep_bitwise.py``) and
the compiled rows are NumPy's rows (``tests/test_compiled_rows.py``).

When it runs (else the full path, as before):

* ``backend="numba"`` (never "auto": "auto" never asks for what is not there), a model
  object (a name makes a new model at each call), ``loop="auto"``, no ``h``, ``check``
  nor a controller;
* ode45 or ode23 on the model's kernel (not a derived model's own scalar form, whose
  checks run in Python), a constant input, ``tspan = (t0, tf)``, options the scalar loop
  takes, without ``Stats``, and nothing warned while they were read;
* the sweep's function for that configuration in memory, or verified in the disk cache
  (``dynalab compile MODEL --sweep``, or a sweep with ``backend="numba"``): the lane
  never compiles. The rows' function compiles once (about a second; one for every
  model) where it is not cached.

A run that does not end at tf within ``CHECK_EVERY - 1`` attempts (a stop, a first
slope that is not finite, a long run that the monitor would watch) is run again by the
full path, which says why: the lane only ever returns runs that reached tf.
"""

from __future__ import annotations

import warnings
import weakref
from math import isfinite

import numpy as np

from ._validation import check_tspan, check_y0
from .i18n import _, language
from .models import Model
from .models.registry import MODELS
from .result import OdeResult
from .simulation_result import SimulationResult
from .solvers import compiled, compiled_rows, compiled_sweep
from .solvers.dense import PiecewiseInterpolant
from .solvers.monitor import CHECK_EVERY
from .solvers.step_control import run_settings, step_stats
from .solvers.store import unpack_steps

__all__ = ["named_model", "lane_key", "run_lane", "should_learn", "learn", "clear_lanes",
           "Lane", "MAX_LANES", "MAX_SPANS"]

#: Lanes kept per model object, and spans ``(t0, tf)`` per lane (then forgotten).
MAX_LANES = 16
MAX_SPANS = 32

# id(model) -> (weak reference to the model, {key: Lane or the sweeps count at a refusal})
_LANES: dict = {}
_NAMED: dict = {}  # registry name -> its default model, one per process
_NUMBERS = (float, int)
_REFUSED = object()


def _span(tspan):
    if type(tspan) in (tuple, list) and len(tspan) == 2:
        t0, tf = tspan
        if type(t0) in _NUMBERS and type(tf) in _NUMBERS:
            return (t0, tf)
    return None


def _input_values(u, n_inputs):
    """A constant input's values as floats (None: the model's default), or _REFUSED: what
    ``as_input`` would refuse or take as a signal, and vectors of another length (the full
    path reads them, and says why)."""
    if u is None:
        return None
    kind = type(u)
    if kind in _NUMBERS:
        values = (u,)
    elif kind in (list, tuple):
        values = u
    elif kind is np.ndarray and u.ndim <= 1 and u.dtype.kind in "fiu":
        values = u.reshape(-1).tolist()
    else:
        return _REFUSED
    if len(values) != n_inputs:
        return _REFUSED
    out = []
    for v in values:
        if type(v) not in _NUMBERS:
            return _REFUSED
        try:
            v = float(v)
        except OverflowError:
            return _REFUSED
        if not isfinite(v):
            return _REFUSED
        out.append(v)
    return tuple(out)


def _options_key(options):
    """The options by value (they can be changed after odeset), or _REFUSED."""
    if options is None:
        return None
    try:
        items = options.items()
    except AttributeError:
        return _REFUSED
    values = []
    for name, v in items:
        if type(v) is np.ndarray:
            v = ("array", v.dtype.str, v.shape, v.tobytes())
        elif type(v) not in (float, int, str, bool):
            return _REFUSED  # (functions, ...: not options the lane takes)
        values.append((name, type(v), v))  # (the type too: 1 == 1.0 == True)
    return tuple(values)


def named_model(model):
    """``model``, or for a built-in model's registry name as listed (``"scara"``) one
    default instance per process, so that repeated calls by name have a lane too
    (built-in models are immutable; other spellings and model files: as given)."""
    if type(model) is str:
        cls = MODELS.get(model)
        if cls is not None:
            found = _NAMED.get(model)
            return found if found is not None else _NAMED.setdefault(model, cls())
    return model


def lane_key(model, tspan, u, solver, options, shortcuts):
    """``(key, span, values)`` of a call the lane may take, or None. ``shortcuts``: the
    option keywords (``reltol``, ...) as a tuple, None where not given; ``values``: the
    constant input's values, None for the model's default input."""
    if not isinstance(model, Model) or type(solver) is not str:
        return None
    span = _span(tspan)
    if span is None:
        return None
    values = _input_values(u, model.n_inputs)
    options_key = _options_key(options)
    if values is _REFUSED or options_key is _REFUSED:
        return None
    for v in shortcuts:
        if v is not None and type(v) not in _NUMBERS:
            return None  # (a vector AbsTol keyword: the full path each time)
    # (the keywords' types too: refine=4.0 is refused where refine=4 is not; a constant
    # input's values are the lane's U, per call: one lane for all of them)
    keywords = tuple(map(type, shortcuts)) + shortcuts
    return (solver, options_key, keywords, values is None), span, values


def _lanes_of(model, create: bool):
    found = _LANES.get(id(model))
    if found is not None and found[0]() is model:
        return found[1]
    if not create:
        return None
    key = id(model)

    def forget(ref, key=key):
        if _LANES.get(key, (None,))[0] is ref:
            del _LANES[key]

    lanes: dict = {}
    _LANES[key] = (weakref.ref(model, forget), lanes)
    return lanes


def clear_lanes() -> None:
    """Forget every lane (tests; a new process starts without them)."""
    _LANES.clear()


class Lane:
    """What the first call decided, for the next identical ones (see the module)."""

    __slots__ = ("method", "solver", "block", "block_key", "jit", "loop_args", "C", "U",
                 "x0", "opts", "h_given", "spans", "rows", "first")

    def __init__(self, method, solver, block, jit, kernel, x0, opts):
        self.method, self.solver, self.block, self.jit = method, solver, block, jit
        self.block_key = compiled_sweep.sweep_key(block)
        self.loop_args = (method, block.n, block.normcontrol, False, block.kernel)
        self.C = np.asarray(kernel[1], dtype=float).reshape(1, len(kernel[1]))
        self.U = np.asarray(kernel[2], dtype=float).reshape(1, len(kernel[2]))
        self.x0, self.opts = x0, opts
        initial = dict(opts.items()).get("InitialStep")
        self.h_given = 0.0 if initial is None else float(initial)
        self.spans: dict = {}
        self.rows = compiled_rows.rows_function()
        self.first = True

    def loaded(self) -> bool:
        """Whether the compiled functions are still those in memory (tests forget them)."""
        return (compiled_sweep.serial_in_memory(self.block_key) is self.jit
                and compiled.loop_ready(*self.loop_args))

    def settings(self, span):
        """``(shared, t0, refine, rows constants)`` of the span, or None (the full path:
        a span it refuses, or one whose options warn)."""
        found = self.spans.get(span)
        if found is not None:
            return found or None  # (False: a span the lane does not take)
        if len(self.spans) >= MAX_SPANS:
            self.spans.clear()
        self.spans[span] = False
        try:
            with warnings.catch_warnings(record=True) as caught:
                warnings.simplefilter("always")
                tspan = check_tspan(span)
                s = run_settings(self.method, self.opts, tspan, self.block.n)
        except (ValueError, TypeError):
            return None
        if caught or s.explicit:
            return None
        shared = compiled_sweep.shared_arguments(
            self.block, s, [s.t0], self.h_given,
            max_attempts=CHECK_EVERY - 1) + (True, 64)  # (keep the steps; 64 rows first)
        found = (shared, float(s.t0), int(s.refine),
                 compiled_rows.row_constants(self.method, int(s.refine)))
        self.spans[span] = found
        return found


class _StepsInterpolant:
    """``sol(tq)`` of a lane's run: the step interpolant, made from the packed steps when
    first asked for (most calls never ask)."""

    __slots__ = ("_args", "_made")

    def __init__(self, *args):
        self._args, self._made = args, None

    def _interpolant(self) -> PiecewiseInterpolant:
        if self._made is None:
            method, table, t0, x0, k_last, t_end = self._args
            t_olds, hs, x_olds, x_news, stages, _t_news = unpack_steps(
                method, [table.tobytes()], t0, x0, k_last, x0.size)
            self._made = PiecewiseInterpolant(t_olds, hs, x_olds, x_news, stages,
                                              method.kernel, t_end)
        return self._made

    def __call__(self, tq):
        return self._interpolant()(tq)

    def __getattr__(self, name):
        if name.startswith("_"):
            raise AttributeError(name)
        return getattr(self._interpolant(), name)


def run_lane(model, key, x0, lang):
    """The call ``key`` (from :func:`lane_key`) through its lane: a SimulationResult, or
    None (no lane, or a run the full path must make)."""
    lanes = _lanes_of(model, create=False)
    lane = None if lanes is None else lanes.get(key[0])
    if type(lane) is not Lane:
        return None
    if not lane.loaded():
        del lanes[key[0]]
        return None
    found = lane.settings(key[1])
    if found is None:
        return None
    shared, t0, refine, constants = found
    if x0 is None:
        x = lane.x0
    else:
        try:
            x = check_y0(x0)
        except (ValueError, TypeError):
            return None
        if x.size != lane.block.n:
            return None
    U = lane.U if key[2] is None else np.array((key[2],))
    stats, ends, _offsets, table = lane.jit(x.reshape(1, -1), lane.C, U, *shared)
    first = lane.first
    if first:
        compiled_sweep.after_serial_call(lane.block)
    attempts, accepted, stop = stats[0].tolist()
    if stop != 0 or attempts >= CHECK_EVERY - 1 or not len(table):
        return None
    n = lane.block.n
    k_last = ends[0, 1 + n:]
    t, y = lane.rows(table, n, t0, x, k_last, refine, *constants)
    if first:
        lane.first = False
        compiled_rows.after_first_rows()
    if lang is None:
        message = _("integration reached tf")
    else:
        with language(lang):
            message = _("integration reached tf")
    solution = OdeResult(t=t, y=y, stats=step_stats(lane.method.pair.stages, accepted,
                                                    attempts),
                         message=message, solver=lane.method.name, loop="compiled",
                         interpolant=_StepsInterpolant(lane.method, table, t0, x, k_last,
                                                       float(ends[0, 0])))
    u = np.repeat(U, len(t), axis=0)
    result = SimulationResult(model, solution, u, lane.solver)
    result.lang = lang
    return result


def should_learn(model, key) -> bool:
    """Whether the full path just run should be kept as a lane: none is kept for this call,
    or it was refused while fewer compiled sweeps were in memory."""
    lanes = _lanes_of(model, create=False)
    found = None if lanes is None else lanes.get(key[0])
    if found is None:
        return True
    return type(found) is not Lane and found != compiled_sweep.sweeps_in_memory()


def learn(model, key, choice, opts, solver: str, warned: bool) -> bool:
    """Keep the lane of the call ``key`` (``choice``: its :class:`LoopChoice` with the
    compiled backend; ``opts``: its checked options; ``warned``: reading them warned), or
    remember that it has none. Whether a lane is kept."""
    lanes = _lanes_of(model, create=True)
    if len(lanes) >= MAX_LANES:
        lanes.clear()
    lane = _lane(model, choice, opts, solver) if not warned else None
    lanes[key[0]] = compiled_sweep.sweeps_in_memory() if lane is None else lane
    return lane is not None


def _lane(model, choice, opts, solver):
    from .compiled_batch import sweep_block

    if (choice.backend != "numba" or not choice.vectorisable
            or type(model).scalar_rhs is not Model.scalar_rhs
            or dict(opts.items()).get("Stats")):
        return None
    block = sweep_block(model, choice.method, opts, False)
    try:
        if not compiled_sweep.sweep_ready(block):
            return None
        jit = compiled_sweep.sweep_function(block, False)
        x0 = check_y0(model.default_x0)
    except (ValueError, OSError, ImportError):
        return None
    return Lane(choice.method, solver, block, jit, choice.kernel, x0, opts)
