"""``dynalab sweep MODEL --control NAME``: a closed loop's robustness from the command line.

A ready scenario's controller (designed once, on the nominal model) runs every variant of
the model, as a robustness study does: "does the LQR still balance when the pendulum's
mass is 10 % off?". References: ``simulate`` of each variant with the scenario's controller
(bit for bit: the CSV keeps 17 digits), ``dynalab.sweep`` with the same arguments, and the
physics of the design (the LQR brings the pendulum up: ``th1 -> 0``).
"""

from __future__ import annotations

import numpy as np
import pytest

import dynalab
from dynalab import cli, dist
from dynalab.control.scenarios import scenario
from helpers import require_distributed
from dynalab.models import get_model

M1 = get_model("furuta").params["m1"]  # kg, the pendulum's mass
SAMPLE = f"m1=normal({M1},{0.05 * M1})"
BASE = ["sweep", "furuta", "--control", "lqr", "--sample", SAMPLE, "-n", "4", "--seed", "2"]


def _run(capsys, *args):
    code = cli.main(list(args))
    out, err = capsys.readouterr()
    return code, out, err


def _csv(path):
    with open(path, encoding="utf-8") as fh:
        header = fh.readline().strip().split(",")
    return header, np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)


def test_lqr_under_mass_uncertainty_each_variant_equals_its_closed_loop_run(tmp_path, capsys):
    code, out, err = _run(capsys, *BASE, "--output", "final", "--out", str(tmp_path))
    assert code == 0 and err == "" and "4 variants, 0 failed" in out
    header, data = _csv(tmp_path / "final.csv")
    model = get_model("furuta")
    assert header == ["index", "m1", *model.state_names, "t_final", "success"]
    scn = scenario("furuta", "lqr")
    masses = dist.normal(M1, 0.05 * M1).sample(2, "params.m1", 0, 4)
    assert np.array_equal(data[:, 1], masses)  # the seed's stream, drawn again
    for row in data:
        variant = get_model("furuta", m1=float(row[1]))
        ref = dynalab.simulate(variant, scn.tspan, x0=scn.x0, u=scn.controller)
        assert np.array_equal(row[2:6], ref.x[-1]) and row[6] == ref.t[-1] == scn.tspan[1]
    # the physics: from 0.2 rad, every variant is brought up and held (th1 -> 0)
    assert np.all(np.abs(data[:, 3]) < 1e-3) and np.all(data[:, 7] == 1)


def test_summary_of_the_closed_loop_equals_the_library(tmp_path, capsys):
    from dynalab.ensembles import Summary

    code, out, _err = _run(capsys, *BASE, "--times", "0:1:5", "--out", str(tmp_path))
    assert code == 0 and "4 variants, 0 failed" in out
    scn = scenario("furuta", "lqr")
    ref = dynalab.sweep(scn.model, scn.tspan, x0=scn.x0, u=scn.controller, n=4, seed=2,
                        params={"m1": dist.normal(M1, 0.05 * M1)},
                        output=Summary(times=np.arange(6.0), quantiles=(0.05, 0.5, 0.95)))
    ref.to_csv(tmp_path / "ref.csv")
    assert (tmp_path / "summary.csv").read_bytes() == (tmp_path / "ref.csv").read_bytes()
    assert (tmp_path / "summary.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_scenario_span_and_state_by_default_and_from_the_flags(tmp_path, capsys):
    code, _out, _err = _run(capsys, *BASE, "--t", "0,2", "--x0", "0,0.1,0,0", "--output",
                            "final", "--out", str(tmp_path))
    assert code == 0
    _header, data = _csv(tmp_path / "final.csv")
    scn = scenario("furuta", "lqr", x0=[0, 0.1, 0, 0], tspan=(0, 2))
    variant = get_model("furuta", m1=float(data[0, 1]))
    ref = dynalab.simulate(variant, (0, 2), x0=[0, 0.1, 0, 0], u=scn.controller)
    assert np.array_equal(data[0, 2:6], ref.x[-1]) and data[0, 6] == 2.0


@pytest.mark.parametrize("args, message", [
    (["--u", "0"], "--u cannot be used with --control"),
    (["--sample", "u[0]=normal(0,1)"], "u[0] cannot be sampled with --control"),
    (["--solver", "ode23"], "--solver ode23 cannot be used with --control"),
    (["--t", "0,1,2"], "with --control give t0,tf"),
])
def test_flags_a_closed_loop_cannot_take_one_line_exit_2(tmp_path, capsys, args, message):
    code, _out, err = _run(capsys, *BASE, *args, "--out", str(tmp_path / "out"))
    assert code == 2 and len(err.strip().splitlines()) == 1 and message in err
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("args, message", [
    (["sweep", "pendulum", "--control", "lqr"], "no ready scenario for 'pendulum'"),
    (["sweep", "furuta", "--umax", "1"], "--umax needs --control"),
])
def test_control_flags_checked_as_in_run(tmp_path, capsys, args, message):
    code, _out, err = _run(capsys, *args, "--out", str(tmp_path / "out"))
    assert code == 2 and len(err.strip().splitlines()) == 1 and message in err


def test_spanish_refusal(tmp_path, capsys):
    code, _out, err = _run(capsys, "--lang", "es", *BASE, "--sample", "u[0]=normal(0,1)",
                           "--out", str(tmp_path / "out"))
    assert code == 2 and "--control" in err and "muestre" in err


def test_local_cluster_runs_the_controller_on_the_workers(tmp_path, capsys):
    require_distributed()
    flags = [*BASE, "--output", "final", "--chunk", "2"]
    assert _run(capsys, *flags, "--out", str(tmp_path / "here"))[0] == 0
    assert _run(capsys, *flags, "--local", "--out", str(tmp_path / "cluster"))[0] == 0
    assert ((tmp_path / "here" / "final.csv").read_bytes()
            == (tmp_path / "cluster" / "final.csv").read_bytes())
