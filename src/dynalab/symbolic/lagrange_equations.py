"""The steps of `dynalab.symbolic.from_lagrangian`: its arguments checked, the equations
derived, and the plain-symbol `codegen.Spec` made of them.

Every check runs in the order a user's mistakes are reported (names first, then the
expressions, then the symbols found in them); each raises one line naming the argument.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from typing import Any, Mapping

import sympy as sp
from sympy.physics.mechanics import LagrangesMethod, dynamicsymbols

from ..i18n import _, ngettext
from . import arguments, codegen

__all__ = ["Symbols", "coordinates", "input_symbols", "check_model_name", "parameters_by_name",
           "check_names", "plain_symbols", "generalized_forces", "symbols_by_name",
           "check_inputs_reach_forces", "parameter_symbols", "equations_of_motion", "spec"]

_T = dynamicsymbols._t


@dataclass
class Symbols:
    """A Lagrangian model's symbols: as given (dynamic) and plain, for the generated code.

    Attributes
    ----------
    q, inputs : tuple
        The coordinates (dynamicsymbols) and inputs as given.
    qnames, dqnames, unames : list of str
        Names of the coordinates, velocities (``d<name>``) and inputs.
    qp, dqp, up : tuple of sympy.Symbol
        Their plain, real symbols; ``tp`` is time.
    to_plain : dict
        Dynamic symbol (and derivative, and time) -> plain symbol; the parameters are
        added by `parameter_symbols`.
    """

    q: tuple
    inputs: tuple
    qnames: list
    dqnames: list
    unames: list
    qp: tuple = ()
    dqp: tuple = ()
    up: tuple = ()
    tp: Any = None
    to_plain: dict | None = None


def coordinates(q) -> tuple:
    """The generalized coordinates: one or more dynamicsymbols of time."""
    if isinstance(q, sp.Basic):
        q = [q]
    q = tuple(q)
    if not q:
        raise ValueError(_("q: give at least one generalized coordinate"))
    if len(q) > arguments.MAX_NAMES:
        raise ValueError(_("q: {n} coordinates, at most {limit}")
                         .format(n=len(q), limit=arguments.MAX_NAMES))
    for qi in q:
        if not isinstance(qi, sp.core.function.AppliedUndef) or qi.args != (_T,):
            raise ValueError(_("coordinate {q!r} must be a dynamicsymbol, e.g. "
                               "dynamicsymbols('q1')").format(q=qi))
    return q


def input_symbols(inputs) -> tuple:
    """The input symbols (one or a sequence), at most `arguments.MAX_NAMES`."""
    inputs = tuple([inputs] if isinstance(inputs, sp.Basic) else inputs)
    if len(inputs) > arguments.MAX_NAMES:
        raise ValueError(_("inputs: {n} inputs, at most {limit}")
                         .format(n=len(inputs), limit=arguments.MAX_NAMES))
    return inputs


def check_model_name(name) -> None:
    """A registry-style model name: letters, digits, ``_`` or ``-``."""
    if not isinstance(name, str) or not re.fullmatch(r"[A-Za-z][A-Za-z0-9_\-]*", name):
        raise ValueError(_("model name must be letters, digits, '_' or '-', got {got!r}")
                         .format(got=name))


def parameters_by_name(params) -> tuple[dict, dict]:
    """``(symbols, values)``: each parameter's key (a symbol or its name) and value, by name."""
    if not isinstance(params, Mapping):
        raise TypeError(_("params must be a mapping of parameter symbols to values"))
    if len(params) > arguments.MAX_NAMES:
        raise ValueError(_("params: {n} parameters, at most {limit}")
                         .format(n=len(params), limit=arguments.MAX_NAMES))
    psyms: dict[str, Any] = {}
    pvalues: dict[str, Any] = {}
    for key, value in params.items():
        pname = key if isinstance(key, str) else arguments.name_of(key)
        if pname in pvalues:
            raise ValueError(_("parameter {name!r} is given twice").format(name=pname))
        psyms[pname] = key
        pvalues[pname] = value
    return psyms, pvalues


def check_names(syms: Symbols, pnames: list, model_class: type) -> None:
    """Every name valid and not reserved (`arguments.check_name`), and none used twice."""
    names = syms.qnames + syms.dqnames + syms.unames + pnames
    for what, group in (("coordinate", syms.qnames), ("velocity", syms.dqnames),
                        ("input", syms.unames), ("parameter", pnames)):
        for s in group:
            arguments.check_name(s, what, model_class)
    seen: set = set()
    dup = sorted({s for s in names if s in seen or seen.add(s)})  # linear: a set, no count()
    if dup:
        raise ValueError(_("names used twice (coordinates, velocities d<name>, inputs, "
                           "parameters): {names}").format(names=", ".join(dup)))


