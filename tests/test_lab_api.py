"""The browser lab's JSON API (issue 16): every endpoint, every error class, the budget.

References: the curves against `dynalab.simulate`'s dense output of the same
scenario (itself checked against Octave in test_parity_*), the mass-spring-damper's
closed-form step response, the pendulum's bob at ``l (sin th, -cos th)``, the input
expression written out by hand, scipy.io.loadmat, GNU Octave running the exported
.m files, the LQR scenario of the CLI (`dynalab.control.scenario`). The pool is
checked with a real uvicorn on 127.0.0.1 (a runaway cut at its wall-time budget
while the other requests are answered).
"""

from __future__ import annotations

import asyncio
import csv
import io
import json
import math
import shutil
import socket
import subprocess
import threading
import time
import warnings
import zipfile
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("starlette")
pytest.importorskip("httpx")

with warnings.catch_warnings():  # starlette 1.x: "use httpx2" (httpx is what Debian has)
    warnings.simplefilter("ignore")
    from starlette.testclient import TestClient  # noqa: E402

from helpers import seconds  # noqa: E402
from dynalab import odeset, simulate  # noqa: E402
from dynalab.control import scenario, settle_time  # noqa: E402
from dynalab.expressions import compile_input  # noqa: E402
from dynalab.lab import Budget, create_app  # noqa: E402
from dynalab.lab.budget import BudgetExceeded, ServerBusy, WorkerPool  # noqa: E402
from dynalab.models import get_model  # noqa: E402
from dynalab.models.registry import MODELS  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
#: The shared client's budget: small step/row caps so that the budget cuts are quick.
BUDGET = Budget(wall_s=60.0, max_steps=20_000, max_rows=50_000, workers=2, queue=16)


@pytest.fixture(scope="module")
def models_dir(tmp_path_factory):
    folder = tmp_path_factory.mktemp("lab_models")
    shutil.copy(ROOT / "examples" / "models" / "damped_pendulum.toml", folder)
    (folder / "broken.toml").write_text("this is not toml = = =\n")
    return folder


@pytest.fixture(scope="module")
def client(models_dir):
    pytest.importorskip("sympy")
    with TestClient(create_app(models_dir, BUDGET)) as c:
        yield c


def _post(client, path, body):
    return client.post(path, content=json.dumps(body).encode(), headers={
        "content-type": "application/json"})


def _frames(res, points):
    t = np.linspace(res.t[0], res.t[-1], points)
    t[-1] = res.t[-1]
    return t, res(t)


def _options(**kw):
    return odeset(MaxSteps=BUDGET.max_steps, MaxRows=BUDGET.max_rows, **kw)


# -- GET ------------------------------------------------------------------------------


def test_models_lists_builtin_and_file_models(client):
    r = client.get("/api/models")
    assert r.status_code == 200
    rows = {m["name"]: m for m in r.json()["models"]}
    for name, cls in MODELS.items():
        assert rows[name]["kind"] == "builtin"
        assert rows[name]["n_states"] == get_model(name).n_states
    assert rows["furuta"]["controls"] == ["lqr", "swing-up"]
    assert rows["scara"]["has_geometry"] is True
    assert rows["damped_pendulum"]["kind"] == "file"
    assert rows["damped_pendulum"]["n_states"] == 2
    assert "broken" not in rows  # a file that does not load is left out, with its reason
    assert any(f == "broken.toml" for f, _ in client.app.state.catalog.skipped)


def test_model_description_has_units_parameters_and_controls(client):
    r = client.get("/api/models/furuta")
    assert r.status_code == 200
    info = r.json()
    model = get_model("furuta")
    assert [s["name"] for s in info["states"]] == list(model.state_names)
    assert [s["unit"] for s in info["states"]] == list(model.state_units)
    assert [i["unit"] for i in info["inputs"]] == list(model.input_units)
    assert {p["name"]: p["value"] for p in info["parameters"]} == model.params
    assert [c["name"] for c in info["controls"]] == ["lqr", "swing-up"]
    assert next(c for c in info["controls"] if c["name"] == "swing-up")["umax"] == 0.5
    # each closed loop's own span, as `dynalab run --control` uses it without --t
    assert {c["name"]: c["tspan"] for c in info["controls"]} == {
        name: list(scenario("furuta", name).tspan) for name in ("lqr", "swing-up")}
    assert info["defaults"] == {"tspan": [0, 10], "solver": "ode45", "RelTol": 1e-3,
                                "AbsTol": 1e-6}
    assert info["equations"].strip()


