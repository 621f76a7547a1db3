"""A model's kernel compiled for arrays: every operation writes into a buffer of its own.

`dynalab.sweep` evaluates ``kernel(x, u, c, lib)`` on one array per component (one
entry per variant). Written as plain expressions, each of its operations allocates a
new array; on arrays of a thousand entries that allocation costs as much as the
arithmetic. Here the kernel's body is turned, once, into NumPy ufunc calls with an
output buffer per operation (``multiply(a, b, T3)`` for ``a * b``), allocated once per
sweep. The ufuncs and their operands are the ones the plain expressions would use,
so the numbers are the same bit for bit; only where they are kept changes.

Only the kernel form of :mod:`dynalab.solvers.inline` is accepted (assignments, then
``return [...]``), with ``+ - * /``, unary minus, ``abs`` and ``lib.<function>``;
anything else (``**``, ``min``, a comparison) raises :class:`NotCompilable`, and the
sweep calls the kernel as it is.
"""

from __future__ import annotations

import ast
import inspect
import textwrap

import numpy as np

__all__ = ["ArrayKernel", "NotCompilable"]


class NotCompilable(Exception):
    """The kernel has something the array compiler does not translate."""


_BINARY = {ast.Add: "add", ast.Sub: "subtract", ast.Mult: "multiply", ast.Div: "true_divide"}


def _kernel_tree(kernel):
    source = getattr(kernel, "__dynalab_source__", None)
    if source is None:
        try:
            source = inspect.getsource(kernel)
        except (OSError, TypeError) as exc:
            raise NotCompilable(f"no source: {exc}") from None
    func = ast.parse(textwrap.dedent(source)).body[0]
    if not isinstance(func, ast.FunctionDef) or len(func.args.args) != 4:
        raise NotCompilable("the kernel must be def kernel(x, u, c, lib)")
    body = list(func.body)
    if body and isinstance(body[0], ast.Expr) and isinstance(body[0].value, ast.Constant):
        body = body[1:]
    if not body or not isinstance(body[-1], ast.Return) \
            or not isinstance(body[-1].value, (ast.List, ast.Tuple)):
        raise NotCompilable("the kernel must end with return [dx0, dx1, ...]")
    if not all(isinstance(stmt, ast.Assign) for stmt in body[:-1]):
        raise NotCompilable("only plain assignments may precede the return")
    return [a.arg for a in func.args.args], body[:-1], body[-1].value.elts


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
        (x_name, u_name, c_name, lib_name), statements, results = _kernel_tree(kernel)
        if len(results) != n:
            raise NotCompilable(f"the kernel returns {len(results)} values, not {n}")
        self.n = n
        self._lib_name, self._lib = lib_name, lib
        self._functions: dict = {}
        self._count = 0
        self._free: list = []
        # value of each name: (code, buffer or None); buffers held by names
        self._names = {x_name: ("x", None), u_name: ("u", None), c_name: ("c", None)}
        self._holders: dict = {}
        pairs = []  # (statement index, target node, value node), tuple assignments split
        for i, stmt in enumerate(statements):
            if len(stmt.targets) != 1:
                raise NotCompilable("chained assignment")
            target, value = stmt.targets[0], stmt.value
            if isinstance(target, ast.Tuple) and isinstance(value, ast.Tuple) \
                    and len(target.elts) == len(value.elts):
                pairs += [(i, t, v) for t, v in zip(target.elts, value.elts)]
            else:
                pairs.append((i, target, value))
        last_use: dict = {}
        for i, stmt in enumerate(statements):
            for node in ast.walk(stmt.value):
                if isinstance(node, ast.Name):
                    last_use[node.id] = i
        for expr in results:
            for node in ast.walk(expr):
                if isinstance(node, ast.Name):
                    last_use[node.id] = len(statements)
        stores: dict = {}
        for _, target, _ in pairs:
            for node in ast.walk(target):
                if isinstance(node, ast.Name):
                    stores[node.id] = stores.get(node.id, 0) + 1
        # A local assigned once, alone, and returned is computed straight into its row.
        direct: dict = {}
        for m, expr in enumerate(results):
            if isinstance(expr, ast.Name) and stores.get(expr.id) == 1 and expr.id not in direct:
                direct[expr.id] = m
        lines = []
        # Results that are states as they are (dq in "d/dt q = dq"), in runs of rows:
        # one copy per run, at the start (x is all there is then).
        state_rows = {}
        for _, target, value in pairs:
            if isinstance(target, ast.Name) and target.id in direct \
                    and isinstance(value, ast.Subscript) and isinstance(value.value, ast.Name) \
                    and value.value.id == x_name and isinstance(value.slice, ast.Constant) \
                    and isinstance(value.slice.value, int):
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
        i_prev = None
        batch = []
        for i, target, value in pairs + [(len(statements), None, None)]:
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
        for m, expr in enumerate(results):
            if m in copied or (isinstance(expr, ast.Name) and direct.get(expr.id) == m
                               and self._names.get(expr.id, (None, None))[1] == f"R{m}"):
                continue  # computed into R<m> above
            code, buf = self._code(expr, lines, f"R{m}")
            lines.append(code if buf == f"R{m}" else f"_copyto(R{m}, {code})")
        header = ["def evaluate(x, u, c, out, buffers):",
                  "    " + ", ".join(f"R{m}" for m in range(n)) + (", = out" if n == 1 else " = out")]
        if self._count:
            header.append("    " + ", ".join(f"T{j}" for j in range(self._count))
                          + (", = buffers" if self._count == 1 else " = buffers"))
        self.source = "\n".join(header + ["    " + line for line in lines]) + "\n"
        namespace = {"_copyto": np.copyto}
        namespace.update(self._functions)
        exec(compile(self.source, "<dynalab array kernel>", "exec"), namespace)
        self._evaluate = namespace["evaluate"]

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
            if not all(isinstance(e, ast.Name) for e in target.elts):
                raise NotCompilable("assignment to something else than names")
            lines.append(", ".join(f"v_{e.id}" for e in target.elts)
                         + ("," if len(target.elts) == 1 else "") + f" = {code}")
            for e in target.elts:
                self._drop(e.id)
                self._names[e.id] = (f"v_{e.id}", None)
            return
        if not all(isinstance(target, ast.Name) for target, _, _ in batch):
            raise NotCompilable("assignment to something else than names")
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
