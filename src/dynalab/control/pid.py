"""PID control of one named state: continuous (the integral a controller state) or sampled.

With ``e = setpoint - x[state]`` (wrapped for angles) and ``xi`` the integral of
the error,

    v = kp e + ki xi - kd x[rate] + u0,    u = sat(v) = min(max(v, umin), umax)

The derivative acts on the measured rate (no derivative kick at a set-point
step). ``PID(..., Ts=None)`` is continuous: ``xi`` is a controller state
(``int_e_<state>``) integrated with the plant by the same adaptive solver,
``dxi/dt = e``. ``PID(..., Ts=0.01)`` is the sampled PID of a microcontroller
(a `Sampled` controller: ``I_{k+1} = I_k + Ts e_k``, output held).

Against integrator wind-up while the output is limited (Åström and Hägglund
2006, sec. 3.5), the continuous PID offers

* ``"clamp"`` (conditional integration, default): ``dxi/dt = 0`` while the
  output is limited and the error would drive it further out
  (``u != v`` and ``ki e (v - u) > 0``);
* ``"back-calculation"``: ``dxi/dt = e + (u - v) / (ki Tt)``, i.e. the
  integral term ``I = ki xi`` obeys ``dI/dt = ki e + (u - v)/Tt``; the
  tracking time ``Tt`` defaults to ``sqrt(Ti Td)`` (``Ti = kp/ki``,
  ``Td = kd/kp``), or ``Ti`` without derivative action;
* ``"none"``: ``dxi/dt = e`` whatever the limits (wind-up, for teaching).

The sampled PID freezes its integral at every limited sample (as before).

References
----------
.. [1] K. J. Åström, T. Hägglund, *Advanced PID Control*, ISA, 2006,
   sec. 3.5 (integrator windup: back-calculation and tracking, conditional
   integration) and sec. 3.3 (derivative on the measurement).
.. [2] K. J. Åström, B. Wittenmark, *Computer-Controlled Systems*, 3rd ed.,
   Prentice Hall, 1997, ch. 8 (PID by sampling).
"""

from __future__ import annotations

import math
import numbers
from typing import Any

import numpy as np

from ..i18n import _
from . import _checks
from .closed_loop import Sampled
from .controllers import DynamicController, wrap_angle

__all__ = ["PID"]

ANTIWINDUP = ("clamp", "back-calculation", "none")


def _limit(value: Any, name: str) -> float:
    if isinstance(value, bool) or not isinstance(value, numbers.Real) or math.isnan(value):
        raise ValueError(_("`{name}` must be a number, got {value!r}.").format(name=name, value=value))
    return float(value)


