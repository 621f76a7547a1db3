"""Equations of motion from a Lagrangian, as a dynalab model.

`from_lagrangian` derives the Euler-Lagrange equations with
`sympy.physics.mechanics.LagrangesMethod`, adds the generalized forces and
the Rayleigh dissipation, and returns a model like the built-in ones::

    M(q) ddq = F(q, dq, u),   F = forcing of L + Q(q, dq, u, t) - dR/ddq

The numeric functions are generated Python source (see
`dynalab.symbolic.codegen`): no symbolic inverse, no lambdify.
"""

from __future__ import annotations


import numpy as np
import sympy as sp
from sympy.physics.mechanics import dynamicsymbols

from ..i18n import _
from ..models.base import MechanicalModel, check_state, rate_unit
from . import arguments, codegen, drawing
from . import lagrange_equations as steps
from .generated_model import GeneratedModel, kernel_constants_from, rebuildable

__all__ = ["from_lagrangian", "LagrangianModel", "Derivation"]

_T = dynamicsymbols._t


class Derivation:
    """The symbolic side of a derived model (shared by all its instances).

    Attributes
    ----------
    lagrangian : sympy.Expr
        ``L`` as given, in the dynamic symbols.
    coordinates : tuple of sympy.Function
        The generalized coordinates ``q(t)``.
    inputs : tuple of sympy.Symbol or sympy.Function
        The input symbols as given.
    parameters : tuple of sympy.Symbol
        The parameter symbols, in parameter order.
    forces : tuple of sympy.Expr
        Generalized force on each coordinate.
    dissipation : sympy.Expr
        Rayleigh dissipation function.
    mass_matrix, forcing : sympy.Matrix
        ``M(q)`` and ``F(q, dq, u)`` of ``M ddq = F``, in the dynamic symbols.
    """

    def __init__(self, lagrangian, coordinates, inputs, parameters, forces, dissipation,
                 mass_matrix, forcing):
        self.lagrangian = lagrangian
        self.coordinates = coordinates
        self.inputs = inputs
        self.parameters = parameters
        self.forces = forces
        self.dissipation = dissipation
        self.mass_matrix = mass_matrix
        self.forcing = forcing

    def equations(self) -> list:
        """``[Eq(sum_j M_ij q_j'', F_i), ...]``, one per coordinate."""
        qdd = [q.diff(_T, 2) for q in self.coordinates]
        n = len(qdd)
        out = []
        for i in range(n):
            lhs = sp.Add(*[self.mass_matrix[i, j] * qdd[j] for j in range(n)
                           if self.mass_matrix[i, j] != 0])
            out.append(sp.Eq(lhs, self.forcing[i], evaluate=False))
        return out

    def matrix_equation(self):
        """``Eq(M(q) * q'', F)`` as one matrix equation (unevaluated)."""
        qdd = sp.Matrix([q.diff(_T, 2) for q in self.coordinates])
        return sp.Eq(sp.MatMul(self.mass_matrix, qdd, evaluate=False), self.forcing, evaluate=False)

    def latex(self) -> str:
        """The equations as a LaTeX ``aligned`` block, dots for time derivatives."""
        from sympy.physics.vector import vlatex

        rows = [f"{vlatex(eq.lhs)} &= {vlatex(eq.rhs)}" for eq in self.equations()]
        return "\\begin{aligned}\n" + " \\\\\n".join(rows) + "\n\\end{aligned}"


class _EquationsText(str):
    """The ``equations`` text of a derived model, also callable.

    ``model.equations`` is the plain text ``dynalab show`` prints (as for
    every model); ``model.equations()`` returns the sympy equations
    ``M(q) q'' = F(q, q', u)``, one `sympy.Eq` per coordinate.
    """

    derivation: Derivation

    def __call__(self) -> list:
        return self.derivation.equations()


