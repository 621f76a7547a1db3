"""First-order systems ``dx/dt = f(t, x, u)`` from their equations, as dynalab models.

Many course systems are written directly as one derivative per state: a DC motor
with inductance, coupled tanks, an RLC circuit, a chemical reactor, an epidemic,
predator and prey. `from_equations` takes those derivatives as sympy expressions
(and optional named outputs ``y(t, x, u)``, e.g. a capacitor voltage) and returns
a model like the built-in ones: its ``rhs``, the scalar form of the fast solver
path and the kernel that `dynalab.simulate` inlines and `dynalab.sweep`
vectorises are generated Python source (`dynalab.symbolic.codegen`), as for the
models of `dynalab.symbolic.from_lagrangian`. A TOML model file with a
``[states]`` table (`dynalab.symbolic.load_model`) is built through it.

Examples
--------
>>> import sympy as sp
>>> from dynalab.symbolic import from_equations
>>> i, q, v, R, L, C = sp.symbols("i q v R L C")
>>> model = from_equations({i: (v - R*i - q/C)/L, q: i},
...                        params={R: (10.0, "ohm"), L: (0.5, "H"), C: (0.01, "F")},
...                        inputs=[v], outputs={"vC": (q/C, "V")}, name="rlc")
>>> model.state_names, model.output_names
(('i', 'q'), ('vC',))
>>> model.rhs(0.0, [0.0, 0.001], [1.0]).tolist()
[1.8, 0.0]
>>> model.outputs([0.0, 0.001]).tolist()
[0.1]
"""

from __future__ import annotations

import re
from typing import Mapping

import numpy as np
import sympy as sp

from ..i18n import _
from ..models.base import Model
from . import codegen, drawing
from .arguments import (MAX_NAMES, check_name, class_name, defaults, domain, expression,
                        kind_name, one_line_text, parameter, sstr, units)
from .generated_model import GeneratedModel, kernel_constants_from, rebuildable

__all__ = ["from_equations", "FirstOrderModel", "FirstOrderSystem"]


class FirstOrderSystem:
    """The symbolic side of a first-order model (shared by all its instances).

    Attributes
    ----------
    states, inputs, parameters : tuple of sympy.Symbol
        Plain symbols named as the model's states, inputs and parameters.
    time : sympy.Symbol
        The symbol ``t``.
    derivatives : tuple of sympy.Expr
        ``dx/dt`` as given, one per state.
    outputs : tuple of sympy.Expr
        The output expressions as given, one per output.
    """

    def __init__(self, states, inputs, parameters, time, derivatives, outputs):
        self.states = states
        self.inputs = inputs
        self.parameters = parameters
        self.time = time
        self.derivatives = derivatives
        self.outputs = outputs

    def equations(self) -> list:
        """``[Eq(Derivative(x_k(t), t), f_k), ...]``, one per state, in dynamic symbols."""
        t = self.time
        funcs = {s: sp.Function(s.name)(t) for s in self.states}
        return [sp.Eq(sp.Derivative(funcs[s], t), f.xreplace(funcs), evaluate=False)
                for s, f in zip(self.states, self.derivatives)]

    def latex(self) -> str:
        """The equations as a LaTeX ``aligned`` block, ``\\dot x`` for the derivatives."""
        rows = [f"\\dot{{{sp.latex(s)}}} &= {sp.latex(f)}"
                for s, f in zip(self.states, self.derivatives)]
        return "\\begin{aligned}\n" + " \\\\\n".join(rows) + "\n\\end{aligned}"


