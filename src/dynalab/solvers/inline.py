"""Inline a model's scalar kernel into the generated solver loop.

A model's ``kernel(x, u, c, lib)`` (see ``dynalab.models.base``) is plain
arithmetic on the components ``x[0], x[1], ...``. Calling it six times per
step costs more than its arithmetic; here its body is copied into the loop of
:mod:`dynalab.solvers.fast`, once per stage, with ``x[k]`` replaced by the
stage's own variables. The statements are the kernel's own, in its order, so
the numbers are exactly those of calling it. Only the form read and checked by
:mod:`dynalab.solvers.kernel_ir` is accepted: anything else raises
:class:`NotInlinable` (its ``NotCompilable``) and the loop calls the function instead.
"""

from __future__ import annotations

import ast
import copy

from .kernel_ir import BUILTINS, KernelNames, NotCompilable, read_kernel, stored_names

__all__ = ["KernelInliner", "NotInlinable"]

#: The kernel compilers' one refusal (:mod:`dynalab.solvers.kernel_ir`), by its old name.
NotInlinable = NotCompilable


class _Rename(ast.NodeTransformer):
    """The loop's names for the kernel's: ``x[k]`` -> ``__s<k>``, ``lib.f`` -> ``__lib_f``,
    ``u``, ``c`` -> ``__u``, ``__c``, a local ``a`` -> ``__k_a`` (the form is checked already)."""

    def __init__(self, names: KernelNames):
        self.names = names

    def visit_Subscript(self, node):
        if isinstance(node.value, ast.Name) and node.value.id == self.names.x:
            return ast.copy_location(ast.Name(id=f"__s{node.slice.value}", ctx=node.ctx), node)
        return self.generic_visit(node)

    def visit_Attribute(self, node):
        return ast.copy_location(ast.Name(id=f"__lib_{node.attr}", ctx=ast.Load()), node)

    def visit_Name(self, node):
        if node.id == self.names.u:
            return ast.copy_location(ast.Name(id="__u", ctx=node.ctx), node)
        if node.id == self.names.c:
            return ast.copy_location(ast.Name(id="__c", ctx=node.ctx), node)
        if node.id in BUILTINS:
            return node
        return ast.copy_location(ast.Name(id=f"__k_{node.id}", ctx=node.ctx), node)


def _drop_aliases(statements, results):
    """Remove ``a = b`` and ``a, b = (c, d)`` renamings (``q2 = x[1]``), using the names.

    Only locals assigned once, from names never assigned, are replaced, so the
    arithmetic is untouched; it saves a store and a load per alias in every stage. A
    state written (``x[0] = x[1]``) is no alias: statements before it read the old value.
    """
    stores = stored_names(statements)

    def pairs(stmt):
        if not isinstance(stmt, ast.Assign) or len(stmt.targets) != 1:
            return None
        target, value = stmt.targets[0], stmt.value
        if isinstance(target, ast.Name) and isinstance(value, ast.Name):
            found = [(target.id, value.id)]
        elif isinstance(target, ast.Tuple) and isinstance(value, ast.Tuple) \
                and len(target.elts) == len(value.elts) \
                and all(isinstance(e, ast.Name) for e in target.elts + value.elts):
            found = [(t.id, v.id) for t, v in zip(target.elts, value.elts)]
        else:
            return None
        return None if any(t.startswith("__s") for t, _ in found) else found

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
        ir = read_kernel(kernel, n)
        rename = _Rename(ir.names)
        statements, results = ir.fresh_trees()
        statements = [rename.visit(stmt) for stmt in statements]
        results = [rename.visit(expr) for expr in results]
        statements, results = _drop_aliases(statements, results)
        self._hoistable = _constant_prefix(statements)
        self._uses_u_first = [("__u" in {node.id for node in ast.walk(stmt)
                                          if isinstance(node, ast.Name)})
                              for stmt in statements]
        self._statement_trees = statements
        self._result_trees = results
        self._statements = [ast.unparse(stmt) for stmt in statements]
        self._results = [ast.unparse(expr) for expr in results]
        self.n = n
        # Which stage inputs the body reads (after the aliases went), and which results
        # are a stage input as it is (dq in "d/dt q = dq"): the loop then skips the unread
        # ones and names the others after the result they become. Off if the body writes
        # to x[k].
        self._plain = not ir.writes_states
        self._reads = {int(node.id[3:]) for tree in statements + results
                       for node in ast.walk(tree)
                       if isinstance(node, ast.Name) and node.id.startswith("__s")}
        self._state_results = [int(expr.id[3:]) if isinstance(expr, ast.Name)
                               and expr.id.startswith("__s") else None for expr in results]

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
        stores = stored_names(statements)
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


def _constant_prefix(statements) -> int:
    """How many leading statements read only the constants (c, and u when it is constant).

    Those can run once before the loop instead of in every stage.
    """
    count = 0
    known = {"__c", "__u"}
    for stmt in statements:
        reads = {node.id for node in ast.walk(stmt.value)
                 if isinstance(node, ast.Name) and isinstance(node.ctx, ast.Load)}
        if not isinstance(stmt, ast.Assign) or not reads <= known:
            break
        known |= {node.id for target in stmt.targets for node in ast.walk(target)
                  if isinstance(node, ast.Name)}
        count += 1
    return count
