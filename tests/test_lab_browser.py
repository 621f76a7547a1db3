"""The lab page in a real browser (issue 16): Playwright driving Debian's Chromium.

The server is the lab's Starlette app (``dynalab.lab.app.create_app``) under uvicorn on
127.0.0.1, on a free port, in a thread; ``DYNALAB_LAB_URL`` points the tests at a server
that is already running instead (e.g. ``dynalab serve`` on a classroom Pi).

References: the downloaded CSV and the plotted curves are compared with `dynalab.simulate`
of the same scenario run here (the numbers the page shows must be the library's); an
expression's message with `dynalab.expressions.compile_input`'s own message; the frames'
times with the uniform grid of the contract; the phone layout with the viewport width.

Skipped when Chromium (``/usr/bin/chromium``, ``DYNALAB_CHROMIUM``), Playwright or the lab's
extra (starlette, uvicorn) is missing, unless ``DYNALAB_REQUIRE_BROWSER=1`` (CI), where that
fails instead. ``DYNALAB_LAB_SCREENSHOTS=1`` also writes ``docs/images/lab-*.png``.
"""

from __future__ import annotations

import csv
import os
import re
import shutil
import socket
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from helpers import seconds

CHROMIUM = os.environ.get("DYNALAB_CHROMIUM", "/usr/bin/chromium")
LAUNCH_ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
               "--disable-background-networking", "--disable-component-update", "--disable-sync"]
IMAGES = Path(__file__).resolve().parent.parent / "docs" / "images"
EXAMPLES = Path(__file__).resolve().parent.parent / "examples" / "models"
X0 = [0.0, 0.2, 0.0, 0.0]  # Furuta: th0, th1 (the pendulum's initial angle), dth0, dth1
TF = 5.0


def _missing(why: str):
    if os.environ.get("DYNALAB_REQUIRE_BROWSER", "").strip() not in ("", "0"):
        pytest.fail(why + " but DYNALAB_REQUIRE_BROWSER=1", pytrace=False)
    pytest.skip(why)


# -- the server and the browser ------------------------------------------------------------


#: Model files the test server offers (``--models DIR``): a Lagrangian one and a first-order one.
FILE_MODELS = ("spring_pendulum", "predator_prey")


@pytest.fixture(scope="module")
def models_dir(tmp_path_factory):
    folder = tmp_path_factory.mktemp("lab_models")
    for name in FILE_MODELS:
        shutil.copy(EXAMPLES / f"{name}.toml", folder)
    return folder


@pytest.fixture(scope="module")
def base_url(models_dir):
    url = os.environ.get("DYNALAB_LAB_URL", "").strip()
    if url:
        yield url.rstrip("/") + "/"
        return
    try:
        import uvicorn

        from dynalab.lab.app import create_app
    except ImportError as exc:
        _missing(f"the lab server cannot be imported ({exc})")
    sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    sock.bind(("127.0.0.1", 0))  # a free port, chosen by the kernel
    port = sock.getsockname()[1]
    server = uvicorn.Server(uvicorn.Config(create_app(models_dir), log_level="warning"))
    thread = threading.Thread(target=server.run, kwargs={"sockets": [sock]}, daemon=True)
    thread.start()
    deadline = time.monotonic() + seconds(30)
    while not server.started:
        if not thread.is_alive() or time.monotonic() > deadline:
            pytest.fail("the lab server did not start", pytrace=False)
        time.sleep(0.05)
    yield f"http://127.0.0.1:{port}/"
    server.should_exit = True
    thread.join(seconds(30))
    sock.close()


@pytest.fixture(scope="module")
def browser():
    if not (os.path.isfile(CHROMIUM) and os.access(CHROMIUM, os.X_OK)) and not shutil.which(CHROMIUM):
        _missing(f"Chromium is not installed at {CHROMIUM}")
    try:
        from playwright.sync_api import sync_playwright
    except ImportError:
        _missing("the Python package playwright is not installed")
    with sync_playwright() as pw:
        chromium = pw.chromium.launch(executable_path=CHROMIUM, args=LAUNCH_ARGS)
        yield chromium
        chromium.close()


