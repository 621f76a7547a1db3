"""Export a closed-loop run (a model under a `dynalab.control` controller) to Octave/MATLAB.

`export_closed_loop` writes three files that run unchanged in GNU Octave and MATLAB:

* ``<name>_rhs.m``: ``dx = <name>_rhs(t, x, u)``, the model's equations as
  `dynalab.export_m` writes them, with the input as an argument;
* ``<name>_ctrl.m``: ``u = <name>_ctrl(t, x)``, the control law written from its
  numbers (gains, references, limits, the coefficient table of a trajectory, the
  controller model's parameters), one local function per part of the law;
* ``<name>_run.m``: the script. A static law closes the loop inside one ``ode45``
  call; a `Sampled` law (zero-order hold) is a loop of ``ode45`` calls, one per
  sample, each with the input held, as `dynalab.control.simulate_closed_loop`
  runs it. It writes ``<name>_octave.csv`` (``t``, the states, the inputs) and,
  for a sampled law, ``<name>_samples.csv`` (``t_k``, ``x_k``, ``u_k``).

Supported laws (`SUPPORTED`): `StateFeedback` (wrapped angle errors),
`Saturation` of a supported law, `StatePD`, the tracking `PD` (gravity
compensation) and `ComputedTorque` of a model in `MECHANICAL_TERMS` following a
`dynalab.trajectories.Trajectory`, `EnergySwingUp`, and `Sampled` of a static one. Anything else
is refused with one line naming it. No text becomes code: numbers pass
`octave_number`, names `octave_name`, free text `octave_comment_text`.

The arithmetic is dynalab's, operation by operation (the same formulas in the
same order: the angle wrap ``e - 2 pi ceil((e - pi) / (2 pi))``, Horner's rule on
the trajectory's coefficients, ``M v + C dq + g + friction``), so the two runs
differ by the rounding of matrix products and of the model's equations only.

Examples
--------
>>> import numpy as np
>>> from dynalab import control
>>> from dynalab.models import FurutaPendulum
>>> model = FurutaPendulum()
>>> K, _, _ = control.lqr(control.linearize(model, [0, 0, 0, 0], [0]), np.diag([1, 10, 1, 1]), [[10.0]])
>>> ctrl = control.StateFeedback(K, wrap=["th1"], state_names=model.state_names)
>>> export_closed_loop(model, ctrl, (0, 5), [0, 0.2, 0, 0], "out")   # doctest: +SKIP
['out/furuta_rhs.m', 'out/furuta_ctrl.m', 'out/furuta_run.m']
"""

from __future__ import annotations

import math
import os
from typing import Any, Sequence

import numpy as np

from .export_m import (MECHANICAL_TERMS, ExportError, check_exportable, check_generated,
                       check_scenario, octave_comment_text, octave_name, octave_number,
                       odeset_call, rhs_file, run_file)
from .i18n import N_, _

__all__ = ["export_closed_loop", "closed_loop_files", "sample_count", "SUPPORTED"]

#: The controllers `export_closed_loop` writes in Octave.
SUPPORTED = ("StateFeedback", "Saturation", "StatePD", "PD", "ComputedTorque", "EnergySwingUp",
             N_("Sampled (of one of these)"))


def _matrix(a: Any) -> str:
    """A float matrix (or vector, as a column) as an Octave literal, full precision."""
    a = np.asarray(a, dtype=float)
    if a.ndim <= 1:
        return "[" + "; ".join(octave_number(v) for v in a.reshape(-1)) + "]"
    rows = [", ".join(octave_number(v) for v in row) for row in a]
    return "[" + ("\n  ".join(rows) if len(rows) > 3 else "; ".join(rows)) + "]"  # one row a line


