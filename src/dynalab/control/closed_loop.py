"""Closed loops with hand-over between controllers, sampled (zero-order hold) control, PD
on named states (`StatePD`; the PID is `pid.PID`, the trajectory-tracking PD of a robot is
`tracking.PD`).

`simulate_closed_loop` runs a model under a controller as a sequence of solver
calls, so that nothing the solver might reject changes the loop's mode:

* `Switched`: each segment is one `dynalab.simulate` run with a terminal
  ``Events`` function for the switching condition; the switch time is located
  on the step's interpolant (Brent's method, `dynalab.solvers.events`), and
  the next segment restarts there in the new mode. A mode flag set inside the
  right-hand side would be corrupted by rejected steps and would switch
  between output points.
* `Sampled` (and ``PID(..., Ts=...)``): one `dynalab.ode45` call per sample
  interval with the input held constant over it, as a microcontroller driving
  a motor does.
* a controller with states (a continuous `PID`): one `dynalab.simulate` run of
  the augmented model ``[x; xi]`` (`augmented.ControlledModel`).

The result is one `ClosedLoopResult` over the whole span (rows, inputs and
dense output of the segments, in order). At each switch or sample time the
row appears twice: the end of one segment (with the input before) and the
start of the next (with the input after), so input plots show the steps.

References
----------
.. [1] K. J. Åström, B. Wittenmark, *Computer-Controlled Systems*, 3rd ed.,
   Prentice Hall, 1997, ch. 2 (zero-order hold), ch. 8 (PID by sampling).
.. [2] K. J. Åström, K. Furuta, "Swinging up a pendulum by energy control",
   Automatica 36 (2), 2000, 287-295 (switch to a linear controller near upright).
"""

from __future__ import annotations

import math
import numbers
from typing import Any, Callable, Sequence

import numpy as np

from ..i18n import _, ngettext
from . import _checks
from .controllers import is_dynamic, wrap_angle

__all__ = ["Region", "Switched", "Sampled", "StatePD", "ClosedLoopResult", "simulate_closed_loop"]


def _call(controller, t, x):
    return np.atleast_1d(np.asarray(controller(t, x), dtype=float))


class Region:
    """A box around a state, ``|x_i - center_i| <= bound_i``, as a continuous function.

    ``region(t, x) = max_i |x_i - center_i| / bound_i - 1`` is ``<= 0`` inside
    and changes sign on the boundary, so it can be an ``Events`` value
    (`Switched` uses it so). Angles in `wrap` are compared wrapped to
    ``(-pi, pi]`` (``|wrap(a)|`` is continuous, so is the region function).

    Parameters
    ----------
    state_names : sequence of str or Model
        The model's state names (or the model).
    bounds : dict
        Half-widths by state name, in the state's units (> 0), e.g.
        ``{"th1": 0.3, "dth1": 2.0}``; states not named are free.
    center : dict, optional
        Centre by state name (default 0).
    wrap : sequence of str, optional
        Angle states (rad) among `bounds`.

    Examples
    --------
    >>> r = Region(("th", "dth"), {"th": 0.3, "dth": 2.0}, wrap=["th"])
    >>> round(r(0.0, [0.15, 0.0]), 12), r.contains([2 * 3.141592653589793, 0.0])
    (-0.5, True)
    """

    def __init__(self, state_names: Any, bounds: dict, center: dict | None = None, wrap: Sequence[str] = ()):
        names = _checks.state_names(state_names)
        if not isinstance(bounds, dict) or not bounds:
            raise ValueError(_("`bounds` must be a non-empty dict of half-widths by state name."))
        self.state_names = names
        self.index = _checks.indices(list(bounds), names, "bounds", "state")
        self.bounds = np.array([_checks.number(bounds[names[i]], f"bounds[{names[i]!r}]", positive=True)
                                for i in self.index])
        center = {} if center is None else dict(center)
        _checks.indices(list(center), names, "center", "state")
        self.center = np.array([_checks.number(center.get(names[i], 0.0), f"center[{names[i]!r}]")
                                for i in self.index])
        wrapped = set(_checks.indices(list(wrap), names, "wrap", "state"))
        if not wrapped <= set(self.index):
            raise ValueError(_("`wrap` names a state that has no bound."))
        self._wrap = np.array([i in wrapped for i in self.index])

    def __call__(self, t, x) -> float:
        """``max_i |x_i - c_i| / b_i - 1`` (<= 0 inside)."""
        e = np.asarray(x, dtype=float)[list(self.index)] - self.center
        e = np.where(self._wrap, wrap_angle(e), e)
        return float(np.max(np.abs(e) / self.bounds)) - 1.0

    def contains(self, x, tol: float = 0.0) -> bool:
        """True if `x` is inside (``region <= tol``)."""
        return self(0.0, x) <= tol

    def __repr__(self) -> str:
        parts = ", ".join(f"{self.state_names[i]}: {b:g}" for i, b in zip(self.index, self.bounds))
        return f"Region({{{parts}}})"


