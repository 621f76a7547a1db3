"""The compiled loop (backend="numba") against the Python loop, and the paper's SCARA
against GNU Octave.

References: the generated Python loop (``backend="python"``, itself checked against Octave
by ``test_fast_path.py`` and ``test_parity_models.py``) and Octave's ode45 on the paper's
SCARA (``helpers.scara_octave_rhs``, written from the paper's equations). Asserts: the
same nsteps/nfailed/nfevals, the same ``t``, every value within 1e-13 relative (the
issue's bound), the same success and message, the same monitor calls. Each test prints
how many values are not bit-equal (``-s`` shows them; the prototype found 0).

Plus the Python loop's generated text, against hashes made from main's code before the
dialect existed (a regression guard of generated text, not numerical expectations).

Each compiled configuration (method, states, NormControl, explicit times, kernel) compiles
once per test process (2-15 s here): the cases share them.
"""

from __future__ import annotations

import hashlib

import numpy as np
import pytest

import dynalab
from dynalab.models import FurutaPendulum, Scara
from dynalab.models.registry import MODELS
from dynalab.signals import as_input
from dynalab.solvers import compiled, fast, monitor
from dynalab.solvers.inline import KernelInliner
from dynalab.solvers.ode23 import ODE23
from dynalab.solvers.ode45 import ODE45
from helpers import SCARA_TAU, compiled_loops_of_this_module, scara_octave_rhs
from octave import OdeCase

# ------------------------------------------------------------------ the Python loop's text

#: sha256 (first 16 hex digits) of ``fast.integrator_source(...)`` as main generated it at
#: 2dfd999 (before loop_dialect): made with /tmp/srchash.py's loop over these keys, i.e.
#: ``hashlib.sha256(fast.integrator_source(method, n, nc, ex[, KernelInliner(kernel, n),
#: tv]).encode()).hexdigest()[:16]``. A changed hash means the Python loop's text changed.
MAIN_SOURCE_HASHES = {
    "ode45-n1-nc0-ex0": "f8a198d6566b8be9",
    "ode45-n1-nc0-ex1": "bc1e588df3b0e091",
    "ode45-n1-nc1-ex0": "12e39faffea5cfb8",
    "ode45-n1-nc1-ex1": "fb3ca8bbf0bd83fb",
    "ode45-n3-nc0-ex0": "ca0eead4059d2c9c",
    "ode45-n3-nc0-ex1": "cbc756e7a2641909",
    "ode45-n3-nc1-ex0": "65b7a84b07c81fbf",
    "ode45-n3-nc1-ex1": "161c5f66b604bd0a",
    "ode23-n1-nc0-ex0": "d5e44227709d6777",
    "ode23-n1-nc0-ex1": "032e6c8c4ba48db3",
    "ode23-n1-nc1-ex0": "b980522a3da03c0e",
    "ode23-n1-nc1-ex1": "dcc74981b3d74cd4",
    "ode23-n3-nc0-ex0": "53b03eb0b0469e49",
    "ode23-n3-nc0-ex1": "ffb0145f7901ff24",
    "ode23-n3-nc1-ex0": "cd1eb0dbfcd03817",
    "ode23-n3-nc1-ex1": "eb94aa998d6d7b0d",
    "ode45-Scara-nc0-ex0-tv0": "fff740fd04206933",
    "ode23-Scara-nc1-ex1-tv0": "944d6cfd5e68872a",
    "ode45-Scara-nc0-ex1-tv1": "bb226721c64fe285",
    "ode45-FurutaPendulum-nc0-ex0-tv0": "ace6cab912e2579e",
    "ode23-FurutaPendulum-nc1-ex1-tv0": "96fb80cd58867d47",
    "ode45-FurutaPendulum-nc0-ex1-tv1": "434e8f37990ca1a5",
}