def test_model_description_has_the_equations_as_latex(client):
    """Derived from the model's sympy source: the textbook pendulum equation, written by hand;
    a model file's equations of motion with dots; a first-order file with one line per state."""
    pendulum = client.get("/api/models/pendulum").json()
    assert pendulum["equations_latex"] == [
        r"l^{2} m \ddot{\theta} + b \dot{\theta} + g l m \sin{\left(\theta \right)} = \tau"]
    furuta = client.get("/api/models/furuta").json()["equations_latex"]
    assert len(furuta) == 2 and all(r"\ddot{\theta}_{0}" in row for row in furuta)
    damped = client.get("/api/models/damped_pendulum").json()["equations_latex"]
    assert len(damped) == 1 and r"\ddot{\theta}" in damped[0] and r"\dot{\theta}" in damped[0]
    lorenz = client.get("/api/models/lorenz").json()["equations_latex"]
    assert [row.split(" = ")[0] for row in lorenz] == [r"\dot{x}", r"\dot{y}", r"\dot{z}"]


def test_equations_are_prepared_once_for_many_pages(models_dir):
    """The start-up thread's preparation gives what each page's request gives, and eight
    pages asking at once get one derivation's result."""
    from dynalab.lab.api import Catalog, describe

    catalog = Catalog.build(models_dir)
    catalog.prepare_equations()  # (what the server's start-up thread runs)
    fresh = Catalog.build(models_dir)
    with ThreadPoolExecutor(8) as pool:
        rows = list(pool.map(lambda _: fresh.equations_latex("furuta"), range(8)))
    assert all(row is rows[0] for row in rows)  # made once, shared
    for name in ("pendulum", "furuta", "damped_pendulum"):
        assert describe(catalog, name)["equations_latex"] == describe(fresh, name)["equations_latex"]


def test_unknown_model_and_path_are_404(client):
    r = client.get("/api/models/nope")
    assert r.status_code == 404
    assert r.json() == {"error": "unknown model 'nope'", "field": "name"}
    assert client.get("/api/nothing").status_code == 404
    assert client.get("/api/models/..%2F..%2Fetc%2Fpasswd").status_code == 404
    assert client.get("/static/../pyproject.toml").status_code == 404
    assert client.get("/api/simulate").status_code == 405
    assert client.get("/").status_code == 200


# -- POST /api/simulate -----------------------------------------------------------------


def test_simulate_curves_equal_simulate_dense_output(client):
    body = {"model": "furuta", "params": {"m1": 0.3}, "x0": [0, 0.2, 0, 0], "tspan": [0, 5],
            "points": 101, "options": {"RelTol": 1e-6, "AbsTol": 1e-9, "MaxStep": None}}
    r = _post(client, "/api/simulate", body)
    assert r.status_code == 200, r.text
    out = r.json()
    res = simulate(get_model("furuta", m1=0.3), (0, 5), x0=[0, 0.2, 0, 0],
                   options=_options(RelTol=1e-6, AbsTol=1e-9))
    t, x = _frames(res, 101)
    np.testing.assert_allclose(out["t"], t, rtol=0, atol=1e-12)
    np.testing.assert_allclose(out["x"], x, rtol=0, atol=1e-12)
    assert out["stats"]["nsteps"] == res.stats.nsteps
    assert out["stats"]["nfevals"] == res.stats.nfevals
    assert out["state_units"] == ["rad", "rad", "rad/s", "rad/s"]
    assert out["success"] is True and out["check"] is None and out["switches"] == []


