"""Where does a vectorised sweep round differently from its single runs? (issue 20)

Run on the platform in question (e.g. inside the arm64 stand-in):

    python benchmarks/diagnose_sweep_rounding.py

It checks, on the operands a real sweep sees, each piece of the sweep's arithmetic
against the scalar (Python float) arithmetic of the single runs, and prints the first
element that differs, with both results in hex:

1. the derived SCARA's kernel, statement by statement: the compiled array kernel
   (solvers/array_kernel.py) and the plain kernel on arrays, vs the kernel on floats
   with ``math``;
2. ``lib`` functions (NumPy's sin, cos, ...) vs ``math`` on the states of a run;
3. the stage sums (einsum, and ``libm_arrays.combine`` as it is now) vs the scalar loop's
   ``x + (k0*A0 + k1*A1 + ...)``, on random and on real operands.
"""

from __future__ import annotations

import ast
import math
import platform
import sys
import textwrap
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent / "tests"))

import dynalab  # noqa: E402
from dynalab.solvers import libm_arrays  # noqa: E402
from dynalab.solvers.array_kernel import ArrayKernel  # noqa: E402
from dynalab.solvers.ode45 import ODE45  # noqa: E402


def h(v):
    return float(v).hex()


def first_difference(name, got, want):
    got, want = np.asarray(got, dtype=float), np.asarray(want, dtype=float)
    same = (got == want) | (np.isnan(got) & np.isnan(want))
    if same.all():
        print(f"  {name}: all {same.size} agree")
        return None
    j = int(np.flatnonzero(~same.ravel())[0])
    print(f"  {name}: {int((~same).sum())} of {same.size} differ; first at flat index {j}: "
          f"array {h(got.ravel()[j])} vs scalar {h(want.ravel()[j])}")
    return j


def kernel_statements(model, X, U, C):
    """Execute the kernel body statement by statement on arrays (lib = the sweep's lib)
    and column by column on floats (lib = math); report the first name that differs."""
    kernel = type(model).kernel
    func = ast.parse(textwrap.dedent(kernel.__dynalab_source__)).body[0]
    xn, un, cn, libn = [a.arg for a in func.args.args]
    body = [s for s in func.body if not (isinstance(s, ast.Expr))]
    lib = libm_arrays.array_lib()
    k = X.shape[1]
    arr_ns = {xn: X, un: [u for u in U], cn: [c for c in C], libn: lib}
    col_ns = [{xn: X[:, j].tolist(), un: [u[j] for u in U], cn: [c[j] for c in C], libn: math}
              for j in range(k)]
    for stmt in body:
        if isinstance(stmt, ast.Return):
            break
        code = compile(ast.Module([stmt], []), "<kernel>", "exec")
        exec(code, {}, arr_ns)
        for ns in col_ns:
            exec(code, {}, ns)
        for target in ast.walk(stmt.targets[0]):
            if not isinstance(target, ast.Name):
                continue
            name = target.id
            a = np.broadcast_to(np.asarray(arr_ns[name], dtype=float), (k,))
            s = np.array([ns[name] for ns in col_ns], dtype=float)
            j = first_difference(f"{ast.unparse(stmt)}", a, s)
            if j is not None:
                print("    operands at that element:")
                for node in ast.walk(stmt.value):
                    if isinstance(node, ast.Name) and node.id in col_ns[j] and node.id != libn \
                            and isinstance(col_ns[j][node.id], float):
                        print(f"      {node.id} = {h(col_ns[j][node.id])} ({col_ns[j][node.id]!r})")
                return name
    print("  every statement of the kernel body agrees")
    return None


