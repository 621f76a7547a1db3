"""Drawings declared with derived models (issue 14): ``[draw]`` in model files, ``draw=``.

References: the closed-form kinematics of a pendulum, a double pendulum, a spring pendulum
and a point turning at a constant rate, written here; the kinetic energy of the file's
Lagrangian against the drawn points' velocities (finite differences of the drawing); the
built-in double pendulum's hand-written geometry; pixels of a rendered frame against the
axes' transform. Bad and hostile ``[draw]`` tables are answered in one line naming the
file, the line and the key, and never run what they hold.
"""

from __future__ import annotations

import contextlib
import io
import os
import re
import time
from pathlib import Path

import numpy as np
import pytest
from helpers import seconds

pytest.importorskip("sympy")
pytest.importorskip("PIL")
import sympy as sp  # noqa: E402
from PIL import Image  # noqa: E402
from sympy.physics.mechanics import dynamicsymbols  # noqa: E402

from dynalab import odeset, simulate  # noqa: E402
from dynalab.cli import main  # noqa: E402
from dynalab.models import get_model  # noqa: E402
from dynalab.symbolic import from_equations, from_lagrangian, load_model  # noqa: E402
from dynalab.symbolic.model_file import ModelFileError  # noqa: E402

EXAMPLES = Path(__file__).resolve().parent.parent / "examples" / "models"
DOUBLE = EXAMPLES / "double_pendulum.toml"
SENTINEL = "PWNED_BY_DRAW"
RNG = np.random.default_rng(14)

PENDULUM = """\
name = "pend"
kinetic = "m*l^2*dth^2/2"
potential = "m*g*l*(1 - cos(th))"
x0 = [0.6, 0.0]
[coordinates]
th = "rad"
[parameters]
m = 1.0
l = 0.7
g = 9.81
"""
DRAW = """\
[draw]
points = { pivot = ["0", "0"], bob = ["l*sin(th)", "-l*cos(th)"] }
links = [["pivot", "bob"]]
trace = "bob"
"""
# a point turning at the rate w about the z axis, at height 0, drawn in 3-D
TURNING = """\
name = "turning"
x0 = [0.0]
[states]
phi = { unit = "rad", derivative = "w" }
[parameters]
w = 2.0
r = 0.5
h = 0.8
[draw]
points = { base = [0, 0, 0], top = [0, 0, "h"], bob = ["r*cos(phi)", "r*sin(phi)", 0] }
links = [["base", "top", "bob"]]
joints = ["top", "bob"]
trace = "bob"
view = [20, 35]
"""


def _write(tmp_path, text, name="m.toml"):
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return str(path)


def _pendulum_file(tmp_path, draw=DRAW):
    return _write(tmp_path, PENDULUM + draw, "pend.toml")


def _states(n, scale=(3.0, 3.0, 5.0, 5.0)):
    return RNG.uniform(-1.0, 1.0, (n, len(scale))) * np.asarray(scale)


# -- kinematics -------------------------------------------------------------------------


def test_pendulum_points_are_the_closed_form(tmp_path):
    model = load_model(_pendulum_file(tmp_path), l=0.7)
    x = _states(50, (3.0, 5.0))
    geo = model.geometry(x)
    th = x[:, 0]
    np.testing.assert_allclose(geo.points["bob"], 0.7 * np.c_[np.sin(th), -np.cos(th)],
                               rtol=0, atol=1e-15)
    np.testing.assert_array_equal(geo.points["pivot"], np.zeros((50, 2)))
    assert (geo.links, geo.joints, geo.trace, geo.dim) == (
        (("pivot", "bob"),), ("pivot", "bob"), "bob", 2)
    one = model.geometry(x[7])  # one state: points of shape (dim,), the same numbers
    assert one.points["bob"].shape == (2,)
    np.testing.assert_array_equal(one.points["bob"], geo.points["bob"][7])
    # a parameter override moves the bob (the drawing uses the instance's parameters)
    longer = model.with_params(l=2.0).geometry([np.pi / 2, 0.0])
    np.testing.assert_allclose(longer.points["bob"], [2.0, 0.0], atol=1e-15)


