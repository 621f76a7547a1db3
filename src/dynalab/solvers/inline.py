"""Inline a model's scalar kernel into the generated solver loop.

A model's ``kernel(x, u, c, lib)`` (see ``dynalab.models.base``) is plain
arithmetic on the components ``x[0], x[1], ...``. Calling it six times per
step costs more than its arithmetic; here its body is copied into the loop of
:mod:`dynalab.solvers.fast`, once per stage, with ``x[k]`` replaced by the
stage's own variables. The statements are the kernel's own, in its order, so
the numbers are exactly those of calling it. Only this restricted form is
accepted: anything else raises :class:`NotInlinable` and the loop calls the
function instead.
"""

from __future__ import annotations

import ast
import copy
import inspect
import math
import textwrap

__all__ = ["KernelInliner", "NotInlinable"]


class NotInlinable(Exception):
    """The kernel is not in the form that can be copied into the loop."""


class _Rename(ast.NodeTransformer):
    def __init__(self, x, u, c, lib):
        self.x, self.u, self.c, self.lib = x, u, c, lib

    def visit_Subscript(self, node):
        if isinstance(node.value, ast.Name) and node.value.id == self.x:
            index = node.slice
            if isinstance(index, ast.Constant) and isinstance(index.value, int) \
                    and not isinstance(index.value, bool) and index.value >= 0:
                return ast.copy_location(ast.Name(id=f"__s{index.value}", ctx=node.ctx), node)
            raise NotInlinable("x is indexed by something other than a constant")
        return self.generic_visit(node)

    def visit_Attribute(self, node):
        if isinstance(node.value, ast.Name) and node.value.id == self.lib:
            if not hasattr(math, node.attr):
                raise NotInlinable(f"lib.{node.attr} is not a math function")
            return ast.copy_location(ast.Name(id=f"__lib_{node.attr}", ctx=ast.Load()), node)
        return self.generic_visit(node)

    def visit_Name(self, node):
        if node.id == self.x:
            raise NotInlinable("x is used other than as x[k]")
        if node.id == self.lib:
            raise NotInlinable("lib is used other than as lib.function")
        if node.id == self.u:
            return ast.copy_location(ast.Name(id="__u", ctx=node.ctx), node)
        if node.id == self.c:
            return ast.copy_location(ast.Name(id="__c", ctx=node.ctx), node)
        if node.id in ("float", "abs", "min", "max"):
            return node
        return ast.copy_location(ast.Name(id=f"__k_{node.id}", ctx=node.ctx), node)


def _names_in(node):
    return [n for n in ast.walk(node) if isinstance(n, ast.Name)]


def _drop_aliases(statements, results):
    """Remove ``a = b`` and ``a, b = (c, d)`` renamings (``q2 = x[1]``), using the names.

    Only names assigned once, from names never assigned afterwards, are replaced, so the
    arithmetic is untouched; it saves a store and a load per alias in every stage.
    """
    stores: dict = {}
    for stmt in statements:
        for node in _names_in(stmt):
            if isinstance(node.ctx, ast.Store):
                stores[node.id] = stores.get(node.id, 0) + 1

    def pairs(stmt):
        if not isinstance(stmt, ast.Assign) or len(stmt.targets) != 1:
            return None
        target, value = stmt.targets[0], stmt.value
        if isinstance(target, ast.Name) and isinstance(value, ast.Name):
            return [(target.id, value.id)]
        if isinstance(target, ast.Tuple) and isinstance(value, ast.Tuple) \
                and len(target.elts) == len(value.elts) \
                and all(isinstance(e, ast.Name) for e in target.elts + value.elts):
            return [(t.id, v.id) for t, v in zip(target.elts, value.elts)]
        return None

    alias: dict = {}
    kept = []
    for stmt in statements:
        found = pairs(stmt)
        if found and all(stores.get(t, 0) == 1 and stores.get(v, 0) == 0 for t, v in found):
            for t, v in found:
                alias[t] = alias.get(v, v)
            continue
        kept.append(stmt)

    class Substitute(ast.NodeTransformer):
        def visit_Name(self, node):
            if isinstance(node.ctx, ast.Load) and node.id in alias:
                return ast.copy_location(ast.Name(id=alias[node.id], ctx=ast.Load()), node)
            return node

    sub = Substitute()
    return [sub.visit(stmt) for stmt in kept], [sub.visit(expr) for expr in results]


