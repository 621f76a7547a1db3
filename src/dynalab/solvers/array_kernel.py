"""A model's kernel compiled for arrays: every operation writes into a buffer of its own.

`dynalab.sweep` evaluates ``kernel(x, u, c, lib)`` on one array per component (one
entry per variant). Written as plain expressions, each of its operations allocates a
new array; on arrays of a thousand entries that allocation costs as much as the
arithmetic. Here the kernel's body is turned, once, into NumPy ufunc calls with an
output buffer per operation (``multiply(a, b, T3)`` for ``a * b``), allocated once per
sweep. The ufuncs and their operands are the ones the plain expressions would use,
so the numbers are the same bit for bit; only where they are kept changes.

The kernel is read and checked by :mod:`dynalab.solvers.kernel_ir` (the form the inliner
reads too), with plain assignments only (``a = e``, ``a, b = e, f``); the operations
translated are ``+ - * /``, unary minus, ``abs`` and ``lib.<function>``. Anything else
(``**``, ``min``, a comparison) raises :class:`NotCompilable`, and the sweep calls the
kernel as it is.
"""

from __future__ import annotations

import ast

import numpy as np

from .kernel_ir import NotCompilable, read_kernel, require_plain_assignments, stored_names

__all__ = ["ArrayKernel", "NotCompilable"]

_BINARY = {ast.Add: "add", ast.Sub: "subtract", ast.Mult: "multiply", ast.Div: "true_divide"}