class LagrangianModel(GeneratedModel, MechanicalModel):
    """Base class of the models made by `from_lagrangian` (one subclass per model).

    Attributes
    ----------
    source : str
        The generated Python source of the numeric functions (the same text
        for the same symbolic model). Each instance calls it once with its
        parameter values; ``rhs`` and ``mass_matrix`` are then the generated
        functions themselves, and `scalar_rhs` gives the list form used by
        the fast solver path of `dynalab.simulate`.
    derivation : Derivation
        The symbolic equations.
    equations : str, callable
        Plain text for ``dynalab show``; call it, ``model.equations()``, for
        the sympy equations ``M(q) q'' = F(q, q', u)``.
    """

    _abstract = True
    source: str = ""
    derivation: Derivation
    _direct = ("rhs", "mass_matrix")

    def rhs(self, t, x, u):  # replaced per instance by the generated function
        """State derivative ``[dq, ddq]`` with ``M(q) ddq = F(q, dq, u)``; see `Model.rhs`."""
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

    def mass_matrix(self, q):  # replaced per instance by the generated function
        """Mass matrix ``M(q)``, the Hessian of ``L`` in the velocities."""
        return self._gen_mass_matrix(q)

    def energy(self, x):
        """Energy function ``h = dq . dL/ddq - L`` (``T + V`` for ``L = T - V``); see `Model.energy`."""
        x = np.asarray(x, dtype=float)
        if x.ndim == 2:
            if x.shape[1] != self.n_states:
                check_state(self, np.zeros(x.shape[1]))
            fn = self._gen_energy
            return np.array([fn(row) for row in x.tolist()])
        check_state(self, x)
        return self._gen_energy(x)

    def potential_energy(self, q):
        """Potential energy ``V(q) = -L(q, dq=0)``."""
        return self._gen_potential_energy(q)

    def gravity(self, q):
        """Potential forces ``dV/dq``."""
        return self._gen_gravity(q)

    def coriolis(self, q, dq):
        """Coriolis matrix from the Christoffel symbols of ``M`` (``L`` quadratic in ``dq``)."""
        fn = self.__dict__.get("_gen_coriolis")
        if fn is None:
            raise NotImplementedError(_("{model}: L has terms linear in the velocities; no "
                                        "Coriolis matrix of the form M ddq + C dq + g.")
                                      .format(model=type(self).__name__))
        return fn(q, dq)

    def friction(self, dq):
        """Generalized friction forces ``dR/ddq`` (when they depend on the velocities only)."""
        fn = self.__dict__.get("_gen_friction")
        if fn is None:
            raise NotImplementedError(_("{model}: the dissipation depends on q.")
                                      .format(model=type(self).__name__))
        return fn(dq)

    def input_forces(self, u):
        """Generalized forces of the inputs (when the forces depend on the inputs only)."""
        fn = self.__dict__.get("_gen_input_forces")
        if fn is None:
            raise NotImplementedError(_("{model}: the generalized forces depend on the state "
                                        "or on time.").format(model=type(self).__name__))
        return fn(u)

    def latex(self) -> str:
        """The equations of motion as LaTeX (``aligned`` block, dot notation)."""
        return self.derivation.latex()


# -- argument checks ------------------------------------------------------------------------


# -- main entry point ------------------------------------------------------------------------


