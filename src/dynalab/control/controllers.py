"""Controllers that `dynalab.simulate` takes as its input ``u=``: callables ``u(t, x)``.

`dynalab.signals.as_input` tells ``u(t)`` from ``u(t, x)`` by the number of
required positional parameters, so each controller's ``__call__`` is a plain
``(self, t, x)`` method and returns a new 1-D float array, one value per
model input.

References
----------
.. [1] K. J. Åström, R. M. Murray, *Feedback Systems*, 2nd ed., Princeton
   University Press, 2021, sec. 7.2 (state feedback about an equilibrium),
   sec. 11.5 (actuator saturation).
"""

from __future__ import annotations

import math
from typing import Any, Sequence

import numpy as np

from . import _checks

__all__ = ["StateFeedback", "Saturation", "wrap_angle"]

_TWO_PI = 2.0 * math.pi


def wrap_angle(angle):
    """Angle(s) (rad) wrapped to ``(-pi, pi]``: ``pi`` stays ``pi``, ``-pi`` becomes ``pi``."""
    a = np.asarray(angle, dtype=float)
    return a - _TWO_PI * np.ceil((a - math.pi) / _TWO_PI)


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
    state_names : sequence of str, optional
        Names of the states, to give `wrap` by name (e.g. ``model.state_names``).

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
            raise ValueError(f"`K` must not be empty, got shape {m} x {n}.")
        self.K = K
        self.x_ref = np.zeros(n) if x_ref is None else _checks.vector(x_ref, "x_ref", n)
        self.u_ref = np.zeros(m) if u_ref is None else _checks.vector(u_ref, "u_ref", m)
        names = tuple(state_names) if state_names is not None else None
        if names is not None and len(names) != n:
            raise ValueError(f"`state_names` must have {n} names (columns of K), got {len(names)}.")
        if wrap is not None and names is None and any(isinstance(w, str) for w in np.atleast_1d(wrap)):
            raise ValueError("`wrap` gives state names: pass state_names=model.state_names too.")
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
            raise ValueError(f"StateFeedback: x must have {self.n_states} values (columns of K), "
                             f"got shape {x.shape}.")
        return self.u_ref - self.K @ self.error(x)

    def __repr__(self) -> str:
        return f"StateFeedback(K shape {self.K.shape}, wrap={self.wrap})"


class Saturation:
    """A controller whose output is clipped to ``[umin, umax]`` (actuator limits).

    Parameters
    ----------
    controller : callable u(t, x) or u(t)
        E.g. a `StateFeedback`.
    umin, umax : float or array_like, shape (m,)
        Lower and upper limits, in the input units (scalars apply to every
        input). ``-inf`` / ``inf`` leave a side open.
    """

    def __init__(self, controller: Any, umin: Any, umax: Any):
        if not callable(controller):
            raise TypeError(f"`controller` must be callable as u(t, x) or u(t), got {type(controller).__name__}.")
        from ..signals import _arity

        self.controller = controller
        self._arity = _arity(controller, "controller")
        lo = np.atleast_1d(np.asarray(umin, dtype=float))
        hi = np.atleast_1d(np.asarray(umax, dtype=float))
        if lo.ndim != 1 or hi.ndim != 1:
            raise ValueError("`umin` and `umax` must be numbers or 1-D vectors.")
        if np.isnan(lo).any() or np.isnan(hi).any():
            raise ValueError("`umin` and `umax` must not be nan.")
        try:
            lo, hi = np.broadcast_arrays(lo, hi)
        except ValueError:
            raise ValueError(f"`umin` ({lo.size} values) and `umax` ({hi.size} values) differ in length.") from None
        if np.any(lo > hi):
            raise ValueError("`umin` must not exceed `umax`.")
        self.umin, self.umax = lo.copy(), hi.copy()

    def __call__(self, t, x):
        """The controller's output clipped to ``[umin, umax]``."""
        u = self.controller(t, x) if self._arity == 2 else self.controller(t)
        u = np.atleast_1d(np.asarray(u, dtype=float))
        if self.umin.size != 1 and u.shape != self.umin.shape:
            raise ValueError(f"Saturation: the controller gives {u.size} values but the limits "
                             f"have {self.umin.size}.")
        return np.minimum(np.maximum(u, self.umin), self.umax)

    def __repr__(self) -> str:
        return f"Saturation({self.controller!r}, umin={self.umin.tolist()}, umax={self.umax.tolist()})"
