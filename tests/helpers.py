"""Helpers shared by test modules (not a test file): test modules import from here, never
from one another or from ``conftest.py``.

* wall-clock bounds: :data:`TIME_FACTOR`, :func:`seconds`;
* models derived from a Lagrangian, written here independently of dynalab's built-in
  models and built once per test run (:func:`derived_scara`, :func:`derived_furuta`,
  :func:`derived_double_pendulum`, :data:`DERIVED_MODELS`; sympy is imported only by them);
* kernels the inliner treats apart (:func:`edge_kernel`, :func:`kernel_writing_x`) and
  the kernels of derived models, made at test time (:class:`DerivedKernelCase`);
* Octave/MATLAB export: :func:`export_and_run`, :func:`assert_plain_matlab`,
  :func:`dynalab_run`;
* the paper's SCARA in Octave (:func:`scara_octave_rhs`, :data:`SCARA_TAU`);
* the compiled backend's tests: :func:`require_numba` (skip, or fail under
  ``DYNALAB_REQUIRE_NUMBA=1``).
"""

from __future__ import annotations

import contextlib
import functools
import os
import pathlib
import re
import subprocess

import octave

#: Wall-clock bounds in tests are multiplied by this (``DYNALAB_TEST_TIME_FACTOR``): the arm64
#: stand-in runs under emulation, 10-30x slower than this machine, and the bounds there
#: prove "no hang", not speed.
TIME_FACTOR = float(os.environ.get("DYNALAB_TEST_TIME_FACTOR", "1") or 1)

EXAMPLES = pathlib.Path(__file__).resolve().parent.parent / "examples" / "models"


def seconds(bound: float) -> float:
    """A wall-clock bound of a test, scaled for slow (emulated) machines."""
    return bound * TIME_FACTOR


# --------------------------------------------------------------------- derived models (sympy)


def time_derivative(f):
    """d/dt of a sympy expression or matrix of ``dynamicsymbols`` (time is theirs)."""
    from sympy.physics.mechanics import dynamicsymbols

    return f.diff(dynamicsymbols._t)


def sum_of_squares(v):
    """The squared length of a sympy vector."""
    return sum(c**2 for c in v)


def parameter_symbols(model) -> dict:
    """A sympy symbol per parameter of a built-in model, with the domain of its Parameter."""
    import sympy as sp

    return {p.name: sp.Symbol(p.name, **({p.domain: True} if p.domain != "real" else {}))
            for p in model.parameters}


@functools.lru_cache(maxsize=None)
def derived_scara():
    """SCARA from planar kinematics: link CoMs, the joint-3 axis carries m3 + m4, m4 slides up."""
    import sympy as sp
    from sympy.physics.mechanics import dynamicsymbols

    from dynalab.models import Scara
    from dynalab.symbolic import from_lagrangian

    _d, _sq = time_derivative, sum_of_squares
    q = dynamicsymbols("q1:5")
    q1, q2, q3, q4 = q
    dq = [_d(v) for v in q]
    P = parameter_symbols(Scara())
    S = lambda k: P[k]  # noqa: E731
    c1 = sp.Matrix([S("lc1") * sp.cos(q1), S("lc1") * sp.sin(q1)])
    c2 = sp.Matrix([S("l1") * sp.cos(q1) + S("lc2") * sp.cos(q1 + q2),
                    S("l1") * sp.sin(q1) + S("lc2") * sp.sin(q1 + q2)])
    c3 = sp.Matrix([S("l1") * sp.cos(q1) + S("l2") * sp.cos(q1 + q2),
                    S("l1") * sp.sin(q1) + S("l2") * sp.sin(q1 + q2)])
    T = (S("m1") * _sq(_d(c1)) / 2 + S("I1") * dq[0] ** 2 / 2
         + S("m2") * _sq(_d(c2)) / 2 + S("I2") * (dq[0] + dq[1]) ** 2 / 2
         + (S("m3") + S("m4")) * _sq(_d(c3)) / 2 + (S("I3") + S("I4")) * (dq[0] + dq[1] + dq[2]) ** 2 / 2
         + S("m4") * dq[3] ** 2 / 2)
    V = S("m4") * S("g") * q4
    R = sum(S(f"B{i + 1}") * dq[i] ** 2 for i in range(4)) / 2
    tau = sp.symbols("tau1:5")
    params = {P[k]: v for k, v in Scara().params.items()}
    return from_lagrangian(T - V, q, params=params, inputs=tau, forces=list(tau), dissipation=R,
                           name="scara_derived", coordinate_units=("rad", "rad", "rad", "m"),
                           input_units=("N m", "N m", "N m", "N"))