@rebuildable
def from_lagrangian(L, q, *, params, inputs=(), forces=None, dissipation=0, name="lagrangian",
                    description=None, coordinate_units=None, input_units=None, x0=None, u0=None,
                    simplify=True, draw=None) -> LagrangianModel:
    """Derive the equations of motion of a Lagrangian and return a dynalab model.

    Parameters
    ----------
    L : sympy.Expr
        The Lagrangian ``T - V`` in the coordinates `q` (dynamic symbols),
        their first time derivatives and the parameter symbols. ``L`` must be
        at most quadratic in the velocities and must not depend on time
        explicitly.
    q : sequence of sympy.Function
        Generalized coordinates, made with
        `sympy.physics.mechanics.dynamicsymbols`; their names name the states
        (``q1`` gives the states ``q1`` and ``dq1``).
    params : mapping
        Each parameter symbol (or its name) to its value: a number,
        ``(value, unit)``, ``(value, unit, description)`` or a
        `dynalab.models.Parameter`. A symbol declared ``positive=True``
        (``nonnegative=True``) gets that domain, so a bad override is refused.
    inputs : sequence of sympy.Symbol, optional
        Input symbols (plain or dynamic symbols), in input order; they name
        the inputs.
    forces : sequence or mapping, optional
        Generalized (non-conservative) force on each coordinate, in the
        inputs, states, parameters and time ``dynamicsymbols._t``: a
        sequence in coordinate order, or a mapping from coordinate to force.
        Default zero.
    dissipation : sympy.Expr, optional
        Rayleigh dissipation function ``R(q, dq)``, e.g. ``c*q1.diff(t)**2/2``;
        its friction forces are ``-dR/ddq``.
    name : str, optional
        Registry-style name of the model (file names of ``dynalab run``).
    description : str, optional
        One line for ``dynalab list``/``show`` and plot titles.
    coordinate_units, input_units : sequence of str, optional
        Units of the coordinates and inputs (default empty).
    x0, u0 : sequence of float, optional
        Default initial state (``2 n`` values) and constant input.
    simplify : bool, optional
        Bring the expressions into a fast form before generating code
        (default True; see `dynalab.symbolic.codegen.reduce_expression`).
    draw : mapping, optional
        What the model looks like, for animations: ``{"points": {name: [x, y]
        or [x, y, z]}, "links": [[a, b, ...]], "joints": [...], "trace": name,
        "view": "2d" or (elevation, azimuth)}``, each coordinate (m) a sympy
        expression of the coordinates, velocities and parameters, or the same
        as text (checked as a model file's); see `dynalab.symbolic.drawing`.
        The model then has ``geometry(x)``.

    Returns
    -------
    LagrangianModel
        An instance of a new model class; ``model.with_params(...)`` and
        keyword overrides ``type(model)(m=2.0)`` work as for the built-in
        models. ``model.equations()`` gives the sympy equations,
        ``model.latex()`` their LaTeX, ``model.source`` the generated code.

    Raises
    ------
    ValueError
        A symbol that is neither a coordinate, a velocity, an input nor a
        parameter; a Lagrangian not quadratic in the velocities; a bad name
        or value.

    Examples
    --------
    >>> import sympy as sp
    >>> from sympy.physics.mechanics import dynamicsymbols
    >>> th = dynamicsymbols("th")
    >>> m, l, g, b, tau = sp.symbols("m l g b tau")
    >>> t = dynamicsymbols._t
    >>> L = m * l**2 * th.diff(t)**2 / 2 + m * g * l * sp.cos(th)
    >>> model = from_lagrangian(L, [th], params={m: 1.0, l: 1.0, g: 9.81, b: 0.1},
    ...                         inputs=[tau], forces=[tau], dissipation=b * th.diff(t)**2 / 2)
    >>> model.state_names, model.input_names
    (('th', 'dth'), ('tau',))
    >>> model.equations()
    [Eq(l**2*m*Derivative(th(t), (t, 2)), -b*Derivative(th(t), t) - g*l*m*sin(th(t)) + tau)]
    """
    q = steps.coordinates(q)
    qnames = [arguments.name_of(qi) for qi in q]
    inputs = steps.input_symbols(inputs)
    syms = steps.Symbols(q, inputs, qnames, ["d" + s for s in qnames],
                         [arguments.name_of(ui) for ui in inputs])
    steps.check_model_name(name)
    psyms, pvalues = steps.parameters_by_name(params)
    steps.check_names(syms, list(pvalues), LagrangianModel)
    steps.plain_symbols(syms)
    L = arguments.expression(L, "L")
    dissipation = arguments.expression(dissipation, "dissipation")
    forces = steps.generalized_forces(forces, q, qnames)
    by_name = steps.symbols_by_name(L, dissipation, forces, syms, pvalues)
    steps.check_inputs_reach_forces(syms, forces)
    pplain, parameters, psym_tuple, gen_p = steps.parameter_symbols(psyms, pvalues, by_name, syms)
    drawn = None if draw is None else _drawing(draw, q, syms.qp, syms.dqp, pplain, gen_p,
                                               syms.to_plain, name)
    Mp, Fp = steps.equations_of_motion(L, forces, dissipation, syms, gen_p)
    Lp = L.xreplace(syms.to_plain)
    Qp = [f.xreplace(syms.to_plain) for f in forces]
    Rp = dissipation.xreplace(syms.to_plain)
    spec = steps.spec(Lp, Mp, Fp, Qp, Rp, syms, gen_p, simplify)
    source, make, kernel = codegen.generate(spec, title=name)

    # symbolic side, back in the dynamic symbols
    to_dynamic = {v: k for k, v in syms.to_plain.items()}
    derivation = Derivation(L, q, inputs, psym_tuple, tuple(forces), dissipation,
                            spec.M.xreplace(to_dynamic), spec.F.xreplace(to_dynamic))
    equations = _EquationsText(_equations_text(qnames, Lp, Rp, Qp, spec.M, spec.F))
    equations.derivation = derivation
    cls = _model_class(
        name, description, syms, parameters, source, derivation, equations, make, kernel,
        arguments.units(coordinate_units, len(q), "coordinate_units"),
        arguments.units(input_units, len(syms.unames), "input_units"), x0, u0, drawn)
    return cls()