def plain_symbols(syms: Symbols) -> None:
    """Fill in the plain symbols of `syms` and the map to them (`Symbols.to_plain`)."""
    syms.qp = tuple(sp.Symbol(s, real=True) for s in syms.qnames)
    syms.dqp = tuple(sp.Symbol(s, real=True) for s in syms.dqnames)
    syms.up = tuple(sp.Symbol(s, real=True) for s in syms.unames)
    syms.tp = sp.Symbol("t", real=True)
    to_plain: dict = {}
    for qi, a, b in zip(syms.q, syms.qp, syms.dqp):
        to_plain[qi.diff(_T)] = b
        to_plain[qi] = a
    for ui, a in zip(syms.inputs, syms.up):
        to_plain[ui] = a
    to_plain[_T] = syms.tp
    syms.to_plain = to_plain


def generalized_forces(forces, q: tuple, qnames: list) -> list:
    """One force per coordinate, from None (zero), a mapping or a sequence."""
    n = len(q)
    if forces is None:
        return [sp.S.Zero] * n
    if isinstance(forces, Mapping):
        unknown = [k for k in forces if k not in q and k not in qnames]
        if unknown:
            raise ValueError(_("forces: {key!r} is not a coordinate ({coordinates})")
                             .format(key=unknown[0], coordinates=", ".join(qnames)))
        return [arguments.expression(forces.get(qi, forces.get(s, 0)), f"forces[{s!r}]")
                for qi, s in zip(q, qnames)]
    if isinstance(forces, (str, sp.Expr)):
        forces = [forces]
    forces = [arguments.expression(f, f"forces[{k}]") for k, f in enumerate(
        forces if isinstance(forces, (list, tuple)) else list(forces))]
    if len(forces) != n:
        # English keeps "forces" for n = 1 (the message tests match it); Spanish agrees.
        raise ValueError(ngettext("forces: expected {n} generalized forces ({coordinates}), "
                                  "got {got}",
                                  "forces: expected {n} generalized forces ({coordinates}), "
                                  "got {got}", n)
                         .format(n=n, coordinates=", ".join(qnames), got=len(forces)))
    return forces


def _check_plain_symbol(label: str, s, syms: Symbols, pvalues: dict) -> bool:
    """True for a coordinate, velocity, input or time symbol allowed in `label`; False
    for a parameter; anything else is refused."""
    if s in syms.qp or s in syms.dqp or s in syms.up or s == syms.tp:
        if s in syms.up and label != "forces":
            raise ValueError(_("{label}: the input {input} may appear only in the forces")
                             .format(label=label, input=s))
        if s == syms.tp and label != "forces":
            raise ValueError(_("{label}: must not depend on time explicitly (use an input or "
                               "a time-dependent force)").format(label=label))
        return True
    if s.name in syms.qnames or s.name in syms.dqnames:
        raise ValueError(_("{label}: {name!r} is a plain symbol; use the dynamicsymbol of the "
                           "coordinate (and its .diff(t)) instead").format(label=label,
                                                                            name=s.name))
    if s.name not in pvalues:
        raise ValueError(_("{label}: symbol {name!r} is neither a coordinate, a velocity, an "
                           "input nor a parameter (give its value in params)")
                         .format(label=label, name=s.name))
    return False


def symbols_by_name(L, dissipation, forces: list, syms: Symbols, pvalues: dict) -> dict:
    """The parameter symbols found in the expressions, by name; every other symbol,
    derivative and function is checked to be a coordinate, velocity, input or time where
    it is allowed."""
    to_plain = syms.to_plain
    by_name: dict[str, sp.Symbol] = {}
    for label, exprs in (("L", [L]), ("dissipation", [dissipation]), ("forces", forces)):
        for e in exprs:
            for d in e.atoms(sp.Derivative):
                if d not in to_plain:
                    raise ValueError(_("{label}: {derivative} is not a first derivative of a "
                                       "coordinate ({coordinates})")
                                     .format(label=label, derivative=d,
                                             coordinates=", ".join(syms.qnames)))
            for fn in e.atoms(sp.core.function.AppliedUndef):
                if fn not in to_plain:
                    raise ValueError(_("{label}: {function} is neither a coordinate nor an "
                                       "input").format(label=label, function=fn))
                if fn in syms.inputs and label != "forces":
                    raise ValueError(_("{label}: the input {input} may appear only in the "
                                       "forces").format(label=label, input=fn))
            for s in e.xreplace(to_plain).free_symbols:
                if _check_plain_symbol(label, s, syms, pvalues):
                    continue
                other = by_name.setdefault(s.name, s)
                if other != s:
                    raise ValueError(_("two different symbols are named {name!r} "
                                       "(different assumptions?)").format(name=s.name))
    return by_name