@functools.lru_cache(maxsize=None)
def derived_furuta(full: bool):
    """Furuta pendulum as a 3-D rigid body: R = Rz(th0) Rx(-th1), pendulum along body z."""
    import sympy as sp
    from sympy.physics.mechanics import dynamicsymbols

    from dynalab.models import FurutaPendulum
    from dynalab.symbolic import from_lagrangian

    _d, _sq = time_derivative, sum_of_squares
    th0, th1 = q = dynamicsymbols("th0 th1")
    P = parameter_symbols(FurutaPendulum())
    c0, s0 = sp.cos(th0), sp.sin(th0)
    Rz = sp.Matrix([[c0, -s0, 0], [s0, c0, 0], [0, 0, 1]])
    Rx = sp.Matrix([[1, 0, 0], [0, sp.cos(-th1), -sp.sin(-th1)], [0, sp.sin(-th1), sp.cos(-th1)]])
    R = Rz * Rx
    com = sp.Matrix([P["L0"] * c0, P["L0"] * s0, 0]) + P["l1"] * R[:, 2]
    Wb = R.T * _d(R)  # body angular velocity, skew-symmetric form
    w = sp.Matrix([Wb[2, 1], Wb[0, 2], Wb[1, 0]])
    Ib = sp.diag(P["I1"], P["I1"] if full else 0, 0)  # slender pendulum
    T = P["I0"] * _d(th0) ** 2 / 2 + P["m1"] * _sq(_d(com)) / 2 + (w.T * Ib * w)[0, 0] / 2
    V = P["m1"] * P["g"] * (com[2] - P["l1"])  # zero upright, as the built-in model
    R_ = (P["b0"] * _d(th0) ** 2 + P["b1"] * _d(th1) ** 2) / 2
    tau = sp.Symbol("tau")
    return from_lagrangian(T - V, q, params={P[k]: v for k, v in FurutaPendulum().params.items()},
                           inputs=[tau], forces={th0: tau}, dissipation=R_, name="furuta_derived")


@functools.lru_cache(maxsize=None)
def derived_double_pendulum():
    """The planar double pendulum (point masses) from its Lagrangian."""
    import sympy as sp
    from sympy.physics.mechanics import dynamicsymbols

    from dynalab.symbolic import from_lagrangian

    _d, _sq = time_derivative, sum_of_squares
    th1, th2 = q = dynamicsymbols("th1 th2")
    m1, m2, l1, l2, g = sp.symbols("m1 m2 l1 l2 g", positive=True)
    p1 = sp.Matrix([l1 * sp.sin(th1), -l1 * sp.cos(th1)])
    p2 = p1 + sp.Matrix([l2 * sp.sin(th2), -l2 * sp.cos(th2)])
    T = m1 * _sq(_d(p1)) / 2 + m2 * _sq(_d(p2)) / 2
    V = g * (m1 * p1[1] + m2 * p2[1])
    return from_lagrangian(T - V, q, params={m1: 1.3, m2: 0.7, l1: 1.1, l2: 0.8, g: 9.81},
                           name="double_pendulum_derived")


def spring_pendulum():
    """The example model file ``examples/models/spring_pendulum.toml``."""
    from dynalab.symbolic import load_model

    return load_model(EXAMPLES / "spring_pendulum.toml")


#: name: (factory of a model with a generated kernel, its input or None)
DERIVED_MODELS = {
    "scara": (derived_scara, [3.0, 2.0, 0.0, 30.0]),
    "furuta-full": (lambda: derived_furuta(True), [0.05]),
    "double-pendulum": (derived_double_pendulum, None),
    "spring-pendulum": (spring_pendulum, [0.5]),
}