class PID(DynamicController):
    """PID on one named state: continuous (``Ts=None``, integral integrated with the plant) or sampled.

    Parameters
    ----------
    kp, ki, kd : float
        Gains (input units per state unit, per state unit s, per state unit/s;
        e.g. V/rad, V/(rad s), V s/rad).
    state : str or int
        The controlled state (names need `state_names`).
    rate : str or int, optional
        The state that is its rate, for the derivative term ``-kd x[rate]``.
        None (default) only with ``kd = 0`` (a PI).
    setpoint : float, optional
        In the state's units. Default 0.
    u0 : float or array_like, optional
        Constant added to the output (feedforward). A vector of ``n_inputs``
        values for a model with several inputs: the PID adds to ``u0[input]``
        and the other inputs stay at their ``u0`` (e.g. a constant load
        torque). Default 0 (one input).
    Ts : float, optional
        Sample period (s): a sampled PID (a `Sampled` controller, run by
        `simulate_closed_loop`). None (default): continuous.
    state_names : sequence of str or Model, optional
        The plant's state names, or the plant (which also gives the units of
        the integral state and the input names).
    wrap : bool, optional
        Wrap the error to ``(-pi, pi]`` (angles). Default False.
    umin, umax : float, optional
        Output limits (input units). Default unlimited.
    antiwindup : {"clamp", "back-calculation", "none"}, optional
        What the integral does while the output is limited (module notes).
        The sampled PID always clamps. Default "clamp".
    Tt : float, optional
        Tracking time constant of the back-calculation (s), > 0.
    input : str or int, optional
        The input the PID drives, when `u0` is a vector. Default 0.
    xi0 : float, optional
        Initial integral (state unit s). Default 0.

    Attributes
    ----------
    controller_state_names : (str,)
        ``("int_e_<state>",)`` for the continuous PID.

    Examples
    --------
    >>> from dynalab.models import DCMotor
    >>> pid = PID(20.0, 10.0, 1.0, "th", "w", setpoint=1.0, u0=[0.0, 0.0], input="V",
    ...           state_names=DCMotor())
    >>> pid.controller_state_names, pid.controller_state_units
    (('int_e_th',), ('rad s',))
    >>> pid.output(0.0, [0.5, 2.0, 0.0], [0.1])
    array([9., 0.])
    """

    def __new__(cls, *args: Any, Ts: float | None = None, **kwargs: Any):
        if cls is PID and Ts is not None:
            cls = _SampledPID  # PID(..., Ts=...) keeps its sampled meaning
        return super().__new__(cls)

    def __init__(self, kp: float, ki: float, kd: float, state: Any, rate: Any = None,
                 setpoint: float = 0.0, u0: Any = 0.0, *, Ts: float | None = None,
                 state_names: Any = None, wrap: bool = False, umin: float = -math.inf,
                 umax: float = math.inf, antiwindup: str = "clamp", Tt: float | None = None,
                 input: Any = 0, xi0: float = 0.0):
        self.kp, self.ki, self.kd = _checks.number(kp, "kp"), _checks.number(ki, "ki"), _checks.number(kd, "kd")
        self.setpoint = _checks.number(setpoint, "setpoint")
        self.wrap = bool(wrap)
        self.umin, self.umax = _limit(umin, "umin"), _limit(umax, "umax")
        if self.umin > self.umax:
            raise ValueError(_("`umin` must not exceed `umax`."))
        if antiwindup not in ANTIWINDUP:
            raise ValueError(_("`antiwindup` must be one of {choices}, got {got!r}.")
                             .format(choices=", ".join(ANTIWINDUP), got=antiwindup))
        self.antiwindup = antiwindup
        self._bind_states(state, rate, state_names)
        self._bind_output(u0, input, state_names)
        self.xi0 = _checks.number(xi0, "xi0")
        self.Tt = self._tracking_time(Tt) if antiwindup == "back-calculation" else None
        self.controller_state_names = (f"int_e_{self._state_name}",)
        units = getattr(state_names, "state_units", None)
        self.controller_state_units = (f"{units[self.state]} s" if units else "s",)

    # -- construction -----------------------------------------------------------
    def _bind_states(self, state, rate, state_names):
        if isinstance(state, str) or isinstance(rate, str) or state_names is not None:
            names = _checks.state_names(state_names)
        else:  # indices only: names "0", "1", ... for the messages and the integral's name
            try:
                names = tuple(str(k) for k in range(max(int(state), int(rate or 0)) + 1))
            except (TypeError, ValueError):
                raise TypeError(_("`state` and `rate` must be state names or 0-based indices.")) from None
        (self.state,) = _checks.indices(state, names, "state", "state")
        self._state_name = names[self.state]
        if rate is None:
            if self.kd != 0.0:
                raise ValueError(_("`rate` is needed for the derivative term (kd != 0): the state "
                                   "that is the rate of `state`."))
            self.rate = None
        else:
            (self.rate,) = _checks.indices(rate, names, "rate", "state")

    def _bind_output(self, u0, input, state_names):
        base = np.atleast_1d(np.array(u0, dtype=float)) if not isinstance(u0, (str, bool)) else None
        if base is None or base.ndim != 1 or not np.all(np.isfinite(base)):
            raise ValueError(_("`u0` must be a finite number or vector (one value per input), "
                               "got {u0!r}.").format(u0=u0))
        input_names = tuple(getattr(state_names, "input_names", ()) or (str(k) for k in range(base.size)))
        if len(input_names) != base.size:
            raise ValueError(_("`u0` must have one value per input ({inputs}), got {got}.")
                             .format(inputs=", ".join(input_names), got=base.size))
        (self.input,) = _checks.indices(input, input_names, "input", "input")
        base.flags.writeable = False
        self.u0 = base

    def _tracking_time(self, Tt):
        if Tt is not None:
            return _checks.number(Tt, "Tt", positive=True)
        if self.ki == 0.0 or self.kp <= 0.0 or self.ki * self.kp < 0.0:
            raise ValueError(_("`Tt` is needed for back-calculation here (the default sqrt(Ti Td) "
                               "needs kp > 0 and ki of its sign)."))
        Ti = self.kp / self.ki
        Td = self.kd / self.kp
        return math.sqrt(Ti * Td) if Td > 0.0 else Ti

    # -- the law ----------------------------------------------------------------
    def error(self, x) -> float:
        """``setpoint - x[state]`` (wrapped to ``(-pi, pi]`` when `wrap`)."""
        e = self.setpoint - float(x[self.state])
        return float(wrap_angle(e)) if self.wrap else e

    def _unlimited(self, x, integral: float, e: float) -> float:
        v = self.kp * e if self.rate is None else self.kp * e - self.kd * float(x[self.rate])
        return v + float(self.u0[self.input]) + self.ki * integral  # StatePD's order, then ki I

    def _vector(self, value: float) -> np.ndarray:
        u = self.u0.copy()
        u[self.input] = value
        return u

    @property
    def initial_state(self) -> np.ndarray:
        return np.array([self.xi0])

    def output(self, t, x, xi) -> np.ndarray:
        """``sat(kp e + ki xi - kd x[rate] + u0)`` placed at `input`, shape ``(len(u0),)``."""
        v = self._unlimited(x, float(xi[0]), self.error(x))
        return self._vector(min(max(v, self.umin), self.umax))

    def derivative(self, t, x, xi) -> np.ndarray:
        """``dxi/dt``: the error, or as `antiwindup` says while limited (state unit)."""
        e = self.error(x)
        v = self._unlimited(x, float(xi[0]), e)
        u = min(max(v, self.umin), self.umax)
        if u == v or self.antiwindup == "none":
            return np.array([e])
        if self.antiwindup == "clamp":
            return np.array([0.0 if self.ki * e * (v - u) > 0.0 else e])
        return np.array([e + (u - v) / (self.ki * self.Tt)])

    def __repr__(self) -> str:
        return f"PID(kp={self.kp:g}, ki={self.ki:g}, kd={self.kd:g}, state={self._state_name!r})"


