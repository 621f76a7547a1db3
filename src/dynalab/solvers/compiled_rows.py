"""The Refine rows of a compiled run, computed by compiled code (issue 19, slice 5).

``store.assemble_output`` makes a run's rows from its packed steps with NumPy: for the
SCARA paper run that costs 36-48 us, three times the compiled loop itself. Here the same
rows come from one numba function over the packed steps (``rows``), about 5 us.

The same numbers, bit for bit: every row is computed by the operations NumPy's rows
(:mod:`.dense`) use, in the same order. The times, the step ends and the Hermite cubic
(``ode23``) are element by element; the Dormand-Prince quartic's midpoint and its five
products are added in stage order, as :func:`.dense.dp5_quartic` adds them (element by
element there too, not a BLAS ``matmul``, whose order of additions is the BLAS build's).
numba leaves ``a * b + c`` as two roundings (no FMA is formed without fastmath), as NumPy.

The function's module goes into numba's verified disk cache
(:mod:`.compiled_cache`, entry ``nbr_<hash>``): one compile (about a second here) serves
every model, size and method (the arrays' sizes are arguments).
"""

from __future__ import annotations

import sys
import threading

import numpy as np

from . import code_cache, compiled_cache
from .dense import quartic_basis, dp5_quartic, hermite_cubic
from .store import refine_fractions, stored_stages
from .tableaus import DP5_MIDPOINT_WEIGHTS

__all__ = ["ROWS_SOURCE", "rows_entry", "rows_function", "row_constants", "after_first_rows",
           "refine_rows", "clear_rows"]

#: The compiled function's source (numba's ``njit`` of ``rows``).
#: ``table``: the packed steps, one row per accepted step: ``t_new``, ``x_new`` (n),
#: the kept stages (``kept``, n each). ``quartic``: the DP5 interpolant (else Hermite).
#: ``basis`` (refine - 1, 5 or 4): the interpolant's weights at the interior fractions,
#: computed by NumPy as ``dense`` computes them.
ROWS_SOURCE = '''
def rows(table, n, t0, x0, k_last, refine, frac, basis, kept, weights, w_last, quartic):
    m = table.shape[0]
    t_out = np.empty(1 + refine * m)
    y_out = np.empty((1 + refine * m, n))
    t_out[0] = t0
    # (the step's vectors, component by component: loops over c that LLVM vectorises)
    x_old = np.empty(n); k_end = np.empty(n); v1 = np.empty(n); v4 = np.empty(n)
    mid = np.empty(n)
    for c in range(n):
        y_out[0, c] = x0[c]
        x_old[c] = x0[c]
    t_old = t0
    inner = refine - 1
    for i in range(m):
        t_new = table[i, 0]
        h = t_new - t_old
        base = 1 + i * refine
        for q in range(inner):
            t_out[base + q] = h * frac[q] + t_old
        t_out[base + inner] = t_new
        if i + 1 < m:  # (first same as last: the next step's first stage)
            for c in range(n):
                k_end[c] = table[i + 1, 1 + n + c]
        else:
            for c in range(n):
                k_end[c] = k_last[c]
        for c in range(n):
            v1[c] = h * table[i, 1 + n + c]
            v4[c] = h * k_end[c]
        if quartic:
            for c in range(n):
                mid[c] = weights[0] * table[i, 1 + n + c]
            for slot in range(1, kept.shape[0]):
                for c in range(n):
                    mid[c] += weights[slot] * table[i, 1 + n + slot * n + c]
            for c in range(n):
                mid[c] = x_old[c] + (h / 2) * (mid[c] + w_last * k_end[c])
            for q in range(inner):
                b0 = basis[q, 0]; b1 = basis[q, 1]; b2 = basis[q, 2]; b3 = basis[q, 3]
                b4 = basis[q, 4]
                for c in range(n):
                    y_out[base + q, c] = (b0 * x_old[c] + b1 * v1[c] + b2 * mid[c]
                                          + b3 * table[i, 1 + c] + b4 * v4[c])
        else:
            for q in range(inner):
                b0 = basis[q, 0]; b1 = basis[q, 1]; b2 = basis[q, 2]; b3 = basis[q, 3]
                for c in range(n):
                    y_out[base + q, c] = (b0 * x_old[c] + b1 * v1[c] + b2 * table[i, 1 + c]
                                          + b3 * v4[c])
        for c in range(n):
            y_out[base + inner, c] = table[i, 1 + c]
            x_old[c] = table[i, 1 + c]
        t_old = t_new
    return t_out, y_out
'''

