"""Issue 13 on the command line: ``run --control``, ``show --linear``, ``paper --animate``.

References, independent of the code under test:

* A and B of the Furuta pendulum about upright derived here with sympy from the
  Lagrangian in the model's docstring (paper eqs. 5-6, errata applied);
* the LQR gain of GNU Octave's control package run at test time on that hand-derived
  pair (``requires_octave``), and scipy's Riccati solver on it otherwise;
* closed-loop poles from ``numpy.linalg.eigvals(A - B K)`` of the printed matrices;
* a pendulum held at an angle: ``tau = m g l sin(th)`` and its tangent matrix by hand;
* the issue's bounds (|u| <= umax, upright by 10 s, hand-over on the catch region's
  boundary; computed-torque errors < 1e-3 rad or m, PD worse), read from the CSV files;
* the pick-and-place via points through the SCARA's forward kinematics by hand.
"""

from __future__ import annotations

import contextlib
import csv
import io
import math
import re

import numpy as np
import pytest
import sympy as sp

from dynalab import animation
from dynalab.cli import main
from dynalab.models import DrivenPendulum, FurutaPendulum, Scara

UMAX = 0.5  # N m, the issue's swing-up limit
Q_FURUTA = np.diag([1.0, 10.0, 1.0, 1.0])  # the documented default weights
R_FURUTA = np.array([[1.0]])


def run(*argv):
    """``dynalab ARGV`` in-process: (exit code, stdout, stderr)."""
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main(list(argv))
    return code, out.getvalue(), err.getvalue()


def read_csv(path):
    with open(path) as handle:
        rows = list(csv.reader(handle))
    return rows[0], np.array(rows[1:], dtype=float)


def column(header, data, name):
    return data[:, header.index(name)]


def wrap(a):
    return (np.asarray(a) + np.pi) % (2 * np.pi) - np.pi


# -- show --linear -------------------------------------------------------------------------------

def furuta_linear_by_sympy(p):
    """A, B about th1 = 0 from the docstring's Lagrangian (Euler-Lagrange by sympy)."""
    t = sp.symbols("t")
    th0, th1 = sp.Function("th0")(t), sp.Function("th1")(t)
    tau = sp.symbols("tau")
    m1, L0, l1, I0, I1, g = (sp.Float(p[k]) for k in ("m1", "L0", "l1", "I0", "I1", "g"))
    d0, d1 = th0.diff(t), th1.diff(t)
    T = (I0 * d0 ** 2 / 2 + I1 * d1 ** 2 / 2
         + m1 * (L0 ** 2 * d0 ** 2 + l1 ** 2 * (d1 ** 2 + d0 ** 2 * sp.sin(th1) ** 2)
                 + 2 * L0 * l1 * d0 * d1 * sp.cos(th1)) / 2)
    V = m1 * g * l1 * (sp.cos(th1) - 1)
    L = T - V
    forces = (tau, 0)
    eqs = [sp.diff(L.diff(q.diff(t)), t) - L.diff(q) - f for q, f in zip((th0, th1), forces)]
    q0, q1, w0, w1, a0, a1 = sp.symbols("q0 q1 w0 w1 a0 a1")
    subs = {th0.diff(t, 2): a0, th1.diff(t, 2): a1}
    eqs = [e.subs(subs) for e in eqs]
    eqs = [e.subs({d0: w0, d1: w1}).subs({th0: q0, th1: q1}) for e in eqs]
    acc = sp.solve(eqs, [a0, a1], dict=True)[0]
    f = sp.Matrix([w0, w1, acc[a0], acc[a1]])
    x = sp.Matrix([q0, q1, w0, w1])
    at = {q0: 0, q1: 0, w0: 0, w1: 0, tau: 0}
    A = np.array(f.jacobian(x).subs(at).evalf(), dtype=float)
    B = np.array(f.jacobian(sp.Matrix([tau])).subs(at).evalf(), dtype=float)
    return A, B


def parse_matrix(lines, start):
    """The named matrix printed after line `start`: (row names, column names, values)."""
    cols = lines[start + 1].split()
    rows, values = [], []
    for line in lines[start + 2:]:
        parts = line.split()
        if len(parts) != len(cols) + 1 or not line.startswith("  "):
            break
        rows.append(parts[0])
        values.append([float(v) for v in parts[1:]])
    return rows, cols, np.array(values)