def test_double_pendulum_file_points_and_energy():
    model = load_model(DOUBLE, l1=0.8, l2=0.5, m1=1.5, m2=0.7)
    x = _states(40)
    geo = model.geometry(x)
    th1, th2 = x[:, 0], x[:, 1]
    elbow = 0.8 * np.c_[np.sin(th1), -np.cos(th1)]
    tip = elbow + 0.5 * np.c_[np.sin(th2), -np.cos(th2)]
    np.testing.assert_allclose(geo.points["elbow"], elbow, atol=1e-15)
    np.testing.assert_allclose(geo.points["tip"], tip, atol=1e-15)
    assert geo.links == (("pivot", "elbow"), ("elbow", "tip"))  # the chain, split
    # the same as the built-in model's hand-written drawing
    builtin = get_model("double_pendulum", l1=0.8, l2=0.5).geometry(x)
    for name in ("pivot", "elbow", "tip"):
        np.testing.assert_allclose(geo.points[name], builtin.points[name], atol=1e-15)
    # the drawing is the file's mechanism: T = sum m |dp/dt|^2 / 2, velocities of the drawn
    # points by central differences along dq
    h = 1e-6
    for row in x[:8]:
        q, dq = row[:2], row[2:]

        def at(qq):
            return model.geometry(np.r_[qq, 0.0, 0.0]).points

        ahead, behind = at(q + h * dq), at(q - h * dq)
        v1 = (ahead["elbow"] - behind["elbow"]) / (2 * h)
        v2 = (ahead["tip"] - behind["tip"]) / (2 * h)
        kinetic = 0.5 * 1.5 * v1 @ v1 + 0.5 * 0.7 * v2 @ v2
        T = model.energy(row) - model.potential_energy(q)
        assert T == pytest.approx(kinetic, rel=1e-7, abs=1e-9)


def test_link_lengths_stay_constant_over_a_run():
    model = load_model(DOUBLE)
    res = simulate(model, (0, 5), x0=[2.0, 2.5, 0.0, 0.0],
                   options=odeset(RelTol=1e-8, AbsTol=1e-10))
    geo = model.geometry(res.x)
    upper = np.linalg.norm(geo.points["elbow"] - geo.points["pivot"], axis=1)
    lower = np.linalg.norm(geo.points["tip"] - geo.points["elbow"], axis=1)
    assert len(res.t) > 100
    np.testing.assert_allclose(upper, 1.0, atol=1e-14)
    np.testing.assert_allclose(lower, 1.0, atol=1e-14)
    # the spring pendulum's link is the spring: its length is the state r
    spring = load_model(EXAMPLES / "spring_pendulum.toml")
    run = simulate(spring, (0, 3))
    g = spring.geometry(run.x)
    np.testing.assert_allclose(np.linalg.norm(g.points["mass"] - g.points["pivot"], axis=1),
                               run["r"], rtol=1e-14)


def test_example_pendulum_draws_its_rod():
    model = load_model(EXAMPLES / "damped_pendulum.toml", l=1.3)
    x = _states(20, (3.0, 5.0))
    bob = model.geometry(x).points["bob"]
    np.testing.assert_allclose(bob, 1.3 * np.c_[np.sin(x[:, 0]), -np.cos(x[:, 0])], atol=1e-15)


def test_three_d_drawing_follows_the_closed_form_and_its_view(tmp_path):
    model = load_model(_write(tmp_path, TURNING))
    res = simulate(model, (0, 2), options=odeset(RelTol=1e-10, AbsTol=1e-12))
    anim = res.animate(fps=10)
    geo = anim.geometry
    assert geo.dim == 3 and geo.view == (20.0, 35.0)
    assert (anim.axes.elev, anim.axes.azim) == (20.0, 35.0)
    phi = 2.0 * anim.times  # phi = w t
    np.testing.assert_allclose(geo.points["bob"],
                               np.c_[0.5 * np.cos(phi), 0.5 * np.sin(phi), 0 * phi], atol=1e-8)
    np.testing.assert_array_equal(geo.points["top"], np.tile([0.0, 0.0, 0.8], (21, 1)))
    assert geo.joints == ("top", "bob")


