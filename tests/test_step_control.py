"""The step control written once (``dynalab.solvers.step_control``) and the loop argument.

References: the step law and the initial step derived by hand from Octave's documented
rules (Hairer, Nørsett & Wanner §II.4; docs/octave-ode23.md), closed-form solutions,
Octave's defaults (RelTol 1e-3, AbsTol 1e-6, MaxStep |tf - t0|/10).
"""

from __future__ import annotations

import ast
import math
import pathlib

import numpy as np
import pytest

import dynalab
from dynalab import odeset
from dynalab.result import OdeStats
from dynalab.solvers import step_control as sc

SRC = pathlib.Path(dynalab.__file__).parent


def _hand_factor(err, order):
    """Octave's law: min(1.5, max(0.8, 0.38^(1/(p+1)) * err^(-1/(p+1)))); NaN -> 0.8."""
    if err != err:
        return 0.8
    e = 1 / (order + 1)
    return min(1.5, max(0.8, 0.38 ** e * err ** -e))


@pytest.mark.parametrize("order", [4, 2])
def test_step_factor_is_octaves_law_in_both_forms(order):
    exponent, fac = sc.step_law(order)
    errs = [1e-12, 0.01, 0.2, 0.38, 1.0, 3.0, 1e6, math.inf, math.nan]
    expected = [_hand_factor(e, order) for e in errs]
    scalar = [sc.step_factor(e, exponent, fac) for e in errs]
    columns = sc.step_factor_columns(np.array(errs), exponent, fac)
    np.testing.assert_allclose(scalar, expected, rtol=1e-15)
    np.testing.assert_array_equal(columns, scalar)  # the sweep's equals the single run's
    assert scalar[0] == 1.5 and scalar[-1] == scalar[-2] == 0.8
    # err = SAFETY_ERR: the factor is exactly 1 (to round-off): the law's fixed point
    assert scalar[3] == pytest.approx(1.0, rel=1e-15)


def test_generated_step_factor_lines_compute_the_same_factor():
    exponent, fac = sc.step_law(4)
    lines = ["def factor_of(err, exponent, fac):"] + sc.step_factor_source("    ") + [
        "    return factor"]
    namespace: dict = {}
    exec("\n".join(lines), namespace)
    for err in (1e-9, 0.3, 1.0, 7.0, math.nan):
        assert namespace["factor_of"](err, exponent, fac) == sc.step_factor(err + sc.EPS,
                                                                            exponent, fac)


def test_initial_step_by_hand_in_the_three_forms():
    """y' = -y, y0 = 1, RelTol 1e-3, AbsTol 1e-6, order 4, worked by hand:
    d0 = d1 = 1000, h0 = 0.01, f1 = -0.99, d2 = 100 * 0.01 / 1e-5 = 1e5,
    h1 = (0.01 / 1e5)^(1/5) = 10^-1.4, h = min(100 h0, h1) = 10^-1.4."""
    expected = 10 ** -1.4
    numpy_h = sc.initial_step(lambda t, x: -x, 0.0, np.array([1.0]), np.array([-1.0]), 4,
                              1e-3, 1e-6, False, lambda exc: False)
    scalar_h = sc.initial_step_scalar(lambda t, x: [-v for v in x], 0.0, [1.0], [-1.0], 4,
                                      1e-3, [1e-6], False, lambda exc: False)
    x = np.array([[1.0, 1.0]])
    columns_h = sc.initial_step_columns(lambda xx: -xx, x, -x, 4, 1e-3, np.array([1e-6]), False)
    assert numpy_h == pytest.approx(expected, rel=1e-12)
    assert scalar_h == numpy_h
    np.testing.assert_array_equal(columns_h, [scalar_h, scalar_h])


def test_statistics_count_as_octave():
    # Octave's ode45 counts 6 evaluations per attempt and one at the start (FSAL: 7 stages)
    assert sc.step_stats(7, 10, 12) == OdeStats(nsteps=10, nfailed=2, nfevals=73)
    assert sc.step_stats(4, 5, 5) == OdeStats(nsteps=5, nfailed=0, nfevals=16)  # ode23


def test_defaults_are_octaves_everywhere():
    from dynalab.check import reference_options
    from dynalab.export_m import DEFAULT_TOLERANCES

    assert (sc.RELTOL_DEFAULT, sc.ABSTOL_DEFAULT) == (1e-3, 1e-6)
    assert DEFAULT_TOLERANCES == {"RelTol": 1e-3, "AbsTol": 1e-6}
    tight, factor = reference_options(None)
    assert factor == 1000 and tight.RelTol == pytest.approx(1e-6) and \
        float(tight.AbsTol) == pytest.approx(1e-9)
    assert sc.default_max_step(2.0, -3.0) == 0.5
    # ode15s with no options takes the steps of the defaults spelled out
    f = lambda t, y: -50 * y  # noqa: E731
    implicit = dynalab.ode15s(f, (0, 1), [1.0])
    spelled = dynalab.ode15s(f, (0, 1), [1.0], odeset(RelTol=1e-3, AbsTol=1e-6, MaxStep=0.1))
    np.testing.assert_array_equal(implicit.t, spelled.t)


