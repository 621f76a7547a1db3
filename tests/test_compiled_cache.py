"""numba's disk cache under dynalab's rule (dynalab.solvers.compiled_cache), and
``dynalab compile``.

References: the Python loop (``backend="python"``) bit for bit (``t``, every value, the
step counts), numba's own counters (``dispatcher.stats.cache_hits``/``cache_misses``: a
load from the cache is a hit, a compile a miss) and planted files: a pickle or a module
whose loading or running would create a marker file; the marker must never appear.

Compiles (2-15 s each here) are few: SCARA's ode45 loop once, in a subprocess
(``dynalab compile scara --solver ode45``), which the other processes load; the Van der
Pol ode23 loop once in this process, whose cache is copied for each tampering (each
tampering then costs one compile of that small loop).
"""

from __future__ import annotations

import os
import pickle
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

import dynalab
from dynalab.solvers import compiled, compiled_cache
from helpers import (COLD_RUN, assert_cold_run_without_numba, reload_in_process_crashes,
                     require_numba)

SRC = str(Path(__file__).resolve().parent.parent / "src")
SCARA = dict(u=[3, 2, 0, 30])


def _run(code_or_argv, cache: Path, cwd=None, lang="en") -> subprocess.CompletedProcess:
    env = dict(os.environ, PYTHONPATH=SRC + os.pathsep + os.environ.get("PYTHONPATH", ""),
               MPLBACKEND="Agg", DYNALAB_CACHE_DIR=str(cache), LANGUAGE=lang, LC_ALL="C")
    env.pop("NUMBA_CACHE_DIR", None)
    argv = (["-m", "dynalab", *code_or_argv] if isinstance(code_or_argv, list)
            else ["-c", textwrap.dedent(code_or_argv)])
    return subprocess.run([sys.executable, *argv], capture_output=True, text=True, env=env,
                          timeout=600, cwd=cwd)


@pytest.fixture(scope="module")
def warm(tmp_path_factory) -> Path:
    """A cache folder holding SCARA's ode45 loop, compiled by ``dynalab compile``."""
    require_numba()
    cache = tmp_path_factory.mktemp("warm")
    before = _run(["compile", "scara", "--solver", "ode45", "--check"], cache)
    assert before.returncode == 0, before.stderr
    assert before.stdout.splitlines()[-1] == "scara ode45: not cached"
    done = _run(["compile", "scara", "--solver", "ode45"], cache)
    assert done.returncode == 0, done.stderr
    assert done.stdout.splitlines()[0] == f"cache folder: {cache / 'numba'}"
    assert done.stdout.splitlines()[1].startswith("scara ode45: compiled in ")
    assert "cached (" in done.stdout.splitlines()[1]
    return cache


def test_check_after_compile(warm):
    run = _run(["compile", "scara", "--solver", "ode45", "--check"], warm)
    assert run.returncode == 0, run.stderr
    assert run.stdout.splitlines()[-1].startswith("scara ode45: cached (")
    files = sorted(p.name for p in (warm / "numba" / "__pycache__").iterdir())
    assert [name.rsplit(".", 1)[-1] for name in files] == ["nbc", "nbi"]
    assert (warm / "numba").stat().st_mode & 0o777 == 0o700


def test_second_process_loads_without_compiling(warm):
    run = _run("""
        import numpy as np, numba, dynalab
        from dynalab.solvers import compiled
        for backend in ("auto", "numba"):
            res = dynalab.simulate("scara", (0, 10), u=[3, 2, 0, 30], backend=backend)
            py = dynalab.simulate("scara", (0, 10), u=[3, 2, 0, 30], backend="python")
            assert res.solution.loop == "compiled", (backend, res.solution.loop)
            assert np.array_equal(res.t, py.t) and np.array_equal(res.x, py.x)
            a, b = res.solution.stats, py.solution.stats
            assert (a.nsteps, a.nfailed, a.nfevals) == (b.nsteps, b.nfailed, b.nfevals)
        (jit,) = compiled.clear_loops().values()
        print(sum(jit.stats.cache_hits.values()), sum(jit.stats.cache_misses.values()))
        """, warm)
    assert run.returncode == 0, run.stderr
    assert run.stdout.split() == ["1", "0"]          # loaded from the cache, not compiled
    assert "compiling" not in run.stderr


def test_cold_run_with_warm_cache_never_imports_numba(warm, tmp_path):
    assert_cold_run_without_numba(_run(COLD_RUN, warm, cwd=tmp_path), tmp_path)


def test_compile_in_spanish_and_bad_arguments(warm):
    run = _run(["compile", "scara", "--solver", "ode45", "--check", "--lang", "es"], warm)
    assert run.returncode == 0, run.stderr
    assert run.stdout.splitlines()[-1].startswith("scara ode45: en caché (")
    for argv in (["compile", "--solver", "ode15s"], ["compile", "nomodel"]):
        bad = _run(argv, warm)
        assert bad.returncode == 2 and len(bad.stderr.strip().splitlines()) == 1, bad.stderr


def test_compile_without_numba_says_how_to_install(tmp_path):
    run = _run("""
        import sys
        sys.modules["numba"] = None
        from dynalab.cli import main
        raise SystemExit(main(["compile", "--check"]))
        """, tmp_path)
    assert run.returncode == 2
    (line,) = run.stderr.strip().splitlines()
    assert 'pip install "dynalab[fast]"' in line and "apt install python3-numba" in line
    assert run.stdout == ""


