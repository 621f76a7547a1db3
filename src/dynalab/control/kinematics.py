"""Forward and inverse kinematics of the SCARA robot (`dynalab.models.Scara`).

The model's joints (``models/scara.py``): q1, q2 rotate about vertical axes
(links ``l1``, ``l2`` in the horizontal plane), q3 rotates the tool about the
vertical axis at the end of link 2, and q4 is the vertical displacement of the
tool, positive upward. So the tool tip is at::

    x   = l1 cos q1 + l2 cos(q1 + q2)
    y   = l1 sin q1 + l2 sin(q1 + q2)
    z   = z0 + q4
    phi = q1 + q2 + q3          (tool angle about z)

with ``z0`` the tip height at ``q4 = 0``. The paper gives no heights; the
default ``z0`` is the model's drawing constants ``DRAW_HEIGHT - DRAW_TOOL``,
so these positions are the ``tip`` point of ``Scara.geometry`` (the
animations).

References
----------
.. [1] M. W. Spong, S. Hutchinson, M. Vidyasagar, *Robot Modeling and
   Control*, 2nd ed., Wiley, 2020, sec. 3.3 (SCARA forward kinematics) and
   sec. 5.3 (inverse kinematics of the planar elbow arm).
.. [2] J. J. Craig, *Introduction to Robotics: Mechanics and Control*, 4th ed.,
   Pearson, 2018, ch. 4 (inverse kinematics, the two elbow solutions).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ..i18n import _

__all__ = ["forward_kinematics", "inverse_kinematics", "tip_height"]

_TWO_PI = 2.0 * math.pi
# |cos q2| may exceed 1 by round-off for a point exactly at the edge of the workspace.
_REACH_SLACK = 1e-12


def _scara(model: Any, who: str):
    from ..models.scara import Scara

    if not isinstance(model, Scara):
        raise TypeError(_("{who}: `model` must be a SCARA robot (dynalab.models.Scara), got "
                          "{got}.").format(who=who, got=type(model).__name__))
    return model.params["l1"], model.params["l2"]


def tip_height(model: Any) -> float:
    """Height ``z0`` of the tool tip at ``q4 = 0`` (m): ``DRAW_HEIGHT - DRAW_TOOL``."""
    return float(getattr(model, "DRAW_HEIGHT", 0.0) - getattr(model, "DRAW_TOOL", 0.0))


def _wrap(a):
    return a - _TWO_PI * np.ceil((a - math.pi) / _TWO_PI)


def forward_kinematics(model: Any, q: Any, z0: float | None = None) -> np.ndarray:
    """End-effector pose ``(x, y, z, phi)`` of the SCARA for joint positions `q`.

    Parameters
    ----------
    model : dynalab.models.Scara
        Gives the link lengths ``l1``, ``l2`` (m).
    q : array_like, shape (4,) or (n, 4)
        Joint positions ``q1, q2, q3`` (rad) and ``q4`` (m, up); rows are
        evaluated at once. A full state ``[q, dq]`` (8 columns) is accepted:
        its velocities are ignored.
    z0 : float, optional
        Tip height at ``q4 = 0`` (m); default `tip_height` (the drawing's tip).

    Returns
    -------
    ndarray, shape (4,) or (n, 4)
        ``x, y, z`` (m) and ``phi = q1 + q2 + q3`` (rad, not wrapped).

    Examples
    --------
    >>> from dynalab.models import Scara
    >>> forward_kinematics(Scara(), [0, 0, 0, 0]).round(6).tolist()
    [0.9, 0.0, 0.3, 0.0]
    """
    l1, l2 = _scara(model, "forward_kinematics")
    arr = np.asarray(q, dtype=float)
    single = arr.ndim == 1
    rows = arr[None, :] if single else arr
    if rows.ndim != 2 or rows.shape[1] not in (4, 8):
        raise ValueError(_("forward_kinematics: `q` must have 4 joint values (q1, q2, q3, q4) "
                           "or rows of them, got shape {shape}.").format(shape=arr.shape))
    z0 = tip_height(model) if z0 is None else float(z0)
    q1, q2, q3, q4 = rows[:, 0], rows[:, 1], rows[:, 2], rows[:, 3]
    a12 = q1 + q2
    out = np.stack([l1 * np.cos(q1) + l2 * np.cos(a12), l1 * np.sin(q1) + l2 * np.sin(a12),
                    z0 + q4, a12 + q3], axis=1)
    return out[0] if single else out


def inverse_kinematics(model: Any, p: Any, phi: Any = 0.0, elbow: str = "down",
                       z0: float | None = None) -> np.ndarray:
    """Joint positions that put the SCARA's tool tip at `p` with tool angle `phi`.

    Closed form of the planar elbow arm [1]_: ``cos q2 = (r^2 - l1^2 - l2^2) /
    (2 l1 l2)`` with ``r^2 = x^2 + y^2``; ``q2 = atan2(+-sin q2, cos q2)``;
    ``q1 = atan2(y, x) - atan2(l2 sin q2, l1 + l2 cos q2)``; ``q3 = phi - q1 - q2``;
    ``q4 = z - z0``.

    Parameters
    ----------
    model : dynalab.models.Scara
    p : array_like, shape (3,) or (n, 3)
        Tip position(s) ``x, y, z`` (m).
    phi : float or array_like, shape (n,), optional
        Tool angle(s) about z (rad). Default 0.
    elbow : {"down", "up"}, optional
        Which of the two solutions: ``"down"`` has ``q2 >= 0`` (the forearm turned
        counter-clockwise, Spong's elbow-down picture), ``"up"`` has ``q2 <= 0``.
    z0 : float, optional
        Tip height at ``q4 = 0`` (m); default `tip_height`.

    Returns
    -------
    ndarray, shape (4,) or (n, 4)
        ``q1, q3`` wrapped to ``(-pi, pi]``, ``q2`` in ``[-pi, pi]`` (rad), ``q4`` (m).

    Raises
    ------
    ValueError
        A point out of reach (its distance from joint 1 outside ``[|l1 - l2|, l1 + l2]``),
        a bad `elbow` or a bad shape.
    """
    l1, l2 = _scara(model, "inverse_kinematics")
    if elbow not in ("down", "up"):
        raise ValueError(_("inverse_kinematics: `elbow` must be 'down' or 'up', got {elbow!r}.")
                         .format(elbow=elbow))
    arr = np.asarray(p, dtype=float)
    single = arr.ndim == 1
    rows = arr[None, :] if single else arr
    if rows.ndim != 2 or rows.shape[1] != 3:
        raise ValueError(_("inverse_kinematics: `p` must be a point (x, y, z) or rows of them, "
                           "got shape {shape}.").format(shape=arr.shape))
    if not np.all(np.isfinite(rows)):
        raise ValueError(_("inverse_kinematics: `p` must be finite (no inf or nan)."))
    phi = np.broadcast_to(np.asarray(phi, dtype=float), (rows.shape[0],))
    z0 = tip_height(model) if z0 is None else float(z0)
    x, y, z = rows[:, 0], rows[:, 1], rows[:, 2]
    r2 = x * x + y * y
    c2 = (r2 - l1 * l1 - l2 * l2) / (2.0 * l1 * l2)
    bad = np.abs(c2) > 1.0 + _REACH_SLACK
    if np.any(bad):
        k = int(np.argmax(bad))
        raise ValueError(_("inverse_kinematics: `p` row {row} ({x:g}, {y:g}) m is out of reach: "
                           "distance {distance:g} m from joint 1, the arm reaches "
                           "{low:g} to {high:g} m.")
                         .format(row=k, x=x[k], y=y[k], distance=math.sqrt(r2[k]),
                                 low=abs(l1 - l2), high=l1 + l2))
    c2 = np.clip(c2, -1.0, 1.0)
    # (1 - c)(1 + c) rather than 1 - c^2: no cancellation near the folded arm.
    s2 = np.sqrt((1.0 - c2) * (1.0 + c2))
    if elbow == "up":
        s2 = -s2
    q2 = np.arctan2(s2, c2)
    q1 = _wrap(np.arctan2(y, x) - np.arctan2(l2 * s2, l1 + l2 * c2))
    q3 = _wrap(phi - q1 - q2)
    out = np.stack([q1, q2, q3, z - z0], axis=1)
    return out[0] if single else out