def parse_poles(text):
    return np.sort_complex(np.array([complex(v.strip()) for v in text.split(",")]))


@pytest.fixture(scope="module")
def furuta_linear():
    code, out, err = run("show", "furuta", "--linear")
    assert code == 0, err
    lines = out.splitlines()
    find = {key: next(i for i, line in enumerate(lines) if line.startswith(key))
            for key in ("A (", "B (", "LQR", "poles", "closed-loop poles")}
    rows, cols, A = parse_matrix(lines, find["A ("])
    assert rows == cols == ["th0", "th1", "dth0", "dth1"]
    rows, cols, B = parse_matrix(lines, find["B ("])
    assert rows == ["th0", "th1", "dth0", "dth1"] and cols == ["tau"]
    rows, cols, K = parse_matrix(lines, find["LQR"])
    assert rows == ["tau"] and cols == ["th0", "th1", "dth0", "dth1"]
    assert "Q = diag(1, 10, 1, 1), R = 1" in lines[find["LQR"]]
    return {"A": A, "B": B, "K": K, "out": out,
            "poles": parse_poles(lines[find["poles"]].split(":", 1)[1]),
            "closed": parse_poles(lines[find["closed-loop poles"]].split(":", 1)[1])}


def test_show_linear_furuta_matches_the_sympy_derivation(furuta_linear):
    A, B = furuta_linear_by_sympy(FurutaPendulum().params)
    np.testing.assert_allclose(furuta_linear["A"], A, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(furuta_linear["B"], B, rtol=1e-9, atol=1e-12)
    # A = [[0, I], [G, 0]] with G = [[0, a], [0, b]] (the arm angle is cyclic): poles 0, 0, +-sqrt(b)
    assert A[2, 0] == A[3, 0] == 0
    lam = math.sqrt(A[3, 1])
    np.testing.assert_allclose(furuta_linear["poles"], [-lam, 0, 0, lam], atol=1e-7 * lam)


def test_show_linear_closed_loop_poles_are_eig_a_minus_bk(furuta_linear):
    A, B, K = furuta_linear["A"], furuta_linear["B"], furuta_linear["K"]
    closed = np.sort_complex(np.linalg.eigvals(A - B @ K))
    np.testing.assert_allclose(furuta_linear["closed"], closed, rtol=1e-6)
    assert np.all(closed.real < 0)


def test_show_linear_lqr_gain_solves_the_riccati_equation(furuta_linear):
    from scipy.linalg import solve_continuous_are

    A, B = furuta_linear_by_sympy(FurutaPendulum().params)
    S = solve_continuous_are(A, B, Q_FURUTA, R_FURUTA)
    K = np.linalg.solve(R_FURUTA, B.T @ S)
    np.testing.assert_allclose(furuta_linear["K"], K, rtol=1e-8)


@pytest.mark.requires_octave
def test_show_linear_lqr_gain_equals_octave(requires_octave, furuta_linear):
    octave = requires_octave
    A, B = furuta_linear_by_sympy(FurutaPendulum().params)
    lit = octave.literal
    out = octave.run_octave(f"pkg load control;\nK = lqr({lit(A)}, {lit(B)}, {lit(Q_FURUTA)}, "
                            f"{lit(R_FURUTA)});\nprintf('%.17g\\n', K);\n")
    K_oct = np.array([float(v) for v in out.split()[-4:]])
    np.testing.assert_allclose(furuta_linear["K"].ravel(), K_oct, rtol=1e-8)


def test_show_linear_pendulum_trim_point_by_hand():
    # a pendulum held at th = 1 rad: tau = m g l sin th, and the tangent matrix by hand
    p = DrivenPendulum().params
    code, out, err = run("show", "pendulum", "--linear", "--x0", "1,0")
    assert code == 0, err
    tau = p["m"] * p["g"] * p["l"] * math.sin(1.0)
    held = float(re.search(r"held by u = ([-0-9.e]+)", out).group(1))
    assert held == pytest.approx(tau, rel=1e-5)
    lines = out.splitlines()
    _, _, A = parse_matrix(lines, next(i for i, x in enumerate(lines) if x.startswith("A (")))
    ml2 = p["m"] * p["l"] ** 2
    np.testing.assert_allclose(A, [[0, 1], [-p["g"] / p["l"] * math.cos(1.0), -p["b"] / ml2]],
                               rtol=1e-9)


def test_show_linear_scara_is_held_by_the_weight():
    code, out, err = run("show", "scara", "--linear")
    assert code == 0, err
    p = Scara().params
    held = [float(v) for v in re.search(r"held by u = ([-0-9., e]+)\)", out).group(1).split(",")]
    np.testing.assert_allclose(held, [0, 0, 0, p["m4"] * p["g"]], atol=1e-9)


# -- run --control ------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def swing_up(tmp_path_factory):
    out = tmp_path_factory.mktemp("swing")
    code, text, err = run("run", "furuta", "--control", "swing-up", "--umax", "0.5",
                          "--format", "csv", "--out", str(out))
    assert code == 0, err
    return text, *read_csv(out / "furuta_swing_up.csv")


def test_swing_up_meets_the_issue_targets(swing_up):
    text, header, data = swing_up
    assert header == ["t", "th0", "th1", "dth0", "dth1", "tau"]  # no reference: no extra columns
    t, u = data[:, 0], column(header, data, "tau")
    assert np.all(np.abs(u) <= UMAX), "|u| <= umax at every instant"
    assert t[-1] == 15.0
    up = np.abs(wrap(column(header, data, "th1"))) < 0.05
    assert np.all(up[t >= 10.0]), "upright by 10 s and held to 15 s"
    # the hand-over: the only repeated time (end of one segment, start of the next) ...
    repeated = t[1:][np.diff(t) == 0]
    assert len(repeated) == 1
    ts = repeated[0]
    printed = float(re.search(r"hand-over swing-up -> lqr at t = ([0-9.]+) s", text).group(1))
    assert printed == pytest.approx(ts, abs=5e-5)
    # ... where the state is on the boundary of the catch region |th1| <= 0.3, |dth1| <= 3
    row = data[np.flatnonzero(t == ts)[0]]
    level = max(abs(wrap(row[2])) / 0.3, abs(row[4]) / 3.0)
    assert level == pytest.approx(1.0, abs=1e-6)
    before = data[t < ts]
    inside = (np.abs(wrap(before[:, 2])) <= 0.3) & (np.abs(before[:, 4]) <= 3.0)
    assert not inside[1:].any(), "no earlier output row inside the region"
    assert "settle time" in text and "max |u| = 0.5" in text


@pytest.fixture(scope="module")
def scara_runs(tmp_path_factory):
    out = tmp_path_factory.mktemp("scara")
    texts = {}
    for control in ("computed-torque", "pd"):
        code, text, err = run("run", "scara", "--control", control, "--track", "pick-place",
                              "--format", "csv", "--out", str(out))
        assert code == 0, err
        texts[control] = text
    return (texts, read_csv(out / "scara_computed_torque.csv"), read_csv(out / "scara_pd.csv"))


def _fk_by_hand(q):
    l1, l2 = Scara().params["l1"], Scara().params["l2"]
    return (l1 * math.cos(q[0]) + l2 * math.cos(q[0] + q[1]),
            l1 * math.sin(q[0]) + l2 * math.sin(q[0] + q[1]))


def test_scara_tracking_errors_against_the_issue_bounds(scara_runs):
    texts, (h_ct, ct), (h_pd, pd) = scara_runs
    joints = ["q1", "q2", "q3", "q4"]
    assert h_ct == h_pd
    assert h_ct[13:] == ([f"{j}_ref" for j in joints] + [f"d{j}_ref" for j in joints]
                         + [f"e_{j}" for j in joints])
    for header, data in ((h_ct, ct), (h_pd, pd)):
        # e = q_ref - q, column by column
        for j in joints:
            np.testing.assert_array_equal(column(header, data, f"e_{j}"),
                                          column(header, data, f"{j}_ref") - column(header, data, j))
        assert data[0, 0] == 0.0 and data[-1, 0] == 4.0
        # the reference starts at home (0.6, 0) and ends at the place point (0.3, -0.5)
        first = [column(header, data, f"{j}_ref")[0] for j in joints]
        last = [column(header, data, f"{j}_ref")[-1] for j in joints]
        np.testing.assert_allclose(_fk_by_hand(first), (0.6, 0.0), atol=1e-12)
        np.testing.assert_allclose(_fk_by_hand(last), (0.3, -0.5), atol=1e-12)
    err_ct = np.array([np.max(np.abs(column(h_ct, ct, f"e_{j}"))) for j in joints])
    err_pd = np.array([np.max(np.abs(column(h_pd, pd, f"e_{j}"))) for j in joints])
    assert np.all(err_ct < 1e-3), err_ct  # rad for q1..q3, m for q4
    assert np.max(err_pd) > 100 * np.max(err_ct), (err_pd, err_ct)
    # the summary prints both kinds of joint with their units
    for text, errs in ((texts["computed-torque"], err_ct), (texts["pd"], err_pd)):
        rad = re.search(r"tracking max \|error\| \[rad\]: q1 (\S+), q2 (\S+), q3 (\S+) ", text)
        metre = re.search(r"tracking max \|error\| \[m\]: q4 (\S+) ", text)
        printed = [float(v) for v in rad.groups()] + [float(metre.group(1))]
        np.testing.assert_allclose(printed, errs, rtol=5e-3)


def test_sampled_lqr_holds_the_input_between_samples(tmp_path):
    from scipy.linalg import solve_continuous_are

    code, text, err = run("run", "furuta", "--control", "lqr", "--x0", "0,0.2,0,0", "--Ts", "0.01",
                          "--umax", "5", "--t", "0,2", "--format", "csv", "--out", str(tmp_path))
    assert code == 0, err
    header, data = read_csv(tmp_path / "furuta_lqr.csv")
    t, u = data[:, 0], column(header, data, "tau")
    changes = t[1:][np.diff(u) != 0]
    np.testing.assert_allclose(changes / 0.01, np.round(changes / 0.01), atol=1e-9)
    assert len(changes) > 100 and np.all(np.abs(u) <= 5.0)
    # the first sample: u = clip(-K x0) with K from the hand-derived pair and scipy's Riccati
    A, B = furuta_linear_by_sympy(FurutaPendulum().params)
    K = np.linalg.solve(R_FURUTA, B.T @ solve_continuous_are(A, B, Q_FURUTA, R_FURUTA))
    expected = float(np.clip(-K @ [0, 0.2, 0, 0], -5, 5)[0])
    assert abs(expected) < 5  # not clipped: the test sees K
    assert u[0] == pytest.approx(expected, rel=1e-8)
    assert abs(column(header, data, "th1")[-1]) < 0.01  # balanced


def test_lqr_default_scenario_settles(tmp_path):
    code, text, err = run("run", "furuta", "--control", "lqr", "--format", "csv",
                          "--out", str(tmp_path))
    assert code == 0, err
    assert "x0 = 0, 0.2, 0, 0" in text and "t = 0 .. 5 s" in text
    header, data = read_csv(tmp_path / "furuta_lqr.csv")
    settle = float(re.search(r"settle time \(th1 within 0.004 rad[^:]*: ([0-9.]+) s", text).group(1))
    th1 = column(header, data, "th1")
    late = data[:, 0] >= settle
    assert np.all(np.abs(th1[late]) <= 0.004 + 1e-12)
    assert np.abs(th1[~late]).max() > 0.004


# -- animations --------------------------------------------------------------------------------

def _recorder(calls, with_keywords):
    if with_keywords:
        def fake(result, path=None, fps=30, speed=1.0, trail=None, view=None, figsize=None,
                 dpi=100, reference=None, target=None):
            calls.append({"path": path, "reference": reference, "target": target})
    else:
        def fake(result, path=None, fps=30, speed=1.0, trail=None, view=None, figsize=None,
                 dpi=100):
            calls.append({"path": path})
    return fake


@pytest.mark.parametrize("with_keywords", [True, False])
def test_control_animation_passes_reference_and_target_when_accepted(monkeypatch, tmp_path,
                                                                     with_keywords):
    calls = []
    monkeypatch.setattr(animation, "animate", _recorder(calls, with_keywords))
    code, _, err = run("run", "scara", "--control", "pd", "--t", "0,0.2", "--format", "gif",
                       "--out", str(tmp_path))
    assert code == 0, err
    code, _, err = run("run", "furuta", "--control", "lqr", "--t", "0,0.2", "--format", "html",
                       "--out", str(tmp_path))
    assert code == 0, err
    assert [c["path"].rsplit("/", 1)[-1] for c in calls] == ["scara_pd.gif", "furuta_lqr.html"]
    if not with_keywords:
        assert all(set(c) == {"path"} for c in calls)
        return
    ref = Scara()  # the reference is the pick-and-place state: at rest at home at t = 0
    state0 = calls[0]["reference"](0.0)
    assert state0.shape == (2 * ref.n_dof,) and np.all(state0[4:] == 0)
    np.testing.assert_allclose(_fk_by_hand(state0), (0.6, 0.0), atol=1e-12)
    assert calls[0]["target"] is None
    assert calls[1]["reference"] is None
    np.testing.assert_array_equal(calls[1]["target"], np.zeros(4))  # upright at rest


def test_paper_animate_writes_the_two_gifs(monkeypatch, tmp_path):
    calls = []

    def fake(result, path=None, **kw):
        calls.append(path)
        with open(path, "wb") as handle:
            handle.write(b"GIF89a")

    monkeypatch.setattr(animation, "animate", fake)
    code, out, err = run("paper", "--animate", "--out", str(tmp_path))
    assert code == 0, err
    assert sorted(p.rsplit("/", 1)[-1] for p in calls) == ["furuta.gif", "scara.gif"]
    assert f"wrote {tmp_path / 'scara.gif'}" in out and f"wrote {tmp_path / 'furuta.gif'}" in out


# -- bad input ---------------------------------------------------------------------------------

@pytest.mark.parametrize("argv, message", [
    (["run", "furuta", "--control", "nope"], "unknown control 'nope' for furuta; choose from lqr, swing-up"),
    (["run", "pendulum", "--control", "lqr"], "no ready scenario for 'pendulum'"),
    (["run", "furuta", "--control", "lqr", "--u", "1"], "--u cannot be used with --control"),
    (["run", "furuta", "--control", "lqr", "--solver", "ode23"], "--solver ode23 cannot be used"),
    (["run", "furuta", "--control", "lqr", "--check"], "--check cannot be used with --control"),
    (["run", "furuta", "--control", "lqr", "--solver", "rk4", "--h", "0.01"], "cannot be used"),
    (["run", "furuta", "--control", "swing-up", "--Ts", "0.01"], "`Ts`: the swing-up"),
    (["run", "furuta", "--control", "lqr", "--track", "pick-place"], "`track` is for the SCARA"),
    (["run", "scara", "--control", "pd", "--track", "circle"], "unknown reference 'circle'; choose from pick-place"),
    (["run", "furuta", "--umax", "0.5"], "--umax needs --control"),
    (["run", "furuta", "--Ts", "0.01"], "--Ts needs --control"),
    (["run", "furuta", "--control", "lqr", "--umax", "-1"], "--umax"),
    (["run", "furuta", "--control", "lqr", "--Ts", "0"], "--Ts"),
    (["run", "furuta", "--control", "lqr", "--x0", "1,2"], "--x0 needs 4 values"),
    (["run", "furuta", "--control", "lqr", "--t", "0,1,2"], "--t: with --control give t0,tf"),
    (["show", "pendulum", "--linear", "--x0", "1,1"], "is not an equilibrium of pendulum"),
    (["show", "lorenz", "--linear", "--x0", "1,1,1"], "is not an equilibrium of lorenz"),
    (["show", "furuta", "--x0", "0,0,0,0"], "--x0 is for --linear"),
    (["show", "furuta", "--linear", "--x0", "0,0"], "--x0 needs 4 values"),
])
def test_bad_control_flags_give_one_line(tmp_path, argv, message):
    code, out, err = run(*argv, *(["--out", str(tmp_path)] if argv[0] == "run" else []))
    assert code == 2
    assert err.count("\n") == 1 and err.startswith("dynalab: error: "), err
    assert message in err, err
    assert not list(tmp_path.iterdir()), "nothing written"


def test_help_lists_the_new_flags_with_defaults():
    code, out, _ = run("run", "--help")
    text = " ".join(out.split())
    assert "--control NAME" in text and "furuta: lqr, swing-up; scara: computed-torque, pd" in text
    assert "default 0.5 for swing-up, unlimited otherwise" in text
    assert "default pick-place" in text and "default continuous" in text
    code, out, _ = run("show", "--help")
    assert "--linear" in out and "default all zeros" in " ".join(out.split())
    code, out, _ = run("paper", "--help")
    assert "--animate" in out and "default: figures only" in " ".join(out.split())
