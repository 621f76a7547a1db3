"""Butcher tableaus of the explicit Runge–Kutta methods dynalab uses.

References
----------
.. [DP80] J. R. Dormand and P. J. Prince, "A family of embedded Runge-Kutta
   formulae", J. Comput. Appl. Math. 6(1), 19-26, 1980.
.. [BS89] P. Bogacki and L. F. Shampine, "A 3(2) pair of Runge-Kutta formulas",
   Appl. Math. Lett. 2(4), 321-325, 1989.
.. [Sh86] L. F. Shampine, "Some practical Runge-Kutta formulas",
   Math. Comp. 46(173), 135-150, 1986 (the DP5 midpoint for dense output).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["EmbeddedPair", "DORMAND_PRINCE_54", "BOGACKI_SHAMPINE_32", "FixedTableau",
           "EULER", "HEUN", "RK4", "DP5_MIDPOINT_WEIGHTS"]


@dataclass(frozen=True)
class EmbeddedPair:
    """An explicit embedded pair with the first-same-as-last property.

    ``a`` is the full ``s x s`` stage matrix (row i holds the weights of the
    stages before stage i), ``b`` the weights of the propagated solution
    (its last entry is 0: the last stage is f at the new point), ``b_hat``
    those of the embedded one, ``c`` the nodes, ``order`` the order of the
    propagated solution, used in the step-size law.
    """

    name: str
    a: np.ndarray
    b: np.ndarray
    b_hat: np.ndarray
    c: np.ndarray
    order: int

    @property
    def stages(self) -> int:
        return len(self.c)


def _frozen(rows):
    arr = np.array(rows, dtype=float)
    arr.setflags(write=False)
    return arr


DORMAND_PRINCE_54 = EmbeddedPair(
    name="Dormand-Prince 5(4)",
    a=_frozen([
        [0, 0, 0, 0, 0, 0, 0],
        [1 / 5, 0, 0, 0, 0, 0, 0],
        [3 / 40, 9 / 40, 0, 0, 0, 0, 0],
        [44 / 45, -56 / 15, 32 / 9, 0, 0, 0, 0],
        [19372 / 6561, -25360 / 2187, 64448 / 6561, -212 / 729, 0, 0, 0],
        [9017 / 3168, -355 / 33, 46732 / 5247, 49 / 176, -5103 / 18656, 0, 0],
        [35 / 384, 0, 500 / 1113, 125 / 192, -2187 / 6784, 11 / 84, 0],
    ]),
    b=_frozen([35 / 384, 0, 500 / 1113, 125 / 192, -2187 / 6784, 11 / 84, 0]),
    b_hat=_frozen([5179 / 57600, 0, 7571 / 16695, 393 / 640, -92097 / 339200, 187 / 2100, 1 / 40]),
    c=_frozen([0, 1 / 5, 3 / 10, 4 / 5, 8 / 9, 1, 1]),
    order=5,
)

BOGACKI_SHAMPINE_32 = EmbeddedPair(
    name="Bogacki-Shampine 3(2)",
    a=_frozen([
        [0, 0, 0, 0],
        [1 / 2, 0, 0, 0],
        [0, 3 / 4, 0, 0],
        [2 / 9, 1 / 3, 4 / 9, 0],
    ]),
    b=_frozen([2 / 9, 1 / 3, 4 / 9, 0]),
    b_hat=_frozen([7 / 24, 1 / 4, 1 / 3, 1 / 8]),
    c=_frozen([0, 1 / 2, 3 / 4, 1]),
    order=3,
)

#: Weights of the stages for the DP5 solution at the step's midpoint, [Sh86].
DP5_MIDPOINT_WEIGHTS = _frozen([
    6025192743 / 30085553152, 0, 51252292925 / 65400821598, -2691868925 / 45128329728,
    187940372067 / 1594534317056, -1776094331 / 19743644256, 11237099 / 235043384,
])


@dataclass(frozen=True)
class FixedTableau:
    """An explicit Runge–Kutta method without error estimate."""

    name: str
    a: np.ndarray
    b: np.ndarray
    c: np.ndarray
    order: int


EULER = FixedTableau("forward Euler", _frozen([[0]]), _frozen([1]), _frozen([0]), 1)
HEUN = FixedTableau("Heun", _frozen([[0, 0], [1, 0]]), _frozen([1 / 2, 1 / 2]), _frozen([0, 1]), 2)
RK4 = FixedTableau(
    "classical Runge-Kutta",
    _frozen([[0, 0, 0, 0], [1 / 2, 0, 0, 0], [0, 1 / 2, 0, 0], [0, 0, 1, 0]]),
    _frozen([1 / 6, 1 / 3, 1 / 3, 1 / 6]),
    _frozen([0, 1 / 2, 1 / 2, 1]),
    4,
)
