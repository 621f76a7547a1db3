"""``dynalab compare``: against the real octave-cli, against CSV and .mat files, and every failure path."""

from __future__ import annotations

import json
import os
import stat

import numpy as np
import pytest

from dynalab.cli import main
from dynalab.compare import CompareError, compare_with_file, read_results, run_octave_script
from dynalab.models import FurutaPendulum, Scara
from dynalab.simulate import simulate


def run(capsys, *argv):
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


def assert_one_line_error(code, err, *words):
    assert code == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("dynalab: error: "), err
    assert "Traceback" not in err
    for word in words:
        assert word in lines[0], lines[0]


@pytest.fixture(scope="module")
def scara_octave(tmp_path_factory, requires_octave):
    """``dynalab compare scara --octave`` (the paper's run), once for the module."""
    out = tmp_path_factory.mktemp("cmp_scara")
    code = main(["compare", "scara", "--octave", "--out", str(out)])
    assert code == 0
    return out


# ----------------------------------------------------------------------------- --octave


def test_compare_octave_paper_run(scara_octave):
    data = json.loads((scara_octave / "compare.json").read_text())
    assert data["model"] == "scara" and data["reference"].startswith("GNU Octave")
    assert data["octave_version"][0].isdigit()
    assert data["n_points"] == 49  # Octave 7.3: one row per step, the paper run's 48 steps
    assert data["dynalab_stats"]["nsteps"] == 48 and data["dynalab_rows"] == 193
    assert "dense output" in data["alignment"]
    assert set(data["max_abs_diff"]) == {"q1", "q2", "q3", "q4", "dq1", "dq2", "dq3", "dq4"}
    assert data["max_rel_diff"] < 1e-12
    assert data["tolerances"] == {"RelTol": 1e-3, "AbsTol": 1e-6}
    assert (scara_octave / "compare.png").stat().st_size > 20000
    for name in ("scara_rhs.m", "scara_run.m", "scara_octave.csv"):
        assert (scara_octave / name).is_file()


def test_compare_octave_with_scenario_flags(tmp_path, capsys, requires_octave):
    code, out, err = run(capsys, "compare", "furuta", "--octave", "--u", "0.02*sin(2*pi*t)",
                         "--t", "0,2", "--set", "b0=0.001", "--reltol", "1e-6",
                         "--abstol", "1e-9", "--x0", "0,0.05,0,0", "--tol", "1e-9",
                         "--out", tmp_path)
    assert code == 0, err
    assert "max_rel_diff" in out and "th1" in out and "dth0" in out
    data = json.loads((tmp_path / "compare.json").read_text())
    assert data["tolerances"] == {"RelTol": 1e-6, "AbsTol": 1e-9}
    assert data["model_repr"] == "FurutaPendulum(b0=0.001)"
    assert data["max_rel_diff"] < 1e-9
    assert "b0 = 0.001;" in (tmp_path / "furuta_rhs.m").read_text()


def test_tol_flag_fails_a_loose_comparison(scara_octave, tmp_path, capsys):
    # Compare the Octave run of the paper's SCARA with another tolerance: differs at 1e-3
    code, out, _ = run(capsys, "compare", "scara", "--with", scara_octave / "scara_octave.csv",
                       "--reltol", "1e-8", "--tol", "1e-6", "--out", tmp_path)
    assert code == 1 and "exceeds --tol" in out


# ----------------------------------------------------------------------------- --with


def test_compare_with_octave_csv(scara_octave, tmp_path, capsys):
    code, out, err = run(capsys, "compare", "scara", "--with", scara_octave / "scara_octave.csv",
                         "--out", tmp_path)
    assert code == 0, err
    data = json.loads((tmp_path / "compare.json").read_text())
    assert data["n_points"] == 49 and data["max_rel_diff"] < 1e-12
    assert data["reference"] == "scara_octave.csv" and data["tspan"] == [0.0, 10.0]
    assert "octave_version" not in data
    assert (tmp_path / "compare.png").is_file()
    assert "q1" in out and "max_rel_diff" in out


