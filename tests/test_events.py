"""Events against closed forms: free fall, zero crossings, several components, terminal."""

import numpy as np
import pytest

import dynalab

G = 9.81


def free_fall(t, y):
    return [y[1], -G]


def ground(t, y):
    return y[0], True, -1


@pytest.mark.parametrize("solver", [dynalab.ode45, dynalab.ode23])
@pytest.mark.parametrize("tspan", [[0, 5], np.linspace(0, 5, 11)])
def test_free_fall_terminal_event(solver, tspan):
    h0 = 10.0
    sol = solver(free_fall, tspan, [h0, 0.0], dynalab.odeset(Events=ground))
    t_hit = np.sqrt(2 * h0 / G)
    assert sol.success and sol.terminated_by_event
    assert sol.te.shape == (1,) and sol.ie.tolist() == [0]
    # The motion is a quadratic in t: both pairs integrate it exactly, so the event is
    # found to round-off by root finding on the interpolant.
    assert sol.te[0] == pytest.approx(t_hit, rel=1e-12)
    np.testing.assert_allclose(sol.ye[0], [0.0, -G * t_hit], atol=1e-9)
    assert sol.t[-1] == sol.te[0]
    np.testing.assert_array_equal(sol.y[-1], sol.ye[0])
    assert np.all(sol.t[:-1] < t_hit)
    assert sol(t_hit * 0.5)[0] == pytest.approx(h0 - G * (t_hit * 0.5) ** 2 / 2, rel=1e-12)


def oscillator(t, y):
    return [y[1], -y[0]]


def test_zero_crossings_of_sine_nonterminal():
    # y = sin t: zeros at k*pi. Direction -1 keeps only the downward ones (pi, 3pi, ...).
    def both(t, y):
        return y[0], False, 0

    def downward(t, y):
        return y[0], False, -1

    opts = dynalab.odeset(RelTol=1e-8, AbsTol=1e-10)
    sol = dynalab.ode45(oscillator, [0, 20], [0.0, 1.0], dynalab.odeset(opts, Events=both))
    np.testing.assert_allclose(sol.te, np.pi * np.arange(1, 7), rtol=0, atol=1e-8)
    assert sol.t[-1] == 20 and not sol.terminated_by_event
    down = dynalab.ode45(oscillator, [0, 20], [0.0, 1.0], dynalab.odeset(opts, Events=downward))
    np.testing.assert_allclose(down.te, np.pi * np.array([1, 3, 5]), rtol=0, atol=1e-8)
    np.testing.assert_allclose(down.ye[:, 1], -1.0, atol=1e-8)  # y' = cos(k pi) = -1


def test_several_components_in_one_step_are_recorded_in_time_order():
    # y = t on [0, 1] in one big step: components fire at t = 0.7, 0.2, 0.5 in one step.
    def levels(t, y):
        return [y[0] - 0.7, y[0] - 0.2, y[0] - 0.5], [False, False, False], [0, 0, 0]

    sol = dynalab.ode45(lambda t, y: [1.0], [0, 1], [0.0],
                        dynalab.odeset(Events=levels, InitialStep=1.0, MaxStep=1.0))
    assert sol.stats.nsteps == 1
    np.testing.assert_allclose(sol.te, [0.2, 0.5, 0.7], rtol=1e-14)
    assert sol.ie.tolist() == [1, 2, 0]


def test_terminal_event_stops_before_later_events():
    def levels(t, y):
        return [y[0] - 0.7, y[0] - 0.2, y[0] - 0.5], [False, False, True], [0, 0, 0]

    sol = dynalab.ode45(lambda t, y: [1.0], [0, 1], [0.0],
                        dynalab.odeset(Events=levels, InitialStep=1.0, MaxStep=1.0))
    np.testing.assert_allclose(sol.te, [0.2, 0.5], rtol=1e-14)
    assert sol.ie.tolist() == [1, 2]
    assert sol.t[-1] == pytest.approx(0.5, rel=1e-14)
    np.testing.assert_allclose(sol.y[:, 0], sol.t, rtol=1e-13, atol=1e-15)


def test_event_starting_at_zero_does_not_fire_at_t0():
    sol = dynalab.ode45(oscillator, [0, 4], [0.0, 1.0],
                        dynalab.odeset(Events=lambda t, y: (y[0], True, 0)))
    assert sol.te[0] == pytest.approx(np.pi, abs=1e-3)


def test_events_with_extra_arguments_and_bad_events_function():
    def rhs(t, y, k):
        return [-k * y[0]]

    def half(t, y, k):
        return y[0] - 0.5, True, 0

    sol = dynalab.ode45(rhs, [0, 5], [1.0], dynalab.odeset(Events=half, RelTol=1e-9, AbsTol=1e-12),
                        2.0)
    assert sol.te[0] == pytest.approx(np.log(2) / 2, rel=1e-8)
    with pytest.raises(ValueError, match="three values"):
        dynalab.ode45(oscillator, [0, 1], [0, 1], dynalab.odeset(Events=lambda t, y: y[0]))


def test_output_fcn_sees_every_row_and_can_stop():
    calls = []

    def record(t, y, flag):
        calls.append((flag, np.array(t), np.array(y)))
        return False

    sol = dynalab.ode45(oscillator, [0, 3], [0.0, 1.0], dynalab.odeset(OutputFcn=record))
    assert calls[0][0] == "init" and calls[-1][0] == "done"
    t_seen = np.concatenate([c[1] for c in calls[1:-1]])
    np.testing.assert_array_equal(t_seen, sol.t[1:])
    np.testing.assert_allclose(np.vstack([c[2] for c in calls[1:-1]]), sol.y[1:], rtol=1e-13,
                               atol=1e-15)

    stop = dynalab.ode45(oscillator, [0, 3], [0.0, 1.0],
                         dynalab.odeset(OutputFcn=lambda t, y, flag: flag == "" and t[-1] > 1))
    assert 1 < stop.t[-1] < 3 and "OutputFcn" in stop.message


def test_stats_printing(capsys):
    sol = dynalab.ode45(oscillator, [0, 3], [0.0, 1.0], dynalab.odeset(Stats="on"))
    out = capsys.readouterr().out.splitlines()
    assert out == [f"Number of successful steps: {sol.stats.nsteps}",
                   f"Number of failed attempts:  {sol.stats.nfailed}",
                   f"Number of function calls:   {sol.stats.nfevals}"]
