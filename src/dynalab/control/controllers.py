"""Controllers that `dynalab.simulate` takes as its input ``u=``: callables ``u(t, x)``,
and the protocol of controllers with states of their own (`DynamicController`).

`dynalab.signals.as_input` tells ``u(t)`` from ``u(t, x)`` by the number of
required positional parameters, so each static controller's ``__call__`` is a
plain ``(self, t, x)`` method and returns a new 1-D float array, one value per
model input. A `DynamicController` (e.g. the continuous `PID`) is not such a
callable: its output depends on its own states ``xi``, integrated with the
plant's (`dynalab.control.augmented.ControlledModel`).

References
----------
.. [1] K. J. Åström, R. M. Murray, *Feedback Systems*, 2nd ed., Princeton
   University Press, 2021, sec. 7.2 (state feedback about an equilibrium),
   ch. 8 (output feedback: controllers with states), sec. 11.5 (actuator saturation).
"""

from __future__ import annotations

import math
from typing import Any, Sequence

import numpy as np

from ..i18n import _, ngettext
from . import _checks

__all__ = ["StateFeedback", "Saturation", "DynamicController", "is_dynamic", "wrap_angle"]

_TWO_PI = 2.0 * math.pi


def wrap_angle(angle):
    """Angle(s) (rad) wrapped to ``(-pi, pi]``: ``pi`` stays ``pi``, ``-pi`` becomes ``pi``."""
    a = np.asarray(angle, dtype=float)
    return a - _TWO_PI * np.ceil((a - math.pi) / _TWO_PI)


class DynamicController:
    """Base of the controllers with states: ``dxi/dt = derivative(t, x, xi)``, ``u = output(t, x, xi)``.

    `dynalab.simulate` (and `simulate_closed_loop`) integrate such a controller
    with the plant, on the augmented state ``[x; xi]``: the result has the
    plant's states first, then the controller's (named
    `controller_state_names`), and the input history ``u``. A subclass sets:

    Attributes
    ----------
    controller_state_names : tuple of str
        Names of the controller's states (non-empty), e.g. ``("int_e_th",)``.
    controller_state_units : tuple of str
        Their units (same length), e.g. ``("rad s",)``.
    initial_state : ndarray, shape (k,)
        ``xi`` at the start of a run when ``x0`` gives only the plant's states.

    and implements `derivative` and `output`. It is not a ``u(t, x)``
    callable: its output needs ``xi``.
    """

    _dynalab_loop = "dynamic"  # how dynalab.simulate routes it (see simulate.py)
    controller_state_names: tuple = ()
    controller_state_units: tuple = ()

    @property
    def initial_state(self) -> np.ndarray:
        return np.zeros(len(self.controller_state_names))

    def derivative(self, t: float, x: np.ndarray, xi: np.ndarray) -> np.ndarray:
        """``dxi/dt`` (controller-state units per s), shape ``(k,)``."""
        raise NotImplementedError(_("{kind} does not define derivative().")
                                  .format(kind=type(self).__name__))

    def output(self, t: float, x: np.ndarray, xi: np.ndarray) -> np.ndarray:
        """The plant input ``u``, shape ``(m,)``."""
        raise NotImplementedError(_("{kind} does not define output().")
                                  .format(kind=type(self).__name__))

    def __call__(self, t, x):
        # a plain u(t, x) caller (dynalab.sweep, Switched, a user's loop) gets one clear line
        raise TypeError(_("{controller} has states of its own ({states}): run it with "
                          "dynalab.simulate or simulate_closed_loop, not as a plain u(t, x).")
                        .format(controller=repr(self), states=", ".join(self.controller_state_names)))


def is_dynamic(controller: Any) -> bool:
    """True for a controller with states (a `DynamicController`, or a `Saturation` of one)."""
    return getattr(controller, "_dynalab_loop", None) == "dynamic"