def _refuse(ctrl: Any, why: str = "") -> ExportError:
    """The error for an unsupported controller; `why` a translated reason, or empty."""
    kind = type(ctrl).__name__
    supported = ", ".join(SUPPORTED[:-1] + (_("Sampled (of one of these)"),))
    if why:
        return ExportError(_("cannot export the controller {kind} ({why}) to Octave: supported are "
                             "{supported}").format(kind=kind, why=why, supported=supported))
    return ExportError(_("cannot export the controller {kind} to Octave: supported are {supported}")
                       .format(kind=kind, supported=supported))


def sample_count(t0: float, tf: float, Ts: float) -> int:
    """Samples of a `Sampled` run over ``[t0, tf]``: ``t_k = t0 + k Ts`` while ``t_k < tf``.

    The same count as `dynalab.control.simulate_closed_loop` (the last interval
    may be short; ``t_k`` by multiplication, no drift).
    """
    n = max(1, math.ceil((tf - t0) / Ts - 1e-9))
    return sum(1 for k in range(n) if min(t0 + (k + 1) * Ts, tf) > t0 + k * Ts)


class _Law:
    """Collects the local functions of ``<name>_ctrl.m`` for one controller tree."""

    def __init__(self, model):
        self.model = model
        self.functions: list[list[str]] = []

    def add(self, ctrl: Any) -> tuple[str, int]:
        """Write `ctrl` as a local function; return its name and its number of outputs."""
        from .control import (PD, ComputedTorque, EnergySwingUp, Saturation, StateFeedback,
                              StatePD)

        writers = {StateFeedback: self._state_feedback, Saturation: self._saturation,
                   StatePD: self._state_pd, PD: self._pd, ComputedTorque: self._computed_torque,
                   EnergySwingUp: self._swing_up}
        writer = writers.get(type(ctrl))
        if writer is None and type(ctrl).__name__ == "Switched":
            # Measured: Octave 7.3's ode45 ends a terminal-event run at the last step before
            # the event, not at the located event, so the hand-over would not fall where
            # dynalab (and MATLAB) put it.
            raise _refuse(ctrl, _("a hand-over: Octave 7.3 does not stop at the located event"))
        if writer is None:
            raise _refuse(ctrl)
        name = f"law{len(self.functions) + 1}"
        self.functions.append([])  # reserve the slot: nested laws get the next numbers
        index = len(self.functions) - 1
        body, outputs = writer(ctrl)
        self.functions[index] = [f"function u = {name}(t, x)", *body, "end"]
        return name, outputs

    def _wrap(self, indices: Sequence[int], var: str) -> list[str]:
        if not indices:
            return []
        names = ", ".join(octave_comment_text(self.model.state_names[i])
                          if i < self.model.n_states else str(i) for i in indices)
        w = "[" + " ".join(str(i + 1) for i in indices) + "]"
        return [f"w = {w};  % angle errors wrapped to (-pi, pi]: {names}",
                f"{var}(w) = {var}(w) - 2*pi*ceil(({var}(w) - pi)/(2*pi));"]

    def _state_feedback(self, c) -> tuple[list[str], int]:
        if c.n_states != self.model.n_states:
            raise ExportError(_("StateFeedback: K has {columns} columns, the model has {n} states")
                              .format(columns=c.n_states, n=self.model.n_states))
        lines = ["% State feedback u = u_ref - K (x - x_ref) (MATLAB's sign)",
                 f"K = {_matrix(c.K)};",
                 f"x_ref = {_matrix(c.x_ref)};",
                 f"u_ref = {_matrix(c.u_ref)};",
                 "e = x - x_ref;",
                 *self._wrap(c.wrap, "e"),
                 "u = u_ref - K*e;"]
        return lines, c.n_inputs

    def _saturation(self, c) -> tuple[list[str], int]:
        inner, outputs = self.add(c.controller)
        if c.umin.size not in (1, outputs):
            raise ExportError(_("Saturation: {limits} limits for {n} inputs")
                              .format(limits=c.umin.size, n=outputs))
        lines = [f"% Saturation: the output of {inner} clipped to [umin, umax] (actuator limits)",
                 f"v = {inner}(t, x);",
                 f"umin = {_matrix(c.umin)};",
                 f"umax = {_matrix(c.umax)};",
                 "u = min(max(v, umin), umax);"]
        return lines, outputs

    def _state_pd(self, c) -> tuple[list[str], int]:
        names = self.model.state_names
        if max(c.state, c.rate) >= self.model.n_states:
            raise ExportError(_("StatePD: state index {index} out of range for {n} states")
                              .format(index=max(c.state, c.rate), n=self.model.n_states))
        lines = [f"% PD on {octave_comment_text(names[c.state])} with the measured rate "
                 f"{octave_comment_text(names[c.rate])}: u = kp e - kd rate + u0",
                 f"e = {octave_number(c.setpoint)} - x({c.state + 1});"]
        if c.wrap:
            lines.append("e = e - 2*pi*ceil((e - pi)/(2*pi));  % wrapped to (-pi, pi]")
        lines.append(f"u = {octave_number(c.kp)}*e - {octave_number(c.kd)}*x({c.rate + 1}) + "
                     f"{octave_number(c.u0)};")
        return lines, 1

    # -- tracking laws: the reference, the model's terms, the input map

    def _reference(self, traj) -> list[str]:
        """Statements setting the columns qr, dqr, ddqr at time t (`Trajectory` semantics)."""
        k, d1, m = traj.coeffs.shape
        tables = []
        for var, c in (("P", traj.coeffs), ("V", traj._dc), ("A", traj._ddc)):
            tables.append(f"{var} = {_matrix(np.asarray(c).reshape(-1, m))};")
        return [
            f"% Reference: {octave_comment_text(repr(traj))}",
            "% Piecewise polynomial in tau = t - breaks(i): segment i is a block of rows of",
            "% P (position), V (velocity), A (acceleration), lowest power first",
            f"breaks = {_matrix(traj.breaks)};",
            *tables,
            "i = max(1, sum(breaks(1:end-1) <= t));  % the segment (the first/last holds outside)",
            "tau = min(max(t, breaks(1)), breaks(end)) - breaks(i);",
            f"qr = horner_rows(P, (i - 1)*{d1}, {d1}, tau);",
            f"dqr = horner_rows(V, (i - 1)*{traj._dc.shape[1]}, {traj._dc.shape[1]}, tau);",
            f"ddqr = horner_rows(A, (i - 1)*{traj._ddc.shape[1]}, {traj._ddc.shape[1]}, tau);",
            "if t < breaks(1) || t > breaks(end)  % held end points: at rest",
            "  dqr = 0*dqr;",
            "  ddqr = 0*ddqr;",
            "end",
        ]

    def _model_terms(self, model, who: str) -> list[str]:
        """The parameters of `model` and its M, C, G, Fr statements (of q, dq)."""
        writer = MECHANICAL_TERMS.get(type(model))
        if writer is None:
            raise ExportError(_("{who}: no Octave form of M, C, g for the model {model!r} "
                                "(class {kind}); supported: {supported}")
                              .format(who=who, model=octave_comment_text(model.name),
                                      kind=type(model).__name__,
                                      supported=", ".join(cls.name for cls in MECHANICAL_TERMS)))
        names = [octave_name(p.name, "parameter name") for p in model.parameters]
        lines = [f"% The controller's model: {octave_comment_text(repr(model))}"]
        for p, var in zip(model.parameters, names):
            unit = f" [{p.unit}]" if p.unit and p.unit != "1" else ""
            lines.append(f"{var} = "
                         f"{octave_number(model.params[p.name])};  "
                         f"% {octave_comment_text(p.description + unit)}")
        return lines + writer(model)

    def _to_inputs(self, model, who: str) -> list[str]:
        from .control.tracking import input_map_inverse

        if model is None:
            return ["u = tau;  % the inputs are the generalized forces"]
        inverse = input_map_inverse(model, who)
        if inverse is None:
            return ["u = tau;  % the inputs are the generalized forces"]
        P, tau0 = inverse
        return [f"Pinv = {_matrix(P)};  % pinv of the input map B: input_forces(u) = B u + tau0",
                f"tau0 = {_matrix(tau0)};",
                "u = Pinv*(tau - tau0);"]

    def _tracking_head(self, c, who: str) -> list[str]:
        n = c._n
        if 2 * n != self.model.n_states:
            raise ExportError(_("{who}: {joints} joints, the model has {n} states")
                              .format(who=who, joints=n, n=self.model.n_states))
        self.helpers = True
        return [*self._reference(c.trajectory),
                f"q = x(1:{n});",
                f"dq = x({n + 1}:{2 * n});",
                "e = qr - q;",
                "de = dqr - dq;",
                f"Kp = {_matrix(c.Kp)};",
                f"Kd = {_matrix(c.Kd)};"]

    def _pd(self, c) -> tuple[list[str], int]:
        lines = ["% PD tracking tau = Kp e + Kd de" + (" + g(q) (gravity compensation)"
                                                     if c.gravity_compensation else ""),
                 *self._tracking_head(c, "PD"),
                 "tau = Kp*e + Kd*de;"]
        if c.gravity_compensation:
            lines += [*self._model_terms(c.model, "PD"), "tau = tau + G;"]
        outputs = c.model.n_inputs if c.model is not None else c._n
        return lines + self._to_inputs(c.model, "PD"), outputs

    def _computed_torque(self, c) -> tuple[list[str], int]:
        lines = ["% Computed torque tau = M(q) (ddq_ref + Kd de + Kp e) + C(q, dq) dq + g(q) "
                 "+ friction(dq)",
                 *self._tracking_head(c, "ComputedTorque"),
                 *self._model_terms(c.model, "ComputedTorque"),
                 "v = ddqr + Kd*de + Kp*e;",
                 "tau = M*v + C*dq + G + Fr;"]
        return lines + self._to_inputs(c.model, "ComputedTorque"), c.model.n_inputs

    def _swing_up(self, c) -> tuple[list[str], int]:
        if type(c.model) is not type(self.model):
            raise ExportError(_("EnergySwingUp: made for a {made_for}, the model is a {kind}")
                              .format(made_for=type(c.model).__name__, kind=type(self.model).__name__))
        n = octave_number
        return [
            "% Energy swing-up (Astrom and Furuta 2000): the pivot acceleration",
            "% a = sat_amax(k (E - E0) sign(dth cos th)), turned into the input by the",
            "% model's equations (unactuated row for ddth, actuated row for u), clipped to umax",
            f"J = {n(c._J)};  % pendulum inertia about the pivot (kg m^2)",
            f"mgl = {n(c._mgl)};  % m g l (N m)",
            "th = x(2);",
            "dth = x(4);",
            "energy = 0.5*J*dth*dth + mgl*(cos(th) - 1);",
            f"a = min(max({n(c.k)}*(energy - {n(c.E0)})*sign(dth*cos(th)), "
            f"-{n(c.amax)}), {n(c.amax)});",
            "q = x(1:2);",
            "dq = x(3:4);",
            *self._model_terms(c.model, "EnergySwingUp"),
            "h = C*dq + G + Fr;",
            "ddth = -(M(2, 1)*a + h(2))/M(2, 2);",
            "u = M(1, 1)*a + M(1, 2)*ddth + h(1);",
            f"u = min(max(u, -{n(c.umax)}), {n(c.umax)});",
        ], 1

    helpers = False

    def helper_functions(self) -> list[str]:
        """The local functions the laws call (Horner's rule of the references)."""
        return _HORNER if self.helpers else []