def test_simulate_step_response_matches_closed_form(client):
    # m = 1 kg, c = 1 N s/m, k = 20 N/m, F = 1 N from rest (the model's defaults)
    body = {"model": "mass_spring_damper", "tspan": [0, 2], "points": 41,
            "options": {"RelTol": 1e-9, "AbsTol": 1e-12}}
    out = _post(client, "/api/simulate", body).json()
    t = np.asarray(out["t"])
    wd, a = math.sqrt(20 - 0.25), 0.5
    exact = (1 - np.exp(-a * t) * (np.cos(wd * t) + a / wd * np.sin(wd * t))) / 20
    np.testing.assert_allclose(np.asarray(out["x"])[:, 0], exact, rtol=0, atol=1e-9)
    np.testing.assert_allclose(out["u"], np.ones((41, 1)), rtol=0, atol=0)


def test_simulate_expression_input_and_geometry(client):
    text = "0.5*sin(2*pi*t) - 0.1*dth"
    body = {"model": "pendulum", "x0": [1.0, 0.0], "u": text, "tspan": [0, 3], "points": 31}
    out = _post(client, "/api/simulate", body).json()
    model = get_model("pendulum")
    law = compile_input(text, model.input_names, model.state_names)
    res = simulate(model, (0, 3), x0=[1.0, 0.0], u=lambda t, x: law(t, x), options=_options())
    t, x = _frames(res, 31)
    np.testing.assert_allclose(out["x"], x, rtol=0, atol=1e-12)
    # the input written out by hand at the frames
    u = 0.5 * np.sin(2 * np.pi * t) - 0.1 * x[:, 1]
    np.testing.assert_allclose(np.asarray(out["u"])[:, 0], u, rtol=0, atol=1e-14)
    geo = out["geometry"]
    l = model.params["l"]
    bob = np.column_stack([l * np.sin(x[:, 0]), -l * np.cos(x[:, 0])])
    assert geo["dim"] == 2 and geo["trace"] == "bob"
    np.testing.assert_allclose(geo["points"]["bob"], bob, rtol=0, atol=1e-12)


def test_simulate_check_gives_the_verdict(client):
    out = _post(client, "/api/simulate", {"model": "pendulum", "x0": [1, 0], "u": [0],
                                          "tspan": [0, 5], "check": True}).json()
    res = simulate("pendulum", (0, 5), x0=[1, 0], u=[0], check=True, options=_options())
    assert out["check"]["text"] == res.check.verdict()
    assert out["check"]["verdict"] == ("converged" if res.check.converged else "not converged")


def test_simulate_file_model(client):
    out = _post(client, "/api/simulate", {"model": "damped_pendulum", "x0": [0.5, 0],
                                          "tspan": [0, 2], "points": 11}).json()
    model = get_model(str(ROOT / "examples" / "models" / "damped_pendulum.toml"))
    res = simulate(model, (0, 2), x0=[0.5, 0], options=_options())
    np.testing.assert_allclose(out["x"], _frames(res, 11)[1], rtol=0, atol=1e-12)


def test_lqr_control_settles_like_the_cli(client):
    r = _post(client, "/api/simulate", {"model": "furuta", "control": {"name": "lqr"},
                                        "points": 501})
    assert r.status_code == 200, r.text
    out = r.json()
    scn = scenario("furuta", "lqr")
    res = scn.run(_options())
    t, x = _frames(res, 501)
    np.testing.assert_allclose(out["x"], x, rtol=0, atol=1e-12)
    assert out["t"][-1] == 5.0
    ts = settle_time(res, "th1", scn.settle[1], scn.target)
    assert ts is not None and ts < 5.0
    # the frames settle too: th1 inside the band from the first frame after ts
    th1 = np.asarray(out["x"])[:, 1]
    assert np.all(np.abs(th1[np.asarray(out["t"]) >= ts + 0.02]) <= scn.settle[1])
    np.testing.assert_allclose(out["reference"], np.zeros((501, 4)), atol=0)


def test_swing_up_reports_the_hand_over(client):
    out = _post(client, "/api/simulate", {"model": "furuta",
                                          "control": {"name": "swing-up"}}).json()
    res = scenario("furuta", "swing-up").run(_options())
    assert [s[1:] for s in out["switches"]] == [["swing-up", "lqr"]]
    assert out["switches"][0][0] == pytest.approx(res.switches[0][0], abs=1e-12)
    assert max(abs(v[0]) for v in out["u"]) <= 0.5 + 1e-12