def _model_class(name, description, syms, parameters, source, derivation, equations, make,
                 kernel, cunits, iunits, x0, u0, drawn) -> type:
    """The new `LagrangianModel` subclass: names, units, parameters, the generated code."""
    qnames, unames = syms.qnames, syms.unames
    ns = {
        "__doc__": f"Model derived from a Lagrangian by dynalab.symbolic: {description or name}.",
        "__module__": __name__,
        "name": name,
        "description": description or _("model derived from a Lagrangian ({coordinates})")
        .format(coordinates=", ".join(qnames)),
        "equations": equations,
        "coordinates": tuple(qnames),
        "coordinate_units": cunits,
        "input_names": tuple(unames),
        "input_units": iunits,
        "parameters": parameters,
        "source": source,
        "derivation": derivation,
        "_make": staticmethod(make),
        "kernel": None if kernel is None else staticmethod(kernel[0]),
        "kernel_constants_of": None if kernel is None else staticmethod(
            kernel_constants_from(kernel[1], tuple(p.name for p in parameters))),
        "_x0": arguments.defaults(x0, 2 * len(qnames), "x0"),
        "_u0": arguments.defaults(u0, len(unames), "u0"),
        "_drawing": drawn,
    }
    if drawn is not None:
        ns["geometry"] = drawing.geometry
    arguments.one_line_text(ns["description"], "description")
    if not ns["description"].strip():
        raise ValueError(_("description must be one non-empty line"))
    cls = type(arguments.class_name(name), (LagrangianModel,), ns)
    cls.state_units = cunits + tuple(rate_unit(u) if u else "" for u in cunits)
    return cls


def _drawing(draw, q, qp, dqp, pplain, gen_p, to_plain, name):
    """The compiled `draw=` of a Lagrangian model (see `dynalab.symbolic.drawing`)."""
    qnames = [s.name for s in qp]
    scope = {**{s: qi for s, qi in zip(qnames, q)},
             **{"d" + s: qi.diff(_T) for s, qi in zip(qnames, q)}, **pplain}
    what = _("coordinates {coordinates}; velocities {velocities}; parameters {parameters}") \
        .format(coordinates=", ".join(qnames), velocities=", ".join(s.name for s in dqp),
                parameters=", ".join(pplain) or _("(none)"))
    spec = drawing.read_draw(draw, drawing.expression_parser(scope, what))
    allowed = {s.name: s for s in (*qp, *dqp, *gen_p)}
    spec = drawing.plain_drawing(spec, to_plain, allowed, what)
    return drawing.compile_drawing(spec, (*qp, *dqp), gen_p, name)


def _equations_text(qnames, L, R, Q, M, F) -> str:
    n = len(qnames)
    parts = [_("Derived with sympy's LagrangesMethod: M(q) ddq = F(q, dq, u), from the "
               "Lagrangian L = {L}").format(L=arguments.sstr(L))]
    if R != 0:
        parts.append(_("Rayleigh dissipation R = {R} (friction forces -dR/ddq).")
                     .format(R=arguments.sstr(R)))
    if any(f != 0 for f in Q):
        parts.append(_("Generalized forces: {forces}").format(forces="; ".join(
            f"Q_{s} = {arguments.sstr(f)}" for s, f in zip(qnames, Q))))
    entries = [f"M{i + 1}{j + 1} = {arguments.sstr(M[i, j])}" for i in range(n) for j in range(i, n) if M[i, j] != 0]
    parts.append(_("Mass matrix (symmetric, upper triangle): {entries}.")
                 .format(entries="; ".join(entries)))
    parts.append(_("Forcing: {entries}.").format(
        entries="; ".join(f"F{i + 1} = {arguments.sstr(F[i])}" for i in range(n))))
    return "\n\n".join(parts)