# --------------------------------------------------------------------- kernels


class DerivedKernelCase:
    """``(kernel, n_states, kernel constants, n_inputs)`` of a derived model, made when a
    test unpacks it: collecting the tests derives no model (each pytest-xdist worker
    collects every module, and the derivations take seconds)."""

    def __init__(self, factory):
        self.factory = factory

    def __iter__(self):
        model = self.factory()
        return iter((type(model).__dict__["kernel"].__func__, model.n_states,
                     model.kernel_constants(), model.n_inputs))


def edge_kernel(x, u, c, lib):
    """A kernel with the cases the inliner treats apart (see test_fast_path.py)."""
    k, = c
    a = x[2]               # an alias of a stage input
    w = a * k
    w = w + x[0]           # a local assigned twice
    z = lib.sin(x[0])      # a local assigned once, returned
    return [x[1], x[1], w, z, -k * x[3] + u[0], k]  # x[1] twice, x[4] unread, a constant


def kernel_writing_x(x, u, c, lib):
    x[0] = x[0] * c[0]     # writes its input: inlined without renaming the inputs
    return [x[1], -x[0] + u[0]]


# --------------------------------------------------------------------- Octave/MATLAB export


def export_and_run(cases, folder, octave_harness=octave):
    """Export every case into ``folder`` and run them all with one octave-cli call.

    ``cases``: ``{name: (model, scenario keywords of export_m, bound)}``.
    """
    from dynalab.export_m import export_m

    for name, (model, scenario, _) in cases.items():
        export_m(model, folder, name=name, **scenario)
    calls = "\n".join(
        f"try\n  {name}_run;\ncatch err\n  fprintf('FAILED {name}: %s\\n', err.message);\nend"
        for name in cases)
    proc = subprocess.run([octave_harness.OCTAVE, "--no-gui", "--norc", "--quiet", "--eval",
                           "dynalab_no_plot = true;\n" + calls],
                          cwd=folder, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert "FAILED" not in proc.stdout, proc.stdout
    return folder


def simulation_input(model, u):
    """``simulate``'s form of a scenario's ``u``: an input expression (str) becomes a
    feedback law through the public ``dynalab.expressions.compile_input``."""
    if not isinstance(u, str):
        return u
    from dynalab.expressions import compile_input

    law = compile_input(u, model.input_names, model.state_names)

    def feedback(t, x):  # two parameters: simulate passes the state
        return law(t, x)
    return feedback


def dynalab_run(model, scenario):
    """dynalab's run of an export scenario (the keywords of ``export_m``)."""
    from dynalab.simulate import simulate

    scenario = dict(scenario)
    tspan = scenario.pop("tspan", (0, 10))
    u = simulation_input(model, scenario.pop("u", None))
    return simulate(model, tspan, u=u, **scenario)


def _code_lines(text):
    """Lines without their comments and strings (MATLAB syntax checks)."""
    out = []
    for line in text.splitlines():
        line = re.sub(r"'[^']*'", "''", line)
        out.append(line.split("%", 1)[0])
    return out


#: Octave-only syntax that MATLAB refuses
OCTAVE_ONLY = (r"(?<![fs])printf\(|\bend(function|if|for|while|_try_catch)\b"
               r"|\+\+|\+=|-=|\bunwind_protect\b")


def assert_plain_matlab(path, also_forbidden=""):
    """No Octave-only syntax (#, !, double quotes, printf, endfunction, ++, ...) in code."""
    text = open(path, encoding="utf-8").read()
    assert text.isascii()
    pattern = OCTAVE_ONLY + (f"|{also_forbidden}" if also_forbidden else "")
    for line in _code_lines(text):
        assert "#" not in line and "!" not in line and '"' not in line, line
        assert not re.search(pattern, line), line


def switched_pendulum_run():
    """A hanging pendulum pushed up by +5 N m, then (once |th - 1| < 0.5) pushed back by
    -5 N m: a closed loop with one hand-over (the animation tests' switched run)."""
    from dynalab.control import Region, Switched, simulate_closed_loop
    from dynalab.models import DrivenPendulum

    m = DrivenPendulum()
    ctrl = Switched(lambda t, x: [5.0], lambda t, x: [-5.0],
                    Region(m, {"th": 0.5}, center={"th": 1.0}), names=("push", "hold"))
    return simulate_closed_loop(m, (0, 3), [0.0, 0.0], ctrl)


# --------------------------------------------------------------------- the paper's SCARA, Octave


#: The paper's SCARA input (N m, N m, N m, N).
SCARA_TAU = [3.0, 2.0, 0.0, 30.0]


def scara_octave_rhs(p):
    """An Octave anonymous function for the SCARA model with parameters ``p``, written from
    the paper's equation 2 (with the errata in shared/paper), independently of dynalab's
    model: Octave's backslash solves M(q) ddq = tau - C(q, dq) dq - B dq - g."""
    v = {k: f"{float(x):.17g}" for k, x in p.items()}
    m34 = f"({v['m3']}+{v['m4']})"
    i234 = f"({v['I2']}+{v['I3']}+{v['I4']})"
    i34 = f"({v['I3']}+{v['I4']})"
    m11 = (f"({v['I1']}+{i234}+{v['m1']}*{v['lc1']}^2+{v['m2']}*{v['l1']}^2"
           f"+{v['m2']}*({v['lc2']}^2+2*{v['l1']}*{v['lc2']}*cos(x(2)))"
           f"+{m34}*({v['l1']}^2+{v['l2']}^2+2*{v['l1']}*{v['l2']}*cos(x(2))))")
    m12 = (f"({i234}+{v['m2']}*({v['lc2']}^2+{v['l1']}*{v['lc2']}*cos(x(2)))"
           f"+{m34}*({v['l2']}^2+{v['l1']}*{v['l2']}*cos(x(2))))")
    m22 = f"({i234}+{v['m2']}*{v['lc2']}^2+{m34}*{v['l2']}^2)"
    h = f"(({v['m2']}*{v['lc2']}+{m34}*{v['l2']})*{v['l1']}*sin(x(2)))"
    mass = (f"[{m11} {m12} {i34} 0; {m12} {m22} {i34} 0; {i34} {i34} {i34} 0; "
            f"0 0 0 {v['m4']}]")
    coriolis = f"[-{h}*x(6) -{h}*(x(5)+x(6)) 0 0; {h}*x(5) 0 0 0; 0 0 0 0; 0 0 0 0]"
    friction = f"[{v['B1']}; {v['B2']}; {v['B3']}; {v['B4']}].*x(5:8)"
    gravity = f"[0; 0; 0; {v['m4']}*{v['g']}]"
    tau = "[" + "; ".join(f"{x:.17g}" for x in SCARA_TAU) + "]"
    return (f"@(t,x) [x(5:8); {mass} \\ ({tau} - {coriolis}*x(5:8) - {friction} "
            f"- {gravity})]")


# --------------------------------------------------------------------- the compiled backend


def require_numba():
    """numba, imported; the test skips when it is not installed, and fails instead when
    ``DYNALAB_REQUIRE_NUMBA=1`` (CI's numba jobs: a missing numba must not pass as a skip)."""
    import pytest

    try:
        import numba
    except ImportError:
        if os.environ.get("DYNALAB_REQUIRE_NUMBA") == "1":
            pytest.fail("DYNALAB_REQUIRE_NUMBA=1 but numba cannot be imported")
        pytest.skip("numba is not installed (pip install \"dynalab[fast]\")")
    return numba


def require_distributed():
    """Dask's ``distributed``, imported; the test skips when it is not installed, and fails
    instead when ``DYNALAB_REQUIRE_DASK=1`` (CI: a missing Dask must not pass as a skip)."""
    import pytest

    try:
        import distributed
    except ImportError:
        msg = "distributed (Dask) is not installed"
        if os.environ.get("DYNALAB_REQUIRE_DASK", "").strip() not in ("", "0"):
            pytest.fail(msg + " but DYNALAB_REQUIRE_DASK=1", pytrace=False)
        pytest.skip(msg)
    return distributed


def reload_in_process_crashes() -> bool:
    """Whether calling a compiled loop loaded from the disk cache crashes in a process that
    already compiled the same loop: numba older than 0.57 on aarch64 (Debian 12's 0.56.4,
    measured in the arm64 stand-in, 2026-12-17: a segmentation fault at the call; a new
    process loads and runs it fine). dynalab keeps one loop per configuration and process
    (``compiled.compiled_loop``), so only tests meet it: the ones that stand in for a new
    process with ``compiled.clear_loops()`` skip that step there."""
    import platform

    import numba

    major, minor = (int(part) for part in numba.__version__.split(".")[:2])
    return platform.machine().lower() in ("aarch64", "arm64") and (major, minor) < (0, 57)


def pyarrow_usable() -> bool:
    """pyarrow imports (it may be installed yet broken: PyPI's builds for NumPy 2 under
    Debian 12's NumPy 1.24)."""
    try:
        import pyarrow  # noqa: F401
        import pyarrow.parquet  # noqa: F401
    except ImportError:
        return False
    return True


def own_cache_folder(path) -> "contextlib.AbstractContextManager":
    """``DYNALAB_CACHE_DIR`` set to ``path`` while a test module runs, then restored.

    Modules that compile with ``backend="numba"`` keep their loops in a folder of their own:
    once numba is imported, ``backend="auto"`` runs any loop verified in the cache folder
    (dynalab.solvers.compiled_cache), and the other modules of the process test the Python
    loop under "auto".
    """
    import contextlib

    @contextlib.contextmanager
    def scope():
        old = os.environ.get("DYNALAB_CACHE_DIR")
        os.environ["DYNALAB_CACHE_DIR"] = str(path)
        try:
            yield path
        finally:
            if old is None:
                os.environ.pop("DYNALAB_CACHE_DIR", None)
            else:
                os.environ["DYNALAB_CACHE_DIR"] = old

    return scope()


#: A cold ``dynalab run scara --format csv`` that says on its last stderr line whether it
#: imported numba (issue 19: a cold run never waits for numba it did not ask for).
COLD_RUN = """
import sys
from dynalab.cli import main
code = main(["run", "scara", "--format", "csv"])
print("numba imported" if "numba" in sys.modules else "no numba", file=sys.stderr)
raise SystemExit(code)
"""


def assert_cold_run_without_numba(run, folder) -> None:
    """``run`` (a finished :data:`COLD_RUN` in ``folder``) wrote its CSV and never imported
    numba."""
    assert run.returncode == 0, run.stderr
    assert run.stderr.strip().splitlines()[-1] == "no numba"
    assert (pathlib.Path(folder) / "out" / "scara.csv").stat().st_size > 1000


def caught_chunk_spec(run_sweep):
    """The ``ChunkSpec`` a chunked sweep builds: ``run_sweep()`` runs it, and the spec its
    first chunk gets (at ``dynalab.ensembles.chunks.run_chunk``) is returned."""
    from dynalab.ensembles import chunks

    caught = {}
    original = chunks.run_chunk

    def spy(spec, start, stop):
        caught.setdefault("spec", spec)
        return original(spec, start, stop)

    chunks.run_chunk = spy
    try:
        run_sweep()
    finally:
        chunks.run_chunk = original
    assert isinstance(caught["spec"], chunks.ChunkSpec)
    return caught["spec"]


@contextlib.contextmanager
def compiled_loops_of_this_module(kept: dict, folder):
    """A compiled-loop test module's set-up (a module-scoped fixture's body): numba
    required, the module's loops of an earlier pass back in memory (no compile again),
    its own cache folder (see :func:`own_cache_folder`); afterwards its loops leave memory
    into ``kept`` (backend="auto" runs a loop in memory: the other modules of the process
    must not find this module's loops, so that their runs take the Python loop they test)."""
    from dynalab.solvers import compiled

    numba = require_numba()
    compiled.restore_loops(kept)
    with own_cache_folder(folder):
        yield numba
    kept.update(compiled.clear_loops())

