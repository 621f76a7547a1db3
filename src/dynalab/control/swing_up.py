"""Energy-based swing-up of pendulums (Åström and Furuta, 2000).

The pendulum's own energy, zero upright,

    E = J dth^2 / 2 + m g l (cos th - 1)

(``J`` its inertia about the pivot, ``th`` from upright) changes with the
pivot's acceleration ``a`` as ``dE/dt = -m l a dth cos th`` (cart-pole: ``a``
the cart acceleration; Furuta: ``a = L0 ddth0``, the arm's tangential
acceleration, up to the centrifugal term). The law

    a = sat_amax( k (E - E0) sign(dth cos th) )

makes ``dE/dt`` of the sign of ``E0 - E``: the energy is pumped to ``E0``
(default 0: the upright energy) as fast as the limit allows. dynalab's
inputs are a torque (Furuta) or a force (cart-pole), not the acceleration:
`EnergySwingUp` computes the input that gives the wanted acceleration from the model's
equations, then clips it to the actuator limit.

References
----------
.. [1] K. J. Åström, K. Furuta, "Swinging up a pendulum by energy control",
   Automatica 36 (2), 2000, 287-295, eqs. (3)-(6).
"""

from __future__ import annotations

import math
import numbers
from typing import Any

import numpy as np

from ..i18n import _

__all__ = ["EnergySwingUp"]


def _positive(value: Any, name: str) -> float:
    if isinstance(value, bool) or not isinstance(value, numbers.Real) or not math.isfinite(value) or value <= 0:
        raise ValueError(_("`{name}` must be a finite number > 0, got {value!r}.")
                         .format(name=name, value=value))
    return float(value)


class EnergySwingUp:
    """Åström–Furuta energy control of the pivot acceleration, as a saturated torque or force.

    The desired pivot acceleration (the paper's input, eq. 6) is

        a = sat_amax( k (E - E0) sign(dth cos th) )

    (Furuta: ``a = ddth0``, the arm's angular acceleration; cart-pole:
    ``a = ddx``). The input that produces it follows from the model's own
    equations ``M(q) ddq + C dq + g + friction = [u, 0]``: the unactuated row
    gives ``ddth`` for that ``a``, the actuated row the torque or force
    ``u``, which is then clipped to ``[-umax, umax]`` (the actuator limit).
    Feeding ``k (E - E0)`` as a torque directly does not work on a Furuta
    pendulum with a free arm: the arm's reaction to gravity changes the
    pendulum's energy as much as the motor does.

    Parameters
    ----------
    model : FurutaPendulum or CartPole
        Gives the pendulum's states (``th1, dth1`` or ``th, dth``; zero
        upright in both), its inertia about the pivot ``J`` and ``m g l``
        (Furuta: ``J = I1 + m1 l1^2``, ``m g l = m1 g l1``; cart-pole:
        ``J + mp l^2``, ``mp g l``), and ``M, C, g, friction`` for the input.
    umax : float
        Input limit (N m for the Furuta arm torque, N for the cart force), > 0.
    k : float, optional
        Gain (rad/s^2 or m/s^2 per J). Default 100.
    amax : float, optional
        Acceleration limit (rad/s^2 or m/s^2; the paper's ``n g``). Default 30.
    E0 : float, optional
        Target energy (J), 0 = upright at rest. Default 0. A slight excess
        carries the pendulum into a catch region despite the input limit.

    Examples
    --------
    >>> from dynalab.models import FurutaPendulum
    >>> ctrl = EnergySwingUp(FurutaPendulum(), umax=0.5)
    >>> float(ctrl.energy([0.0, 0.0, 0.0, 0.0])), ctrl.acceleration([0.0, 3.0, 0.0, 0.0]) == 0
    (0.0, True)
    """

    def __init__(self, model: Any, umax: float, k: float = 100.0, amax: float = 30.0, E0: float = 0.0):
        from ..models import CartPole, FurutaPendulum

        p = getattr(model, "params", None)
        if isinstance(model, FurutaPendulum):
            self._J = p["I1"] + p["m1"] * p["l1"] ** 2
            self._mgl = p["m1"] * p["g"] * p["l1"]
        elif isinstance(model, CartPole):
            self._J = p["J"] + p["mp"] * p["l"] ** 2
            self._mgl = p["mp"] * p["g"] * p["l"]
        else:
            raise TypeError(_("`model` must be a FurutaPendulum or a CartPole, got {got}.")
                            .format(got=type(model).__name__))
        # both models: x = [base, pendulum angle from upright, base rate, pendulum rate]
        self.model = model
        self.umax = _positive(umax, "umax")
        self.k = _positive(k, "k")
        self.amax = _positive(amax, "amax")
        if isinstance(E0, bool) or not isinstance(E0, numbers.Real) or not math.isfinite(E0):
            raise ValueError(_("`E0` must be a finite number (J), got {E0!r}.").format(E0=E0))
        self.E0 = float(E0)

    def energy(self, x: Any) -> np.ndarray | float:
        """The pendulum's energy ``J dth^2/2 + m g l (cos th - 1)`` (J) of state(s) `x`."""
        x = np.asarray(x, dtype=float)
        th, dth = x[..., 1], x[..., 3]
        return 0.5 * self._J * dth * dth + self._mgl * (np.cos(th) - 1.0)

    def acceleration(self, x: Any) -> float:
        """The desired pivot acceleration ``sat_amax(k (E - E0) sign(dth cos th))``."""
        th, dth = float(x[1]), float(x[3])
        energy = 0.5 * self._J * dth * dth + self._mgl * (math.cos(th) - 1.0)
        s = dth * math.cos(th)
        sign = 1.0 if s > 0 else (-1.0 if s < 0 else 0.0)
        return min(max(self.k * (energy - self.E0) * sign, -self.amax), self.amax)

    def __call__(self, t, x):
        """The saturated input giving `acceleration`, shape ``(1,)``."""
        x = np.asarray(x, dtype=float)
        a = self.acceleration(x)
        q, dq = x[:2], x[2:]
        m = self.model
        M = m.mass_matrix(q)
        h = m.coriolis(q, dq) @ dq + m.gravity(q) + m.friction(dq)
        ddth = -(M[1, 0] * a + h[1]) / M[1, 1]  # the unactuated row
        u = M[0, 0] * a + M[0, 1] * ddth + h[0]  # the actuated row
        return np.array([min(max(u, -self.umax), self.umax)])

    def __repr__(self) -> str:
        return (f"EnergySwingUp({type(self.model).__name__}, umax={self.umax}, k={self.k}, "
                f"amax={self.amax}, E0={self.E0})")
