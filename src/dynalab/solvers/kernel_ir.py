"""A model's kernel read once: the form both kernel compilers accept, checked in one place.

A model's physics is a plain function ``kernel(x, u, c, lib) -> [dx0, dx1, ...]`` (see
``dynalab.models.base``). Two compilers turn it into faster code: the inliner
(:mod:`dynalab.solvers.inline`) pastes its body into the generated scalar loop, the array
compiler (:mod:`dynalab.solvers.array_kernel`) writes it as NumPy ufunc calls for
``dynalab.sweep``. Both read the same form, parsed and checked here into a
:class:`KernelIR`:

* the source: ``kernel.__dynalab_source__`` (generated kernels) or :func:`inspect.getsource`;
* ``def kernel(x, u, c, lib):`` with exactly four positional parameters, an optional
  docstring, then assignments (``a = e``, ``a, b = e, f``, ``a = b = e``, ``a += e``,
  ``x[k] = e``), then ``return [e0, e1, ...]`` (or a tuple) with one value per state;
* in the expressions: numbers, ``x[k]`` (``k`` a constant index of a state), ``lib.<name>``
  (a public name of :mod:`math`), ``u``, ``c``, locals assigned by an earlier statement,
  ``abs``, ``min``, ``max``, ``float``, subscripts, arithmetic, comparisons, ``and``/``or``,
  ``a if b else c`` and calls of those functions without keywords.

Anything else raises :class:`NotCompilable` with one line saying what was found and what
is expected; the solvers then call the kernel as it is (same numbers, more time). What a
single compiler cannot translate (``**`` on arrays, say) is its own refusal, raised with
the same exception.
"""

from __future__ import annotations

import ast
import copy
import inspect
import math
import textwrap
from dataclasses import dataclass

__all__ = ["BUILTINS", "KernelIR", "KernelNames", "NotCompilable", "kernel_source",
           "read_kernel", "require_plain_assignments", "stored_names"]

#: Built-in functions a kernel may call (they take floats; ``abs`` also arrays).
BUILTINS = frozenset({"abs", "min", "max", "float"})

# Expression nodes a kernel may hold (operators and contexts are listed by their bases).
_EXPRESSIONS = (ast.Constant, ast.Name, ast.Subscript, ast.Attribute, ast.BinOp, ast.UnaryOp,
                ast.Compare, ast.BoolOp, ast.IfExp, ast.Call, ast.Tuple, ast.List,
                ast.operator, ast.unaryop, ast.cmpop, ast.boolop, ast.expr_context)


class NotCompilable(Exception):
    """The kernel is not in the form a kernel compiler translates (one line says why)."""


@dataclass(frozen=True)
class KernelNames:
    """The kernel's own names for its four parameters (``_x, _u, _c, _lib`` when generated)."""

    x: str
    u: str
    c: str
    lib: str


@dataclass(frozen=True)
class KernelIR:
    """A checked kernel: its assignments and returned values as parsed, and what they use.

    The syntax trees are shared by every consumer and must not be changed in place:
    transform the fresh ones :meth:`fresh_trees` gives.

    Attributes
    ----------
    names : KernelNames
        The parameter names.
    n : int
        Number of states (the length of the returned list).
    statements : tuple of ast.Assign or ast.AugAssign
        The assignments before the return, in order.
    results : tuple of ast.expr
        The returned values, one per state.
    functions : frozenset of str
        The ``lib.<name>`` the body uses (names of :mod:`math`).
    states_read : frozenset of int
        The ``k`` of every ``x[k]`` the body reads.
    writes_states : bool
        True when the body assigns to some ``x[k]``.
    source : str
        The kernel's source text, dedented.
    """

    names: KernelNames
    n: int
    statements: tuple
    results: tuple
    functions: frozenset
    states_read: frozenset
    writes_states: bool
    source: str

    def fresh_trees(self) -> tuple[list, list]:
        """New copies of ``(statements, results)``, free to transform.

        (Parsed again from :attr:`source`: a few times faster than copying the trees.)
        """
        statements, results = _body(ast.parse(self.source).body[0])
        return list(statements), list(results)