#: Horner's rule on one segment's rows, as `Trajectory._eval` runs it (from a zero row).
_HORNER = [
    "function y = horner_rows(c, first, r, tau)",
    "% The polynomial with coefficients in rows first+1 .. first+r of c (lowest power",
    "% first) at tau, by Horner's rule from the highest power; a column",
    "y = zeros(1, size(c, 2));",
    "for j = r:-1:1",
    "  y = y*tau + c(first + j, :);",
    "end",
    "y = y.';",
    "end",
]


# ----------------------------------------------------------------------------- files


def _ctrl_file(model, ctrl, name: str) -> tuple[str, int]:
    """The text of ``<name>_ctrl.m`` and the number of inputs the law gives."""
    law = _Law(model)
    top, outputs = law.add(ctrl)
    fn = f"{name}_ctrl"
    text = octave_comment_text
    lines = [f"function u = {fn}(t, x)",
             f"%{fn.upper()}  The controller of the {text(model.name)} closed loop: u = {fn}(t, x).",
             "%   t: time (s), x: the state (a column), u: the inputs (a column).",
             f"%   Written by dynalab export-m from {text(repr(ctrl))}.",
             f"%   The model is in {name}_rhs.m; run {name}_run.m.",
             f"u = {top}(t, x);",
             "end"]
    for body in law.functions + ([law.helper_functions()] if law.helpers else []):
        lines += [""] + body
    return "\n".join(lines) + "\n", outputs


