"""A model's kernel for compiled (numba) code: the inliner's lines, with libm's pow.

:class:`NumbaInliner` gives the lines of :class:`dynalab.solvers.inline.KernelInliner`
(the kernel's own statements, in its order, pasted into each stage) with the rewrites
numba needs to give the numbers of Python's floats bit for bit
(``docs/compiled-loop-design.md``, "libm, not LLVM"):

* ``a ** b`` -> ``__libm_pow(float(a), float(b))`` and ``lib.pow`` -> ``__libm_pow``:
  libm's ``pow`` called through a symbol of our own, which LLVM cannot see into (numba's
  own ``**`` multiplies for integer exponents and LLVM folds ``x ** 2.0`` to ``x * x`` and
  ``x ** 0.5`` to ``sqrt``: up to 4 ulp away from Python);
* every other ``lib.f`` stays ``__lib_f``, bound to ``math.f``: numba calls the same libm,
  except ``lib.hypot``, which is refused: CPython's ``math.hypot`` is its own algorithm
  (not libm's; numba has a third), and libm's differs from it (16 of 4000 samples,
  ``tests/test_compiled_libm.py``).

A time-varying input (a signal of :mod:`dynalab.signals`) is computed in each stage by the
lines of :mod:`.compiled_signals`, where the Python loop calls ``ufun``; the kernel reads it
as ``__uv`` (the loop's ``__u`` holds the signal's parameters). libm's ``sin``, ``fmod``
and ``log`` for those lines are symbols of ours too (:func:`module_globals`).

A kernel that could turn a failed evaluation back into a finite number (a comparison,
``min``, ``max``, ``a if b else c``, ``and``/``or``) is refused (``NotCompilable``): Python
fails such an attempt by its exception, compiled code would see only IEEE values (the
design's ``__bad`` flag for those kernels is left to a later slice).
"""

from __future__ import annotations

import ast
import math

from .inline import KernelInliner
from .kernel_ir import NotCompilable

__all__ = ["NumbaInliner", "module_globals", "libm_pow", "libm_function",
           "NOT_AS_PYTHON"]

#: The kernel functions compiled code cannot compute as Python does (refused).
NOT_AS_PYTHON = frozenset({"hypot"})

_LIBM: dict = {}


def libm_function(name: str, nargs: int):
    """libm's ``name`` of ``nargs`` doubles, for compiled code: a ``numba`` external function.

    The address of libm's function is registered with LLVM under a name of our own,
    ``dynalab_<name>`` (``llvmlite.binding.add_symbol``, once per process), and compiled
    code calls that symbol. So the cached object (numba's ``cache=True``) refers to a name
    resolved again in each process (a ctypes pointer is an address of one process: numba
    refuses to cache code that holds one), and LLVM, which does not know the name, cannot
    rewrite the call (``pow(x, 2.0)`` to ``x * x``). Imports numba.
    """
    if name in _LIBM:
        return _LIBM[name]
    import ctypes
    import ctypes.util

    import llvmlite.binding
    from numba import types

    if "" not in _LIBM:
        _LIBM[""] = ctypes.CDLL(ctypes.util.find_library("m") or "libm.so.6")
    symbol = f"dynalab_{name}"
    address = ctypes.cast(getattr(_LIBM[""], name), ctypes.c_void_p).value
    llvmlite.binding.add_symbol(symbol, address)
    _LIBM[name] = types.ExternalFunction(symbol, types.float64(*[types.float64] * nargs))
    return _LIBM[name]


def libm_pow():
    """libm's ``pow(a, b)`` for compiled code (see :func:`libm_function`)."""
    return libm_function("pow", 2)


def module_globals() -> dict:
    """The names the compiled loop's module reads: ``np``, ``sqrt``, ``__nan``, the
    kernel's ``__lib_f`` (``math.f``) and libm's ``__libm_pow``."""
    import numpy as np

    names = {f"__lib_{name}": getattr(math, name) for name in dir(math)
             if not name.startswith("_")}
    names.update({"np": np, "sqrt": math.sqrt, "__nan": math.nan,
                  "__libm_pow": libm_pow()})
    # numba 0.56 (Debian 12's) does not compile math.log2: libm's, the one CPython calls
    names["__lib_log2"] = libm_function("log2", 1)
    # the signals' libm (solvers/compiled_signals.py): math.sin, math.fmod, math.log as
    # CPython calls them, never an LLVM intrinsic numba could lower to code of its own
    names.update({f"__libm_{name}": libm_function(name, nargs)
                  for name, nargs in (("sin", 1), ("fmod", 2), ("log", 1))})
    return names


