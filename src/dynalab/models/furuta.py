"""The rotary inverted (Furuta) pendulum of the source paper (section III.b, eqs. 8-9, Table 2)."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from .. import signals
from ..i18n import N_, _
from .base import MechanicalModel, Parameter
from .geometry import Geometry, finish, state_rows

__all__ = ["FurutaPendulum"]

#: Default scenario: a torque pulse on the arm (see the class docstring).
PULSE_TORQUE = 0.01  # N m
PULSE_WIDTH = 0.1  # s


class FurutaPendulum(MechanicalModel):
    """Rotary inverted (Furuta) pendulum: a driven horizontal arm carrying a free pendulum.

    ``th0`` is the arm angle about the vertical motor axis; ``th1`` is the
    pendulum angle, ``th1 = 0`` upright. The motor torque ``tau`` acts on the
    arm. With kinetic and potential energy (paper eqs. 5-6, errata 3-4 of
    ``/work/shared/paper/README.md`` applied)::

        T = I0 dth0^2/2 + I1 dth1^2/2
            + m1 (L0^2 dth0^2 + l1^2 (dth1^2 + dth0^2 sin^2 th1)
                  + 2 L0 l1 dth0 dth1 cos th1) / 2
            [+ I1 sin^2 th1 dth0^2 / 2   with full=True]
        V = m1 g l1 (cos th1 - 1)

    the Euler-Lagrange equations are the paper's eqs. 8-9 (erratum 5
    applied: ``sin^2 th1`` multiplies ``ddth0``), plus viscous friction::

        (I0 + L0^2 m1 + l1^2 m1 sin^2 th1) ddth0 + L0 l1 m1 cos th1 ddth1
            + 2 l1^2 m1 dth0 dth1 sin th1 cos th1 - L0 l1 m1 dth1^2 sin th1 + b0 dth0 = tau
        L0 l1 m1 cos th1 ddth0 + (I1 + l1^2 m1) ddth1
            - l1^2 m1 dth0^2 sin th1 cos th1 - m1 g l1 sin th1 + b1 dth1 = 0

    With ``full=True`` the pendulum's inertia about its other transverse axis
    is kept (erratum 6; Cazzolato & Prime 2011, slender pendulum): every
    ``l1^2 m1`` in the two ``sin th1 cos th1`` terms and in the arm inertia
    becomes ``l1^2 m1 + I1``. The paper's model (``full=False``, default)
    neglects it.

    Default scenario: the paper starts from the zero state (upright
    pendulum at rest) and states no torque, but with zero torque that state
    is an equilibrium and nothing moves. dynalab keeps the paper's zero
    initial state and applies a short torque pulse to the arm,
    ``tau = 0.01 N m`` for ``0 <= t < 0.1 s``, then zero: the arm starts to
    turn, its reaction tips the pendulum, which falls after about 0.5 s and,
    with no friction, keeps swinging over the top while the arm oscillates.
    This shows the coupling of both joints and the instability of the
    upright position within the paper's 5 s run.

    Parameters
    ----------
    full : bool, optional, keyword-only
        Keep the pendulum's inertia about its other axes (erratum 6).
        Default False (the paper's model).
    **params : float
        Overrides of the parameters below (see `Model`).

    References
    ----------
    .. [1] Torres, Arredondo, Martinez, Ocampo, "GNU-Octave como alternativa
       de simulacion de sistemas dinamicos no lineales en la ensenanza de la
       ingenieria", Universidad de Guanajuato, eqs. 5-9 and Table 2.
    .. [2] B. S. Cazzolato, Z. Prime, "On the dynamics of the Furuta
       pendulum", Journal of Control Science and Engineering, 2011, 528341.

    Examples
    --------
    >>> pendulum = FurutaPendulum()
    >>> pendulum.state_names
    ('th0', 'th1', 'dth0', 'dth1')
    >>> FurutaPendulum(full=True)
    FurutaPendulum(full=True)
    """

    name = "furuta"
    description = N_("rotary inverted (Furuta) pendulum, the paper's case 2")
    equations = (
        N_("th0 arm angle (rad), th1 pendulum angle (rad, 0 = upright), tau motor torque on the arm.\n\n"
           "full=True keeps the pendulum inertia about its other axes: l1^2 m1 becomes l1^2 m1 + I1 "
           "in the sin^2 th1 and sin th1 cos th1 terms.\n\n"
           "Default: from the paper's zero state, a torque pulse of 0.01 N m during 0.1 s tips the "
           "pendulum (with zero torque the upright rest state never moves).")
    )
    coordinates = ("th0", "th1")
    coordinate_units = ("rad", "rad")
    input_names = ("tau",)
    input_units = ("N m",)
    parameters = (
        Parameter("m1", 0.2866, "kg", N_("mass of the pendulum"), "positive"),
        Parameter("L0", 0.201, "m", N_("length of the arm (motor axis to pendulum pivot)"), "positive"),
        Parameter("L1", 0.30997, "m", N_("length of the pendulum (not used by the equations)"), "positive"),
        Parameter("l1", 0.15498, "m", N_("pivot to centre of mass of the pendulum"), "positive"),
        Parameter("I0", 0.0052, "kg m^2", N_("inertia of the arm about the motor axis"), "positive"),
        Parameter("I1", 0.0023, "kg m^2", N_("inertia of the pendulum about its centre of mass"), "positive"),
        Parameter("g", 9.81, "m/s^2", N_("gravitational acceleration"), "nonnegative"),
        Parameter("b0", 0.0, "N m s/rad", N_("viscous friction of the arm joint"), "nonnegative"),
        Parameter("b1", 0.0, "N m s/rad", N_("viscous friction of the pendulum joint"), "nonnegative"),
    )

    def __init__(self, *, full: bool = False, **params: float) -> None:
        if not isinstance(full, (bool, np.bool_)):
            raise TypeError(_("FurutaPendulum: full must be True or False, got {full!r}.")
                            .format(full=full))
        object.__setattr__(self, "full", bool(full))
        super().__init__(**params)

    def _options(self) -> dict[str, Any]:
        return {"full": True} if self.full else {}

    def _setup(self) -> None:
        p = self.params
        self._a = p["I0"] + p["m1"] * p["L0"] ** 2  # arm inertia with the pendulum mass at its tip
        self._k = p["m1"] * p["l1"] ** 2 + (p["I1"] if self.full else 0.0)  # sin^2 th1 coefficient
        self._d = p["m1"] * p["L0"] * p["l1"]  # coupling
        self._e = p["I1"] + p["m1"] * p["l1"] ** 2  # pendulum inertia about its pivot
        self._mgl = p["m1"] * p["g"] * p["l1"]
        self._b0 = p["b0"]
        self._b1 = p["b1"]

    @property
    def default_u(self) -> signals.Signal:
        """Torque pulse: 0.01 N m for ``0 <= t < 0.1 s``, then 0 (see the class docstring)."""
        return signals.pulse(0.0, PULSE_WIDTH, PULSE_TORQUE)

    def mass_matrix(self, q: np.ndarray) -> np.ndarray:
        """Mass matrix, shape (2, 2)."""
        s = math.sin(q[1])
        m01 = self._d * math.cos(q[1])
        return np.array([[self._a + self._k * s * s, m01], [m01, self._e]])

    def coriolis(self, q: np.ndarray, dq: np.ndarray) -> np.ndarray:
        """Coriolis matrix (Christoffel form), shape (2, 2).

        With ``k = l1^2 m1 (+ I1)``: ``C = [[k s c dth1, k s c dth0 - L0 l1 m1 s dth1],
        [-k s c dth0, 0]]``, ``s = sin th1``, ``c = cos th1``.
        """
        s = math.sin(q[1])
        ksc = self._k * s * math.cos(q[1])
        return np.array([[ksc * dq[1], ksc * dq[0] - self._d * s * dq[1]], [-ksc * dq[0], 0.0]])

    def gravity(self, q: np.ndarray) -> np.ndarray:
        """Gravity forces ``[0, -m1 g l1 sin th1]`` (N m)."""
        return np.array([0.0, -self._mgl * math.sin(q[1])])

    def friction(self, dq: np.ndarray) -> np.ndarray:
        """Viscous friction ``[b0 dth0, b1 dth1]`` (N m)."""
        return np.array([self._b0 * dq[0], self._b1 * dq[1]])

    def input_forces(self, u: np.ndarray) -> np.ndarray:
        """The motor torque acts on the arm: ``[tau, 0]``."""
        return np.array([u[0], 0.0])

    def potential_energy(self, q: np.ndarray) -> float:
        """Potential energy ``m1 g l1 (cos th1 - 1)`` (J), zero upright (paper eq. 6)."""
        return self._mgl * (math.cos(q[1]) - 1.0)

    #: Drawing constant (m): length of the motor axis drawn below the arm.
    DRAW_AXIS = 0.15

    def geometry(self, x) -> Geometry:
        """The arm and the pendulum in 3-D for state(s) `x` (m).

        The arm turns in the horizontal plane ``z = 0`` about the vertical motor
        axis: pivot at ``L0 r`` with ``r = (cos th0, sin th0, 0)``. The pendulum
        swings in the plane perpendicular to the arm, spanned by
        ``t = (-sin th0, cos th0, 0)`` and the vertical ``e_z``: its tip at
        ``L0 r + L1 (sin th1 t + cos th1 e_z)`` (``th1 = 0`` upright). This is
        the orientation of the model's kinetic energy (its centre of mass
        ``l1`` along the same rod has the velocity that gives ``T``). The circle
        the pivot travels is drawn; the tip (bob) is traced.

        Parameters
        ----------
        x : array_like, shape (4,) or (n, 4)
            State(s) ``th0, th1, dth0, dth1`` (rad, rad/s).

        Returns
        -------
        Geometry
        """
        rows, single = state_rows(self, x)
        p = self.params
        th0, th1 = rows[:, 0], rows[:, 1]
        zero = np.zeros_like(th0)
        r = np.stack([np.cos(th0), np.sin(th0), zero], axis=1)
        t = np.stack([-np.sin(th0), np.cos(th0), zero], axis=1)
        ez = np.array([0.0, 0.0, 1.0])
        pivot = p["L0"] * r
        points = {
            "foot": np.tile([0.0, 0.0, -self.DRAW_AXIS], (len(th0), 1)),
            "axis": np.zeros((len(th0), 3)),
            "pivot": pivot,
            "bob": pivot + p["L1"] * (np.sin(th1)[:, None] * t + np.cos(th1)[:, None] * ez),
        }
        links = [("foot", "axis"), ("axis", "pivot"), ("pivot", "bob")]
        # the arm circle: fixed, repeated per row so every point has the same shape
        angles = np.linspace(0.0, 2.0 * math.pi, 37)
        names = [f"circle{i}" for i in range(angles.size)]
        for name, a in zip(names, angles):
            points[name] = np.tile([p["L0"] * math.cos(a), p["L0"] * math.sin(a), 0.0],
                                   (len(th0), 1))
        links += list(zip(names[:-1], names[1:]))
        return finish(single, points, links=tuple(links), joints=("axis", "pivot", "bob"),
                      trace="bob", dim=3, view=(25.0, -60.0))

    @staticmethod
    def kernel_constants_of(p, full=False):
        """Constants of :meth:`kernel` from the parameters (floats, or arrays for a sweep)."""
        k = p["m1"] * p["l1"] ** 2 + (p["I1"] if full else 0.0)
        return (p["I0"] + p["m1"] * p["L0"] ** 2, k, p["m1"] * p["L0"] * p["l1"],
                p["I1"] + p["m1"] * p["l1"] ** 2, p["m1"] * p["g"] * p["l1"], p["b0"], p["b1"])

    def kernel_options(self):
        return {"full": self.full}

    @staticmethod
    def kernel(x, u, c, lib):
        """The state derivative in scalar form (floats, or one array per component).

        The 2 x 2 mass matrix is solved in closed form (Cramer's rule). Equal to
        :meth:`rhs` to round-off.
        """
        a, k, d, e, mgl, b0, b1 = c
        tau = u[0]
        th1, dth0, dth1 = x[1], x[2], x[3]
        s = lib.sin(th1)
        co = lib.cos(th1)
        m00 = a + k * s * s
        m01 = d * co
        ksc = k * s * co
        # tau - C dq - friction - gravity
        f0 = tau - (ksc * dth1 * dth0 + (ksc * dth0 - d * s * dth1) * dth1) - b0 * dth0
        f1 = -(-ksc * dth0 * dth0) - b1 * dth1 + mgl * s
        det = m00 * e - m01 * m01
        return [dth0, dth1, (e * f0 - m01 * f1) / det, (m00 * f1 - m01 * f0) / det]