# -- errors -------------------------------------------------------------------------------


BAD_VALUES = [
    ({"x0": [0, 0.2, 0]}, "x0", "x0: needs 4 values (th0, th1, dth0, dth1), got 3"),
    ({"x0": [0, "a", 0, 0]}, "x0", "x0: expected a finite number"),
    ({"u": [1, 2]}, "u", "u: needs 1 value (tau), got 2"),
    ({"u": "__import__('os')"}, "u", "not allowed"),
    ({"u": {"a": 1}}, "u", "u: expected"),
    ({"tspan": [5, 0]}, "tspan", "tspan: expected [t0, tf] with tf > t0"),
    ({"solver": "rk99"}, "solver", "solver: expected one of ode45, ode23"),
    ({"options": {"Foo": 1}}, "options", "options: 'Foo' cannot be set here"),
    ({"options": {"MaxSteps": 1e12}}, "options", "the server's budget sets it"),
    ({"options": {"RelTol": -1}}, "options", "RelTol"),
    ({"params": {"zz": 1}}, "params", "furuta has no parameter 'zz'"),
    ({"params": {"m1": -1}}, "params", "m1"),
    ({"params": {"m1": "heavy"}}, "params", "expected a finite number"),
    ({"points": 1}, "points", "points: expected an integer from 2 to 5000"),
    ({"points": 10**6}, "points", "points"),
    ({"check": "yes"}, "check", "check: expected true or false"),
    ({"control": {"name": "fly"}}, "control", "unknown control 'fly' for furuta"),
    ({"control": {"name": "lqr"}, "u": [0]}, "u", "u cannot be used with control"),
    ({"control": {"name": "lqr", "umax": -1}}, "control", "> 0"),
    ({"control": {"name": "lqr", "track": "pick-place"}}, "control", "track"),
    ({"colour": "red"}, "colour", "unknown key 'colour'"),
    ({"model": "nope"}, "model", "unknown model 'nope'"),
]


@pytest.mark.parametrize("change, field, text", BAD_VALUES)
def test_bad_values_are_422_naming_the_field(client, change, field, text):
    r = _post(client, "/api/simulate", {"model": "furuta", **change})
    assert r.status_code == 422, r.text
    body = r.json()
    assert body["field"] == field
    assert text in body["error"] and "\n" not in body["error"]


def test_control_without_scenario_is_refused(client):
    r = _post(client, "/api/simulate", {"model": "pendulum", "control": {"name": "lqr"}})
    assert r.status_code == 422 and r.json()["field"] == "control"
    assert "no ready scenario for 'pendulum'" in r.json()["error"]


@pytest.mark.parametrize("raw", [b"{bad", b"[1, 2]", b'{"model": NaN}', b"\xff\xfe",
                                 b'{"x0": ' + b"[" * 60000])
def test_malformed_json_is_400(client, raw):
    r = client.post("/api/simulate", content=raw, headers={"content-type": "application/json"})
    assert r.status_code == 400
    assert r.json()["field"] is None and r.json()["error"]


def test_body_over_64_kib_is_413(client):
    r = _post(client, "/api/simulate", {"model": "furuta", "u": " " * (65 * 1024) + "0"})
    assert r.status_code == 413
    assert "64 KiB" in r.json()["error"]


def test_unknown_export_format_is_404(client):
    r = _post(client, "/api/export/exe", {"model": "furuta"})
    assert r.status_code == 404 and r.json()["field"] == "fmt"


def test_step_budget_refuses_a_runaway_max_step(client):
    r = _post(client, "/api/simulate", {"model": "scara", "options": {"MaxStep": 1e-9}})
    assert r.status_code == 422
    body = r.json()
    assert body["budget"] == "steps" and body["field"] is None
    assert f"MaxSteps = {BUDGET.max_steps}" in body["error"]


def test_row_budget_stops_a_run(client):
    r = _post(client, "/api/simulate", {"model": "scara", "u": [3, 2, 0, 30],
                                        "tspan": [0, 100], "options": {"Refine": 1000}})
    assert r.status_code == 422
    assert r.json()["budget"] == "rows"
    assert f"MaxRows = {BUDGET.max_rows}" in r.json()["error"]