#: Forms that can turn an IEEE inf or nan into a finite value (Python raised before them).
_SWALLOWING = (ast.Compare, ast.IfExp, ast.BoolOp)


class _ToLibm(ast.NodeTransformer):
    """``a ** b`` -> ``__libm_pow(float(a), float(b))``; ``__lib_pow`` -> libm's through
    a symbol of ours; ``lib.hypot`` and the forms that could hide a failed evaluation refused;
    with ``signal``, the kernel's ``u`` (``__u``) read as ``__uv`` (the signal's values: ``__u``
    holds its parameters)."""

    def __init__(self, signal: bool = False):
        self.signal = signal

    def visit_BinOp(self, node):
        self.generic_visit(node)
        if not isinstance(node.op, ast.Pow):
            return node
        args = [ast.Call(func=ast.Name(id="float", ctx=ast.Load()), args=[side], keywords=[])
                for side in (node.left, node.right)]
        return ast.copy_location(ast.Call(func=ast.Name(id="__libm_pow", ctx=ast.Load()),
                                          args=args, keywords=[]), node)

    def visit_Name(self, node):
        if self.signal and node.id == "__u":
            return ast.copy_location(ast.Name(id="__uv", ctx=node.ctx), node)
        if node.id == "__lib_pow":
            return ast.copy_location(ast.Name(id="__libm_pow", ctx=node.ctx), node)
        if node.id.startswith("__lib_") and node.id[6:] in NOT_AS_PYTHON:
            raise NotCompilable(f"lib.{node.id[6:]}: compiled code cannot compute it as Python "
                                "does")  # i18n: not translated (the caller's message says why)
        if node.id in ("min", "max"):
            raise NotCompilable(f"{node.id}() can hide a failed evaluation from compiled "
                                "code")  # i18n: not translated (the caller's message says why)
        return node

    def generic_visit(self, node):
        if isinstance(node, _SWALLOWING):
            raise NotCompilable("a comparison or conditional can hide a failed evaluation "
                                "from compiled code")  # i18n: not translated (as above)
        return super().generic_visit(node)


def _rewrite(lines: list, signal: bool = False) -> list:
    out = []
    for line in lines:
        tree = ast.parse(line)
        tree = _ToLibm(signal).visit(tree)
        ast.fix_missing_locations(tree)
        out.append(ast.unparse(tree))
    return out


#: The line of the Python loop's stage that calls the input (``inline.KernelInliner``).
_INPUT_CALL = "__u = ufun("


class NumbaInliner:
    """:class:`~dynalab.solvers.inline.KernelInliner`'s lines for the compiled loop.

    ``signal``: a time-varying input's compiled form
    (:class:`~dynalab.solvers.compiled_signals.CompiledInput`): each stage computes it where
    the Python loop calls ``ufun`` (the same time expression), into ``__uv``, which the
    kernel reads as ``u``. Raises ``NotCompilable`` (with one line saying why) for a kernel
    compiled code cannot run with Python's numbers, or a time-varying input without
    ``signal``.
    """

    def __init__(self, kernel, n: int, signal=None):
        self._inliner = KernelInliner(kernel, n)
        self.n = n
        self.signal = signal
        # (the rewrite checked once here, on the setup and one stage: all stages are alike)
        varying = signal is not None
        self.setup_lines(varying)
        self.stage_lines("t", [f"__i{m}" for m in range(n)], [f"__o{m}" for m in range(n)],
                         varying)

    def _check(self, time_varying_u: bool) -> None:
        if time_varying_u and self.signal is None:
            raise NotCompilable("a time-varying input")  # i18n: not translated (internal)

    def setup_lines(self, time_varying_u: bool) -> list:
        """The kernel's constant unpacking, run once before the loop."""
        self._check(time_varying_u)
        return _rewrite(self._inliner.setup_lines(time_varying_u), time_varying_u)

    def stage_lines(self, t_expr, inputs, outputs, time_varying_u: bool) -> list:
        """The kernel's body for one stage (see ``KernelInliner.stage_lines``), with the
        signal's lines in place of the Python loop's ``ufun`` call."""
        self._check(time_varying_u)
        lines = self._inliner.stage_lines(t_expr, inputs, outputs, time_varying_u)
        if not time_varying_u:
            return _rewrite(lines)
        out = []
        for line in lines:
            if line.startswith(_INPUT_CALL):
                out += self.signal.lines(t_expr)
            else:
                out += _rewrite([line], True)
        return out