class StateFeedback:
    """State feedback ``u = -K (x - x_ref) + u_ref`` (MATLAB's sign convention).

    Parameters
    ----------
    K : array_like, shape (m, n)
        Gain, e.g. from `dynalab.control.lqr` or `place` (a 1-D array is one row).
    x_ref : array_like, shape (n,), optional
        Reference (operating) state, in the model's state units. Default zeros.
    u_ref : array_like, shape (m,), optional
        Feedforward input at the reference (the equilibrium input). Default zeros.
    wrap : sequence of int or str, optional
        States that are angles (rad): their error ``x - x_ref`` is wrapped to
        ``(-pi, pi]``, so a pendulum at ``th = 2 pi`` counts as upright. Names
        need `state_names`.
    state_names : sequence of str or Model, optional
        Names of the states, to give `wrap` by name (``model.state_names``, or the model).

    Examples
    --------
    >>> ctrl = StateFeedback([[1.0, 2.0]], x_ref=[0.5, 0.0], u_ref=[0.1])
    >>> ctrl(0.0, [1.0, 0.0])
    array([-0.4])
    """

    def __init__(self, K: Any, x_ref: Any = None, u_ref: Any = None, wrap: Any = None, *,
                 state_names: Sequence[str] | None = None):
        K = _checks.matrix(K, "K")
        m, n = K.shape
        if m == 0 or n == 0:
            raise ValueError(_("`K` must not be empty, got shape {rows} x {cols}.").format(rows=m, cols=n))
        self.K = K
        self.x_ref = np.zeros(n) if x_ref is None else _checks.vector(x_ref, "x_ref", n)
        self.u_ref = np.zeros(m) if u_ref is None else _checks.vector(u_ref, "u_ref", m)
        state_names = getattr(state_names, "state_names", state_names)  # a model gives its names
        names = tuple(state_names) if state_names is not None else None
        if names is not None and len(names) != n:
            raise ValueError(ngettext("`state_names` must have {n} names (columns of K), got {got}.",
                                      "`state_names` must have {n} names (columns of K), got {got}.",
                                      int(n)).format(n=n, got=len(names)))
        if wrap is not None and names is None and any(isinstance(w, str) for w in np.atleast_1d(wrap)):
            raise ValueError(_("`wrap` gives state names: pass state_names=model.state_names too."))
        self.wrap = _checks.indices(wrap, names or tuple(str(k) for k in range(n)), "wrap", "state")
        self._wrap = list(self.wrap)
        self.state_names = names

    @property
    def n_inputs(self) -> int:
        return self.K.shape[0]

    @property
    def n_states(self) -> int:
        return self.K.shape[1]

    def error(self, x: Any) -> np.ndarray:
        """``x - x_ref`` with the angle states wrapped to ``(-pi, pi]``."""
        e = np.asarray(x, dtype=float) - self.x_ref
        if self._wrap:
            e[self._wrap] = wrap_angle(e[self._wrap])
        return e

    def __call__(self, t, x):
        """The input ``u(t, x) = -K e + u_ref``, shape ``(m,)``."""
        x = np.asarray(x, dtype=float)
        if x.shape != (self.n_states,):
            raise ValueError(ngettext("StateFeedback: x must have {n} values (columns of K), "
                                      "got shape {shape}.",
                                      "StateFeedback: x must have {n} values (columns of K), "
                                      "got shape {shape}.", int(self.n_states))
                             .format(n=self.n_states, shape=x.shape))
        return self.u_ref - self.K @ self.error(x)

    def __repr__(self) -> str:
        return f"StateFeedback(K shape {self.K.shape}, wrap={self.wrap})"


class Saturation:
    """A controller whose output is clipped to ``[umin, umax]`` (actuator limits).

    Parameters
    ----------
    controller : callable u(t, x) or u(t), or DynamicController
        E.g. a `StateFeedback`. A controller with states (a continuous `PID`)
        keeps them: the saturation is then a `DynamicController` clipping its
        `output` (without anti-windup: for that give the PID its own
        ``umin``/``umax``).
    umin, umax : float or array_like, shape (m,)
        Lower and upper limits, in the input units (scalars apply to every
        input). ``-inf`` / ``inf`` leave a side open.
    """

    def __init__(self, controller: Any, umin: Any, umax: Any):
        self.controller = controller
        if is_dynamic(controller):
            self._arity = None
        elif not callable(controller):
            raise TypeError(_("`controller` must be callable as u(t, x) or u(t), got {got}.")
                            .format(got=type(controller).__name__))
        else:
            from ..signals import call_arity as _arity

            self._arity = _arity(controller, "controller")
        lo = np.atleast_1d(np.asarray(umin, dtype=float))
        hi = np.atleast_1d(np.asarray(umax, dtype=float))
        if lo.ndim != 1 or hi.ndim != 1:
            raise ValueError(_("`umin` and `umax` must be numbers or 1-D vectors."))
        if np.isnan(lo).any() or np.isnan(hi).any():
            raise ValueError(_("`umin` and `umax` must not be nan."))
        try:
            lo, hi = np.broadcast_arrays(lo, hi)
        except ValueError:
            raise ValueError(_("`umin` ({n_min} values) and `umax` ({n_max} values) differ in length.")
                             .format(n_min=lo.size, n_max=hi.size)) from None
        if np.any(lo > hi):
            raise ValueError(_("`umin` must not exceed `umax`."))
        self.umin, self.umax = lo.copy(), hi.copy()

    # -- a DynamicController when `controller` is one --------------------------------
    @property
    def _dynalab_loop(self):
        return "dynamic" if self._arity is None else None

    @property
    def controller_state_names(self) -> tuple:
        return tuple(getattr(self.controller, "controller_state_names", ()))

    @property
    def controller_state_units(self) -> tuple:
        return tuple(getattr(self.controller, "controller_state_units", ()))

    @property
    def initial_state(self) -> np.ndarray:
        return self.controller.initial_state

    def derivative(self, t, x, xi):
        """The wrapped controller's ``dxi/dt`` (unchanged by the limits)."""
        return self.controller.derivative(t, x, xi)

    def output(self, t, x, xi):
        """The wrapped controller's output clipped to ``[umin, umax]``."""
        return self._clip(self.controller.output(t, x, xi))

    def __call__(self, t, x):
        """The controller's output clipped to ``[umin, umax]``."""
        if self._arity is None:
            raise TypeError(_("{controller} has states of its own: run it with dynalab.simulate "
                              "(or simulate_closed_loop), not as a plain u(t, x).")
                            .format(controller=repr(self.controller)))
        return self._clip(self.controller(t, x) if self._arity == 2 else self.controller(t))

    def _clip(self, u):
        u = np.atleast_1d(np.asarray(u, dtype=float))
        if self.umin.size != 1 and u.shape != self.umin.shape:
            raise ValueError(_("Saturation: the controller gives {got} values but the limits "
                               "have {n}.").format(got=u.size, n=self.umin.size))
        return np.minimum(np.maximum(u, self.umin), self.umax)

    def __repr__(self) -> str:
        return f"Saturation({self.controller!r}, umin={self.umin.tolist()}, umax={self.umax.tolist()})"
