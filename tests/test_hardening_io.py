"""Issue 11, files and failures: no result is lost, every failure is one line.

* Writes are atomic: a write that fails halfway (full disk, simulated by a file
  object that raises ENOSPC after some bytes; Ctrl-C) leaves the old file byte for
  byte and no temporary file, and the message names the file.
* A figure that cannot be drawn keeps the data files (``run``) and the JSON (``compare``).
* ``compare --octave`` never deletes the user's ``<model>_octave.csv``.
* Options a solver does not use are refused; bad ``--tol``/``--timeout``/``--format``/
  ``--out`` are refused; Ctrl-C is one line and exit code 130.
"""

from __future__ import annotations

import errno
import json
import os
import select
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
from helpers import seconds

import dynalab
import dynalab._files
import dynalab.cli
from dynalab._files import FileWriteError, atomic_open
from dynalab.cli import main
from dynalab.simulate import FigureError, simulate


def run(capsys, *argv):
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


def assert_one_line_error(code, err, *words):
    assert code == 2, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("dynalab: error: "), err
    assert "Traceback" not in err
    for word in words:
        assert word in lines[0], lines[0]


class _FullDisk:
    """A file object that writes `budget` bytes, then fails as a full disk does."""

    def __init__(self, handle, budget):
        self._handle, self._left = handle, budget

    def write(self, data):
        if len(data) > self._left:
            self._handle.write(data[:self._left])  # the half-written part reaches the disk
            self._handle.flush()
            self._left = 0
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        self._left -= len(data)
        return self._handle.write(data)

    def __getattr__(self, name):
        return getattr(self._handle, name)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self._handle.close()


def _only(folder):
    return sorted(os.listdir(folder))


# ----------------------------------------------------------------------------- atomic


def test_atomic_open_replaces_only_when_complete(tmp_path):
    target = tmp_path / "a.txt"
    target.write_text("old")
    with atomic_open(target, "w") as fh:
        fh.write("new")
        assert target.read_text() == "old"  # not visible before the end
    assert target.read_text() == "new"
    assert oct(target.stat().st_mode & 0o777) != oct(0o600)  # like open(), not mkstemp
    for exc in (RuntimeError("boom"), KeyboardInterrupt()):
        with pytest.raises(type(exc)):
            with atomic_open(target, "w") as fh:
                fh.write("half")
                raise exc
        assert target.read_text() == "new" and _only(tmp_path) == ["a.txt"]


def test_atomic_open_names_the_target(tmp_path):
    with pytest.raises(FileWriteError) as info:
        with atomic_open(tmp_path / "no" / "such" / "folder.csv") as fh:
            fh.write("x")
    assert info.value.filename == str(tmp_path / "no" / "such" / "folder.csv")
    assert str(info.value).startswith(f"cannot write {tmp_path / 'no'}")


@pytest.mark.parametrize("fmt", ["csv", "mat", "png", "svg", "pdf"])
def test_full_disk_keeps_the_old_file(tmp_path, capsys, monkeypatch, fmt):
    code, _, err = run(capsys, "run", "pendulum", "--t", "0,2", "--format", fmt,
                       "--out", tmp_path)
    assert code == 0, err
    target = tmp_path / f"pendulum.{fmt}"
    before = target.read_bytes()
    real_open = open

    def fake_open(path, mode="r", *args, **kwargs):
        handle = real_open(path, mode, *args, **kwargs)
        return _FullDisk(handle, 100) if str(path).endswith(".tmp") else handle
    monkeypatch.setattr(dynalab._files, "open", fake_open, raising=False)
    code, out, err = run(capsys, "run", "pendulum", "--t", "0,3", "--format", fmt,
                         "--out", tmp_path)
    assert_one_line_error(code, err, f"cannot write {target}", "No space left on device")
    assert target.read_bytes() == before
    assert _only(tmp_path) == [target.name]  # no temporary left behind


def test_full_disk_in_export_m_keeps_the_old_files(tmp_path, capsys, monkeypatch):
    code, _, err = run(capsys, "export-m", "pendulum", "--out", tmp_path)
    assert code == 0, err
    before = {name: (tmp_path / name).read_bytes() for name in _only(tmp_path)}
    assert sorted(before) == ["pendulum_rhs.m", "pendulum_run.m"]
    real_open = open

    def fake_open(path, mode="r", *args, **kwargs):
        handle = real_open(path, mode, *args, **kwargs)
        return _FullDisk(handle, 50) if str(path).endswith(".tmp") else handle
    monkeypatch.setattr(dynalab._files, "open", fake_open, raising=False)
    code, _, err = run(capsys, "export-m", "pendulum", "--u", "0.5", "--out", tmp_path)
    assert_one_line_error(code, err, "cannot write", "pendulum_rhs.m", "No space left")
    assert {name: (tmp_path / name).read_bytes() for name in _only(tmp_path)} == before


