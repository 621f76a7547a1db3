"""dynalab.solvers.kernel_ir: a kernel read once, for the inliner and the array compiler.

References: what each test kernel uses, read off its source by hand (the IR's facts); the
one-line refusals the module documents; and the kernel itself, called as it is: the
inlined scalar lines must give exactly ``kernel(x, u, c, math)`` and the array program
exactly ``kernel(x, u, c, numpy)`` (the same operations on the same operands, so equal
bit for bit), for every built-in model with a kernel and every example model file.
"""

from __future__ import annotations

import ast
import dataclasses
import math
import pathlib
import textwrap

import numpy as np
import pytest

from dynalab.models import get_model, list_models
from dynalab.solvers.array_kernel import ArrayKernel
from dynalab.solvers.array_kernel import NotCompilable as ArrayRefusal
from dynalab.solvers.inline import KernelInliner, NotInlinable
from dynalab.solvers.kernel_ir import KernelNames, NotCompilable, read_kernel
from dynalab.solvers.libm_arrays import array_lib
from dynalab.symbolic import load_model

EXAMPLES = pathlib.Path(__file__).resolve().parent.parent / "examples" / "models"


# -- kernels in each accepted form ---------------------------------------------------

def _forms_kernel(x, u, c, lib):
    """A docstring, then every statement form the IR accepts."""
    k, w = c                          # unpacking the constants
    a = b = x[0] * k                  # chained
    a += x[1]                         # augmented
    p, q = x[2], -x[3]                # tuple to tuple
    s = min(p, q) + max(p, q) + float(2) + abs(q)
    t = p if p > q else q             # comparison, conditional
    r = (p > 0.0 and q) or w          # and / or
    z = lib.sqrt(lib.fabs(p)) ** 2 - lib.atan2(p, q)
    return (a, b, s + t + r, z + u[0], 1.5)


def _writes_kernel(x, u, c, lib):
    x[0] = x[0] * c[0]                # writes its input
    x[1] += u[0]
    return [x[1], -x[0]]


def _written_state_kernel(x, u, c, lib):
    a = x[0] * 2.0                    # reads x[0] before it changes
    x[0] = x[1]                       # (not an alias of x[1]: a keeps the old x[0])
    return [a, x[0] + c[0]]


def _array_kernel(x, u, c, lib):
    k, = c
    a = x[2]                          # an alias of a state
    w = a * k
    w = w + x[0]                      # a local assigned twice
    z = lib.sin(x[0])                 # a local assigned once, returned
    return [x[1], x[1], w, z, -k * x[3] + u[0], 2.0 * 3.0]


class _Holder:
    @staticmethod
    def kernel(x, u, c, lib):         # indented source under a decorator
        return [x[1], -c[0] * lib.sin(x[0])]


ACCEPTED = {  # kernel, n, constants, names, lib functions, states read, writes states
    "forms": (_forms_kernel, 5, (0.7, 0.3), ("x", "u", "c", "lib"), {"sqrt", "fabs", "atan2"},
              {0, 1, 2, 3}, False),
    "writes": (_writes_kernel, 2, (0.7,), ("x", "u", "c", "lib"), set(), {0, 1}, True),
    "written-state": (_written_state_kernel, 2, (0.7,), ("x", "u", "c", "lib"), set(), {0, 1},
                      True),
    "array": (_array_kernel, 6, (0.7,), ("x", "u", "c", "lib"), {"sin"}, {0, 1, 2, 3}, False),
    "staticmethod": (_Holder.kernel, 2, (0.7,), ("x", "u", "c", "lib"), {"sin"}, {0, 1}, False),
}


@pytest.mark.parametrize("name", ACCEPTED)
def test_accepted_forms_are_read_with_their_facts(name):
    kernel, n, _, names, functions, states, writes = ACCEPTED[name]
    ir = read_kernel(kernel, n)
    assert ir.names == KernelNames(*names)
    assert ir.n == n and len(ir.results) == n
    assert ir.functions == functions
    assert ir.states_read == states
    assert ir.writes_states is writes


def test_the_ir_is_immutable_and_its_copies_are_free():
    ir = read_kernel(_forms_kernel, 5)
    with pytest.raises(dataclasses.FrozenInstanceError):
        ir.n = 4
    before = [ast.unparse(stmt) for stmt in ir.statements]
    statements, results = ir.fresh_trees()
    for stmt in statements:
        stmt.value = ast.Constant(0.0)
    results[0].id = "changed"
    assert [ast.unparse(stmt) for stmt in ir.statements] == before
    assert ast.unparse(ir.results[0]) == "a"
    assert len(before) == 8  # the docstring is not a statement


