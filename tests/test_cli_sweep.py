"""``dynalab sweep MODEL ...`` (issue 18): the files it writes against ``dynalab.sweep``.

References: ``dynalab.sweep`` called with the same arguments (bit for bit: same seed,
same grid), the distributions' own draws (``Distribution.sample``), ``np.meshgrid(...,
indexing="ij")`` for the grid order, ``simulate`` of one variant for the stored runs.
Most runs are in-process (``cli.main``); the ones about stderr and the locale are
subprocesses.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys

import numpy as np
import pytest

import dynalab
from helpers import pyarrow_usable, require_distributed
from dynalab import cli, dist
from dynalab.cli_sweep import parse_quantiles, parse_times
from dynalab.ensembles.sample_text import parse_sample
from dynalab.ensembles.store import load_store
from dynalab.models import Scara

U0 = [3.0, 2.0, 0.0, 30.0]
BASE = ["sweep", "scara", "--t", "0,0.4", "--u", "3,2,0,30", "--output", "final"]
SRC = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "src")


def _csv(path):
    with open(path, encoding="utf-8") as fh:
        header = fh.readline().strip().split(",")
    return header, np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)


def _run(capsys, *args):
    code = cli.main(list(args))
    out, err = capsys.readouterr()
    return code, out, err


def _final_columns(res):
    return np.column_stack([res.x_final, res.t_final])


def test_final_csv_equals_sweep_bit_for_bit(tmp_path, capsys):
    code, out, err = _run(capsys, *BASE, "--sample", "m1=normal(15,1)", "--sample",
                          "x0[0]=uniform(-0.1,0.1)", "-n", "9", "--seed", "4", "--chunk", "4",
                          "--out", str(tmp_path))
    assert code == 0 and err == ""
    assert "9 variants, 0 failed" in out and "seed:" not in out
    ref = dynalab.sweep(Scara(), (0, 0.4), u=U0, n=9, seed=4, output="final",
                        x0=[dist.uniform(-0.1, 0.1), 0, 0, 0, 0, 0, 0, 0],
                        params={"m1": dist.normal(15, 1)})
    header, data = _csv(tmp_path / "final.csv")
    assert header == ["index", "m1", "x0[0]", *Scara().state_names, "t_final", "success"]
    np.testing.assert_array_equal(data[:, 0], np.arange(9))
    np.testing.assert_array_equal(data[:, 1], dist.normal(15, 1).sample(4, "params.m1", 0, 9))
    np.testing.assert_array_equal(data[:, 2], dist.uniform(-0.1, 0.1).sample(4, "x0[0]", 0, 9))
    np.testing.assert_array_equal(data[:, 3:-1], _final_columns(ref))
    np.testing.assert_array_equal(data[:, -1], 1)


def test_vary_grid_order_is_meshgrid_ij(tmp_path, capsys):
    code, out, _err = _run(capsys, *BASE, "--vary", "m1=10:20:3", "--vary", "B1=0:0.3:4",
                           "--out", str(tmp_path))
    assert code == 0 and "12 variants, 0 failed" in out
    m1, b1 = np.meshgrid(np.linspace(10, 20, 3), np.linspace(0, 0.3, 4), indexing="ij")
    header, data = _csv(tmp_path / "final.csv")
    assert header[1:3] == ["m1", "B1"]
    np.testing.assert_array_equal(data[:, 1], m1.ravel())
    np.testing.assert_array_equal(data[:, 2], b1.ravel())
    ref = dynalab.sweep(Scara(), (0, 0.4), u=U0, output="final",
                        params={"m1": m1.ravel(), "B1": b1.ravel()})
    np.testing.assert_array_equal(data[:, 3:-1], _final_columns(ref))


def test_vary_and_sample_give_n_samples_per_grid_point(tmp_path, capsys):
    code, out, _err = _run(capsys, *BASE, "--vary", "m1=10:20:3", "--sample",
                           "B1=uniform(0,0.2)", "-n", "4", "--seed", "9", "--out", str(tmp_path))
    assert code == 0 and "12 variants, 0 failed" in out
    _header, data = _csv(tmp_path / "final.csv")
    np.testing.assert_array_equal(data[:, 1], np.repeat(np.linspace(10, 20, 3), 4))
    np.testing.assert_array_equal(data[:, 2], dist.uniform(0, 0.2).sample(9, "params.B1", 0, 12))


def test_model_file_with_sampled_state_and_input_equals_sweep(tmp_path, capsys):
    pendulum = os.path.join(os.path.dirname(SRC), "examples", "models", "damped_pendulum.toml")
    code, out, _err = _run(capsys, "sweep", pendulum, "--t", "0,1", "--vary", "b=0:0.4:3",
                           "--sample", "x0[0]=normal(1,0.1)", "--sample", "u[0]=uniform(0,0.1)",
                           "-n", "2", "--seed", "1", "--output", "final", "--out", str(tmp_path))
    assert code == 0 and "6 variants, 0 failed" in out
    ref = dynalab.sweep(pendulum, (0, 1), x0=[dist.normal(1, 0.1), 0.0],
                        u=[dist.uniform(0, 0.1)], n=6, seed=1, output="final",
                        params={"b": np.repeat(np.linspace(0, 0.4, 3), 2)})
    header, data = _csv(tmp_path / "final.csv")
    assert header == ["index", "b", "x0[0]", "u[0]", "th", "dth", "t_final", "success"]
    np.testing.assert_array_equal(data[:, 2], dist.normal(1, 0.1).sample(1, "x0[0]", 0, 6))
    np.testing.assert_array_equal(data[:, 3], dist.uniform(0, 0.1).sample(1, "u[0]", 0, 6))
    np.testing.assert_array_equal(data[:, 4:-1], _final_columns(ref))


GOOD = [("m1=normal(15,1.5)", ("params", "m1", dist.normal(15, 1.5))),
        ("  x0[2] = uniform( -0.1 , 0.1 ) ", ("x0", 2, dist.uniform(-0.1, 0.1))),
        ("u[0]=lognormal(0,0.25)", ("u", 0, dist.lognormal(0, 0.25))),
        ("B1=normal(1e-3,2.5E-4)", ("params", "B1", dist.normal(1e-3, 2.5e-4))),
        ("m1=uniform(.5,+2.)", ("params", "m1", dist.uniform(0.5, 2.0)))]


@pytest.mark.parametrize("text, expected", GOOD)
def test_sample_grammar_good_texts(text, expected):
    assert parse_sample(text) == expected


BAD = [("m1", "expected NAME=DIST(a,b)"),
       ("1m=normal(0,1)", "expected NAME=DIST(a,b)"),
       ("m1=normal", "after '=' expected a distribution"),
       ("m1=gauss(0,1)", "unknown distribution 'gauss'"),
       ("m1=normal(15)", "takes two numbers"),
       ("m1=normal(1,2,3)", "takes two numbers"),
       ("m1=normal(__import__('os').getcwd(),1)", "after '=' expected a distribution"),
       ("m1=normal(pi,1)", "takes two numbers"),
       ("m1=normal(1,-1)", "std must be >= 0"),
       ("m1=normal(1e999,1)", "must be finite"),
       ("x0[8]=normal(0,1)", "x0 has 8 entries (index 0 to 7)")]


@pytest.mark.parametrize("text, message", BAD)
def test_sample_grammar_bad_text_one_line_exit_2_nothing_written(tmp_path, capsys, text, message):
    out_dir = tmp_path / "out"
    code, _out, err = _run(capsys, *BASE, "--sample", text, "-n", "3", "--seed", "1",
                           "--out", str(out_dir))
    assert code == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("dynalab: error: --sample")
    assert message in lines[0]
    assert not out_dir.exists()


@pytest.mark.parametrize("args, message", [
    (["--vary", "m1=10:20"], "expected NAME=a:b:n"),
    (["--vary", "m1=10:20:1"], "n >= 2"),
    (["--vary", "m1=1:2:3", "--vary", "m1=1:2:3"], "m1 is given twice"),
    (["--sample", "m1=normal(15,1)"], "--sample needs -n N"),
    (["-n", "5"], "-n is the number of samples"),
    (["--vary", "m1=1:2:3", "--sample", "m1=normal(15,1)", "-n", "2"], "both --vary and"),
    (["--local", "--client", "tcp://127.0.0.1:8786"], "not allowed with argument"),
    (["--vary", "nosuch=1:2:3"], "has no parameter 'nosuch'"),
])
def test_bad_flags_one_line_exit_2(tmp_path, capsys, args, message):
    code, _out, err = _run(capsys, *BASE, *args, "--out", str(tmp_path / "out"))
    assert code == 2 and len(err.strip().splitlines()) == 1 and message in err
    assert not (tmp_path / "out").exists()


def _subprocess(args, **env):
    environ = {**os.environ, "PYTHONPATH": SRC, "MPLBACKEND": "Agg", **env}
    for name, value in env.items():
        if value is None:
            environ.pop(name)
    return subprocess.run([sys.executable, "-m", "dynalab", *args], capture_output=True,
                          text=True, env=environ, timeout=120)


def test_bad_text_in_a_subprocess_has_no_traceback(tmp_path):
    run = _subprocess([*BASE, "--sample", "m1=normal(15;1)", "-n", "3", "--out",
                       str(tmp_path / "out")])
    assert run.returncode == 2 and "Traceback" not in run.stderr
    assert run.stderr.strip() == ("dynalab: error: --sample 'm1=normal(15;1)': normal( ) takes "
                                  "two numbers separated by a comma, got '15;1'")
    assert not (tmp_path / "out").exists()


def test_seed_printed_when_not_given_and_repeatable(tmp_path, capsys):
    sample = ["--sample", "m1=normal(15,1)", "-n", "5"]
    code, out, _err = _run(capsys, *BASE, *sample, "--out", str(tmp_path / "a"))
    assert code == 0
    found = re.search(r"seed: (\d+) \(repeat this run with --seed (\d+)\)", out)
    assert found and found[1] == found[2]
    seed = int(found[1])
    assert 0 <= seed < 2 ** 32
    code, out, _err = _run(capsys, *BASE, *sample, "--seed", str(seed), "--out",
                           str(tmp_path / "b"))
    assert code == 0 and "seed:" not in out
    assert (tmp_path / "a" / "final.csv").read_bytes() == (tmp_path / "b" / "final.csv").read_bytes()
    _header, data = _csv(tmp_path / "b" / "final.csv")
    np.testing.assert_array_equal(data[:, 1], dist.normal(15, 1).sample(seed, "params.m1", 0, 5))


def test_failed_variants_are_counted_exit_1(tmp_path, capsys):
    code, out, _err = _run(capsys, *BASE, "--sample", "m1=normal(0.5,2)", "-n", "11",
                           "--seed", "3", "--out", str(tmp_path))
    draws = dist.normal(0.5, 2).sample(3, "params.m1", 0, 11)
    _header, data = _csv(tmp_path / "final.csv")
    failed = int((data[:, -1] == 0).sum())
    assert failed >= int((draws <= 0).sum()) > 0  # a mass <= 0 cannot run
    assert code == 1 and f"11 variants, {failed} failed" in out
    first = int(np.flatnonzero(data[:, -1] == 0)[0])
    assert f"first failure: variant {first}:" in out


def test_store_keeps_every_run_and_refuses_a_second_one(tmp_path, capsys):
    args = [*BASE, "--vary", "m1=10:20:3", "--store", "--out", str(tmp_path)]
    code, out, _err = _run(capsys, *args)
    assert code == 0 and "runs" in out
    stored = load_store(tmp_path / "runs")
    alone = dynalab.simulate(Scara(m1=15.0), (0, 0.4), u=U0)
    run = stored.variant(1)
    assert np.array_equal(run.t, alone.t) and np.array_equal(run.x, alone.x)
    code, _out, err = _run(capsys, *args)
    assert code == 2 and "runs is not empty" in err


@pytest.mark.skipif(not pyarrow_usable(), reason="pyarrow not installed or not working")
def test_parquet_table_has_the_csv_numbers(tmp_path, capsys):
    import pyarrow.parquet as pq

    flags = [*BASE, "--sample", "m1=normal(15,1)", "-n", "4", "--seed", "2"]
    assert _run(capsys, *flags, "--out", str(tmp_path / "c"))[0] == 0
    assert _run(capsys, *flags, "--format", "parquet", "--out", str(tmp_path / "p"))[0] == 0
    header, data = _csv(tmp_path / "c" / "final.csv")
    table = pq.read_table(tmp_path / "p" / "final.parquet")
    assert table.column_names == header
    for j, name in enumerate(header):
        np.testing.assert_array_equal(table.column(name).to_numpy(), data[:, j])


def test_times_and_quantiles_text():
    times = parse_times("0:0.05:5", (0.0, 5.0))
    assert len(times) == 101 and times[0] == 0 and times[-1] == 5.0
    np.testing.assert_allclose(np.diff(times), 0.05, rtol=1e-12)
    np.testing.assert_array_equal(parse_times("0,1,2.5", (0.0, 5.0)), [0, 1, 2.5])
    np.testing.assert_array_equal(parse_times(None, (0.0, 2.0)), np.linspace(0, 2, 101))
    assert parse_quantiles("5,50,95") == (0.05, 0.5, 0.95)
    with pytest.raises(cli.CliError, match="within --t"):
        parse_times("0:1:9", (0.0, 5.0))
    with pytest.raises(cli.CliError, match="from 0 to 100"):
        parse_quantiles("5,150")


def test_spanish_messages_with_lang_es(tmp_path, capsys):
    code, _out, err = _run(capsys, *BASE, "--sample", "m1=gauss(0,1)", "-n", "2", "--lang",
                           "es", "--out", str(tmp_path / "out"))
    assert code == 2
    assert "distribución desconocida 'gauss'" in err and "se esperaba una de" in err


def test_spanish_from_the_environment(tmp_path):
    run = _subprocess([*BASE, "-n", "3", "--out", str(tmp_path / "out")],
                      LANGUAGE=None, LC_ALL=None, LC_MESSAGES=None, LANG="es_MX.UTF-8")
    assert run.returncode == 2
    assert "-n es el número de muestras: úselo con --sample" in run.stderr


def test_local_cluster_equals_the_local_run(tmp_path, capsys):
    require_distributed()
    flags = [*BASE, "--sample", "m1=normal(15,1)", "-n", "6", "--seed", "5", "--chunk", "3"]
    assert _run(capsys, *flags, "--out", str(tmp_path / "here"))[0] == 0
    assert _run(capsys, *flags, "--local", "--out", str(tmp_path / "cluster"))[0] == 0
    assert ((tmp_path / "here" / "final.csv").read_bytes()
            == (tmp_path / "cluster" / "final.csv").read_bytes())


def test_summary_csv_and_band_figure_equal_the_library(tmp_path, capsys):
    from dynalab.ensembles import Summary

    code, out, _err = _run(capsys, "sweep", "scara", "--t", "0,0.4", "--u", "3,2,0,30",
                           "--sample", "m1=normal(15,1)", "-n", "20", "--seed", "6",
                           "--times", "0:0.1:0.4", "--quantiles", "5,50,95",
                           "--out", str(tmp_path))
    assert code == 0 and "20 variants, 0 failed" in out
    ref = dynalab.sweep(Scara(), (0, 0.4), u=U0, n=20, seed=6,
                        params={"m1": dist.normal(15, 1)},
                        output=Summary(times=0.1 * np.arange(5), quantiles=(0.05, 0.5, 0.95)))
    ref.to_csv(tmp_path / "ref.csv")
    assert (tmp_path / "summary.csv").read_bytes() == (tmp_path / "ref.csv").read_bytes()
    assert (tmp_path / "summary.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