_LOCK = threading.Lock()
_FUNCTION: list = []  # [the jit, whether its first call has been made (files tagged)]


def rows_entry() -> str:
    """The disk cache's entry of the compiled rows (``nbr_<hash>`` of the source, numba's,
    llvmlite's and Python's versions; imports numba)."""
    import llvmlite
    import numba

    return "nbr_" + code_cache.digest([
        ROWS_SOURCE.encode(),
        repr(("rows", numba.__version__, llvmlite.__version__, sys.version)).encode()])


def rows_function():
    """The compiled ``rows``, once per process: from the verified disk cache, else compiled
    (and cached; in memory only when the cache cannot be used). Imports numba."""
    with _LOCK:
        if _FUNCTION:
            return _FUNCTION[0]
        import numba

        jit = None
        try:
            module = compiled_cache.load_module(rows_entry(), ROWS_SOURCE, {"np": np},
                                                what="the compiled rows")
            jit = None if module is None else compiled_cache.cached_jit(module, "rows")
        except (OSError, ValueError, ImportError, AttributeError):
            jit = None  # (any cache problem: a compile in memory)
        if jit is None:
            namespace = {"np": np}
            exec(compile(ROWS_SOURCE, "<dynalab numba rows>", "exec"), namespace)
            jit = numba.njit(namespace["rows"], error_model="numpy", cache=False)
        _FUNCTION[:] = [jit, False]
        return jit


def clear_rows() -> list:
    """Forget the compiled function (as a new process would start); returns it."""
    with _LOCK:
        kept = list(_FUNCTION)
        _FUNCTION.clear()
        return kept


_CONSTANTS: dict = {}


def row_constants(method, refine: int) -> tuple:
    """``frac, basis, kept, weights, w_last, quartic`` of ``rows`` for a method and refine:
    the interpolant's weights at the interior fractions by NumPy, as :mod:`.dense`
    computes them ((refine - 1, 5) for the quartic, (refine - 1, 4) for Hermite's h00,
    h10, h01, h11); the kept stages and their midpoint weights (quartic)."""
    key = (method.name, method.kernel, refine)
    if key not in _CONSTANTS:
        frac = refine_fractions(refine)
        s = frac[:-1]
        kept = stored_stages(method)
        quartic = method.kernel is dp5_quartic
        if quartic:
            basis = np.array(quartic_basis(s), dtype=float).reshape(len(s), 5)
            weights = np.array([DP5_MIDPOINT_WEIGHTS[j] for j in kept])
            w_last = float(DP5_MIDPOINT_WEIGHTS[-1])
        else:
            s2 = s * s
            s3 = s2 * s
            basis = np.stack((2 * s3 - 3 * s2 + 1, s3 - 2 * s2 + s, -2 * s3 + 3 * s2,
                              s3 - s2), axis=-1).reshape(len(s), 4)
            weights, w_last = np.zeros(1), 0.0
        _CONSTANTS[key] = (frac, np.ascontiguousarray(basis), np.array(kept, dtype=np.int64),
                           weights, w_last, quartic)
    return _CONSTANTS[key]


def refine_rows(method, table, t0, x0, k_last, refine: int):
    """``t_out, y_out`` of a run's packed steps ``table`` (m, width) with ``refine`` rows
    per step, as ``store.assemble_output`` makes them (see the module docstring for the
    bits). ``x0``, ``k_last``: float arrays (n,)."""
    if method.kernel not in (dp5_quartic, hermite_cubic):
        raise ValueError(  # dynalab's own call: ode45 and ode23 only
            f"no compiled rows for {method.name}")  # i18n: not translated (internal)
    jit = rows_function()
    out = jit(np.ascontiguousarray(table, dtype=float), x0.shape[0], float(t0),
              np.ascontiguousarray(x0, dtype=float), np.ascontiguousarray(k_last, dtype=float),
              int(refine), *row_constants(method, refine))
    after_first_rows()
    return out


def after_first_rows() -> None:
    """After a call of :func:`rows_function`'s function: tag the files numba wrote (once
    per process; numba has compiled or loaded it by then)."""
    if _FUNCTION and not _FUNCTION[1]:
        _FUNCTION[1] = True
        compiled_cache.after_first_call(_FUNCTION[0])