def test_compare_with_dynalab_csv_and_mat(tmp_path, capsys):
    # dynalab's own files (CSV with input columns, .mat with t and x): identical
    res = simulate(Scara(), (0, 10), u=[3, 2, 0, 30])
    res.to_csv(tmp_path / "run.csv")
    res.to_mat(tmp_path / "run.mat")
    for name in ("run.csv", "run.mat"):
        code, out, err = run(capsys, "compare", "scara", "--with", tmp_path / name,
                             "--out", tmp_path / name.replace(".", "_"))
        assert code == 0, err
        data = json.loads((tmp_path / name.replace(".", "_") / "compare.json").read_text())
        assert data["n_points"] == len(res.t)
        assert data["max_rel_diff"] < 1e-14


def test_mat_variants(tmp_path):
    from scipy.io import savemat

    model = FurutaPendulum()
    res = simulate(model, (0, 2))
    t, x = res.t[::4], res.x[::4]
    # per-state variables (e.g. logged signals), as row vectors
    savemat(tmp_path / "per_state.mat", {"tout": t[None, :], **{n: x[:, k][None, :] for k, n in
                                                                enumerate(model.state_names)}})
    savemat(tmp_path / "transposed.mat", {"t": t, "x": x.T})  # x as 4 x n
    for name in ("per_state.mat", "transposed.mat"):
        t_read, x_read = read_results(tmp_path / name, model)
        np.testing.assert_array_equal(t_read, t)
        np.testing.assert_array_equal(x_read, x)
    cmp = compare_with_file(model, tmp_path / "per_state.mat", tmp_path / "out")
    assert cmp.max_rel_diff < 1e-14 and cmp.to_dict()["n_points"] == len(t)


def test_csv_columns_in_any_order_and_headerless(tmp_path):
    model = FurutaPendulum()
    res = simulate(model, (0, 1))
    t, x = res.t.tolist(), res.x.tolist()
    (tmp_path / "reordered.csv").write_text(
        "t,dth1,th0,dth0,th1\n" + "".join(f"{a!r},{d!r},{b!r},{c!r},{e!r}\n" for a, (b, e, c, d)
                                          in zip(t, x)))
    np.testing.assert_array_equal(read_results(tmp_path / "reordered.csv", model)[1], res.x)
    (tmp_path / "plain.csv").write_text("".join(",".join(repr(v) for v in (ti, *xi)) + "\n"
                                                for ti, xi in zip(t, x)))
    np.testing.assert_array_equal(read_results(tmp_path / "plain.csv", model)[0], res.t)


# ----------------------------------------------------------------------------- failures


def _fake_octave(tmp_path, body):
    path = tmp_path / "fake-octave"
    path.write_text("#!/bin/sh\n" + body + "\n")
    path.chmod(path.stat().st_mode | stat.S_IEXEC)
    return str(path)


def test_octave_missing(tmp_path, capsys, monkeypatch):
    monkeypatch.setenv("DYNALAB_OCTAVE", str(tmp_path / "no-such-octave"))
    code, _, err = run(capsys, "compare", "scara", "--octave", "--out", tmp_path)
    assert_one_line_error(code, err, "Octave not found")


@pytest.mark.parametrize("body, words", [
    ("echo 'error: something broke' >&2; exit 1", ("octave-cli failed", "something broke")),
    ("exit 0", ("did not write",)),
    ("sleep 5", ("did not finish within 0.5 s",)),
])
def test_octave_failing(tmp_path, capsys, monkeypatch, body, words):
    monkeypatch.setenv("DYNALAB_OCTAVE", _fake_octave(tmp_path, body))
    code, _, err = run(capsys, "compare", "vanderpol", "--octave", "--timeout", "0.5",
                       "--out", tmp_path / "out")
    assert_one_line_error(code, err, *words)


@pytest.mark.requires_octave
def test_real_octave_error_is_reported(tmp_path):
    (tmp_path / "broken_run.m").write_text("x = [1 2] * [3 4];\n")
    with pytest.raises(CompareError, match="octave-cli failed.*error: .*nonconformant"):
        run_octave_script(str(tmp_path), "broken_run")


FURUTA_HEADER = "t,th0,th1,dth0,dth1\n"