class ArrayKernel:
    """``kernel`` for arrays of ``k`` variants, writing the derivative into ``out``.

    Parameters
    ----------
    kernel : function
        ``kernel(x, u, c, lib) -> [dx0, ...]`` of a model.
    n : int
        Number of states.
    lib : object
        What ``lib.<name>`` resolves to: a function with a ``ufunc`` attribute (the exact
        NumPy ufunc) is called with an output buffer, any other as it is.

    Call ``evaluate = ArrayKernel(...).bind(k)`` for ``k`` variants, then
    ``evaluate(x, u, c, out)`` with ``x`` of shape (n, k) and ``out`` (n, k).

    Buffers are reused as soon as their value is dead (a temporary once its operation
    has read it, a local after its last use), most recently freed first, so that the
    few in use stay in the cache; an operation may write over its own operand.
    """

    def __init__(self, kernel, n: int, lib):
        ir = read_kernel(kernel, n)
        require_plain_assignments(ir)
        self.n = n
        self._lib_name, self._lib = ir.names.lib, lib
        self._functions: dict = {}
        self._count = 0
        self._free: list = []
        # value of each name: (code, buffer or None); buffers held by names
        self._names = {ir.names.x: ("x", None), ir.names.u: ("u", None), ir.names.c: ("c", None)}
        self._holders: dict = {}
        pairs = _assignment_pairs(ir.statements)
        direct = _direct_rows(pairs, ir.results)
        lines: list = []
        copied = self._copy_state_rows(pairs, direct, ir.names.x, lines)
        self._emit_statements(pairs, _last_uses(ir.statements, ir.results), direct, copied,
                              lines)
        self._emit_results(ir.results, direct, copied, lines)
        self.source = _program(n, self._count, lines)
        namespace = {"_copyto": np.copyto}
        namespace.update(self._functions)
        exec(compile(self.source, "<dynalab array kernel>", "exec"), namespace)
        self._evaluate = namespace["evaluate"]

    # -- the program ----------------------------------------------------------------

    def _copy_state_rows(self, pairs, direct, x_name, lines) -> set:
        """Copy the results that are states as they are (dq in "d/dt q = dq"), in runs of
        rows: one copy per run, at the start (x is all there is then). The rows copied."""
        state_rows = {}
        for _, target, value in pairs:
            if isinstance(target, ast.Name) and target.id in direct \
                    and isinstance(value, ast.Subscript) and isinstance(value.value, ast.Name) \
                    and value.value.id == x_name:
                state_rows[direct[target.id]] = (value.slice.value, target.id)
        copied = set()
        for m in sorted(state_rows):
            if m in copied:
                continue
            end = m + 1
            while end in state_rows and state_rows[end][0] == state_rows[m][0] + end - m:
                end += 1
            j = state_rows[m][0]
            if end - m == 1:
                lines.append(f"_copyto(R{m}, x[{j}])")
            else:
                lines.append(f"_copyto(out[{m}:{end}], x[{j}:{j + end - m}])")
            for row in range(m, end):
                name = state_rows[row][1]
                self._names[name] = (f"R{row}", None)  # an output row: never reused
                copied.add(row)
        return copied

    def _emit_statements(self, pairs, last_use, direct, copied, lines) -> None:
        """The assignments, one source statement at a time (its values, then its names)."""
        count = pairs[-1][0] + 1 if pairs else 0  # (a sentinel past the last statement)
        i_prev = None
        batch = []
        for i, target, value in pairs + [(count, None, None)]:
            if i != i_prev and batch:
                # one source statement: evaluate every value, then bind the names
                self._bind(batch, lines)
                for name, used in list(last_use.items()):
                    if used == i_prev:
                        self._drop(name)
                batch = []
            i_prev = i
            if target is None:
                break
            row = direct.get(target.id) if isinstance(target, ast.Name) else None
            if row in copied:
                continue  # bound to its output row above
            code, buf = self._code(value, lines, None if row is None else f"R{row}")
            if row is not None and buf != f"R{row}":
                lines.append(f"_copyto(R{row}, {code})")
                code, buf = f"R{row}", f"R{row}"
            batch.append((target, code, buf))

    def _emit_results(self, results, direct, copied, lines) -> None:
        """The returned values not yet in their rows, each written into ``R<m>``."""
        for m, expr in enumerate(results):
            if m in copied or (isinstance(expr, ast.Name) and direct.get(expr.id) == m
                               and self._names.get(expr.id, (None, None))[1] == f"R{m}"):
                continue  # computed into R<m> above
            code, buf = self._code(expr, lines, f"R{m}")
            lines.append(code if buf == f"R{m}" else f"_copyto(R{m}, {code})")

    # -- buffers --------------------------------------------------------------------

    def _take(self, out, operands=()):
        """A buffer for an operation's result: ``out``, a dead operand, a free one, a new one."""
        if out is not None:
            return out
        for buf in operands:
            if buf is not None and buf.startswith("T") and not self._holders.get(buf):
                return buf
        if self._free:
            return self._free.pop()
        self._count += 1
        return f"T{self._count - 1}"

    def _release(self, buf, keep=None):
        if buf is not None and buf.startswith("T") and buf != keep \
                and not self._holders.get(buf) and buf not in self._free:
            self._free.append(buf)

    def _bind(self, batch, lines):
        """Bind the names of one statement (``a, b = b, a`` binds both at once)."""
        if len(batch) == 1 and isinstance(batch[0][0], ast.Tuple):
            target, code, _ = batch[0]  # a, b = c: unpacking (rows, constants, inputs)
            lines.append(", ".join(f"v_{e.id}" for e in target.elts)
                         + ("," if len(target.elts) == 1 else "") + f" = {code}")
            for e in target.elts:
                self._drop(e.id)
                self._names[e.id] = (f"v_{e.id}", None)
            return
        lines.append(", ".join(f"v_{t.id}" for t, _, _ in batch) + " = "
                     + ", ".join(code for _, code, _ in batch))
        for target, _, _ in batch:
            self._drop(target.id)  # the old values (read by this statement already)
        for target, _, buf in batch:
            self._names[target.id] = (f"v_{target.id}", buf)
            if buf is not None:
                self._holders.setdefault(buf, set()).add(target.id)
                if buf in self._free:
                    self._free.remove(buf)

    def _drop(self, name):
        old = self._names.get(name)
        if old is None or old[1] is None:
            return
        holders = self._holders.get(old[1], set())
        holders.discard(name)
        if not holders:
            self._release(old[1])

    # -- expressions ----------------------------------------------------------------

    def _function(self, name, fn):
        key = f"_f_{name}"
        self._functions[key] = fn
        return key

    def _code(self, node, lines, out):
        """``(code, buffer)`` of ``node``: ``buffer`` holds its value (None for a name's
        array, a literal or an allocating call); the last operation writes into ``out``."""
        if isinstance(node, ast.Constant) and isinstance(node.value, (int, float)) \
                and not isinstance(node.value, bool):
            return repr(node.value), None
        if isinstance(node, ast.Name):
            if node.id not in self._names:
                raise NotCompilable(f"unknown name {node.id!r}")
            return self._names[node.id]  # (its buffer stays held while the name lives)
        if isinstance(node, ast.Subscript):
            base, _ = self._code(node.value, lines, None)
            if not (isinstance(node.slice, ast.Constant) and isinstance(node.slice.value, int)):
                raise NotCompilable("subscript other than a constant index")
            return f"{base}[{node.slice.value}]", None
        if not _has_names(node):
            return f"({ast.unparse(node)})", None  # literals only: Python computes it
        if isinstance(node, ast.BinOp) and type(node.op) in _BINARY:
            left, lbuf = self._code(node.left, lines, None)
            right, rbuf = self._code(node.right, lines, None)
            return self._call(_BINARY[type(node.op)], getattr(np, _BINARY[type(node.op)]),
                              [left, right], [lbuf, rbuf], [node.left, node.right], out)
        if isinstance(node, ast.UnaryOp) and isinstance(node.op, (ast.USub, ast.UAdd)):
            operand, buf = self._code(node.operand, lines, None)
            if isinstance(node.op, ast.UAdd):
                return operand, buf
            return self._call("negative", np.negative, [operand], [buf], [node.operand], out)
        if isinstance(node, ast.Call) and not node.keywords:
            parts = [self._code(a, lines, None) for a in node.args]
            args, bufs = [p[0] for p in parts], [p[1] for p in parts]
            if isinstance(node.func, ast.Name) and node.func.id == "abs" and len(args) == 1:
                return self._call("absolute", np.absolute, args, bufs, node.args, out)
            if isinstance(node.func, ast.Attribute) and isinstance(node.func.value, ast.Name) \
                    and node.func.value.id == self._lib_name:
                chosen = getattr(self._lib, node.func.attr)
                ufunc = getattr(chosen, "ufunc", None)  # the lib's NumPy ufunc, when exact
                if isinstance(ufunc, np.ufunc) and ufunc.nin == len(args):
                    return self._call(ufunc.__name__, ufunc, args, bufs, node.args, out)
                fn = self._function("lib_" + node.func.attr, chosen)
                for buf in bufs:
                    self._release(buf)
                return f"{fn}({', '.join(args)})", None  # element by element: it allocates
        raise NotCompilable(f"cannot translate {ast.unparse(node)!r}")

    def _call(self, name, ufunc, args, bufs, nodes, out):
        temporaries = [b for b in bufs if b is not None and not self._holders.get(b)]
        target = self._take(out, temporaries)
        for buf in temporaries:
            self._release(buf, keep=target)
        if target in self._free:
            self._free.remove(target)
        fn = self._function(name, ufunc)
        return f"{fn}({', '.join(args)}, {target})", target

    def bind(self, k: int):
        """``evaluate(x, u, c, out)`` for ``k`` variants (buffers allocated here, once)."""
        buffers = list(np.empty((self._count, k)))
        evaluate = self._evaluate

        def bound(x, u, c, out):
            evaluate(x, u, c, out, buffers)
            return out

        return bound


