"""Event detection and location, as MATLAB's ``ode45`` (and Octave >= 8) do it.

After every accepted step the event function is evaluated at the new point.
A component fires when its value changes sign across the step (or reaches
exactly zero) in the requested direction; its time is then found by root
finding (Brent's method) on the step's interpolant, not by a straight line.
"""

from __future__ import annotations

import numpy as np

from ..i18n import _

__all__ = ["EventTracker"]


class EventTracker:
    """Follows the event function along the accepted steps.

    Parameters
    ----------
    events : callable
        ``value, isterminal, direction = events(t, y, *extra)``; each a
        number or a 1-D sequence of the same length.
    t0 : float
    y0 : ndarray
    extra : tuple
        Extra arguments passed after ``(t, y)``.
    """

    def __init__(self, events, t0, y0, extra=()):
        self._events = events
        self._extra = extra
        value, self.isterminal, self.direction = self._evaluate(t0, y0, first=True)
        self._previous = value

    def _evaluate(self, t, y, first=False):
        try:
            out = self._events(t, y, *self._extra)
        except Exception as exc:
            if first:
                raise type(exc)(_("{name}(t0, y0) raised {error}: {exc}")
                                .format(name="Events", error=type(exc).__name__,
                                        exc=exc)) from exc
            raise
        if not isinstance(out, (tuple, list)) or len(out) != 3:
            raise ValueError(_("Events must return three values: value, isterminal, "
                               "direction"))
        value = np.asarray(out[0], dtype=float).reshape(-1)
        if not first:
            return value, None, None
        k = value.size
        try:
            isterminal = np.broadcast_to(np.asarray(out[1], dtype=bool).reshape(-1), (k,))
            direction = np.broadcast_to(np.sign(np.asarray(out[2], dtype=float)).reshape(-1), (k,))
        except ValueError:
            raise ValueError(
                _("Events must return isterminal and direction with one entry per value ({k})")
                .format(k=k)) from None
        if not np.all(np.isfinite(value)):
            raise ValueError(_("{name}(t0, y0) returned non-finite values {values!r}")
                             .format(name="Events", values=value))
        return value, isterminal.copy(), direction.copy()

    def check_step(self, t_old, t_new, x_new, interpolate):
        """Look for events in the accepted step ``[t_old, t_new]``.

        Parameters
        ----------
        interpolate : callable
            ``interpolate(t) -> state`` inside the step.

        Returns
        -------
        list of (te, ye, ie, terminal)
            The events of this step in time order, ending with the first
            terminal one if any (later ones would lie after the stop).
        """
        current, _terminal, _direction = self._evaluate(t_new, x_new)
        if current.shape != self._previous.shape:
            raise ValueError(_("Events returned a different number of values than at t0"))
        previous = self._previous
        self._previous = current
        crossed = (previous * current < 0) | ((current == 0) & (previous != 0))
        wanted = (self.direction == 0) | (self.direction == np.sign(current - previous))
        found = []
        if (crossed & wanted).any():
            from scipy.optimize import brentq  # imported when an event fires
        for i in np.flatnonzero(crossed & wanted):
            if current[i] == 0:
                te = t_new
            else:
                def g(t, i=i):
                    return self._evaluate(t, interpolate(t))[0][i]

                scale = max(abs(t_old), abs(t_new))
                te = brentq(g, t_old, t_new, xtol=4 * np.finfo(float).eps * scale + 1e-300,
                            rtol=4 * np.finfo(float).eps, maxiter=200)
            found.append((te, int(i), bool(self.isterminal[i])))
        direction = 1.0 if t_new >= t_old else -1.0
        found.sort(key=lambda item: (direction * item[0], item[1]))
        stop = next((direction * te for te, _ye, terminal in found if terminal), np.inf)
        events = []
        for te, i, terminal in found:
            if direction * te > stop:
                break  # after the terminal event: the integration never gets there
            ye = x_new.copy() if te == t_new else np.asarray(interpolate(te), dtype=float)
            events.append((te, ye, i, terminal))
        return events
