"""The compiled sweep's functions in the disk cache, and their background compile (issue 19).

References: the Python loop's own sweep (``backend="python"``, itself tested against each
variant's ``simulate``) bit for bit; numba's own cache counters (a load is a hit, a
compile a miss); marker files a tampered cache would create if it were ever unpickled.
Every run is a fresh interpreter with its own cache folder, as a second session would be.
One configuration is compiled (SCARA, ode45, default options), by the first test's
background child, and reused: compiles take minutes under the arm64 emulation.
"""

from __future__ import annotations

import os
import pickle
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from helpers import require_numba

SRC = str(Path(__file__).resolve().parent.parent / "src")

#: A sweep that keeps only the ends, in chunks (the later ones can take the compiled
#: function); its bits are compared with the Python loop's.
SWEEP = """
import sys, time
import numpy as np
import dynalab
from dynalab import dist
from dynalab.solvers import background_compile, compiled_sweep
KW = dict(u=[3, 2, 0, 30], params={"m1": dist.normal(15, 1.5)}, n=600, seed=1,
          output="final", chunk=100, progress=False)
def sweep(backend="auto"):
    return dynalab.sweep("scara", (0, 2), backend=backend, **KW)
python = sweep("python")
"""


def _run(code: str, cache: Path, lang: str = "en") -> subprocess.CompletedProcess:
    env = dict(os.environ, PYTHONPATH=SRC + os.pathsep + os.environ.get("PYTHONPATH", ""),
               MPLBACKEND="Agg", DYNALAB_CACHE_DIR=str(cache), LANGUAGE=lang, LC_ALL="C")
    env.pop("NUMBA_CACHE_DIR", None)
    argv = (["-m", "dynalab", *code.split()] if code.startswith("compile")
            else ["-c", textwrap.dedent(SWEEP) + textwrap.dedent(code)])
    return subprocess.run([sys.executable, *argv], capture_output=True, text=True, env=env,
                          timeout=1800)


def _lines(run) -> list:
    assert run.returncode == 0, run.stderr
    return run.stdout.split("\n")


@pytest.fixture(scope="module")
def warm(tmp_path_factory) -> Path:
    """A cache folder filled by an "auto" sweep's background compile."""
    require_numba()
    cache = tmp_path_factory.mktemp("sweep-cache")
    run = _run("""
        background_compile.BACKGROUND_SECONDS = 0.0   # (any sweep pays, here)
        first = sweep()
        print("numba" in sys.modules, len(background_compile.children()))
        (child,) = background_compile.children()
        print(child.wait(timeout=1700))
        again = sweep()
        print(np.array_equal(first.x_final, python.x_final),
              np.array_equal(again.x_final, python.x_final), "numba" in sys.modules)
        print(again.x_final.shape == (600, 8) and bool(again.success.all()))
        """, cache)
    lines = _lines(run)
    # the first sweep ran in the vectorised loop and never imported numba: a child did
    assert lines[0] == "False 1"
    assert lines[1] == "0"
    assert lines[2] == "True True True"      # the same bits; then numba, from the cache
    assert lines[3] == "True"
    assert run.stderr.count("compiling the sweep's loop with numba in the background") == 1
    return cache


def test_a_later_session_loads_the_sweep_without_compiling(warm):
    run = _run("""
        import numba
        from dynalab.compiled_batch import sweep_block
        from dynalab.solvers.loop_choice import LOOP_METHODS
        from dynalab.options import OdeOptions
        from dynalab.models import Scara
        block = sweep_block(Scara(), LOOP_METHODS["ode45"], OdeOptions(), False)
        supported = compiled_sweep.parallel_supported()
        print(compiled_sweep.sweep_cached(block), compiled_sweep.sweep_cached(block, True),
              supported)
        for backend in ("auto", "numba"):  # (one chunk of 600: the prange function)
            got = dynalab.sweep("scara", (0, 2), backend=backend, **dict(KW, chunk=None))
            print(backend, np.array_equal(got.x_final, python.x_final),
                  np.array_equal(got.success, python.success))
        whole = dynalab.sweep("scara", (0, 2), u=[[3, 2, 0, 30], [3, 1, 0, 20]],
                              backend="auto")
        one = dynalab.simulate("scara", (0, 2), u=[3, 1, 0, 20], backend="python")
        print(whole[1].solution.loop, np.array_equal(whole[1].x, one.x))
        entry = compiled_sweep.clear_sweeps()[compiled_sweep.sweep_key(block)]
        for fn in [entry[False]] + ([entry[True]] if supported else []):
            print(sum(fn.stats.cache_hits.values()), sum(fn.stats.cache_misses.values()))
        """, warm)
    lines = _lines(run)
    serial, prange, supported = lines[0].split()
    # serial and prange verified on disk (prange where this numba runs it:
    # compiled_sweep.parallel_supported, not numba 0.56 on aarch64)
    assert serial == "True" and prange == supported
    assert lines[1:3] == ["auto True True", "numba True True"]
    assert lines[3] == "compiled True"             # rows kept too: the serial function
    counters = [line for line in lines[4:] if line]
    assert counters == ["1 0"] * (2 if supported == "True" else 1)  # loaded, never compiled
    assert "compiling" not in run.stderr


