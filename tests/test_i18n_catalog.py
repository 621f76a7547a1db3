"""The translation catalog is complete: every text marked, extracted, translated, compiled.

These tests keep later work honest: a new message written without ``_()``, a ``.pot`` not
extracted again, a Spanish entry missing, fuzzy or with other placeholders, or a ``.mo``
older than its ``.po`` fails here, naming the text. The checks live in ``tools/catalog.py``
(the developer's tool, Babel) and are tested below on small made-up sources first.
"""

from __future__ import annotations

import gettext
import importlib.util
import textwrap
from pathlib import Path

import pytest

pytest.importorskip("babel", reason="Babel (in the test extra) reads and extracts catalogs")

from dynalab import i18n  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
_spec = importlib.util.spec_from_file_location("catalog_tool", ROOT / "tools" / "catalog.py")
catalog = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(catalog)


def _unmarked(tmp_path, source):
    path = tmp_path / "module.py"
    path.write_text(textwrap.dedent(source), encoding="utf-8")
    return [line.split(": ", 1)[1] for line in catalog.unmarked([path])]


# -- the checker, on made-up sources --------------------------------------------------------

def test_the_checker_finds_unmarked_texts_where_users_read_them(tmp_path):
    found = _unmarked(tmp_path, '''
        raise ValueError(f"x0 must have {n} values")
        print("Simulating the model")
        parser.add_argument("--u", help="the input")
        ax.set_xlabel("time [s]")
        description = "a pendulum"
        Parameter("m1", 1.0, "kg", "mass of link 1")
        sys.stderr.write("warning: slow")
        warnings.warn("step too small")
    ''')
    assert len(found) == 8, found
    assert all(problem.startswith("not marked for the catalog") for problem in found)


def test_the_checker_accepts_marked_texts_and_texts_without_words(tmp_path):
    assert _unmarked(tmp_path, '''
        raise ValueError(_("x0 must have {n} values").format(n=n))
        raise ValueError(ngettext("{n} value", "{n} values", n).format(n=n))
        print(f"{t:10.4f} {x:.6g}")
        print(message)
        print(_(model.description))
        description = N_("a pendulum")
        ax.set_xlabel(_("time [s]"))
        raise RuntimeError("internal: bad IR")  # i18n: not translated (a bug, not a user's)
    ''') == []


def test_the_checker_finds_texts_gettext_cannot_use(tmp_path):
    found = _unmarked(tmp_path, '''
        _(f"x0 must have {n} values")
        _("x0 must have " + n)
        _("x0 must have {n} values").format(m=n)
        _("x0 must have {} values").format(n)
        _("a {brace").format(a=1)
    ''')
    assert [p.split(" ")[0] for p in found] == ["_()", "_()", "fields", ".format()", "bad"], found


def test_the_checker_finds_missing_fuzzy_and_different_placeholders():
    from babel.messages.catalog import Catalog

    template, spanish = Catalog(), Catalog(locale="es")
    for text in ("a {n}", "b {n!r}", "c", "d {t:.3g}", "e"):
        template.add(text)
    spanish.add("a {n}", "una {n}")
    spanish.add("b {n!r}", "be {n}")                 # conversion lost
    spanish.add("c", "ce", flags=["fuzzy"])
    spanish.add("d {t:.3g}", "de {t:.3g} {u}")       # a field too many
    problems = catalog.catalog_problems(template, spanish, "es")
    assert len(problems) == 4, problems
    assert [p.rsplit(": ", 1)[-1].split(" ")[0] for p in problems] == \
        ["placeholders", "fuzzy", "placeholders", "no"]


# -- the real catalog ---------------------------------------------------------------------

def test_every_user_facing_text_of_dynalab_is_marked():
    assert catalog.unmarked() == []


def test_the_committed_template_is_the_extraction_of_the_source():
    assert catalog.pot_problems(catalog.extract(), catalog.read(catalog.POT)) == []


@pytest.mark.parametrize("lang", catalog.TRANSLATED)
def test_every_text_is_translated_none_fuzzy_same_placeholders(lang):
    template = catalog.read(catalog.POT)
    assert len(template) > 1000
    assert catalog.catalog_problems(template, catalog.read(catalog.po_path(lang)), lang) == []


@pytest.mark.parametrize("lang", catalog.TRANSLATED)
def test_the_installed_catalog_is_compiled_from_the_committed_po(lang):
    # dynalab.i18n reads the .mo beside the installed package (the wheel's build hook writes
    # it; for an editable install `sh dl` reinstalls when a .po changes).
    mo = Path(i18n.LOCALEDIR, lang, "LC_MESSAGES", f"{i18n.DOMAIN}.mo")
    assert mo.is_file(), f"{mo} is missing: install dynalab again (sh dl does)"
    compiled = gettext.GNUTranslations(mo.open("rb"))
    stale = []
    for message in catalog.read(catalog.po_path(lang)):
        if not message.id or message.fuzzy:
            continue
        if isinstance(message.id, str):
            if compiled.gettext(message.id) != message.string:
                stale.append(message.id)
        elif [compiled.ngettext(*message.id, n) for n in (1, 2)] != list(message.string):
            stale.append(message.id[0])
    assert stale == [], f"{mo} is older than its .po: install dynalab again (sh dl does)"


def test_no_translation_is_the_english_text_unless_it_is_the_same_word():
    # A Spanish entry equal to its English source is usually a text forgotten in English;
    # the few real cases (a formula, a symbol, "error") are listed here by hand.
    same_in_both = {"error", "Error", "{name}", "Octave", "RelTol", "AbsTol"}
    spanish = catalog.read(catalog.po_path("es"))
    forgotten = [m.id for m in spanish if isinstance(m.id, str) and m.id and
                 m.string == m.id and catalog.WORD.search(catalog.FIELD.sub("", m.id))
                 and m.id not in same_in_both]
    assert len(forgotten) <= max(5, len(spanish) // 100), forgotten
