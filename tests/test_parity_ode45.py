"""ode45 against GNU Octave 7.3's ode45, run at test time: rows, values and stats.

All Octave runs of this module (``OCTAVE_CASES``) are made once per test run, in the
session's one octave-cli call (``conftest.octave_references``).
dynalab's default Refine = 4 adds interpolated rows like Octave >= 8; Octave 7.3 never
does, so the row-by-row cases use Refine = 1 (see docs/octave-ode45.md §8, §12).
Events are not compared: dynalab locates them by root finding, Octave 7.3 linearly.
"""

from __future__ import annotations

import numpy as np
import pytest

import dynalab
from octave import OdeCase
from parity_common import PROBLEMS, ParityCase, describe_mismatch, standard_cases

#: Every comparison runs through both of dynalab's loops (conftest.both_loops, the
#: ``loop`` argument).
SOLVER = "ode45"
CASES = standard_cases()
#: Default Refine (4): every 4th row is a step end, the rows between are interpolated.
REFINE_CASES = [
    ParityCase("refine_vdp", "vdp", [0, 20], [2, 0]),
    ParityCase("refine_lin_backward", "lin", [5, 0], [1, 1]),
    ParityCase("refine_pendulum", "pendulum", [0, 10], [2.5, 0], dict(RelTol=1e-6)),
]


def _octave_cases():
    cases = [c.octave_case(SOLVER) for c in CASES]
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


def _solve(case: ParityCase, loop):
    f = PROBLEMS[case.problem][1]
    return getattr(dynalab, SOLVER)(f, case.tspan, case.y0,
                                    dynalab.odeset(**case.solver_options()), loop=loop)


@pytest.mark.parametrize("case", CASES, ids=[c.name for c in CASES])
def test_rows_values_and_stats_match_octave(case, octave_results, both_loops):
    ref = octave_results[case.name]
    sol = _solve(case, both_loops)
    t, y = sol
    problems = describe_mismatch(case.name, t, y, sol.stats, ref, case.rtol_t, case.rtol_y)
    assert not problems, "\n".join(problems)
    if case.explicit_times:
        assert np.array_equal(t, np.asarray(case.tspan, dtype=float)), "t must be tspan"


@pytest.mark.parametrize("case", REFINE_CASES, ids=[c.name for c in REFINE_CASES])
def test_default_refine_rows(case, octave_results, both_loops):
    steps = octave_results[case.name + ":steps"]
    refined = octave_results[case.name + ":refined"]
    # Sanity of the reference: Octave's explicit-time run took the same steps.
    assert (refined.nsteps, refined.nfailed, refined.nfevals) == (
        steps.nsteps, steps.nfailed, steps.nfevals)
    f = PROBLEMS[case.problem][1]
    sol = getattr(dynalab, SOLVER)(f, case.tspan, case.y0, dynalab.odeset(**case.options),
                                   loop=both_loops)
    t, y = sol
    assert len(t) == 4 * steps.nsteps + 1, (len(t), steps.nsteps)
    # Every 4th row is one of Octave 7.3's Refine = 1 rows (the step ends) ...
    problems = describe_mismatch(case.name + " (step ends)", t[::4], y[::4], sol.stats,
                                 steps, case.rtol_t, case.rtol_y)
    # ... and the rows in between are Octave's interpolant at those times.
    problems += describe_mismatch(case.name + " (all rows)", t, y, None, refined,
                                  case.rtol_t, case.rtol_y, check_stats=False)
    assert not problems, "\n".join(problems)
