"""The texts the ``dynalab`` commands print about a run: numbers as a teacher writes
them, an input's formula (`describe_input`), the scenario line before a run and the
summary after it."""

from __future__ import annotations

import math

import numpy as np

from .cli_common import FIXED_STEP
from .i18n import _


def number_text(value) -> str:
    """A number as a teacher writes it: ``1e-3`` and ``1e-6``, not ``0.001`` or ``1e-06``."""
    value = float(value)
    text = f"{value:.6g}" if value == 0 or abs(value) >= 0.01 else f"{value:.5e}"
    if "e" in text:
        mantissa, exponent = text.split("e")
        text = f"{float(mantissa):g}e{int(exponent)}"
    return text


def numbers_text(values) -> str:
    """Numbers as `number_text` writes them, comma-separated."""
    return ", ".join(number_text(v) for v in np.ravel(np.asarray(values, dtype=float)))


def _sine_text(amplitude, frequency, phase, offset) -> str:
    omega = 2.0 * math.pi * frequency
    if abs(phase - math.pi / 2) < 1e-12:
        core = f"{number_text(amplitude)}*cos({number_text(omega)}*t)"
    elif phase == 0:
        core = f"{number_text(amplitude)}*sin({number_text(omega)}*t)"
    else:
        core = f"{number_text(amplitude)}*sin({number_text(omega)}*t {'+' if phase > 0 else '-'} {number_text(abs(phase))})"
    return core if offset == 0 else f"{number_text(offset)} + {core}"


def describe_input(u, n_inputs: int) -> list[str] | str:
    """A short text of an input: one text per channel, or one text for all.

    Constants give their numbers, the signals of :mod:`dynalab.signals` their
    formula (``14.715*cos(2.08806*t)``, ``0.01 for 0 <= t < 0.1 s, else 0``),
    other functions their name. Used by ``show`` (the model's default) and by
    every run's scenario line, so nobody runs a driven model without knowing.

    Parameters
    ----------
    u : array_like, Signal or callable
        What ``model.default_u`` returns, or what ``simulate`` was given.
    n_inputs : int

    Returns
    -------
    list of str or str
        A list of ``n_inputs`` texts where each channel has its own, else one text.
    """
    from . import signals

    def each(*arrays):
        arrays = [np.broadcast_to(np.ravel(np.asarray(a, dtype=float)), (n_inputs,))
                  for a in arrays]
        return [tuple(float(a[i]) for a in arrays) for i in range(n_inputs)]

    if isinstance(u, signals.Constant):
        u = u.value
    if isinstance(u, signals.Step):
        return [(_("{a} from t = {t0} s, 0 before").format(a=number_text(a), t0=number_text(t0))
                 if o == 0 else
                 _("{o}, {total} from t = {t0} s").format(o=number_text(o),
                                                          total=number_text(o + a),
                                                          t0=number_text(t0)))
                for a, o, t0 in each(u.amplitude, u.offset, u.t0)]
    if isinstance(u, signals.Pulse):
        every = ("" if u.period is None else
                 _(", repeated every {period} s").format(period=number_text(u.period)))
        return [_("{high} for {t0} <= t < {t1} s, else {low}").format(
                    high=number_text(o + a), t0=number_text(u.t0),
                    t1=number_text(u.t0 + u.width), low=number_text(o)) + every
                for a, o in each(u.amplitude, u.offset)]
    if isinstance(u, signals.Ramp):
        return [(f"{number_text(o)} + " if o else "") + f"{number_text(k)}*"
                + ("t" if u.t0 == 0 else f"max(t - {number_text(u.t0)}, 0)")
                for k, o in each(u.slope, u.offset)]
    if isinstance(u, signals.Sine):
        return [_sine_text(*v) for v in each(u.amplitude, u.frequency, u.phase, u.offset)]
    if isinstance(u, signals.Chirp):
        return [(f"{number_text(o)} + " if o else "")
                + _("{a}*sin(...) sweeping {f0} to {f1} Hz over {t1} s ({method})").format(
                    a=number_text(a), f0=number_text(u.f0), f1=number_text(u.f1),
                    t1=number_text(u.t1), method=u.method)
                for a, o in each(u.amplitude, u.offset)]
    if isinstance(u, signals.Sampled):
        return _sampled_text(u)
    if callable(u):
        name = getattr(u, "__name__", "") or type(u).__name__
        return (_("a Python function") if name == "<lambda>" else
                _("the Python function {name}").format(name=name))
    try:
        values = np.ravel(np.asarray(u, dtype=float))
    except (TypeError, ValueError):
        return repr(u)
    if values.size == 1 and n_inputs > 1:
        values = np.full(n_inputs, values[0])
    return [number_text(v) for v in values] if values.size == n_inputs else numbers_text(values)


