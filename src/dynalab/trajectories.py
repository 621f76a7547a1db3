"""Reference trajectories for tracking control: quintic, trapezoidal, via points.

Every trajectory is a piecewise polynomial in time (`Trajectory`) with
``position(t)``, ``velocity(t)`` and ``acceleration(t)``, vectorised: a scalar
``t`` gives shape ``(m,)``, an array of times gives ``(len(t), m)``. Before its
start a trajectory holds its first point and after its end its last point
(velocity and acceleration zero there).

Typical use (computed torque on the SCARA's pick-and-place)::

    from dynalab import simulate, trajectories
    from dynalab.control import ComputedTorque, tracking_report
    from dynalab.models import Scara

    robot = Scara()
    ref = trajectories.pick_place(robot)
    ctrl = ComputedTorque(robot, Kp=400, Kd=40, trajectory=ref)
    res = simulate(robot, (0, ref.tf), ref.state(0.0), u=ctrl)
    print(tracking_report(res, ref))

References
----------
.. [1] M. W. Spong, S. Hutchinson, M. Vidyasagar, *Robot Modeling and
   Control*, 2nd ed., Wiley, 2020, sec. 7.5 (trajectory planning: cubic and
   quintic polynomials, linear segments with parabolic blends, via points).
.. [2] J. J. Craig, *Introduction to Robotics: Mechanics and Control*, 4th ed.,
   Pearson, 2018, ch. 7 (via-point velocities, the heuristic used here).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from .i18n import _, ngettext

__all__ = ["Trajectory", "quintic", "trapezoidal", "via_points", "cartesian_via_points",
           "pick_place"]


def _points(value: Any, name: str, m: int | None = None) -> np.ndarray:
    arr = np.atleast_1d(np.asarray(value, dtype=float))
    if arr.ndim != 1 or (m is not None and arr.size != m) or arr.size == 0:
        if m is None:
            raise ValueError(_("`{name}` must be a non-empty vector, got shape {shape}.")
                             .format(name=name, shape=np.shape(value)))
        raise ValueError(ngettext("`{name}` must be {m} value, got shape {shape}.",
                                  "`{name}` must be {m} values, got shape {shape}.", m)
                         .format(name=name, m=m, shape=np.shape(value)))
    if not np.all(np.isfinite(arr)):
        raise ValueError(_("`{name}` must be finite (no inf or nan).").format(name=name))
    return arr


def _positive(value: Any, name: str) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise TypeError(_("`{name}` must be a number, got {got}.")
                        .format(name=name, got=type(value).__name__)) from None
    if not (np.isfinite(v) and v > 0.0):
        raise ValueError(_("`{name}` must be a positive finite duration (s), got {value!r}.")
                         .format(name=name, value=value))
    return v


class Trajectory:
    """A piecewise polynomial reference ``q(t)`` (joint or Cartesian coordinates).

    Parameters
    ----------
    breaks : array_like, shape (k + 1,)
        Increasing segment boundaries (s).
    coeffs : array_like, shape (k, d + 1, m)
        Coefficients per segment in the local time ``tau = t - breaks[i]``,
        lowest power first: ``q = sum_j coeffs[i, j] tau^j``.
    kind : str, optional
        A label (``"quintic"``, ``"trapezoidal"``, ...).

    Attributes
    ----------
    t0, tf : float
        Start and end (s).
    points : ndarray, shape (k + 1, m)
        The positions at the breaks.
    """

    def __init__(self, breaks: Any, coeffs: Any, kind: str = "piecewise"):
        self.breaks = np.asarray(breaks, dtype=float)
        self.coeffs = np.asarray(coeffs, dtype=float)
        self.kind = kind
        k, d1, m = self.coeffs.shape
        if self.breaks.shape != (k + 1,) or np.any(np.diff(self.breaks) <= 0):
            raise ValueError(_("Trajectory: `breaks` must be k + 1 increasing times for k "
                               "segments."))
        j = np.arange(d1, dtype=float)
        # derivative coefficients, still lowest power first
        self._dc = self.coeffs[:, 1:, :] * j[None, 1:, None]
        self._ddc = self._dc[:, 1:, :] * j[None, 1:-1, None] if d1 > 2 else np.zeros((k, 1, m))
        self.points = np.vstack([self._eval(self.coeffs, np.arange(k), np.zeros(k)),
                                 self._eval(self.coeffs, [k - 1], [self.breaks[-1] - self.breaks[-2]])])

    @property
    def t0(self) -> float:
        return float(self.breaks[0])

    @property
    def tf(self) -> float:
        return float(self.breaks[-1])

    @property
    def n(self) -> int:
        """Number of coordinates ``m``."""
        return self.coeffs.shape[2]

    @staticmethod
    def _eval(c, idx, tau):
        c = c[np.asarray(idx)]                       # (nt, d+1, m)
        out = np.zeros((c.shape[0], c.shape[2]))
        tau = np.asarray(tau, dtype=float)[:, None]
        for j in range(c.shape[1] - 1, -1, -1):      # Horner
            out = out * tau + c[:, j, :]
        return out

    def _locate(self, t):
        t = np.asarray(t, dtype=float)
        if not np.all(np.isfinite(t)):
            raise ValueError(_("Trajectory: `t` must be finite (no inf or nan)."))
        flat = np.atleast_1d(t).ravel()
        idx = np.clip(np.searchsorted(self.breaks, flat, side="right") - 1, 0, len(self.breaks) - 2)
        tc = np.clip(flat, self.t0, self.tf)
        inside = (flat >= self.t0) & (flat <= self.tf)
        return t.ndim == 0, idx, tc - self.breaks[idx], inside

    def _value(self, c, t, hold_zero):
        scalar, idx, tau, inside = self._locate(t)
        out = self._eval(c, idx, tau)
        if hold_zero:
            out[~inside] = 0.0                        # held end points: at rest
        return out[0] if scalar else out

    def position(self, t: Any) -> np.ndarray:
        """``q(t)``, shape ``(m,)`` for a scalar `t`, ``(len(t), m)`` for an array."""
        return self._value(self.coeffs, t, False)

    def velocity(self, t: Any) -> np.ndarray:
        """``dq/dt(t)`` (units per s), zero outside ``[t0, tf]``."""
        return self._value(self._dc, t, True)

    def acceleration(self, t: Any) -> np.ndarray:
        """``d2q/dt2(t)`` (units per s^2), zero outside ``[t0, tf]``."""
        return self._value(self._ddc, t, True)

    def state(self, t: Any) -> np.ndarray:
        """``[q, dq]`` at `t` (a model's state layout), e.g. the initial state of a run."""
        return np.concatenate([self.position(t), self.velocity(t)], axis=-1)

    def __repr__(self) -> str:
        return (f"Trajectory({self.kind}, {self.n} coordinates, t = {self.t0:g}..{self.tf:g} s, "
                f"{len(self.breaks) - 1} segments)")


def _quintic_coeffs(p0, v0, a0, p1, v1, a1, h):
    """Coefficients (6, m) of the quintic with the given end conditions over duration h."""
    c3 = (20 * (p1 - p0) - (8 * v1 + 12 * v0) * h - (3 * a0 - a1) * h * h) / (2 * h ** 3)
    c4 = (30 * (p0 - p1) + (14 * v1 + 16 * v0) * h + (3 * a0 - 2 * a1) * h * h) / (2 * h ** 4)
    c5 = (12 * (p1 - p0) - 6 * (v1 + v0) * h - (a0 - a1) * h * h) / (2 * h ** 5)
    return np.stack([p0, v0, a0 / 2.0, c3, c4, c5])


def quintic(q0: Any, qf: Any, T: float, t0: float = 0.0) -> Trajectory:
    """Quintic polynomial from `q0` to `qf` in `T` seconds, at rest at both ends.

    ``q = q0 + (qf - q0) s``, ``s = 10 tau^3 - 15 tau^4 + 6 tau^5``, ``tau = (t - t0)/T``:
    zero velocity and acceleration at ``t0`` and ``t0 + T`` (Spong sec. 7.5.1).

    Parameters
    ----------
    q0, qf : float or array_like, shape (m,)
        Start and end positions (joint units: rad, m).
    T : float
        Duration (s), positive.
    t0 : float, optional
        Start time (s).
    """
    q0 = _points(q0, "q0")
    qf = _points(qf, "qf", q0.size)
    T = _positive(T, "T")
    z = np.zeros_like(q0)
    c = _quintic_coeffs(q0, z, z, qf, z, z, T)
    return Trajectory([float(t0), float(t0) + T], c[None], "quintic")


def trapezoidal(q0: Any, qf: Any, T: float, vmax: Any = None, accel_fraction: float | None = None,
                t0: float = 0.0) -> Trajectory:
    """Trapezoidal velocity profile (linear segment with parabolic blends), synchronised joints.

    Every coordinate follows the same normalised profile: constant acceleration
    for the blend time ``tb``, constant velocity, constant deceleration for
    ``tb`` (Spong sec. 7.5.2). The blend time comes from `accel_fraction`
    (``tb = accel_fraction T``, default 1/3) or from `vmax`: the cruise speed
    ``|qf - q0| / (T - tb)`` then equals `vmax` for the coordinate that needs the
    most of it and is below it for the others.

    Parameters
    ----------
    q0, qf : float or array_like, shape (m,)
        Start and end positions.
    T : float
        Duration (s).
    vmax : float or array_like, shape (m,), optional
        Cruise speed limit(s) (units per s); needs ``|D|/T < vmax <= 2 |D|/T``
        for the limiting coordinate (``D = qf - q0``). Not with `accel_fraction`.
    accel_fraction : float, optional
        ``tb / T`` in ``(0, 1/2]`` (1/2: triangular profile).
    t0 : float, optional
        Start time (s).
    """
    q0 = _points(q0, "q0")
    qf = _points(qf, "qf", q0.size)
    T = _positive(T, "T")
    D = qf - q0
    if vmax is not None and accel_fraction is not None:
        raise ValueError(_("trapezoidal: give `vmax` or `accel_fraction`, not both."))
    if vmax is not None:
        v = _points(vmax, "vmax", q0.size) if np.ndim(vmax) else np.full(q0.size, float(vmax))
        if np.any(~(v > 0)):
            raise ValueError(_("trapezoidal: `vmax` must be positive."))
        need = np.max(np.abs(D) / v)                 # T - tb for the limiting coordinate
        if need > 0 and (need >= T or need < T / 2.0):
            raise ValueError(_("trapezoidal: `vmax` must lie in (|D|/T, 2|D|/T] for the "
                               "limiting coordinate: it would need T - tb = {need:g} s with "
                               "T = {T:g} s.").format(need=need, T=T))
        tb = T - need if need > 0 else T / 3.0
    else:
        f = 1.0 / 3.0 if accel_fraction is None else float(accel_fraction)
        if not 0.0 < f <= 0.5:
            raise ValueError(_("trapezoidal: `accel_fraction` must be in (0, 1/2], got "
                               "{got!r}.").format(got=accel_fraction))
        tb = f * T
    vs = 1.0 / (T - tb)                              # normalised cruise speed
    a = vs / tb
    s_tb = 0.5 * a * tb * tb
    segs = [(tb, [0.0, 0.0, 0.5 * a])]
    if T - 2.0 * tb > 1e-15 * T:
        segs.append((T - 2.0 * tb, [s_tb, vs, 0.0]))
    segs.append((tb, [1.0 - s_tb, vs, -0.5 * a]))
    breaks = [float(t0)]
    coeffs = []
    for h, s in segs:
        breaks.append(breaks[-1] + h)
        coeffs.append(np.stack([q0 + D * s[0], D * s[1], D * s[2]]))
    breaks[-1] = float(t0) + T
    return Trajectory(breaks, coeffs, "trapezoidal")


def _via_velocities(points, times):
    """Craig's heuristic: zero where the slope changes sign, else the mean slope; rest at ends."""
    slopes = np.diff(points, axis=0) / np.diff(times)[:, None]
    v = np.zeros_like(points)
    inner = 0.5 * (slopes[:-1] + slopes[1:])
    same = np.sign(slopes[:-1]) == np.sign(slopes[1:])
    v[1:-1] = np.where(same & (slopes[:-1] != 0), inner, 0.0)
    return v


def via_points(points: Any, times: Any, kind: str = "quintic") -> Trajectory:
    """A trajectory through via points, at rest at the first and last point.

    Parameters
    ----------
    points : array_like, shape (k, m)
        Positions to pass through (k >= 2), one row per time.
    times : array_like, shape (k,)
        Strictly increasing times (s).
    kind : {"quintic", "cubic"}, optional
        ``"quintic"``: one quintic per segment with the via velocities of Craig's
        heuristic (zero where a coordinate reverses, else the mean of the adjacent
        slopes) and zero via accelerations: velocity and acceleration continuous,
        both zero at the ends. ``"cubic"``: the clamped cubic spline (zero end
        velocities, continuous velocity and acceleration; the acceleration is not
        zero at the ends).
    """
    P = np.asarray(points, dtype=float)
    if P.ndim == 1:
        P = P[:, None]
    t = np.asarray(times, dtype=float)
    if P.ndim != 2 or P.shape[0] < 2:
        raise ValueError(_("via_points: `points` must have shape (k, m) with k >= 2, got "
                           "{shape}.").format(shape=np.shape(points)))
    if t.shape != (P.shape[0],):
        raise ValueError(_("via_points: `times` must have {k} values (rows of points), got "
                           "shape {shape}.").format(k=P.shape[0], shape=np.shape(times)))
    if not (np.all(np.isfinite(P)) and np.all(np.isfinite(t))):
        raise ValueError(_("via_points: `points` and `times` must be finite (no inf or nan)."))
    if np.any(np.diff(t) <= 0):
        raise ValueError(_("via_points: `times` must be strictly increasing."))
    if kind == "quintic":
        v = _via_velocities(P, t)
        z = np.zeros(P.shape[1])
        coeffs = [_quintic_coeffs(P[i], v[i], z, P[i + 1], v[i + 1], z, t[i + 1] - t[i])
                  for i in range(len(t) - 1)]
        return Trajectory(t, coeffs, "via quintic")
    if kind == "cubic":
        from scipy.interpolate import CubicSpline

        c = CubicSpline(t, P, bc_type="clamped").c     # (4, k-1, m), highest power first
        return Trajectory(t, np.transpose(c[::-1], (1, 0, 2)), "via cubic")
    raise ValueError(_("via_points: `kind` must be 'quintic' or 'cubic', got {kind!r}.")
                     .format(kind=kind))


def cartesian_via_points(model: Any, points: Any, times: Any, phi: Any = 0.0, elbow: str = "down",
                         kind: str = "quintic") -> Trajectory:
    """Joint-space trajectory through Cartesian via points of a SCARA's tool tip.

    Each point ``(x, y, z)`` (m) with tool angle `phi` (rad) is mapped by
    `dynalab.control.inverse_kinematics`, then interpolated by `via_points` in joint
    space (between via points the tip does not move on straight lines). The
    revolute angles are unwrapped along the sequence, so no joint turns the long
    way round between two neighbouring points.

    Attributes of the result: ``cartesian_points`` (k, 3), ``joint_points`` (k, 4).
    """
    from .control.kinematics import inverse_kinematics

    P = np.asarray(points, dtype=float)
    if P.ndim != 2 or P.shape[1] != 3:
        raise ValueError(_("cartesian_via_points: `points` must have shape (k, 3), got "
                           "{shape}.").format(shape=np.shape(points)))
    Q = inverse_kinematics(model, P, phi, elbow=elbow)
    Q[:, :3] = np.unwrap(Q[:, :3], axis=0)
    traj = via_points(Q, times, kind)
    traj.cartesian_points = P
    traj.joint_points = Q
    return traj


def pick_place(model: Any, kind: str = "quintic", elbow: str = "down") -> Trajectory:
    """The SCARA's pick-and-place reference: 4 s, three via points.

    Tip positions (m), with the tool angle 0 and ``z0`` the tip height at ``q4 = 0``::

        t = 0     home        (0.60,  0.00, z0)
        t = 1.5   above pick  (0.40,  0.50, z0)
        t = 2.0   pick        (0.40,  0.50, z0 - 0.10)    q4 down 10 cm
        t = 2.5   above pick  (0.40,  0.50, z0)
        t = 4.0   place       (0.30, -0.50, z0)

    Parameters
    ----------
    model : dynalab.models.Scara
    kind, elbow : str, optional
        See `via_points` and `dynalab.control.inverse_kinematics`.
    """
    from .control.kinematics import tip_height

    z0 = tip_height(model)
    pts = [[0.60, 0.00, z0], [0.40, 0.50, z0], [0.40, 0.50, z0 - 0.10], [0.40, 0.50, z0],
           [0.30, -0.50, z0]]
    traj = cartesian_via_points(model, pts, [0.0, 1.5, 2.0, 2.5, 4.0], 0.0, elbow, kind)
    traj.kind = f"pick-place ({kind})"
    return traj
