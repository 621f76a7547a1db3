"""The lab page's texts, by id, for ``GET /api/i18n/{lang}``.

Each text is English, marked for dynalab's catalog with `N_` (the page's language is known
only per request) and translated by `page_texts` in the language asked for. The ids are the
page's (``data-i18n="setup.x0"`` in ``static/index.html``, ``t("run")`` in ``static/lab.js``);
``{name}`` placeholders are filled by the page, as text (never parsed as HTML).
"""

from __future__ import annotations

from ..i18n import _, N_, language

__all__ = ["TEXTS", "page_texts"]

#: id -> English text (the catalog's msgid).
TEXTS = {
    "app.title": N_("dynalab lab"),
    "app.subtitle": N_("Simulate, plot and animate nonlinear dynamical systems"),
    "lang.label": N_("Language"),
    "model.label": N_("Model"),
    "model.loading": N_("Loading models…"),
    "model.states": N_("States"),
    "model.inputs": N_("Inputs"),
    "model.parameters": N_("Parameters"),
    "model.equations": N_("Equations"),
    "model.equations.text": N_("As text"),
    "col.name": N_("Name"),
    "col.unit": N_("Unit"),
    "col.value": N_("Value"),
    "col.description": N_("Description"),
    "setup.title": N_("Scenario"),
    "setup.params": N_("Parameters"),
    "setup.x0": N_("Initial state"),
    "setup.input": N_("Input"),
    "setup.input.default": N_("Model default"),
    "setup.input.default.hint": N_("The model's own input (as dynalab run without --u), see "
                                   "the equations."),
    "setup.input.constant": N_("Constant"),
    "setup.input.expression": N_("Expression u(t, x)"),
    "setup.input.hint": N_("e.g. 0.02*sin(2*pi*t); one expression per input, separated by "
                           "commas"),
    "setup.input.none": N_("This model has no inputs."),
    "setup.control": N_("Controller"),
    "setup.control.none": N_("None (open loop)"),
    "setup.control.umax": N_("Input limit umax"),
    "setup.control.Ts": N_("Sample time Ts [s]"),
    "setup.control.track": N_("Track"),
    "setup.solver": N_("Solver"),
    "setup.reltol": "RelTol",  # option names: the same in every language
    "setup.abstol": "AbsTol",
    "setup.t0": N_("Start time t0 [s]"),
    "setup.tf": N_("Final time tf [s]"),
    "setup.check": N_("Convergence check (rerun 1000x tighter)"),
    "setup.live": N_("Live: re-simulate while moving sliders"),
    "run": N_("Run"),
    "running": N_("Running…"),
    "results.title": N_("Results"),
    "results.empty": N_("Choose a model and press Run."),
    "results.curves": N_("Curves"),
    "results.input": N_("Input"),
    "results.reference": N_("reference"),
    "results.time": "t [s]",  # a symbol and a unit
    "anim.title": N_("Mechanism"),
    "anim.play": N_("Play"),
    "anim.pause": N_("Pause"),
    "anim.speed": N_("Speed"),
    "anim.scrub": N_("Time cursor"),
    "anim.none": N_("This model has no drawing: follow the time cursor on the curves."),
    "stats.title": N_("Last run"),
    "stats.nsteps": N_("steps"),
    "stats.nfailed": N_("failed"),
    "stats.nfevals": N_("f-evals"),
    "stats.elapsed": N_("time"),
    "stats.switches": N_("controller switches"),
    "check.title": N_("Convergence"),
    "check.none": N_("not checked (tick the convergence check)"),
    "downloads.title": N_("Downloads"),
    "downloads.csv": "CSV",  # file formats
    "downloads.mat": ".mat",
    "downloads.png": N_("PNG figure"),
    "downloads.m": N_("Octave .m (zip)"),
    "error.network": N_("The lab server did not answer ({detail})."),
    "error.notnumber": N_("{field}: expected a number, got '{value}'"),
    "error.http": N_("Request failed with HTTP {status}."),
    "error.busy": N_("The server is busy: try again in a moment."),
    "error.toolarge": N_("The request is too large."),
    "warn.unsuccessful": N_("The solver stopped early: {message}"),
    "live.slow": N_("Live update paused: the last run took {ms} ms (over 50 ms). Press Run."),
}

# Ids whose text is a name, a symbol or a format, not words of a language.
UNTRANSLATED = frozenset(key for key, text in TEXTS.items() if text in
                         ("RelTol", "AbsTol", "t [s]", "CSV", ".mat"))


def page_texts(lang: str) -> dict:
    """Every page text in ``lang`` (one of `dynalab.i18n.LANGUAGES`): id -> text."""
    with language(lang):
        return {key: text if key in UNTRANSLATED else _(text)
                for key, text in TEXTS.items()}