class Switched:
    """Hand over from `first` to `second` when the state enters `when` (optionally back).

    Parameters
    ----------
    first, second : callable u(t, x)
        The controllers (e.g. `EnergySwingUp`, then a saturated `StateFeedback`).
    when : Region or callable g(t, x) -> float
        The condition to switch to `second`: a continuous function, ``<= 0``
        where it holds; the switch is the event ``g = 0`` crossed downward.
    back : Region or callable, optional
        Hysteresis: switch back to `first` when ``back`` becomes ``> 0``
        (the state leaves it). Make it larger than `when`. Default: never.
    names : (str, str), optional
        Names of the modes in ``res.switches``. Default ``("first", "second")``.

    Notes
    -----
    Run it with `simulate_closed_loop` (``dynalab.simulate(u=switched)`` does):
    ``Switched`` is not a plain ``u(t, x)``, its mode lives between solver calls.
    The modes are plain ``u(t, x)`` controllers (no `Sampled`, no controller states).
    """

    _dynalab_loop = "switched"  # dynalab.simulate(u=switched) runs simulate_closed_loop

    def __init__(self, first: Callable, second: Callable, when: Callable, back: Callable | None = None,
                 names: Sequence[str] = ("first", "second")):
        for arg, name in ((first, "first"), (second, "second"), (when, "when")):
            if getattr(arg, "_dynalab_loop", None):
                raise TypeError(_("`{name}` must be a plain u(t, x), not {controller} (a switched, "
                                  "sampled or stateful controller: the modes share the plant's "
                                  "state only).").format(name=name, controller=repr(arg)))
            if not callable(arg):
                raise TypeError(_("`{name}` must be callable, got {got}.")
                                .format(name=name, got=type(arg).__name__))
        if back is not None and not callable(back):
            raise TypeError(_("`back` must be callable or None, got {got}.").format(got=type(back).__name__))
        names = tuple(names)
        if len(names) != 2 or not all(isinstance(n, str) for n in names):
            raise ValueError(_("`names` must be two strings, got {names!r}.").format(names=names))
        self.controllers = (first, second)
        self.when, self.back, self.names = when, back, names

    def __call__(self, t, x):
        # plain u(t, x) callers (Saturation, a user's loop) get one clear line; dynalab.simulate
        # and dynalab.sweep (one variant at a time) route it to simulate_closed_loop first
        raise TypeError(_("{controller} is a switched controller: run it with dynalab.simulate "
                          "or simulate_closed_loop, not as a plain u(t, x).")
                        .format(controller=repr(self)))

    def __repr__(self) -> str:
        return f"Switched({self.names[0]} -> {self.names[1]}, when={self.when!r}, back={self.back!r})"


class Sampled:
    """Zero-order hold: the controller is evaluated every `Ts` and its value held.

    Parameters
    ----------
    controller : callable u(t, x)
        Evaluated once per sample, at ``t_k = t0 + k Ts``, on the state there
        (a controller with a memory of its own may update it at each call,
        as ``PID(..., Ts=...)`` does; its ``reset()`` is called at the start of
        each run when it has one). Not a controller with continuous states.
    Ts : float
        Sample period (s), > 0.

    Notes
    -----
    `simulate_closed_loop` integrates each interval ``[t_k, min(t_k + Ts, tf)]``
    by one `dynalab.ode45` call on ``model.rhs(t, x, u_k)``, restarted (new
    initial step) at every sample, as a hand-written loop would.
    """

    _dynalab_loop = "sampled"  # dynalab.simulate(u=sampled) runs simulate_closed_loop

    def __init__(self, controller: Callable, Ts: float):
        if getattr(controller, "_dynalab_loop", None):
            raise TypeError(_("`controller` must be a plain u(t, x), not a Switched, Sampled or "
                              "stateful controller (for a sampled PID give PID its Ts)."))
        if not callable(controller):
            raise TypeError(_("`controller` must be callable as u(t, x), got {got}.")
                            .format(got=type(controller).__name__))
        self.controller = controller
        self.Ts = _checks.number(Ts, "Ts", positive=True)

    def reset(self) -> None:
        reset = getattr(self.controller, "reset", None)
        if callable(reset):
            reset()

    def __call__(self, t, x):
        # plain u(t, x) callers (Saturation, a user's loop) get one clear line; dynalab.simulate
        # and dynalab.sweep (one variant at a time) route it to simulate_closed_loop first
        raise TypeError(_("{controller} is a sampled controller: run it with dynalab.simulate "
                          "or simulate_closed_loop, not as a plain u(t, x).")
                        .format(controller=repr(self)))

    def __repr__(self) -> str:
        return f"Sampled({self.controller!r}, Ts={self.Ts:g})"


