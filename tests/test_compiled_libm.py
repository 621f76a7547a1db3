"""The compiled kernel's arithmetic equals Python's, bit for bit, on seeded samples.

Reference: the kernel called in Python (``lib = math``: CPython's floats and libm). The
compiled side is the kernel as :class:`dynalab.solvers.numba_kernel.NumbaInliner` writes it
for the compiled loop, under ``numba.njit`` (one compile for all of them): every math
function a kernel may call, ``**`` with integer and float exponents (numba's own ``**``
and LLVM's folds differ from Python by up to 4 ulp: the rewrite to libm's ``pow`` is what
is tested) and ``lib.pow``. ``lib.hypot`` is refused (CPython's ``math.hypot`` is its own
algorithm: libm's differed on 16 of 4000 of these samples), as are the forms that could hide
a failed evaluation.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from dynalab import mathfunctions
from dynalab.solvers.kernel_ir import NotCompilable
from dynalab.solvers.numba_kernel import NumbaInliner, module_globals
from helpers import require_numba


def libm_kernel(x, u, c, lib):
    p = x[0]          # in (0.05, 4): every function's domain
    s = x[1]          # in (-0.99, 0.99)
    g = x[2]          # in (1.01, 30)
    w = x[3]          # in (-30, 30)
    return [lib.sin(w), lib.cos(w), lib.tan(s), lib.asin(s), lib.acos(s), lib.atan(w),
            lib.atan2(w, p), lib.sinh(s * 5), lib.cosh(s * 5), lib.tanh(w), lib.asinh(w),
            lib.acosh(g), lib.atanh(s), lib.exp(s * 20), lib.log(p), lib.log10(g),
            lib.log2(p), lib.expm1(s), lib.log1p(s), lib.sqrt(p), lib.copysign(p, w),
            p ** 2, p ** 2.0, p ** 0.5, p ** 3, p ** 7, w ** -2, p ** (1 / 6),
            p ** 0.25, p ** 3.0, lib.pow(p, 2.0), lib.pow(w, 3.0), g ** p, c[0] * u[0] + w]


N = 34
#: Every function of mathfunctions' kernel list is in libm_kernel (so a new one is tested).
USED = {"sin", "cos", "tan", "asin", "acos", "atan", "atan2", "sinh", "cosh", "tanh", "asinh",
        "acosh", "atanh", "exp", "log", "log10", "log2", "expm1", "log1p", "sqrt", "copysign",
        "hypot"}  # (hypot: refused, below)


def test_every_kernel_function_is_sampled():
    assert set(mathfunctions.names("kernel")) <= USED


def _samples(rows=4000, seed=19):
    rng = np.random.default_rng(seed)
    x = np.zeros((rows, N))
    x[:, 0] = rng.uniform(0.05, 4.0, rows)
    x[:, 1] = rng.uniform(-0.99, 0.99, rows)
    x[:, 2] = rng.uniform(1.01, 30.0, rows)
    x[:, 3] = rng.uniform(-30.0, 30.0, rows)
    return x


def _compiled_kernel(kernel, n):
    """``run(X, c, u) -> Y``: the compiled kernel on each row of X (one njit compile)."""
    numba = require_numba()
    inliner = NumbaInliner(kernel, n)
    inputs, outputs = [f"i{m}" for m in range(n)], [f"o{m}" for m in range(n)]
    body = inliner.setup_lines(False) + inliner.stage_lines("0.0", inputs, outputs, False)
    lines = ["def run(X, __c, __u):", "    Y = np.empty_like(X)",
             "    for r in range(X.shape[0]):"]
    lines += [f"        i{m} = X[r, {m}]" for m in range(n)]
    lines += ["        " + line for line in body]
    lines += [f"        Y[r, {m}] = o{m}" for m in range(n)]
    lines.append("    return Y")
    namespace = module_globals()
    exec("\n".join(lines), namespace)
    return numba.njit(namespace["run"], error_model="numpy")


def test_compiled_kernel_equals_python():
    run = _compiled_kernel(libm_kernel, N)
    x = _samples()
    got = run(x, (1.5,), (2.0,))
    want = np.array([libm_kernel(row.tolist(), [2.0], [1.5], math) for row in x])
    unequal = [(j, int(np.count_nonzero(got[:, j] != want[:, j]))) for j in range(N)
               if not np.array_equal(got[:, j], want[:, j])]
    assert not unequal, f"(result, values not bit-equal): {unequal}"


def kernel_with_min(x, u, c, lib):
    return [-min(1.0, lib.sqrt(x[0]))]


def kernel_with_condition(x, u, c, lib):
    return [x[0] if x[0] > 0 else -x[0]]


def kernel_with_hypot(x, u, c, lib):
    return [lib.hypot(x[0], 1.0)]


@pytest.mark.parametrize("kernel", [kernel_with_min, kernel_with_condition, kernel_with_hypot])
def test_kernels_compiled_code_cannot_run_as_python_are_refused(kernel):
    # (Python fails such an attempt by its exception; compiled code sees IEEE values only)
    with pytest.raises(NotCompilable):
        NumbaInliner(kernel, 1)
