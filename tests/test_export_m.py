"""Octave/MATLAB export: every built-in model runs in the real octave-cli and agrees with dynalab.

All exported scenarios are written into one folder and run by a single octave-cli call
(Octave's start-up dominates otherwise). Each run's CSV is then compared with dynalab's
run of the same scenario at Octave's output times, through dynalab's dense output.

Why the bounds are what they are: dynalab's ode45/ode23 take Octave 7.3's steps, so the two
runs differ only by the round-off of the right-hand sides (Octave's backslash vs dynalab's
Cholesky solve, summation order), about 1e-16 relative per step. In a stable or damped
system that stays at round-off (1e-13 and below). In an unstable or chaotic one it grows
with the largest Lyapunov exponent: the Furuta pendulum falling over and swinging over the
top, the driven double pendulum and Lorenz amplify it by several decades over 10 s.
"""

from __future__ import annotations

import os
import platform
import re
import subprocess

import numpy as np
import pytest

import dynalab
from dynalab import signals
from dynalab.compare import compare_result, read_results
from dynalab.export_m import ExportError, export_m, octave_input, octave_number
from dynalab.models import (CartPole, DCMotor, DoublePendulum, DrivenPendulum, Duffing,
                            FurutaPendulum, Lorenz, MassSpringDamper, Model, Parameter, Scara,
                            VanDerPol)
from dynalab.models.registry import MODELS
from dynalab.simulate import simulate
from helpers import assert_plain_matlab, export_and_run
from helpers import dynalab_run as _dynalab_run

# name: (model, scenario keywords for export_m/simulate, bound on max_rel_diff)
CASES = {
    # every built-in model, its default scenario (the paper's run for the SCARA)
    "scara": (Scara(), {}, 1e-12),
    "furuta": (FurutaPendulum(), {}, 1e-7),  # falls over and swings: round-off grows
    "pendulum": (DrivenPendulum(), {}, 1e-12),
    "double_pendulum": (DoublePendulum(), {}, 1e-9),  # chaotic
    "cartpole": (CartPole(), {}, 1e-11),  # the pole falls
    "mass_spring_damper": (MassSpringDamper(), {}, 1e-13),
    "duffing": (Duffing(), {}, 1e-12),
    # (on aarch64 Octave's own binary likely fuses a*b + c into one rounding (GCC's default
    # -ffp-contract=fast there), while dynalab's floats round twice: measured 3.2e-12 inside
    # the arm64 stand-in, so 1e-11 there; 1e-12 on x86-64, where neither fuses)
    "vanderpol": (VanDerPol(), {}, 1e-11 if platform.machine() in ("aarch64", "arm64") else 1e-12),
    "lorenz": (Lorenz(), {}, 1e-10),  # chaotic
    "dc_motor": (DCMotor(), {}, 1e-13),
    # variants: options, parameters, every signal, expressions, ode23
    "furuta_full": (FurutaPendulum(full=True, b0=2e-3, b1=5e-4), {"tspan": (0, 5)}, 1e-8),
    "furuta_sine": (FurutaPendulum(), {"tspan": (0, 3), "u": "0.02*sin(2*pi*t)"}, 1e-9),
    "scara_tight": (Scara(m1=10), {"u": [3, 2, 0, 30], "options": dynalab.odeset(
        RelTol=1e-7, AbsTol=1e-9, MaxStep=0.5, InitialStep=1e-3, Refine=2)}, 1e-10),
    "pendulum_step": (DrivenPendulum(b=0.5), {"u": signals.step(1.0, 2.0, offset=0.5),
                                              "x0": [1.0, 0.0]}, 1e-12),
    "msd_pulses": (MassSpringDamper(), {"u": signals.pulse(0.5, 0.25, 3.0, period=2.0)}, 1e-11),
    "duffing_ramp": (Duffing(), {"u": signals.ramp(1.0, 0.05, offset=-0.1)}, 1e-11),
    "dc_chirp": (DCMotor(), {"u": signals.chirp(0.1, 2.0, 10.0, amplitude=[2.0, 0.01],
                                                offset=[1.0, 0.0])}, 1e-12),
    "dc_chirp_log": (DCMotor(), {"u": signals.chirp(0.1, 2.0, 10.0, amplitude=[2.0, 0.0],
                                                    method="logarithmic")}, 1e-12),
    "cartpole_sampled": (CartPole(bc=0.1), {"u": signals.sampled([0, 1, 2, 3], [0.0, 1.0, -1.0, 0.5]),
                                            "x0": [0, 0, 0, 0]}, 1e-10),
    "pendulum_linear": (DrivenPendulum(), {"u": signals.sampled([0, 2, 5], [0.0, 5.0, -2.0],
                                                                hold=False)}, 1e-12),
    "pendulum_sine": (DrivenPendulum(), {"u": signals.sine(2.0, 0.5, phase=0.3, offset=0.1)}, 1e-12),
    "cartpole_feedback": (CartPole(), {"u": "sat(40*th + 10*dth + 2*x + 3*dx, -20, 20) "
                                            "+ (1 < t < 1.2)*heaviside(t - 1)*min(1, 2, t) "
                                            "- max(0, -dth)^2 + mod(t, 0.5)*0", "tspan": (0, 5)},
                          1e-11),
    "double_torques": (DoublePendulum(b1=0.1, b2=0.05),
                       {"u": "0.5*cos(t), -2^2/10 + exp(-t) ~= 0", "tspan": (0, 5)}, 1e-10),
    "vanderpol_ode23": (VanDerPol(mu=2), {"solver": "ode23", "options": dynalab.odeset(RelTol=1e-5)},
                        1e-11),
    # explicit output times: both interpolate within Octave 7.3's steps the same way
    "lorenz_times": (Lorenz(), {"tspan": np.linspace(0, 2, 21)}, 1e-12),
}


