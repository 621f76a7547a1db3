"""Which loop ``backend=`` runs (dynalab.solvers.compiled), and that nothing a user did not
ask for imports numba or compiles.

* numba blocked (``sys.modules["numba"] = None``, in a subprocess): "auto" and "python" run
  today's loops, "numba" says in one line how to install it;
* a cold ``dynalab run scara --format csv`` never imports numba (subprocess);
* "auto" with numba imported: the Python loop until this loop is compiled in memory (by a
  ``backend="numba"`` run), then the compiled one;
* the runs "numba" refuses, each with one line saying why.
"""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

import dynalab
from dynalab.solvers import compiled
from helpers import COLD_RUN, assert_cold_run_without_numba, own_cache_folder, require_numba

SRC = str(Path(__file__).resolve().parent.parent / "src")


@pytest.fixture(scope="module", autouse=True)
def _forget_loops(tmp_path_factory):
    with own_cache_folder(tmp_path_factory.mktemp("numba-selection")):  # (see helpers)
        yield
    # (as in test_compiled_parity.py: no loop left for "auto"; compiled again if needed)
    compiled.clear_loops()


def _python(code: str, cwd=None) -> subprocess.CompletedProcess:
    env = dict(os.environ, PYTHONPATH=SRC + os.pathsep + os.environ.get("PYTHONPATH", ""),
               MPLBACKEND="Agg")
    return subprocess.run([sys.executable, "-c", textwrap.dedent(code)], capture_output=True,
                          text=True, env=env, timeout=300, cwd=cwd)


def test_numba_blocked():
    run = _python("""
        import sys
        sys.modules["numba"] = None
        import dynalab
        from dynalab.solvers import compiled
        assert not compiled.numba_installed()
        for backend in ("auto", "python"):
            res = dynalab.simulate("scara", (0, 1), u=[3, 2, 0, 30], backend=backend)
            assert res.solution.loop == "scalar-kernel", res.solution.loop
            t, y = dynalab.ode45(lambda t, y: -y, [0, 1], [1.0], backend=backend)
        for call in (lambda: dynalab.simulate("scara", (0, 1), backend="numba"),
                     lambda: dynalab.ode23(lambda t, y: -y, [0, 1], [1.0], backend="numba")):
            try:
                call()
            except ImportError as exc:
                print(exc)
            else:
                raise SystemExit("no error")
        """)
    assert run.returncode == 0, run.stderr
    lines = run.stdout.splitlines()
    assert len(lines) == 2
    for line in lines:
        assert 'pip install "dynalab[fast]"' in line and "apt install python3-numba" in line


def test_cold_run_never_imports_numba(tmp_path):
    assert_cold_run_without_numba(_python(COLD_RUN, cwd=tmp_path), tmp_path)


def test_auto_runs_compiled_only_once_it_is_in_memory():
    require_numba()
    times = np.linspace(0, 2, 11)   # (a configuration the other modules do not compile)
    kw = dict(u=[1.0], solver="ode23")
    first = dynalab.simulate("mass_spring_damper", times, **kw)
    assert first.solution.loop == "scalar-kernel"            # not in memory: no compile
    forced = dynalab.simulate("mass_spring_damper", times, backend="numba", **kw)
    assert forced.solution.loop == "compiled"
    again = dynalab.simulate("mass_spring_damper", times, **kw)
    assert again.solution.loop == "compiled"                  # in memory now
    python = dynalab.simulate("mass_spring_damper", times, backend="python", **kw)
    assert python.solution.loop == "scalar-kernel"
    assert np.array_equal(again.x, python.x) and np.array_equal(first.x, python.x)


def _refusal(call):
    require_numba()
    with pytest.raises(ValueError) as info:
        call()
    message = str(info.value)
    assert "\n" not in message and message.startswith("backend='numba' cannot run this: ")
    return message


def test_refusals_say_why():
    assert "u(t)" in _refusal(lambda: dynalab.simulate("furuta", (0, 1), u=lambda t: [0.0],
                                                       backend="numba"))  # (a signal runs)
    assert "ode45 and ode23" in _refusal(lambda: dynalab.simulate(
        "scara", (0, 1), solver="ode15s", backend="numba"))
    assert "Events" in _refusal(lambda: dynalab.simulate(
        "scara", (0, 1), loop="numpy", backend="numba"))
    assert "Python function" in _refusal(lambda: dynalab.ode45(lambda t, y: -y, [0, 1], [1.0],
                                                               backend="numba"))


def test_bad_backend():
    with pytest.raises(ValueError, match="backend must be one of 'auto', 'numba', 'python'"):
        dynalab.simulate("scara", (0, 1), backend="fast")
    with pytest.raises(ValueError, match="backend must be one of"):
        dynalab.ode45(lambda t, y: -y, [0, 1], [1.0], backend=None)


def test_backends_listed():
    assert compiled.BACKENDS == ("auto", "numba", "python")
