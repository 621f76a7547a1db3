"""Closed-loop export (issue 13): controlled runs in the real octave-cli agree with dynalab.

Every scenario is exported by `export_closed_loop` into one folder and all run in a single
octave-cli call; each Octave CSV is compared with `simulate_closed_loop` of the same
controller, at Octave's output times, through dynalab's dense output.

Why the bounds are what they are. dynalab's ode45 takes Octave 7.3's steps, and the
exported law is dynalab's arithmetic operation by operation; what differs is the rounding
of the matrix products (``K*e``, ``M*v``: BLAS vs NumPy order) and of the model's equations
(Octave's backslash vs dynalab's closed-form solve), about 1e-16 relative per evaluation.

* Furuta LQR (with or without saturation), StatePD: the closed loop is stable and the
  step sequence is the same, so the difference stays at round-off: measured 4e-15 (LQR);
  bound 1e-12.
* SCARA PD tracking: measured 9e-14 of each state's range; bound 1e-11. Double pendulum
  (an input map that is not the identity) PD and computed torque: 1e-14, 4e-15; bound 1e-12.
* SCARA computed torque: the law cancels the dynamics (``tau ~ M v + g``, then the model
  solves ``M ddq = tau - g``), so ode45's error estimate is a small difference of large
  stage values and its rounding moves the step sizes slightly (the step count stays 122,
  the step times drift by 1e-13..1e-9): both are then ode45 solutions of the same ODE on
  slightly different grids. Measured 1.1e-11 of a state's range (dq4); bound 1e-9.
* Sampled LQR at Ts = 10 ms, sample by sample: each interval is one ode45 call from the
  same x_k with the same held u_k, so t_k are equal to the bit (both t0 + k Ts) and x_k,
  u_k differ by the per-interval round-off only, not amplified (the loop is stable):
  measured 1.6e-15 relative to the largest |value|; bound 1e-12 (the issue's target).
* Energy swing-up: ``sign(dth cos th)`` and the two clips make the law non-smooth; the
  cart-pole stays at round-off (1.1e-13 over 5 s; bound 1e-11). The Furuta pendulum's arm
  reaction makes the pumping sensitive: 4.0e-7 after 2 s (bound 1e-5); after 5 s the runs
  take different steps (176 vs 181) and differ by 4% of a state's range, so it runs 2 s.
"""

from __future__ import annotations

import dataclasses
import json
import math
import re
import subprocess

import numpy as np
import pytest

from dynalab import control, odeset, signals, trajectories
from dynalab.compare import compare_closed_loop, compare_result, read_csv as _read_csv
from dynalab.control import (PD, PID, ComputedTorque, EnergySwingUp, Region, Sampled, Saturation,
                             StateFeedback, StatePD, Switched, simulate_closed_loop)
from dynalab.export_control import export_closed_loop, sample_count
from dynalab.export_m import ExportError
from dynalab.models import CartPole, DoublePendulum, DrivenPendulum, FurutaPendulum, Lorenz, Scara

SENTINEL = "PWNED"
TOUCH = f"system('touch {SENTINEL}')"
#: Texts that try to leave a comment or a string of the generated files.
HOSTILE = [f"kg\n{TOUCH}; %", f"it's'); {TOUCH}; disp('", f"%}}\n{TOUCH};\n%{{",
           f"a\u2028{TOUCH};", f"end\n{TOUCH}\nfunction y = z()"]

X0 = [0.0, 0.2, 0.0, 0.0]  # the pendulum 0.2 rad from upright


def _lqr(model):
    """LQR about upright (`control.lqr` of `control.linearize`), th1 error wrapped."""
    sys = control.linearize(model, [0, 0, 0, 0], [0])
    K, _, _ = control.lqr(sys, np.diag([1.0, 10.0, 1.0, 1.0]), [[10.0]])
    return StateFeedback(K, wrap=["th1"], state_names=model.state_names)


