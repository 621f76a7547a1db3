"""Course classic: the Lorenz system."""

from __future__ import annotations

import numpy as np

from ..i18n import N_
from .base import Model, Parameter
from .geometry import Geometry, finish, state_rows

__all__ = ["Lorenz"]


class Lorenz(Model):
    """Lorenz system (convection model, strange attractor)::

        dx/dt = sigma (y - x)
        dy/dt = x (rho - z) - y
        dz/dt = x y - beta z

    For ``rho > 1`` the fixed points are the origin and
    ``C+- = (+-sqrt(beta (rho - 1)), +-sqrt(beta (rho - 1)), rho - 1)``; the
    system is symmetric under ``(x, y, z) -> (-x, -y, z)`` and contracts
    volumes at the rate ``sigma + 1 + beta``.

    Default scenario: Lorenz's values ``sigma = 10``, ``rho = 28``,
    ``beta = 8/3`` (chaotic), from ``(1, 1, 1)``. The system is
    dimensionless.

    Parameters
    ----------
    **params : float
        Overrides of the parameters below (see `Model`).

    References
    ----------
    .. [1] E. N. Lorenz, "Deterministic nonperiodic flow", Journal of the
       Atmospheric Sciences 20 (2), 1963, 130-141.
    """

    name = "lorenz"
    description = N_("Lorenz system (chaotic convection model)")
    equations = (
        N_("x, y, z dimensionless (Lorenz's three-mode model of convection).\n\n"
           "Default: sigma = 10, rho = 28, beta = 8/3 from (1, 1, 1).")
    )
    state_names = ("x", "y", "z")
    state_units = ("1", "1", "1")
    parameters = (
        Parameter("sigma", 10.0, "1", N_("Prandtl number")),
        Parameter("rho", 28.0, "1", N_("Rayleigh number (relative)")),
        Parameter("beta", 8.0 / 3.0, "1", N_("aspect-ratio parameter")),
    )

    def _setup(self) -> None:
        p = self.params
        self._sigma, self._rho, self._beta = p["sigma"], p["rho"], p["beta"]

    @property
    def default_x0(self) -> np.ndarray:
        """``[1, 1, 1]``."""
        return np.array([1.0, 1.0, 1.0])

    def rhs(self, t: float, x: np.ndarray, u: np.ndarray | None = None) -> np.ndarray:
        """Lorenz vector field; see `Model.rhs` (`u` is ignored)."""
        a, b, c = x[0], x[1], x[2]
        return np.array([self._sigma * (b - a), a * (self._rho - c) - b, a * b - self._beta * c])

    def geometry(self, x) -> Geometry:
        """The state as a point in 3-D state space; the traced trajectory grows behind it.

        Parameters
        ----------
        x : array_like, shape (3,) or (n, 3)
            State(s) ``x, y, z`` (dimensionless).

        Returns
        -------
        Geometry
            One point ``state``; axes ``x, y, z`` (the state space, not metres).
        """
        rows, single = state_rows(self, x)
        return finish(single, {"state": rows.copy()}, joints=("state",), trace="state", dim=3,
                      view=(20.0, -60.0), labels=("x", "y", "z"))


    @staticmethod
    def kernel_constants_of(p):
        """Constants of :meth:`kernel` (floats, or arrays for a sweep)."""
        return p["sigma"], p["rho"], p["beta"]

    @staticmethod
    def kernel(x, u, c, lib):
        """The state derivative in scalar form (see `Model`); equal to :meth:`rhs`."""
        sigma, rho, beta = c
        a, b, z = x[0], x[1], x[2]
        return [sigma * (b - a), a * (rho - z) - b, a * b - beta * z]
