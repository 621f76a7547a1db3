"""The paper's SCARA run against GNU Octave's ode45 on the same equations, at test time.

The Octave right-hand side is written from the paper's equation 2 (with the errata in
shared/paper), independently of dynalab's Python model (``helpers.scara_octave_rhs``, shared
with ``test_compiled_parity.py``); Octave's backslash solves
M(q) ddq = tau - C(q, dq) dq - B dq - g.
"""

import numpy as np
import pytest

import dynalab
from dynalab.models import Scara
from dynalab.simulate import simulate
from helpers import SCARA_TAU, scara_octave_rhs
from octave import OdeCase

pytestmark = pytest.mark.requires_octave

TAU = SCARA_TAU

CASES = {
    "scara_paper": {"Refine": 1},
    "scara_tight": {"Refine": 1, "RelTol": 1e-7, "AbsTol": 1e-9},
}
# Allowed relative differences (t, y): the same accepted and rejected steps, with round-off
# (Cholesky in Octave's backslash vs dynalab's solve, BLAS sums) in each step size, which
# accumulates over the 210 steps of the tight run.
BOUNDS = {"scara_paper": (1e-12, 1e-9), "scara_tight": (1e-8, 1e-7)}


#: The Octave runs of this module (solved once per test run with the others: conftest.py).
OCTAVE_CASES = [OdeCase(name, scara_octave_rhs(Scara().params), [0, 10], [0.0] * 8, opts)
                for name, opts in CASES.items()]


@pytest.fixture(scope="module")
def octave_scara(octave_references):
    return octave_references.solve(OCTAVE_CASES)


@pytest.mark.parametrize("name", CASES)
def test_scara_run_matches_octave(octave_scara, name):
    ref = octave_scara[name]
    res = simulate(Scara(), (0, 10), u=TAU, options=dynalab.odeset(**CASES[name]))
    assert (res.stats.nsteps, res.stats.nfailed, res.stats.nfevals) == \
        (ref.nsteps, ref.nfailed, ref.nfevals)
    assert res.t.shape == ref.t.shape
    rtol_t, rtol_y = BOUNDS[name]
    np.testing.assert_allclose(res.t, ref.t, rtol=rtol_t, atol=0)
    scale = np.max(np.abs(ref.y), axis=0)
    assert np.max(np.abs(res.x - ref.y) / scale) < rtol_y


def test_paper_run_octave_stats_as_documented(octave_scara):
    # docs: "on the paper's SCARA run, 327 real calls vs 325 reported", first step 1e-4.
    ref = octave_scara["scara_paper"]
    assert ref.nfevals == 325
    assert ref.t[1] == pytest.approx(1e-4, rel=1e-12)
