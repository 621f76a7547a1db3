"""dynalab.solvers.array_kernel: a kernel compiled for arrays gives the plain kernel's numbers.

Reference: the same kernel called as it is on the same arrays (the ufuncs are the same,
so the values must be equal bit for bit), for the built-in and derived kernels and for
kernels written to stress the buffer reuse (aliases, reassignment, swaps, results that
are inputs or constants).
"""

from __future__ import annotations

import numpy as np
import pytest

from dynalab.solvers.libm_arrays import array_lib
from dynalab.models import FurutaPendulum, Scara
from dynalab.solvers.array_kernel import ArrayKernel, NotCompilable
from helpers import DERIVED_MODELS as MODELS
from helpers import DerivedKernelCase
from helpers import edge_kernel as _edge_kernel
from helpers import kernel_writing_x as _kernel_writing_x


def _aliases_kernel(x, u, c, lib):
    k, w = c
    a = x[0] * k
    b = a                      # an alias: a's buffer must live while b does
    a = a + x[1]               # a reassigned from itself
    a, b = b, a                # a swap
    s = lib.sin(b) * lib.cos(a) - abs(x[2])
    t = s
    s = -s / (w + 1.0)
    return [t, s, a * b + u[0], 2.0 * 3.0, x[0]]


def _power_kernel(x, u, c, lib):
    return [x[0] ** 2, x[1]]


CASES = [(Scara.kernel, 8, Scara().kernel_constants(), 4),
         (FurutaPendulum.kernel, 4, FurutaPendulum(b0=0.1).kernel_constants(), 1),
         (FurutaPendulum.kernel, 4, FurutaPendulum(full=True, b1=0.2).kernel_constants(), 1),
         (_edge_kernel, 6, (0.7,), 1),
         (_aliases_kernel, 5, (0.7, 0.3), 1)]
CASES += [DerivedKernelCase(factory) for factory, _ in MODELS.values()]  # made at test time


@pytest.mark.parametrize("case", CASES, ids=["scara", "furuta", "furuta-full", "edge", "aliases",
                                             *("derived-" + name for name in MODELS)])
@pytest.mark.parametrize("uniform", [False, True], ids=["per-variant", "uniform-constants"])
def test_compiled_kernel_gives_the_plain_kernels_numbers(case, uniform):
    kernel, n, constants, n_inputs = case
    lib = array_lib()
    rng = np.random.default_rng(11)
    k = 257
    x = rng.normal(size=(n, k))
    x[0] = np.abs(x[0]) + 0.5  # (the spring pendulum's length)
    u = [rng.normal(size=k) for _ in range(n_inputs)]
    if uniform:  # constants and inputs the same in every variant stay floats
        c = [float(v) for v in constants]
        u = [float(v[0]) for v in u]
    else:
        c = [float(v) * (1 + 0.01 * rng.normal(size=k)) for v in constants]
    compiled = ArrayKernel(kernel, n, lib)
    out = np.full((n, k), np.nan)
    compiled.bind(k)(x, u, c, out)
    expected = np.array([np.broadcast_to(v, (k,)) for v in kernel(x, u, c, lib)])
    np.testing.assert_array_equal(out, expected)
    # a second call on other values reuses the buffers
    x2 = rng.normal(size=(n, k))
    x2[0] = np.abs(x2[0]) + 0.5
    compiled.bind(k)(x2, u, c, out)
    np.testing.assert_array_equal(out, np.array([np.broadcast_to(v, (k,))
                                                 for v in kernel(x2, u, c, lib)]))


def test_buffers_are_reused():
    compiled = ArrayKernel(Scara.kernel, 8, array_lib())
    assert compiled.source.count("_f_") > 30       # some 40 operations...
    assert "T11" not in compiled.source            # ...in about ten buffers


@pytest.mark.parametrize("kernel", [_kernel_writing_x, _power_kernel],
                         ids=["_kernel_writing_x", "_power_kernel"])  # the ids of before
def test_what_is_not_translated_is_refused(kernel):
    with pytest.raises(NotCompilable):
        ArrayKernel(kernel, 2, array_lib())