def test_python_api_takes_sympy_expressions_or_the_same_text():
    th = dynamicsymbols("th")
    m, l, g = sp.symbols("m l g", positive=True)
    t = dynamicsymbols._t
    L = m * l**2 * th.diff(t)**2 / 2 + m * g * l * sp.cos(th)
    params = {m: 1.0, l: 0.9, g: 9.81}
    as_sympy = from_lagrangian(L, [th], params=params, draw={
        "points": {"pivot": (0, 0), "bob": (l * sp.sin(th), -l * sp.cos(th))},
        "links": [("pivot", "bob")], "trace": "bob"})
    as_text = from_lagrangian(L, [th], params=params, draw={
        "points": {"pivot": ["0", "0"], "bob": ["l*sin(th)", "-l*cos(th)"]},
        "links": [["pivot", "bob"]], "trace": "bob"})
    x = _states(10, (3.0, 5.0))
    expected = 0.9 * np.c_[np.sin(x[:, 0]), -np.cos(x[:, 0])]
    for model in (as_sympy, as_text):
        np.testing.assert_allclose(model.geometry(x).points["bob"], expected, atol=1e-15)
    # a first-order model: the phase point of an oscillator, velocities allowed
    q, v, k = sp.symbols("q v k")
    osc = from_equations({q: v, v: -k * q}, params={k: 4.0},
                         draw={"points": {"o": [0, 0], "p": [q, "v/2"]}, "links": [["o", "p"]]})
    np.testing.assert_allclose(osc.geometry([1.0, 3.0]).points["p"], [1.0, 1.5])
    column = from_equations({q: v, v: -k * q}, params={k: 4.0},
                            draw={"points": {"p": sp.Matrix([k * q, v])}})  # a sympy column
    np.testing.assert_allclose(column.geometry([[1.0, 3.0], [2.0, 5.0]]).points["p"],
                               [[4.0, 3.0], [8.0, 5.0]])
    # no draw: no geometry, so animations draw the time plot
    assert not hasattr(from_lagrangian(L, [th], params=params), "geometry")


@pytest.mark.parametrize("draw, match", [
    ({"points": {"bob": ["tau", "0"]}}, r"^draw: points\.bob\.x: .*'tau'"),
    ({"points": {"bob": [sp.Symbol("tau"), 0]}}, r"^draw: points\.bob\.x: 'tau' cannot be drawn"),
    ({"points": {"bob": [dynamicsymbols._t, 0]}}, r"^draw: points\.bob\.x: 't' cannot be drawn"),
    ({"points": {"bob": [sp.floor(dynamicsymbols("th")), 0]}}, r"floor.* cannot be drawn"),
    ({"points": {"bob": [sp.Function("f")(dynamicsymbols("th")), 0]}}, r"is not a state"),
    ({"points": {"bob": ["0", "0"]}, "links": [["bob", "elbow"]]},
     r"^draw: links: no point 'elbow'"),
    ({"points": {"a": [0, 0], "b": [0, 0, 0]}}, r"^draw: points\.b: has 3 coordinates"),
    ({"points": {"a": [0, 0]}, "view": (30, 40)}, r'^draw: view: expected "2d"'),
    ({"points": {"a": [0, 0]}, "colour": "red"}, r"^draw: colour: unknown key"),
])
def test_python_api_bad_draw_is_one_clear_error(draw, match):
    th = dynamicsymbols("th")
    m, tau = sp.symbols("m tau")
    t = dynamicsymbols._t
    with pytest.raises(ValueError, match=match) as info:
        from_lagrangian(m * th.diff(t)**2 / 2, [th], params={m: 1.0}, inputs=[tau],
                        forces=[tau], draw=draw)
    assert "\n" not in str(info.value)


