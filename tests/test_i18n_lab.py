"""The browser lab in Spanish (issue 17): the page's texts from dynalab's catalog, the API's
messages and model texts in the request's language.

References: the ids the page uses (``data-i18n`` in ``index.html``, ``t("...")`` in
``lab.js``), read from the files themselves; the English texts of `dynalab.lab.page_texts`;
the Spanish of the compiled catalog (``src/dynalab/locale/es/LC_MESSAGES/dynalab.mo``);
the rule of `dynalab.lab.language` (``?lang=``, then ``Accept-Language``, then the server's).
"""

from __future__ import annotations

import asyncio
import gettext
import json
import re
import warnings
from pathlib import Path

import pytest

pytest.importorskip("starlette")
pytest.importorskip("httpx")
with warnings.catch_warnings():  # starlette 1.x: "use httpx2" (httpx is what Debian has)
    warnings.simplefilter("ignore")
    from starlette.testclient import TestClient  # noqa: E402

from dynalab import i18n  # noqa: E402
from dynalab.lab import Budget, create_app  # noqa: E402
from dynalab.lab.language import from_accept_language, request_language  # noqa: E402
from dynalab.lab.page_texts import TEXTS  # noqa: E402
from test_lab_browser import base_url, browser, models_dir  # noqa: E402,F401  (fixtures)

STATIC = Path(__file__).resolve().parents[1] / "src" / "dynalab" / "lab" / "static"
SPANISH = {"Accept-Language": "es-MX,es;q=0.9,en;q=0.8"}


def _spanish_catalog():
    found = gettext.find(i18n.DOMAIN, str(i18n.LOCALEDIR), languages=["es"])
    if found is None:
        pytest.skip("no compiled Spanish catalog (tools/catalog.py compile)")


@pytest.fixture(scope="module")
def client():
    _spanish_catalog()
    # no lifespan: the pool starts its workers on the first run that needs one
    return TestClient(create_app(budget=Budget(max_steps=2_000, workers=1, queue=4)))


def _post(client, path, body, headers=None):
    return client.post(path, content=json.dumps(body).encode(),
                       headers={"content-type": "application/json", **(headers or {})})


# -- GET /api/i18n -------------------------------------------------------------------------


def test_page_texts_have_the_same_ids_in_both_languages(client):
    en = client.get("/api/i18n/en")
    es = client.get("/api/i18n/es")
    assert en.status_code == es.status_code == 200
    en, es = en.json(), es.json()
    assert set(en) == set(es) == set(TEXTS)
    assert all(isinstance(v, str) and v.strip() for v in [*en.values(), *es.values()])
    assert en == TEXTS  # English is the source
    differ = [k for k in en if en[k] != es[k]]
    assert len(differ) >= 0.85 * len(en), sorted(set(en) - set(differ))
    assert es["run"] == "Simular" and es["setup.x0"] == "Estado inicial"
    assert es["model.parameters"] == "Parámetros"  # UTF-8, accents kept
    assert es["live.slow"].count("{ms}") == 1  # the page's placeholders kept
    # a region is the language; the server's list of languages and its own
    assert client.get("/api/i18n/es-MX").json() == es
    info = client.get("/api/i18n").json()
    assert info == {"languages": ["en", "es"], "default": "en"}
    # the server's language, whatever the request asks for (the page chooses)
    assert client.get("/api/i18n", headers=SPANISH).json() == info


def test_unknown_page_language_is_a_clear_404(client):
    r = client.get("/api/i18n/fr")
    assert r.status_code == 404
    assert r.json() == {"error": "no page texts in the language 'fr'; choose from en, es",
                        "field": "lang"}
    r = client.get("/api/i18n/fr", headers=SPANISH)
    assert r.json()["error"] == ("no hay textos de la página en el idioma 'fr'; elija entre "
                                 "en, es")


def test_every_id_the_page_uses_exists():
    html = (STATIC / "index.html").read_text(encoding="utf-8")
    js = (STATIC / "lab.js").read_text(encoding="utf-8")
    used = set(re.findall(r'data-i18n="([^"]+)"', html))
    used |= set(re.findall(r'\bt\("([^"]+)"', js))
    used |= set(re.findall(r'"data-i18n": "([^"]+)"', js))
    assert len(used) > 50
    assert used <= set(TEXTS), sorted(used - set(TEXTS))


def test_no_english_text_is_written_in_the_page():
    """The page's words come from the catalog: none of its English texts is in its files
    (the ids are; names such as RelTol and formats such as CSV are not words of a language)."""
    def code(text):  # without the comments (which may name the page in English)
        text = re.sub(r"<!--.*?-->|/\*.*?\*/", "", text, flags=re.S)
        return re.sub(r"(^|\s)//.*$", "", text, flags=re.M)

    files = {name: code((STATIC / name).read_text(encoding="utf-8"))
             for name in ("index.html", "lab.js", "i18n.js")}
    for key, text in TEXTS.items():
        if " " not in text:  # one word ("Run", "steps") also appears in code and comments
            continue
        for name, source in files.items():
            assert text not in source, f"{name} writes {key!r}: {text!r}"
    # index.html: every element with an id of text is empty (its text is set by lab.js)
    html = files["index.html"]
    for tag, inner in re.findall(r'<(\w+)[^>]*\bdata-i18n="[^"]+"[^>]*>([^<]*)</\1>', html):
        assert inner.strip() in ("", "dynalab"), (tag, inner)


