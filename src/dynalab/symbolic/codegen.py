"""Plain Python source for the numeric functions of a derived model.

`generate` turns the symbolic mass matrix ``M(q)``, forcing ``F(q, dq, u)``
and energies of a Lagrangian model into the source text of one factory
function::

    def make(m1, m2, ...):          # the parameter values, in parameter order
        _c0 = ...                   # parameter-only subexpressions, once per model
        def rhs(t, x, u):
            q1, q2, dq1, dq2 = ...  # Python floats
            _s0 = cos(q2)           # common subexpressions (sympy.cse)
            ...
            # M ddq = F by an LDL^T factorization unrolled for this M,
            # structural zeros skipped, constant entries factored once
            return _array((dq1, dq2, _a0, _a1))
        def mass_matrix(q): ...
        ...
        return {"rhs": rhs, "mass_matrix": mass_matrix, ...}

which is compiled once (`compile` of this generated text, never of user
text) and called once per parameter set. Each expression is first brought
into the form ``sum_k c_k(params) * m_k(q, dq, u)`` (trigonometric products
expanded, ``sin^2`` reduced to ``1 - cos^2``), so that the parameter
coefficients ``c_k`` become constants computed when the model is made, and
the state-dependent parts are shared by `sympy.cse`. The text depends only
on the symbolic model, never on the parameter values, and is the same from
one run to the next.

The pieces live by concept: `dynalab.symbolic.printing` (the printer, the namespace, the
renaming of unsafe names: no text from outside reaches the source unchecked),
`dynalab.symbolic.simplify` (`reduce_expression`), `dynalab.symbolic.kernel_form` (the
kernel), `dynalab.symbolic.codegen_first_order` (``dx/dt = f(t, x, u)``). This module
generates the second-order models ``M(q) ddq = F`` (`Spec`, `generate`) and keeps the
names its users import.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Callable

import sympy as sp

from ..i18n import _
from .codegen_first_order import FirstOrderSpec, generate_first_order
from .kernel_form import KERNEL_FUNCTIONS, kernel_source
from .printing import (FUNCTION_NAMES, GENERATED_NAMES, NAMESPACE, Assignment, Constants,
                       GeneratedFunction, assignment_lines, checked_expression, code,
                       compile_factory, cse_assignments, factory_source, python_comment_text,
                       rename_unsafe, rhs_functions, tuple_code, unpack_line)
from .simplify import MAX_SIMPLIFY_OPS, reduce_expression

__all__ = ["generate", "generate_first_order", "FirstOrderSpec", "reduce_expression",
           "FUNCTION_NAMES", "MAX_UNROLLED", "Spec", "NAMESPACE", "GENERATED_NAMES",
           "KERNEL_FUNCTIONS", "MAX_SIMPLIFY_OPS", "python_comment_text"]

#: Largest number of coordinates whose solve is unrolled; above it the
#: generated code calls a Cholesky solve on an array.
MAX_UNROLLED = 8


def _ldl_solve(n: int, M: list, F: list, prelude: list[Assignment]):
    """Assignments solving ``M a = F`` by an unrolled LDL^T factorization.

    `M` holds the lower triangle entries as code strings or None for a
    structural zero, with a flag per entry telling whether it is constant.
    Constant parts of the factorization go to `prelude` (computed once).

    Returns
    -------
    lines : list of Assignment
        Each pivot checked positive (`Assignment.positive`).
    names : list of str
        The names holding the accelerations.
    """
    lines: list[Assignment] = []
    # kind of each value: None (zero), "c" (constant), "v" (varies)
    L: dict = {}
    W: dict = {}
    D: dict = {}

    def emit(name, text, kind, check=False):
        (prelude if kind == "c" else lines).append(Assignment(name, text, positive=check))

    def kind_of(*kinds):
        return "v" if "v" in kinds else "c"

    for i in range(n):
        for j in range(i):
            m_text, m_kind = M[i][j]
            terms, kinds = [], []
            for k in range(j):
                if W.get((i, k)) and L.get((j, k)):
                    terms.append(f"_W{i}_{k}*_L{j}_{k}")
                    kinds += [W[(i, k)], L[(j, k)]]
            if m_text is None and not terms:
                continue
            text = (m_text if m_text is not None else "0.0") + "".join(" - " + t for t in terms)
            kind = kind_of(*(kinds + ([m_kind] if m_text is not None else [])))
            emit(f"_W{i}_{j}", text, kind)
            W[(i, j)] = kind
            L[(i, j)] = kind_of(kind, D[j])
            emit(f"_L{i}_{j}", f"_W{i}_{j}*_iD{j}", L[(i, j)])
        m_text, m_kind = M[i][i]
        terms, kinds = [], [m_kind]
        for k in range(i):
            if W.get((i, k)):
                terms.append(f"_W{i}_{k}*_L{i}_{k}")
                kinds += [W[(i, k)], L[(i, k)]]
        kind = kind_of(*kinds)
        emit(f"_D{i}", (m_text if m_text is not None else "0.0") + "".join(" - " + t for t in terms),
             kind, check=True)
        D[i] = kind
        emit(f"_iD{i}", f"1.0/_D{i}", kind)
    # forward substitution L y = F, then z = y / D, then back substitution L^T a = z
    for i in range(n):
        terms = [f"_L{i}_{k}*_y{k}" for k in range(i) if L.get((i, k))]
        lines.append(Assignment(f"_y{i}", F[i] + "".join(" - " + t for t in terms)))
    for i in reversed(range(n)):
        terms = [f"_L{k}_{i}*_a{k}" for k in range(i + 1, n) if L.get((k, i))]
        if terms:
            lines.append(Assignment(f"_a{i}", f"_y{i}*_iD{i} - " + " - ".join(terms)))
        else:
            lines.append(Assignment(f"_a{i}", f"_y{i}*_iD{i}"))
    return lines, [f"_a{i}" for i in range(n)]


@dataclass
class Spec:
    """What `generate` needs, in plain (non-dynamic) symbols.

    Attributes
    ----------
    params : tuple of sympy.Symbol
        Parameters, in the order of the factory's arguments.
    q, dq : tuple of sympy.Symbol
        Coordinates and velocities.
    u : tuple of sympy.Symbol
        Inputs.
    t : sympy.Symbol
        Time (may appear in the forcing).
    M : sympy.Matrix
        Mass matrix (n x n, symmetric; the lower triangle is used).
    F : sympy.Matrix
        Forcing (n x 1): ``M ddq = F``.
    energy, potential : sympy.Expr
        Total energy ``h(q, dq)`` and potential energy ``V(q)``.
    gravity : sympy.Matrix
        ``dV/dq``.
    friction, input_forces : sympy.Matrix or None
        Generalized friction forces (functions of ``dq``) and input forces
        (functions of ``u``), None when they depend on other variables.
    coriolis : sympy.Matrix or None
        Christoffel-form Coriolis matrix, None when not defined.
    """

    params: tuple
    q: tuple
    dq: tuple
    u: tuple
    t: sp.Symbol
    M: sp.Matrix
    F: sp.Matrix
    energy: sp.Expr
    potential: sp.Expr
    gravity: sp.Matrix
    friction: sp.Matrix | None = None
    input_forces: sp.Matrix | None = None
    coriolis: sp.Matrix | None = None


def generate(spec: Spec, title: str = "model") -> tuple[str, Callable, tuple | None]:
    """Source text and compiled factory of the numeric functions of `spec`.

    Parameters
    ----------
    spec : Spec
        The symbolic model, already reduced (see `reduce_expression`).
    title : str, optional
        Name written in the header comment.

    Returns
    -------
    source : str
        The generated Python source (deterministic).
    make : callable
        ``make(*param_values)`` returns a dict of the functions ``rhs``,
        ``scalar_rhs`` (``scalar_rhs(u_function, u_constant)`` gives the same
        as ``f(t, x) -> list``), ``mass_matrix``, ``energy``, ``potential_energy``, ``gravity`` and,
        when defined, ``friction``, ``input_forces``, ``coriolis``.
    kernel : tuple or None
        ``(kernel, kernel_constants)``: the right-hand side in the kernel form of the
        built-in models (see `dynalab.symbolic.kernel_form`), or None when it cannot have that form
        (more than `MAX_UNROLLED` coordinates, explicit time, other functions).
    """
    spec = _safe_names(spec)
    title = python_comment_text(title)
    consts = Constants(spec.params)
    qn, dqn, un = ([s.name for s in group] for group in (spec.q, spec.dq, spec.u))
    prelude: list[Assignment] = []
    body, results = _rhs_body(spec, consts, prelude)
    if results is not None:
        returns = f"return _array({tuple_code(results)})", f"return [{', '.join(results)}]"
    else:
        returns = "return _out", "return _out.tolist()"
    functions = rhs_functions(qn + dqn, un, assignment_lines(body), *returns,
                              "State derivative [dq, ddq] (generated).")
    functions += _other_functions(spec, consts, qn, dqn, un)
    # constants are known only now (every function has been hoisted)
    source = factory_source(title, spec.params, consts, assignment_lines(prelude), functions)
    kernel_texts = None
    if results is not None and not _depends_on_time(spec):
        kernel_texts = kernel_source(spec.params, qn + dqn, un, body, consts, prelude, results)
    return compile_factory(source, title, kernel_texts)


def _rhs_body(spec: Spec, consts: Constants, prelude: list[Assignment]):
    """The assignments of ``rhs`` computing ``[dq, ddq]`` from ``M ddq = F``.

    The lower triangle of ``M``: constant entries hoisted whole, the others through cse
    with ``F``. Up to `MAX_UNROLLED` coordinates the solve is an unrolled LDL^T (its
    constant part appended to `prelude`); above, a Cholesky solve on arrays into ``_out``.

    Returns
    -------
    body : list of Assignment
    results : list of str or None
        The names of ``[dq, ddq]`` (unrolled), None when the result is the array ``_out``.
    """
    n = len(spec.q)
    dqn = [s.name for s in spec.dq]
    lower = [(i, j) for i in range(n) for j in range(i + 1)]
    m_exprs = [spec.M[i, j] for i, j in lower]
    m_const = [e.free_symbols <= consts.params for e in m_exprs]
    var_idx = [k for k, c in enumerate(m_const) if not c and m_exprs[k] != 0]
    body, reduced = cse_assignments([m_exprs[k] for k in var_idx] + list(spec.F), consts, "_s")
    entry: dict = {}
    for k, (i, j) in enumerate(lower):
        if m_exprs[k] == 0:
            entry[(i, j)] = (None, "c")
        elif m_const[k]:
            entry[(i, j)] = (code(consts.hoist(m_exprs[k])), "c")
    for r, k in enumerate(var_idx):
        i, j = lower[k]
        body.append(Assignment(f"_M{i}_{j}", code(reduced[r])))
        entry[(i, j)] = (f"_M{i}_{j}", "v")
    F_codes = []
    for i, e in enumerate(reduced[len(var_idx):]):
        body.append(Assignment(f"_F{i}", code(e)))
        F_codes.append(f"_F{i}")
    if n <= MAX_UNROLLED:
        Mtab = [[entry[(i, j)] if j <= i else None for j in range(n)] for i in range(n)]
        solve, acc = _ldl_solve(n, Mtab, F_codes, prelude)
        return body + solve, dqn + acc
    rows = [tuple_code([entry[(i, j) if j <= i else (j, i)][0] or "0.0" for j in range(n)])
            for i in range(n)]
    body += [Assignment("_a", f"_solve_spd(_array({tuple_code(rows)}), "
                              f"_array({tuple_code(F_codes)}))"),
             Assignment("_out", f"_empty({2 * n})"),
             Assignment(f"_out[:{n}]", tuple_code(dqn)),
             Assignment(f"_out[{n}:]", "_a")]
    return body, None


def _array_function(name, args, doc, unpacks, exprs, shape, consts, n) -> GeneratedFunction:
    """A generated function returning `exprs` as a float (``scalar``), a vector or an
    ``n x n`` matrix, its arguments unpacked by `unpacks` (``(names, source)`` pairs)."""
    g = GeneratedFunction(name, args, doc)
    for names, source in unpacks:
        if names:
            g.lines.append(unpack_line(names, source))
    assignments, reduced = cse_assignments(list(exprs), consts, "_s")
    g.lines += assignment_lines(assignments)
    codes = [code(e) for e in reduced]
    if shape == "scalar":
        g.lines.append(f"return float({codes[0]})")
    elif shape == "vector":
        g.lines.append(f"return _array({tuple_code(codes)}, dtype=float)")
    else:
        rows = [tuple_code(codes[i * n:(i + 1) * n]) for i in range(n)]
        g.lines.append(f"return _array({tuple_code(rows)}, dtype=float)")
    return g


def _other_functions(spec: Spec, consts: Constants, qn, dqn, un) -> list[GeneratedFunction]:
    """``mass_matrix``, ``energy``, ``potential_energy``, ``gravity`` and, when the spec
    has them, ``friction``, ``input_forces``, ``coriolis``."""
    n = len(spec.q)
    full = [spec.M[max(i, j), min(i, j)] for i in range(n) for j in range(n)]
    wanted = [
        ("mass_matrix", "_q", "Mass matrix M(q) (generated).", [(qn, "_q")], full, "matrix"),
        ("energy", "_x", "Total energy of one state (generated).", [(qn + dqn, "_x")],
         [spec.energy], "scalar"),
        ("potential_energy", "_q", "Potential energy V(q) (generated).", [(qn, "_q")],
         [spec.potential], "scalar"),
        ("gravity", "_q", "Potential forces dV/dq (generated).", [(qn, "_q")],
         list(spec.gravity), "vector")]
    if spec.friction is not None:
        wanted.append(("friction", "_dq", "Generalized friction forces (generated).",
                       [(dqn, "_dq")], list(spec.friction), "vector"))
    if spec.input_forces is not None:
        wanted.append(("input_forces", "_u", "Generalized forces of the inputs (generated).",
                       [(un, "_u")], list(spec.input_forces), "vector"))
    if spec.coriolis is not None:
        wanted.append(("coriolis", "_q, _dq",
                       "Coriolis matrix C(q, dq), Christoffel form (generated).",
                       [(qn, "_q"), (dqn, "_dq")], list(spec.coriolis), "matrix"))
    return [_array_function(*item, consts, n) for item in wanted]


def _safe_names(spec: Spec) -> Spec:
    """`spec` with every symbol the code cannot print under its own name renamed
    (`printing.rename_unsafe`); stray symbols and undefined functions are refused."""
    rename, changes, known = rename_unsafe(
        {"params": spec.params, "q": spec.q, "dq": spec.dq, "u": spec.u}, spec.t,
        _("coordinates, velocities, inputs, parameters"))
    for key in ("M", "F", "energy", "potential", "gravity", "friction", "input_forces",
                "coriolis"):
        value = getattr(spec, key)
        if value is not None:
            changes[key] = checked_expression(key, value, known, rename)
    return dataclasses.replace(spec, **changes)


def _depends_on_time(spec: Spec) -> bool:
    return any(spec.t in e.free_symbols for e in list(spec.M) + list(spec.F))
