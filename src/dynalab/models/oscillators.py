"""Course classics: mass-spring-damper, Duffing and Van der Pol oscillators."""

from __future__ import annotations

import math

import numpy as np

from .. import signals
from ..i18n import N_
from .base import MechanicalModel, Model, Parameter, check_state
from .geometry import Geometry, finish, state_rows

__all__ = ["MassSpringDamper", "Duffing", "VanDerPol"]


class MassSpringDamper(MechanicalModel):
    """Mass-spring-damper driven by a force::

        m ddx + c dx + k x = F

    Default scenario: unit step response, ``F = 1 N`` from rest; the mass
    settles at ``F / k = 0.05 m`` with damping ratio
    ``c / (2 sqrt(k m)) = 0.11``.

    Parameters
    ----------
    **params : float
        Overrides of the parameters below (see `Model`).

    References
    ----------
    .. [1] K. Ogata, *System Dynamics*, 4th ed., Pearson, 2004, ch. 3.
    """

    name = "mass_spring_damper"
    description = N_("mass-spring-damper driven by a force")
    equations = (
        N_("x displacement from the spring's rest length (m), F force (N).\n\n"
           "Default: step response to F = 1 N from rest.")
    )
    coordinates = ("x",)
    coordinate_units = ("m",)
    input_names = ("F",)
    input_units = ("N",)
    parameters = (
        Parameter("m", 1.0, "kg", N_("mass"), "positive"),
        Parameter("c", 1.0, "N s/m", N_("viscous damping coefficient"), "nonnegative"),
        Parameter("k", 20.0, "N/m", N_("spring stiffness"), "nonnegative"),
    )

    def _setup(self) -> None:
        p = self.params
        self._M = np.array([[p["m"]]])
        self._c, self._k = p["c"], p["k"]

    @property
    def default_u(self) -> np.ndarray:
        """Constant force ``[1.0]`` N (a unit step at ``t = 0``)."""
        return np.array([1.0])

    def mass_matrix(self, q: np.ndarray) -> np.ndarray:
        """``[[m]]`` (kg)."""
        return self._M.copy()

    def coriolis(self, q: np.ndarray, dq: np.ndarray) -> np.ndarray:
        """Zero."""
        return np.zeros((1, 1))

    def gravity(self, q: np.ndarray) -> np.ndarray:
        """The spring force ``[k x]`` (N), the gradient of the potential energy."""
        return np.array([self._k * q[0]])

    def friction(self, dq: np.ndarray) -> np.ndarray:
        """``[c dx]`` (N)."""
        return np.array([self._c * dq[0]])

    def potential_energy(self, q: np.ndarray) -> float:
        """Spring energy ``k x^2 / 2`` (J)."""
        return 0.5 * self._k * float(q[0]) ** 2

    #: Drawing constants (m): spring length at ``x = 0``, block width and height.
    DRAW_REST, DRAW_BLOCK = 0.25, (0.1, 0.08)

    def geometry(self, x) -> Geometry:
        """Wall, spring zig-zag and block on the floor for state(s) `x` (m).

        The wall is at ``0``, the block's left face at ``DRAW_REST + x`` (the
        displacement is drawn at true scale); the spring joins them at
        mid-height of the block.

        Parameters
        ----------
        x : array_like, shape (2,) or (n, 2)
            State(s) ``x, dx`` (m, m/s).

        Returns
        -------
        Geometry
        """
        from .geometry import zigzag

        rows, single = state_rows(self, x)
        pos = rows[:, 0]
        n = len(pos)
        w, h = self.DRAW_BLOCK
        left = self.DRAW_REST + pos
        zero = np.zeros(n)
        points = {"wall0": np.tile([0.0, 0.0], (n, 1)), "wall1": np.tile([0.0, 1.5 * h], (n, 1)),
                  "floor": np.tile([float(np.max(left)) + 2 * w, 0.0], (n, 1))}
        for name, dx, dy in (("b0", 0.0, 0.0), ("b1", w, 0.0), ("b2", w, h), ("b3", 0.0, h)):
            points[name] = np.stack([left + dx, zero + dy], axis=1)
        spring, spring_links = zigzag(np.tile([0.0, h / 2], (n, 1)),
                                      np.stack([left, zero + h / 2], axis=1), 8, 0.6 * h, "s")
        points.update(spring)
        links = (("wall0", "wall1"), ("wall0", "floor"), ("b0", "b1"), ("b1", "b2"),
                 ("b2", "b3"), ("b3", "b0"), *spring_links)
        return finish(single, points, links=links)


    @staticmethod
    def kernel_constants_of(p):
        """Constants of :meth:`kernel` (floats, or arrays for a sweep)."""
        return p["m"], p["c"], p["k"]

    @staticmethod
    def kernel(x, u, c, lib):
        """The state derivative in scalar form (see `Model`); equal to :meth:`rhs`."""
        m, damping, k = c
        pos, vel = x[0], x[1]
        return [vel, (u[0] - k * pos - damping * vel) / m]


