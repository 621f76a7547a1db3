"""Trajectory-tracking controllers for mechanical models: PD (+ gravity), computed torque.

Both are callables ``u(t, x)`` for `dynalab.simulate`; the reference is a
`dynalab.trajectories.Trajectory` in joint space. With ``e = q_ref - q`` and
``de = dq_ref - dq``:

* `PD`: ``tau = Kp e + Kd de + g(q)`` (gravity compensation, optional) [1]_;
* `ComputedTorque`: ``tau = M(q) (ddq_ref + Kd de + Kp e) + C(q, dq) dq + g(q)
  + friction(dq)`` [1]_ [2]_: with an exact model the error obeys
  ``dde + Kd de + Kp e = 0``.

``tau`` (generalized forces) becomes the model's input through its input map
``input_forces`` (the identity for the SCARA, whose inputs are the joint
torques and the vertical force): the map is read once as a matrix from the
model's public method, and a model whose inputs cannot produce every
generalized force (underactuated, e.g. the Furuta pendulum) is refused.

References
----------
.. [1] M. W. Spong, S. Hutchinson, M. Vidyasagar, *Robot Modeling and
   Control*, 2nd ed., Wiley, 2020, sec. 9.3 (PD with gravity compensation),
   sec. 9.4 (inverse dynamics / computed torque).
.. [2] J. J. Craig, *Introduction to Robotics: Mechanics and Control*, 4th ed.,
   Pearson, 2018, ch. 10 (model-based control partitioning).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from ..i18n import _, ngettext

__all__ = ["PD", "ComputedTorque", "TrackingReport", "tracking_report"]


def _gain(value: Any, name: str, n: int, who: str) -> np.ndarray:
    """A gain as an n x n matrix: a scalar or n values give a diagonal."""
    try:
        arr = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise TypeError(_("{who}: `{name}` must be a number, {n} numbers or an {n} x {n} matrix, "
                          "got {got}.")
                        .format(who=who, name=name, n=n, got=type(value).__name__)) from None
    if arr.ndim == 0:
        arr = np.full(n, float(arr))
    if arr.ndim == 1 and arr.size == n:
        arr = np.diag(arr)
    if arr.shape != (n, n):
        raise ValueError(_("{who}: `{name}` must be a number, {n} values or {n} x {n}, "
                           "got shape {shape}.").format(who=who, name=name, n=n,
                                                        shape=np.shape(value)))
    if not np.all(np.isfinite(arr)):
        raise ValueError(_("{who}: `{name}` must be finite (no inf or nan).").format(who=who, name=name))
    return arr


def _mechanical(model: Any, who: str):
    from ..models.base import MechanicalModel

    if not isinstance(model, MechanicalModel):
        raise TypeError(_("{who}: `model` must be a mechanical model (M, C, g: e.g. "
                          "dynalab.models.Scara), got {got}.").format(who=who, got=type(model).__name__))
    return model


def input_map_inverse(model: Any, who: str):
    """How tracking turns generalized forces into inputs: ``u = P (tau - tau0)``.

    ``input_forces(u) = B u + tau0`` is read from `input_forces` on the unit
    vectors (the map is affine for every built-in model); ``P = pinv(B)``. A map
    that cannot reach every generalized force is refused. Returns ``None`` when
    the inputs are the generalized forces themselves (``u = tau``), else
    ``(P, tau0)`` (`dynalab.export_control` writes the same numbers in Octave).
    """
    n, m = model.n_dof, model.n_inputs
    tau0 = np.asarray(model.input_forces(np.zeros(m)), dtype=float)
    B = np.column_stack([np.asarray(model.input_forces(e), dtype=float) - tau0
                         for e in np.eye(m)]) if m else np.zeros((n, 0))
    if np.linalg.matrix_rank(B) < n:
        raise ValueError(ngettext("{who}: {model} is underactuated ({m} inputs cannot produce "
                                  "all {n} generalized forces): tracking needs full actuation.",
                                  "{who}: {model} is underactuated ({m} inputs cannot produce "
                                  "all {n} generalized forces): tracking needs full actuation.", int(m))
                         .format(who=who, model=model.name, m=m, n=n))
    if m == n and np.array_equal(B, np.eye(n)) and not np.any(tau0):
        return None                                  # the inputs are the generalized forces
    return np.linalg.pinv(B), tau0


def _input_map(model: Any, who: str):
    """The solver ``tau -> u`` of `input_map_inverse`."""
    inverse = input_map_inverse(model, who)
    if inverse is None:
        return lambda tau: tau
    pinv, tau0 = inverse
    return lambda tau: pinv @ (tau - tau0)


class _Tracker:
    who = "tracker"

    def _setup(self, model, Kp, Kd, trajectory, n):
        from ..trajectories import Trajectory

        if not isinstance(trajectory, Trajectory):
            raise TypeError(_("{who}: `trajectory` must be a dynalab.trajectories.Trajectory, "
                              "got {got}.").format(who=self.who, got=type(trajectory).__name__))
        if trajectory.n != n:
            raise ValueError(_("{who}: `trajectory` has {got} coordinates, the model has {n} "
                               "joints.").format(who=self.who, got=trajectory.n, n=n))
        self.Kp = _gain(Kp, "Kp", n, self.who)
        self.Kd = _gain(Kd, "Kd", n, self.who)
        self.trajectory = trajectory
        self.model = model
        self._n = n

    def _split(self, x):
        x = np.asarray(x, dtype=float)
        n = self._n
        if x.shape != (2 * n,):
            raise ValueError(_("{who}: x must have {n} values ([q, dq]), got shape {shape}.")
                             .format(who=self.who, n=2 * n, shape=x.shape))
        return x[:n], x[n:]

    def errors(self, t, x):
        """``(e, de) = (q_ref - q, dq_ref - dq)`` at time `t`, state `x`."""
        q, dq = self._split(x)
        return self.trajectory.position(t) - q, self.trajectory.velocity(t) - dq


class PD(_Tracker):
    """PD tracking ``tau = Kp e + Kd de (+ g(q))``, the simplest joint controller.

    Parameters
    ----------
    Kp, Kd : float, array_like (n,) or (n, n)
        Proportional (N m/rad, N/m) and derivative (N m s/rad, N s/m) gains;
        scalars and vectors are diagonal.
    trajectory : dynalab.trajectories.Trajectory
        Joint-space reference.
    model : MechanicalModel, optional
        Needed for the gravity compensation and the input map; without it the
        inputs are taken to be the generalized forces.
    gravity_compensation : bool, optional
        Add ``g(q)`` (default True; needs `model`).
    """

    who = "PD"

    def __init__(self, Kp: Any, Kd: Any, trajectory: Any, model: Any = None,
                 gravity_compensation: bool = True):
        if model is not None:
            model = _mechanical(model, self.who)
            self._to_u = _input_map(model, self.who)
            n = model.n_dof
        elif gravity_compensation:
            raise ValueError(_("PD: gravity_compensation=True needs `model` (or pass "
                               "gravity_compensation=False)."))
        else:
            self._to_u = lambda tau: tau
            n = getattr(trajectory, "n", 0)
        self.gravity_compensation = bool(gravity_compensation)
        self._setup(model, Kp, Kd, trajectory, n)

    def __call__(self, t, x):
        """The input ``u(t, x)``, shape ``(n_inputs,)``."""
        e, de = self.errors(t, x)
        tau = self.Kp @ e + self.Kd @ de
        if self.gravity_compensation:
            tau = tau + self.model.gravity(np.asarray(x, dtype=float)[: self._n])
        return np.array(self._to_u(tau), dtype=float)

    def __repr__(self) -> str:
        return f"PD(gravity_compensation={self.gravity_compensation}, {self.trajectory!r})"


class ComputedTorque(_Tracker):
    """Computed torque (inverse dynamics) tracking with the model's ``M, C, g`` and friction.

    ``tau = M(q) (ddq_ref + Kd de + Kp e) + C(q, dq) dq + g(q) + friction(dq)``:
    the model's dynamics cancel and each joint error follows
    ``dde + Kd de + Kp e = 0`` (natural frequency ``sqrt(Kp)``, damping
    ``Kd / (2 sqrt(Kp))``). Pass a model with other parameters than the
    simulated one to study model mismatch.

    Parameters
    ----------
    model : MechanicalModel
        The controller's model of the robot (fully actuated).
    Kp, Kd : float, array_like (n,) or (n, n)
        Gains of the error dynamics (1/s^2, 1/s); e.g. ``Kp = 400, Kd = 40``
        (``wn = 20 rad/s``, critically damped).
    trajectory : dynalab.trajectories.Trajectory
        Joint-space reference with its velocity and acceleration.
    """

    who = "ComputedTorque"

    def __init__(self, model: Any, Kp: Any, Kd: Any, trajectory: Any):
        model = _mechanical(model, self.who)
        self._to_u = _input_map(model, self.who)
        self._setup(model, Kp, Kd, trajectory, model.n_dof)

    def __call__(self, t, x):
        """The input ``u(t, x)``, shape ``(n_inputs,)``."""
        q, dq = self._split(x)
        ref = self.trajectory
        e, de = ref.position(t) - q, ref.velocity(t) - dq
        m = self.model
        v = ref.acceleration(t) + self.Kd @ de + self.Kp @ e
        tau = m.mass_matrix(q) @ v + m.coriolis(q, dq) @ dq + m.gravity(q) + m.friction(dq)
        return np.array(self._to_u(tau), dtype=float)

    def __repr__(self) -> str:
        return f"ComputedTorque({self.model.name}, {self.trajectory!r})"


@dataclass
class TrackingReport:
    """Reference, tracking error and control effort of a tracking run.

    Attributes
    ----------
    t : ndarray (k,)
        Output times (s).
    reference : ndarray (k, n)
        ``q_ref(t)``.
    error : ndarray (k, n)
        ``q_ref - q`` (joint units).
    max_error : ndarray (n,)
        Max ``|error|`` per joint.
    effort : ndarray (k, m)
        The inputs at the output times.
    effort_rms, effort_max : ndarray (m,)
        RMS over time (trapezoidal rule on the output times, which ode45 spaces
        unevenly) and max ``|u|`` per input.
    joint_names, joint_units, input_names, input_units : tuple of str
    """

    t: np.ndarray
    reference: np.ndarray
    error: np.ndarray
    max_error: np.ndarray
    effort: np.ndarray
    effort_rms: np.ndarray
    effort_max: np.ndarray
    joint_names: tuple
    joint_units: tuple
    input_names: tuple
    input_units: tuple

    def __str__(self) -> str:
        lines = [_("max |error|: ") + ", ".join(f"{n} {e:.3g} {u}" for n, e, u in
                                              zip(self.joint_names, self.max_error, self.joint_units))]
        lines.append(_("effort RMS / max: ") + ", ".join(
            f"{n} {r:.3g} / {mx:.3g} {u}" for n, r, mx, u in
            zip(self.input_names, self.effort_rms, self.effort_max, self.input_units)))
        return "\n".join(lines)


def tracking_report(res: Any, trajectory: Any) -> TrackingReport:
    """Tracking error and control effort of a `dynalab.simulate` result against `trajectory`.

    Parameters
    ----------
    res : SimulationResult
        A run of a mechanical model (``res.x`` holds ``[q, dq]``, ``res.u`` the inputs).
    trajectory : dynalab.trajectories.Trajectory
        The joint-space reference of the run.
    """
    model = _mechanical(getattr(res, "model", None), "tracking_report")
    n = model.n_dof
    if getattr(trajectory, "n", None) != n:
        raise ValueError(_("tracking_report: `trajectory` must have {n} coordinates (the joints of "
                           "{model}).").format(n=n, model=model.name))
    t = np.asarray(res.t, dtype=float)
    ref = trajectory.position(t).reshape(len(t), n)
    err = ref - np.asarray(res.x)[:, :n]
    u = np.asarray(res.u, dtype=float).reshape(len(t), -1)
    span = t[-1] - t[0]
    if span > 0:
        # trapezoidal rule by hand: np.trapezoid needs NumPy 2 (dynalab supports 1.24)
        u2 = u * u
        rms = np.sqrt(np.sum(0.5 * (u2[1:] + u2[:-1]) * np.diff(t)[:, None], axis=0) / span)
    else:
        rms = np.sqrt(np.mean(u * u, axis=0))
    return TrackingReport(t, ref, err, np.max(np.abs(err), axis=0), u, rms,
                          np.max(np.abs(u), axis=0), tuple(model.coordinates),
                          tuple(model.coordinate_units), tuple(model.input_names),
                          tuple(model.input_units))