def _open(browser, base_url, width=1280, height=720, locale="en-US", block=None):
    context = browser.new_context(viewport={"width": width, "height": height}, locale=locale,
                                  accept_downloads=True)
    if block is not None:  # a URL pattern whose requests fail (a file the page cannot load)
        context.route(block, lambda route: route.abort())
    page = context.new_page()
    page.set_default_timeout(seconds(30) * 1000)
    page.errors = []
    page.requests = []
    page.on("pageerror", lambda exc: page.errors.append(str(exc)))
    page.on("request", lambda req: page.requests.append(req.url))
    page.goto(base_url)
    page.wait_for_selector("#x0 input")
    return page


@pytest.fixture
def page(browser, base_url):
    page = _open(browser, base_url)
    yield page
    assert page.errors == [], page.errors  # no JavaScript error on the way
    page.context.close()


def _furuta(page, x0=X0, tf=TF):
    """Choose the Furuta pendulum and type the scenario into the form."""
    page.select_option("#model", "furuta")
    page.wait_for_function("() => window.dynalabLab.state.model && "
                           "window.dynalabLab.state.model.name === 'furuta' && "
                           "document.querySelectorAll('#x0 input').length === 4")
    for box, value in zip(page.query_selector_all("#x0 input[data-state]"), x0):
        box.fill(repr(value))
    page.fill("#tf", repr(tf))


def _run(page):
    page.click("#run")
    page.wait_for_function("() => window.dynalabLab.state.result !== null && "
                           "document.querySelectorAll('.plot canvas').length > 0 && "
                           "!document.querySelector('#run').disabled")


def _simulate(u=None):
    import dynalab

    # The page's defaults: the model's own input (the paper's torque pulse), ode45, 1e-3/1e-6.
    return dynalab.simulate("furuta", [0.0, TF], X0, u, "ode45",
                            dynalab.odeset(RelTol=1e-3, AbsTol=1e-6))


# -- the tests -------------------------------------------------------------------------------


def test_furuta_run_draws_curves_with_units(page, base_url):
    _furuta(page)
    _run(page)
    plots = page.evaluate("""() => window.dynalabLab.state.plots.map(p => ({
        title: p.root.querySelector('.u-title').textContent,
        xlabel: p.axes[0].label, ylabel: p.axes[1].label,
        t: p.data[0], y: p.data[1]}))""")
    res = _simulate()
    # One plot per state, labelled with the model's units, then the input panel.
    assert [p["ylabel"] for p in plots] == ["th0 [rad]", "th1 [rad]", "dth0 [rad/s]",
                                            "dth1 [rad/s]", "tau [N m]"]
    assert plots[0]["title"] == "th0 [rad]" and all(p["xlabel"] == "t [s]" for p in plots)
    # The frames: the contract's uniform grid, values from the solver's dense output.
    t = np.array(plots[0]["t"])
    np.testing.assert_allclose(t, np.linspace(0.0, TF, 400), rtol=0, atol=1e-12)
    x = np.array([p["y"] for p in plots[:4]]).T
    assert x[0].tolist() == X0
    np.testing.assert_allclose(x, res(t), rtol=1e-9, atol=1e-12)
    # Something is drawn on every canvas: many non-background pixels.
    painted = page.evaluate("""() => [...document.querySelectorAll('.plot canvas, #mechanism')]
        .map(c => { const d = c.getContext('2d').getImageData(0, 0, c.width, c.height).data;
                    let n = 0; for (let i = 3; i < d.length; i += 4) if (d[i] > 0) n++;
                    return n; })""")
    assert len(painted) == 6 and min(painted) > 2000, painted
    stats = page.text_content("#stats")
    assert f"steps {res.stats.nsteps}" in stats and f"f-evals {res.stats.nfevals}" in stats
    # Offline: nothing but the lab server was asked for anything.
    assert all(u.startswith(base_url) or u.startswith(("data:", "blob:")) for u in page.requests)


