"""The lab sheets (issue 17) run as written and state true numbers.

A sheet is ``docs/practicas/NN-slug.md`` (Spanish) with its English version
``docs/labs/NN-slug.md``. Each has the sections of :data:`SECTIONS` in order; its fenced
blocks tagged ``sh`` hold one ``dynalab ...`` command per line, those tagged ``python``
share one namespace, those tagged ``text`` are for reading only. A stated number carries
``<!-- check: EXPR -->``: EXPR is evaluated in the sheet's namespace after all its blocks
ran and must be true. Both versions have the same blocks, character for character, and
the same checks in the same order; the Spanish one is run, in a fresh temporary folder
(``dynalab`` as ``python -m dynalab``, exit code 0 required). A sheet with a
``compare ... --octave`` command, or Python calling ``compare_with_octave``, needs GNU
Octave: skipped without it, failed with ``DYNALAB_REQUIRE_OCTAVE=1`` (conftest's gating).
Every failure names the sheet's file and line.
"""

from __future__ import annotations

import ast
import dataclasses
import os
import pathlib
import re
import shlex
import subprocess
import sys
import traceback

import pytest

from helpers import seconds

ROOT = pathlib.Path(__file__).resolve().parent.parent
SPANISH = ROOT / "docs" / "practicas"
ENGLISH = ROOT / "docs" / "labs"
SHEET_NAME = re.compile(r"^\d\d-[a-z0-9-]+\.md$")

SECTIONS = {
    "es": ("Objetivos", "Antecedentes", "Procedimiento", "Preguntas", "Resultados esperados"),
    "en": ("Objectives", "Background", "Procedure", "Questions", "Expected results"),
}
TITLE = {"es": re.compile(r"^# Práctica (\d+): \S"), "en": re.compile(r"^# Lab (\d+): \S")}
TITLE_FORM = {"es": "# Práctica N: title", "en": "# Lab N: title"}
BLOCK_TAGS = ("sh", "python", "text")
FENCE = re.compile(r"^```(\S*)\s*$")
CHECK = re.compile(r"<!--\s*check:(.*?)-->", re.S)
CHECK_START = re.compile(r"<!--\s*check\b")

#: wall-clock bound of one command of a sheet (seconds on this machine, scaled)
COMMAND_TIMEOUT = 60.0


@dataclasses.dataclass(frozen=True)
class Block:
    tag: str
    text: str
    line: int  # line of the opening fence, 1-based


@dataclasses.dataclass(frozen=True)
class Check:
    expr: str
    line: int


@dataclasses.dataclass(frozen=True)
class Sheet:
    path: pathlib.Path
    title_number: int | None
    headings: tuple
    blocks: tuple
    checks: tuple

    def where(self, line: int) -> str:
        return f"{self.path.relative_to(ROOT)}:{line}"


def read_sheet(path: pathlib.Path) -> Sheet:
    """The title, ``##`` headings, fenced blocks and checks of a sheet file."""
    lines = path.read_text(encoding="utf-8").splitlines()
    lang = "es" if path.parent == SPANISH else "en"
    match = TITLE[lang].match(lines[0]) if lines else None
    headings, blocks, prose = [], [], []
    open_tag, open_line, body = None, 0, []
    for number, line in enumerate(lines, start=1):
        fence = FENCE.match(line)
        if open_tag is None and fence:
            open_tag, open_line, body = fence.group(1), number, []
        elif open_tag is not None and line.strip() == "```":
            blocks.append(Block(open_tag, "\n".join(body) + "\n", open_line))
            open_tag = None
        elif open_tag is not None:
            body.append(line)
        else:
            prose.append((number, line))
            if line.startswith("## "):
                headings.append(line[3:].strip())
    assert open_tag is None, f"{path.relative_to(ROOT)}:{open_line}: code block never closed"
    text = "\n".join(line for _, line in prose)
    starts = [0]
    for _, line in prose:
        starts.append(starts[-1] + len(line) + 1)
    checks = []
    for found in CHECK.finditer(text):
        index = sum(1 for s in starts[1:] if s <= found.start())
        checks.append(Check(found.group(1).strip(), prose[index][0]))
    return Sheet(path, int(match.group(1)) if match else None, tuple(headings), tuple(blocks),
                 tuple(checks))