class FirstOrderModel(GeneratedModel, Model):
    """Base class of the models made by `from_equations` (one subclass per model).

    Attributes
    ----------
    source : str
        The generated Python source of the numeric functions.
    system : FirstOrderSystem
        The symbolic equations (``model.system.derivatives``).
    output_names, output_units, output_descriptions : tuple of str
        The named outputs (see `outputs`), empty when the model has none.
    state_descriptions, input_descriptions : tuple of str
        One line per state and input ("" when none was given).
    """

    _abstract = True
    source: str = ""
    system: FirstOrderSystem
    output_names: tuple = ()
    output_units: tuple = ()
    output_descriptions: tuple = ()
    state_descriptions: tuple = ()
    input_descriptions: tuple = ()

    @property
    def n_outputs(self) -> int:
        """Number of named outputs."""
        return len(self.output_names)

    def rhs(self, t, x, u):  # replaced per instance by the generated function
        """State derivative ``dx/dt = f(t, x, u)``; see `Model.rhs`."""
        return self._gen_rhs(t, x, u)

    def scalar_rhs(self, u):
        """``rhs`` in scalar form for the fast solver path: ``f(t, x) -> list`` of floats.

        Parameters
        ----------
        u : Input
            From `dynalab.signals.as_input` (constant or a function).
        """
        make = self._gen_scalar_rhs
        if not self.n_inputs:
            return make(None, ())
        if u.kind == "constant":
            return make(None, [float(v) for v in u(0.0, None)])
        return make(u, None)

    def outputs(self, x, u=None, t=None) -> np.ndarray:
        """The named outputs ``y(t, x, u)`` of one state or of a whole run.

        Parameters
        ----------
        x : array_like or SimulationResult
            One state, shape ``(n_states,)``, or a trajectory, shape ``(n, n_states)``
            (``res.x``). A result of `dynalab.simulate` stands for its ``x``, ``u``
            and ``t``: ``model.outputs(res)``.
        u : array_like, optional
            The input: shape ``(n_inputs,)`` (constant) or ``(n, n_inputs)`` (``res.u``).
            Default: the model's default input.
        t : float or array_like, optional
            Time(s) in s, scalar or shape ``(n,)`` (``res.t``); default 0. Needed only
            when an output uses ``t``.

        Returns
        -------
        ndarray
            Shape ``(n_outputs,)`` for one state, ``(n, n_outputs)`` for a trajectory;
            the columns follow `output_names` (units in `output_units`).

        Raises
        ------
        ValueError
            `x`, `u` or `t` of the wrong shape.
        """
        if hasattr(x, "x") and hasattr(x, "t") and not isinstance(x, np.ndarray):
            x, u, t = x.x, (x.u if u is None else u), (x.t if t is None else t)
        X = np.asarray(x, dtype=float)
        single = X.ndim == 1
        X = X.reshape(1, -1) if single else X
        name = type(self).__name__
        if X.ndim != 2 or X.shape[1] != self.n_states:
            raise ValueError(_("{model}.outputs: x must have shape ({n},) or (n, {n}) "
                               "({states}), got {shape}")
                             .format(model=name, n=self.n_states,
                                     states=", ".join(self.state_names), shape=np.shape(x)))
        n = X.shape[0]
        U = np.asarray(self.default_u if u is None else u, dtype=float)
        U = np.broadcast_to(U.reshape(1, -1), (n, U.size)) if U.ndim <= 1 else U
        if U.shape != (n, self.n_inputs) and not (self.n_inputs == 0 and U.size == 0):
            raise ValueError(_("{model}.outputs: u must have shape ({m},) or ({n}, {m}), "
                               "got {shape}").format(model=name, m=self.n_inputs, n=n,
                                                     shape=np.shape(u)))
        T = np.broadcast_to(np.asarray(0.0 if t is None else t, dtype=float), (n,)) \
            if np.ndim(0.0 if t is None else t) == 0 else np.asarray(t, dtype=float)
        if T.shape != (n,):
            raise ValueError(_("{model}.outputs: t must be a number or have shape ({n},), "
                               "got {shape}").format(model=name, n=n, shape=np.shape(t)))
        fn = self._gen_outputs
        rows = [fn(ti, xi, ui) for ti, xi, ui in zip(T.tolist(), X.tolist(),
                                                      U.reshape(n, -1).tolist())]
        out = np.array(rows, dtype=float).reshape(n, self.n_outputs)
        return out[0] if single else out

    def latex(self) -> str:
        """The equations ``\\dot x = f(t, x, u)`` as LaTeX (``aligned`` block)."""
        return self.system.latex()


# -- the constructor ---------------------------------------------------------------------