def kernel_source(kernel) -> str:
    """The source text of ``kernel``, dedented (a generated kernel carries its own).

    Raises
    ------
    NotCompilable
        When Python has no source for it (built in C, defined at the prompt).
    """
    # Generated kernels (dynalab.symbolic) carry their source; others have a file.
    source = getattr(kernel, "__dynalab_source__", None)
    if source is None:
        try:
            source = inspect.getsource(kernel)
        except (OSError, TypeError) as exc:
            raise NotCompilable(f"kernel: no source to read ({exc})") from None
    return textwrap.dedent(source)


def read_kernel(kernel, n: int) -> KernelIR:
    """Parse and check ``kernel`` for ``n`` states.

    Parameters
    ----------
    kernel : function
        ``kernel(x, u, c, lib) -> [dx0, dx1, ...]`` of a model.
    n : int
        Number of states.

    Raises
    ------
    NotCompilable
        When the kernel is not in the accepted form (see the module docstring).
    """
    source = kernel_source(kernel)
    func = _function_definition(source)
    args = func.args
    if len(args.args) != 4 or args.posonlyargs or args.vararg or args.kwarg or args.kwonlyargs:
        raise NotCompilable("kernel: must take exactly four parameters (x, u, c, lib)")
    names = KernelNames(*(a.arg for a in args.args))
    statements, results = _body(func)
    for stmt in statements:
        if not isinstance(stmt, (ast.Assign, ast.AugAssign)):
            raise NotCompilable(f"kernel: only assignments may precede the return, "
                                f"got {_line(stmt)!r}")
    if len(results) != n:
        raise NotCompilable(f"kernel: returns {len(results)} values, expected {n} "
                            f"(one per state)")
    checker = _Checker(names, n)
    for stmt in statements:
        checker.statement(stmt)
    for expr in results:
        checker.expression(expr)
    return KernelIR(names=names, n=n, statements=statements, results=results,
                    functions=frozenset(checker.functions),
                    states_read=frozenset(checker.states_read),
                    writes_states=checker.writes_states, source=source)


def require_plain_assignments(ir: KernelIR) -> None:
    """Refuse ``+=``, ``a = b = e`` and ``x[k] = e``: only ``a = e`` and ``a, b = e, f`` stay.

    Raises
    ------
    NotCompilable
        Naming the first statement of another form.
    """
    for stmt in ir.statements:
        if not (isinstance(stmt, ast.Assign) and len(stmt.targets) == 1
                and _names_only(stmt.targets[0])):
            raise NotCompilable(f"kernel: only plain assignments (a = e, a, b = e, f) are "
                                f"translated for arrays, got {_line(stmt)!r}")


def stored_names(trees) -> dict:
    """How many times each name is assigned in ``trees`` (names in a store context)."""
    stores: dict = {}
    for tree in trees:
        for node in ast.walk(tree):
            if isinstance(node, ast.Name) and isinstance(node.ctx, ast.Store):
                stores[node.id] = stores.get(node.id, 0) + 1
    return stores


def _function_definition(source: str) -> ast.FunctionDef:
    try:
        tree = ast.parse(source)
    except SyntaxError as exc:
        raise NotCompilable(f"kernel: its source does not parse on its own ({exc.msg})") from None
    if not tree.body or not isinstance(tree.body[0], ast.FunctionDef):
        raise NotCompilable("kernel: must be a function definition (def kernel(x, u, c, lib))")
    return tree.body[0]


def _body(func) -> tuple[tuple, tuple]:
    """``(statements, results)``: the body without its docstring, the returned values."""
    body = list(func.body)
    if body and isinstance(body[0], ast.Expr) and isinstance(body[0].value, ast.Constant):
        body = body[1:]  # the docstring
    if not body or not isinstance(body[-1], ast.Return) \
            or not isinstance(body[-1].value, (ast.List, ast.Tuple)):
        raise NotCompilable("kernel: must end with return [dx0, dx1, ...]")
    return tuple(body[:-1]), tuple(body[-1].value.elts)


def _names_only(target) -> bool:
    """True for a target ``a`` or ``a, b``."""
    elements = target.elts if isinstance(target, ast.Tuple) else [target]
    return all(isinstance(node, ast.Name) for node in elements)


def _target_elements(target):
    return target.elts if isinstance(target, (ast.Tuple, ast.List)) else [target]


def _line(node) -> str:
    text = ast.unparse(node).splitlines()[0]
    return text if len(text) <= 60 else text[:57] + "..."