class _SampledPID(PID, Sampled):
    """``PID(..., Ts=...)``: ``u_k = sat(kp e_k + ki I_k - kd x[rate]_k + u0)``, ``I_{k+1} = I_k + Ts e_k``.

    The integral lives in the object, updated once per sample (forward Euler,
    as on a microcontroller) and frozen at samples where the output is
    limited; `simulate_closed_loop` runs it (a `Sampled` controller) and
    calls ``reset()`` at the start of each run.
    """

    _dynalab_loop = "sampled"

    def __init__(self, *args: Any, Ts: float, **kwargs: Any):
        if kwargs.get("antiwindup", "clamp") != "clamp":
            raise ValueError(_("`antiwindup`: the sampled PID (Ts given) clamps its integral; "
                               "back-calculation is for the continuous PID (Ts=None)."))
        PID.__init__(self, *args, **kwargs)
        self.controller_state_names = self.controller_state_units = ()  # its state is self.integral
        self.integral = self.xi0
        Sampled.__init__(self, self._law, Ts)

    def __call__(self, t, x):
        raise TypeError(_("{controller} is a sampled controller: run it with dynalab.simulate "
                          "or simulate_closed_loop, not as a plain u(t, x).")
                        .format(controller=repr(self)))

    def reset(self) -> None:
        """Set the integral back to `xi0` (called at the start of each run)."""
        self.integral = self.xi0

    def _law(self, t, x):
        e = self.error(x)
        v = self._unlimited(x, self.integral, e)
        u = min(max(v, self.umin), self.umax)
        if u == v:  # limited: freeze the integral (anti-wind-up)
            self.integral += self.Ts * e
        return self._vector(u)

    def __repr__(self) -> str:
        return f"PID(kp={self.kp:g}, ki={self.ki:g}, kd={self.kd:g}, Ts={self.Ts:g})"