def test_a_short_sweep_starts_no_compile_and_without_numba_imported_stays_python(warm):
    # the cache is warm, but numba is not imported and the sweep is short: the
    # vectorised loop, no child, no numba (the default threshold)
    run = _run("""
        got = sweep()
        print(len(background_compile.children()), "numba" in sys.modules,
              np.array_equal(got.x_final, python.x_final))
        """, warm)
    assert _lines(run)[0] == "0 False True"
    assert run.stderr == ""


def test_no_background_compile_where_the_compiled_sweep_cannot_run(tmp_path):
    require_numba()
    run = _run("""
        background_compile.BACKGROUND_SECONDS = 0.0
        dynalab.sweep("scara", (0, 0.5), u=lambda t: [3, 2, 0, 30], x0=np.zeros((3, 8)))
        dynalab.sweep("scara", (0, 0.5), u=[[3, 2, 0, 30]] * 3, solver="ode15s")
        dynalab.sweep("scara", (0, 0.5), u=[[3, 2, 0, 30]] * 3, backend="python")
        import os
        os.environ["DYNALAB_NO_BACKGROUND_COMPILE"] = "1"   # (the user's switch)
        sweep()
        print(len(background_compile.children()), "numba" in sys.modules)
        """, tmp_path)
    assert _lines(run)[0] == "0 False"


def _planted_pickle(marker: Path) -> bytes:
    class Plant:  # unpickling calls open(marker, "w"): the marker appears
        def __reduce__(self):
            return (open, (str(marker), "w"))
    return pickle.dumps(Plant())


def test_a_tampered_sweep_index_is_never_loaded(warm, tmp_path):
    cache = tmp_path / "cache"
    shutil.copytree(warm, cache)   # (the same secret: the tags still hold)
    pycache = cache / "numba" / "__pycache__"
    (index,) = [p for p in pycache.iterdir()
                if p.name.startswith("nbs_") and ".run_block-" in p.name
                and p.suffix == ".nbi"]
    marker = tmp_path / "marker"
    index.write_bytes(_planted_pickle(marker))
    run = _run("""
        got = sweep("numba")
        print(np.array_equal(got.x_final, python.x_final))
        """, cache)
    assert _lines(run)[0] == "True"
    assert f"compiling the sweep's ode45 loop for Scara (once; cached in {cache / 'numba'})" \
        in run.stderr
    assert not marker.exists()
    assert index.read_bytes() != _planted_pickle(marker)   # compiled and saved again


def test_dynalab_compile_sweep(warm, tmp_path):
    cache = tmp_path / "cache"
    shutil.copytree(warm, cache)
    check = _lines(_run("compile scara --solver ode45 --sweep --check", cache))
    assert check[1].startswith("scara ode45: cached (")
    assert check[2].startswith("scara ode45 sweep: cached (")
    again = _lines(_run("compile scara --solver ode45 --sweep", cache))
    assert again[2].startswith("scara ode45 sweep: already cached (")
    cold = _lines(_run("compile scara --solver ode45 --sweep --check", tmp_path / "empty"))
    assert cold[1:3] == ["scara ode45: not cached", "scara ode45 sweep: not cached"]
    spanish = _lines(_run("compile scara --solver ode45 --sweep --check --lang es", cache))
    assert spanish[2].startswith("scara ode45 barrido: en caché (")