def test_full_disk_in_compare_keeps_the_json(tmp_path, capsys, monkeypatch):
    simulate("pendulum", (0, 2)).to_csv(tmp_path / "ref.csv")
    out_dir = tmp_path / "out"
    out_dir.mkdir()
    (out_dir / "compare.json").write_text('{"old": true}\n')
    real_open = open

    def fake_open(path, mode="r", *args, **kwargs):
        handle = real_open(path, mode, *args, **kwargs)
        return _FullDisk(handle, 10) if str(path).endswith(".tmp") else handle
    monkeypatch.setattr(dynalab._files, "open", fake_open, raising=False)
    code, _, err = run(capsys, "compare", "pendulum", "--with", tmp_path / "ref.csv",
                       "--out", out_dir)
    assert_one_line_error(code, err, "compare.json", "No space left")
    assert (out_dir / "compare.json").read_text() == '{"old": true}\n'
    assert _only(out_dir) == ["compare.json"]


def test_replaced_files_are_said(tmp_path, capsys):
    argv = ("run", "pendulum", "--t", "0,1", "--format", "csv,png", "--out", tmp_path)
    code, out, _ = run(capsys, *argv)
    assert code == 0 and "(replaced)" not in out
    code, out, _ = run(capsys, *argv)
    assert f"wrote {tmp_path / 'pendulum.csv'} (replaced)" in out
    assert f"wrote {tmp_path / 'pendulum.png'} (replaced)" in out


# ----------------------------------------------------------------------------- figures


def _huge_result(*args, **kwargs):
    """A real run whose values span -1e308..1e308: matplotlib's tick locator overflows."""
    res = simulate("pendulum", (0, 1))
    res.x = res.x.copy()
    res.x[3, 0], res.x[5, 0] = 1e308, -1e308
    return res