FURUTA = FurutaPendulum()
LQR = _lqr(FURUTA)
ROBOT = Scara()
PICK = trajectories.pick_place(ROBOT)
SPAN_PICK = (0.0, PICK.tf + 0.5)
DOWN = [0.0, math.pi - 0.1, 0.0, 0.0]  # 0.1 rad from hanging
FURUTA_B = FurutaPendulum(b0=1e-3, b1=1e-4)
DOUBLE = DoublePendulum(b1=0.1, b2=0.05)  # tau2 acts on both rods: the input map is not I
SWING = trajectories.quintic([0.0, 0.0], [1.0, -0.5], 2.0)


def _hostile_scara(text):
    robot = Scara()
    robot.description = text
    robot.parameters = tuple(dataclasses.replace(p, description=text, unit=text)
                             for p in robot.parameters)
    return robot


def _hostile_pick(text):
    ref = trajectories.pick_place(ROBOT)
    ref.kind = text
    return ref


def _hostile_furuta(text):
    model = FurutaPendulum()
    model.description = text
    model.state_units = (text,) * 4
    return model


def _derived_arm(text):
    """A pendulum arm from its Lagrangian (the derived-model path of the rhs export),
    `text` as its description; None without sympy."""
    try:
        import sympy as sp
        from sympy.physics.mechanics import dynamicsymbols

        from dynalab.symbolic import from_lagrangian
    except ImportError:
        return None
    T = dynamicsymbols._t
    th = dynamicsymbols("th")
    m, l, g = sp.symbols("m l g", positive=True)
    tau = sp.Symbol("tau")
    model = from_lagrangian(m * l**2 * th.diff(T)**2 / 2 + m * g * l * sp.cos(th), [th],
                            params={m: (1.0, "kg"), l: (0.5, "m"), g: (9.81, "m/s^2")},
                            inputs=[tau], forces=[tau], name="arm", x0=[0.0, 0.0])
    type(model).description = text
    return model


ARM = _derived_arm(HOSTILE[1] + HOSTILE[2])
ARM_PD = None if ARM is None else Sampled(StatePD(20.0, 4.0, "th", "dth", setpoint=1.0,
                                                  state_names=ARM), 0.02)

# name: (model, controller, tspan, x0, bound on the per-state difference / state range)
CASES = {
    "furuta_lqr": (FURUTA, LQR, (0.0, 5.0), X0, 1e-12),
    "furuta_sat": (FURUTA, Saturation(LQR, -0.5, 0.5), (0.0, 5.0), X0, 1e-12),
    # (Octave 7.3 spends ~30 ms in each ode45 call: 150 samples take ~5 s)
    "furuta_sampled": (FURUTA, Sampled(LQR, 0.01), (0.0, 1.5), X0, 1e-12),
    "furuta_sampled_sat": (FURUTA, Sampled(Saturation(LQR, -0.5, 0.5), 0.01), (0.0, 0.505), X0,
                           1e-12),  # the last interval is 5 ms
    "pendulum_pd": (DrivenPendulum(b=0.1), StatePD(20.0, 5.0, "th", "dth", setpoint=3.0, u0=0.5,
                                                   state_names=("th", "dth"), wrap=True),
                    (0.0, 4.0), [0.0, 0.0], 1e-12),
    "scara_ct": (ROBOT, ComputedTorque(ROBOT, 400, 40, PICK), SPAN_PICK, PICK.state(0.0), 1e-9),
    "scara_pd": (ROBOT, PD([400, 200, 50, 2000], [40, 20, 5, 200], PICK, ROBOT), SPAN_PICK,
                 PICK.state(0.0), 1e-11),
    # measured 4e-15 and 1e-14
    "double_ct": (DOUBLE, ComputedTorque(DOUBLE, 100, 20, SWING), (0.0, 2.5), SWING.state(0.0),
                  1e-12),
    "double_pd": (DOUBLE, PD(100, 20, SWING, DOUBLE), (0.0, 2.5), SWING.state(0.0), 1e-12),
    # energy swing-up from hanging: sign(dth cos th) and two clips make the law non-smooth
    "cartpole_swing": (CartPole(), EnergySwingUp(CartPole(), 20.0), (0.0, 5.0), DOWN, 1e-11),
    "furuta_swing": (FURUTA_B, EnergySwingUp(FURUTA_B, 0.5), (0.0, 2.0), DOWN, 1e-5),
}
# the same laws with hostile text in every free-text field that reaches the files
HOSTILE_CASES = {
    f"hostile_ct{k}": (_hostile_scara(text), ComputedTorque(_hostile_scara(text), 400, 40,
                                                            _hostile_pick(text)),
                       (0.0, 1.0), PICK.state(0.0))
    for k, text in enumerate(HOSTILE)}