@pytest.mark.parametrize("solver", ["ode45", "ode23"])
def test_loop_argument_chooses_the_loop_with_the_same_steps(solver):
    opts = odeset(RelTol=1e-8, AbsTol=1e-10)
    runs = {loop: getattr(dynalab, solver)(lambda t, y: [y[1], -y[0]], (0, 6), [1.0, 0.0],
                                           opts, loop=loop)
            for loop in ("auto", "numpy", "scalar")}
    assert runs["auto"].stats == runs["numpy"].stats == runs["scalar"].stats
    np.testing.assert_array_equal(runs["auto"].y, runs["scalar"].y)
    for run in runs.values():  # closed form: cos t, -sin t
        np.testing.assert_allclose(run.y[:, 0], np.cos(run.t), atol=1e-6)
        np.testing.assert_allclose(run.y[:, 1], -np.sin(run.t), atol=1e-6)
    # (the step sizes follow each loop's round-off: the values agree to the tolerance)
    np.testing.assert_allclose(runs["numpy"].y, runs["scalar"].y, rtol=0, atol=1e-7)


def test_loop_argument_refuses_what_it_cannot_do():
    with pytest.raises(ValueError, match=r"loop must be one of 'auto', 'numpy', 'scalar', "
                                         r"got 'fast'"):
        dynalab.ode45(lambda t, y: -y, (0, 1), [1.0], loop="fast")
    events = odeset(Events=lambda t, y: ([y[0] - 0.5], [1], [0]))
    with pytest.raises(ValueError, match=r"loop='scalar' takes at most 24 states and no "
                                         r"Events"):
        dynalab.ode45(lambda t, y: -y, (0, 1), [1.0], events, loop="scalar")
    sol = dynalab.ode45(lambda t, y: -y, (0, 1), [1.0], events, loop="auto")
    assert sol.te[0] == pytest.approx(math.log(2), rel=1e-6)  # exp(-t) = 0.5


# -- structure: the solver core has no import circle and no private names shared ---------


def _modules():
    files = sorted((SRC / "solvers").glob("*.py")) + [SRC / "batch.py"]
    return {("dynalab.solvers." if f.parent.name == "solvers" else "dynalab.") + f.stem: f
            for f in files if f.stem != "__init__"}


def _imports(name, path):
    """(imported module, names) pairs of a module, relative imports resolved."""
    package = name.rsplit(".", 1)[0]
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom):
            base = package
            for _ in range(node.level - 1):
                base = base.rsplit(".", 1)[0]
            target = (base + "." + node.module if node.module else base) if node.level \
                else node.module
            for alias in node.names:  # "from . import fast" imports a module
                yield ((target + "." + alias.name, []) if node.module is None
                       else (target, [alias.name]))


def test_solver_core_has_no_import_circle_nor_shared_private_names():
    modules = _modules()
    graph = {name: set() for name in modules}
    shared = []
    for name, path in modules.items():
        for target, names in _imports(name, path):
            if target in modules and target != name:
                graph[name].add(target)
            shared += [f"{name} imports {target}.{n}" for n in names
                       if n.startswith("_") and not n.startswith("__") and target in modules]
        # attribute access to another module's private name: fast._compiled
        aliases = {t.rsplit(".", 1)[1]: t for t, ns in _imports(name, path) if not ns}
        for node in ast.walk(ast.parse(path.read_text())):
            if (isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name)
                    and node.value.id in aliases and node.attr.startswith("_")
                    and not node.attr.startswith("__")):
                shared.append(f"{name} uses {aliases[node.value.id]}.{node.attr}")
    assert not shared, shared

    def cycle_from(start, node, seen):
        for nxt in graph[node]:
            if nxt == start:
                return [node, nxt]
            if nxt not in seen:
                seen.add(nxt)
                found = cycle_from(start, nxt, seen)
                if found:
                    return [node] + found
        return None

    cycles = [c for c in (cycle_from(m, m, {m}) for m in graph) if c]
    assert not cycles, cycles


def test_run_settings_fill_in_octaves_defaults():
    from dynalab.solvers.ode23 import ODE23
    from dynalab.solvers.ode45 import ODE45

    got = sc.run_settings(ODE45, odeset(), np.array([0.0, 2.0]), 3)
    # MaxStep |tf - t0|/10; Refine 4; MaxSteps 1e6; MaxRows 5e6 -> (5e6 - 1) // 4 steps
    assert got == (0.0, 2.0, 1.0, 1e-3, 1e-6, False, 0.2, 4, False, 1_000_000, 1_249_999)
    back = sc.run_settings(ODE23, odeset(NormControl="on", MaxStep=0.5), np.linspace(3, 0, 7), 2)
    assert (back.direction, back.normcontrol, back.maxstep, back.refine, back.explicit,
            back.max_accepted) == (-1.0, True, 0.5, 1, True, 1_000_000)
    with pytest.raises(ValueError, match="AbsTol must be a scalar or have 3 entries"):
        sc.run_settings(ODE45, odeset(AbsTol=[1e-6, 1e-6]), np.array([0.0, 1.0]), 3)