def test_a_generated_kernel_is_read_from_its_source():
    model = load_model(EXAMPLES / "spring_pendulum.toml")
    ir = read_kernel(type(model).kernel, 4)
    assert ir.names == KernelNames("_x", "_u", "_c", "_lib")
    assert ir.functions == {"sin", "cos"}
    assert ir.states_read == {0, 1, 2, 3}


# -- refused forms -------------------------------------------------------------------

def _from_source(text):
    def kernel(x, u, c, lib):
        raise AssertionError("only its source is read")

    kernel.__dynalab_source__ = textwrap.dedent(text)
    return kernel


REFUSED = [
    ("no-source", math.sin, 1, "kernel: no source to read"),
    ("syntax", _from_source("def kernel(x, u, c, lib:\n    return [1.0]\n"), 1,
     "kernel: its source does not parse on its own"),
    ("not-a-function", _from_source("kernel = 1\n"), 1, "kernel: must be a function definition"),
    ("three-parameters", _from_source("def kernel(x, u, c):\n    return [x[0]]\n"), 1,
     r"kernel: must take exactly four parameters \(x, u, c, lib\)"),
    ("varargs", _from_source("def kernel(x, u, c, lib, *more):\n    return [x[0]]\n"), 1,
     "kernel: must take exactly four parameters"),
    ("no-list", _from_source("def kernel(x, u, c, lib):\n    return x\n"), 1,
     r"kernel: must end with return \[dx0, dx1, \.\.\.\]"),
    ("if", _from_source("def kernel(x, u, c, lib):\n    if x[0]:\n        pass\n"
                        "    return [x[0]]\n"), 1,
     "kernel: only assignments may precede the return, got 'if x\\[0\\]:'"),
    ("length", _from_source("def kernel(x, u, c, lib):\n    return [x[0]]\n"), 2,
     r"kernel: returns 1 values, expected 2 \(one per state\)"),
    ("variable-index", _from_source("def kernel(x, u, c, lib):\n    i = 0\n"
                                    "    return [x[i], x[1]]\n"), 2,
     r"kernel: x must be indexed by a constant 0\.\.1, got 'x\[i\]'"),
    ("index-out-of-range", _from_source("def kernel(x, u, c, lib):\n    return [x[2], x[0]]\n"),
     2, r"kernel: x must be indexed by a constant 0\.\.1, got 'x\[2\]'"),
    ("negative-index", _from_source("def kernel(x, u, c, lib):\n    return [x[-1]]\n"), 1,
     r"kernel: x must be indexed by a constant 0\.\.0"),
    ("bare-x", _from_source("def kernel(x, u, c, lib):\n    a = x\n    return [a[0]]\n"), 1,
     r"kernel: x may be used only as x\[k\], got 'x'"),
    ("bare-lib", _from_source("def kernel(x, u, c, lib):\n    f = lib\n    return [x[0]]\n"), 1,
     "kernel: lib may be used only as lib.function"),
    ("unknown-function", _from_source("def kernel(x, u, c, lib):\n"
                                      "    return [lib.sinh2(x[0])]\n"), 1,
     "kernel: lib.sinh2 is not a function of math"),
    ("private-function", _from_source("def kernel(x, u, c, lib):\n"
                                      "    return [lib.__doc__]\n"), 1,
     "kernel: lib.__doc__ is not a function of math"),
    ("other-attribute", _from_source("def kernel(x, u, c, lib):\n    return [c.real]\n"), 1,
     "kernel: the only attributes are lib.<function>, got 'c.real'"),
    ("global", _from_source("def kernel(x, u, c, lib):\n    return [pi * x[0]]\n"), 1,
     r"kernel: 'pi' is read before it is assigned \(only x, u, c, lib, earlier locals and "
     r"abs, float, max, min\)"),
    ("read-before-assigned", _from_source("def kernel(x, u, c, lib):\n    a = b + 1.0\n"
                                          "    b = 2.0\n    return [a]\n"), 1,
     "kernel: 'b' is read before it is assigned"),
    ("augmented-unassigned", _from_source("def kernel(x, u, c, lib):\n    a += 1.0\n"
                                          "    return [a]\n"), 1,
     "kernel: 'a' is read before it is assigned"),
    ("assigns-parameter", _from_source("def kernel(x, u, c, lib):\n    c = 1.0\n"
                                       "    return [c]\n"), 1,
     "kernel: assigns to 'c', which must keep its meaning"),
    ("assigns-builtin", _from_source("def kernel(x, u, c, lib):\n    abs = 1.0\n"
                                     "    return [x[0]]\n"), 1,
     "kernel: assigns to 'abs', which must keep its meaning"),
    ("assigns-subscript", _from_source("def kernel(x, u, c, lib):\n    c[0] = 1.0\n"
                                       "    return [x[0]]\n"), 1,
     r"kernel: may assign to names and x\[k\] only, got 'c\[0\]'"),
    ("keyword", _from_source("def kernel(x, u, c, lib):\n    return [lib.log(x[0], base=2.0)]\n"),
     1, "kernel: calls take plain arguments, got 'lib.log"),
    ("starred", _from_source("def kernel(x, u, c, lib):\n    return [max(*c)]\n"), 1,
     r"kernel: calls take plain arguments, got 'max\(\*c\)'"),
    ("local-call", _from_source("def kernel(x, u, c, lib):\n    return [u(x[0])]\n"), 1,
     r"kernel: may call lib.<function> and abs, float, max, min only, got 'u\(x\[0\]\)'"),
    ("lambda", _from_source("def kernel(x, u, c, lib):\n    a = lambda: 1.0\n"
                                "    return [x[0]]\n"), 1,
     "holds Lambda, which kernels may not use"),
    ("comprehension", _from_source("def kernel(x, u, c, lib):\n"
                                   "    a = [v for v in c]\n    return [x[0]]\n"), 1,
     "holds ListComp, which kernels may not use"),
    ("string", _from_source("def kernel(x, u, c, lib):\n    a = 'text'\n    return [x[0]]\n"),
     1, "kernel: constants must be numbers, got 'text'"),
    ("bool", _from_source("def kernel(x, u, c, lib):\n    a = True\n    return [x[0]]\n"), 1,
     "kernel: constants must be numbers, got True"),
]


