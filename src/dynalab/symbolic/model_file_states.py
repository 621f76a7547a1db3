"""The first-order form of a model file: ``[states]`` with each derivative, ``[outputs]``.

`dynalab.symbolic.model_file.parse_model_text` declares the names (states, inputs,
parameters) and hands the rest here; the model is built by `from_equations`.
"""

from __future__ import annotations

import sympy as sp

from . import drawing
from ..i18n import _, ngettext
from .first_order import from_equations
from .model_expressions import parse_expression
from .model_source import (Source, draw_error, entries, number, read_draw, string,
                           with_overrides)

__all__ = ["state_entries", "first_order_model", "MAX_STATES"]

#: Most states of a first-order model file.
MAX_STATES = 100


def state_entries(src: Source, data: dict):
    """The ``[states]`` table as ``[(name, {unit, derivative, description})]``."""
    value = data["states"]
    if not isinstance(value, dict):
        raise src.error(None, "states", _('expected a table [states] of name = {{ derivative = '
                                          '"...", unit = "..." }}').format())
    if len(value) > MAX_STATES:
        raise src.error("states", None, _("{n} entries, at most {limit} states")
                        .format(n=len(value), limit=MAX_STATES))
    if not value:
        raise src.error("states", None, _("declare at least one state with its derivative"))
    fields = ("derivative", "unit", "description")
    for key, spec in value.items():
        if not isinstance(spec, dict):
            raise src.error("states", key, _('expected {{ derivative = "...", unit = "..." }}, '
                                             'got {got!r}').format(got=spec))
        unknown = [k for k in spec if k not in fields]
        if unknown:
            raise src.error("states", key, _("unknown field {field!r} (fields: {fields})")
                            .format(field=unknown[0], fields=", ".join(fields)))
        if "derivative" not in spec:
            raise src.error("states", key, _('give its derivative d{state}/dt, e.g. '
                                             '{{ derivative = "-a*{state}", unit = "..." }}')
                            .format(state=key))
    return list(value.items())


def first_order_model(src, data, params, name, description, state_entries, names, declare,
                       u_syms, u_units, u_default, inputs, pvalues):
    """The model of a file with ``[states]``, built by `from_equations`."""
    snames = [k for k, _spec in state_entries]
    outputs = entries(src, data, "outputs", ("expression", "unit", "description"), "expression")
    for key, _spec in outputs:
        declare("outputs", key, sp.Symbol(key, real=True), "output")
    scope = {k: v for k, v in names.items() if k not in dict(outputs)}
    if "t" not in scope:
        scope["t"] = sp.Symbol("t", real=True)
    none = _("(none)")
    allow = _("states: {states}; inputs: {inputs}; parameters: {parameters}; time: t").format(
        states=", ".join(snames), inputs=", ".join(k for k, _s in inputs) or none,
        parameters=", ".join(p.name for p in pvalues.values()) or none)

    def expr(table, key, value):
        try:
            return parse_expression(value, scope, allow)
        except ValueError as exc:
            raise src.error(table, key, str(exc)) from None

    units, texts, derivatives = [], [], {}
    for key, spec in state_entries:
        units.append(string(src, "states", key, spec.get("unit", ""), "unit"))
        texts.append(string(src, "states", key, spec.get("description", ""), "description"))
        derivatives[names[key]] = expr("states", key, spec["derivative"])
    out = {}
    for key, spec in outputs:
        if "expression" not in spec:
            raise src.error("outputs", key, _('give its expression, e.g. {{ expression = "q/C", '
                                              'unit = "V" }}').format())
        unit = string(src, "outputs", key, spec.get("unit", ""), "unit")
        text = string(src, "outputs", key, spec.get("description", ""), "description")
        out[key] = (expr("outputs", key, spec["expression"]), unit, text)
    x0 = data.get("x0")
    if x0 is not None:
        if not isinstance(x0, list) or len(x0) != len(snames):
            raise src.error(None, "x0", ngettext("expected {n} number ({states})",
                                                 "expected {n} numbers ({states})", len(snames))
                            .format(n=len(snames), states=", ".join(snames)))
        x0 = [number(src, None, "x0", v, "x0") for v in x0]
    input_texts = [string(src, "inputs", k, spec.get("description", ""), "description")
                   for k, spec in inputs]
    draw_scope = {k: names[k] for k in snames}
    draw_scope.update({p.name: sym for sym, p in pvalues.items()})
    draw = read_draw(src, data, draw_scope, _("states: {states}; parameters: {parameters}").format(
        states=", ".join(snames), parameters=", ".join(p.name for p in pvalues.values()) or none))
    try:
        model = from_equations(
            derivatives, params=pvalues, inputs=u_syms, outputs=out, name=name,
            description=description, state_units=units, input_units=u_units, x0=x0,
            u0=u_default or None, state_descriptions=texts, input_descriptions=input_texts,
            draw=draw)
    except drawing.DrawError as exc:
        raise draw_error(src, exc) from None
    except ValueError as exc:
        raise src.error("states", None, str(exc)) from None
    return with_overrides(src, model, params)