def main():
    print("platform", platform.machine(), "python", sys.version.split()[0], "numpy", np.__version__)
    try:
        cfg = np.show_config(mode="dicts")
        print("SIMD baseline", cfg["SIMD Extensions"]["baseline"],
              "found", cfg["SIMD Extensions"]["found"])
    except Exception:
        pass
    from test_symbolic import derived_scara

    model = derived_scara()
    kernel = type(model).kernel
    n = model.n_states
    rng = np.random.default_rng(20)

    # -- 1. the kernel on arrays vs on floats -------------------------------------------
    print("\n1. derived SCARA kernel, random states (k = 400)")
    k = 400
    X = rng.uniform(-3, 3, (n, k))
    U = list(rng.uniform(-5, 5, (model.n_inputs, k)))
    C = [np.full(k, float(v)) for v in model.kernel_constants()]
    scalar = np.array([kernel(X[:, j].tolist(), [u[j] for u in U], [c[j] for c in C], math)
                       for j in range(k)]).T
    lib = libm_arrays.array_lib()
    plain = np.array(kernel(X, U, C, lib), dtype=float)
    compiled = ArrayKernel(kernel, n, lib).bind(k)(X, U, C, np.empty((n, k)))
    first_difference("plain kernel on arrays vs floats", plain, scalar)
    first_difference("compiled array kernel vs floats", compiled, scalar)
    kernel_statements(model, X, U, C)

    # -- 2. lib functions on the states of a run -----------------------------------------
    print("\n2. NumPy's functions vs math, on the sample of libm_arrays.LibmArrays and on run states")
    run = dynalab.simulate(model, (0, 10), u=[3.0, 2.0, 0.0, 30.0])
    states = np.unique(run.x.ravel())
    for name in ("sin", "cos"):
        fn, ufunc = getattr(math, name), getattr(np, name)
        sample = libm_arrays.LibmArrays._sample(name)[0]
        for label, v in (("sample", sample), ("run states", states),
                         ("uniform(-4, 4)", rng.uniform(-4, 4, 100000))):
            j = first_difference(f"np.{name} on {label} ({v.size})", ufunc(v),
                                 [fn(e) for e in v.tolist()])
            if j is not None:
                print(f"    input {h(v.ravel()[j])} ({v.ravel()[j]!r})")
        print(f"  sweep lib.{name} is", "NumPy's ufunc" if hasattr(getattr(lib, name), "ufunc")
              else "math element by element")

    # -- 3. the stage sums -------------------------------------------------------------
    print("\n3. stage sums: einsum (before issue 20) and libm_arrays.combine vs the scalar loop's order")
    pair = ODE45.pair
    s = pair.stages
    for count in range(2, s + 1):
        w = pair.a[count, :count] if count < s else pair.b_hat[:s]
        kk = 1000
        dt = rng.uniform(1e-3, 0.1, kk)
        K = rng.uniform(-50, 50, (count, n, kk))
        x = rng.uniform(-3, 3, (n, kk))
        coefs = np.multiply.outer(w, dt)
        raw_sums = np.einsum("jk,jnk->nk", coefs, K)  # contiguous, as the loop's operands
        einsum = raw_sums + x  # the stage sum before issue 20
        got = libm_arrays.combine(x, K, coefs, count)
        want = np.empty((n, kk))
        for m in range(n):
            for j in range(kk):
                acc = None
                for i in range(count):
                    if w[i] != 0:
                        term = K[i, m, j] * (dt[j] * w[i])
                        acc = term if acc is None else acc + term
                want[m, j] = x[m, j] + acc
        first_difference(f"libm_arrays.combine over {count} stages (as shipped: "
                         f"{'einsum' if libm_arrays.einsum_rounds_each_product() else 'multiply, add'})",
                         got, want)
        jj = first_difference(f"einsum over {count} stages", einsum, want)
        if jj is not None:
            m, j = divmod(jj, kk)
            terms = [(float(K[i, m, j]), float(coefs[i, j])) for i in range(count)]
            print("    x =", h(x[m, j]), " (K_i, dt*w_i):", [(h(a), h(b)) for a, b in terms])
            # the sum alone (without x), from einsum, rounded term by term, and fused:
            # each exact product added to the running sum with one rounding (Fraction)
            from fractions import Fraction
            raw = raw_sums[m, j]
            # the same element alone, as strided views: einsum takes another inner loop
            alone = np.einsum("jk,jnk->nk", coefs[:, j:j + 1], K[:, m:m + 1, j:j + 1])[0, 0]
            separate = fused = None
            for i, (a, b) in enumerate(terms):
                if w[i] == 0:
                    continue
                separate = a * b if separate is None else separate + a * b
                fused = a * b if fused is None else float(Fraction(fused) + Fraction(a) * Fraction(b))
            print(f"    sum of products: einsum {h(raw)}, separate roundings {h(separate)}, "
                  f"fused multiply-adds {h(fused)}; einsum on strided 1-element views {h(alone)}")
    a, b = 1.0 + 2.0 ** -52, 1.0 - 2.0 ** -52
    for kk in (1, 7, 1000):
        coefs = np.array([np.full(kk, 1.0), np.full(kk, a)])
        K = np.array([np.full((n, kk), -1.0), np.full((n, kk), b)])
        probe = np.einsum("jk,jnk->nk", coefs, K)
        print(f"  probe -1*1 + a*b, a = 1+2^-52, b = 1-2^-52, k = {kk}: {h(probe[0, 0])} "
              f"(separate roundings give {h(-1.0 + a * b)}, a fused multiply-add "
              f"{h(-2.0 ** -104)})")


if __name__ == "__main__":
    main()