def sheet_names() -> list:
    names = {p.name for folder in (SPANISH, ENGLISH) if folder.is_dir()
             for p in folder.glob("*.md") if p.name != "README.md"}
    return sorted(names)


SHEETS = sheet_names()


def test_every_sheet_has_both_languages():
    spanish = {p.name for p in SPANISH.glob("*.md") if p.name != "README.md"}
    english = {p.name for p in ENGLISH.glob("*.md") if p.name != "README.md"}
    assert spanish, "no lab sheets in docs/practicas"
    assert not spanish - english, f"no English version in docs/labs: {sorted(spanish - english)}"
    assert not english - spanish, (
        f"no Spanish version in docs/practicas: {sorted(english - spanish)}")
    bad = [n for n in spanish | english if not SHEET_NAME.match(n)]
    assert not bad, f"sheet names must be NN-slug.md: {sorted(bad)}"


def test_the_indexes_list_every_sheet():
    for folder in (SPANISH, ENGLISH):
        index = (folder / "README.md").read_text(encoding="utf-8")
        missing = [n for n in SHEETS if (folder / n).exists() and n not in index]
        assert not missing, f"{folder.relative_to(ROOT)}/README.md does not link {missing}"


def check_structure(sheet: Sheet, lang: str) -> None:
    where = sheet.path.relative_to(ROOT)
    assert sheet.title_number is not None, (
        f"{where}:1: the first line must be '{TITLE_FORM[lang]}'")
    assert sheet.title_number == int(sheet.path.name[:2]), (
        f"{where}:1: the title's number {sheet.title_number} is not the file's "
        f"{sheet.path.name[:2]}")
    assert sheet.headings == SECTIONS[lang], (
        f"{where}: the '## ' sections must be {list(SECTIONS[lang])} in this order, "
        f"found {list(sheet.headings)}")
    for block in sheet.blocks:
        assert block.tag in BLOCK_TAGS, (f"{sheet.where(block.line)}: code block tagged "
                                         f"{block.tag!r}, expected one of {BLOCK_TAGS}")
    check_comments_are_well_formed(sheet)
    for check in sheet.checks:
        try:
            ast.parse(check.expr, mode="eval")
        except SyntaxError as exc:
            raise AssertionError(f"{sheet.where(check.line)}: malformed check {check.expr!r}: "
                                 f"{exc.msg}") from None
    for block in sheet.blocks:
        if block.tag == "sh":
            for offset, line in enumerate(block.text.splitlines(), start=1):
                command_words(line, sheet.where(block.line + offset))


def check_comments_are_well_formed(sheet: Sheet) -> None:
    """Every ``<!-- check`` of the prose opens a check that was read (none silently lost)."""
    in_blocks = {n for b in sheet.blocks
                 for n in range(b.line, b.line + b.text.count("\n") + 2)}
    checked = {c.line for c in sheet.checks}
    lines = sheet.path.read_text(encoding="utf-8").splitlines()
    for number, line in enumerate(lines, start=1):
        assert number in in_blocks or number in checked or not CHECK_START.search(line), (
            f"{sheet.where(number)}: a check must read '<!-- check: EXPR -->', "
            f"found {line.strip()!r}")


def command_words(line: str, where: str) -> list:
    """The arguments after ``dynalab`` of one command line ([] for a blank line or comment)."""
    if not line.strip() or line.lstrip().startswith("#"):
        return []
    try:
        words = shlex.split(line)
    except ValueError as exc:
        raise AssertionError(f"{where}: cannot split the command {line!r}: {exc}") from None
    assert words[0] == "dynalab", f"{where}: a sh block holds only dynalab commands, found {line!r}"
    forbidden = [w for w in words if w in ("|", "||", "&&", ";", ">", "<", ">>", "&")]
    assert not forbidden, f"{where}: no pipes or redirections in a sheet's command: {line!r}"
    return words[1:]