# --------------------------------------------------------------- tampering, in this process

VDP = dict(u=None, solver="ode23")


@pytest.fixture(scope="module")
def source_cache(tmp_path_factory):
    """The Van der Pol ode23 loop compiled into a fresh cache (one compile)."""
    require_numba()
    cache = tmp_path_factory.mktemp("vdp")
    saved = compiled.clear_loops()
    old = os.environ.get("DYNALAB_CACHE_DIR")
    os.environ["DYNALAB_CACHE_DIR"] = str(cache)
    try:
        res = dynalab.simulate("vanderpol", (0, 5), backend="numba", **VDP)
        assert res.solution.loop == "compiled"
    finally:
        if old is None:
            del os.environ["DYNALAB_CACHE_DIR"]
        else:
            os.environ["DYNALAB_CACHE_DIR"] = old
        compiled.clear_loops()
        compiled.restore_loops(saved)
    entry = next(p.stem for p in (cache / "numba").glob("*.py"))
    yield cache, entry
    compiled.clear_loops()


def _planted_pickle(marker: Path) -> bytes:
    class Plant:  # unpickling calls open(marker, "w"): the marker appears
        def __reduce__(self):
            return (open, (str(marker), "w"))
    return pickle.dumps(Plant())


def _copy(source_cache, tmp_path) -> tuple:
    cache = tmp_path / "cache"
    shutil.copytree(source_cache[0], cache)   # (the same secret: the tags still hold)
    numba_dir = cache / "numba"
    files = {p.suffix: p for p in (numba_dir / "__pycache__").iterdir()}
    return cache, numba_dir, numba_dir / f"{source_cache[1]}.py", files[".nbi"], files[".nbc"]


def _run_here(cache, monkeypatch) -> tuple:
    """Van der Pol ode23 with backend="numba" from ``cache``: (result, hits, misses)."""
    monkeypatch.setenv("DYNALAB_CACHE_DIR", str(cache))
    saved = compiled.clear_loops()
    try:
        res = dynalab.simulate("vanderpol", (0, 5), backend="numba", **VDP)
        (jit,) = compiled.clear_loops().values()
    finally:
        compiled.restore_loops(saved)
    py = dynalab.simulate("vanderpol", (0, 5), backend="python", **VDP)
    assert res.solution.loop == "compiled"
    assert np.array_equal(res.t, py.t) and np.array_equal(res.x, py.x)
    return res, sum(jit.stats.cache_hits.values()), sum(jit.stats.cache_misses.values())


def test_copy_with_its_tags_loads(source_cache, tmp_path, monkeypatch):
    if reload_in_process_crashes():  # (test_second_process_loads_without_compiling: a new one)
        pytest.skip("this numba crashes running a cached loop loaded again in one process "
                    "(numba < 0.57 on aarch64: helpers.reload_in_process_crashes)")
    cache, *_rest = _copy(source_cache, tmp_path)
    assert _run_here(cache, monkeypatch)[1:] == (1, 0)


@pytest.mark.parametrize("what", ["module", "nbi", "nbc", "missing tag", "open folder"])
def test_tampered_files_are_never_loaded(source_cache, tmp_path, monkeypatch, what):
    cache, numba_dir, module, nbi, nbc = _copy(source_cache, tmp_path)
    monkeypatch.setenv("DYNALAB_CACHE_DIR", str(cache))
    marker = tmp_path / "marker"
    if what == "module":
        module.write_text(module.read_text() + f"\nopen({str(marker)!r}, 'w')\n")
    elif what in ("nbi", "nbc"):
        (nbi if what == "nbi" else nbc).write_bytes(_planted_pickle(marker))
    else:  # a planted index that has no tag (the tags file names only the module)
        tags = numba_dir / f"{source_cache[1]}.tags"
        tags.write_text(tags.read_text().splitlines()[0] + "\n")
        nbi.write_bytes(_planted_pickle(marker))
        if what == "open folder":
            numba_dir.chmod(0o755)
    assert compiled_cache.verified(source_cache[1]) is False
    _res, hits, misses = _run_here(cache, monkeypatch)
    assert not marker.exists()
    assert (hits, misses) == (0, 1)                    # compiled again
    assert compiled_cache.verified(source_cache[1])    # and tagged again
    assert numba_dir.stat().st_mode & 0o777 == 0o700


def test_foreign_folder_is_not_used(source_cache, tmp_path, monkeypatch):
    cache, numba_dir, module, nbi, nbc = _copy(source_cache, tmp_path)
    before = {p: p.read_bytes() for p in (module, nbi, nbc)}
    monkeypatch.setenv("DYNALAB_CACHE_DIR", str(cache))
    uid = os.geteuid()
    monkeypatch.setattr(os, "geteuid", lambda: uid + 1)    # the folder is someone else's
    assert compiled_cache.folder() is None
    _res, hits, misses = _run_here(cache, monkeypatch)
    assert (hits, misses) == (0, 1)                    # compiled in memory
    assert {p: p.read_bytes() for p in before} == before  # nothing read or written there


def test_numba_cache_dir_set_means_memory_only(source_cache, tmp_path, monkeypatch):
    import numba

    cache, _numba_dir, *_files = _copy(source_cache, tmp_path)
    monkeypatch.setattr(numba.config, "CACHE_DIR", str(tmp_path / "elsewhere"), raising=False)
    _res, hits, misses = _run_here(cache, monkeypatch)
    assert (hits, misses) == (0, 1)
    assert not (tmp_path / "elsewhere").exists()
