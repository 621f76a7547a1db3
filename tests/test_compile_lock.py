"""One compile of a cache entry at a time (``compiled_cache.compile_lock``).

Reference: the order of events, never a duration. A holder process takes the lock, says
so in a file, and writes a second file just before it lets go (by exiting, or killed):
whoever takes the lock next must find that second file already there. numba is not
needed: the lock is a file in dynalab's cache folder.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from dynalab.solvers import compiled_cache

pytestmark = pytest.mark.skipif(sys.platform == "win32", reason="flock is POSIX")

SRC = str(Path(__file__).resolve().parent.parent / "src")
ENTRY = "nbs_" + "0" * 40

HOLDER = """
import sys, time
from pathlib import Path
from dynalab.solvers import compiled_cache
held, released, mode = Path(sys.argv[1]), Path(sys.argv[2]), sys.argv[3]
with compiled_cache.compile_lock(sys.argv[4]):
    held.write_text("held")
    time.sleep(1.0)
    if mode == "exit":
        released.write_text("released")
    else:
        time.sleep(600)  # (killed while it holds the lock)
"""


def _holder(tmp_path, mode):
    cache = tmp_path / "cache"
    env = dict(os.environ, DYNALAB_CACHE_DIR=str(cache),
               PYTHONPATH=SRC + os.pathsep + os.environ.get("PYTHONPATH", ""))
    held, released = tmp_path / "held", tmp_path / "released"
    child = subprocess.Popen([sys.executable, "-c", HOLDER, str(held), str(released), mode,
                              ENTRY], env=env)
    deadline = time.monotonic() + 120
    while not held.exists():
        assert child.poll() is None, "the holder ended before it took the lock"
        assert time.monotonic() < deadline, "the holder never took the lock"
        time.sleep(0.02)
    return child, cache, released


def test_a_second_compile_waits_until_the_first_lets_go(tmp_path, monkeypatch):
    child, cache, released = _holder(tmp_path, "exit")
    monkeypatch.setenv("DYNALAB_CACHE_DIR", str(cache))
    try:
        with compiled_cache.compile_lock(ENTRY):
            assert released.exists()  # (taken only after the holder wrote it and let go)
    finally:
        child.wait(timeout=120)
    assert child.returncode == 0
    lock = cache / compiled_cache.SUBFOLDER / (ENTRY + ".lock")
    assert lock.is_file() and lock.stat().st_mode & 0o077 == 0
    # the lock is not part of the entry: its files and bytes do not count it
    assert compiled_cache.entry_files(str(lock.parent), ENTRY) == []


def test_a_holder_that_dies_releases_the_lock(tmp_path, monkeypatch):
    child, cache, released = _holder(tmp_path, "killed")
    monkeypatch.setenv("DYNALAB_CACHE_DIR", str(cache))
    os.kill(child.pid, signal.SIGKILL)
    child.wait(timeout=120)
    with compiled_cache.compile_lock(ENTRY):  # (would wait forever if the lock outlived it)
        assert not released.exists()
    assert child.returncode == -signal.SIGKILL


def test_no_usable_cache_means_no_lock_and_no_error(tmp_path, monkeypatch):
    blocked = tmp_path / "file"
    blocked.write_text("not a folder")
    monkeypatch.setenv("DYNALAB_CACHE_DIR", str(blocked))
    with compiled_cache.compile_lock(ENTRY):
        entered = True
    assert entered and blocked.read_text() == "not a folder"