# -- exports ------------------------------------------------------------------------------


SCARA = {"model": "scara", "u": [3, 2, 0, 30], "tspan": [0, 10]}


def test_csv_download_equals_simulate(client):
    r = _post(client, "/api/export/csv", SCARA)
    assert r.status_code == 200
    assert r.headers["content-disposition"] == 'attachment; filename="scara.csv"'
    rows = list(csv.reader(io.StringIO(r.text)))
    res = simulate("scara", (0, 10), u=[3, 2, 0, 30], options=_options())
    names, data = res.columns()
    assert rows[0] == names
    np.testing.assert_array_equal(np.array(rows[1:], dtype=float), data)


def test_mat_download_reads_in_scipy(client):
    from scipy.io import loadmat

    r = _post(client, "/api/export/mat", SCARA)
    assert r.status_code == 200
    mat = loadmat(io.BytesIO(r.content))
    res = simulate("scara", (0, 10), u=[3, 2, 0, 30], options=_options())
    np.testing.assert_array_equal(mat["t"].ravel(), res.t)
    np.testing.assert_array_equal(mat["x"], res.x)
    np.testing.assert_array_equal(mat["u"], res.u)


def test_png_download_is_an_image(client):
    from matplotlib.image import imread

    r = _post(client, "/api/export/png", {"model": "furuta", "control": {"name": "lqr"}})
    assert r.status_code == 200 and r.headers["content-type"] == "image/png"
    img = imread(io.BytesIO(r.content), format="png")
    assert img.shape[0] > 100 and img.shape[1] > 100


def test_csv_download_of_a_control_run_has_the_scenario_columns(client):
    r = _post(client, "/api/export/csv", {"model": "furuta", "control": {"name": "lqr"}})
    assert r.headers["content-disposition"] == 'attachment; filename="furuta_lqr.csv"'
    rows = list(csv.reader(io.StringIO(r.text)))
    scn = scenario("furuta", "lqr")
    names, data = scn.columns(scn.run(_options()))
    assert rows[0] == names
    np.testing.assert_array_equal(np.array(rows[1:], dtype=float), data)


def test_m_zip_of_a_control_run_has_the_closed_loop_files(client):
    r = _post(client, "/api/export/m", {"model": "furuta", "control": {"name": "lqr"}})
    assert r.status_code == 200
    assert r.headers["content-disposition"] == 'attachment; filename="furuta_lqr_octave.zip"'
    with zipfile.ZipFile(io.BytesIO(r.content)) as archive:
        assert sorted(archive.namelist()) == ["furuta_lqr_ctrl.m", "furuta_lqr_rhs.m",
                                              "furuta_lqr_run.m"]