class _Checker:
    """Walks the statements in order, checking every name against what is bound by then."""

    def __init__(self, names: KernelNames, n: int):
        self.names, self.n = names, n
        self.parameters = {names.x, names.u, names.c, names.lib}
        self.bound = {names.u, names.c} | BUILTINS  # what a bare name may read
        self.functions: set = set()
        self.states_read: set = set()
        self.writes_states = False

    def statement(self, stmt) -> None:
        targets = stmt.targets if isinstance(stmt, ast.Assign) else [stmt.target]
        if isinstance(stmt, ast.AugAssign):
            self.expression(_as_load(stmt.target))  # a += e reads a
        self.expression(stmt.value)
        for target in targets:
            for element in _target_elements(target):
                self.target(element)

    def target(self, node) -> None:
        if isinstance(node, ast.Name):
            if node.id in self.parameters or node.id in BUILTINS:
                raise NotCompilable(f"kernel: assigns to {node.id!r}, which must keep its "
                                    f"meaning (a parameter or a built-in function)")
            self.bound.add(node.id)
        elif isinstance(node, ast.Subscript) and isinstance(node.value, ast.Name) \
                and node.value.id == self.names.x:
            self.state_index(node)
            self.writes_states = True
        else:
            raise NotCompilable(f"kernel: may assign to names and x[k] only, "
                                f"got {_line(node)!r}")

    def expression(self, tree) -> None:
        allowed = set()  # the x of each x[k], the lib of each lib.f (seen before them)
        for node in ast.walk(tree):
            if not isinstance(node, _EXPRESSIONS):
                raise NotCompilable(f"kernel: {_line(tree)!r} holds "
                                    f"{type(node).__name__}, which kernels may not use")
            if isinstance(node, ast.Constant) and (isinstance(node.value, bool)
                                                   or not isinstance(node.value, (int, float))):
                raise NotCompilable(f"kernel: constants must be numbers, got {node.value!r}")
            if isinstance(node, ast.Call):
                self.call(node)
            elif isinstance(node, ast.Subscript) and _is_name(node.value, self.names.x):
                self.states_read.add(self.state_index(node))
                allowed.add(id(node.value))
            elif isinstance(node, ast.Attribute):
                self.attribute(node)
                allowed.add(id(node.value))
            elif isinstance(node, ast.Name):
                self.name(node, tree, id(node) in allowed)

    def call(self, node) -> None:
        if node.keywords or any(isinstance(a, ast.Starred) for a in node.args):
            raise NotCompilable(f"kernel: calls take plain arguments, got {_line(node)!r}")
        if not (isinstance(node.func, ast.Attribute)
                or isinstance(node.func, ast.Name) and node.func.id in BUILTINS):
            raise NotCompilable(f"kernel: may call lib.<function> and "
                                f"{', '.join(sorted(BUILTINS))} only, got {_line(node)!r}")

    def state_index(self, node) -> int:
        index = node.slice
        if not (isinstance(index, ast.Constant) and type(index.value) is int
                and 0 <= index.value < self.n):
            raise NotCompilable(f"kernel: x must be indexed by a constant 0..{self.n - 1}, "
                                f"got {_line(node)!r}")
        return index.value

    def attribute(self, node) -> None:
        if not _is_name(node.value, self.names.lib):
            raise NotCompilable(f"kernel: the only attributes are lib.<function>, "
                                f"got {_line(node)!r}")
        if node.attr.startswith("_") or not hasattr(math, node.attr):
            raise NotCompilable(f"kernel: lib.{node.attr} is not a function of math")
        self.functions.add(node.attr)

    def name(self, node, tree, in_place: bool) -> None:
        if node.id in (self.names.x, self.names.lib):
            if not in_place:
                what = "x[k]" if node.id == self.names.x else "lib.function"
                raise NotCompilable(f"kernel: {node.id} may be used only as {what}, "
                                    f"got {_line(tree)!r}")
        elif node.id not in self.bound:
            raise NotCompilable(f"kernel: {node.id!r} is read before it is assigned (only x, "
                                f"u, c, lib, earlier locals and {', '.join(sorted(BUILTINS))})")


def _is_name(node, name: str) -> bool:
    return isinstance(node, ast.Name) and node.id == name


def _as_load(target):
    load = copy.deepcopy(target)
    for node in ast.walk(load):
        if hasattr(node, "ctx"):
            node.ctx = ast.Load()
    return load