def _generated_hashes() -> dict:
    out = {}
    for method in (ODE45, ODE23):
        for n in (1, 3):
            for nc in (False, True):
                for ex in (False, True):
                    src = fast.integrator_source(method, n, nc, ex)
                    out[f"{method.name}-n{n}-nc{int(nc)}-ex{int(ex)}"] = src
    for model in (Scara(), FurutaPendulum()):
        spec = model.kernel_spec(as_input(model.default_u, model.n_inputs))
        for method, nc, ex, tv in ((ODE45, False, False, False), (ODE23, True, True, False),
                                   (ODE45, False, True, True)):
            key = f"{method.name}-{type(model).__name__}-nc{int(nc)}-ex{int(ex)}-tv{int(tv)}"
            inliner = KernelInliner(spec[0], model.n_states)
            out[key] = fast.integrator_source(method, model.n_states, nc, ex, inliner, tv)
    return {k: hashlib.sha256(v.encode()).hexdigest()[:16] for k, v in out.items()}


def test_python_loop_source_is_mains():
    assert _generated_hashes() == MAIN_SOURCE_HASHES


# ------------------------------------------------------------------ compiled vs Python


def _compare(name, a, b):
    """Assert the two runs agree (stats, t, values within 1e-13, message); print the count
    of values that are not bit-equal."""
    sa, sb = a.solution, b.solution
    assert sb.loop == "compiled", name
    assert (sa.stats.nsteps, sa.stats.nfailed, sa.stats.nfevals) == \
        (sb.stats.nsteps, sb.stats.nfailed, sb.stats.nfevals), name
    assert np.array_equal(sa.t, sb.t), name
    assert sa.y.shape == sb.y.shape, name
    scale = np.maximum(np.abs(sa.y), np.finfo(float).tiny)
    assert np.all(np.abs(sa.y - sb.y) <= 1e-13 * scale), name
    assert (sa.success, sa.message) == (sb.success, sb.message), name
    unequal = int(np.count_nonzero(sa.y != sb.y))
    print(f"{name}: {sa.stats.nsteps}/{sa.stats.nfailed}/{sa.stats.nfevals}, "
          f"{unequal} of {sa.y.size} values not bit-equal")
    return unequal


def _both(model, tspan, **kw):
    a = dynalab.simulate(model, tspan, backend="python", **kw)
    b = dynalab.simulate(model, tspan, backend="numba", **kw)
    return a, b


#: A constant input per model: its default where that is constant, else 0.1 on each input.
def _constant_u(name):
    model = MODELS[name]()
    u = as_input(model.default_u, model.n_inputs)
    return None if u.kind == "constant" else [0.1] * model.n_inputs


KERNEL_MODELS = [name for name, cls in MODELS.items() if cls().has_kernel]


#: This module's compiled loops while other modules run (restored, not compiled again).
_KEPT: dict = {}


@pytest.fixture(scope="module", autouse=True)
def _numba(tmp_path_factory):
    with compiled_loops_of_this_module(_KEPT, tmp_path_factory.mktemp("numba-parity")) as numba:
        yield numba


@pytest.mark.parametrize("solver", ["ode45", "ode23"])
@pytest.mark.parametrize("name", KERNEL_MODELS)
def test_builtin_models(name, solver):
    a, b = _both(name, (0, 5), u=_constant_u(name), solver=solver)
    assert _compare(f"{name} {solver}", a, b) == 0


#: SCARA with the options the scalar loop takes; all but NormControl and explicit times
#: run the loop of the plain configuration (no new compile).
OPTION_CASES = {
    "vector AbsTol, MaxStep, InitialStep": dict(
        abstol=[1e-6, 1e-7, 1e-6, 1e-8, 1e-6, 1e-6, 1e-5, 1e-6], max_step=0.05,
        initial_step=1e-3),
    "Refine 1, tight": dict(refine=1, reltol=1e-7, abstol=1e-9),
    "Refine 7": dict(refine=7),
    "backward": dict(tspan=(1, 0)),
    "MaxSteps stop": dict(max_steps=20),
    "MaxRows stop": dict(max_rows=41),
    "NormControl": dict(options=dynalab.odeset(NormControl="on", RelTol=1e-6)),
    "explicit times": dict(tspan=np.linspace(0, 10, 101)),
}