# -- animations -------------------------------------------------------------------------


def test_rendered_frame_shows_the_bob_where_the_geometry_says(tmp_path):
    model = load_model(_pendulum_file(tmp_path))
    res = simulate(model, (0, 1), x0=[0.6, 0.0])
    anim = res.animate(fps=10, trail=0)
    png = tmp_path / "frame.png"
    anim.save_frame(png, 0)
    img = np.asarray(Image.open(png).convert("RGB")).astype(int)
    height = img.shape[0]
    bob = anim.geometry.points["bob"][0]
    np.testing.assert_allclose(bob, 0.7 * np.array([np.sin(0.6), -np.cos(0.6)]), atol=1e-15)
    to_px = anim.axes.transData.transform
    (px, py), (bx, by), (mx, my) = to_px([0.0, 0.0]), to_px(bob), to_px([-bob[0], bob[1]])

    def pixel(x, y):
        return img[int(round(height - y)), int(round(x))]

    blue = np.array([0x1F, 0x77, 0xB4])  # the joint markers' colour (C0)
    assert np.abs(pixel(bx, by) - blue).max() < 40  # a marker on the bob
    assert (pixel(mx, my) > 240).all()  # the mirror image of the bob: background
    dark = img.sum(axis=2) < 200
    for f in np.linspace(0.25, 0.75, 11):  # along the rod, between the markers
        x, y = px + f * (bx - px), py + f * (by - py)
        row, col = int(round(height - y)), int(round(x))
        assert dark[row - 2:row + 3, col - 2:col + 3].any(), f


def test_file_without_draw_animates_as_a_time_plot(tmp_path):
    model = load_model(_pendulum_file(tmp_path, draw=""))
    assert not hasattr(model, "geometry")
    anim = simulate(model, (0, 1)).animate(tmp_path / "p.gif", fps=10)
    assert anim.geometry is None and anim._cursors
    with Image.open(tmp_path / "p.gif") as im:
        assert im.n_frames == 11
    rlc = load_model(EXAMPLES / "rlc_circuit.toml")
    assert simulate(rlc, (0, 0.2)).animate(fps=10).geometry is None


def test_cli_animates_the_example_mechanism(tmp_path, capsys):
    assert main(["animate", str(DOUBLE), "--t", "0,1", "--out", str(tmp_path)]) == 0
    assert "double_pendulum_file.gif" in capsys.readouterr().out
    with Image.open(tmp_path / "double_pendulum_file.gif") as im:
        assert im.n_frames == 31
        im.seek(0)
        frame = np.asarray(im.convert("RGB")).astype(int)
    # the mechanism (dark rods), not the time plot's curves: some dark pixels, few
    dark = (frame.sum(axis=2) < 200).mean()
    assert 0.001 < dark < 0.2


def test_drawing_is_compiled_once_and_vectorised():
    model = load_model(DOUBLE)
    assert type(load_model(DOUBLE, l1=2.0))._drawing is type(model)._drawing
    source = type(model)._drawing.source
    assert "def _points(th1, th2, dth1, dth2):" in source and "import" not in source
    x = _states(100_000)
    start = time.perf_counter()
    geo = model.geometry(x)
    assert time.perf_counter() - start < seconds(2.0)
    assert geo.points["tip"].shape == (100_000, 2)


# -- bad tables -------------------------------------------------------------------------