@pytest.mark.parametrize("case", REFUSED, ids=[case[0] for case in REFUSED])
def test_refused_forms_say_why_in_one_line(case):
    _, kernel, n, message = case
    with pytest.raises(NotCompilable, match=message) as caught:
        read_kernel(kernel, n)
    assert "\n" not in str(caught.value)
    # both compilers refuse it with the same words (under their old names too)
    for compiler, refusal in ((KernelInliner, NotInlinable), (ArrayKernel, ArrayRefusal)):
        arguments = (kernel, n) if compiler is KernelInliner else (kernel, n, np)
        with pytest.raises(refusal, match=message):
            compiler(*arguments)


ARRAY_REFUSED = [
    (_forms_kernel, 5, "kernel: only plain assignments .* are translated for arrays, "
                       "got 'a = b = x\\[0\\] \\* k'"),
    (_writes_kernel, 2, "kernel: only plain assignments .* got 'x\\[0\\] = x\\[0\\] \\* c\\[0\\]'"),
    (_from_source("def kernel(x, u, c, lib):\n    a = x[0]\n    a += 1.0\n    return [a]\n"),
     1, "kernel: only plain assignments .* got 'a \\+= 1.0'"),
    (_from_source("def kernel(x, u, c, lib):\n    return [x[0] ** 2]\n"), 1,
     "cannot translate 'x\\[0\\] \\*\\* 2'"),
    (_from_source("def kernel(x, u, c, lib):\n    return [min(x[0], 1.0)]\n"), 1,
     "cannot translate 'min\\(x\\[0\\], 1.0\\)'"),
]


@pytest.mark.parametrize("kernel, n, message", ARRAY_REFUSED)
def test_the_array_compiler_refuses_what_it_does_not_translate(kernel, n, message):
    read_kernel(kernel, n)  # a kernel the IR accepts (the inliner takes it)
    KernelInliner(kernel, n)
    with pytest.raises(NotCompilable, match=message):
        ArrayKernel(kernel, n, np)


# -- the compilers give the kernel's numbers -----------------------------------------

def _model_cases():
    cases = []
    for name, _ in list_models():
        model = get_model(name)
        if model.has_kernel:
            cases.append(pytest.param(model, id=name))
    for path in sorted(EXAMPLES.glob("*.toml")):
        model = load_model(path)
        assert model.has_kernel, path.name  # (every example file is kernel-ready)
        cases.append(pytest.param(model, id="file-" + path.stem))
    return cases


MODELS = _model_cases()