HOSTILE_CASES.update({
    f"hostile_lqr{k}": (_hostile_furuta(text), LQR, (0.0, 1.0), X0) for k, text in enumerate(HOSTILE)})
if ARM is not None:
    HOSTILE_CASES["hostile_arm"] = (ARM, ARM_PD, (0.0, 2.0), None)


@pytest.fixture(scope="module")
def exported(tmp_path_factory, requires_octave):
    """All cases exported into one folder and run by one octave-cli call."""
    folder = tmp_path_factory.mktemp("export_control")
    for name, (model, ctrl, tspan, x0, *_) in {**CASES, **HOSTILE_CASES}.items():
        export_closed_loop(model, ctrl, tspan, x0, folder, name=name)
    calls = "\n".join(f"try\n  {n}_run;\ncatch err\n  fprintf('FAILED {n}: %s\\n', err.message);\nend"
                      for n in {**CASES, **HOSTILE_CASES})
    proc = subprocess.run([requires_octave.OCTAVE, "--no-gui", "--norc", "--quiet", "--eval",
                           "dynalab_no_plot = true;\n" + calls],
                          cwd=folder, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    assert "FAILED" not in proc.stdout, proc.stdout
    return folder


def _octave(folder, name, model):
    """Octave's rows: times, states, and the inputs written after them."""
    t, x = _read_csv(folder / f"{name}_octave.csv", model)
    raw = np.loadtxt(folder / f"{name}_octave.csv", delimiter=",", skiprows=1, ndmin=2)
    return t, x, raw[:, 1 + model.n_states:]


@pytest.mark.parametrize("name", list(CASES))
def test_exported_closed_loop_agrees_with_dynalab(exported, name):
    model, ctrl, tspan, x0, bound = CASES[name]
    t, x, _ = _octave(exported, name, model)
    res = simulate_closed_loop(model, tspan, x0, ctrl)
    if not isinstance(ctrl, Sampled):  # one ode45 call: Octave 7.3 returns one row per step
        assert len(t) == res.stats.nsteps + 1
    cmp = compare_result(res, t, x, "octave")
    assert cmp.max_per_state_rel_diff < bound, cmp.per_state_rel_diff
    assert t[0] == tspan[0] and t[-1] == pytest.approx(tspan[1], abs=1e-12)


def test_sampled_lqr_equals_the_loop_of_ode45_calls_sample_by_sample(exported):
    """Issue 13's target: dynalab's Sampled at Ts = 10 ms vs the exported loop, (t_k, x_k, u_k)."""
    model, ctrl, tspan, x0, _ = CASES["furuta_sampled"]
    res = simulate_closed_loop(model, tspan, x0, ctrl)
    tk, xk, uk = res.samples
    oct_ = np.loadtxt(exported / "furuta_sampled_samples.csv", delimiter=",", skiprows=1)
    assert oct_.shape == (150, 6) and len(tk) == 150 == sample_count(0.0, 1.5, 0.01)
    np.testing.assert_array_equal(oct_[:, 0], tk)            # both t0 + k*Ts
    np.testing.assert_array_equal(tk, np.arange(150) * 0.01)
    assert np.max(np.abs(oct_[:, 1:5] - xk)) < 1e-12 * np.max(np.abs(xk))
    assert np.max(np.abs(oct_[:, 5:] - uk)) < 1e-12 * np.max(np.abs(uk))
    # the held input is the law at the sample: u_k = -K x_k, from Octave's own samples
    np.testing.assert_allclose(oct_[:, 5], -(oct_[:, 1:5] @ LQR.K[0]), rtol=0, atol=1e-14)
    # and the loop is closed: the pendulum is caught (0.2 rad -> |th1| < 0.01 rad in 1.5 s)
    assert abs(oct_[-1, 2]) < 1e-2


def test_saturated_loops_respect_the_limits_in_octave(exported):
    for name in ("furuta_sat", "furuta_sampled_sat"):
        _, _, u = _octave(exported, name, FURUTA)
        assert np.max(np.abs(u)) == 0.5  # the unsaturated LQR asks for 1.4 N m at th1 = 0.2
    assert len(np.loadtxt(exported / "furuta_sampled_sat_samples.csv", delimiter=",",
                          skiprows=1)) == 51


def test_octave_inputs_are_the_law_on_octave_states(exported):
    """The u column Octave writes is dynalab's law evaluated on Octave's own states."""
    for name in ("furuta_lqr", "pendulum_pd", "scara_ct", "scara_pd", "double_ct"):
        model, ctrl, *_ = CASES[name]
        t, x, u = _octave(exported, name, model)
        mine = np.array([ctrl(tt, xx) for tt, xx in zip(t, x)])
        np.testing.assert_allclose(u, mine, rtol=1e-13, atol=1e-13 * np.max(np.abs(mine)))


def test_computed_torque_tracks_in_octave(exported):
    """Physics, Octave side alone: with an exact model the error obeys e'' + Kd e' + Kp e = 0
    from e(0) = 0, so the joints follow the reference up to the solver's tolerance."""
    t, x, _ = _octave(exported, "scara_ct", ROBOT)
    err = np.abs(x[:, :4] - PICK.position(t))
    assert np.max(err) < 1e-3  # RelTol 1e-3 of ~1.8 rad, 0.1 m
    # PD without the model's inertia lags: 0.14 rad measured, far above computed torque
    t, x, _ = _octave(exported, "scara_pd", ROBOT)
    assert np.max(np.abs(x[:, :4] - PICK.position(t))) > 0.05


def test_derived_model_in_closed_loop(exported):
    """A model from a Lagrangian (sympy-printed rhs, u as an argument) under a sampled StatePD."""
    if ARM is None:
        pytest.skip("needs sympy")
    t, x, _ = _octave(exported, "hostile_arm", ARM)
    res = simulate_closed_loop(ARM, (0.0, 2.0), None, ARM_PD)
    assert compare_result(res, t, x, "octave").max_per_state_rel_diff < 1e-12  # measured 1.2e-16
    # physics: the PD holds the arm where kp (1 - th) = m g l sin(th) (9.81 * 0.5 / 20 per rad)
    th = x[-1, 0]
    assert 20.0 * (1.0 - th) == pytest.approx(9.81 * 0.5 * np.sin(th), rel=1e-3)


def test_hostile_text_never_runs_in_octave(exported):
    assert not (exported / SENTINEL).exists()
    for name in HOSTILE_CASES:
        for suffix in ("rhs", "ctrl", "run"):
            text = (exported / f"{name}_{suffix}.m").read_text(encoding="utf-8")
            for line in text.split("\n"):
                assert not any(ch in line for ch in "\r\x0b\x0c\x85\u2028\u2029")
                code = re.sub(r"'(?:[^']|'')*'", "''", line).split("%", 1)[0]
                assert "system" not in code, line
                assert line.strip() not in ("%{", "%}", "#{", "#}"), line
    # the numbers are those of the plain models
    plain = {"hostile_ct": (ROBOT, ComputedTorque(ROBOT, 400, 40, PICK), PICK.state(0.0)),
             "hostile_lqr": (FURUTA, LQR, X0)}
    for key, (model, ctrl, x0) in plain.items():
        res = simulate_closed_loop(model, (0.0, 1.0), x0, ctrl)
        for k in range(len(HOSTILE)):
            t, x, _ = _octave(exported, f"{key}{k}", model)
            assert compare_result(res, t, x, "octave").max_per_state_rel_diff < 1e-9


@pytest.mark.requires_octave
def test_compare_closed_loop_report(tmp_path):
    """The public compare: a sampled saturated LQR, its JSON and its sample figures."""
    cmp = compare_closed_loop(FURUTA, Sampled(Saturation(LQR, -0.5, 0.5), 0.02), (0.0, 1.0), X0,
                              tmp_path, name="swing")
    assert cmp.max_rel_diff < 1e-12
    samples = cmp.info["samples"]
    assert samples["n"] == 50 and samples["max_abs_diff_t"] == 0.0
    assert samples["max_rel_diff_x"] < 1e-12 and samples["max_rel_diff_u"] < 1e-12
    tk, xk, uk = cmp.reference_samples
    np.testing.assert_array_equal(tk, cmp.result.samples[0])
    data = json.loads((tmp_path / "compare.json").read_text())
    assert data["samples"]["n"] == 50 and data["max_rel_diff"] == cmp.max_rel_diff
    for f in ("swing_rhs.m", "swing_ctrl.m", "swing_run.m", "swing_octave.csv",
              "swing_samples.csv", "compare.png"):
        assert (tmp_path / f).is_file()
    assert "samples: 50" in cmp.table()


# ----------------------------------------------------------------------------- refusals


def _one_line(exc_info, *words):
    text = str(exc_info.value)
    assert "\n" not in text
    for w in words:
        assert w in text, text


def _swing_up():
    return EnergySwingUp(FURUTA, 0.1)


@pytest.mark.parametrize("make, named", [
    (lambda: Switched(_swing_up(), LQR, Region(FURUTA, {"th1": 0.3}, wrap=["th1"])), "Switched"),
    (lambda: signals.sine(0.1, 1.0), "Sine"),
    (lambda: PID(1.0, 0.5, 0.1, "th1", "dth1", Ts=0.01, state_names=FURUTA), "PID"),
    (lambda: (lambda t, x: [0.0]), "function"),
    (lambda: Sampled(lambda t, x: [0.0], 0.01), "function"),
    (lambda: Saturation(lambda t, x: [0.0], -1, 1), "function"),
])
def test_unsupported_controllers_refused_in_one_line(tmp_path, make, named):
    with pytest.raises(ExportError) as info:
        export_closed_loop(FURUTA, make(), (0, 1), X0, tmp_path)
    _one_line(info, named, "supported are StateFeedback, Saturation, StatePD, PD, ComputedTorque, "
              "EnergySwingUp")
    assert not list(tmp_path.iterdir())  # nothing written


def test_bad_closed_loops_refused_in_one_line(tmp_path):
    pend = DrivenPendulum()
    cases = [
        (lambda: export_closed_loop(FURUTA, StateFeedback([[1.0, 2.0]]), (0, 1), X0, tmp_path),
         ("K has 2 columns", "4 states")),
        (lambda: export_closed_loop(Lorenz(), StateFeedback([[1.0, 2.0, 3.0]]), (0, 1), None,
                                    tmp_path), ("no inputs",)),
        (lambda: export_closed_loop(FURUTA, LQR, (0, 1, 2), X0, tmp_path), ("tspan", "(t0, tf)")),
        (lambda: export_closed_loop(FURUTA, LQR, (0, 1), X0, tmp_path, name="a'b"), ("name",)),
        (lambda: export_closed_loop(FURUTA, LQR, (0, 1), X0, tmp_path,
                                    options=odeset(Events=lambda t, x: (x[0], True, 0))),
         ("Events",)),
        (lambda: export_closed_loop(FURUTA, EnergySwingUp(CartPole(), 1.0), (0, 1), X0, tmp_path),
         ("EnergySwingUp", "CartPole")),
        # computed torque needs the model's M, C, g in Octave: the pendulum has none here
        (lambda: export_closed_loop(pend, ComputedTorque(pend, 100, 20, trajectories.quintic(
            0.0, 1.0, 1.0)), (0, 1), [0, 0], tmp_path), ("ComputedTorque", "no Octave form", "scara")),
    ]
    for call, words in cases:
        with pytest.raises(ExportError) as info:
            call()
        _one_line(info, *words)
    assert not list(tmp_path.iterdir())


def test_hostile_parameter_name_refused(tmp_path):
    """A parameter name reaching the controller's code must be an identifier, else one line."""
    robot = Scara()
    robot.parameters = tuple(dataclasses.replace(p, name=f"m1'); {TOUCH}; %") if p.name == "m1"
                             else p for p in robot.parameters)
    with pytest.raises(ExportError) as info:
        export_closed_loop(ROBOT, ComputedTorque(robot, 400, 40, PICK), SPAN_PICK,
                           PICK.state(0.0), tmp_path)
    _one_line(info, "parameter name", "not an Octave identifier")
    assert not list(tmp_path.iterdir())


def test_sample_count_matches_simulate_closed_loop():
    pd = StatePD(20.0, 5.0, "th", "dth", state_names=("th", "dth"))
    for tf, Ts in ((1.0, 0.01), (0.3, 0.1), (1.005, 0.01), (0.05, 0.1)):
        res = simulate_closed_loop("pendulum", (0, tf), [0.1, 0], Sampled(pd, Ts))
        assert len(res.samples[0]) == sample_count(0.0, tf, Ts)


def test_export_is_the_same_file_every_time(tmp_path):
    """Exported files depend only on the scenario (a header once carried a memory address)."""
    texts = []
    for run in ("a", "b"):  # two controller objects, at two addresses
        folder = tmp_path / run
        folder.mkdir()
        pd = StatePD(20.0, 5.0, "th", "dth", setpoint=3.0, u0=0.5, state_names=("th", "dth"),
                     wrap=True)
        export_closed_loop(DrivenPendulum(b=0.1), pd, (0.0, 2.0), [0.0, 0.0], folder)
        texts.append({f.name: f.read_bytes() for f in sorted(folder.iterdir())})
    assert texts[0] == texts[1] and len(texts[0]) == 3
    ctrl = next(text for name, text in texts[0].items() if name.endswith("_ctrl.m"))
    assert b" at 0x" not in ctrl and b"kp=20" in ctrl


def test_swing_up_pumps_the_energy_in_octave(exported):
    """Physics, Octave side alone: the pendulum's energy J dth^2/2 + m g l (cos th - 1) (zero
    upright at rest) goes from -2 m g l (hanging) to the target 0."""
    model = CASES["cartpole_swing"][0]
    p = model.params
    J, mgl = p["J"] + p["mp"] * p["l"] ** 2, p["mp"] * p["g"] * p["l"]
    t, x, u = _octave(exported, "cartpole_swing", model)
    energy = 0.5 * J * x[:, 3] ** 2 + mgl * (np.cos(x[:, 1]) - 1.0)
    assert energy[0] == pytest.approx(mgl * (np.cos(math.pi - 0.1) - 1.0))
    assert abs(energy[-1]) < 1e-3 * abs(energy[0])
    assert np.max(np.abs(u)) <= 20.0