BAD = [
    ('points = { bob = ["l*sin(th)", "-l*cos(th)"], c = ["0", "0", "1"] }',
     r"line 12: draw\.points\.c: has 3 coordinates, the first point 'bob' has 2"),
    ('points = { bob = ["l*sin(th)"] }', r"line 12: draw\.points\.bob: expected 2 coordinates"),
    ('points = { bob = ["l*sin(phi)", "0"] }',
     r"line 12: draw\.points\.bob\.x: unknown name 'phi' \(coordinates: th; velocities: dth; "
     r"parameters: m, l, g\)"),
    ('points = { bob = ["t", "0"] }', r"draw\.points\.bob\.x: unknown name 't'"),
    ('points = { bob = ["0", "0"] }\nlinks = [["pivot", "bob"]]',
     r"line 13: draw\.links: no point 'pivot' \(points: bob\)"),
    ('points = { bob = ["0", "0"] }\nlinks = ["bob"]', r"draw\.links: each link is a list of two"),
    ('points = { bob = ["0", "0"] }\ntrace = "tip"', r"line 13: draw\.trace: no point 'tip'"),
    ('points = { bob = ["0", "0"] }\njoints = "bob"', r"draw\.joints: expected a list"),
    ('points = { bob = ["0", "0"] }\nview = [30, 40]', r'line 13: draw\.view: expected "2d"'),
    ('points = { bob = ["0", "0", "0"] }\nview = "2d"',
     r"draw\.view: expected \[elevation, azimuth\] in degrees"),
    ('points = { bob = ["0", "0", "0"] }\nview = [30, nan]', r"draw\.view: expected \[elevation"),
    ('points = { bob = ["0", "0"] }\ncolour = "red"', r"line 13: draw\.colour: unknown key"),
    ('links = [["a", "b"]]', r"draw\.points: give the points to draw"),
    ('points = ["0", "0"]', r"draw\.points: expected a table of named points"),
    ('points = { "a b" = ["0", "0"] }', r"draw\.points: point names are letters"),
    ('points = { bob = [true, "0"] }', r"draw\.points\.bob\.x: expected an expression"),
]


@pytest.mark.parametrize("table, match", BAD)
def test_bad_draw_table_is_one_line_naming_file_line_and_key(tmp_path, table, match):
    path = _pendulum_file(tmp_path, "[draw]\n" + table + "\n")
    with pytest.raises(ModelFileError) as info:
        load_model(path)
    message = str(info.value)
    assert "\n" not in message and message.startswith(path)
    assert re.search(match, message), message