@pytest.mark.parametrize("name, content, words", [
    ("cols.csv", "t,th0,th1,dth0\n0,0,0,0\n", ("no column for the state(s) dth1",)),
    ("extra.csv", "t,th0,th1,dth0,dth1,foo\n0,0,0,0,0,0\n", ("unknown column 'foo'",)),
    ("first.csv", "time_s,th0,th1,dth0,dth1\n0,0,0,0,0\n", ("first column must be t",)),
    ("text.csv", FURUTA_HEADER + "0,0,0,0,0\n0.5,0,abc,0,0\n", ("line 3", "not a number")),
    ("short.csv", FURUTA_HEADER + "0,0,0,0,0\n0.5,0,0\n", ("line 3", "3 values")),
    ("nan.csv", FURUTA_HEADER + "0,0,0,0,0\n0.5,0,NaN,0,0\n", ("line 3", "not finite")),
    ("empty.csv", "", ("empty",)),
    ("header.csv", FURUTA_HEADER, ("no data rows",)),
    ("back.csv", FURUTA_HEADER + "0,0,0,0,0\n1,0,0,0,0\n0.5,0,0,0,0\n", ("must not decrease",)),
    ("plain.csv", "0,0,0\n", ("no header",)),
    ("late.csv", FURUTA_HEADER + "0,0,0,0,0\n12,0,0,0,0\n", ("outside the simulated span",)),
    ("bad.mat", "this is not a mat file", ("not a MATLAB .mat file",)),
])
def test_malformed_files(tmp_path, capsys, name, content, words):
    (tmp_path / name).write_text(content)
    args = ["--t", "0,10"] if name == "late.csv" else []
    code, _, err = run(capsys, "compare", "furuta", "--with", tmp_path / name, *args,
                       "--out", tmp_path / "out")
    assert_one_line_error(code, err, *words)
    assert not (tmp_path / "out" / "compare.json").exists()


def test_malformed_mat_files(tmp_path, capsys):
    from scipy.io import savemat

    savemat(tmp_path / "no_t.mat", {"x": np.zeros((3, 4))})
    savemat(tmp_path / "shape.mat", {"t": np.arange(3.0), "x": np.zeros((3, 5))})
    savemat(tmp_path / "missing.mat", {"t": np.arange(3.0), "th0": np.zeros(3)})
    savemat(tmp_path / "strings.mat", {"t": np.arange(3.0), "x": np.array(["a", "b"])})
    for name, words in (("no_t.mat", ("no variable t",)), ("shape.mat", ("3 x 4", "3 x 5")),
                        ("missing.mat", ("th1", "dth0")), ("strings.mat", ("not a numeric",))):
        code, _, err = run(capsys, "compare", "furuta", "--with", tmp_path / name,
                           "--out", tmp_path / "out")
        assert_one_line_error(code, err, *words)


def test_other_user_errors(tmp_path, capsys):
    for argv, words in (
        (["compare", "furuta", "--with", tmp_path / "nope.csv"], ("no such file",)),
        (["compare", "furuta"], ("--octave", "--with")),
        (["compare", "furuta", "--octave", "--with", "a.csv"], ("not allowed",)),
        (["compare", "nosuch", "--octave"], ("unknown model",)),
        (["compare", "furuta", "--octave", "--u", "os.system('ls')"], ("not allowed",)),
        (["compare", "furuta", "--octave", "--solver", "rk4"], ("invalid choice",)),
        (["export-m", "scara", "--u", "1,2"], ("needs 4 values",)),
        (["export-m", "furuta", "--x0", "1,2"], ("--x0 needs 4",)),
    ):
        code, _, err = run(capsys, *argv, "--out", tmp_path / "out")
        assert_one_line_error(code, err, *words)


def test_export_m_command(tmp_path, capsys):
    code, out, err = run(capsys, "export-m", "pendulum", "--u", "2*sin(t) - 0.1*dth",
                         "--t", "0,5", "--x0", "0.5,0", "--maxstep", "0.01", "--out", tmp_path)
    assert code == 0, err
    assert "pendulum_rhs.m" in out and "pendulum_run.m" in out
    rhs = (tmp_path / "pendulum_rhs.m").read_text()
    run_m = (tmp_path / "pendulum_run.m").read_text()
    assert "u = [((2 * sin(t)) - (0.1 * x(2)))];" in rhs
    assert "tspan = [0 5];" in run_m and "x0 = [0.5; 0];" in run_m and "'MaxStep', 0.01" in run_m
    assert os.path.getsize(tmp_path / "pendulum_rhs.m") > 500
