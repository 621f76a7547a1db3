"""Course classics with pendulums: damped driven pendulum, double pendulum, cart-pole."""

from __future__ import annotations

import math

import numpy as np

from .. import signals
from ..i18n import N_
from .base import MechanicalModel, Parameter
from .geometry import Geometry, finish, state_rows

__all__ = ["DrivenPendulum", "DoublePendulum", "CartPole"]


class DrivenPendulum(MechanicalModel):
    """Damped driven pendulum: a point mass on a massless rod with viscous pivot friction.

    ``th`` is the angle from the downward vertical; the input ``tau`` is a
    torque at the pivot::

        m l^2 ddth + b dth + m g l sin th = tau

    Default scenario: the chaotic regime of Baker & Gollub, in dimensionless
    form ``th'' + th'/q + sin th = A cos(w_D t')`` with ``q = 2``,
    ``A = 1.5``, ``w_D = 2/3`` and ``t' = w0 t``, ``w0 = sqrt(g/l)``. The
    default ``b = 1.566 N m s/rad`` is ``m l^2 w0 / q`` for the default
    ``m, l, g``, and the default input is the drive torque
    ``tau = 1.5 m g l cos((2/3) w0 t)``, computed from the model's current
    ``m, l, g``. Zero initial state.

    Parameters
    ----------
    **params : float
        Overrides of the parameters below (see `Model`).

    References
    ----------
    .. [1] G. L. Baker, J. P. Gollub, *Chaotic Dynamics: An Introduction*,
       2nd ed., Cambridge University Press, 1996, ch. 3.
    """

    name = "pendulum"
    description = N_("damped driven pendulum (point mass on a massless rod)")
    equations = (
        N_("th from the downward vertical (rad), tau torque at the pivot.\n\nDefault: the chaotic drive of Baker and Gollub, "
           "tau = 1.5 m g l cos((2/3) w0 t) with w0 = sqrt(g/l), from rest.")
    )
    coordinates = ("th",)
    coordinate_units = ("rad",)
    input_names = ("tau",)
    input_units = ("N m",)
    parameters = (
        Parameter("m", 1.0, "kg", N_("mass of the bob"), "positive"),
        Parameter("l", 1.0, "m", N_("length of the rod"), "positive"),
        Parameter("g", 9.81, "m/s^2", N_("gravitational acceleration"), "nonnegative"),
        Parameter("b", 1.566, "N m s/rad", N_("viscous friction at the pivot"), "nonnegative"),
    )

    def _setup(self) -> None:
        p = self.params
        self._M = np.array([[p["m"] * p["l"] ** 2]])
        self._mgl = p["m"] * p["g"] * p["l"]
        self._b = p["b"]

    @property
    def default_u(self) -> signals.Signal:
        """Drive torque ``1.5 m g l cos((2/3) sqrt(g/l) t)`` (N m)."""
        w0 = math.sqrt(self.params["g"] / self.params["l"])
        return signals.sine(1.5 * self._mgl, (2.0 / 3.0) * w0 / (2.0 * math.pi), phase=math.pi / 2)

    def mass_matrix(self, q: np.ndarray) -> np.ndarray:
        """``[[m l^2]]`` (kg m^2)."""
        return self._M.copy()

    def coriolis(self, q: np.ndarray, dq: np.ndarray) -> np.ndarray:
        """Zero: the inertia does not depend on ``th``."""
        return np.zeros((1, 1))

    def gravity(self, q: np.ndarray) -> np.ndarray:
        """``[m g l sin th]`` (N m)."""
        return np.array([self._mgl * math.sin(q[0])])

    def friction(self, dq: np.ndarray) -> np.ndarray:
        """``[b dth]`` (N m)."""
        return np.array([self._b * dq[0]])

    def potential_energy(self, q: np.ndarray) -> float:
        """``m g l (1 - cos th)`` (J), zero hanging down."""
        return self._mgl * (1.0 - math.cos(q[0]))

    def geometry(self, x) -> Geometry:
        """The rod and the bob in the vertical plane for state(s) `x` (m).

        Pivot at the origin, bob at ``l (sin th, -cos th)`` (``th = 0`` hanging
        straight down); the bob is traced.

        Parameters
        ----------
        x : array_like, shape (2,) or (n, 2)
            State(s) ``th, dth`` (rad, rad/s).

        Returns
        -------
        Geometry
        """
        rows, single = state_rows(self, x)
        length = self.params["l"]
        th = rows[:, 0]
        points = {"pivot": np.zeros((len(th), 2)),
                  "bob": length * np.stack([np.sin(th), -np.cos(th)], axis=1)}
        lim = (-1.2 * length, 1.2 * length)
        return finish(single, points, links=(("pivot", "bob"),), joints=("pivot", "bob"),
                      trace="bob", limits=(lim, lim))


    @staticmethod
    def kernel_constants_of(p):
        """Constants of :meth:`kernel` (floats, or arrays for a sweep)."""
        return p["m"] * p["l"] ** 2, p["m"] * p["g"] * p["l"], p["b"]

    @staticmethod
    def kernel(x, u, c, lib):
        """The state derivative in scalar form (see `Model`); equal to :meth:`rhs`."""
        ml2, mgl, b = c
        th, dth = x[0], x[1]
        return [dth, (u[0] - mgl * lib.sin(th) - b * dth) / ml2]