def _has_names(node) -> bool:
    return any(isinstance(n, ast.Name) for n in ast.walk(node))


def _assignment_pairs(statements) -> list:
    """``(statement index, target, value)`` per assignment, ``a, b = e, f`` split in two."""
    pairs = []
    for i, stmt in enumerate(statements):
        target, value = stmt.targets[0], stmt.value
        if isinstance(target, ast.Tuple) and isinstance(value, ast.Tuple) \
                and len(target.elts) == len(value.elts):
            pairs += [(i, t, v) for t, v in zip(target.elts, value.elts)]
        else:
            pairs.append((i, target, value))
    return pairs


def _last_uses(statements, results) -> dict:
    """The index of the last statement reading each name (``len(statements)``: returned)."""
    last_use: dict = {}
    for i, stmt in enumerate(statements):
        for node in ast.walk(stmt.value):
            if isinstance(node, ast.Name):
                last_use[node.id] = i
    for expr in results:
        for node in ast.walk(expr):
            if isinstance(node, ast.Name):
                last_use[node.id] = len(statements)
    return last_use


def _direct_rows(pairs, results) -> dict:
    """A local assigned once, alone, and returned is computed straight into its row."""
    stores = stored_names(target for _, target, _ in pairs)
    direct: dict = {}
    for m, expr in enumerate(results):
        if isinstance(expr, ast.Name) and stores.get(expr.id) == 1 and expr.id not in direct:
            direct[expr.id] = m
    return direct


def _program(n: int, buffers: int, lines) -> str:
    """The source of ``evaluate(x, u, c, out, buffers)`` around the translated ``lines``."""
    header = ["def evaluate(x, u, c, out, buffers):",
              "    " + ", ".join(f"R{m}" for m in range(n)) + (", = out" if n == 1 else " = out")]
    if buffers:
        header.append("    " + ", ".join(f"T{j}" for j in range(buffers))
                      + (", = buffers" if buffers == 1 else " = buffers"))
    return "\n".join(header + ["    " + line for line in lines]) + "\n"