def inlined(kernel, n, time_varying_u, names_as_inputs):
    """The inliner's lines wrapped as ``f(t, z, c, u, ufun) -> list``, as the loop runs them."""
    inliner = KernelInliner(kernel, n)
    inputs = [f"z{m}" if names_as_inputs else f"z[{m}]" for m in range(n)]
    outputs = [f"out{m}" for m in range(n)]
    body = ([", ".join(f"z{m}" for m in range(n)) + ", = z"] if names_as_inputs else []) \
        + inliner.setup_lines(time_varying_u) \
        + inliner.stage_lines("t", inputs, outputs, time_varying_u) \
        + [f"return [{', '.join(outputs)}]"]
    source = "def f(t, z, __c, __u, ufun):\n" + "".join(f"    {line}\n" for line in body)
    namespace = {f"__lib_{name}": getattr(math, name) for name in dir(math)
                 if not name.startswith("_")}
    exec(source, namespace)
    return namespace["f"]


class NumpyUfuncs:
    """The sweep's ``lib`` (`libm_arrays.array_lib`: NumPy's function where it rounds as
    libm, else libm element by element), each exact NumPy function wrapped anew and marked
    as its own ufunc: the array compiler then calls it with an output buffer while the
    kernel on ``array_lib()`` allocates. (A NumPy function that does not round as libm,
    e.g. NumPy 1.24's SIMD sin on Debian 12, may round differently with an output buffer:
    the sweep never uses it so.)"""

    def __getattr__(self, name):
        chosen = getattr(array_lib(), name)
        ufunc = getattr(chosen, "ufunc", None)
        if ufunc is None:
            return chosen

        def call(*arrays):
            return ufunc(*arrays)

        call.ufunc = ufunc
        return call


def _random_point(model, rng, size=None):
    x = rng.uniform(-1.5, 1.5, (model.n_states,) + (() if size is None else (size,)))
    x[0] = np.abs(x[0]) + 0.5  # (a spring pendulum's length, a population)
    u = rng.uniform(-1.0, 1.0, (model.n_inputs,) + (() if size is None else (size,)))
    return x, u


def _check_inlined(kernel, n, c, x, u):
    expected = kernel(list(x), list(u), c, math)
    for time_varying in (False, True):
        for names in (False, True):
            f = inlined(kernel, n, time_varying, names)
            got = f(0.25, list(x), c, None if time_varying else tuple(u),
                    lambda t, s: list(u))
            np.testing.assert_array_equal(got, expected)


@pytest.mark.parametrize("model", MODELS)
def test_the_inlined_lines_give_the_kernels_numbers_on_floats(model):
    kernel = type(model).kernel
    c = tuple(float(v) for v in model.kernel_constants())
    rng = np.random.default_rng(15)
    for _ in range(20):
        x, u = _random_point(model, rng)
        _check_inlined(kernel, model.n_states, c, x.tolist(), u.tolist())


@pytest.mark.parametrize("name", ["forms", "writes", "written-state", "array", "staticmethod"])
def test_the_inlined_lines_give_each_accepted_forms_numbers(name):
    kernel, n, c = ACCEPTED[name][:3]
    rng = np.random.default_rng(3)
    for _ in range(20):
        x = rng.uniform(-2.0, 2.0, n).tolist()
        _check_inlined(kernel, n, c, x, [rng.uniform(-1.0, 1.0)])


@pytest.mark.parametrize("model", MODELS)
@pytest.mark.parametrize("uniform", [False, True], ids=["per-variant", "uniform-constants"])
def test_the_array_program_gives_the_kernels_numbers_on_arrays(model, uniform):
    kernel, n = type(model).kernel, model.n_states
    rng = np.random.default_rng(16)
    k = 129
    constants = [float(v) for v in model.kernel_constants()]
    x, u = _random_point(model, rng, k)
    if uniform:  # constants and inputs the same in every variant stay floats
        c, u = constants, [float(row[0]) for row in u]
    else:
        c, u = [v * (1.0 + 0.01 * rng.normal(size=k)) for v in constants], list(u)
    with np.errstate(all="ignore"):
        expected = np.array([np.broadcast_to(v, (k,)) for v in kernel(x, u, c, array_lib())])
        for lib in (array_lib(), NumpyUfuncs()):  # calls that allocate, calls into buffers
            out = np.full((n, k), np.nan)
            ArrayKernel(kernel, n, lib).bind(k)(x, u, c, out)
            np.testing.assert_array_equal(out, expected)


def test_the_array_program_gives_an_accepted_forms_numbers():
    rng = np.random.default_rng(5)
    x = rng.uniform(-2.0, 2.0, (6, 33))
    u, c = [rng.uniform(-1.0, 1.0, 33)], [0.7 + 0.01 * rng.normal(size=33)]
    expected = np.array([np.broadcast_to(v, (33,)) for v in _array_kernel(x, u, c, array_lib())])
    out = np.full((6, 33), np.nan)
    ArrayKernel(_array_kernel, 6, NumpyUfuncs()).bind(33)(x, u, c, out)
    np.testing.assert_array_equal(out, expected)