class DoublePendulum(MechanicalModel):
    """Planar double pendulum: two point masses on massless rods, absolute angles.

    ``th1`` and ``th2`` are the angles of rod 1 and rod 2 from the downward
    vertical (absolute angles). Inputs: ``tau1`` torque at the fixed pivot
    on rod 1, ``tau2`` torque at the elbow, acting on rod 2 and its reaction
    on rod 1, so the generalized forces are ``[tau1 - tau2, tau2]``.
    Viscous friction ``b1`` at the pivot and ``b2`` at the elbow (on the
    relative angle ``th2 - th1``). With ``d = th1 - th2``::

        M = [[(m1+m2) l1^2, m2 l1 l2 cos d], [m2 l1 l2 cos d, m2 l2^2]]
        C = m2 l1 l2 sin d [[0, dth2], [-dth1, 0]]
        g = [(m1+m2) g l1 sin th1, m2 g l2 sin th2]

    Default scenario: both rods horizontal (``th1 = th2 = pi/2``), released
    from rest, no torque and no friction: a chaotic motion.

    Parameters
    ----------
    **params : float
        Overrides of the parameters below (see `Model`).

    References
    ----------
    .. [1] H. Goldstein, C. Poole, J. Safko, *Classical Mechanics*, 3rd ed.,
       Addison-Wesley, 2002, sec. 1.6.
    """

    name = "double_pendulum"
    description = N_("planar double pendulum (point masses, absolute angles)")
    equations = (
        N_("Angles from the downward vertical (rad); tau1 acts at the pivot and tau2 at the "
           "elbow (the elbow torque reacts on the upper rod), b2 damps the relative angle.\n\n"
           "Default: both rods horizontal, released from rest.")
    )
    coordinates = ("th1", "th2")
    coordinate_units = ("rad", "rad")
    input_names = ("tau1", "tau2")
    input_units = ("N m", "N m")
    parameters = (
        Parameter("m1", 1.0, "kg", N_("mass at the end of rod 1"), "positive"),
        Parameter("m2", 1.0, "kg", N_("mass at the end of rod 2"), "positive"),
        Parameter("l1", 1.0, "m", N_("length of rod 1"), "positive"),
        Parameter("l2", 1.0, "m", N_("length of rod 2"), "positive"),
        Parameter("g", 9.81, "m/s^2", N_("gravitational acceleration"), "nonnegative"),
        Parameter("b1", 0.0, "N m s/rad", N_("viscous friction at the pivot"), "nonnegative"),
        Parameter("b2", 0.0, "N m s/rad", N_("viscous friction at the elbow"), "nonnegative"),
    )

    def _setup(self) -> None:
        p = self.params
        self._a = (p["m1"] + p["m2"]) * p["l1"] ** 2
        self._c = p["m2"] * p["l2"] ** 2
        self._k = p["m2"] * p["l1"] * p["l2"]
        self._g1 = (p["m1"] + p["m2"]) * p["g"] * p["l1"]
        self._g2 = p["m2"] * p["g"] * p["l2"]
        self._b1, self._b2 = p["b1"], p["b2"]

    @property
    def default_x0(self) -> np.ndarray:
        """Both rods horizontal, at rest: ``[pi/2, pi/2, 0, 0]``."""
        return np.array([math.pi / 2, math.pi / 2, 0.0, 0.0])

    def mass_matrix(self, q: np.ndarray) -> np.ndarray:
        """Mass matrix, shape (2, 2)."""
        m01 = self._k * math.cos(q[0] - q[1])
        return np.array([[self._a, m01], [m01, self._c]])

    def coriolis(self, q: np.ndarray, dq: np.ndarray) -> np.ndarray:
        """Coriolis matrix (Christoffel form), shape (2, 2)."""
        ks = self._k * math.sin(q[0] - q[1])
        return np.array([[0.0, ks * dq[1]], [-ks * dq[0], 0.0]])

    def gravity(self, q: np.ndarray) -> np.ndarray:
        """Gravity forces (N m)."""
        return np.array([self._g1 * math.sin(q[0]), self._g2 * math.sin(q[1])])

    def friction(self, dq: np.ndarray) -> np.ndarray:
        """Generalized joint friction ``[b1 dth1 - b2 w, b2 w]`` with ``w = dth2 - dth1`` (N m)."""
        w = self._b2 * (dq[1] - dq[0])
        return np.array([self._b1 * dq[0] - w, w])

    def input_forces(self, u: np.ndarray) -> np.ndarray:
        """Generalized forces ``[tau1 - tau2, tau2]`` of the joint torques (N m)."""
        return np.array([u[0] - u[1], u[1]])

    def potential_energy(self, q: np.ndarray) -> float:
        """``-(m1+m2) g l1 cos th1 - m2 g l2 cos th2`` (J), zero with the pivot height as reference."""
        return -self._g1 * math.cos(q[0]) - self._g2 * math.cos(q[1])

    def geometry(self, x) -> Geometry:
        """Both rods and masses in the vertical plane for state(s) `x` (m).

        Pivot at the origin, elbow at ``l1 (sin th1, -cos th1)``, tip at
        ``elbow + l2 (sin th2, -cos th2)`` (absolute angles from the downward
        vertical); the tip is traced.

        Parameters
        ----------
        x : array_like, shape (4,) or (n, 4)
            State(s) ``th1, th2, dth1, dth2`` (rad, rad/s).

        Returns
        -------
        Geometry
        """
        rows, single = state_rows(self, x)
        p = self.params
        th1, th2 = rows[:, 0], rows[:, 1]
        elbow = p["l1"] * np.stack([np.sin(th1), -np.cos(th1)], axis=1)
        points = {"pivot": np.zeros((len(th1), 2)), "elbow": elbow,
                  "tip": elbow + p["l2"] * np.stack([np.sin(th2), -np.cos(th2)], axis=1)}
        reach = 1.1 * (p["l1"] + p["l2"])
        return finish(single, points, links=(("pivot", "elbow"), ("elbow", "tip")),
                      joints=("pivot", "elbow", "tip"), trace="tip",
                      limits=((-reach, reach), (-reach, reach)))


    @staticmethod
    def kernel_constants_of(p):
        """Constants of :meth:`kernel` (floats, or arrays for a sweep)."""
        return ((p["m1"] + p["m2"]) * p["l1"] ** 2, p["m2"] * p["l2"] ** 2,
                p["m2"] * p["l1"] * p["l2"], (p["m1"] + p["m2"]) * p["g"] * p["l1"],
                p["m2"] * p["g"] * p["l2"], p["b1"], p["b2"])

    @staticmethod
    def kernel(x, u, c, lib):
        """The state derivative in scalar form (see `Model`): ``tau - C dq - g - friction``
        as :meth:`rhs` forms it, the 2 x 2 mass matrix solved by Cramer's rule (equal to
        :meth:`rhs` to round-off)."""
        a, cc, k, g1, g2, b1, b2 = c
        th1, th2, dth1, dth2 = x[0], x[1], x[2], x[3]
        d = th1 - th2
        m01 = k * lib.cos(d)
        ks = k * lib.sin(d)
        w = b2 * (dth2 - dth1)
        f0 = u[0] - u[1] - ks * dth2 * dth2 - g1 * lib.sin(th1) - (b1 * dth1 - w)
        f1 = u[1] + ks * dth1 * dth1 - g2 * lib.sin(th2) - w
        det = a * cc - m01 * m01
        return [dth1, dth2, (cc * f0 - m01 * f1) / det, (a * f1 - m01 * f0) / det]


