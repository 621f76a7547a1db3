"""The 4-DOF SCARA robot of the source paper (section III.a, eq. 2, Table 1)."""

from __future__ import annotations

import math

import numpy as np

from ..i18n import N_
from .base import MechanicalModel, Parameter
from .spd import solve_spd
from .geometry import Geometry, finish, state_rows

__all__ = ["Scara"]


class Scara(MechanicalModel):
    """SCARA robot with three revolute joints and one prismatic joint.

    Joints 1-3 rotate about vertical axes, so they move in the horizontal
    plane and store no potential energy; joint 4 is the vertical (prismatic)
    displacement ``q4`` of the end effector, positive upward, and only the
    mass ``m4`` moves with it. Joint 3 carries the masses ``m3`` and ``m4``
    at the end of link 2. The model is the paper's eq. 2 with viscous
    friction ``B dq`` (errata 1-2 of ``/work/shared/paper/README.md``
    applied: the velocity vector is ``dq1..dq4`` and ``M`` is symmetric)::

        M(q) ddq + C(q, dq) dq + B dq + g = tau

        M11 = I1+I2+I3+I4 + m1 lc1^2 + m2 l1^2 + m2 (lc2^2 + 2 l1 lc2 cos q2)
              + (m3+m4)(l1^2 + l2^2 + 2 l1 l2 cos q2)
        M12 = I2+I3+I4 + m2 (lc2^2 + l1 lc2 cos q2) + (m3+m4)(l2^2 + l1 l2 cos q2)
        M13 = M23 = M33 = I3+I4,  M22 = I2+I3+I4 + m2 lc2^2 + (m3+m4) l2^2
        M44 = m4,  M14 = M24 = M34 = 0
        h = (m2 lc2 + (m3+m4) l2) l1 sin q2
        C11 = -h dq2,  C12 = -h (dq1+dq2),  C21 = h dq1,  other C entries 0
        g = [0, 0, 0, m4 g]

    The paper's ``C`` is exactly the Christoffel-symbol choice, so
    ``dM/dt - 2C`` is skew-symmetric.

    Defaults are Table 1 of the paper; its inertias are given as multiples
    of the masses (``I1 = 0.02 m1``, ``I2 = 0.08 m2``, ``I3 = 0.05 m3``,
    ``I4 = 0.02 m4``) and are stored here as numbers, so changing a mass
    does not change an inertia. Table 1 gives one friction coefficient
    ``Bi = 0.5`` for every joint: N m s/rad for the revolute joints, N s/m
    for the prismatic one.

    Default scenario: the paper's run, zero initial state and constant
    inputs ``tau = [3, 2, 0, 30]`` (N m, N m, N m, N) for 10 s. Note that
    ``tau4 = 30 N`` slightly exceeds the weight ``m4 g = 29.43 N``, so the
    end effector slowly rises.

    Parameters
    ----------
    **params : float
        Overrides of the parameters below (see `Model`).

    References
    ----------
    .. [1] Torres, Arredondo, Martinez, Ocampo, "GNU-Octave como alternativa
       de simulacion de sistemas dinamicos no lineales en la ensenanza de la
       ingenieria", Universidad de Guanajuato, eq. 2 and Table 1.
    .. [2] F. L. Lewis, D. M. Dawson, C. T. Abdallah, *Robot Manipulator
       Control*, 2nd ed., CRC Press, 2006.

    Examples
    --------
    >>> import numpy as np
    >>> robot = Scara()
    >>> robot.state_names[:4], robot.input_units
    (('q1', 'q2', 'q3', 'q4'), ('N m', 'N m', 'N m', 'N'))
    >>> dx = robot.rhs(0.0, robot.default_x0, robot.default_u)
    >>> round(float(dx[7]), 4)  # (30 - m4 g) / m4, in m/s^2
    0.19
    """

    name = "scara"
    description = N_("SCARA robot, 4 DOF (3 revolute + 1 prismatic), the paper's case 1")
    equations = (
        N_("q1, q2, q3 revolute joints in the horizontal plane (rad), q4 the vertical "
           "displacement of the end effector (m, up); gravity acts on q4 only, B1..B4 are the "
           "joints' viscous friction, tau1..tau4 the joint torques and force.\n\n"
           "Default: the paper's run, tau = [3, 2, 0, 30] from rest.")
    )
    coordinates = ("q1", "q2", "q3", "q4")
    coordinate_units = ("rad", "rad", "rad", "m")
    input_names = ("tau1", "tau2", "tau3", "tau4")
    input_units = ("N m", "N m", "N m", "N")
    parameters = (
        Parameter("m1", 15.0, "kg", N_("mass of link 1"), "positive"),
        Parameter("m2", 12.0, "kg", N_("mass of link 2"), "positive"),
        Parameter("m3", 3.0, "kg", N_("mass of link 3"), "positive"),
        Parameter("m4", 3.0, "kg", N_("mass of link 4 (moves vertically)"), "positive"),
        Parameter("l1", 0.50, "m", N_("length of link 1"), "positive"),
        Parameter("l2", 0.40, "m", N_("length of link 2"), "positive"),
        Parameter("lc1", 0.25, "m", N_("joint 1 to centre of mass of link 1"), "nonnegative"),
        Parameter("lc2", 0.20, "m", N_("joint 2 to centre of mass of link 2"), "nonnegative"),
        Parameter("I1", 0.02 * 15.0, "kg m^2", N_("inertia of link 1 about its centre of mass (0.02 m1)"), "positive"),
        Parameter("I2", 0.08 * 12.0, "kg m^2", N_("inertia of link 2 about its centre of mass (0.08 m2)"), "positive"),
        Parameter("I3", 0.05 * 3.0, "kg m^2", N_("inertia of link 3 about the joint 3 axis (0.05 m3)"), "positive"),
        Parameter("I4", 0.02 * 3.0, "kg m^2", N_("inertia of link 4 about the joint 3 axis (0.02 m4)"), "positive"),
        Parameter("g", 9.81, "m/s^2", N_("gravitational acceleration"), "nonnegative"),
        Parameter("B1", 0.5, "N m s/rad", N_("viscous friction of joint 1"), "nonnegative"),
        Parameter("B2", 0.5, "N m s/rad", N_("viscous friction of joint 2"), "nonnegative"),
        Parameter("B3", 0.5, "N m s/rad", N_("viscous friction of joint 3"), "nonnegative"),
        Parameter("B4", 0.5, "N s/m", N_("viscous friction of joint 4 (prismatic)"), "nonnegative"),
    )

    def _setup(self) -> None:
        p = self.params
        m34 = p["m3"] + p["m4"]
        i34 = p["I3"] + p["I4"]
        # M11 = a11 + 2 b cos q2, M12 = a12 + b cos q2, M22 = a22, with
        # b = l1 (m2 lc2 + (m3+m4) l2) (so h = b sin q2).
        self._b = p["l1"] * (p["m2"] * p["lc2"] + m34 * p["l2"])
        self._a11 = (
            p["I1"] + p["I2"] + i34
            + p["m1"] * p["lc1"] ** 2 + p["m2"] * p["l1"] ** 2 + p["m2"] * p["lc2"] ** 2
            + m34 * (p["l1"] ** 2 + p["l2"] ** 2)
        )
        self._a22 = p["I2"] + i34 + p["m2"] * p["lc2"] ** 2 + m34 * p["l2"] ** 2
        self._a33 = i34
        self._m4 = p["m4"]
        self._weight = p["m4"] * p["g"]
        self._B = np.array([p["B1"], p["B2"], p["B3"], p["B4"]])

    @property
    def default_u(self) -> np.ndarray:
        """The paper's torques ``[3, 2, 0, 30]`` (N m, N m, N m, N), eq. 10."""
        return np.array([3.0, 2.0, 0.0, 30.0])

    def mass_matrix(self, q: np.ndarray) -> np.ndarray:
        """Mass matrix of eq. 2, shape (4, 4)."""
        bc = self._b * math.cos(q[1])
        a33 = self._a33
        m12 = self._a22 + bc
        return np.array(
            [
                [self._a11 + 2.0 * bc, m12, a33, 0.0],
                [m12, self._a22, a33, 0.0],
                [a33, a33, a33, 0.0],
                [0.0, 0.0, 0.0, self._m4],
            ]
        )

    def coriolis(self, q: np.ndarray, dq: np.ndarray) -> np.ndarray:
        """Coriolis matrix of eq. 2 (Christoffel form), shape (4, 4)."""
        h = self._b * math.sin(q[1])
        C = np.zeros((4, 4))
        C[0, 0] = -h * dq[1]
        C[0, 1] = -h * (dq[0] + dq[1])
        C[1, 0] = h * dq[0]
        return C

    def solve_mass(self, q: np.ndarray, force: np.ndarray) -> np.ndarray:
        """``M^-1 force``: ``M`` is block diagonal (revolute 3 x 3 block, then ``m4``)."""
        out = np.empty(4)
        out[:3] = solve_spd(self.mass_matrix(q)[:3, :3], force[:3])
        out[3] = force[3] / self._m4
        return out

    def gravity(self, q: np.ndarray) -> np.ndarray:
        """Gravity vector ``[0, 0, 0, m4 g]`` (N m, N m, N m, N)."""
        return np.array([0.0, 0.0, 0.0, self._weight])

    def friction(self, dq: np.ndarray) -> np.ndarray:
        """Viscous friction ``B dq``."""
        return self._B * dq

    def potential_energy(self, q: np.ndarray) -> float:
        """Potential energy ``m4 g q4`` (J), zero at ``q4 = 0``."""
        return self._weight * float(q[3])

    #: Drawing constants (m): height of the column carrying the arm, and how far the tool
    #: tip hangs below the arm plane at ``q4 = 0``. The paper gives no heights.
    DRAW_HEIGHT = 0.6
    DRAW_TOOL = 0.3

    def geometry(self, x) -> Geometry:
        """The robot in 3-D for state(s) `x`: column, links 1-2, quill and tool tip (m).

        Joint 1 at the top of a column of height `DRAW_HEIGHT`; the elbow at
        ``l1 (cos q1, sin q1)`` and the quill at ``elbow + l2 (cos(q1+q2), sin(q1+q2))``
        (forward kinematics with the model's ``l1``, ``l2``), all in the plane
        ``z = DRAW_HEIGHT``. The tool tip is below the quill at
        ``z = DRAW_HEIGHT - DRAW_TOOL + q4`` (``q4`` up); a short mark at the tip
        shows the tool angle ``q1 + q2 + q3``. The tip is traced. ``z`` has its own
        scale (``q4`` may travel metres while the arm spans ``l1 + l2``).

        Parameters
        ----------
        x : array_like, shape (8,) or (n, 8)
            State(s) ``q1..q4, dq1..dq4`` (rad, m, rad/s, m/s).

        Returns
        -------
        Geometry
        """
        rows, single = state_rows(self, x)
        p = self.params
        q1, q2, q3, q4 = rows[:, 0], rows[:, 1], rows[:, 2], rows[:, 3]
        h = np.full_like(q1, self.DRAW_HEIGHT)
        zero = np.zeros_like(q1)
        a12 = q1 + q2
        ex, ey = p["l1"] * np.cos(q1), p["l1"] * np.sin(q1)
        qx, qy = ex + p["l2"] * np.cos(a12), ey + p["l2"] * np.sin(a12)
        tip_z = h - self.DRAW_TOOL + q4
        mark = 0.2 * p["l2"]  # tool mark length: visible, shorter than the links
        a123 = a12 + q3
        points = {
            "base": np.stack([zero, zero, zero], axis=1),
            "joint1": np.stack([zero, zero, h], axis=1),
            "elbow": np.stack([ex, ey, h], axis=1),
            "quill": np.stack([qx, qy, h], axis=1),
            "tip": np.stack([qx, qy, tip_z], axis=1),
            "tool": np.stack([qx + mark * np.cos(a123), qy + mark * np.sin(a123), tip_z], axis=1),
        }
        return finish(single, points,
                      links=(("base", "joint1"), ("joint1", "elbow"), ("elbow", "quill"),
                             ("quill", "tip"), ("tip", "tool")),
                      joints=("joint1", "elbow", "quill", "tip"), trace="tip", dim=3,
                      view=(30.0, -60.0), equal=False)

    @staticmethod
    def kernel_constants_of(p):
        """Constants of :meth:`kernel` from the parameters (floats, or arrays for a sweep)."""
        m34 = p["m3"] + p["m4"]
        i34 = p["I3"] + p["I4"]
        b = p["l1"] * (p["m2"] * p["lc2"] + m34 * p["l2"])
        a11 = (p["I1"] + p["I2"] + i34
               + p["m1"] * p["lc1"] ** 2 + p["m2"] * p["l1"] ** 2 + p["m2"] * p["lc2"] ** 2
               + m34 * (p["l1"] ** 2 + p["l2"] ** 2))
        a22 = p["I2"] + i34 + p["m2"] * p["lc2"] ** 2 + m34 * p["l2"] ** 2
        return (a11, a22, i34, a22 - i34, b, p["m4"], p["m4"] * p["g"],
                p["B1"], p["B2"], p["B3"], p["B4"])

    @staticmethod
    def kernel(x, u, c, lib):
        """The state derivative in scalar form (floats, or one array per component).

        The 3 x 3 revolute block of ``M`` is solved in closed form from its
        structure (rows 1-2 and 2-3 differ only in two entries). Equal to
        :meth:`rhs` to round-off.
        """
        a11, a22, a33, a2233, b, m4, weight, B1, B2, B3, B4 = c
        tau1, tau2, tau3, tau4 = u
        q2 = x[1]
        dq1, dq2, dq3, dq4 = x[4], x[5], x[6], x[7]
        bc = b * lib.cos(q2)
        h = b * lib.sin(q2)
        m11 = a11 + 2.0 * bc
        m12 = a22 + bc
        # tau - C dq - B dq - g, with C11 = -h dq2, C12 = -h (dq1 + dq2), C21 = h dq1
        f1 = tau1 - (-h * dq2 * dq1 - h * (dq1 + dq2) * dq2) - B1 * dq1
        f2 = tau2 - h * dq1 * dq1 - B2 * dq2
        f3 = tau3 - B3 * dq3
        f4 = tau4 - B4 * dq4 - weight
        # M z = f for the block [[m11, m12, a33], [m12, a22, a33], [a33, a33, a33]]:
        # row differences leave a 2 x 2 system in z1, z2 (closed form), then z3.
        g12 = f1 - f2
        g23 = f2 - f3
        p11 = m11 - m12
        p21 = m12 - a33
        det = p11 * a2233 - bc * p21
        z1 = (g12 * a2233 - bc * g23) / det
        z2 = (p11 * g23 - p21 * g12) / det
        z3 = f3 / a33 - z1 - z2
        return [dq1, dq2, dq3, dq4, z1, z2, z3, f4 / m4]