def check_inputs_reach_forces(syms: Symbols, forces: list) -> None:
    """An input in no force would be accepted and silently do nothing (a torque that never
    moves the pendulum); model files come through here too."""
    for ui, uname in zip(syms.inputs, syms.unames):
        if not any(f.has(ui) for f in forces):
            raise ValueError(_("input {input} reaches no equation: give forces=[...] with "
                               "{input} in the generalized force of a coordinate (in a model "
                               "file: a [forces] entry that uses {input})").format(input=uname))


def parameter_symbols(psyms: dict, pvalues: dict, by_name: dict, syms: Symbols):
    """The parameters: ``(pplain, parameters, psym_tuple, gen_p)``.

    ``pplain`` maps each name to its symbol in the expressions (or a new one),
    ``parameters`` are the `Parameter` records (domains from the symbols' assumptions),
    ``psym_tuple`` the symbols in order, ``gen_p`` the plain, assumption-free symbols of the
    same names the generated code uses (added to ``syms.to_plain``).
    """
    pplain = {}
    for pname in pvalues:
        sym = by_name.get(pname)
        key = psyms[pname]
        if sym is None:
            sym = key if isinstance(key, sp.Symbol) else sp.Symbol(pname)
        pplain[pname] = sym
    parameters = tuple(arguments.parameter(pname, pvalues[pname], arguments.domain(pplain[pname]))
                       for pname in pvalues)
    psym_tuple = tuple(pplain[p] for p in pvalues)
    gen_p = tuple(sp.Symbol(p) for p in pvalues)
    syms.to_plain.update({s: g for s, g in zip(psym_tuple, gen_p)})
    return pplain, parameters, psym_tuple, gen_p


def equations_of_motion(L, forces: list, dissipation, syms: Symbols, gen_p: tuple):
    """``(M, F)`` of ``M ddq = F`` in the plain symbols (sympy's LagrangesMethod, plus the
    generalized forces and ``-dR/ddq``); a mass matrix depending on the velocities or a
    forcing on the accelerations is refused."""
    lm = LagrangesMethod(L, list(syms.q))
    lm.form_lagranges_equations()
    M = sp.Matrix(lm.mass_matrix)
    F = sp.Matrix(lm.forcing)
    for i, qi in enumerate(syms.q):
        F[i] = F[i] + forces[i] - dissipation.diff(qi.diff(_T))
    Mp = M.xreplace(syms.to_plain)
    Fp = F.xreplace(syms.to_plain)
    bad = Mp.free_symbols - set(syms.qp) - set(gen_p)
    if bad or Mp.has(sp.Derivative):
        raise ValueError(_("L must be at most quadratic in the velocities (its mass matrix "
                           "depends on {symbols})").format(
            symbols=", ".join(sorted(str(s) for s in bad)) or _("accelerations")))
    if Fp.has(sp.Derivative):
        raise ValueError(_("the forcing depends on accelerations; check L and the forces"))
    return Mp, Fp


def spec(Lp, Mp, Fp, Qp, Rp, syms: Symbols, gen_p: tuple, simplify: bool) -> codegen.Spec:
    """The `codegen.Spec` of the model: reduced ``M``, ``F``, energies, gravity and, when
    they have that form, friction (of the velocities), input forces (of the inputs) and
    the Christoffel Coriolis matrix (``L`` without terms linear in the velocities)."""
    qp, dqp, up = syms.qp, syms.dqp, syms.up
    n = len(qp)
    zero_v = {v: 0 for v in dqp}
    L0 = Lp.xreplace(zero_v)
    L1 = sp.expand(sum((Lp.diff(v).xreplace(zero_v) * v for v in dqp), sp.S.Zero))
    energy = sum((v * Lp.diff(v) for v in dqp), sp.S.Zero) - Lp
    red = lambda e: codegen.reduce_expression(e, gen_p, simplify)  # noqa: E731
    Mr = sp.Matrix(n, n, lambda i, j: red(Mp[max(i, j), min(i, j)]))
    Fr = sp.Matrix([red(e) for e in Fp])
    V = red(-L0)
    result = codegen.Spec(
        params=gen_p, q=qp, dq=dqp, u=up, t=syms.tp, M=Mr, F=Fr,
        energy=red(energy), potential=V,
        gravity=sp.Matrix([red(V.diff(a)) for a in qp]),
    )
    fric = [Rp.diff(v) for v in dqp]
    if all(e.free_symbols <= set(dqp) | set(gen_p) for e in fric):
        result.friction = sp.Matrix([red(e) for e in fric])
    if all(e.free_symbols <= set(up) | set(gen_p) for e in Qp):
        result.input_forces = sp.Matrix([red(e) for e in Qp])
    if red(L1) == 0:
        C = sp.zeros(n, n)
        for k in range(n):
            for j in range(n):
                C[k, j] = red(sum((Mr[k, j].diff(qp[i]) + Mr[k, i].diff(qp[j]) - Mr[i, j].diff(qp[k]))
                                  / 2 * dqp[i] for i in range(n)))
        result.coriolis = C
    return result