@pytest.mark.parametrize("name", SHEETS, ids=[n[:-3] for n in SHEETS])
def test_sheet_structure_and_both_versions_agree(name):
    for folder in (SPANISH, ENGLISH):
        assert (folder / name).exists(), f"{name}: no version in {folder.relative_to(ROOT)}"
    spanish, english = read_sheet(SPANISH / name), read_sheet(ENGLISH / name)
    check_structure(spanish, "es")
    check_structure(english, "en")
    assert len(spanish.blocks) == len(english.blocks), (
        f"{name}: {len(spanish.blocks)} code blocks in Spanish, {len(english.blocks)} in English")
    for es, en in zip(spanish.blocks, english.blocks):
        assert (es.tag, es.text) == (en.tag, en.text), (
            f"code blocks differ: {spanish.where(es.line)} and {english.where(en.line)}")
    es_checks = [c.expr for c in spanish.checks]
    en_checks = [c.expr for c in english.checks]
    assert es_checks == en_checks, f"{name}: the checks differ: {es_checks} vs {en_checks}"
    assert spanish.checks, f"{name}: a sheet states its expected results with checks"


def needs_octave(sheet: Sheet) -> bool:
    return any((block.tag == "sh" and "--octave" in block.text)
               or (block.tag == "python" and "compare_with_octave" in block.text)
               for block in sheet.blocks)


def run_command(words: list, where: str, folder: pathlib.Path) -> None:
    env = dict(os.environ, MPLBACKEND="Agg")
    src = str(ROOT / "src")
    env["PYTHONPATH"] = os.pathsep.join(p for p in (src, env.get("PYTHONPATH")) if p)
    try:
        proc = subprocess.run([sys.executable, "-m", "dynalab", *words], cwd=folder, env=env,
                              capture_output=True, text=True, timeout=seconds(COMMAND_TIMEOUT))
    except subprocess.TimeoutExpired:
        raise AssertionError(f"{where}: 'dynalab {shlex.join(words)}' did not finish in "
                             f"{seconds(COMMAND_TIMEOUT):.0f} s") from None
    assert proc.returncode == 0, (
        f"{where}: 'dynalab {shlex.join(words)}' exited with {proc.returncode}: "
        f"{(proc.stderr or proc.stdout).strip()[-2000:]}")


def run_python(block: Block, sheet: Sheet, namespace: dict) -> None:
    label = f"<sheet block {sheet.where(block.line)}>"
    try:
        code = compile(block.text, label, "exec")
        exec(code, namespace)  # noqa: S102 (the sheet's own code, from the repository)
    except Exception as exc:  # noqa: BLE001 (any failure of a block is the sheet's)
        # the failing line of the sheet: the deepest frame in the block's own code
        lines = [frame.lineno for frame in traceback.extract_tb(exc.__traceback__)
                 if frame.filename == label]
        if isinstance(exc, SyntaxError) and exc.filename == label:
            lines = [exc.lineno or 1]
        line = block.line + (lines[-1] if lines else 1)
        raise AssertionError(f"{sheet.where(line)}: the python block failed: "
                             f"{type(exc).__name__}: {exc}") from None


def evaluate_check(check: Check, sheet: Sheet, namespace: dict) -> None:
    where = sheet.where(check.line)
    try:
        value = eval(check.expr, namespace)  # noqa: S307 (the sheet's own check)
    except Exception as exc:  # noqa: BLE001
        raise AssertionError(f"{where}: the check {check.expr!r} raised "
                             f"{type(exc).__name__}: {exc}") from None
    assert value is True or (value is not False and bool(value)), (
        f"{where}: the check {check.expr!r} is false")


@pytest.mark.parametrize("name", SHEETS, ids=[n[:-3] for n in SHEETS])
def test_sheet_runs_and_its_numbers_hold(name, tmp_path, request, monkeypatch):
    sheet = read_sheet(SPANISH / name)
    check_structure(sheet, "es")
    if needs_octave(sheet):
        request.getfixturevalue("requires_octave")
    # the sheet's folder is the working directory of its commands and its Python alike
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("MPLBACKEND", "Agg")
    # a Spanish sheet is run as a Spanish-speaking student runs it: in Spanish (its checks
    # read numbers, never words, so they hold in every language)
    monkeypatch.delenv("LANGUAGE", raising=False)
    monkeypatch.setenv("LANG", "es_MX.UTF-8")
    namespace = {"__name__": f"sheet_{name[:2]}"}
    for block in sheet.blocks:
        if block.tag == "sh":
            for offset, line in enumerate(block.text.splitlines(), start=1):
                words = command_words(line, sheet.where(block.line + offset))
                if words:
                    run_command(words, sheet.where(block.line + offset), tmp_path)
        elif block.tag == "python":
            run_python(block, sheet, namespace)
    for check in sheet.checks:
        evaluate_check(check, sheet, namespace)