@pytest.fixture(scope="module")
def exported(tmp_path_factory, requires_octave):
    return export_and_run(CASES, tmp_path_factory.mktemp("export_m"), requires_octave)


def test_every_builtin_model_is_covered():
    assert {type(m) for m, _, _ in CASES.values()} == set(MODELS.values())


@pytest.mark.parametrize("name", list(CASES))
def test_exported_run_agrees_with_dynalab(exported, name):
    model, scenario, bound = CASES[name]
    t, x = read_results(exported / f"{name}_octave.csv", model)
    res = _dynalab_run(model, scenario)
    tspan = np.asarray(scenario.get("tspan", (0, 10)))
    if tspan.size == 2:  # same steps: Octave 7.3 returns one row per step
        assert len(t) == res.stats.nsteps + 1
    else:
        np.testing.assert_allclose(t, tspan, rtol=0, atol=1e-15)
    cmp = compare_result(res, t, x, "octave")
    assert cmp.max_rel_diff < bound, cmp.table()


def test_csv_header_and_precision(exported):
    with open(exported / "scara_octave.csv") as fh:
        header = fh.readline().strip()
        first = fh.readline().strip().split(",")
        second = fh.readline().strip().split(",")
    assert header == "t,q1,q2,q3,q4,dq1,dq2,dq3,dq4"
    assert len(first) == 9 and all(float(v) == 0 for v in first)
    assert float(second[0]) == pytest.approx(1e-4, rel=1e-12)  # Octave's first step
    assert max(len(v.lstrip("-").replace(".", "").split("e")[0]) for v in second[1:]) >= 16


# ----------------------------------------------------------------------------- the files


@pytest.mark.parametrize("name", list(CASES))
def test_files_are_plain_matlab_syntax(tmp_path, name):
    model, scenario, _ = CASES[name]
    files = export_m(model, tmp_path, name=name, **scenario)
    for path in (files.rhs, files.run):
        assert_plain_matlab(path)
    rhs = open(files.rhs).read()
    assert rhs.startswith(f"function dx = {name}_rhs(t, x)\n")
    for p in model.parameters:  # every parameter, with its value and unit
        assert re.search(rf"^{p.name} = {re.escape(octave_number(model.params[p.name]))};", rhs, re.M)
    run = open(files.run).read()
    assert f"ode{'23' if scenario.get('solver') == 'ode23' else '45'}(@(t, x) {name}_rhs(t, x)" in run
    assert f"{name}_octave.csv" in run and "%.17g" in run