class CartPole(MechanicalModel):
    """Cart-pole: an inverted pendulum (rigid pole) on a cart driven by a horizontal force.

    ``x`` is the cart position, ``th`` the pole angle from the upward
    vertical (positive in the direction of positive ``x`` at the top). The
    pole has mass ``mp``, its centre of mass at ``l`` from the pivot and
    inertia ``J`` about its centre of mass (default: a uniform rod of
    length ``2 l``, ``J = mp (2 l)^2 / 12``, as in Barto et al.). Input: the
    force ``F`` on the cart. Viscous friction ``bc`` on the cart and ``bp`` at
    the pivot::

        M = [[mc+mp, mp l cos th], [mp l cos th, J + mp l^2]]
        C = [[0, -mp l sin th dth], [0, 0]]
        g = [0, -mp g l sin th]

    Default scenario: released from rest 0.1 rad off upright, no force; the
    pole falls while the cart recoils.

    Parameters
    ----------
    **params : float
        Overrides of the parameters below (see `Model`).

    References
    ----------
    .. [1] A. G. Barto, R. S. Sutton, C. W. Anderson, "Neuronlike adaptive
       elements that can solve difficult learning control problems", IEEE
       Trans. Systems, Man, and Cybernetics 13 (5), 1983, 834-846.
    """

    name = "cartpole"
    description = N_("cart-pole: inverted pendulum on a cart pushed by a force")
    equations = (
        N_("x cart position (m), th pole angle from upright (rad), F force on the cart (N). "
           "\n\nDefault: released 0.1 rad off upright, F = 0.")
    )
    coordinates = ("x", "th")
    coordinate_units = ("m", "rad")
    input_names = ("F",)
    input_units = ("N",)
    parameters = (
        Parameter("mc", 1.0, "kg", N_("mass of the cart"), "positive"),
        Parameter("mp", 0.1, "kg", N_("mass of the pole"), "positive"),
        Parameter("l", 0.5, "m", N_("pivot to centre of mass of the pole"), "positive"),
        Parameter("J", 0.1 * 1.0**2 / 12.0, "kg m^2", N_("inertia of the pole about its centre of mass"), "nonnegative"),
        Parameter("g", 9.81, "m/s^2", N_("gravitational acceleration"), "nonnegative"),
        Parameter("bc", 0.0, "N s/m", N_("viscous friction of the cart"), "nonnegative"),
        Parameter("bp", 0.0, "N m s/rad", N_("viscous friction at the pivot"), "nonnegative"),
    )

    def _setup(self) -> None:
        p = self.params
        self._mt = p["mc"] + p["mp"]
        self._ml = p["mp"] * p["l"]
        self._e = p["J"] + p["mp"] * p["l"] ** 2
        self._mgl = p["mp"] * p["g"] * p["l"]
        self._bc, self._bp = p["bc"], p["bp"]

    @property
    def default_x0(self) -> np.ndarray:
        """At rest, pole 0.1 rad off upright: ``[0, 0.1, 0, 0]``."""
        return np.array([0.0, 0.1, 0.0, 0.0])

    def mass_matrix(self, q: np.ndarray) -> np.ndarray:
        """Mass matrix, shape (2, 2)."""
        m01 = self._ml * math.cos(q[1])
        return np.array([[self._mt, m01], [m01, self._e]])

    def coriolis(self, q: np.ndarray, dq: np.ndarray) -> np.ndarray:
        """Coriolis matrix (Christoffel form), shape (2, 2)."""
        return np.array([[0.0, -self._ml * math.sin(q[1]) * dq[1]], [0.0, 0.0]])

    def gravity(self, q: np.ndarray) -> np.ndarray:
        """``[0, -mp g l sin th]`` (N, N m)."""
        return np.array([0.0, -self._mgl * math.sin(q[1])])

    def friction(self, dq: np.ndarray) -> np.ndarray:
        """``[bc dx, bp dth]`` (N, N m)."""
        return np.array([self._bc * dq[0], self._bp * dq[1]])

    def input_forces(self, u: np.ndarray) -> np.ndarray:
        """The force acts on the cart: ``[F, 0]``."""
        return np.array([u[0], 0.0])

    def potential_energy(self, q: np.ndarray) -> float:
        """``mp g l cos th`` (J), zero at the pivot height."""
        return self._mgl * math.cos(q[1])

    #: Drawing constants (m): width and height of the cart (the model has no size).
    DRAW_CART = (0.4, 0.2)

    def geometry(self, x) -> Geometry:
        """The cart, its rail and the pole for state(s) `x` (m).

        The pivot is the centre of the cart's top at ``(x, 0)``; the pole (a rod
        of length ``2 l``, centre of mass at ``l``) ends at
        ``(x + 2 l sin th, 2 l cos th)`` (``th`` from upright, positive toward
        ``+x``). The rail spans the cart's travel; the pole's tip is traced.

        Parameters
        ----------
        x : array_like, shape (4,) or (n, 4)
            State(s) ``x, th, dx, dth`` (m, rad, m/s, rad/s).

        Returns
        -------
        Geometry
        """
        rows, single = state_rows(self, x)
        pole = 2.0 * self.params["l"]
        cx, th = rows[:, 0], rows[:, 1]
        zero = np.zeros_like(cx)
        w, h = self.DRAW_CART
        points = {"pivot": np.stack([cx, zero], axis=1),
                  "tip": np.stack([cx + pole * np.sin(th), pole * np.cos(th)], axis=1)}
        for name, dx, dy in (("c0", -w / 2, 0.0), ("c1", w / 2, 0.0), ("c2", w / 2, -h),
                             ("c3", -w / 2, -h)):
            points[name] = np.stack([cx + dx, zero + dy], axis=1)
        ends = (float(np.min(cx)) - w, float(np.max(cx)) + w)
        points["rail0"] = np.tile([ends[0], -h], (len(cx), 1))
        points["rail1"] = np.tile([ends[1], -h], (len(cx), 1))
        links = (("c0", "c1"), ("c1", "c2"), ("c2", "c3"), ("c3", "c0"), ("rail0", "rail1"),
                 ("pivot", "tip"))
        return finish(single, points, links=links, joints=("pivot", "tip"), trace="tip")


    @staticmethod
    def kernel_constants_of(p):
        """Constants of :meth:`kernel` (floats, or arrays for a sweep)."""
        return (p["mc"] + p["mp"], p["mp"] * p["l"], p["J"] + p["mp"] * p["l"] ** 2,
                p["mp"] * p["g"] * p["l"], p["bc"], p["bp"])

    @staticmethod
    def kernel(x, u, c, lib):
        """The state derivative in scalar form (see `Model`), the 2 x 2 mass matrix solved
        by Cramer's rule (equal to :meth:`rhs` to round-off)."""
        mt, ml, e, mgl, bc, bp = c
        th, dx, dth = x[1], x[2], x[3]
        s = lib.sin(th)
        m01 = ml * lib.cos(th)
        f0 = u[0] + ml * s * dth * dth - bc * dx
        f1 = mgl * s - bp * dth
        det = mt * e - m01 * m01
        return [dx, dth, (e * f0 - m01 * f1) / det, (mt * f1 - m01 * f0) / det]
