"""The choice of language (dynalab.i18n), against GNU gettext's documented rules.

Reference: the GNU gettext manual, "The LANGUAGE variable" and "Locale Environment
Variables": LANGUAGE (a colon-separated list, first available wins) comes first, then
LC_ALL, LC_MESSAGES and LANG; a locale name is language[_territory][.codeset][@modifier];
the "C" locale means untranslated messages.
"""

from __future__ import annotations

import gettext
import subprocess
import sys
import threading

import pytest

from dynalab import i18n
from dynalab.i18n import _, language, language_from_environment, ngettext


@pytest.mark.parametrize("environ, expected", [
    ({}, "en"),
    ({"LANG": "es_MX.UTF-8"}, "es"),
    ({"LANG": "es_ES@euro"}, "es"),
    ({"LANG": "es"}, "es"),
    ({"LANG": "en_US.UTF-8"}, "en"),
    ({"LANG": "fr_FR.UTF-8"}, "en"),              # a language dynalab does not speak
    ({"LANG": "C.UTF-8"}, "en"),
    ({"LANG": "es_MX.UTF-8", "LC_MESSAGES": "en_US.UTF-8"}, "en"),
    ({"LANG": "en_US.UTF-8", "LC_MESSAGES": "es_MX.UTF-8"}, "es"),
    ({"LC_MESSAGES": "es_MX.UTF-8", "LC_ALL": "C"}, "en"),    # LC_ALL overrides LC_*
    ({"LC_ALL": "es_MX.UTF-8", "LANG": "en_US"}, "es"),
    ({"LANGUAGE": "fr:es:en", "LANG": "en_US"}, "es"),        # first one available
    ({"LANGUAGE": "en:es", "LANG": "es_MX"}, "en"),
    ({"LANGUAGE": "", "LANG": "es_MX"}, "es"),                # empty: not set
])
def test_language_from_the_environment_follows_gettexts_order(environ, expected):
    assert language_from_environment(environ) == expected


def test_check_language_accepts_locale_names_and_refuses_others():
    assert i18n.check_language("es_MX") == "es"
    assert i18n.check_language("EN") == "en"
    with pytest.raises(ValueError, match=r"^lang must be one of en, es, got 'fr'$"):
        i18n.check_language("fr")
    with pytest.raises(ValueError, match=r"^--lang must be one of en, es, got 3$"):
        i18n.check_language(3, "--lang")


def test_the_message_of_a_bad_language_is_itself_translated():
    with language("es"), pytest.raises(ValueError) as caught:
        i18n.check_language("fr")
    assert str(caught.value) == "lang debe ser uno de en, es; se recibió 'fr'"


def test_a_with_block_overrides_the_program_language_and_restores_it():
    try:
        i18n.set_language("es")
        assert i18n.current_language() == "es"
        with language("en"):
            assert i18n.current_language() == "en"
            with language(None):                      # None: leave it as it is
                assert i18n.current_language() == "en"
        assert i18n.current_language() == "es"
    finally:
        i18n.set_language(None)
    assert i18n.current_language() == "en"             # conftest: LANGUAGE=en


def test_the_program_language_reaches_every_thread_a_with_block_only_its_own():
    seen = {}

    def worker(key):
        seen[key] = i18n.current_language()

    try:
        i18n.set_language("es")
        thread = threading.Thread(target=worker, args=("program",))
        thread.start(), thread.join()
    finally:
        i18n.set_language(None)
    with language("es"):
        thread = threading.Thread(target=worker, args=("block",))
        thread.start(), thread.join()
    assert seen == {"program": "es", "block": "en"}


def test_spanish_plurals_follow_n():
    # Spanish has two forms, as English: 1 -> singular, 0 and 2 -> plural (Plural-Forms).
    assert ngettext("{n} value", "{n} values", 1) == "{n} value"   # English: the source
    assert ngettext("{n} value", "{n} values", 0) == "{n} values"
    spanish = gettext.translation(i18n.DOMAIN, str(i18n.LOCALEDIR), languages=["es"])
    assert [spanish.plural(n) for n in (0, 1, 2, 1_000_000)] == [1, 0, 1, 1]


def test_an_untranslated_text_stays_english():
    with language("es"):
        assert _("a text that is in no catalog") == "a text that is in no catalog"


def test_the_environment_of_a_new_process_chooses_spanish(tmp_path):
    code = ("from dynalab.i18n import check_language\n"
            "try:\n    check_language('fr')\nexcept ValueError as e:\n    print(e)\n")
    env = {"LANG": "es_MX.UTF-8", "PATH": "/usr/bin:/bin"}
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True,
                         text=True, cwd=tmp_path, check=True).stdout
    assert out == "lang debe ser uno de en, es; se recibió 'fr'\n"