@pytest.mark.requires_octave
def test_m_zip_runs_in_octave_and_matches(client, tmp_path, requires_octave):
    from dynalab.compare import compare_result, read_results

    r = _post(client, "/api/export/m", SCARA)
    assert r.status_code == 200
    with zipfile.ZipFile(io.BytesIO(r.content)) as archive:
        assert sorted(archive.namelist()) == ["scara_rhs.m", "scara_run.m"]
        archive.extractall(tmp_path)
    proc = subprocess.run([requires_octave.OCTAVE, "--no-gui", "--norc", "--quiet", "--eval",
                           "dynalab_no_plot = true; scara_run;"], cwd=tmp_path,
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    model = get_model("scara")
    t, x = read_results(tmp_path / "scara_octave.csv", model)
    res = simulate(model, (0, 10), u=[3, 2, 0, 30])
    assert len(t) == res.stats.nsteps + 1
    assert compare_result(res, t, x, "octave").max_rel_diff < 1e-10


# -- the pool -------------------------------------------------------------------------------


def test_pool_kills_a_run_at_its_wall_time_and_goes_on():
    pool = WorkerPool(Budget(wall_s=0.5, workers=1, queue=0))
    try:
        assert asyncio.run(pool.run(math.sqrt, 4.0)) == 2.0  # worker started and ready
        start = time.perf_counter()
        with pytest.raises(BudgetExceeded, match="wall-time budget of 0.5 s") as info:
            asyncio.run(pool.run(time.sleep, 30.0))
        assert info.value.kind == "time"
        assert 0.5 <= time.perf_counter() - start < seconds(10)
        assert asyncio.run(pool.run(math.sqrt, 9.0)) == 3.0  # a new worker
    finally:
        pool.close()


def test_pool_full_and_queue_full_is_busy():
    pool = WorkerPool(Budget(wall_s=20, workers=1, queue=0))

    async def two():
        first = asyncio.ensure_future(pool.run(time.sleep, 1.0))
        await asyncio.sleep(0.05)
        with pytest.raises(ServerBusy, match="busy"):
            await pool.run(math.sqrt, 1.0)
        await first

    try:
        asyncio.run(two())
    finally:
        pool.close()


def test_full_pool_is_503_over_http():
    """One worker, no queue: while a run holds the worker, the next request is answered 503
    at once with a one-line JSON error; the held run then ends at its wall time (422), and the
    pool serves again."""
    wall = seconds(3.0)
    app = create_app(budget=Budget(wall_s=wall, max_steps=10**9, max_rows=10**10, workers=1,
                                   queue=0))
    ordinary = {"model": "pendulum", "tspan": [0, 1], "points": 5}
    runaway = {"model": "scara", "tspan": [0, 1], "options": {"MaxStep": 1e-9}}
    with TestClient(app) as client, ThreadPoolExecutor(1) as ex:
        assert client.post("/api/simulate", json=ordinary).status_code == 200  # worker ready
        held = ex.submit(client.post, "/api/simulate", json=runaway)
        time.sleep(min(0.5, wall / 4))  # the runaway has the worker
        start = time.monotonic()
        busy = client.post("/api/simulate", json=ordinary)
        assert time.monotonic() - start < wall / 2  # refused, not queued
        assert busy.status_code == 503
        assert busy.headers["content-type"].startswith("application/json")
        body = busy.json()
        assert body["field"] is None and "busy" in body["error"] and "\n" not in body["error"]
        cut = held.result(timeout=seconds(60))
        assert cut.status_code == 422 and cut.json()["budget"] == "time"
        assert client.post("/api/simulate", json=ordinary).status_code == 200


def test_lab_modules_import_no_private_name():
    """The guide's rule for the lab's modules: nothing named ``_x`` comes from another module."""
    import ast

    found = []
    for path in sorted((ROOT / "src" / "dynalab" / "lab").glob("*.py")):
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.ImportFrom) and node.module != "__future__":
                # gettext's _ and N_ from dynalab.i18n are public by convention
                gettext_names = (node.module or "").endswith("i18n") and ("_", "N_")
                found += [f"{path.name}: {a.name}" for a in node.names
                          if a.name.startswith("_") and not a.name.startswith("__")
                          and a.name not in (gettext_names or ())]
    assert found == []


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_runaway_is_cut_while_others_are_answered_on_loopback():
    """A real uvicorn on 127.0.0.1: one runaway (MaxStep 1e-9) and 10 ordinary requests."""
    httpx = pytest.importorskip("httpx")
    uvicorn = pytest.importorskip("uvicorn")
    wall = seconds(4.0)  # the 10 ordinary runs fit in it (emulated machines: scaled)
    # step/row caps high enough that only the wall time can stop the runaway
    app = create_app(budget=Budget(wall_s=wall, max_steps=10**9, max_rows=10**10, workers=2))
    port = _free_port()
    server = uvicorn.Server(uvicorn.Config(app, host="127.0.0.1", port=port,
                                           log_level="warning", lifespan="on"))
    thread = threading.Thread(target=server.run, daemon=True)
    thread.start()
    url = f"http://127.0.0.1:{port}"
    try:
        deadline = time.monotonic() + seconds(30)
        while time.monotonic() < deadline:
            try:
                httpx.get(url + "/api/models", timeout=2.0)
                break
            except httpx.HTTPError:
                time.sleep(0.05)
        ordinary = {"model": "furuta", "x0": [0, 0.2, 0, 0], "tspan": [0, 2], "points": 50}
        # both workers ready before the clock starts
        for _ in range(2):
            assert httpx.post(url + "/api/simulate", json=ordinary, timeout=60).status_code == 200
        runaway = {"model": "scara", "tspan": [0, 1], "options": {"MaxStep": 1e-9}}

        def post(body):
            r = httpx.post(url + "/api/simulate", json=body, timeout=seconds(60))
            return r, time.monotonic()

        with ThreadPoolExecutor(11) as ex:
            start = time.monotonic()
            cut = ex.submit(post, runaway)
            time.sleep(0.2)  # the runaway holds its worker first
            others = [ex.submit(post, ordinary) for _ in range(10)]
            answers = [f.result() for f in others]
            r, cut_at = cut.result()
        assert r.status_code == 422, r.text
        assert r.json()["budget"] == "time"
        assert f"wall-time budget of {wall:g} s" in r.json()["error"]
        assert wall <= cut_at - start < wall + seconds(10)
        assert [a.status_code for a, _ in answers] == [200] * 10
        assert all(done < cut_at for _, done in answers)  # answered meanwhile
        # the killed worker is replaced
        assert httpx.post(url + "/api/simulate", json=ordinary, timeout=60).status_code == 200
    finally:
        server.should_exit = True
        thread.join(seconds(30))