# -- the request's language ------------------------------------------------------------------


def test_accept_language_rule():
    assert from_accept_language("es-MX,es;q=0.9,en;q=0.8") == "es"
    assert from_accept_language("en-US,en;q=0.9,es;q=0.8") == "en"
    assert from_accept_language("fr-FR, es;q=0.5, en;q=0.4") == "es"
    assert from_accept_language("en;q=0.2, es;q=0.7") == "es"  # by weight, not by order
    assert from_accept_language("es;q=0, en") == "en"  # q=0: not acceptable
    assert from_accept_language("fr, de") is None
    assert from_accept_language("*") is None and from_accept_language("") is None
    assert request_language("es", "en", "en") == "es"  # ?lang= first
    assert request_language(None, "fr", "es") == "es"  # then the server's
    with pytest.raises(ValueError, match="lang: no such language 'fr'"):
        request_language("fr", None, "en")


def test_api_error_in_the_request_language(client):
    body = {"model": "furuta", "x0": [0.1, 0.2, 0.3]}
    en = _post(client, "/api/simulate", body)
    es = _post(client, "/api/simulate", body, SPANISH)
    query = _post(client, "/api/simulate?lang=es", body, {"Accept-Language": "en"})
    assert en.status_code == es.status_code == query.status_code == 422
    assert en.json() == {"error": "x0: needs 4 values (th0, th1, dth0, dth1), got 3",
                         "field": "x0"}
    assert es.json() == {"error": "x0: se necesitan 4 valores (th0, th1, dth0, dth1); "
                                  "se recibió 3", "field": "x0"}
    assert query.json() == es.json()
    # a language dynalab does not speak in the header: the server's (English here)
    assert _post(client, "/api/simulate", body, {"Accept-Language": "fr"}).json() == en.json()
    # a bad ?lang= is refused, naming the field
    r = _post(client, "/api/simulate?lang=fr", body)
    assert r.status_code == 400 and r.json()["field"] == "lang"
    assert r.json()["error"] == "lang: no such language 'fr'; choose from en, es"
    # 400 malformed JSON and 404 for a path, in Spanish too
    raw = client.post("/api/simulate", content=b"[1, 2", headers={
        "content-type": "application/json", **SPANISH})
    assert raw.status_code == 400 and raw.json()["error"].startswith("JSON mal formado: ")
    assert client.get("/api/nothing", headers=SPANISH).json()["error"] == \
        "no existe la página: /api/nothing"
    big = _post(client, "/api/simulate", {"model": "furuta", "u": " " * (65 * 1024)}, SPANISH)
    assert big.status_code == 413
    assert big.json()["error"] == "el cuerpo de la solicitud excede 64 KiB"


def test_server_language_is_the_default():
    _spanish_catalog()
    app = create_app(lang="es")
    with_lang = TestClient(app)
    assert with_lang.get("/api/i18n").json()["default"] == "es"
    assert with_lang.get("/api/i18n", headers={"Accept-Language": "en"}).json()["default"] == "es"
    r = _post(with_lang, "/api/simulate", {"model": "nope"})
    assert r.json()["error"] == "modelo desconocido 'nope'"
    r = _post(with_lang, "/api/simulate", {"model": "nope"}, {"Accept-Language": "en-GB"})
    assert r.json()["error"] == "unknown model 'nope'"
    # `dynalab serve --lang es` sets the program's language: the server's default follows
    with i18n.language("es"):
        assert request_language(None, None, None) == "es"


def test_concurrent_requests_keep_their_own_language():
    """The language is a context variable: requests answered at the same time (each reading
    its body, so they interleave) each get their own."""
    import httpx

    _spanish_catalog()
    app = create_app()

    async def one(http, k):
        lang = ("es", "en")[k % 2]
        r = await http.post("/api/simulate", json={"model": "furuta", "solver": "rk4"},
                            headers={"Accept-Language": lang})
        return lang, r.json()["error"]

    async def many():
        transport = httpx.ASGITransport(app=app)
        async with httpx.AsyncClient(transport=transport, base_url="http://lab") as http:
            return await asyncio.gather(*(one(http, k) for k in range(24)))

    expected = {"en": "solver: expected one of ode45, ode23, got 'rk4'",
                "es": "solver: se esperaba uno de ode45, ode23; se recibió 'rk4'"}
    for lang, error in asyncio.run(many()):
        assert error == expected[lang]