def _symbol_name(key, what: str) -> str:
    if isinstance(key, str):
        return key
    if isinstance(key, sp.Symbol):
        return key.name
    if isinstance(key, sp.core.function.AppliedUndef):
        raise TypeError(_("{what} {key}: use a plain symbol, sympy.Symbol({name!r}), not a "
                          "dynamicsymbol (time is the symbol t)")
                        .format(what=kind_name(what), key=key, name=key.func.__name__))
    raise TypeError(_("{what}: expected a sympy symbol or a name, got {got!r}")
                    .format(what=kind_name(what), got=key))


def _to_plain(expr, by_name: dict, what: str):
    """`expr` in the plain symbols of `by_name`; anything unknown is refused by name."""
    for d in expr.atoms(sp.Derivative):
        raise ValueError(_("{what}: {derivative} is a derivative; give dx/dt as the state's "
                           "own expression (states, inputs, parameters and t only)")
                         .format(what=what, derivative=d))
    for fn in expr.atoms(sp.core.function.AppliedUndef):
        raise ValueError(_("{what}: {function} is an undefined function; use plain symbols")
                         .format(what=what, function=fn))
    mapping = {}
    for s in expr.free_symbols:
        target = by_name.get(s.name)
        if target is None:
            raise ValueError(_("{what}: symbol {name!r} is neither a state, an input, a "
                               "parameter nor the time t (give its value in params)")
                             .format(what=what, name=s.name))
        mapping[s] = target
    return expr.xreplace(mapping)


def _output_spec(value, name: str):
    """``(expression, unit, description)`` of one output given as expr or a tuple."""
    if isinstance(value, (tuple, list)):
        if not 1 <= len(value) <= 3:
            raise ValueError(_("outputs[{name!r}]: expected expr, (expr, unit) or "
                               "(expr, unit, description), got {n} items")
                             .format(name=name, n=len(value)))
        expr, *rest = value
        unit = one_line_text(rest[0], _("outputs[{name!r}]: unit").format(name=name)) \
            if rest else ""
        text = one_line_text(rest[1], _("outputs[{name!r}]: description").format(name=name)) \
            if len(rest) > 1 else ""
        return expr, unit, text
    return value, "", ""