@pytest.mark.parametrize("solver", ["ode45", "ode23"])
@pytest.mark.parametrize("case", OPTION_CASES)
def test_scara_options(case, solver):
    kw = dict(OPTION_CASES[case])
    tspan = kw.pop("tspan", (0, 10))
    with np.errstate(all="ignore"):
        import warnings

        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            a, b = _both("scara", tspan, u=SCARA_TAU, solver=solver, **kw)
    assert _compare(f"scara {solver} {case}", a, b) == 0
    if "stop" in case:
        assert not b.solution.success


def test_monitor_checkpoints(monkeypatch):
    """A run of > 2 checkpoints: the monitor is called at the same attempts with the same
    (t, accepted, attempts, h, x) by both loops."""
    calls = {}

    class Recording(monitor.RunMonitor):
        def __call__(self, t, accepted, attempts, h, x):
            calls.setdefault(self.tag, []).append((t, accepted, attempts, h, tuple(x)))
            return super().__call__(t, accepted, attempts, h, x)

    monkeypatch.setattr(fast, "RunMonitor", Recording)
    results = {}
    for backend in ("python", "numba"):
        Recording.tag = backend
        results[backend] = dynalab.simulate("scara", (0, 40), u=SCARA_TAU, reltol=1e-12,
                                            abstol=1e-14, backend=backend)
    assert len(calls["python"]) > 2
    assert calls["python"] == calls["numba"]
    assert _compare("scara ode45 long (monitor)", results["python"], results["numba"]) == 0


OCTAVE_CASES = [OdeCase("scara_paper", scara_octave_rhs(Scara().params), [0, 10], [0.0] * 8,
                        {"Refine": 1})]


@pytest.mark.requires_octave
def test_scara_paper_run_matches_octave(octave_references):
    ref = octave_references.solve(OCTAVE_CASES)["scara_paper"]
    res = dynalab.simulate(Scara(), (0, 10), u=SCARA_TAU, refine=1, backend="numba")
    assert res.solution.loop == "compiled"
    assert (res.stats.nsteps, res.stats.nfailed, res.stats.nfevals) == \
        (ref.nsteps, ref.nfailed, ref.nfevals)
    assert res.t.shape == ref.t.shape
    np.testing.assert_allclose(res.t, ref.t, rtol=1e-12, atol=0)
    scale = np.max(np.abs(ref.y), axis=0)
    assert np.max(np.abs(res.x - ref.y) / scale) < 1e-9


# ------------------------------------------------------------------ failed evaluations


def sqrt_kernel(x, u, c, lib):
    # y' = -sqrt(y) + u: y reaches 0 and trial stages go below it (Python: a math domain
    # error fails the attempt; compiled: sqrt gives nan, which fails it through the norm)
    return [-lib.sqrt(x[0]) * c[0] + u[0]]


def pole_kernel(x, u, c, lib):
    # a pole at x0 = 0 (Python: ZeroDivisionError when hit exactly; compiled: inf)
    return [x[1], -c[0] / x[0]]


def exp_kernel(x, u, c, lib):
    # a blow-up through exp (Python: OverflowError; compiled: inf)
    return [lib.exp(x[0]) * c[0] + u[0]]


FAILING = {"sqrt": (sqrt_kernel, [1.0], (0, 3)), "pole": (pole_kernel, [1.0, -1.0], (0, 3)),
           "exp": (exp_kernel, [1.0], (0, 2))}


@pytest.mark.parametrize("case", FAILING)
def test_failed_evaluations(case):
    import warnings

    kernel, x0, tspan = FAILING[case]
    spec = (kernel, (1.0,), (0.0,), None)
    runs = []
    for backend in ("python", "numba"):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            runs.append(fast.integrate_scalar(ODE45, None, tspan, x0, None, kernel=spec,
                                              loop_for=compiled.loop_for(backend)))
    a, b = runs
    assert b.loop == "compiled" and a.loop == "scalar-kernel"
    assert (a.stats.nsteps, a.stats.nfailed, a.stats.nfevals) == \
        (b.stats.nsteps, b.stats.nfailed, b.stats.nfevals)
    assert a.stats.nfailed > 0
    assert np.array_equal(a.t, b.t) and np.array_equal(a.y, b.y, equal_nan=True)
    assert (a.success, a.message) == (b.success, b.message)
    print(f"failed evaluations, {case}: {a.stats.nsteps}/{a.stats.nfailed}, {a.message!r}")