def test_figure_that_cannot_be_drawn_keeps_the_csv(tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(sys.modules["dynalab.simulate"], "simulate", _huge_result)
    (tmp_path / "pendulum.png").write_bytes(b"old figure")
    code, out, err = run(capsys, "run", "pendulum", "--format", "png,csv", "--out", tmp_path)
    assert_one_line_error(code, err, f"cannot draw the figure {tmp_path / 'pendulum.png'}",
                          "too large to plot", "data files were written")
    assert f"wrote {tmp_path / 'pendulum.csv'}" in out  # data first, whatever the order
    data = np.loadtxt(tmp_path / "pendulum.csv", delimiter=",", skiprows=1)
    assert data.shape[0] == len(_huge_result().t) and data[3, 1] == 1e308
    assert (tmp_path / "pendulum.png").read_bytes() == b"old figure"
    assert _only(tmp_path) == ["pendulum.csv", "pendulum.png"]


def test_plot_raises_figure_error(tmp_path):
    with pytest.raises(FigureError, match="cannot draw the figure .*a.png"):
        _huge_result().plot(tmp_path / "a.png")
    with pytest.raises(FigureError, match="unknown format 'jpg'"):
        simulate("pendulum", (0, 1)).plot(tmp_path / "a.jpg")
    assert _only(tmp_path) == []


def test_x0_1e308_is_one_line(tmp_path, capsys):
    # The pendulum can be solved from there (trial steps that overflow are rejected, as in
    # Octave): the data is written, the figure cannot be drawn, one line says so.
    code, _, err = run(capsys, "run", "pendulum", "--x0", "1e308,1e308", "--format", "csv,png",
                       "--out", tmp_path)
    assert_one_line_error(code, err, "cannot draw the figure", "the data files were written")
    data = np.loadtxt(tmp_path / "pendulum.csv", delimiter=",", skiprows=1)
    assert data[0, 1] == 1e308 and data[-1, 0] == 10.0
    assert not (tmp_path / "pendulum.png").exists()
    code, _, err = run(capsys, "run", "duffing", "--x0", "1e308,1e308", "--out", tmp_path)
    assert_one_line_error(code, err, "cannot be evaluated", "--x0")


def test_compare_writes_json_when_the_figure_fails(tmp_path, capsys, monkeypatch):
    from matplotlib.figure import Figure

    simulate("pendulum", (0, 2)).to_csv(tmp_path / "ref.csv")

    def broken_savefig(self, *args, **kwargs):
        raise ValueError("arange: cannot compute length")
    monkeypatch.setattr(Figure, "savefig", broken_savefig)
    out_dir = tmp_path / "out"
    code, out, err = run(capsys, "compare", "pendulum", "--with", tmp_path / "ref.csv",
                         "--out", out_dir)
    assert_one_line_error(code, err, "cannot draw the figure", "compare.png",
                          "compare.json was written")
    data = json.loads((out_dir / "compare.json").read_text())
    assert data["max_rel_diff"] < 1e-12 and "cannot draw" in data["figure_error"]
    assert "png" not in data["files"] and "max_rel_diff" in out
    assert _only(out_dir) == ["compare.json"]


# ----------------------------------------------------------------------------- compare


def _fake_octave(tmp_path, body):
    path = tmp_path / "fake-octave"
    path.write_text(f"#!/bin/sh\n{body}\n")
    path.chmod(0o755)
    return str(path)


def _user_csv(folder):
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / "scara_octave.csv"
    path.write_bytes(b"t,q1\n0,1\n# my own notes\n")
    return path


def test_failed_octave_keeps_the_users_csv(tmp_path, capsys, monkeypatch):
    user = _user_csv(tmp_path / "out")
    before = user.read_bytes()
    monkeypatch.setenv("DYNALAB_OCTAVE", _fake_octave(tmp_path, "echo 'error: boom' >&2; exit 1"))
    code, _, err = run(capsys, "compare", "scara", "--octave", "--out", tmp_path / "out")
    assert_one_line_error(code, err, "octave-cli failed", "boom")
    assert user.read_bytes() == before
    assert _only(tmp_path / "out") == ["scara_octave.csv"]  # no work folder, no .m left


@pytest.mark.requires_octave
def test_real_octave_keeps_or_replaces_the_users_csv_and_says_so(tmp_path, capsys):
    user = _user_csv(tmp_path / "out")
    before = user.read_bytes()
    # Octave stopped by the timeout: the user's file is untouched
    code, _, err = run(capsys, "compare", "scara", "--octave", "--timeout", "0.01",
                       "--out", tmp_path / "out")
    assert_one_line_error(code, err, "did not finish within 0.01 s")
    assert user.read_bytes() == before and _only(tmp_path / "out") == ["scara_octave.csv"]
    # Octave finished: its output replaces the file, and the output says so
    code, out, err = run(capsys, "compare", "scara", "--octave", "--out", tmp_path / "out")
    assert code == 0, err
    assert f"wrote {user} (replaced)" in out
    assert user.read_text().startswith("t,q1,q2,q3,q4")
    assert not any(n.startswith(".dynalab-octave-") for n in _only(tmp_path / "out"))


def test_mat_x_of_wrong_rank(tmp_path, capsys):
    from scipy.io import savemat

    t = np.linspace(0, 1, 217)
    savemat(tmp_path / "bad.mat", {"t": t, "x": np.zeros((217, 2, 3))})
    code, _, err = run(capsys, "compare", "pendulum", "--with", tmp_path / "bad.mat",
                       "--out", tmp_path / "out")
    assert_one_line_error(code, err, "x must be 217 x 2", "got 217 x 2 x 3")


def test_compare_refuses_a_file_with_an_absurd_span(tmp_path, capsys):
    res = simulate("pendulum", (0, 10))
    res.to_csv(tmp_path / "ref.csv")
    lines = (tmp_path / "ref.csv").read_text().splitlines()
    last = lines[-1].split(",")
    last[0] = "1e9"  # was a 10 s run: a 1e9 s comparison run would not end (measured)
    (tmp_path / "big.csv").write_text("\n".join(lines + [",".join(last)]) + "\n")
    start = time.perf_counter()
    code, _, err = run(capsys, "compare", "pendulum", "--with", tmp_path / "big.csv",
                       "--out", tmp_path / "out")
    assert time.perf_counter() - start < seconds(5)
    assert_one_line_error(code, err, "big.csv", "from 10 to 1e+09 s", "--t")


# ----------------------------------------------------------------------------- flags


@pytest.mark.parametrize("argv, words", [
    (["compare", "pendulum", "--octave", "--timeout", "inf"], ("--timeout", "finite")),
    (["compare", "pendulum", "--octave", "--timeout", "nan"], ("--timeout", "finite")),
    (["compare", "pendulum", "--octave", "--timeout", "0"], ("--timeout", "> 0")),
    (["compare", "pendulum", "--with", "x.csv", "--tol", "nan"], ("--tol", "finite")),
    (["compare", "pendulum", "--with", "x.csv", "--tol", "inf"], ("--tol", "finite")),
    (["compare", "pendulum", "--with", "x.csv", "--tol", "-1"], ("--tol", ">= 0")),
    (["run", "pendulum", "--h", "0.01"], ("--h is only for", "ode45")),
    (["run", "pendulum", "--solver", "ode23", "--h", "0.01"], ("--h is only for",)),
    (["run", "pendulum", "--solver", "rk4", "--h", "0.01", "--reltol", "1e-6"],
     ("--reltol", "rk4")),
    (["run", "pendulum", "--solver", "euler", "--h", "0.01", "--abstol", "1e-6"],
     ("--abstol", "euler")),
    (["run", "pendulum", "--solver", "heun", "--h", "0.01", "--refine", "2"], ("--refine",)),
    (["run", "pendulum", "--solver", "rk4", "--h", "0.01", "--maxstep", "0.1"],
     ("--maxstep",)),
    (["run", "pendulum", "--solver", "rk4", "--h", "0.01", "--initialstep", "0.1"],
     ("--initialstep",)),
    (["run", "pendulum", "--solver", "rk4", "--h", "inf"], ("--h", "finite")),
    (["run", "pendulum", "--solver", "ode15s", "--refine", "2"], ("--refine", "ode15s")),
    (["run", "pendulum", "--format", ""], ("--format", "expected one or more")),
    (["run", "pendulum", "--format", ",,"], ("--format",)),
    (["run", "pendulum", "--out", ""], ("--out",)),
    (["run", "pendulum", "--out", "/".join(["d"] * 2000)], ("--out", "levels deep")),
    (["run", "pendulum", "--out", "n" * 300], ("--out", "255")),
    (["compare", "pendulum", "--octave", "--out", "/".join(["d"] * 2000)], ("--out",)),
    (["export-m", "pendulum", "--out", "/".join(["d"] * 2000)], ("--out",)),
])
def test_refused_flags(tmp_path, capsys, monkeypatch, argv, words):
    monkeypatch.chdir(tmp_path)
    code, _, err = run(capsys, *argv)
    assert_one_line_error(code, err, *words)
    assert _only(tmp_path) == []  # nothing written


def test_out_that_is_a_file(tmp_path, capsys):
    (tmp_path / "f").write_text("")
    code, _, err = run(capsys, "run", "pendulum", "--out", tmp_path / "f")
    assert_one_line_error(code, err, "not a folder")


def test_simulate_refuses_unused_arguments():
    opts = dynalab.odeset(RelTol=1e-6)
    with pytest.raises(ValueError, match="h is only for the fixed-step"):
        simulate("scara", (0, 1), solver="ode45", h=0.01)  # the fast path too
    with pytest.raises(ValueError, match=r"options \(RelTol\) are not used by .*'rk4'"):
        simulate("pendulum", (0, 1), solver="rk4", h=0.01, options=opts)
    with pytest.raises(ValueError, match="Refine is not used by ode15s"):
        simulate("pendulum", (0, 1), solver="ode15s", options=dynalab.odeset(Refine=2))
    # None or empty options are fine for the fixed-step solvers
    for options in (None, dynalab.odeset()):
        res = simulate("pendulum", (0, 1), solver="rk4", h=0.01, options=options)
        assert res.success


def test_main_catches_what_the_library_raises(capsys, monkeypatch):
    def boom(exc):
        def cmd(args):
            raise exc
        return cmd

    for exc, code, words in ((MemoryError(), 2, "out of memory"),
                             (RecursionError("deep"), 2, "too deeply nested"),
                             (OverflowError("math range error"), 2, "math range error"),
                             (KeyError("bug"), 2, "internal error"),
                             (KeyboardInterrupt(), 130, "interrupted")):
        monkeypatch.setattr(dynalab.cli, "cmd_demo", boom(exc))
        assert main(["demo"]) == code
        _, err = capsys.readouterr()
        assert len(err.strip().splitlines()) == 1 and words in err and "Traceback" not in err


def _sigint_as_from_a_terminal():
    """In the child: SIGINT at its default and not blocked, as a terminal gives it (a shell's
    background job passes it on ignored, a thread of the test process may have it blocked;
    either way Python would never see the Ctrl-C)."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)
    signal.pthread_sigmask(signal.SIG_UNBLOCK, [signal.SIGINT])


def test_ctrl_c_is_one_line_and_exit_130(tmp_path):
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    proc = subprocess.Popen([sys.executable, "-m", "dynalab", "run", "pendulum", "--t", "0,1e6",
                             "--format", "csv", "--out", str(tmp_path)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, env=env,
                            preexec_fn=_sigint_as_from_a_terminal)
    # the scenario line comes just before the run: past the imports (which take seconds on
    # the emulated arm64 stand-in), then a moment inside the solver
    ready, _, _ = select.select([proc.stdout], [], [], seconds(60))
    assert ready and proc.stdout.readline().startswith(b"pendulum: "), proc.communicate()
    time.sleep(0.5)
    assert proc.poll() is None, proc.communicate()
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=seconds(30))
    assert proc.returncode == 130, err
    # (progress lines of the long run may come first: the last line says it)
    lines = err.decode().strip().splitlines()
    assert lines[-1] == "dynalab: interrupted" and "Traceback" not in err.decode(), lines
    assert all(line.startswith("ode45: t = ") for line in lines[:-1]), lines
    assert _only(tmp_path) == []
