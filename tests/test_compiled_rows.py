"""The Refine rows computed by compiled code (``solvers/compiled_rows.py``).

References: the rows NumPy makes from the same steps (``store.assemble_output``, the rows
of every ``simulate``), for the paper's SCARA run and for random step tables: equal bit for
bit (the same operations in the same order: :func:`dynalab.solvers.dense.dp5_quartic` adds
element by element, not through BLAS).
"""

from __future__ import annotations

import numpy as np
import pytest

import dynalab
from dynalab.models import Scara
from dynalab.solvers.dense import PiecewiseInterpolant
from dynalab.solvers.ode23 import ODE23
from dynalab.solvers.ode45 import ODE45
from dynalab.solvers.store import assemble_output, stored_stages, unpack_steps
from helpers import require_numba

require_numba()

from dynalab.solvers.compiled_rows import refine_rows  # noqa: E402

SCARA_U = [3.0, 2.0, 0.0, 30.0]


def _table(method, interp, t_news) -> tuple:
    """The packed steps of a run (as the loops store them) from its interpolant."""
    kept = stored_stages(method)
    K = interp.K
    table = np.column_stack([t_news, interp.x_new] + [K[:, j] for j in kept])
    return table, K[-1, -1].copy()


def _numpy_rows(method, table, t0, x0, k_last, refine):
    n = x0.size
    steps = [table.tobytes()]
    t_olds, hs, x_olds, x_news, K, t_news = unpack_steps(method, steps, t0, x0, k_last, n)
    interp = PiecewiseInterpolant(t_olds, hs, x_olds, x_news, K, method.kernel, t_news[-1])
    return assemble_output(method.kernel, t0, x0, t_olds, hs, x_olds, x_news, K, interp,
                           refine, None, 1.0, None, t_news)


def test_paper_scara_rows_against_simulate():
    res = dynalab.simulate(Scara(), (0, 10), u=SCARA_U, backend="python")
    sol = res.solution
    refine = 4
    t_news = sol.t[refine::refine]
    table, k_last = _table(ODE45, sol.interpolant, t_news)
    t, y = refine_rows(ODE45, table, 0.0, sol.y[0], k_last, refine)
    assert np.array_equal(t, sol.t) and np.array_equal(y, sol.y)
    assert len(y) == 193  # (the paper's run: 48 steps, Refine 4)


@pytest.mark.parametrize("refine", [1, 3])
def test_ode23_hermite_rows_equal_bit_for_bit(refine):
    res = dynalab.simulate(Scara(), (0, 4), u=SCARA_U, solver="ode23", refine=refine,
                           backend="python")
    sol = res.solution
    table, k_last = _table(ODE23, sol.interpolant, sol.t[refine::refine])
    t, y = refine_rows(ODE23, table, 0.0, sol.y[0], k_last, refine)
    assert np.array_equal(t, sol.t) and np.array_equal(y, sol.y)


@pytest.mark.parametrize("method,refine", [(ODE45, 4), (ODE45, 7), (ODE45, 1), (ODE23, 5)])
def test_random_steps_against_numpy(method, refine):
    rng = np.random.default_rng(19)
    n, m = 3, 60
    width = 1 + n + len(stored_stages(method)) * n
    table = rng.normal(size=(m, width))
    table[:, 0] = np.cumsum(rng.uniform(0.01, 0.2, size=m))  # increasing step ends
    x0, k_last = rng.normal(size=n), rng.normal(size=n)
    t, y = refine_rows(method, table, 0.0, x0, k_last, refine)
    t_ref, y_ref = _numpy_rows(method, table, 0.0, x0, k_last, refine)
    assert np.array_equal(t, t_ref) and np.array_equal(y, y_ref)


CACHED_RUN = """
import json, sys
import numpy as np
from dynalab.solvers import compiled_cache, compiled_rows
from dynalab.solvers.ode45 import ODE45
rng = np.random.default_rng(1)
table = rng.normal(size=(5, 1 + 2 + 5 * 2))
table[:, 0] = np.arange(1.0, 6.0)
compiled_rows.refine_rows(ODE45, table, 0.0, np.zeros(2), np.zeros(2), 4)
jit = compiled_rows.rows_function()
print(json.dumps([sum(jit.stats.cache_hits.values()), sum(jit.stats.cache_misses.values()),
                  compiled_cache.verified(compiled_rows.rows_entry(), "rows")]))
"""


def test_second_process_loads_the_rows_from_the_verified_cache(tmp_path):
    import json
    import os
    import subprocess
    import sys
    from pathlib import Path

    src = str(Path(__file__).resolve().parent.parent / "src")
    env = dict(os.environ, DYNALAB_CACHE_DIR=str(tmp_path),
               PYTHONPATH=src + os.pathsep + os.environ.get("PYTHONPATH", ""))
    env.pop("NUMBA_CACHE_DIR", None)
    runs = [json.loads(subprocess.run([sys.executable, "-c", CACHED_RUN], env=env, check=True,
                                      capture_output=True, text=True).stdout)
            for _ in range(2)]
    assert runs[0] == [0, 1, True]   # compiled, saved and tagged
    assert runs[1] == [1, 0, True]   # loaded from the checked files, no compile
