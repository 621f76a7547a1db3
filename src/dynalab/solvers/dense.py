"""Interpolants inside a step, and the piecewise dense output behind ``sol(tq)``.

Every function here is vectorised over steps: the arrays of step data have a
leading axis of length ``m`` (one entry per step) and ``s`` has shape
``(m, k)`` (``k`` points in each step, as fractions of the step, 0..1).
The result has shape ``(m, k, n)``.
"""

from __future__ import annotations

import numpy as np

from ..i18n import _
from .tableaus import DP5_MIDPOINT_WEIGHTS

__all__ = ["dp5_quartic", "quartic_basis", "hermite_cubic", "PiecewiseInterpolant"]


def dp5_quartic(x_old, x_new, K, h, s):
    """Quartic interpolant of a Dormand–Prince 5(4) step (Shampine 1986).

    Parameters
    ----------
    x_old, x_new : ndarray, shape (m, n)
        States at the start and end of each step.
    K : ndarray, shape (m, 7, n)
        The seven stage derivatives of each step (``K[:, 6]`` is f at the end).
    h : ndarray, shape (m,)
        Signed step sizes.
    s : ndarray, shape (m, k) or (k,)
        Where to evaluate, as fractions of each step (``(k,)``: the same in all).

    Returns
    -------
    ndarray, shape (m, k, n)
        Fourth-order accurate values; ``s = 1`` gives ``x_new`` to round-off.
    """
    h = h[:, None]
    u_half = x_old + (h / 2) * _midpoint_slope(K)
    # s: (m, k) points per step, or (k,) the same fractions in every step (Refine rows).
    s = np.asarray(s, dtype=float)
    basis = quartic_basis(s)  # (m, k, 5) or (k, 5)
    v1, v4 = h * K[:, 0], h * K[:, -1]
    if basis.ndim == 2:  # the same points in every step: (k, 1, 1) against (m, n)
        b = basis[:, None, None, :]
        values = (b[..., 0] * x_old + b[..., 1] * v1 + b[..., 2] * u_half
                  + b[..., 3] * x_new + b[..., 4] * v4)
        return values.transpose(1, 0, 2)
    b = basis[..., None, :]  # points of their own in each step: (m, k, 1) against (m, 1, n)
    x_old, v1, u_half, x_new, v4 = (a[:, None, :] for a in (x_old, v1, u_half, x_new, v4))
    return (b[..., 0] * x_old + b[..., 1] * v1 + b[..., 2] * u_half
            + b[..., 3] * x_new + b[..., 4] * v4)


def _midpoint_slope(K):
    """``sum_j w_j K[:, j]`` (Shampine's midpoint weights), added stage by stage in stage
    order, zero weights left out. Element by element, not a ``matmul``: BLAS chooses its
    own order of additions (and FMA), so the bits would depend on the BLAS build and the
    arrays' layout; this way every loop, and the compiled rows, get the same bits."""
    total = None
    for j, w in enumerate(DP5_MIDPOINT_WEIGHTS):
        if w != 0:
            term = w * K[:, j]
            total = term if total is None else total + term
    return total


_BASIS_CACHE: dict = {}


def quartic_basis(s):
    """P0..P4 of the DP5 interpolant at ``s``, stacked on a last axis of 5."""
    key = s.tobytes() if s.ndim == 1 and s.size <= 16 else None
    if key is not None and key in _BASIS_CACHE:
        return _BASIS_CACHE[key]
    s2 = s * s
    s3 = s2 * s
    s4 = s3 * s
    basis = np.stack((1 - 11 * s2 + 18 * s3 - 8 * s4,
                      s - 4 * s2 + 5 * s3 - 2 * s4,
                      16 * s2 - 32 * s3 + 16 * s4,
                      -5 * s2 + 14 * s3 - 8 * s4,
                      s2 - 3 * s3 + 2 * s4), axis=-1)
    if key is not None:
        basis.setflags(write=False)
        _BASIS_CACHE[key] = basis
    return basis


def hermite_cubic(x_old, x_new, K, h, s):
    """Cubic Hermite interpolant from the end values and slopes of each step.

    ``K[:, 0]`` is the slope at the start and ``K[:, -1]`` the slope at the
    end (for the FSAL pairs, the first and last stages). Same shapes as
    :func:`dp5_quartic`; third-order accurate.
    """
    h = h[:, None]
    s2 = s * s
    s3 = s2 * s
    h00 = 2 * s3 - 3 * s2 + 1
    h10 = s3 - 2 * s2 + s
    h01 = -2 * s3 + 3 * s2
    h11 = s3 - s2
    return (h00[..., None] * x_old[:, None] + h10[..., None] * (h * K[:, 0])[:, None]
            + h01[..., None] * x_new[:, None] + h11[..., None] * (h * K[:, -1])[:, None])


class PiecewiseInterpolant:
    """Dense output over all accepted steps: ``interp(tq)``.

    Parameters
    ----------
    t_old, h : ndarray, shape (m,)
        Start time and signed size of each accepted step.
    x_old, x_new : ndarray, shape (m, n)
    K : ndarray, shape (m, stages, n)
    kernel : callable
        :func:`dp5_quartic` or :func:`hermite_cubic`.
    t_end : float
        Where the solution ends (a terminal event may end it inside the last step).
    """

    def __init__(self, t_old, h, x_old, x_new, K, kernel, t_end):
        self.t_old = np.asarray(t_old, dtype=float)
        self.h = np.asarray(h, dtype=float)
        self.x_old = x_old
        self.x_new = x_new
        self.K = K
        self.kernel = kernel
        self.t_start = float(self.t_old[0]) if len(self.t_old) else float(t_end)
        self.t_end = float(t_end)
        self._direction = 1.0 if self.t_end >= self.t_start else -1.0
        # Step ends, increasing in the integration direction, for the search.
        self._ends = self._direction * (self.t_old + self.h)

    def step_index(self, tq):
        """Index of the step that contains each time of ``tq`` (t_old < tq <= t_new)."""
        idx = np.searchsorted(self._ends, self._direction * tq, side="left")
        return np.minimum(idx, len(self._ends) - 1)

    def __call__(self, tq):
        tq_arr = np.asarray(tq, dtype=float)
        scalar = tq_arr.ndim == 0
        tq_arr = np.atleast_1d(tq_arr)
        if tq_arr.ndim != 1:
            raise ValueError(_("tq must be a number or a 1-D array of times, got shape {shape}")
                             .format(shape=tq_arr.shape))
        lo, hi = sorted((self.t_start, self.t_end))
        span = hi - lo
        slack = 8 * np.finfo(float).eps * max(abs(lo), abs(hi), span)
        bad = ~np.isfinite(tq_arr) | (tq_arr < lo - slack) | (tq_arr > hi + slack)
        if np.any(bad):
            raise ValueError(
                _("tq must lie in the solution's interval [{lo:g}, {hi:g}]; got {got!r}")
                .format(lo=lo, hi=hi, got=tq_arr[bad][0]))
        if len(self.t_old) == 0:
            raise ValueError(_("the solution has no steps to interpolate"))
        idx = self.step_index(tq_arr)
        s = ((tq_arr - self.t_old[idx]) / self.h[idx])[:, None]
        values = self.kernel(self.x_old[idx], self.x_new[idx], self.K[idx], self.h[idx], s)[:, 0]
        return values[0] if scalar else values