class StatePD:
    """StatePD on one coordinate: ``u = kp (setpoint - x[state]) - kd x[rate] + u0``.

    The derivative acts on the measured rate (no derivative kick at a set-point
    step). Single-input models.

    Parameters
    ----------
    kp : float
        Proportional gain (input units per state unit, e.g. N m/rad).
    kd : float
        Derivative gain (e.g. N m s/rad).
    state, rate : str or int
        The controlled coordinate and its rate (names need `state_names`).
    setpoint : float, optional
        In the state's units. Default 0.
    u0 : float, optional
        Constant feedforward (e.g. gravity compensation). Default 0.
    state_names : sequence of str or Model, optional
    wrap : bool, optional
        Wrap the error to ``(-pi, pi]`` (angles). Default False.

    Examples
    --------
    >>> pd = StatePD(2.0, 0.5, "th", "dth", setpoint=1.0, state_names=("th", "dth"))
    >>> pd(0.0, [0.5, 1.0])
    array([0.5])
    """

    def __init__(self, kp: float, kd: float, state: Any, rate: Any, setpoint: float = 0.0, u0: float = 0.0,
                 *, state_names: Any = None, wrap: bool = False):
        self.kp, self.kd = _checks.number(kp, "kp"), _checks.number(kd, "kd")
        self.setpoint, self.u0 = _checks.number(setpoint, "setpoint"), _checks.number(u0, "u0")
        named = isinstance(state, str) or isinstance(rate, str)
        names = _checks.state_names(state_names) if (named or state_names is not None) else tuple(
            str(k) for k in range(max(int(state), int(rate)) + 1))
        (self.state,) = _checks.indices(state, names, "state", "state")
        (self.rate,) = _checks.indices(rate, names, "rate", "state")
        self.wrap = bool(wrap)

    def error(self, x) -> float:
        e = self.setpoint - float(x[self.state])
        return float(wrap_angle(e)) if self.wrap else e

    def __call__(self, t, x):
        """The input, shape ``(1,)``."""
        return np.array([self.kp * self.error(x) - self.kd * float(x[self.rate]) + self.u0])

    def __repr__(self) -> str:  # (written into exported files: no memory address)
        return (f"StatePD(kp={self.kp:.6g}, kd={self.kd:.6g}, state={self.state}, "
                f"rate={self.rate}, setpoint={self.setpoint:.6g}, u0={self.u0:.6g}"
                f"{', wrap=True' if self.wrap else ''})")


# -- the result ----------------------------------------------------------------

class _Piecewise:
    """Dense output over consecutive segments (right-continuous at the joins)."""

    def __init__(self, starts, solutions):
        self.starts = np.asarray(starts, dtype=float)
        self.solutions = solutions

    def __call__(self, tq):
        tq_arr = np.asarray(tq, dtype=float)
        flat = tq_arr.reshape(-1)
        k = np.clip(np.searchsorted(self.starts, flat, side="right") - 1, 0, len(self.solutions) - 1)
        m = self.solutions[0].y.shape[1]
        out = np.empty((flat.size, m))
        for seg in np.unique(k):
            sel = k == seg
            out[sel] = np.asarray(self.solutions[seg](flat[sel]), dtype=float).reshape(-1, m)
        return out[0] if tq_arr.ndim == 0 else out


