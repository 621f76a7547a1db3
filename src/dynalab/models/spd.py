"""Solves with small symmetric positive definite mass matrices, and their one error.

`solve_spd` is what `MechanicalModel.solve_mass` and the models derived from a
Lagrangian call (sizes 1-3 written out with floats, larger ones through scipy's
Cholesky); a matrix that is not positive definite raises `MassMatrixError`, whose
message names the likely cause (the parameters).
"""

from __future__ import annotations

import math

import numpy as np

from ..i18n import _

__all__ = ["MassMatrixError", "not_spd_error", "solve_spd"]


class MassMatrixError(np.linalg.LinAlgError, ValueError):
    """The mass matrix is not positive definite (a ValueError too: a user's parameters,
    as NumPy >= 2 makes every LinAlgError; Debian 12's NumPy 1.24 does not)."""


def not_spd_error() -> MassMatrixError:
    """The error of a mass matrix that is not positive definite (raised by its caller)."""
    return MassMatrixError(_("the mass matrix is not positive definite; check the parameters."))


def solve_spd(M: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Solve ``M z = b`` for a small symmetric positive definite `M` by Cholesky.

    Sizes 1 to 3 are written out with Python floats (most models; scipy's
    call overhead would dominate their `rhs`); larger systems use
    `scipy.linalg.cho_factor` and `scipy.linalg.cho_solve`.

    Raises
    ------
    numpy.linalg.LinAlgError
        `M` is not positive definite.
    """
    n = b.shape[0]
    if n == 1:
        m = float(M[0, 0])
        if not m > 0.0:
            raise not_spd_error()
        return b / m
    if n == 2:
        (a11, a12), (a21, a22) = M.tolist()
        b1, b2 = b.tolist()
        if not a11 > 0.0:
            raise not_spd_error()
        l11 = math.sqrt(a11)
        l21 = a21 / l11
        s22 = a22 - l21 * l21
        if not s22 > 0.0:
            raise not_spd_error()
        l22 = math.sqrt(s22)
        y1 = b1 / l11
        y2 = (b2 - l21 * y1) / l22
        z2 = y2 / l22
        return np.array([(y1 - l21 * z2) / l11, z2])
    if n == 3:
        (a11, _, _), (a21, a22, _), (a31, a32, a33) = M.tolist()
        b1, b2, b3 = b.tolist()
        if not a11 > 0.0:
            raise not_spd_error()
        l11 = math.sqrt(a11)
        l21 = a21 / l11
        l31 = a31 / l11
        s22 = a22 - l21 * l21
        if not s22 > 0.0:
            raise not_spd_error()
        l22 = math.sqrt(s22)
        l32 = (a32 - l31 * l21) / l22
        s33 = a33 - l31 * l31 - l32 * l32
        if not s33 > 0.0:
            raise not_spd_error()
        l33 = math.sqrt(s33)
        y1 = b1 / l11
        y2 = (b2 - l21 * y1) / l22
        y3 = (b3 - l31 * y1 - l32 * y2) / l33
        z3 = y3 / l33
        z2 = (y2 - l32 * z3) / l22
        return np.array([(y1 - l21 * z2 - l31 * z3) / l11, z2, z3])
    from scipy.linalg import LinAlgError, cho_factor, cho_solve

    try:
        factor = cho_factor(M, lower=True, check_finite=False)
    except LinAlgError:
        raise not_spd_error() from None
    return cho_solve(factor, b, check_finite=False)
