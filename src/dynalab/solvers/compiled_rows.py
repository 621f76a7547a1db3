"""The Refine rows of a compiled run, computed by compiled code (issue 19, slice 5, step 1).

``store.assemble_output`` makes a run's rows from its packed steps with NumPy: for the
SCARA paper run that costs 36-48 us, three times the compiled loop itself. Here the same
rows come from one numba function over the packed steps (``rows``), about 5 us.

Same numbers, but for the last bits of the interior rows of ``ode45``:

* the times, the rows at the step ends (the steps' own states) and every row of a Hermite
  interpolant (``ode23``) are computed by the same operations in the same order as
  NumPy's, so they are equal bit for bit;
* the interior rows of the Dormand-Prince quartic are sums of five products (and the
  midpoint's sum of seven) that NumPy leaves to BLAS's ``matmul``, whose order of
  additions (and use of FMA) is the BLAS build's choice. Here they are added in their
  natural order, so they can differ in the last bits: measured, at most 2.9e-15 relative
  on the paper's SCARA run (``docs/compiled-loop-design.md``, "Slice 5"), within the
  issue's 1e-13.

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

__all__ = ["ROWS_SOURCE", "rows_entry", "rows_function", "refine_rows", "clear_rows"]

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
    for c in range(n):
        y_out[0, c] = x0[c]
    t_old = t0
    inner = refine - 1
    for i in range(m):
        t_new = table[i, 0]
        h = t_new - t_old
        base = 1 + i * refine
        for q in range(inner):
            t_out[base + q] = h * frac[q] + t_old
        t_out[base + inner] = t_new
        for c in range(n):
            x_old = table[i - 1, 1 + c] if i > 0 else x0[c]
            x_new = table[i, 1 + c]
            k0 = table[i, 1 + n + c]
            k_end = table[i + 1, 1 + n + c] if i + 1 < m else k_last[c]
            if quartic:
                acc = 0.0
                for slot in range(kept.shape[0]):
                    acc += weights[slot] * table[i, 1 + n + slot * n + c]
                acc += w_last * k_end
                u_half = x_old + (h / 2) * acc
                v1 = h * k0
                v4 = h * k_end
                for q in range(inner):
                    y_out[base + q, c] = (basis[q, 0] * x_old + basis[q, 1] * v1
                                          + basis[q, 2] * u_half + basis[q, 3] * x_new
                                          + basis[q, 4] * v4)
            else:
                v1 = h * k0
                v4 = h * k_end
                for q in range(inner):
                    y_out[base + q, c] = (basis[q, 0] * x_old + basis[q, 1] * v1
                                          + basis[q, 2] * x_new + basis[q, 3] * v4)
            y_out[base + inner, c] = x_new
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


def _constants(method, refine: int) -> tuple:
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
              int(refine), *_constants(method, refine))
    if not _FUNCTION[1]:  # (numba has compiled or loaded it now: tag what it wrote, once)
        _FUNCTION[1] = True
        compiled_cache.after_first_call(jit)
    return out
