"""Array arithmetic that rounds as the scalar loop's Python floats do (``dynalab.sweep``).

A sweep variant must equal its single run bit for bit (``tests/test_sweep_bitwise.py``):
the single run computes with Python floats and the C library's functions, the sweep
with NumPy arrays. Here are the two places where NumPy may round otherwise, made to
round alike: the ``lib`` functions of the kernels (:class:`LibmArrays`: NumPy's where it
equals libm, else libm element by element) and the stage sums (:func:`combine`: each
product and each sum rounded on its own, in the scalar loop's order). The step law's
power is :func:`dynalab.solvers.step_control.pow_libm`.
"""

from __future__ import annotations

import math

import numpy as np

from .. import mathfunctions

__all__ = ["LibmArrays", "array_lib", "combine", "einsum_rounds_each_product"]


class LibmArrays:
    """``lib`` for the kernels on arrays, with the C library's transcendental functions.

    Some NumPy builds (e.g. NumPy 1.24 on Debian 12) vectorise sin, cos, exp, ... with
    their own algorithms, which differ from ``math`` in the last bit; the kernel then
    gives slightly different numbers for a variant than its single run does, and a
    sensitive run (a pendulum falling over) amplifies that. Each function is checked
    against ``math`` on a sample of its domain when first used; where NumPy disagrees,
    it is computed element by element with ``math``.
    """

    def __init__(self):
        for name in ("abs", "minimum", "maximum", "where", "pi", "e"):
            setattr(self, name, getattr(np, name))

    @staticmethod
    def _sample(name):
        wide = np.linspace(-7.0, 7.0, 997)
        record = mathfunctions.get(name)
        domain = "real" if record is None else record.domain
        if domain == "positive":
            return (np.abs(wide) + 0.01,)
        if domain == "open unit":
            return (np.linspace(-0.999, 0.999, 997),)
        if domain == "from one":
            return (np.abs(wide) + 1.0,)
        if domain == "above minus one":
            return (np.linspace(-0.99, 7.0, 997),)
        if domain == "pair":
            return wide, 0.3 - 0.7 * wide[::-1]
        if domain == "power":
            return np.abs(wide) + 0.01, np.round(wide[::-1] / 2.0)  # (integer exponents too)
        return (wide,)

    @staticmethod
    def _numpy_function(name):
        """NumPy's function for the math function `name` (the table's, else NumPy's own
        of that name)."""
        record = mathfunctions.get(name)
        return getattr(np, name) if record is None else record.numpy

    def __getattr__(self, name):
        fn = getattr(math, name, None)
        if name.startswith("_") or not callable(fn):
            return getattr(np, name)
        vectorised = self._numpy_function(name)
        sample = self._sample(name)
        reference = np.array([fn(*args) for args in zip(*[a.tolist() for a in sample])])
        if np.array_equal(vectorised(*sample), reference):
            def chosen(*arrays, fn=fn, vectorised=vectorised):
                if all(type(a) is float for a in arrays):  # a constant: as its single run
                    return fn(*arrays)
                return vectorised(*arrays)
            chosen.ufunc = vectorised  # (array_kernel calls it with an out buffer)
        else:
            def safe(*args, fn=fn):
                try:
                    return fn(*args)
                except (ValueError, OverflowError):  # where NumPy gives nan or inf
                    return math.nan
            def chosen(*arrays, fn=safe):
                arrays = np.broadcast_arrays(*[np.asarray(a, dtype=float) for a in arrays])
                values = [fn(*args) for args in zip(*[a.ravel().tolist() for a in arrays])]
                return np.array(values, dtype=float).reshape(arrays[0].shape)
        setattr(self, name, chosen)  # once: later lookups find the attribute
        return chosen


_LIB = None


def array_lib() -> LibmArrays:
    """The one :class:`LibmArrays` of the process (its checks are made once)."""
    global _LIB
    if _LIB is None:
        _LIB = LibmArrays()
    return _LIB


def combine(x, K, coefs, count, out=None, multiply_add=False):
    """``x + (K0*(dt*w0) + K1*(dt*w1) + ...)`` over the first ``count`` stages.

    ``coefs``: ``dt * w_j`` per stage and variant, shape (count, k). The same products,
    summed in the same order (stage after stage), as the scalar loop, each product and
    each sum rounded on its own. einsum's sum of products runs over the stage index
    sequentially, but on some builds it fuses each multiply-add (NumPy on aarch64: one
    rounding for ``acc + a*b``, issue 20); there each product is made by ``multiply`` and
    added by ``add`` instead (`einsum_rounds_each_product`). A zero weight adds exactly
    0 (the scalar loop leaves the term out). ``multiply_add``: take ``multiply`` and
    ``add`` even where einsum would do (the same numbers; what fusing builds run).
    """
    if count == 1:  # (einsum's setup costs more than this product)
        acc = np.multiply(K[0], coefs[0], out=out)
    elif not multiply_add and einsum_rounds_each_product():
        acc = np.einsum("jk,jnk->nk", coefs, K[:count], out=out)
    else:
        products = np.multiply(K[:count], coefs[:, None, :])
        acc = np.add(products[0], products[1], out=out)
        for j in range(2, count):
            acc += products[j]
    acc += x  # x + acc: addition commutes exactly in IEEE arithmetic
    return acc


_EINSUM_SEPARATE: list = []


def einsum_rounds_each_product() -> bool:
    """Whether ``einsum("jk,jnk->nk", ...)`` rounds each product before adding it, as
    Python floats do (checked once, with operands laid out as the loop's, on the widths
    that take its vector loop and its scalar remainder).

    ``-1*1 + a*b`` with a = 1 + 2^-52, b = 1 - 2^-52: rounded, a*b = 1 - 2^-104 is 1 and
    the sum 0; a fused multiply-add keeps the exact product and gives -2^-104.
    """
    if not _EINSUM_SEPARATE:
        a, b = 1.0 + 2.0 ** -52, 1.0 - 2.0 ** -52
        separate = True
        for k in (1, 2, 3, 5, 8, 17, 64, 1001):
            for n in (1, 3):
                W = np.empty((4, n, k))
                W[1], W[2], W[3] = -1.0, b, 2.0
                coefs = np.array([np.full(k, 1.0), np.full(k, a), np.full(k, 0.0)])
                out = np.empty((n, k))
                for count in (2, 3):
                    got = np.einsum("jk,jnk->nk", coefs[:count], W[1:1 + count], out=out)
                    separate = separate and not np.any(got)  # (0.0 = -0.0: signs don't matter here)
        _EINSUM_SEPARATE.append(separate)
    return _EINSUM_SEPARATE[0]
