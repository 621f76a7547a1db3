"""Animations (issue 14): model geometry against kinematics, frame times, GIF/HTML files,
a rendered frame's pixels, the mp4 message, the CLI."""

from __future__ import annotations

import math
import os
import shutil

import numpy as np
import pytest

from dynalab import simulate
from dynalab.animation import MP4_MESSAGE, frame_times
from dynalab.cli import main
from dynalab.models import get_model, list_models
from dynalab.simulate import FigureError

pytest.importorskip("PIL")
from PIL import Image  # noqa: E402


def _dist(a, b):
    return np.linalg.norm(np.asarray(a) - np.asarray(b), axis=-1)


@pytest.fixture(scope="module")
def scara_run():
    return simulate("scara", (0, 10))


def test_every_builtin_model_has_a_geometry_of_its_states():
    for name, _ in list_models():
        model = get_model(name)
        one = model.geometry(model.default_x0)
        rows = model.geometry(np.tile(model.default_x0, (5, 1)))
        for key, value in one.points.items():
            assert value.shape == (one.dim,)
            assert rows.points[key].shape == (5, one.dim)
            np.testing.assert_array_equal(rows.points[key][3], value)
    with pytest.raises(ValueError, match="x must be one state of pendulum"):
        get_model("pendulum").geometry([1.0, 2.0, 3.0])


def test_scara_end_effector_is_the_forward_kinematics(scara_run):
    model = scara_run.model
    x = scara_run.x
    geo = model.geometry(x)
    l1, l2 = model.params["l1"], model.params["l2"]
    q1, q2, q4 = x[:, 0], x[:, 1], x[:, 3]
    # planar 2-link forward kinematics written here from the link lengths and angles
    fk_x = l1 * np.cos(q1) + l2 * np.cos(q1 + q2)
    fk_y = l1 * np.sin(q1) + l2 * np.sin(q1 + q2)
    np.testing.assert_allclose(geo.points["tip"][:, 0], fk_x, rtol=0, atol=1e-12)
    np.testing.assert_allclose(geo.points["tip"][:, 1], fk_y, rtol=0, atol=1e-12)
    # the tip moves vertically with q4, one to one
    np.testing.assert_allclose(geo.points["tip"][:, 2] - q4, geo.points["tip"][0, 2] - q4[0],
                               atol=1e-12)
    np.testing.assert_allclose(_dist(geo.points["joint1"], geo.points["elbow"]), l1, atol=1e-12)
    np.testing.assert_allclose(_dist(geo.points["elbow"], geo.points["quill"]), l2, atol=1e-12)
    assert geo.points["tip"][-1, 2] - geo.points["tip"][0, 2] > 1.0  # tau4 > m4 g: it rises


