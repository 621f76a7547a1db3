"""Course classic: the armature-controlled DC motor."""

from __future__ import annotations

import numpy as np

from ..i18n import N_
from .base import Model, Parameter, check_state
from .geometry import Geometry, finish, state_rows

__all__ = ["DCMotor"]


class DCMotor(Model):
    """Armature-controlled DC motor with a load torque::

        dth/dt = w
        J dw/dt = K i - b w - tau_load
        L di/dt = V - R i - K w

    ``K`` is both the torque constant (N m/A) and the back-emf constant
    (V s/rad), which are equal in SI units. The stored energy is
    ``J w^2 / 2 + L i^2 / 2``; its rate is ``V i - R i^2 - b w^2 - tau_load w``.
    For a constant voltage and no load the speed settles at
    ``w = K V / (R b + K^2)``.

    Default scenario: a 1 V step on the armature from rest, no load, with the
    parameters of the University of Michigan "Control Tutorials" motor.

    Parameters
    ----------
    **params : float
        Overrides of the parameters below (see `Model`).

    References
    ----------
    .. [1] Control Tutorials for MATLAB and Simulink, "DC Motor Speed:
       System Modeling", University of Michigan.
    """

    name = "dc_motor"
    description = N_("armature-controlled DC motor (voltage in, angle and speed out)")
    equations = (
        N_("th angle (rad), w speed (rad/s), i armature current (A), V armature voltage (V), "
           "tau_load load torque (N m).\n\nDefault: 1 V step from rest, no load.")
    )
    state_names = ("th", "w", "i")
    state_units = ("rad", "rad/s", "A")
    input_names = ("V", "tau_load")
    input_units = ("V", "N m")
    parameters = (
        Parameter("J", 0.01, "kg m^2", N_("rotor inertia"), "positive"),
        Parameter("b", 0.1, "N m s/rad", N_("viscous friction"), "nonnegative"),
        Parameter("K", 0.01, "N m/A", N_("torque and back-emf constant"), "nonnegative"),
        Parameter("R", 1.0, "ohm", N_("armature resistance"), "nonnegative"),
        Parameter("L", 0.5, "H", N_("armature inductance"), "positive"),
    )

    def _setup(self) -> None:
        p = self.params
        self._J, self._b, self._K, self._R, self._L = p["J"], p["b"], p["K"], p["R"], p["L"]

    @property
    def default_u(self) -> np.ndarray:
        """``[1.0, 0.0]``: 1 V on the armature, no load torque."""
        return np.array([1.0, 0.0])

    def rhs(self, t: float, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """``[w, (K i - b w - tau_load)/J, (V - R i - K w)/L]``; see `Model.rhs`."""
        w, i = x[1], x[2]
        return np.array(
            [w, (self._K * i - self._b * w - u[1]) / self._J, (u[0] - self._R * i - self._K * w) / self._L]
        )

    def energy(self, x: np.ndarray) -> np.ndarray | float:
        """Stored energy ``J w^2/2 + L i^2/2`` (J); see `Model.energy`."""
        x = np.asarray(x, dtype=float)
        if x.ndim == 2:
            return np.array([self.energy(row) for row in x])
        check_state(self, x)
        return 0.5 * self._J * x[1] ** 2 + 0.5 * self._L * x[2] ** 2

    #: Drawing constant (m): radius of the disk (the model has no size).
    DRAW_RADIUS = 0.05

    def geometry(self, x) -> Geometry:
        """A disk on the shaft, seen along the axis, turned by ``th``; a radius marks the angle.

        Parameters
        ----------
        x : array_like, shape (3,) or (n, 3)
            State(s) ``th, w, i`` (rad, rad/s, A).

        Returns
        -------
        Geometry
            Points ``centre``, ``mark`` (the rim at angle ``th`` from ``+x``) and the rim.
        """
        rows, single = state_rows(self, x)
        th = rows[:, 0]
        r = self.DRAW_RADIUS
        points = {"centre": np.zeros((len(th), 2)),
                  "mark": r * np.stack([np.cos(th), np.sin(th)], axis=1)}
        names = [f"rim{i}" for i in range(37)]
        for k, name in enumerate(names):  # the rim turns with the disk
            a = th + 2.0 * np.pi * k / 36
            points[name] = r * np.stack([np.cos(a), np.sin(a)], axis=1)
        lim = (-1.3 * r, 1.3 * r)
        return finish(single, points, links=(("centre", "mark"), *zip(names[:-1], names[1:])),
                      joints=("centre", "mark"), limits=(lim, lim))


    @staticmethod
    def kernel_constants_of(p):
        """Constants of :meth:`kernel` (floats, or arrays for a sweep)."""
        return p["J"], p["b"], p["K"], p["R"], p["L"]

    @staticmethod
    def kernel(x, u, c, lib):
        """The state derivative in scalar form (see `Model`); equal to :meth:`rhs`."""
        inertia, b, k, r, inductance = c
        w, i = x[1], x[2]
        return [w, (k * i - b * w - u[1]) / inertia, (u[0] - r * i - k * w) / inductance]