@rebuildable
def from_equations(derivatives, *, params=None, inputs=(), outputs=None, name="equations",
                   description=None, state_units=None, input_units=None, x0=None, u0=None,
                   state_descriptions=None, input_descriptions=None,
                   simplify=True, draw=None) -> FirstOrderModel:
    """A dynalab model of the first-order system ``dx/dt = f(t, x, u)``.

    Parameters
    ----------
    derivatives : mapping
        Each state (a sympy symbol or its name) to its derivative ``dx/dt``, a sympy
        expression in the states, inputs, parameters and the time symbol ``t``; the
        order of the mapping is the state order. Symbols are matched by name.
    params : mapping, optional
        Each parameter symbol (or name) to its value: a number, ``(value, unit)``,
        ``(value, unit, description)`` or a `dynalab.models.Parameter`. A symbol
        declared ``positive=True`` (``nonnegative=True``) gets that domain.
    inputs : sequence of sympy.Symbol or str, optional
        The inputs, in input order.
    outputs : mapping, optional
        Output name to its expression (states, inputs, parameters, ``t``), or to
        ``(expression, unit)`` or ``(expression, unit, description)``; computed after
        a run by `FirstOrderModel.outputs`.
    name : str, optional
        Registry-style name (letters, digits, ``_``, ``-``).
    description : str, optional
        One line for ``dynalab list``/``show`` and plot titles.
    state_units, input_units : sequence of str, optional
        Units of the states and inputs (default empty).
    x0, u0 : sequence of float, optional
        Default initial state and constant input.
    state_descriptions, input_descriptions : sequence of str, optional
        One line per state / input for ``dynalab show``.
    simplify : bool, optional
        Bring the expressions into a fast form before generating code (default True;
        see `dynalab.symbolic.codegen.reduce_expression`).
    draw : mapping, optional
        What the system looks like, for animations: ``{"points": {name: [x, y] or
        [x, y, z]}, "links": [[a, b, ...]], "joints": [...], "trace": name, "view": "2d"
        or (elevation, azimuth)}``, each coordinate a sympy expression of the states and
        parameters, or the same as text (checked as a model file's); see
        `dynalab.symbolic.drawing`. The model then has ``geometry(x)``.

    Returns
    -------
    FirstOrderModel
        An instance of a new model class (``with_params``, keyword overrides
        ``type(model)(R=5.0)`` as for the built-in models). When no derivative uses
        ``t`` it has a kernel: `dynalab.simulate` inlines it, `dynalab.sweep`
        vectorises it.

    Raises
    ------
    ValueError
        A symbol that is no state, input, parameter or ``t``; a name used twice or
        reserved; a bad value.
    TypeError
        A derivative given as text (a model written as text is a TOML model file:
        `dynalab.symbolic.load_model`), or a key that is no symbol.
    """
    params, inputs, outputs = _checked_arguments(derivatives, params, inputs, outputs, name)
    xnames, unames, pnames, onames = _checked_names(derivatives, inputs, params, outputs)

    # plain symbols for the generated code; the parameters assumption-free, as codegen wants
    xs = tuple(sp.Symbol(s, real=True) for s in xnames)
    us = tuple(sp.Symbol(s, real=True) for s in unames)
    ps = tuple(sp.Symbol(s) for s in pnames)
    t = sp.Symbol("t", real=True)
    by_name = {s.name: s for s in xs + us + ps}
    by_name["t"] = t
    f = tuple(_to_plain(expression(v, f"derivatives[{k!r}]"), by_name, f"d{k}/dt")
              for k, v in zip(xnames, derivatives.values()))
    out_specs = [_output_spec(v, k) for k, v in zip(onames, outputs.values())]
    y = tuple(_to_plain(expression(e, f"outputs[{k!r}]"), by_name,
                        _("output {name}").format(name=k))
              for k, (e, _u, _d) in zip(onames, out_specs))
    parameters = tuple(parameter(pn, value, domain(key) if isinstance(key, sp.Basic) else "real")
                       for pn, key, value in zip(pnames, params, params.values()))
    drawn = None if draw is None else _drawing(draw, xs, ps, name)

    red = lambda e: codegen.reduce_expression(e, ps, simplify)  # noqa: E731
    spec = codegen.FirstOrderSpec(params=ps, x=xs, u=us, t=t, f=tuple(red(e) for e in f),
                                  outputs=tuple(red(e) for e in y))
    source, make, kernel = codegen.generate_first_order(spec, title=name)

    system = FirstOrderSystem(xs, us, ps, t, f, y)
    cls = _model_class(name, description, xnames, unames, onames, out_specs, f, y, parameters,
                       source, system, make, kernel, drawn, x0, u0,
                       units(state_units, len(xnames), "state_units"),
                       units(input_units, len(unames), "input_units"),
                       units(state_descriptions, len(xnames), "state_descriptions"),
                       units(input_descriptions, len(unames), "input_descriptions"))
    return cls()


def _model_class(name, description, xnames, unames, onames, out_specs, f, y, parameters,
                 source, system, make, kernel, drawn, x0, u0, sunits, iunits, sdesc,
                 idesc) -> type:
    """The new `FirstOrderModel` subclass: names, units, parameters, the generated code."""
    description = description or _("first-order system ({states})").format(
        states=", ".join(xnames))
    one_line_text(description, "description")
    if not description.strip():
        raise ValueError(_("description must be one non-empty line"))
    ns = {
        "__doc__": f"First-order model made by dynalab.symbolic: {description}.",
        "__module__": __name__,
        "name": name,
        "description": description,
        "equations": _equations_text(xnames, sunits, sdesc, f, onames, out_specs, y),
        "state_names": tuple(xnames),
        "state_units": sunits,
        "state_descriptions": sdesc,
        "input_names": tuple(unames),
        "input_units": iunits,
        "input_descriptions": idesc,
        "output_names": tuple(onames),
        "output_units": tuple(u for _e, u, _d in out_specs),
        "output_descriptions": tuple(d for _e, _u, d in out_specs),
        "parameters": parameters,
        "source": source,
        "system": system,
        "_make": staticmethod(make),
        "kernel": None if kernel is None else staticmethod(kernel[0]),
        "kernel_constants_of": None if kernel is None else staticmethod(
            kernel_constants_from(kernel[1], tuple(p.name for p in parameters))),
        "_x0": defaults(x0, len(xnames), "x0"),
        "_u0": defaults(u0, len(unames), "u0"),
        "_drawing": drawn,
    }
    if drawn is not None:
        ns["geometry"] = drawing.geometry
    return type(class_name(name), (FirstOrderModel,), ns)