def test_worker_answers_in_the_request_language(client):
    """A run's budget stop is worded in the worker process: the job carries the language."""
    body = {"model": "scara", "options": {"MaxStep": 1e-9}}
    r = _post(client, "/api/simulate", body, SPANISH)
    assert r.status_code == 422 and r.json()["budget"] == "steps"
    assert r.json()["error"].startswith("la ejecución se detuvo antes de iniciar: el límite "
                                        "de pasos del servidor: ")
    r = _post(client, "/api/simulate", body)
    assert r.json()["error"].startswith("stopped before the start: the server's steps budget: ")


class _WithModelTexts(gettext.NullTranslations):
    """The Spanish catalog plus the Spanish of one model's texts (the models' own part of
    the catalog is another engineer's: this checks the lab shows what the catalog says)."""

    def __init__(self, extra, fallback):
        super().__init__()
        self.extra = extra
        self.add_fallback(fallback)

    def gettext(self, message):
        return self.extra.get(message) or super().gettext(message)


def test_model_texts_in_the_request_language(client, monkeypatch):
    from dynalab.models import get_model

    model = get_model("furuta")
    param = model.parameters[0]
    notes = model.equations.strip()
    extra = {model.description: "Péndulo de Furuta (prueba)",
             param.description: "descripción de prueba del parámetro",
             model.equations: "Notas de prueba.\n\nSegundo párrafo."}
    spanish = gettext.translation(i18n.DOMAIN, str(i18n.LOCALEDIR), languages=["es"])
    translations = i18n._translations  # the module's cache of catalogs
    monkeypatch.setitem(translations, "es", _WithModelTexts(extra, spanish))
    es = client.get("/api/models/furuta", headers=SPANISH).json()
    assert es["description"] == es["title"] == "Péndulo de Furuta (prueba)"
    assert es["parameters"][0]["description"] == "descripción de prueba del parámetro"
    assert es["parameters"][0]["name"] == param.name and es["states"][0]["name"] == "th0"
    assert es["equations"].endswith("Notas de prueba.\n\nSegundo párrafo.")
    listed = {m["name"]: m["title"] for m in client.get("/api/models", headers=SPANISH)
              .json()["models"]}
    assert listed["furuta"] == "Péndulo de Furuta (prueba)"
    en = client.get("/api/models/furuta").json()
    assert en["description"] == model.description
    assert en["parameters"][0]["description"] == param.description
    assert en["equations"].endswith(" ".join(notes.split("\n\n")[-1].split()))
    # the derived equations are formulas: the same rows in both languages
    assert es["equations"].split("\n\n")[0] == en["equations"].split("\n\n")[0]
    assert es["equations_latex"] == en["equations_latex"]


# -- the page in a browser (Playwright and Debian's Chromium, as tests/test_lab_browser.py) ----


def _browser_page(browser, base_url, locale):
    from test_lab_browser import _open

    _spanish_catalog()
    page = _open(browser, base_url, locale=locale)
    return page


def test_page_speaks_the_browser_language(browser, base_url):
    """An es-MX browser gets the page in Spanish, and the API's messages too (the page sends
    its language in Accept-Language)."""
    from test_lab_browser import _furuta

    page = _browser_page(browser, base_url, "es-MX")
    try:
        assert page.evaluate("document.documentElement.lang") == "es"
        assert page.input_value("#lang") == "es"
        assert page.text_content("#run") == "Simular"
        assert page.text_content("legend[data-i18n='setup.x0']") == "Estado inicial"
        assert page.title() == "laboratorio dynalab"
        _furuta(page, tf=-1.0)  # the server refuses tf < t0, with its message in Spanish
        with page.expect_request(lambda r: r.url.endswith("/api/simulate")) as info:
            page.click("#run")
        assert info.value.headers.get("accept-language") == "es"
        slot = page.wait_for_selector("[data-error-for=tspan]:not(:empty)")
        assert slot.text_content() == ("tspan: se esperaba [t0, tf] con tf > t0 (s); "
                                       "se recibió [0, -1]")
        assert page.errors == []
    finally:
        page.context.close()


def test_language_switch_is_kept_for_the_next_visit(browser, base_url):
    page = _browser_page(browser, base_url, "en-US")
    try:
        assert page.text_content("#results-title") == "Results"
        assert page.text_content("[data-i18n='setup.control.Ts']") == "Sample time Ts [s]"
        page.select_option("#lang", "es")
        assert page.text_content("#results-title") == "Resultados"
        assert page.text_content("[data-i18n='setup.control.Ts']") == \
            "Periodo de muestreo Ts [s]"
        assert page.text_content("#results-empty") == "Elija un modelo y presione Simular."
        page.reload()
        page.wait_for_selector("#x0 input")
        assert page.text_content("#results-title") == "Resultados"  # the user's choice wins
        page.select_option("#lang", "en")
        assert page.text_content("#results-title") == "Results"
        assert page.errors == []
    finally:
        page.context.close()