class KernelInliner:
    """The body of ``kernel`` as source lines, ready to paste into each stage.

    Parameters
    ----------
    kernel : function
        ``kernel(x, u, c, lib) -> [dx0, dx1, ...]`` of a model.
    n : int
        Number of states (the returned list must have this length).
    """

    def __init__(self, kernel, n: int):
        # Generated kernels (dynalab.symbolic) carry their source; others have a file.
        source = getattr(kernel, "__dynalab_source__", None)
        if source is None:
            try:
                source = textwrap.dedent(inspect.getsource(kernel))
            except (OSError, TypeError) as exc:
                raise NotInlinable(f"no source: {exc}") from None
        tree = ast.parse(source)
        func = tree.body[0]
        if isinstance(func, ast.FunctionDef) is False:
            raise NotInlinable("not a function definition")
        args = [a.arg for a in func.args.args]
        if len(args) != 4 or func.args.vararg or func.args.kwarg or func.args.kwonlyargs:
            raise NotInlinable("the kernel must take exactly (x, u, c, lib)")
        body = list(func.body)
        if body and isinstance(body[0], ast.Expr) and isinstance(body[0].value, ast.Constant):
            body = body[1:]  # the docstring
        if not body or not isinstance(body[-1], ast.Return) \
                or not isinstance(body[-1].value, (ast.List, ast.Tuple)):
            raise NotInlinable("the kernel must end with return [dx0, dx1, ...]")
        for stmt in body[:-1]:
            if not isinstance(stmt, (ast.Assign, ast.AugAssign)):
                raise NotInlinable("only assignments may precede the return")
        results = body[-1].value.elts
        if len(results) != n:
            raise NotInlinable(f"the kernel returns {len(results)} values, not {n}")
        rename = _Rename(*args)
        statements = [rename.visit(stmt) for stmt in body[:-1]]
        results = [rename.visit(expr) for expr in results]
        statements, results = _drop_aliases(statements, results)
        # Leading statements that read only the constants (c, and u when it is constant)
        # can run once before the loop instead of in every stage.
        self._hoistable = 0
        known = {"__c", "__u"}
        for stmt in statements:
            reads = {node.id for node in ast.walk(stmt.value)
                     if isinstance(node, ast.Name) and isinstance(node.ctx, ast.Load)}
            if not isinstance(stmt, ast.Assign) or not reads <= known:
                break
            known |= {node.id for target in stmt.targets for node in ast.walk(target)
                      if isinstance(node, ast.Name)}
            self._hoistable += 1
        self._uses_u_first = [("__u" in {node.id for node in ast.walk(stmt)
                                          if isinstance(node, ast.Name)})
                              for stmt in statements]
        self._statement_trees = statements
        self._result_trees = results
        self._statements = [ast.unparse(stmt) for stmt in statements]
        self._results = [ast.unparse(expr) for expr in results]
        self.n = n
        # Which stage inputs the body reads, and which results are a stage input as it is
        # (dq in "d/dt q = dq"): the loop then skips the unread ones and names the others
        # after the result they become. Off if the body writes to x[k].
        names = [node for tree in statements + results for node in ast.walk(tree)
                 if isinstance(node, ast.Name) and node.id.startswith("__s")]
        self._plain = not any(isinstance(node.ctx, ast.Store) for node in names)
        self._reads = {int(node.id[3:]) for node in names}
        self._state_results = [int(expr.id[3:]) if isinstance(expr, ast.Name)
                               and expr.id.startswith("__s") else None for expr in results]

    @staticmethod
    def namespace() -> dict:
        """Names the pasted code needs: the math functions as ``__lib_<name>``."""
        return {f"__lib_{name}": getattr(math, name) for name in dir(math)
                if not name.startswith("_")}

    def _split(self, time_varying_u: bool) -> int:
        """How many leading statements can be hoisted out of the loop."""
        if not time_varying_u:
            return self._hoistable
        count = 0
        for uses_u in self._uses_u_first[:self._hoistable]:
            if uses_u:
                break
            count += 1
        return count

    def setup_lines(self, time_varying_u: bool) -> list[str]:
        """Lines to run once before the loop (the kernel's constant unpacking)."""
        return self._statements[:self._split(time_varying_u)]

    def stage_lines(self, t_expr: str, inputs: list[str], outputs: list[str],
                    time_varying_u: bool) -> list[str]:
        """Lines computing ``outputs`` (one name per state) at stage input ``inputs``.

        The arithmetic is the kernel's, operation for operation; what changes is only
        where values are kept: an input the body never reads is not computed, a plain
        name as input is used as it is, and an input that is also a result is computed
        straight into the result's name.
        """
        body = self._statements[self._split(time_varying_u):]
        if time_varying_u or not self._plain:
            # The input function sees the whole stage state, so every input is needed.
            lines = [f"__s{m} = {expr}" for m, expr in enumerate(inputs)]
            if time_varying_u:
                lines.append(f"__u = ufun({t_expr}, [{', '.join(f'__s{m}' for m in range(self.n))}])")
            lines += body
            lines += [f"{name} = {expr}" for name, expr in zip(outputs, self._results)]
            return lines
        where = {}  # stage input -> the name holding it
        lines = []
        for m, expr in enumerate(inputs):
            if m not in self._reads:
                continue
            if expr.isidentifier():
                where[m] = expr
                continue
            first = next((i for i, j in enumerate(self._state_results) if j == m), None)
            where[m] = outputs[first] if first is not None else f"__s{m}"
            lines.append(f"{where[m]} = {expr}")
        statements = self._statement_trees[self._split(time_varying_u):]
        renames = {f"__s{m}": name for m, name in where.items()}
        # A result that is a local of the body assigned once is computed straight into
        # the result's name (z1 in "return [..., z1, ...]").
        stores: dict = {}
        for stmt in statements:
            for node in ast.walk(stmt):
                if isinstance(node, ast.Name) and isinstance(node.ctx, ast.Store):
                    stores[node.id] = stores.get(node.id, 0) + 1
        direct = set()
        for i, (name, expr) in enumerate(zip(outputs, self._result_trees)):
            if isinstance(expr, ast.Name) and stores.get(expr.id) == 1 \
                    and expr.id not in renames:
                renames[expr.id] = name
                direct.add(i)
        rename = _StageNames(renames)
        lines += [ast.unparse(rename.visit(copy.deepcopy(stmt))) for stmt in statements]
        for i, (name, expr, state) in enumerate(zip(outputs, self._result_trees,
                                                    self._state_results)):
            if i in direct or (state is not None and where[state] == name):
                continue  # computed above, straight into its name
            lines.append(f"{name} = {ast.unparse(rename.visit(copy.deepcopy(expr)))}")
        return lines


class _StageNames(ast.NodeTransformer):
    """Replace the stage-input names ``__s<m>`` by the names that hold them."""

    def __init__(self, names):
        self.names = names

    def visit_Name(self, node):
        if node.id in self.names:
            return ast.copy_location(ast.Name(id=self.names[node.id], ctx=node.ctx), node)
        return node