def _checked_arguments(derivatives, params, inputs, outputs, name):
    """``(params, inputs, outputs)`` as a mapping, a tuple and a mapping, each within its
    size; the derivatives a non-empty mapping and the name registry-style."""
    if not isinstance(derivatives, Mapping):
        raise TypeError(_("derivatives: expected a mapping {{state: dx/dt expression}}")
                        .format())
    if not derivatives:
        raise ValueError(_("derivatives: give at least one state"))
    if len(derivatives) > MAX_NAMES:
        raise ValueError(_("derivatives: {n} states, at most {limit}")
                         .format(n=len(derivatives), limit=MAX_NAMES))
    if not isinstance(name, str) or not re.fullmatch(r"[A-Za-z][A-Za-z0-9_\-]*", name):
        raise ValueError(_("model name must be letters, digits, '_' or '-', got {got!r}")
                         .format(got=name))
    params = {} if params is None else params
    if not isinstance(params, Mapping):
        raise TypeError(_("params must be a mapping of parameter symbols to values"))
    if len(params) > MAX_NAMES:
        raise ValueError(_("params: {n} parameters, at most {limit}")
                         .format(n=len(params), limit=MAX_NAMES))
    inputs = tuple([inputs] if isinstance(inputs, (str, sp.Basic)) else inputs)
    if len(inputs) > MAX_NAMES:
        raise ValueError(_("inputs: {n} inputs, at most {limit}")
                         .format(n=len(inputs), limit=MAX_NAMES))
    outputs = {} if outputs is None else outputs
    if not isinstance(outputs, Mapping):
        raise TypeError(_("outputs: expected a mapping {{name: expression}}").format())
    return params, inputs, outputs


def _checked_names(derivatives, inputs, params, outputs):
    """The names of the states, inputs, parameters and outputs: valid, not reserved
    (`arguments.check_name`), all different."""
    xnames = [_symbol_name(k, "state") for k in derivatives]
    unames = [_symbol_name(k, "input") for k in inputs]
    pnames = [_symbol_name(k, "parameter") for k in params]
    onames = [_symbol_name(k, "output") for k in outputs]
    seen: set = set()
    for what, group in (("state", xnames), ("input", unames), ("parameter", pnames),
                        ("output", onames)):
        for s in group:
            check_name(s, what, FirstOrderModel)
            if s in seen:
                raise ValueError(_("the name {name!r} is used twice (states, inputs, "
                                   "parameters and outputs need different names)")
                                 .format(name=s))
            seen.add(s)
    return xnames, unames, pnames, onames


def _drawing(draw, xs, ps, name):
    """The compiled `draw=` of a first-order model (see `dynalab.symbolic.drawing`)."""
    what = _("states {states}; parameters {parameters}").format(
        states=", ".join(s.name for s in xs),
        parameters=", ".join(s.name for s in ps) or _("(none)"))
    scope = {s.name: s for s in xs + ps}
    dspec = drawing.read_draw(draw, drawing.expression_parser(scope, what))
    dspec = drawing.plain_drawing(dspec, {}, scope, what)
    return drawing.compile_drawing(dspec, xs, ps, name)


def _equations_text(xnames, units, descriptions, f, onames, out_specs, y) -> str:
    """The ``equations`` text of ``dynalab show``: one paragraph per state, then the outputs."""
    parts = [_("First-order system dx/dt = f(t, x, u), one equation per state:")]
    for s, unit, text, e in zip(xnames, units, descriptions, f):
        about = s + (f" [{unit}]" if unit else "") + (f": {text}" if text else "")
        parts.append(f"d{s}/dt = {sstr(e)}" + (f"   ({about})" if about != s else ""))
    if onames:
        items = []
        for k, (_e, unit, text), e in zip(onames, out_specs, y):
            items.append(f"{k} = {sstr(e)}" + (f" [{unit}]" if unit else "")
                         + (f" ({text})" if text else ""))
        parts.append(_("Outputs, computed after the run (model.outputs(res)): {outputs}.")
                     .format(outputs="; ".join(items)))
    return "\n\n".join(parts)