def _join(model, solutions, u_rows, solver, message=None):
    from ..result import OdeResult, OdeStats
    from ..simulate import SimulationResult

    stats = OdeStats()
    for s in solutions:
        for name in ("nsteps", "nfailed", "nfevals", "npds", "ndecomps", "nlinsols"):
            setattr(stats, name, getattr(stats, name) + getattr(s.stats, name))
    last = solutions[-1]
    solution = OdeResult(
        t=np.concatenate([s.t for s in solutions]), y=np.concatenate([s.y for s in solutions]),
        stats=stats, success=all(s.success for s in solutions),
        message=message or last.message, solver=solver,
        interpolant=_Piecewise([s.t[0] for s in solutions], solutions))
    return solution, np.concatenate(u_rows).reshape(len(solution.t), model.n_inputs)


class ClosedLoopResult:  # isinstance(res, ClosedLoopResult) for every closed-loop run
    """Mixin marker; the real class is built on `dynalab.simulate.SimulationResult` (see `_result`)."""


def _result(model, solutions, u_rows, solver, switches=(), samples=None, message=None):
    from ..simulate import SimulationResult

    solution, u = _join(model, solutions, u_rows, solver, message)
    res = _ClosedLoop(model, solution, u, solver)
    res.switches = list(switches)
    res.segments = solutions
    res.samples = samples
    return res


def _closed_loop_class():
    from ..simulate import SimulationResult

    class ClosedLoopSimulation(SimulationResult, ClosedLoopResult):
        """A `SimulationResult` over several solver calls.

        Extra attributes: ``switches`` (list of ``(t, from, to)``), ``segments``
        (the solvers' `OdeResult` per call), ``samples`` (for sampled loops:
        ``(t_k, x_k, u_k)`` arrays, else None).
        """

    return ClosedLoopSimulation


_ClosedLoop = None


def _segment_options(options, events=None):
    from ..options import OdeOptions, odeset

    if options is None:
        return None if events is None else odeset(Events=events)
    if not isinstance(options, OdeOptions):
        raise TypeError(_("`options` must be made by dynalab.odeset(...), got {got}.")
                        .format(got=type(options).__name__))
    if options.Events is not None:
        raise ValueError(_("`options`: Events is set by simulate_closed_loop (the switching "
                           "condition)."))
    return options if events is None else odeset(options, Events=events)


def simulate_closed_loop(model, tspan, x0=None, controller=None, *, options=None, max_switches: int = 100):
    """Simulate `model` in closed loop with a switched, sampled or plain controller.

    Parameters
    ----------
    model : Model or str
    tspan : (float, float)
        ``(t0, tf)`` in seconds, ``tf > t0``.
    x0 : array_like, optional
        Initial state (``model.default_x0`` if omitted).
    controller : Switched, Sampled, PID or callable u(t, x)
        A plain callable runs as ``simulate(model, tspan, x0, u=controller)``;
        a controller with states (continuous `PID`) as one run of the
        augmented model (`x0` the plant's, or with the controller's states).
    options : OdeOptions, optional
        From `dynalab.odeset` (not Events, which is the switching condition),
        for every segment.
    max_switches : int, optional
        Stop (``success`` False) after this many switches (chattering). Default 100.

    Returns
    -------
    ClosedLoopSimulation
        A `dynalab.simulate.SimulationResult` (``t, x, u``, ``res(tq)``,
        ``to_csv``, ``plot``) with ``switches``, ``segments``, ``samples``.

    Examples
    --------
    >>> from dynalab.control import Sampled, StatePD, simulate_closed_loop
    >>> pd = StatePD(20.0, 5.0, "th", "dth", setpoint=0.5, state_names=("th", "dth"))
    >>> res = simulate_closed_loop("pendulum", (0, 1), [0, 0], Sampled(pd, 0.01))
    >>> len(res.samples[0])
    100
    """
    global _ClosedLoop
    from .._validation import check_y0
    from ..models import Model, get_model

    if _ClosedLoop is None:
        _ClosedLoop = _closed_loop_class()
    if isinstance(model, str):
        model = get_model(model)
    if not isinstance(model, Model):
        raise TypeError(_("`model` must be a dynalab model or a model name, got {got}.")
                        .format(got=type(model).__name__))
    t0, tf = _checks.span(tspan)
    if is_dynamic(controller):  # integrate [x; xi]: the loop is one augmented model
        from .augmented import ControlledModel

        model = ControlledModel(model, controller)
        x0, controller = model.x0(x0), model.default_u
    x0 = check_y0(model.default_x0 if x0 is None else x0)
    if x0.size != model.n_states:
        raise ValueError(ngettext("`x0` must have {n} values ({states}), got {got}.",
                                  "`x0` must have {n} values ({states}), got {got}.", int(model.n_states))
                         .format(n=model.n_states, states=", ".join(model.state_names), got=x0.size))
    if isinstance(max_switches, bool) or not isinstance(max_switches, numbers.Integral) or max_switches < 0:
        raise ValueError(_("`max_switches` must be an integer >= 0, got {got!r}.")
                         .format(got=max_switches))
    if isinstance(controller, Sampled):
        return _run_sampled(model, t0, tf, x0, controller, options)
    if isinstance(controller, Switched):
        return _run_switched(model, t0, tf, x0, controller, options, int(max_switches))
    if not callable(controller):
        raise TypeError(_("`controller` must be a Switched, Sampled or callable u(t, x), got {got}.")
                        .format(got=type(controller).__name__))
    from ..simulate import simulate

    seg = simulate(model, (t0, tf), x0, u=controller, options=_segment_options(options))
    return _result(model, [seg.solution], [seg.u], "ode45")