def test_animation_plays_pauses_and_scrubs(page):
    _furuta(page)
    _run(page)
    shown = lambda: float(re.search(r"t = ([0-9.]+) s", page.text_content("#time-display"))[1])
    assert shown() == 0.0
    page.click("#play")
    page.wait_for_function("() => window.dynalabLab.state.frame > 20")
    page.click("#play")  # pause
    paused = shown()
    assert 0.2 < paused < TF
    page.wait_for_timeout(300)
    assert shown() == paused  # stays put while paused
    # The slider moves the cursor: frame k of the uniform grid, shown to the millisecond.
    page.eval_on_selector("#scrub", "s => { s.value = 300; s.dispatchEvent(new Event('input')); }")
    assert shown() == pytest.approx(round(300 * TF / 399, 3), abs=1e-12)
    assert page.evaluate("() => window.dynalabLab.state.frame") == 300


def test_convergence_verdict_is_the_check_of_simulate(page):
    import dynalab

    _furuta(page)
    page.check("#check")
    _run(page)
    res = dynalab.simulate("furuta", [0.0, TF], X0, None, "ode45",
                           dynalab.odeset(RelTol=1e-3, AbsTol=1e-6), check=True)
    verdict = page.text_content("#verdict")
    assert verdict == res.check.verdict()
    expected = "ok" if res.check.converged else "bad" if res.check.checked else "na"
    assert page.get_attribute("#verdict", "class") == "verdict " + expected


def test_spanish_switch_changes_labels(page):
    _furuta(page)
    _run(page)
    assert page.text_content("#run") == "Run"
    page.select_option("#lang", "es")
    assert page.text_content("#run") == "Simular"
    assert page.text_content("#results-title") == "Resultados"
    assert page.text_content("legend[data-i18n='setup.x0']") == "Estado inicial"
    assert page.text_content("#play") == "Reproducir"
    assert "pasos" in page.text_content("#stats")
    assert page.evaluate("document.documentElement.lang") == "es"
    page.select_option("#lang", "en")
    assert page.text_content("#results-title") == "Results"