def _static_solve(model, name: str, solver: str) -> list[str]:
    m = model.n_inputs
    return [f"[t, x] = {solver}(@(t, x) {name}_rhs(t, x, {name}_ctrl(t, x)), tspan, x0, opts);",
            "% The inputs at the output times: the controller on the solution",
            f"uout = zeros(numel(t), {m});",
            "for k = 1:numel(t)",
            f"  uout(k, :) = {name}_ctrl(t(k), x(k, :).').';",
            "end"]


def _sampled_solve(model, name: str, tspan, Ts: float) -> list[str]:
    n, m = model.n_states, model.n_inputs
    N = sample_count(float(tspan[0]), float(tspan[-1]), Ts)
    header = ",".join(("t",) + tuple(model.state_names) + tuple(model.input_names))
    return [
        f"Ts = {octave_number(Ts)};  % sample period (s): zero-order hold",
        f"N = {N};  % samples t_k = t0 + k*Ts, k = 0..N-1 (the last interval ends at tf)",
        "t0 = tspan(1);",
        "tf = tspan(end);",
        f"tk = zeros(N, 1); xk = zeros(N, {n}); uk = zeros(N, {m});",
        "T = cell(N, 1); X = cell(N, 1); U = cell(N, 1);",
        "xs = x0;",
        "for k = 0:N-1",
        "  ta = t0 + k*Ts;  % by multiplication: no drift of the sample times",
        "  tb = min(t0 + (k + 1)*Ts, tf);",
        f"  us = {name}_ctrl(ta, xs);  % sampled at t_k, held over [t_k, t_k+1]",
        f"  [ts, ys] = ode45(@(t, x) {name}_rhs(t, x, us), [ta tb], xs, opts);",
        "  tk(k + 1) = ta; xk(k + 1, :) = xs.'; uk(k + 1, :) = us.';",
        "  T{k + 1} = ts; X{k + 1} = ys; U{k + 1} = repmat(us.', numel(ts), 1);",
        "  xs = ys(end, :).';",
        "end",
        "t = vertcat(T{:}); x = vertcat(X{:}); uout = vertcat(U{:});",
        "% The samples t_k, x_k, u_k, one row each",
        "here_ = fileparts(mfilename('fullpath'));",
        "if isempty(here_)",
        "  here_ = pwd;",
        "end",
        f"fid = fopen(fullfile(here_, '{name}_samples.csv'), 'w');",
        "if fid < 0",
        f"  error('{name}_run: cannot write {name}_samples.csv');",
        "end",
        f"fprintf(fid, '%s\\n', '{header}');",
        f"fprintf(fid, [repmat('%.17g,', 1, {n + m}), '%.17g\\n'], [tk, xk, uk].');",
        "fclose(fid);",
    ]