def _sampled_text(u) -> str:
    if u.hold:
        text = _("sampled at {n} times from {t0} to {t1} s (held between samples)")
    else:
        text = _("sampled at {n} times from {t0} to {t1} s (interpolated between samples)")
    return text.format(n=u.times.size, t0=number_text(u.times[0]),
                       t1=number_text(u.times[-1]))


def input_with_units(model, u) -> str:
    """``tau = 14.715*cos(2.08806*t) [N m]``, per input; ``no input`` for none."""
    if not model.n_inputs:
        return _("no input")
    text = describe_input(u, model.n_inputs)
    if isinstance(text, str):
        return text
    return ", ".join(f"{name} = {item}{f' [{unit}]' if unit else ''}"
                     for name, unit, item in zip(model.input_names, model.input_units, text))


def scenario_line(model, u_text, solver, options, h, tspan, x0) -> str:
    """The run in one line: model, input, solver and tolerances used, span, x0.

    `u_text` is what the user typed (``--u``), or None for the model's default.
    """
    if not model.n_inputs:
        inp = _("no input")
    elif u_text is None:
        inp = _("u = model default: {u}").format(u=input_with_units(model, model.default_u))
    else:
        inp = f"u = {u_text.strip()}"
    if solver in FIXED_STEP:
        how = _("{solver}, fixed step h = {h} s").format(solver=solver, h=number_text(h))
    else:
        from .export_m import effective_tolerances

        used = effective_tolerances(options)
        parts = [f"RelTol {number_text(used['RelTol'])}", f"AbsTol {numbers_text(used['AbsTol'])}"]
        parts += [f"{k} {numbers_text(v)}" for k, v in dict(options.items()).items()
                  if k not in ("RelTol", "AbsTol")] if options is not None else []
        how = f"{solver}, {', '.join(parts)}"
    span = ("t = 0 .. 10 s" if tspan is None else
            f"t = {number_text(tspan[0])} .. {number_text(tspan[-1])} s" if len(tspan) == 2 else
            f"t = {number_text(tspan[0])} .. {number_text(tspan[-1])} s "
            + _("({n} output times)").format(n=len(tspan)))
    start = "" if x0 is None else f", x0 = {numbers_text(x0)}"
    return f"{model.name}: {inp}; {how}; {span}{start}"


def run_summary(result, elapsed, wrote_lines):
    """The lines after a run: solver statistics, warning, final state, check, files."""
    from .plotting import unit_suffix

    names = result.model.state_names
    units = result.model.state_units
    lines = [_("{model}: {solver}, t = {t0:g} .. {tf:g} s, {steps} steps, {failed} failed, "
               "{fevals} f-evals, {rows} rows, {ms:.0f} ms").format(
                   model=result.model.name, solver=result.solver, t0=result.t[0],
                   tf=result.t[-1], steps=result.stats.nsteps, failed=result.stats.nfailed,
                   fevals=result.stats.nfevals, rows=len(result.t), ms=elapsed * 1e3)]
    if not result.success:
        lines.append(_("  warning: {message}").format(message=result.message))
    final = ", ".join(f"{n}={v:.6g}{unit_suffix(u)}"
                      for n, u, v in zip(names, units, result.x[-1]))
    lines.append(_("  final state: {final}").format(final=final))
    check = getattr(result, "check", None)
    if check is not None:
        lines.append(_("  check: {verdict}").format(verdict=check.verdict()))
        if check.energy_drift is not None:
            lines.append(_("  energy drift of the reference run (from t = {t0:g} s, no input, "
                           "no friction): {drift:.2g} of the energy exchanged")
                         .format(t0=check.energy_drift_from, drift=check.energy_drift))
    lines.extend(wrote_lines)
    return "\n".join(lines)
