"""Ready closed-loop scenarios: one source for the command line, the exports and the animations.

``scenario(model_name, control)`` builds the model, designs the controller and
gives everything a run (or an exporter) needs: the controller objects with
their gains, the time span, the initial state, the reference or target, the
input limits. ``scn.run()`` simulates it (`simulate_closed_loop`).

=========  ================  ==================================================================
model      control           what
=========  ================  ==================================================================
furuta     lqr               LQR about upright (x0 = 0, 0.2, 0, 0; 5 s); saturated with `umax`,
                             sampled (zero-order hold) with `Ts`
furuta     swing-up          energy swing-up (umax 0.5 N m) handing over to the saturated LQR
                             in a region about upright (x0 hanging: th1 = pi - 0.1; 15 s)
scara      computed-torque   pick-and-place tracking (`track="pick-place"`, 4 s), Kp 400, Kd 40
scara      pd                the same reference, PD with gravity compensation, Kp 400, Kd 40
=========  ================  ==================================================================

References
----------
.. [1] K. J. Åström, R. M. Murray, *Feedback Systems*, 2nd ed., Princeton
   University Press, 2021, sec. 7.5 (LQR), 5.3 (settling).
.. [2] K. J. Åström, K. Furuta, "Swinging up a pendulum by energy control",
   Automatica 36 (2), 2000, 287-295.
.. [3] M. W. Spong, S. Hutchinson, M. Vidyasagar, *Robot Modeling and
   Control*, 2nd ed., Wiley, 2020, sec. 9.3-9.4.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass, field
from typing import Any, Callable

import numpy as np

from ..i18n import _

__all__ = ["Scenario", "scenario", "SCENARIOS", "TRACKS", "lqr_weights", "settle_time"]

#: The scenarios: model name -> its controls.
SCENARIOS = {"furuta": ("lqr", "swing-up"), "scara": ("computed-torque", "pd")}
#: The references a tracking scenario can follow.
TRACKS = ("pick-place",)
#: Furuta LQR weights (state order th0, th1, dth0, dth1): the pendulum angle weighs 10x
#: the rest, the torque 1 (N m)^-2 -- the settings of tests/test_swing_up.py, which catch
#: the swung-up pendulum with |tau| <= 0.5 N m.
FURUTA_Q = (1.0, 10.0, 1.0, 1.0)
FURUTA_R = 1.0
#: Swing-up: the catch region (rad, rad/s), and the energy aimed at (J): a slight excess
#: carries the pendulum into the region despite the input limit (see EnergySwingUp).
CATCH_REGION = {"th1": 0.3, "dth1": 3.0}
SWING_UP_E0 = 0.03
SWING_UP_UMAX = 0.5  # N m
#: Tracking gains: wn = 20 rad/s, critically damped (1/s^2, 1/s for computed torque;
#: N m/rad, N m s/rad -- and N/m, N s/m for q4 -- for the PD).
TRACK_KP, TRACK_KD = 400.0, 40.0
#: "Upright": |wrap(th1)| below this (rad), the issue's band.
UPRIGHT_BAND = 0.05


@dataclass(frozen=True, eq=False)
class Scenario:
    """A closed-loop scenario, ready to run and to export.

    Attributes
    ----------
    name : str
        ``"<model> <control>"``, e.g. ``"furuta swing-up"``.
    model : Model
        The simulated model (with the parameters given to `scenario`).
    control : str
        The control's name (``"lqr"``, ``"swing-up"``, ``"computed-torque"``, ``"pd"``).
    controller : callable u(t, x), Switched or Sampled
        What `simulate_closed_loop` runs. Its parts carry their gains
        (``StateFeedback.K``, ``EnergySwingUp.k``, ``ComputedTorque.Kp``...).
    tspan : (float, float)
        Time span (s).
    x0 : ndarray
        Initial state, in the model's state order and units.
    reference : callable or None
        ``reference(t) -> state array`` (the trajectory's ``[q, dq]``), or None.
    target : ndarray or None
        The state aimed at (Furuta: upright at rest), or None.
    input_limits : (ndarray, ndarray) or None
        ``(umin, umax)`` per input, in the input units, or None (unlimited).
    gains : dict
        The design: ``K``, ``Q``, ``R`` (LQR), ``Kp``, ``Kd`` (tracking),
        ``k``, ``amax``, ``E0`` (swing-up), ``Ts`` (sampled), ``catch`` (region).
    description : str
        One line, in the language of the moment it was built (`scenario`).
    options : OdeOptions or None
        Solver options of every segment (None: ode45's defaults).
    linear : LinearSystem or None
        The linearization the LQR was designed on.
    trajectory : Trajectory or None
        The joint-space reference of a tracking scenario.
    settle : (str, float) or None
        ``(state, band)`` of `settle_time` (the summary's settle time).
    """

    name: str
    model: Any
    control: str
    controller: Any
    tspan: tuple
    x0: np.ndarray
    reference: Callable | None
    target: np.ndarray | None
    input_limits: tuple | None
    gains: dict
    description: str
    options: Any = None
    linear: Any = None
    trajectory: Any = None
    settle: tuple | None = None
    switch_names: tuple = field(default=())

    def run(self, options=None):
        """Simulate the scenario: a `ClosedLoopSimulation` (``switches``, ``segments``, ``samples``).

        Parameters
        ----------
        options : OdeOptions, optional
            From `dynalab.odeset` (not Events); default `self.options`.
        """
        from .closed_loop import simulate_closed_loop

        return simulate_closed_loop(self.model, self.tspan, self.x0, self.controller,
                                    options=self.options if options is None else options)

    def columns(self, res):
        """Column names and matrix for the CSV: ``t``, states, inputs, then with a reference
        ``<state>_ref`` and the tracking errors ``e_<coordinate> = ref - q``."""
        names, data = res.columns()
        if self.reference is None:
            return names, data
        ref = reference_rows(self.reference, res.t, self.model.n_states)
        n = getattr(self.model, "n_dof", self.model.n_states)
        coords = list(self.model.state_names[:n])
        names = names + [f"{s}_ref" for s in self.model.state_names] + [f"e_{c}" for c in coords]
        return names, np.hstack([data, ref, ref[:, :n] - res.x[:, :n]])

    def summary(self, res) -> list[str]:
        """Short lines after a run: hand-over time, settle time, tracking max errors (with units)."""
        lines = []
        for t, frm, to in getattr(res, "switches", ()):
            lines.append("  " + _("hand-over {source} -> {target} at t = {t:.4f} s")
                         .format(source=frm, target=to, t=t))
        if self.settle is not None:
            state, band = self.settle
            ts = settle_time(res, state, band, self.target)
            unit = self.model.state_units[self.model.state_names.index(state)]
            lines.append("  " + _("settle time ({state} within {band:g} {unit} of the target to "
                                  "the end): ").format(state=state, band=band, unit=unit)
                         + (_("not settled") if ts is None else f"{ts:.3f} s"))
        if self.input_limits is not None:
            umax = float(np.max(np.abs(res.u))) if res.u.size else 0.0
            lines.append("  " + _("max |u| = {umax:.4g} (limits {limits})")
                         .format(umax=umax, limits=_limits_text(self)))
        if self.trajectory is not None:
            from .tracking import tracking_report

            rep = tracking_report(res, self.trajectory)
            by_unit = {}
            for name, err, unit in zip(rep.joint_names, rep.max_error, rep.joint_units):
                by_unit.setdefault(unit, []).append((name, err))
            for unit, items in by_unit.items():
                worst = max(items, key=lambda item: item[1])
                lines.append("  " + _("tracking max |error| [{unit}]: {errors} (worst {joint} "
                                      "{error:.3g} {unit})")
                             .format(unit=unit, errors=", ".join(f"{n} {e:.3g}" for n, e in items),
                                     joint=worst[0], error=worst[1]))
        return lines


def _limits_text(scn) -> str:
    lo, hi = scn.input_limits
    units = scn.model.input_units
    return ", ".join(f"{n} {a:g}..{b:g} {u}" for n, a, b, u in
                     zip(scn.model.input_names, lo, hi, units))


def reference_rows(reference, t, n_states) -> np.ndarray:
    """``reference(t)`` at the times `t` as a ``(len(t), n_states)`` array."""
    t = np.asarray(t, dtype=float)
    try:
        rows = np.asarray(reference(t), dtype=float)
    except (TypeError, ValueError):
        rows = None
    if rows is None or rows.shape != (len(t), n_states):
        rows = np.array([np.asarray(reference(ti), dtype=float) for ti in t]).reshape(len(t), n_states)
    return rows


def settle_time(res, state: str, band: float, target=None) -> float | None:
    """The first time after which ``|state - target|`` stays within `band` to the end of the run.

    Angles (unit ``rad``) are compared wrapped to ``(-pi, pi]``. None if the
    state is outside the band at the last output time.

    Parameters
    ----------
    res : SimulationResult
    state : str
        A state name.
    band : float
        Half-width of the band, in the state's unit (> 0).
    target : array_like, optional
        The state aimed at (default zeros).
    """
    from .controllers import wrap_angle

    names = tuple(res.model.state_names)
    if state not in names:
        raise ValueError(_("`state`: {state!r} is not a state; valid: {valid}.")
                         .format(state=state, valid=", ".join(names)))
    k = names.index(state)
    goal = 0.0 if target is None else float(np.asarray(target, dtype=float)[k])
    e = np.asarray(res.x[:, k], dtype=float) - goal
    if res.model.state_units[k].strip() == "rad":
        e = wrap_angle(e)
    outside = np.flatnonzero(np.abs(e) > band)
    if not outside.size:
        return float(res.t[0])
    last = outside[-1]
    return None if last == len(res.t) - 1 else float(res.t[last + 1])


def lqr_weights(model) -> tuple[np.ndarray, np.ndarray]:
    """The default LQR weights ``(Q, R)``: `FURUTA_Q`, `FURUTA_R` for the Furuta pendulum,
    identities for other models."""
    from ..models import FurutaPendulum

    if isinstance(model, FurutaPendulum):
        return np.diag(FURUTA_Q), np.array([[FURUTA_R]])
    return np.eye(model.n_states), np.eye(model.n_inputs)


# -- building ---------------------------------------------------------------------


def _positive(value, name):
    if value is None:
        return None
    if isinstance(value, bool) or not isinstance(value, numbers.Real) or not math.isfinite(value) \
            or value <= 0:
        raise ValueError(_("`{name}` must be a finite number > 0, got {value!r}.")
                         .format(name=name, value=value))
    return float(value)


def _span(tspan, default):
    from ._checks import span

    return default if tspan is None else span(tspan)


def _state(x0, default, model):
    if x0 is None:
        return np.array(default, dtype=float)
    x = np.asarray(x0, dtype=float).reshape(-1) if np.ndim(x0) else np.array([])
    if x.size != model.n_states or not np.all(np.isfinite(x)):
        raise ValueError(_("`x0` must be {n} finite values ({states}), got {x0!r}.")
                         .format(n=model.n_states, states=", ".join(model.state_names), x0=x0))
    return x


def scenario(model_name: str, control: str, *, track: str | None = None, umax: float | None = None,
             Ts: float | None = None, x0: Any = None, params: dict | None = None,
             tspan: Any = None) -> Scenario:
    """Build a ready closed-loop scenario (see the module docstring for the list).

    Parameters
    ----------
    model_name : str
        ``"furuta"`` or ``"scara"``.
    control : str
        Furuta: ``"lqr"``, ``"swing-up"``; SCARA: ``"computed-torque"``, ``"pd"``.
    track : str, optional
        SCARA reference, ``"pick-place"`` (the default for the SCARA; refused for the Furuta).
    umax : float, optional
        Input limit, ``|u| <= umax`` for every input (N m; N for the SCARA's q4), > 0.
        Swing-up default 0.5 N m; otherwise default unlimited.
    Ts : float, optional
        Sample period (s) of a zero-order-hold loop (not with swing-up). Default continuous.
    x0 : array_like, optional
        Initial state. Defaults: Furuta LQR ``0, 0.2, 0, 0``; swing-up ``0, pi - 0.1, 0, 0``
        (hanging, at rest); SCARA the reference's start.
    params : dict, optional
        Model parameters (`dynalab.models.get_model`); the controller is designed on that model.
    tspan : (float, float), optional
        Time span (s). Defaults: LQR (0, 5), swing-up (0, 15), tracking the reference's span.

    Returns
    -------
    Scenario

    Raises
    ------
    ValueError
        Unknown model, control or track (the message names the choices), bad numbers.

    Examples
    --------
    >>> scn = scenario("furuta", "lqr")
    >>> scn.x0.tolist(), scn.tspan, scn.gains["R"].tolist()
    ([0.0, 0.2, 0.0, 0.0], (0.0, 5.0), [[1.0]])
    """
    from ..models import get_model

    if not isinstance(model_name, str) or model_name not in SCENARIOS:
        raise ValueError(_("scenario: unknown model {model!r}; choose from {choices}.")
                         .format(model=model_name, choices=", ".join(SCENARIOS)))
    controls = SCENARIOS[model_name]
    if control not in controls:
        raise ValueError(_("scenario: unknown control {control!r} for {model}; choose from "
                           "{choices}.").format(control=control, model=model_name,
                                                choices=", ".join(controls)))
    umax, Ts = _positive(umax, "umax"), _positive(Ts, "Ts")
    if params is not None and not isinstance(params, dict):
        raise TypeError(_("`params` must be a dict of parameter values, got {got}.")
                        .format(got=type(params).__name__))
    model = get_model(model_name, **(params or {}))
    if model_name == "furuta":
        if track is not None:
            raise ValueError(_("`track` is for the SCARA's tracking controls; {model} {control} "
                               "has no reference to follow (got {track!r}).")
                             .format(model=model_name, control=control, track=track))
        if control == "lqr":
            return _furuta_lqr(model, umax, Ts, x0, tspan)
        return _furuta_swing_up(model, SWING_UP_UMAX if umax is None else umax, Ts, x0, tspan)
    track = "pick-place" if track is None else track
    if track not in TRACKS:
        raise ValueError(_("`track`: unknown reference {track!r}; choose from {choices}.")
                         .format(track=track, choices=", ".join(TRACKS)))
    return _scara_tracking(model, control, track, umax, Ts, x0, tspan)


def _upright_lqr(model):
    """The equilibrium upright, its linearization and the LQR designed on it."""
    from .design import lqr
    from .equilibrium import equilibrium
    from .linear import linearize

    x_eq, u_eq = equilibrium(model, np.zeros(model.n_states))
    sys = linearize(model, x_eq, u_eq)
    Q, R = lqr_weights(model)
    K, _riccati, poles = lqr(sys, Q, R)
    return x_eq, u_eq, sys, Q, R, K, poles


def _limits(umax, m):
    return None if umax is None else (np.full(m, -umax), np.full(m, umax))


def _two_percent(x0, x_eq) -> float:
    """The 2 % band of the initial pendulum error (rad), `UPRIGHT_BAND` from upright."""
    from .controllers import wrap_angle

    e0 = abs(float(wrap_angle(x0[1] - x_eq[1])))
    return 0.02 * e0 if e0 > 0 else UPRIGHT_BAND


def _furuta_lqr(model, umax, Ts, x0, tspan):
    from .closed_loop import Sampled
    from .controllers import Saturation, StateFeedback

    x_eq, u_eq, sys, Q, R, K, poles = _upright_lqr(model)
    x0 = _state(x0, [0.0, 0.2, 0.0, 0.0], model)
    ctrl = StateFeedback(K, x_eq, u_eq, wrap=["th1"], state_names=model.state_names)
    law = ctrl if umax is None else Saturation(ctrl, -umax, umax)
    controller = law if Ts is None else Sampled(law, Ts)
    how = "" if umax is None else f", |tau| <= {umax:g} N m"
    how += "" if Ts is None else _(", sampled every {Ts:g} s (zero-order hold)").format(Ts=Ts)
    gains = {"K": K, "Q": Q, "R": R, "poles": poles, "x_eq": x_eq, "u_eq": u_eq,
             "umax": umax, "Ts": Ts}
    return Scenario("furuta lqr", model, "lqr", controller, _span(tspan, (0.0, 5.0)),
                    x0, None, x_eq.copy(),
                    _limits(umax, 1), gains, _("Furuta pendulum balanced upright by LQR") + how,
                    linear=sys, settle=("th1", _two_percent(x0, x_eq)))


def _furuta_swing_up(model, umax, Ts, x0, tspan):
    from .closed_loop import Region, Switched
    from .controllers import Saturation, StateFeedback
    from .swing_up import EnergySwingUp

    if Ts is not None:
        raise ValueError(_("`Ts`: the swing-up hands over by events and runs continuous; "
                           "sampled control is for lqr, pd and computed-torque."))
    x_eq, u_eq, sys, Q, R, K, poles = _upright_lqr(model)
    catch = Saturation(StateFeedback(K, x_eq, u_eq, wrap=["th0", "th1"],
                                     state_names=model.state_names), -umax, umax)
    swing = EnergySwingUp(model, umax, E0=SWING_UP_E0)
    region = Region(model, CATCH_REGION, wrap=["th1"])
    controller = Switched(swing, catch, region, names=("swing-up", "lqr"))
    gains = {"K": K, "Q": Q, "R": R, "poles": poles, "x_eq": x_eq, "u_eq": u_eq, "umax": umax,
             "k": swing.k, "amax": swing.amax, "E0": swing.E0, "catch": dict(CATCH_REGION)}
    return Scenario("furuta swing-up", model, "swing-up", controller, _span(tspan, (0.0, 15.0)),
                    _state(x0, [0.0, math.pi - 0.1, 0.0, 0.0], model), None, x_eq.copy(),
                    _limits(umax, 1), gains,
                    _("Furuta pendulum swung up by energy control (|tau| <= {umax:g} N m), "
                      "caught by LQR in |th1| <= {th1:g} rad, |dth1| <= {dth1:g} rad/s")
                    .format(umax=umax, th1=CATCH_REGION["th1"], dth1=CATCH_REGION["dth1"]),
                    linear=sys, settle=("th1", UPRIGHT_BAND), switch_names=controller.names)


def _scara_tracking(model, control, track, umax, Ts, x0, tspan):
    from ..trajectories import pick_place
    from .closed_loop import Sampled
    from .controllers import Saturation
    from .tracking import PD, ComputedTorque

    ref = pick_place(model)
    if control == "computed-torque":
        law = ComputedTorque(model, TRACK_KP, TRACK_KD, ref)
        what = _("SCARA tracking the {track} reference (three via points in {duration:g} s) by "
                 "computed torque, Kp {kp:g}, Kd {kd:g}")
    else:
        law = PD(TRACK_KP, TRACK_KD, ref, model)
        what = _("SCARA tracking the {track} reference (three via points in {duration:g} s) by "
                 "PD with gravity compensation, Kp {kp:g}, Kd {kd:g}")
    m = model.n_inputs
    if umax is not None:
        law = Saturation(law, -umax, umax)
    controller = law if Ts is None else Sampled(law, Ts)
    how = "" if umax is None else f", |u| <= {umax:g}"
    how += "" if Ts is None else _(", sampled every {Ts:g} s").format(Ts=Ts)
    gains = {"Kp": TRACK_KP, "Kd": TRACK_KD, "umax": umax, "Ts": Ts}
    return Scenario(f"scara {control}", model, control, controller, _span(tspan, (ref.t0, ref.tf)),
                    _state(x0, ref.state(ref.t0), model), ref.state, None, _limits(umax, m),
                    gains, what.format(track=track, duration=ref.tf - ref.t0, kp=TRACK_KP,
                                       kd=TRACK_KD) + how,
                    trajectory=ref)