def test_mechanical_models_show_their_matrices(tmp_path):
    rhs = open(export_m(Scara(), tmp_path).rhs).read()
    for piece in ("M = [M11, M12, M33, 0;", "C = [-h*dq(2)", "G = [0; 0; 0; m4*g];",
                  "ddq = M \\ (tau - C*dq - G - Fr);"):
        assert piece in rhs
    run = open(os.path.join(tmp_path, "scara_run.m")).read()
    assert "opts = odeset('RelTol', 0.001, 'AbsTol', 1e-06);" in run
    assert "tspan = [0 10];" in run and "x0 = [0; 0; 0; 0; 0; 0; 0; 0];" in run
    full = open(export_m(FurutaPendulum(full=True), tmp_path, name="f").rhs).read()
    assert "k = m1*l1^2 + I1;" in full


def test_options_are_exported(tmp_path):
    opts = dynalab.odeset(RelTol=1e-6, AbsTol=[1e-8, 1e-9], NormControl="on", MaxStep=0.1,
                          InitialStep=1e-3, Refine=3, NonNegative=[0])
    run = open(export_m(VanDerPol(), tmp_path, options=opts).run).read()
    assert ("odeset('RelTol', 1e-06, 'AbsTol', [1e-08; 1e-09], 'NormControl', 'on', "
            "'InitialStep', 0.001, 'MaxStep', 0.1, 'Refine', 3, 'NonNegative', [1])") in run


def test_octave_number_round_trips():
    for v in (0.0, 1.0, -3.0, 0.1, 1 / 3, -1e-300, 2.0**60, 9.81, 0.02 * 15):
        text = octave_number(v)
        assert float(text) == v
    assert octave_number(15.0) == "15" and octave_number(float("inf")) == "Inf"


def test_inputs_translate(tmp_path):
    lines, _ = octave_input(Scara(), [3, 2, 0, 30])
    assert lines == ["u = [3; 2; 0; 30];"]
    lines, _ = octave_input(FurutaPendulum(), "0.02*sin(2*pi*t) + th1^2^0.5")
    assert lines == ["u = [((0.02 * sin(((2 * pi) * t))) + (x(2) ^ (2 ^ 0.5)))];"]
    lines, what = octave_input(FurutaPendulum(), None)  # the default pulse
    assert "pulse" in what and any("tp < 0.1" in line for line in lines)
    assert octave_input(Lorenz(), None) == ([], "none")


# ----------------------------------------------------------------------------- refusals


def test_python_function_input_is_refused(tmp_path):
    with pytest.raises(ExportError, match="Python function"):
        export_m(FurutaPendulum(), tmp_path, u=lambda t, x: [-0.5 * x[2]])
    assert not os.listdir(tmp_path)  # nothing half written


def test_unknown_model_class_is_refused(tmp_path):
    class Decay(Model):
        name = "decay"
        description = "exponential decay"
        equations = "dy/dt = -k y"
        state_names = ("y",)
        state_units = ("1",)
        parameters = (Parameter("k", 1.0, "1/s", "rate", "positive"),)

        def rhs(self, t, x, u=None):
            return -self.params["k"] * x

    with pytest.raises(ExportError, match="no Octave form of its equations"):
        export_m(Decay(), tmp_path)

    class MyScara(Scara):  # a subclass may change the equations: refused too
        pass

    with pytest.raises(ExportError, match="MyScara"):
        export_m(MyScara(), tmp_path)


@pytest.mark.parametrize("kwargs, message", [
    ({"solver": "rk4"}, "cannot be exported"),
    ({"options": dynalab.odeset(Events=lambda t, y: (y[0], 1, 0))}, "Events"),
    ({"u": [1.0, 2.0]}, "needs 1 value "),
    ({"u": "sin(t), cos(t)"}, "needs 1 value"),
    ({"u": "__import__('os')"}, "input expression"),
    ({"x0": [1.0, 2.0]}, "x0 needs 4"),
    ({"tspan": [1.0]}, "tspan"),
    ({"name": "9lives"}, "identifier"),
])
def test_bad_scenarios_are_refused(tmp_path, kwargs, message):
    with pytest.raises(ExportError, match=message):
        export_m(FurutaPendulum(), tmp_path, **kwargs)