def _run_switched(model, t0, tf, x0, sw, options, max_switches):
    from ..simulate import simulate

    def entering(t, x):  # mode 0 -> 1 when `when` falls to 0
        return sw.when(t, x), True, -1

    def leaving(t, x):  # mode 1 -> 0 when `back` rises to 0
        return sw.back(t, x), True, 1

    mode = 1 if sw.when(t0, x0) <= 0 else 0  # already inside: start in the second mode
    t, x = t0, x0
    solutions, u_rows, switches, message = [], [], [], None
    while True:
        events = entering if mode == 0 else (leaving if sw.back is not None else None)
        seg = simulate(model, (t, tf), x, u=sw.controllers[mode], options=_segment_options(options, events))
        solutions.append(seg.solution)
        u_rows.append(seg.u)
        sol = seg.solution
        if not sol.terminated_by_event or sol.t[-1] >= tf:
            break
        if not sol.success and not sol.terminated_by_event:
            break
        t, x = float(sol.te[-1]), np.array(sol.ye[-1], dtype=float)
        switches.append((t, sw.names[mode], sw.names[1 - mode]))
        mode = 1 - mode
        if len(switches) >= max_switches:
            message = ngettext("stopped after {n} switches at t = {t:.17g} (max_switches)",
                               "stopped after {n} switches at t = {t:.17g} (max_switches)",
                               len(switches)).format(n=len(switches), t=t)
            break
    res = _result(model, solutions, u_rows, "ode45", switches, message=message)
    if message is not None:
        res.solution.success = False
    return res


def _run_sampled(model, t0, tf, x0, sampled, options):
    from .. import ode45

    sampled.reset()
    options = _segment_options(options)
    rhs_model = model.rhs
    n_samples = max(1, math.ceil((tf - t0) / sampled.Ts - 1e-9))  # last interval may be short
    solutions, u_rows, tk, xk, uk = [], [], [], [], []
    x = x0
    for k in range(n_samples):
        ta = t0 + k * sampled.Ts  # by multiplication: no drift of the sample times
        tb = min(t0 + (k + 1) * sampled.Ts, tf)
        if tb <= ta:
            break
        u = _call(sampled.controller, ta, x.copy())
        if u.shape != (model.n_inputs,):
            raise ValueError(ngettext("`controller` must return {n} values, got shape {shape} at "
                                      "t = {t!r}.",
                                      "`controller` must return {n} values, got shape {shape} at "
                                      "t = {t!r}.", int(model.n_inputs))
                             .format(n=model.n_inputs, shape=u.shape, t=ta))
        u.flags.writeable = False

        def rhs(t, y, u=u):
            return rhs_model(t, y, u)

        sol = ode45(rhs, (ta, tb), x, options)
        solutions.append(sol)
        u_rows.append(np.repeat(u[None, :], len(sol.t), axis=0))
        tk.append(ta), xk.append(x), uk.append(u)
        if not sol.success:
            break
        x = np.array(sol.y[-1], dtype=float)
    samples = (np.array(tk), np.array(xk), np.array(uk).reshape(len(tk), model.n_inputs))
    return _result(model, solutions, u_rows, "ode45", samples=samples)
