"""Issue 13: ``export-m --control`` and ``compare --octave --control`` on the command line.

The reference is GNU Octave run at test time on the exported files: its ode45 closes the
loop (or calls ode45 once per sample for ``--Ts``), and its CSV is compared with dynalab's
run of the same scenario. dynalab's ode45 takes Octave's steps, so the runs differ only
by the rounding of the law's and the model's arithmetic: a stable loop keeps that near
machine precision (bounds 1e-12 relative, 1e-10 for the stiff continuous LQR below; the SCARA's computed torque cancels the
dynamics, and its error estimate is a difference of nearly equal numbers: 1e-9).
"""

from __future__ import annotations

import contextlib
import csv
import io
import json
import os

import numpy as np
import pytest

from dynalab.cli import main


def run(*argv):
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main(list(argv))
    return code, out.getvalue(), err.getvalue()


def comparison(folder):
    with open(os.path.join(folder, "compare.json")) as handle:
        return json.load(handle)


@pytest.mark.requires_octave
def test_compare_lqr_in_octave_matches(tmp_path):
    code, out, err = run("compare", "furuta", "--octave", "--control", "lqr",
                         "--out", str(tmp_path))
    assert code == 0, err
    report = comparison(tmp_path)
    # The scenario's LQR (R = 1) has a fast closed-loop pole (about -173 1/s): at the default
    # RelTol ode45's steps sit on that pole's stability boundary, where the error estimate
    # is the fast mode's tiny residue and rounding of the law moves it a little (measured
    # 1.5e-12; the R = 10 design of test_export_control.py stays at 5e-15).
    assert report["max_rel_diff"] < 1e-10
    # Octave's own rows: balanced by 5 s (the settling bound |th1| < 1e-3 rad).
    with open(tmp_path / "furuta_lqr_octave.csv") as handle:
        rows = list(csv.reader(handle))
    header, data = rows[0], np.array(rows[1:], dtype=float)
    assert abs(data[-1, header.index("th1")]) < 1e-3
    assert "max_rel_diff" in out


@pytest.mark.requires_octave
def test_compare_sampled_lqr_sample_by_sample(tmp_path):
    code, out, err = run("compare", "furuta", "--octave", "--control", "lqr", "--Ts", "0.01",
                         "--t", "0,0.5", "--out", str(tmp_path))
    assert code == 0, err
    samples = comparison(tmp_path)["samples"]
    assert samples["n"] == 50 and samples["Ts"] == 0.01
    assert samples["max_abs_diff_t"] == 0.0
    assert samples["max_rel_diff_x"] < 1e-12 and samples["max_rel_diff_u"] < 1e-12
    assert "samples: 50" in out


@pytest.mark.requires_octave
def test_export_computed_torque_runs_in_octave(tmp_path):
    code, out, err = run("compare", "scara", "--octave", "--control", "computed-torque",
                         "--out", str(tmp_path))
    assert code == 0, err
    assert comparison(tmp_path)["max_rel_diff"] < 1e-9


def test_export_m_control_writes_three_files(tmp_path):
    code, out, err = run("export-m", "furuta", "--control", "lqr", "--umax", "0.5",
                         "--out", str(tmp_path))
    assert code == 0, err
    names = sorted(os.listdir(tmp_path))
    assert names == ["furuta_lqr_ctrl.m", "furuta_lqr_rhs.m", "furuta_lqr_run.m"]
    assert "octave-cli furuta_lqr_run.m" in out


@pytest.mark.parametrize("argv, words", [
    (("export-m", "furuta", "--control", "swing-up"), ("Switched", "hand-over")),
    (("compare", "furuta", "--with", "x.csv", "--control", "lqr"), ("--octave",)),
    (("export-m", "furuta", "--umax", "1"), ("--umax", "--control")),
    (("export-m", "furuta", "--control", "lqr", "--u", "1"), ("--u",)),
    (("export-m", "pendulum", "--control", "lqr"), ("--control", "furuta")),
    (("compare", "furuta", "--octave", "--control", "fly"), ("fly",)),
])
def test_bad_control_exports_say_one_line(tmp_path, argv, words):
    code, out, err = run(*argv, "--out", str(tmp_path / "o"))
    assert code == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("dynalab: error:")
    for word in words:
        assert word in lines[0]
    assert not (tmp_path / "o").exists() or not os.listdir(tmp_path / "o")