@pytest.mark.parametrize("u", [None, [0.05]], ids=["model-input", "constant"])
def test_csv_download_equals_simulate(page, tmp_path, u):
    _furuta(page)
    if u is not None:
        page.check("input[name=umode][value=constant]")
        page.fill("#u-constant input[data-input=tau]", repr(u[0]))
    _run(page)
    with page.expect_download() as info:
        page.click("[data-export=csv]")
    path = tmp_path / "furuta.csv"
    info.value.save_as(str(path))
    with open(path, newline="") as handle:
        rows = list(csv.reader(handle))
    res = _simulate(u)
    names, data = res.columns()
    assert rows[0] == names == ["t", "th0", "th1", "dth0", "dth1", "tau"]
    got = np.array(rows[1:], dtype=float)
    assert got.shape == data.shape
    np.testing.assert_allclose(got, data, rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("fmt, magic, suffix", [("mat", b"MATLAB 5.0 MAT-file", ".mat"),
                                               ("png", b"\x89PNG\r\n\x1a\n", ".png"),
                                               ("m", b"PK\x03\x04", ".zip")])
def test_other_downloads_are_their_formats(page, tmp_path, fmt, magic, suffix):
    _furuta(page)
    _run(page)
    with page.expect_download() as info:
        page.click(f"[data-export={fmt}]")
    download = info.value
    assert download.suggested_filename.startswith("furuta") and download.suggested_filename.endswith(suffix)
    path = tmp_path / download.suggested_filename
    download.save_as(str(path))
    assert path.read_bytes().startswith(magic)


def test_lqr_controller_choice_balances_the_pendulum(page):
    _furuta(page, x0=[0.0, 0.2, 0.0, 0.0], tf=TF)
    assert page.is_visible("#control-set")
    page.select_option("#control", "lqr")
    assert page.is_hidden("#input-set") and page.is_disabled("#solver")
    with page.expect_request(lambda r: r.url.endswith("/api/simulate")) as info:
        _run(page)
    body = info.value.post_data_json
    assert body["control"]["name"] == "lqr" and body["u"] is None and body["solver"] == "ode45"
    x = np.array(page.evaluate("() => window.dynalabLab.state.result.x"))
    # Physics: from 0.2 rad the LQR brings the pendulum up (th1 = 0) and the arm to rest.
    assert abs(x[-1, 1]) < 1e-2 and abs(x[-1, 3]) < 1e-2
    assert np.max(np.abs(x[:, 1])) <= 0.2 + 0.05


def test_controller_runs_on_its_scenario_span_until_the_user_types_one(page):
    """Choosing a closed loop shows its scenario's span (`dynalab.control.scenario`) and leaves
    tspan out of the request; a span the user types is sent and kept across controllers."""
    from dynalab.control import scenario

    page.select_option("#model", "furuta")
    page.wait_for_function("() => window.dynalabLab.state.model.name === 'furuta'")
    page.select_option("#control", "lqr")
    lqr = scenario("furuta", "lqr").tspan
    assert [float(page.input_value("#t0")), float(page.input_value("#tf"))] == list(lqr)
    with page.expect_request(lambda r: r.url.endswith("/api/simulate")) as info:
        _run(page)
    assert info.value.post_data_json["tspan"] is None
    t = page.evaluate("() => window.dynalabLab.state.result.t")
    assert t[0] == lqr[0] and t[-1] == pytest.approx(lqr[1], abs=1e-12)
    page.select_option("#control", "swing-up")  # not typed yet: the new scenario's span
    assert float(page.input_value("#tf")) == scenario("furuta", "swing-up").tspan[1]
    page.fill("#tf", "2.5")
    page.select_option("#control", "lqr")  # a typed span stays
    assert page.input_value("#tf") == "2.5"
    with page.expect_request(lambda r: r.url.endswith("/api/simulate")) as info:
        _run(page)
    assert info.value.post_data_json["tspan"] == [0, 2.5]


def test_bad_expression_message_beside_the_input(page):
    from dynalab.expressions import compile_input

    _furuta(page)
    text = "0.02*sin(2*pi*t"
    with pytest.raises(ValueError) as expected:
        compile_input(text, ("tau",), ("th0", "th1", "dth0", "dth1"), label="u")
    page.check("input[name=umode][value=expression]")
    page.fill("#u-expr", text)
    page.click("#run")
    slot = page.wait_for_selector("[data-error-for=u]:not(:empty)")
    message = " ".join(str(expected.value).split())
    assert " ".join(slot.text_content().split()) == message
    assert page.is_visible("#banner") and message in " ".join(page.text_content("#banner").split())
    # A fixed expression clears it and runs.
    page.fill("#u-expr", "0.02*sin(2*pi*t)")
    _run(page)
    assert page.text_content("[data-error-for=u]") == "" and page.is_hidden("#banner")


def test_bad_number_named_before_sending(page):
    _furuta(page)
    page.fill("#x0 input[data-state=th1]", "0.2rad")
    sent = len(page.requests)
    page.click("#run")
    slot = page.wait_for_selector("[data-error-for=x0]:not(:empty)")
    assert slot.text_content() == "x0: expected a number, got '0.2rad'"
    assert len(page.requests) == sent  # refused in the page: nothing sent
    # A value only the server refuses (a negative tolerance) lands beside the solver fields.
    page.fill("#x0 input[data-state=th1]", "0.2")
    page.fill("#reltol", "-1")
    page.click("#run")
    slot = page.wait_for_selector("[data-error-for=options]:not(:empty)")
    assert "RelTol" in slot.text_content()


def test_parameter_slider_resimulates_live(page):
    _furuta(page)
    _run(page)
    before = page.evaluate("() => window.dynalabLab.state.result.x[399][1]")
    # A slow last run (as the machine may give under load) turns live runs off: a note, no request.
    sent = len(page.requests)
    page.evaluate("() => { window.dynalabLab.state.lastElapsed = 1.0; }")
    page.eval_on_selector("#params input[type=range]",
                          "s => { s.value = s.min; s.dispatchEvent(new Event('input')); }")
    page.wait_for_selector("#live-note:not([hidden])")
    assert len(page.requests) == sent
    # A fast one (under the 50 ms limit) re-simulates at once; the gate is set here, not timed,
    # so the test does not depend on how fast this machine is.
    page.evaluate("() => { window.dynalabLab.state.lastElapsed = 0.001; }")
    with page.expect_response(lambda r: r.url.endswith("/api/simulate")) as info:
        page.eval_on_selector("#params input[type=range]",
                              "s => { s.value = s.max; s.dispatchEvent(new Event('input')); }")
    body = info.value.request.post_data_json
    name = page.get_attribute("#params input[data-param]", "data-param")
    slider_max = float(page.get_attribute("#params input[type=range]", "max"))
    assert body["params"][name] == pytest.approx(slider_max, rel=1e-5)
    page.wait_for_function(f"() => window.dynalabLab.state.result.x[399][1] !== {before!r}")


@pytest.mark.parametrize("width, height, name", [(1280, 720, "desktop"), (390, 844, "phone")])
def test_layout_fits_the_screen(browser, base_url, tmp_path, width, height, name):
    page = _open(browser, base_url, width, height)
    try:
        _furuta(page, x0=[0.0, 0.6, 0.0, 0.0], tf=TF)
        _run(page)
        page.evaluate("() => window.dynalabLab.setFrame(150)")
        # No sideways scrolling: every panel fits the viewport's width.
        assert page.evaluate("document.scrollingElement.scrollWidth") <= width
        widths = page.evaluate("[...document.querySelectorAll('.plot canvas')].map("
                               "c => c.getBoundingClientRect().right)")
        assert max(widths) <= width
        if name == "phone":
            page.eval_on_selector(".results", "e => e.scrollIntoView()")
        else:
            page.eval_on_selector(".setup", "e => { e.scrollTop = 0; }")
        out = IMAGES if os.environ.get("DYNALAB_LAB_SCREENSHOTS") == "1" else tmp_path
        page.screenshot(path=str(out / f"lab-{name}.png"))
        assert page.errors == []
    finally:
        page.context.close()


def test_every_model_runs_and_draws(page):
    """Each model of GET /api/models: its form, a run with its defaults, one plot per state."""
    import dynalab

    names = page.evaluate("() => [...document.querySelectorAll('#model option')].map(o => o.value)")
    assert {"scara", "furuta", "lorenz"} <= set(names)
    for name in [n for n in names if n not in FILE_MODELS]:
        page.select_option("#model", name)
        page.wait_for_function(f"() => window.dynalabLab.state.model.name === {name!r}")
        model = dynalab.models.get_model(name)
        assert page.eval_on_selector_all("#x0 input", "e => e.length") == model.n_states
        page.evaluate("() => { window.dynalabLab.state.result = null; }")
        _run(page)
        n_plots = model.n_states + (1 if model.n_inputs else 0)
        assert page.evaluate("() => window.dynalabLab.state.plots.length") == n_plots, name
        drawn = page.evaluate("() => window.dynalabLab.state.mech !== null")
        assert drawn == callable(getattr(model, "geometry", None)), name


def test_mechanism_projection_is_the_matplotlib_view(page):
    """3-D points on the canvas: orthographic, elevation/azimuth as matplotlib's view_init.

    Hand derivation: the camera looks from (cos e cos a, cos e sin a, sin e); the screen's
    right is (-sin a, cos a, 0), its up is the camera's elevation turned into z.
    """
    project = lambda view, p: page.evaluate(
        "([view, p]) => window.dynalabMechanism.projector({dim: 3, view: view})(p)", [view, p])
    p = [0.3, -0.7, 1.1]
    assert project([0, -90], p) == pytest.approx([p[0], p[2]], abs=1e-15)   # front: x right, z up
    assert project([90, -90], p) == pytest.approx([p[0], p[1]], abs=1e-15)  # top: x right, y up
    assert project([0, 0], p) == pytest.approx([p[1], p[2]], abs=1e-15)     # from +x: y right
    for elev, azim in [(30, -60), (25, 40), (-10, 170)]:
        e, a = np.radians(elev), np.radians(azim)
        sight = [np.cos(e) * np.cos(a), np.cos(e) * np.sin(a), np.sin(e)]
        assert project([elev, azim], sight) == pytest.approx([0, 0], abs=1e-12)  # a point
        right, up = np.array([-np.sin(a), np.cos(a), 0.0]), np.cross(sight, [-np.sin(a), np.cos(a), 0.0])
        assert project([elev, azim], list(p)) == pytest.approx([right @ p, up @ p], abs=1e-12)


def _equations_shown(page, name):
    """Choose `name`; the rendered rows' TeX sources (KaTeX's MathML annotation) and state."""
    page.select_option("#model", name)
    page.wait_for_function(f"() => window.dynalabLab.state.model.name === {name!r}")
    return page.evaluate("""() => ({
        tex: [...document.querySelectorAll('#equations-math .equation annotation')]
               .map(a => a.textContent),
        katex: document.querySelectorAll('#equations-math .katex').length,
        errors: document.querySelectorAll('.katex-error').length,
        mathHidden: document.querySelector('#equations-math').hidden,
        textOpen: document.querySelector('#equations-text').open,
        text: document.querySelector('#equations').textContent,
        rendered: window.dynalabLab.state.equationsRendered,
        latex: window.dynalabLab.state.model.equations_latex })""")


@pytest.mark.parametrize("name", ["furuta", *FILE_MODELS])
def test_equations_are_rendered_math(page, base_url, name):
    """The equations the API derives from the model's sympy source, rendered by the vendored
    KaTeX (one display block per row, its TeX source the row sent); fonts from the server."""
    if name in FILE_MODELS and os.environ.get("DYNALAB_LAB_URL", "").strip():
        pytest.skip("a server given by DYNALAB_LAB_URL may not offer the example files")
    shown = _equations_shown(page, name)
    assert shown["latex"] and shown["tex"] == shown["latex"]
    assert shown["katex"] == len(shown["latex"]) and shown["errors"] == 0
    assert shown["rendered"] and not shown["mathHidden"] and not shown["textOpen"]
    assert shown["text"].strip()  # the plain text (and its notes) stays under its toggle
    page.evaluate("() => document.fonts.ready")
    families = page.evaluate("() => [...document.fonts].filter(f => f.status === 'loaded')"
                             ".map(f => f.family)")
    assert any("KaTeX_Main" in f for f in families), families
    assert all(url.startswith(base_url) or url.startswith("data:") for url in page.requests), \
        [u for u in page.requests if not u.startswith(base_url)]


def test_equations_fall_back_to_text_without_the_renderer(browser, base_url):
    """With KaTeX's script unavailable the page shows the plain text, open, and no math."""
    page = _open(browser, base_url, block="**/vendor/katex/katex.min.js")
    try:
        shown = _equations_shown(page, "furuta")
        assert shown["latex"] and shown["katex"] == 0 and shown["tex"] == []
        assert not shown["rendered"] and shown["mathHidden"] and shown["textOpen"]
        assert "ddth0" in shown["text"]
        assert page.errors == []
    finally:
        page.context.close()