def test_draw_subtables_and_cli_errors(tmp_path, capsys):
    # [draw.points] as its own table: the line of the point is named
    path = _pendulum_file(tmp_path, '[draw]\ntrace = "bob"\n[draw.points]\npivot = ["0", "0"]\n'
                                    'bob = ["l*sin(th)", "nope"]\n')
    with pytest.raises(ModelFileError, match=r"line 15: draw\.points\.bob\.y: unknown name 'nope'"):
        load_model(path)
    assert main(["show", path]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and err.startswith("dynalab: error:") and "draw.points.bob.y" in err
    # the inputs are no part of a drawing (a drawing is a function of the state)
    forced = PENDULUM.replace("[parameters]", '[inputs]\ntau = "N m"\n[forces]\nth = "tau"\n'
                              "[parameters]") + '[draw]\npoints = { bob = ["tau", "0"] }\n'
    with pytest.raises(ModelFileError, match=r"draw\.points\.bob\.x: unknown name 'tau'"):
        load_model(_write(tmp_path, forced))
    # a first-order file names its states
    with pytest.raises(ModelFileError,
                       match=r"unknown name 'q' \(states: phi; parameters: w, r, h\)"):
        load_model(_write(tmp_path, TURNING.replace('"r*cos(phi)"', '"q"')))
    # [draw] must be a table
    with pytest.raises(ModelFileError, match=r"draw: expected a table \[draw\]"):
        load_model(_write(tmp_path, 'draw = "pendulum"\n' + PENDULUM))


HOSTILE = [
    f"__import__('os').system('touch {SENTINEL}')", f"open('{SENTINEL}', 'w')",
    "10^10^10", "(th+1)^3000", "(" * 300 + "th" + ")" * 300, "1e999", "th # c",
    "lambda: 0", "th.real", "[th]", "th[0]", "'x'", "\u2028th", "1/0", "x" * 6000,
    "().__class__.__bases__[0].__subclasses__()", "sin(th, th)", "exec('1')",
]


@pytest.mark.parametrize("text", HOSTILE)
def test_hostile_draw_expressions_are_refused(tmp_path, text, monkeypatch):
    monkeypatch.chdir(tmp_path)
    escaped = text.replace("\\", "\\\\").replace('"', '\\"').replace("\u2028", "\\u2028")
    path = _pendulum_file(tmp_path, f'[draw]\npoints = {{ bob = ["{escaped}", "0"] }}\n')
    start = time.perf_counter()
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main(["show", path])
    assert time.perf_counter() - start < seconds(10.0)
    assert code == 2, err.getvalue()
    lines = err.getvalue().strip().splitlines()
    assert len(lines) == 1 and "draw.points.bob.x" in lines[0], lines
    assert "Traceback" not in err.getvalue()
    assert not os.path.exists(tmp_path / SENTINEL)


def test_reserved_parameter_name_geometry(tmp_path):
    text = PENDULUM.replace("g = 9.81", "g = 9.81\ngeometry = 1.0")
    with pytest.raises(ModelFileError, match="'geometry' is reserved"):
        load_model(_write(tmp_path, text))


def test_any_draw_table_is_answered_in_one_line(tmp_path_factory):
    """[draw] tables put together from good and bad pieces: a drawing or one line."""
    pytest.importorskip("hypothesis")
    from hypothesis import HealthCheck, given, settings
    from hypothesis import strategies as st

    expr = st.sampled_from(['"l*sin(th)"', '"-l*cos(th)"', '"0"', "0", "1.5", '"dth/10"',
                            '"sqrt(th^2 + 1)"', '"log(th)"', '"tau"', '"t"', "true", '"th^999"',
                            f"\"__import__('os').system('touch {SENTINEL}')\"", "[]", '""'])
    name = st.sampled_from(["pivot", "bob", "tip", "a b", "1x", "elbow"])
    point = st.tuples(name, st.lists(expr, min_size=1, max_size=4))
    view = st.sampled_from(['"2d"', '"3d"', "[30, -60]", "[1, 2, 3]", '["a", "b"]', "30"])
    good = st.tuples(st.sampled_from(["pivot", "bob", "tip"]),
                     st.lists(st.sampled_from(['"l*sin(th)"', '"0"', "1.5"]), min_size=2,
                              max_size=2))
    drawn = []

    @settings(max_examples=40, deadline=None, derandomize=True, database=None,
              suppress_health_check=[HealthCheck.too_slow])
    @given(points=st.one_of(st.lists(point, max_size=4), st.lists(good, min_size=1,
                                                                    max_size=3)), links=st.lists(st.lists(name, max_size=3),
                                                             max_size=3),
           trace=st.one_of(st.none(), name), view=st.one_of(st.none(), view))
    def check(points, links, trace, view):
        body = ["[draw]", "points = { " + ", ".join(
            f'"{n}" = [{", ".join(c)}]' for n, c in dict(points).items()) + " }"]
        body.append("links = [" + ", ".join("[" + ", ".join(f'"{n}"' for n in chain) + "]"
                                            for chain in links) + "]")
        if trace is not None:
            body.append(f'trace = "{trace}"')
        if view is not None:
            body.append(f"view = {view}")
        folder = tmp_path_factory.mktemp("draw")
        path = folder / "m.toml"
        path.write_text(PENDULUM + "\n".join(body) + "\n", encoding="utf-8")
        cwd = os.getcwd()
        os.chdir(folder)
        try:
            model = load_model(path)
        except ModelFileError as exc:
            assert "\n" not in str(exc) and str(exc).startswith(str(path))
            assert "draw" in str(exc)
        else:
            geo = model.geometry(_states(3, (3.0, 5.0)))
            drawn.append(geo.dim)
            assert all(v.shape == (3, geo.dim) for v in geo.points.values())
        finally:
            os.chdir(cwd)
        assert not (folder / SENTINEL).exists()

    check()
    assert drawn  # some tables were good: both branches were taken