def test_furuta_bob_distance_and_planes():
    res = simulate("furuta", (0, 5))
    model, x = res.model, res.x
    geo = model.geometry(x)
    L0, L1 = model.params["L0"], model.params["L1"]
    axis, pivot, bob = geo.points["axis"], geo.points["pivot"], geo.points["bob"]
    np.testing.assert_allclose(_dist(axis, pivot), L0, atol=1e-12)
    np.testing.assert_allclose(_dist(pivot, bob), L1, atol=1e-12)
    # the pendulum is perpendicular to the arm, so |bob| = sqrt(L0^2 + L1^2)
    np.testing.assert_allclose(_dist(axis, bob), math.hypot(L0, L1), atol=1e-12)
    np.testing.assert_allclose(pivot[:, 2], 0.0, atol=1e-15)  # arm in the horizontal plane
    np.testing.assert_allclose(bob[:, 2] - pivot[:, 2], L1 * np.cos(x[:, 1]), atol=1e-12)
    # the model's kinetic energy is that of this geometry: the centre of mass at l1 along
    # the rod, its velocity by the chain rule of the drawn points (finite differences)
    th, dth = x[:, :2], x[:, 2:]
    l1, m1, I0, I1 = (model.params[k] for k in ("l1", "m1", "I0", "I1"))
    eps = 1e-6

    def com(q):  # centre of mass of the pendulum: l1 along the drawn rod
        pts = model.geometry(np.concatenate([q, 0 * q])).points
        return pts["pivot"] + l1 / L1 * (pts["bob"] - pts["pivot"])

    for i in range(0, len(x), max(1, len(x) // 20)):
        v = sum((dth[i] @ e) * (com(th[i] + eps * e) - com(th[i] - eps * e)) / (2 * eps)
                for e in np.eye(2))
        T = 0.5 * I0 * dth[i, 0] ** 2 + 0.5 * I1 * dth[i, 1] ** 2 + 0.5 * m1 * v @ v
        M = model.mass_matrix(th[i])
        assert T == pytest.approx(0.5 * dth[i] @ M @ dth[i], rel=1e-6, abs=1e-12)


@pytest.mark.parametrize("name, rods", [
    ("pendulum", [("pivot", "bob", "l")]),
    ("double_pendulum", [("pivot", "elbow", "l1"), ("elbow", "tip", "l2")]),
])
def test_pendulum_rods_keep_their_length(name, rods):
    res = simulate(name, (0, 10))
    geo = res.model.geometry(res.x)
    for a, b, length in rods:
        np.testing.assert_allclose(_dist(geo.points[a], geo.points[b]),
                                   res.model.params[length], rtol=0, atol=1e-12)
    th = res.x[:, 0]
    l = res.model.params["l" if name == "pendulum" else "l1"]
    first = geo.points["bob" if name == "pendulum" else "elbow"]
    np.testing.assert_allclose(first, l * np.column_stack([np.sin(th), -np.cos(th)]), atol=1e-12)


def test_cartpole_pole_and_msd_block():
    res = simulate("cartpole", (0, 3))
    geo = res.model.geometry(res.x)
    pole = 2 * res.model.params["l"]
    np.testing.assert_allclose(_dist(geo.points["pivot"], geo.points["tip"]), pole, atol=1e-12)
    np.testing.assert_allclose(geo.points["pivot"][:, 0], res.x[:, 0], atol=0)
    np.testing.assert_allclose(geo.points["tip"][:, 1], pole * np.cos(res.x[:, 1]), atol=1e-12)
    res = simulate("mass_spring_damper", (0, 3))
    geo = res.model.geometry(res.x)
    model = res.model
    np.testing.assert_allclose(geo.points["b0"][:, 0], model.DRAW_REST + res.x[:, 0], atol=1e-15)
    # the spring ends on the wall and on the block
    assert np.all(geo.points["s0"][:, 0] == 0.0)
    np.testing.assert_allclose(geo.points["s18"][:, 0], geo.points["b0"][:, 0])


def test_dc_motor_mark_and_phase_points():
    res = simulate("dc_motor", (0, 2))
    geo = res.model.geometry(res.x)
    th = res.x[:, 0]
    r = res.model.DRAW_RADIUS
    np.testing.assert_allclose(geo.points["mark"], r * np.column_stack([np.cos(th), np.sin(th)]),
                               atol=1e-15)
    for name in ("duffing", "vanderpol", "lorenz"):
        res = simulate(name, (0, 2))
        geo = res.model.geometry(res.x)
        np.testing.assert_array_equal(geo.points["state"], res.x[:, :geo.dim])
        assert geo.trace == "state"


def test_frame_times_are_t0_plus_k_speed_over_fps():
    res = simulate("pendulum", (0.5, 3.0))
    for fps, speed in ((30, 1.0), (24, 0.5), (10, 2.0)):
        anim = res.animate(fps=fps, speed=speed)
        k = np.arange(anim.n_frames)
        np.testing.assert_array_equal(anim.times, 0.5 + k * speed / fps)
        assert anim.times[-1] <= 3.0 + 1e-12 and anim.times[-1] + speed / fps > 3.0
        # the states come from the dense output, not the solver's rows
        np.testing.assert_array_equal(anim.states, res(anim.times))
    np.testing.assert_array_equal(frame_times(0, 1, 4), [0, 0.25, 0.5, 0.75, 1.0])
    for bad, word in ((dict(fps=0), "fps"), (dict(speed=-1), "speed"), (dict(trail=-2), "trail"),
                      (dict(view=(10, 20)), "view"), (dict(fps=float("nan")), "fps")):
        with pytest.raises(ValueError, match=word):
            res.animate(**bad)


def test_gif_frames_and_size(tmp_path):
    res = simulate("double_pendulum", (0, 2))
    path = tmp_path / "dp.gif"
    anim = res.animate(path, fps=15, figsize=(4, 3), dpi=80)
    with Image.open(path) as im:
        assert im.n_frames == anim.n_frames == 31
        assert im.size == (320, 240)
    assert [p.name for p in tmp_path.iterdir()] == ["dp.gif"]  # no temporary left


def test_html_plays_offline(tmp_path):
    res = simulate("lorenz", (0, 1))
    path = tmp_path / "lorenz.html"
    anim = res.animate(path, fps=10)
    text = path.read_text(encoding="utf-8")
    assert text.startswith("<!DOCTYPE html>")
    assert text.count("data:image/png;base64") == anim.n_frames == 11
    assert "http://" not in text and "https://" not in text  # nothing fetched online
    assert "<script" in anim._repr_html_()


def test_html_frames_are_the_blitted_frames_losslessly(tmp_path):
    import base64
    import io
    import json
    import re

    res = simulate("double_pendulum", (0, 1))
    anim = res.animate(fps=5, figsize=(4, 3), dpi=80)
    page = anim.to_jshtml()
    frames = json.loads(re.search(r"var frames = (\[.*?\]);", page).group(1))
    times = json.loads(re.search(r"var times = (\[.*?\]);", page).group(1))
    assert times == anim.times.tolist() and len(frames) == anim.n_frames == 6
    blitted = list(anim.frames_rgba())
    for k in (0, 3, 5):
        data = base64.b64decode(frames[k].split(",", 1)[1])
        png = np.asarray(Image.open(io.BytesIO(data)).convert("RGB"))
        assert png.shape == (240, 320, 3)
        np.testing.assert_array_equal(png, blitted[k][..., :3])  # PNG: no quality lost
    # a blitted frame is the figure drawn whole (savefig) at that time
    whole = tmp_path / "whole.png"
    anim.save_frame(whole, 3)
    full = np.asarray(Image.open(whole).convert("RGB")).astype(int)
    differ = np.any(np.abs(full - blitted[3][..., :3].astype(int)) > 40, axis=2)
    assert differ.mean() < 0.002


def _ffmpeg_or_skip():
    from dynalab.animation_writers import ffmpeg_path

    if ffmpeg_path() and shutil.which("ffprobe"):
        return
    if os.environ.get("DYNALAB_REQUIRE_FFMPEG", "").strip() not in ("", "0"):
        pytest.fail("ffmpeg/ffprobe not found but DYNALAB_REQUIRE_FFMPEG=1", pytrace=False)
    pytest.skip("ffmpeg is not installed")


def _ffprobe(path):
    import json
    import subprocess

    out = subprocess.run(["ffprobe", "-v", "error", "-count_frames", "-select_streams", "v:0",
                          "-show_entries", "stream=nb_read_frames,width,height,codec_name,"
                          "avg_frame_rate:format=duration", "-of", "json", str(path)],
                         capture_output=True, text=True, check=True, timeout=120).stdout
    info = json.loads(out)
    return info["streams"][0], float(info["format"]["duration"])


@pytest.mark.parametrize("fps, size, dpi", [(15, (4.0, 3.0), 100), (24, (3.125, 2.125), 40)])
def test_mp4_frames_size_and_duration(tmp_path, fps, size, dpi):
    _ffmpeg_or_skip()
    res = simulate("pendulum", (0, 2))
    path = tmp_path / "p.mp4"
    anim = res.animate(path, fps=fps, figsize=size, dpi=dpi)
    stream, duration = _ffprobe(path)
    assert int(stream["nb_read_frames"]) == anim.n_frames == 2 * fps + 1
    # H.264 in yuv420p needs even sizes: an odd one (125 x 85) is padded by one pixel
    width, height = (int(v * dpi) for v in size)  # sizes exact in binary
    assert (stream["width"], stream["height"]) == (width + width % 2, height + height % 2)
    assert stream["codec_name"] == "h264" and stream["avg_frame_rate"] == f"{fps}/1"
    assert duration == pytest.approx(anim.n_frames / fps, abs=0.5 / fps)
    assert [p.name for p in tmp_path.iterdir()] == ["p.mp4"]  # no temporary left


def test_mp4_failure_keeps_the_old_file(tmp_path, monkeypatch):
    _ffmpeg_or_skip()
    import matplotlib

    path = tmp_path / "p.mp4"
    path.write_bytes(b"old")
    fake = tmp_path / "ffmpeg"  # an "ffmpeg" that fails at once
    fake.write_text("#!/bin/sh\necho 'Unknown encoder' >&2\nexit 1\n")
    fake.chmod(0o755)
    monkeypatch.setitem(matplotlib.rcParams, "animation.ffmpeg_path", str(fake))
    res = simulate("pendulum", (0, 1))
    with pytest.raises(FigureError, match=r"cannot write the animation .*p\.mp4: ffmpeg failed: "
                                          r"Unknown encoder$"):
        res.animate(path, fps=10)
    assert path.read_bytes() == b"old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ffmpeg", "p.mp4"]


def test_model_without_geometry_gets_a_time_cursor(tmp_path):
    res = simulate("pendulum", (0, 1))
    anim = res.animate(view="time", fps=10)
    assert anim.geometry is None and anim._cursors
    anim.update(5)
    assert all(c.get_xdata()[0] == pytest.approx(0.5) for c in anim._cursors)
    anim.save(tmp_path / "p.gif")
    with Image.open(tmp_path / "p.gif") as im:
        assert im.n_frames == 11


def test_rendered_frame_shows_the_hanging_pendulum(tmp_path):
    res = simulate("pendulum", (0, 1), x0=[0.0, 0.0], u=0)
    anim = res.animate(fps=10, trail=0)
    png = tmp_path / "frame.png"
    anim.save_frame(png, 0)
    img = np.asarray(Image.open(png).convert("RGB")).astype(int)
    height = img.shape[0]
    to_px = anim.axes.transData.transform
    (px, py), (bx, by) = to_px([0.0, 0.0]), to_px([0.0, -1.0])  # pivot, bob (y from below)
    col = int(round(px))
    dark = img.sum(axis=2) < 200
    for f in np.linspace(0.2, 0.8, 13):  # along the rod, away from the joint markers
        row = int(round(height - (py + f * (by - py))))
        assert dark[row, col - 2:col + 3].any(), f
        # the side of the rod, 20 px off: background
        assert not dark[row, col + 20] and not dark[row, col - 20]
    # nothing dark above the pivot (the rod hangs down)
    rows_above = [int(round(height - (py + 0.5 * (py - by))))]
    assert not dark[rows_above[0], col - 2:col + 3].any()


def test_mp4_without_ffmpeg_is_one_clear_line(monkeypatch, tmp_path, capsys):
    monkeypatch.setattr(shutil, "which", lambda *a, **k: None)
    res = simulate("pendulum", (0, 1))
    with pytest.raises(FigureError, match=r"^mp4 needs ffmpeg \(apt install ffmpeg\); use gif or html$"):
        res.animate(tmp_path / "p.mp4")
    assert not os.listdir(tmp_path)
    assert main(["run", "pendulum", "--t", "0,1", "--format", "mp4", "--out", str(tmp_path)]) == 2
    assert capsys.readouterr().err.strip() == f"dynalab: error: {MP4_MESSAGE}"


def test_cli_animate_and_run_formats(tmp_path, capsys):
    assert main(["animate", "pendulum", "--t", "0,1", "--out", str(tmp_path)]) == 0
    assert main(["run", "vanderpol", "--t", "0,1", "--format", "csv,html",
                 "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "wrote" in out and "pendulum.gif" in out and "vanderpol.html" in out
    assert sorted(os.listdir(tmp_path)) == ["pendulum.gif", "vanderpol.csv", "vanderpol.html"]
    with Image.open(tmp_path / "pendulum.gif") as im:
        assert im.n_frames == 31
    assert main(["animate", "pendulum", "--format", "webm", "--out", str(tmp_path)]) == 2
    assert "unknown format 'webm'" in capsys.readouterr().err


def test_unknown_suffix_names_the_file(tmp_path):
    res = simulate("pendulum", (0, 1))
    with pytest.raises(FigureError, match="p.avi"):
        res.animate(tmp_path / "p.avi")


def test_toml_model_is_animated_as_its_time_plot(tmp_path):
    from pathlib import Path

    # (a file without [draw]: the mechanical examples draw themselves, test_model_draw.py)
    toml = Path(__file__).resolve().parents[1] / "examples" / "models" / "rlc_circuit.toml"
    res = simulate(get_model(str(toml)), (0, 1))
    anim = res.animate(tmp_path / "d.gif", fps=10)
    assert anim.geometry is None
    with Image.open(tmp_path / "d.gif") as im:
        assert im.n_frames == 11


#: A minimal DOM for the player's script under node: elements by id and selector, click
#: events, and timers run by hand; prints what the page shows after each action.
_NODE_HARNESS = r"""
const els = {};
function el(id) {
  return els[id] || (els[id] = {id: id, src: "", value: 0, checked: false, innerHTML: "",
    textContent: "", listeners: {},
    getAttribute: function (a) { return this.attrs ? this.attrs[a] : null; },
    addEventListener: function (type, fn) { this.listeners[type] = fn; },
    querySelector: function (sel) { return el(sel); }});
}
const timers = [];
global.setInterval = function (fn, ms) { timers.push({fn: fn, ms: ms}); return timers.length; };
global.clearInterval = function (id) { timers[id - 1] = null; };
global.document = {getElementById: el};
const UID = process.argv[2];
function click(go) {
  el(UID).listeners.click({target: {getAttribute: function () { return go; }}});
}
function state(what) {
  const img = el(UID + "-img"), label = el(UID + "-time");
  console.log(JSON.stringify([what, img.src, label.textContent,
                              String(el("input[type=range]").value)]));
}
require(process.argv[3]);
state("start");
click("next"); click("next"); state("next2");
click("back"); state("back");
click("last"); state("last");
click("first"); state("first");
click("play");
const live = timers.filter(Boolean);
console.log(JSON.stringify(["interval", live.length, live.length ? live[0].ms : null]));
for (let i = 0; i < 100 && timers.some(Boolean); i++) { timers.filter(Boolean)[0].fn(); }
state("played");
console.log(JSON.stringify(["stopped", !timers.some(Boolean)]));
"""


def test_html_player_script_steps_and_plays(tmp_path):
    import json
    import re
    import subprocess

    node = shutil.which("node") or shutil.which("nodejs")
    if node is None:
        pytest.skip("node is not installed (the player's script is checked with it)")
    res = simulate("pendulum", (0, 1))
    anim = res.animate(fps=4, figsize=(2, 1.5), dpi=40)
    page = anim.to_jshtml()
    uid = re.search(r'id="(dlp-[0-9a-f]+)"', page).group(1)
    frames = json.loads(re.search(r"var frames = (\[.*?\]);", page).group(1))
    script = re.search(r"<script>(.*?)</script>", page, re.S).group(1)
    (tmp_path / "player.js").write_text(script, encoding="utf-8")
    (tmp_path / "harness.js").write_text(_NODE_HARNESS, encoding="utf-8")
    out = subprocess.run([node, str(tmp_path / "harness.js"), uid, str(tmp_path / "player.js")],
                         capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    seen = {row[0]: row[1:] for row in map(json.loads, out.stdout.splitlines())}
    n = anim.n_frames  # 5 frames: t = 0, 0.25, ..., 1
    assert seen["start"] == [frames[0], "t = 0.00 s", "0"]
    assert seen["next2"] == [frames[2], "t = 0.50 s", "2"]
    assert seen["back"] == [frames[1], "t = 0.25 s", "1"]
    assert seen["last"] == [frames[n - 1], "t = 1.00 s", str(n - 1)]
    assert seen["first"][0] == frames[0]
    assert seen["interval"] == [1, 250]  # 1000 / fps ms
    assert seen["played"] == [frames[n - 1], "t = 1.00 s", str(n - 1)]
    assert seen["stopped"] == [True]  # played once to the end, then stopped
