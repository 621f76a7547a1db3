"""The convergence check's verdicts against truths known independently (DOP853, rtol 1e-12)."""

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from dynalab import odeset, simulate
from dynalab.cli import main
from dynalab.models import FurutaPendulum, Scara

PAPER_U = np.array([3.0, 2.0, 0.0, 30.0])


def truth(model, u, tspan, x0, t_eval):
    sol = solve_ivp(lambda t, x: model.rhs(t, x, u), tspan, x0, method="DOP853",
                    rtol=1e-12, atol=1e-12, t_eval=t_eval)
    return sol.y.T


def first_exit(run_t, run_x, true_x, band=0.01):
    """First time any state is off the truth by more than band x its true range."""
    threshold = band * np.ptp(true_x, axis=0)
    outside = np.any(np.abs(run_x - true_x) > threshold, axis=1)
    return run_t[np.argmax(outside)] if outside.any() else None


def test_scara_paper_run_is_converged():
    res = simulate(Scara(), (0, 10), u=PAPER_U, check=True)
    assert res.check.converged and res.check.diverges_at is None
    true_x = truth(Scara(), PAPER_U, (0, 10), np.zeros(8), res.t)
    assert first_exit(res.t, res.x, true_x) is None  # the truth agrees
    # The reported deviations are those from the truth, to the reference's own error.
    true_dev = np.max(np.abs(res.x - true_x), axis=0)
    reported = np.array([res.check.max_deviation[n] for n in res.state_names])
    np.testing.assert_allclose(reported, true_dev, rtol=0.05, atol=1e-6)
    assert res.check.energy_drift is None  # SCARA has friction: no conserved energy
    assert res.check.verdict().startswith("converged")


def test_pendulum_near_upright_diverges_when_the_truth_says_so():
    model = FurutaPendulum()
    x0 = [0.0, 0.1, 0.0, 0.0]
    res = simulate(model, (0, 10), x0=x0, u=[0.0], check=True)
    true_x = truth(model, np.zeros(1), (0, 10), x0, res.t)
    t_true = first_exit(res.t, res.x, true_x)
    assert t_true is not None and 0.5 < t_true < 2.0  # the issue measured ~1.1 s
    assert not res.check.converged
    assert res.check.diverges_at == pytest.approx(t_true, abs=0.05)
    assert "not converged after t = " in res.check.verdict()
    assert "tighten RelTol" in res.check.verdict()
    # Tighter tolerances cure it, and the check says so.
    tight = simulate(model, (0, 10), x0=x0, u=[0.0], check=True,
                     options=odeset(RelTol=1e-8, AbsTol=1e-10))
    assert tight.check.converged
    assert first_exit(tight.t, tight.x, truth(model, np.zeros(1), (0, 10), x0, tight.t)) is None


def test_energy_drift_of_a_conservative_run():
    model = FurutaPendulum()
    x0 = [0.0, 0.1, 0.0, 0.0]
    res = simulate(model, (0, 10), x0=x0, u=[0.0], check=True)
    drift = res.check.energy_drift
    assert res.check.energy_drift_from == 0.0
    # The reference (RelTol 1e-6) keeps the energy to about 1e-5 of the energy exchanged;
    # DOP853 at 1e-12 (nearly exact) keeps it far better, so the drift is the reference's.
    true_x = truth(model, np.zeros(1), (0, 10), x0, res.check.reference.t)
    energy_true = model.energy(true_x)
    kinetic = max(model.kinetic_energy(x[:2], x[2:]) for x in true_x)
    true_drift = np.ptp(energy_true) / kinetic
    assert true_drift < 1e-9
    assert true_drift < drift < 1e-4
    ref_energy = model.energy(res.check.reference.x)
    assert drift == pytest.approx(np.max(np.abs(ref_energy - ref_energy[0])) / kinetic,
                                  rel=0.05)


def test_pulse_scenario_checks_energy_after_the_pulse():
    res = simulate(FurutaPendulum(), (0, 10), check=True)  # default: 0.1 s torque pulse
    assert res.check.energy_drift_from == pytest.approx(0.1, abs=0.01)
    assert res.check.energy_drift < 1e-4


def test_thresholds_are_parameters():
    res = simulate(Scara(), (0, 10), u=PAPER_U, check=True, check_band=1e-6)
    assert not res.check.converged  # nothing is converged to a millionth of its range
    with pytest.raises(ValueError, match="band"):
        simulate(Scara(), (0, 10), u=PAPER_U, check=True, check_band=2)
    loose = simulate(Scara(), (0, 10), u=PAPER_U, check=True, check_tighten=10)
    assert loose.check.tighten == 10
    assert loose.check.reference.stats.nsteps < \
        simulate(Scara(), (0, 10), u=PAPER_U, check=True).check.reference.stats.nsteps


def test_fixed_step_run_is_checked_against_ode45():
    res = simulate("vanderpol", (0, 10), solver="euler", h=0.05, check=True)
    assert not res.check.converged
    assert res.check.reference.solver == "ode45"
    fine = simulate("vanderpol", (0, 10), solver="rk4", h=0.01, check=True)
    assert fine.check.converged


def test_cli_prints_the_verdict_and_marks_the_figure(tmp_path, capsys):
    code = main(["run", "furuta", "--x0", "0,0.1,0,0", "--u", "0", "--check",
                 "--out", str(tmp_path)])
    out = capsys.readouterr().out
    assert code == 0
    assert "check: not converged after t = 1.06 s" in out
    res = simulate(FurutaPendulum(), (0, 10), x0=[0, 0.1, 0, 0], u=[0.0], check=True)
    fig = res.plot()
    ax = fig.axes[0]
    assert len(ax.get_lines()) == 2  # the run and the thin reference
    shaded = [p for p in ax.patches]
    assert len(shaded) == 1
    # axvspan gives a Rectangle (matplotlib >= 3.9) or a Polygon (older).
    patch = shaded[0]
    x_left = patch.get_x() if hasattr(patch, "get_x") else np.min(patch.get_xy()[:, 0])
    assert x_left == pytest.approx(res.check.diverges_at)
    assert "not converged" in fig._suptitle.get_text()


def test_paper_command_reports_both_checks(tmp_path, capsys):
    assert main(["paper", "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert out.count("check: ") == 2
    assert "scara" in out and "check: converged" in out