class Duffing(Model):
    """Duffing oscillator, per unit mass::

        ddx + delta dx + alpha x + beta x^3 = F

    With ``alpha < 0 < beta`` the potential ``alpha x^2/2 + beta x^4/4`` is
    a double well with minima at ``x = +-sqrt(-alpha/beta)``.

    Default scenario: the classic chaotic forced double well,
    ``delta = 0.3``, ``alpha = -1``, ``beta = 1``,
    ``F = 0.5 cos(1.2 t)``, starting at rest at ``x = 1`` (bottom of the
    right well).

    Parameters
    ----------
    **params : float
        Overrides of the parameters below (see `Model`).

    References
    ----------
    .. [1] J. Guckenheimer, P. Holmes, *Nonlinear Oscillations, Dynamical
       Systems, and Bifurcations of Vector Fields*, Springer, 1983, sec. 2.2.
    """

    name = "duffing"
    description = N_("Duffing oscillator (forced, cubic stiffness; double well by default)")
    equations = (
        N_("Per unit mass: x position (m), dx velocity (m/s), F acceleration (m/s^2).\n\n"
           "Default: chaotic double well, alpha = -1, beta = 1, delta = 0.3, F = 0.5 cos(1.2 t), "
           "from rest at x = 1.")
    )
    state_names = ("x", "dx")
    state_units = ("m", "m/s")
    input_names = ("F",)
    input_units = ("m/s^2",)
    parameters = (
        Parameter("delta", 0.3, "1/s", N_("damping coefficient"), "nonnegative"),
        Parameter("alpha", -1.0, "1/s^2", N_("linear stiffness (negative: double well)")),
        Parameter("beta", 1.0, "1/(m^2 s^2)", N_("cubic stiffness")),
    )

    def _setup(self) -> None:
        p = self.params
        self._delta, self._alpha, self._beta = p["delta"], p["alpha"], p["beta"]

    @property
    def default_x0(self) -> np.ndarray:
        """At rest at the bottom of the right well: ``[1, 0]``."""
        return np.array([1.0, 0.0])

    @property
    def default_u(self) -> signals.Signal:
        """Forcing ``0.5 cos(1.2 t)`` (m/s^2)."""
        return signals.sine(0.5, 1.2 / (2.0 * math.pi), phase=math.pi / 2)

    def rhs(self, t: float, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """``[dx, F - delta dx - alpha x - beta x^3]``; see `Model.rhs`."""
        pos, vel = x[0], x[1]
        return np.array([vel, u[0] - self._delta * vel - self._alpha * pos - self._beta * pos**3])

    def energy(self, x: np.ndarray) -> np.ndarray | float:
        """Energy per unit mass ``dx^2/2 + alpha x^2/2 + beta x^4/4`` (J/kg); see `Model.energy`."""
        x = np.asarray(x, dtype=float)
        if x.ndim == 2:
            return np.array([self.energy(row) for row in x])
        check_state(self, x)
        pos, vel = x
        return 0.5 * vel**2 + 0.5 * self._alpha * pos**2 + 0.25 * self._beta * pos**4

    def geometry(self, x) -> Geometry:
        """The state as a moving point on the phase plane, its path traced.

        Parameters
        ----------
        x : array_like, shape (2,) or (n, 2)
            State(s) ``x, dx`` (m, m/s).

        Returns
        -------
        Geometry
            One point ``state`` at ``(x, dx)``; the axes are the states with units.
        """
        from ..plotting import axis_label

        rows, single = state_rows(self, x)
        return finish(single, {"state": rows[:, :2].copy()}, joints=("state",), trace="state",
                      labels=tuple(axis_label(n, u) for n, u in zip(self.state_names,
                                                                     self.state_units)))


    @staticmethod
    def kernel_constants_of(p):
        """Constants of :meth:`kernel` (floats, or arrays for a sweep)."""
        return p["delta"], p["alpha"], p["beta"]

    @staticmethod
    def kernel(x, u, c, lib):
        """The state derivative in scalar form (see `Model`); equal to :meth:`rhs`."""
        delta, alpha, beta = c
        pos, vel = x[0], x[1]
        return [vel, u[0] - delta * vel - alpha * pos - beta * lib.pow(pos, 3.0)]


class VanDerPol(Model):
    """Van der Pol oscillator (unforced)::

        ddx - mu (1 - x^2) dx + x = 0

    written as ``dx/dt = y``, ``dy/dt = mu (1 - x^2) y - x``. For ``mu > 0``
    every solution but the origin tends to a unique limit cycle; ``mu``
    large makes it a relaxation oscillation (and the ODE stiff).

    Default scenario: ``mu = 1``, from ``x = 2``, ``y = 0`` (near the limit
    cycle). The system is dimensionless.

    Parameters
    ----------
    **params : float
        Overrides of the parameters below (see `Model`).

    References
    ----------
    .. [1] S. H. Strogatz, *Nonlinear Dynamics and Chaos*, 2nd ed., CRC
       Press, 2015, sec. 7.5.
    """

    name = "vanderpol"
    description = N_("Van der Pol oscillator (self-excited, limit cycle)")
    equations = (
        N_("The second-order van der Pol oscillator as two states: x and its derivative y "
           "(dimensionless).\n\n"
           "Default: mu = 1 from x = 2, y = 0.")
    )
    state_names = ("x", "y")
    state_units = ("1", "1")
    parameters = (Parameter("mu", 1.0, "1", N_("nonlinear damping strength")),)

    def _setup(self) -> None:
        self._mu = self.params["mu"]

    @property
    def default_x0(self) -> np.ndarray:
        """``[2, 0]``."""
        return np.array([2.0, 0.0])

    def rhs(self, t: float, x: np.ndarray, u: np.ndarray | None = None) -> np.ndarray:
        """``[y, mu (1 - x^2) y - x]``; see `Model.rhs` (`u` is ignored)."""
        pos, vel = x[0], x[1]
        return np.array([vel, self._mu * (1.0 - pos * pos) * vel - pos])

    def geometry(self, x) -> Geometry:
        """The state as a moving point on the phase plane, its path traced.

        Parameters
        ----------
        x : array_like, shape (2,) or (n, 2)
            State(s) ``x, y`` (1, 1).

        Returns
        -------
        Geometry
            One point ``state`` at ``(x, y)``; the axes are the states with units.
        """
        from ..plotting import axis_label

        rows, single = state_rows(self, x)
        return finish(single, {"state": rows[:, :2].copy()}, joints=("state",), trace="state",
                      labels=tuple(axis_label(n, u) for n, u in zip(self.state_names,
                                                                     self.state_units)))


    @staticmethod
    def kernel_constants_of(p):
        """Constants of :meth:`kernel` (floats, or arrays for a sweep)."""
        return (p["mu"],)

    @staticmethod
    def kernel(x, u, c, lib):
        """The state derivative in scalar form (see `Model`); equal to :meth:`rhs`."""
        mu, = c
        pos, vel = x[0], x[1]
        return [vel, mu * (1.0 - pos * pos) * vel - pos]