def closed_loop_files(folder: str | os.PathLike, name: str) -> dict[str, str]:
    """Paths of the files of an exported closed loop: rhs, ctrl, run, csv, samples."""
    folder = os.fspath(folder)
    return {key: os.path.join(folder, f"{name}_{suffix}") for key, suffix in
            (("rhs", "rhs.m"), ("ctrl", "ctrl.m"), ("run", "run.m"), ("csv", "octave.csv"),
             ("samples", "samples.csv"))}


def export_closed_loop(model, controller, tspan, x0, folder: str | os.PathLike, *, options=None,
                       name: str | None = None) -> list[str]:
    """Write ``<name>_rhs.m``, ``<name>_ctrl.m`` and ``<name>_run.m`` for a closed-loop run.

    Parameters
    ----------
    model : Model
        A model `dynalab.export_m.export_m` exports (built-in, derived).
    controller : StateFeedback, Saturation, StatePD, PD, ComputedTorque, EnergySwingUp or Sampled
        The law, as `dynalab.control.simulate_closed_loop` takes it (`SUPPORTED`).
    tspan : (float, float)
        ``(t0, tf)`` in seconds, ``tf > t0``.
    x0 : array_like or None
        Initial state (None: ``model.default_x0``).
    folder : str or path
        Where the files go (created if needed).
    options : OdeOptions, optional
        From `dynalab.odeset`, for the ``ode45`` call(s): RelTol, AbsTol,
        NormControl, InitialStep, MaxStep, Refine, NonNegative.
    name : str, optional
        Stem of the file and function names (default: as `export_m`).

    Returns
    -------
    list of str
        The paths of ``<name>_rhs.m``, ``<name>_ctrl.m``, ``<name>_run.m``.

    Raises
    ------
    ExportError
        One line: an unsupported controller (named), model, option or scenario value.
    """
    from .control import PID, Sampled

    name = check_exportable(model, name)
    tspan, x0 = check_scenario(model, tspan, x0)
    if tspan.size != 2 or not tspan[1] > tspan[0]:
        raise ExportError(_("tspan must be (t0, tf) with tf > t0 for a closed loop, got {tspan}")
                          .format(tspan=tspan.tolist()))
    for inp in model.input_names:  # CSV header
        octave_name(inp, "input name")
    if model.n_inputs == 0:
        raise ExportError(_("{model} has no inputs: there is nothing to control")
                          .format(model=model.name))
    if isinstance(controller, PID):
        raise _refuse(controller, _("its integral is a controller state"))
    law = controller.controller if isinstance(controller, Sampled) else controller
    ctrl_text, outputs = _ctrl_file(model, law, name)
    if outputs != model.n_inputs:
        raise ExportError(_("the controller gives {got} inputs, {model} has {n} ({inputs})")
                          .format(got=outputs, model=model.name, n=model.n_inputs,
                                  inputs=", ".join(model.input_names)))
    odeset_text = odeset_call(options, model.n_states)[0]
    what = f"the output of the controller in {name}_ctrl.m"
    if isinstance(controller, Sampled):
        solve = _sampled_solve(model, name, tspan, controller.Ts)
        what += f", sampled every {controller.Ts:g} s and held"
    else:
        solve = _static_solve(model, name, "ode45")
    texts = {"rhs": rhs_file(model, name, [], what, u_argument=True), "ctrl": ctrl_text,
             "run": run_file(model, name, tspan, x0, odeset_text, "ode45", what, solve=solve,
                             extra_columns=model.input_names, extra="uout")}
    paths = closed_loop_files(folder, name)
    for key, text in texts.items():  # every text first: no half-written set of files
        check_generated(text, os.path.basename(paths[key]))
    os.makedirs(folder, exist_ok=True)
    from ._files import atomic_open

    for key in ("rhs", "ctrl", "run"):
        with atomic_open(paths[key], "w", encoding="utf-8", newline="\n") as fh:
            fh.write(texts[key])
    return [paths["rhs"], paths["ctrl"], paths["run"]]
