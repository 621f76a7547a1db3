"""Animations of controlled runs (issue 14): the reference's path and ghost, the target's
ghost, the hand-over mark, time plots beside the mechanism, views from above and the side.

References: forward kinematics written here from the link lengths; closed forms of the
upright Furuta pendulum; pixel colours where those formulas put the bodies; the switch
time of the controller's event (``res.switches``) against the frame times t0 + k / fps.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from dynalab import simulate, trajectories
from dynalab.animation import CURSOR_COLOR
from dynalab.control import ComputedTorque
from dynalab.models import get_model

from helpers import switched_pendulum_run

pytest.importorskip("PIL")
from PIL import Image  # noqa: E402


@pytest.fixture(scope="module")
def pick_place():
    robot = get_model("scara")
    ref = trajectories.pick_place(robot)
    res = simulate(robot, (0, ref.tf), ref.state(0.0),
                   u=ComputedTorque(robot, np.full(4, 100.0), np.full(4, 20.0), ref))
    return robot, ref, res


@pytest.fixture(scope="module")
def switched_run():
    """A hanging pendulum pushed up by +5 N m, then (once |th - 1| < 0.5) pushed back by -5 N m."""
    return switched_pendulum_run()


def _fk(robot, q):
    """SCARA tip (x, y, z) from the joints: planar two-link kinematics, tool below the arm."""
    l1, l2 = robot.params["l1"], robot.params["l2"]
    x = l1 * np.cos(q[:, 0]) + l2 * np.cos(q[:, 0] + q[:, 1])
    y = l1 * np.sin(q[:, 0]) + l2 * np.sin(q[:, 0] + q[:, 1])
    return np.column_stack([x, y, robot.DRAW_HEIGHT - robot.DRAW_TOOL + q[:, 3]])


def _dashed(ax):
    return [line for line in ax.lines if line.get_linestyle() == "--"]


def test_scara_reference_path_is_the_kinematics_of_the_reference(pick_place):
    robot, ref, res = pick_place
    anim = res.animate(reference=ref.state, fps=10)
    np.testing.assert_allclose(anim.reference_states, ref.state(anim.times), rtol=0, atol=1e-12)
    # the path: the reference's tip over the whole run, 4 samples per frame
    (path,) = _dashed(anim.axes)
    fine = anim.times[0] + np.arange(4 * (anim.n_frames - 1) + 1) * 0.1 / 4
    expected = _fk(robot, ref.position(fine))
    np.testing.assert_allclose(np.column_stack(path.get_data_3d()), expected, atol=1e-12)
    # the run follows it: computed torque keeps the tip within 1 mm of the path
    assert np.max(np.abs(_fk(robot, res(fine)) - expected)) < 1e-3
    # time plots of q1..q4 beside it, each with the reference dashed and a cursor in step
    assert [ax.get_ylabel() for ax in anim.plot_axes] == ["q1 [rad]", "q2 [rad]", "q3 [rad]",
                                                          "q4 [m]"]
    anim.update(7)
    for i, ax in enumerate(anim.plot_axes):
        (dashed,) = _dashed(ax)
        np.testing.assert_allclose(dashed.get_ydata(), ref.position(fine)[:, i], atol=1e-12)
        (cursor,) = [line for line in ax.lines if line.get_color() == CURSOR_COLOR]
        assert list(cursor.get_xdata()) == [pytest.approx(0.7)] * 2


def test_reference_given_as_positions_only_or_per_scalar_time(pick_place):
    robot, ref, res = pick_place
    calls = []

    def scalar_only(t):  # a callable written for one time at a time
        calls.append(t)
        return ref.position(float(t))

    anim = res.animate(reference=scalar_only, fps=5, plots=False)
    np.testing.assert_allclose(anim.reference_states[:, :4], ref.position(anim.times), atol=1e-12)
    assert np.all(anim.reference_states[:, 4:] == 0.0)
    assert anim.plot_axes == [] and len(calls) > anim.n_frames


def test_scara_from_above_and_from_the_side(pick_place):
    robot, _, res = pick_place
    top = res.animate(view="top", fps=5, plots=False)
    side = res.animate(view="side", fps=5, plots=False)
    q = top.states[:, :4]
    np.testing.assert_allclose(top.geometry.points["tip"], _fk(robot, q)[:, :2], atol=1e-12)
    np.testing.assert_allclose(side.geometry.points["tip"], _fk(robot, q)[:, [0, 2]], atol=1e-12)
    assert (top.axes.get_xlabel(), top.axes.get_ylabel()) == ("x [m]", "y [m]")
    assert (side.axes.get_xlabel(), side.axes.get_ylabel()) == ("x [m]", "z [m]")
    # the side view shows the prismatic joint: the tip's height follows q4 one to one
    z = side.geometry.points["tip"][:, 1]
    np.testing.assert_allclose(z - z[0], q[:, 3] - q[0, 3], atol=1e-12)


def _rgb(path):
    return np.asarray(Image.open(path).convert("RGB")).astype(int)


def _pixel(anim, img, xy):
    px, py = anim.axes.transData.transform(xy)
    return int(round(img.shape[0] - py)), int(round(px))


def _near(img, rc, test, r=2):
    row, col = rc
    patch = img[row - r:row + r + 1, col - r:col + r + 1]
    return bool(test(patch).any())


def _greenish(p):  # the reference's colour (C2), faint or not
    return (p[..., 1] > p[..., 0] + 20) & (p[..., 1] > p[..., 2] + 20)


def _purplish(p):  # the target's colour (C4)
    return (p[..., 2] > p[..., 1] + 15) & (p[..., 0] > p[..., 1] + 5)


def test_pendulum_reference_ghost_and_target_pixels(tmp_path):
    # the pendulum hangs at rest; the reference swings from 0.6 to 1.2 rad; the target is upright
    res = simulate("pendulum", (0, 1), x0=[0.0, 0.0], u=0)
    l = res.model.params["l"]

    def reference(t):
        return np.array([0.6 + 0.6 * t])

    anim = res.animate(reference=reference, target=[math.pi, 0.0], fps=10, trail=0, plots=False)
    k = 5
    png = tmp_path / "frame.png"
    anim.save_frame(png, k)
    img = _rgb(png)
    th = 0.6 + 0.6 * anim.times[k]
    for f in np.linspace(0.25, 0.75, 9):  # along the ghost rod at the current reference
        assert _near(img, _pixel(anim, img, (f * l * math.sin(th), -f * l * math.cos(th))),
                     _greenish), f
        # along the target's upright rod
        assert _near(img, _pixel(anim, img, (0.0, f * l)), _purplish), f
        # and nothing green on the mirror image of the ghost
        assert not _near(img, _pixel(anim, img, (-f * l * math.sin(th), -f * l * math.cos(th))),
                         _greenish), f
    # the dashed path: most points of the reference's arc (dashes leave gaps) are green
    arc = 0.6 + 0.6 * np.linspace(0.02, 0.98, 40)
    on = [_near(img, _pixel(anim, img, (l * math.sin(a), -l * math.cos(a))), _greenish)
          for a in arc]
    assert sum(on) >= 24
    off = [_near(img, _pixel(anim, img, (0.8 * l * math.sin(a), -0.8 * l * math.cos(a))),
                 _greenish, r=1) for a in arc[::4] if abs(a - th) > 0.15]
    assert not any(off)


def test_furuta_target_upright_ghost_and_turns():
    res = simulate("furuta", (0, 2), x0=[0.0, 2 * math.pi + 0.3, 0.0, 0.0], u=0)
    model = res.model
    L0, L1 = model.params["L0"], model.params["L1"]
    anim = res.animate(target=[0.0, 0.0, 0.0, 0.0], fps=5)
    ghosts = [line for line in anim.axes.lines if line.get_alpha() is not None
              and line.get_alpha() < 1 and line.get_marker() == "o"]
    (joints,) = ghosts
    # upright: the pivot at (L0, 0, 0), the bob straight above it
    pts = np.column_stack(joints.get_data_3d())
    assert any(np.allclose(p, [L0, 0.0, L1], atol=1e-12) for p in pts)
    assert any(np.allclose(p, [L0, 0.0, 0.0], atol=1e-12) for p in pts)
    # the plot beside shows th1's target at the turn nearest the run's end (2 pi k)
    ax = [a for a in anim.plot_axes if a.get_ylabel() == "th1 [rad]"][0]
    (target,) = [line for line in ax.lines if line.get_linestyle() == ":"]
    turns = round(res.x[-1, 1] / (2 * math.pi))
    assert target.get_ydata()[0] == pytest.approx(2 * math.pi * turns, abs=1e-12)


def _brownish(p):  # the hand-over colour (C5, #8c564b)
    return (p[..., 0] > p[..., 1] + 30) & (p[..., 0] > p[..., 2] + 30) & (p[..., 0] < 215)


def test_hand_over_text_only_after_the_switch(switched_run):
    res = switched_run
    assert len(res.switches) == 1
    ts = res.switches[0][0]
    assert 0.2 < ts < 2.8
    anim = res.animate(fps=10, trail=0, plots=False)
    (text,) = [t for t in anim.axes.texts if t.get_color() != "black"]
    frames = list(anim.frames_rgba())
    anim.update(anim.n_frames - 1)
    assert text.get_text() == f"hand-over t = {ts:.2f} s"
    box = text.get_window_extent(anim.figure.canvas.get_renderer())
    height = frames[0].shape[0]
    rows = slice(int(height - box.y1) - 1, int(height - box.y0) + 2)
    cols = slice(int(box.x0) - 1, int(box.x1) + 2)
    for k, rgba in enumerate(frames):
        shown = _brownish(rgba[rows, cols, :3].astype(int)).sum() > 20
        assert shown == (anim.times[k] >= ts), (k, anim.times[k], ts)


def test_hand_over_line_on_the_plots_beside(switched_run, tmp_path):
    res = switched_run
    ts = res.switches[0][0]
    anim = res.animate(fps=10, trail=0)  # a switched run gets plots by default
    assert [ax.get_ylabel() for ax in anim.plot_axes] == ["th [rad]"]
    ax = anim.plot_axes[0]
    png = tmp_path / "f.png"
    anim.save_frame(png, 0)
    img = _rgb(png)
    (x0, y0), (x1, y1) = ax.transAxes.transform([(0, 0.1), (0, 0.9)])
    col = int(round(ax.transData.transform((ts, 0.0))[0]))
    rows = [int(round(img.shape[0] - y)) for y in np.linspace(y0, y1, 30)]
    assert sum(_brownish(img[r, col - 1:col + 2]).any() for r in rows) >= 15  # dash-dot
    assert not any(_brownish(img[r, col + 15]).any() for r in rows)
    # the time plot (view="time") carries the same line and the text
    timed = res.animate(view="time", fps=10)
    for axis in timed.figure.axes:
        assert any(list(line.get_xdata()) == [ts, ts] and line.get_linestyle() == "-."
                   for line in axis.lines)
    timed.update(timed.n_frames - 1)
    assert f"hand-over t = {ts:.2f} s" in [t.get_text() for t in timed.figure.texts]


def test_bad_reference_target_plots_view_name_the_argument():
    res = simulate("pendulum", (0, 1))
    cases = [
        (dict(reference=3.0), TypeError, "reference must be a callable t -> state of pendulum"),
        (dict(reference=lambda t: [1.0, 2.0, 3.0]), ValueError,
         r"reference\(t\) must return one state of pendulum \(2 values: th, dth; or its 1 "
         r"positions\), got shape \(3,\)"),
        (dict(reference=lambda t: [1.0 / 0.0]), ValueError,
         "reference: calling it at t = 0 s failed"),
        (dict(reference=lambda t: [math.nan, 0.0]), ValueError, "reference.* is not finite"),
        (dict(target=[1, 2, 3]), ValueError, "target must be one state of pendulum"),
        (dict(target="up"), ValueError, "target must be one state of pendulum"),
        (dict(target=[math.inf, 0]), ValueError, "target must be finite"),
        (dict(plots=["zz"]), ValueError, r"plots: 'zz' is not a state or input of pendulum"),
        (dict(plots=3), TypeError, "plots must be True, False or a list"),
        (dict(view="top"), ValueError, "view: 'top' is for 3-D drawings"),
        (dict(view="diagonal"), ValueError, "view must be"),
    ]
    for kwargs, error, message in cases:
        with pytest.raises(error, match=message):
            res.animate(**kwargs)