# -- dynalab serve -----------------------------------------------------------------------


def _serve(*args):
    import os
    import sys

    env = dict(os.environ, PYTHONPATH=str(ROOT / "src"))
    return subprocess.Popen([sys.executable, "-m", "dynalab", "serve", *args],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)


def test_serve_starts_and_answers():
    httpx = pytest.importorskip("httpx")
    port = _free_port()
    start = time.monotonic()
    proc = _serve("--port", str(port))
    try:
        line = proc.stdout.readline()
        printed = time.monotonic() - start
        assert line.startswith(f"dynalab lab: http://127.0.0.1:{port}/")
        deadline = time.monotonic() + seconds(30)
        while True:
            try:
                r = httpx.get(f"http://127.0.0.1:{port}/api/models", timeout=2.0)
                break
            except httpx.HTTPError:
                assert time.monotonic() < deadline
                time.sleep(0.02)
        answered = time.monotonic() - start
        assert r.status_code == 200 and r.json()["models"][0]["name"] == "scara"
        # no hang (the 2 s target is timed by benchmarks/bench_lab.py, not by a test on a
        # shared machine)
        assert printed < seconds(15) and answered < seconds(30)
    finally:
        proc.terminate()
        proc.wait(seconds(30))


@pytest.mark.parametrize("args, text", [
    (("--port", "0"), "--port: expected a port from 1 to 65535, got 0"),
    (("--port", "70000"), "--port: expected a port from 1 to 65535"),
    (("--models", "/nonexistent/folder"), "--models: '/nonexistent/folder' is not a folder"),
])
def test_serve_bad_flags_are_one_line(args, text, capsys):
    from dynalab.cli import main

    assert main(["serve", *args]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and text in err


def test_serve_port_in_use_is_one_line(capsys):
    from dynalab.cli import main

    with socket.socket() as busy:
        busy.bind(("127.0.0.1", 0))
        busy.listen()
        port = busy.getsockname()[1]
        assert main(["serve", "--port", str(port)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "cannot listen there" in err


def test_serve_warns_for_a_non_loopback_host(monkeypatch, capsys):
    uvicorn = pytest.importorskip("uvicorn")
    from dynalab.cli import main

    calls = []
    monkeypatch.setattr(uvicorn, "run", lambda app, **kw: calls.append(kw))
    assert main(["serve", "--host", "0.0.0.0", "--port", str(_free_port())]) == 0
    out = capsys.readouterr()
    assert calls and calls[0]["host"] == "0.0.0.0"
    assert "warning: --host 0.0.0.0 lets other computers" in out.err
    assert out.out.startswith("dynalab lab: http://0.0.0.0:")
    calls.clear()
    assert main(["serve", "--port", str(_free_port())]) == 0
    assert "warning" not in capsys.readouterr().err
