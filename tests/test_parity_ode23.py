"""ode23 against GNU Octave 7.3's ode23, run at test time: rows, values and stats.

All Octave runs of this module (``OCTAVE_CASES``) are made once per test run, in the
session's one octave-cli call (``conftest.octave_references``).
Octave 7.3's ode23 defaults to Refine = 1 and never adds rows (docs/octave-ode23.md §2);
the row-by-row cases pass Refine = 1 explicitly all the same. With Refine = 4 dynalab adds
interpolated rows (as Octave >= 8 does); those are checked against Octave's cubic Hermite
interpolation at the same times. Events are not compared: dynalab locates them by root
finding, Octave 7.3 linearly.
"""

from __future__ import annotations

import numpy as np
import pytest

import dynalab
from octave import OdeCase
from parity_common import PROBLEMS, ParityCase, describe_mismatch, standard_cases

#: Every comparison runs through both of dynalab's loops (conftest.both_loops, the
#: ``loop`` argument).
SOLVER = "ode23"
CASES = standard_cases()
#: Default options (no Refine given): the rows of Octave 7.3, one per step.
DEFAULT_CASES = [
    ParityCase("default_vdp", "vdp", [0, 20], [2, 0]),
    ParityCase("default_decay", "decay", [0, 0.3], [1]),
]
#: Refine = 4: every 4th row is a step end, the rows between are interpolated.
REFINE_CASES = [
    ParityCase("refine_vdp", "vdp", [0, 20], [2, 0]),
    ParityCase("refine_lin_backward", "lin", [5, 0], [1, 1]),
    ParityCase("refine_pendulum", "pendulum", [0, 10], [2.5, 0], dict(RelTol=1e-5)),
]


def _octave_cases():
    cases = [c.octave_case(SOLVER) for c in CASES]
    cases += [OdeCase(c.name, PROBLEMS[c.problem][0], c.tspan, c.y0, dict(c.options),
                      solver=SOLVER) for c in DEFAULT_CASES]
    for c in REFINE_CASES:
        cases.append(OdeCase(c.name + ":steps", PROBLEMS[c.problem][0], c.tspan, c.y0,
                             dict(c.options, Refine=1), solver=SOLVER))
        cases.append(OdeCase(c.name + ":refined", PROBLEMS[c.problem][0], c.tspan, c.y0,
                             dict(c.options), solver=SOLVER, refine=4))
    return cases


#: The Octave runs this module compares with (solved once per test run: conftest.py).
OCTAVE_CASES = _octave_cases()


@pytest.fixture(scope="module")
def octave_results(octave_references):
    return octave_references.solve(OCTAVE_CASES)


def _solve(case: ParityCase, opts, loop):
    f = PROBLEMS[case.problem][1]
    return getattr(dynalab, SOLVER)(f, case.tspan, case.y0, dynalab.odeset(**opts), loop=loop)


@pytest.mark.parametrize("case", CASES, ids=[c.name for c in CASES])
def test_rows_values_and_stats_match_octave(case, octave_results, both_loops):
    ref = octave_results[case.name]
    sol = _solve(case, case.solver_options(), both_loops)
    t, y = sol
    problems = describe_mismatch(case.name, t, y, sol.stats, ref, case.rtol_t, case.rtol_y)
    assert not problems, "\n".join(problems)
    if case.explicit_times:
        assert np.array_equal(t, np.asarray(case.tspan, dtype=float)), "t must be tspan"


@pytest.mark.parametrize("case", DEFAULT_CASES, ids=[c.name for c in DEFAULT_CASES])
def test_default_options_give_octave_73_rows(case, octave_results, both_loops):
    ref = octave_results[case.name]
    sol = _solve(case, dict(case.options), both_loops)
    t, y = sol
    problems = describe_mismatch(case.name, t, y, sol.stats, ref, case.rtol_t, case.rtol_y)
    assert not problems, "\n".join(problems)


@pytest.mark.parametrize("case", REFINE_CASES, ids=[c.name for c in REFINE_CASES])
def test_refine_4_rows(case, octave_results, both_loops):
    steps = octave_results[case.name + ":steps"]
    refined = octave_results[case.name + ":refined"]
    # Sanity of the reference: Octave's explicit-time run took the same steps.
    assert (refined.nsteps, refined.nfailed, refined.nfevals) == (
        steps.nsteps, steps.nfailed, steps.nfevals)
    sol = _solve(case, dict(case.options, Refine=4), both_loops)
    t, y = sol
    assert len(t) == 4 * steps.nsteps + 1, (len(t), steps.nsteps)
    # Every 4th row is one of Octave 7.3's rows (the step ends) ...
    problems = describe_mismatch(case.name + " (step ends)", t[::4], y[::4], sol.stats,
                                 steps, case.rtol_t, case.rtol_y)
    # ... and the rows in between are Octave's interpolant at those times.
    problems += describe_mismatch(case.name + " (all rows)", t, y, None, refined,
                                  case.rtol_t, case.rtol_y, check_stats=False)
    assert not problems, "\n".join(problems)
