"""dynalab's translation catalog: extract, update, compile and check (a developer's tool).

Usage (Babel installed, as in the test extra)::

    python tools/catalog.py extract          # src/dynalab -> src/dynalab/locale/dynalab.pot
    python tools/catalog.py update           # the .pot's new entries into each .po (empty)
    python tools/catalog.py compile          # each .po -> .mo beside it (git-ignored)
    python tools/catalog.py check            # every problem, one per line; exit 1 if any
    python tools/catalog.py check --po PART.po FILE.py ...   # only these files' strings

``check`` reports: a user-facing string not marked for the catalog (found with :mod:`ast`,
see :func:`unmarked`), a ``_()`` whose argument is not a literal (gettext could not find
it), a ``.pot`` that is not the extraction of the source, and in each ``.po``: an entry
without a translation, a fuzzy entry, placeholders that differ from the source.

The tests (``tests/test_i18n_catalog.py``) call the same functions; the wheel's build hook
(``hatch_build.py``) compiles with :func:`compile_catalog`.
"""

from __future__ import annotations

import argparse
import ast
import io
import re
import string
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
PACKAGE = ROOT / "src" / "dynalab"
LOCALE = PACKAGE / "locale"
POT = LOCALE / "dynalab.pot"
DOMAIN = "dynalab"
KEYWORDS = {"_": None, "N_": None, "ngettext": (1, 2)}
TRANSLATED = ("es",)

# Where a literal text is shown to the user (see unmarked()).
TEXT_METHODS = {"set_title", "set_xlabel", "set_ylabel", "set_zlabel", "suptitle", "supxlabel",
                "supylabel", "set_text", "text", "annotate", "legend", "warn", "add_argument_group"}
TEXT_KEYWORDS = {"help", "description", "epilog", "title", "label", "xlabel", "ylabel",
                 "message", "usage"}
TEXT_ATTRIBUTES = {"description", "equations", "summary", "title"}
TEXT_CALLS = {"print", "Parameter", "CliError", "ApiError"}
EXEMPT = "# i18n: not translated"
WORD = re.compile(r"[A-Za-z]{2,}")
FIELD = re.compile(r"\{[^{}]*\}")


def source_files(paths=None) -> list[Path]:
    if not paths:
        return sorted(p for p in PACKAGE.rglob("*.py") if "__pycache__" not in p.parts)
    return [Path(p).resolve() for p in paths]


# -- extraction -------------------------------------------------------------------------------

def extract(paths=None):
    """A Babel catalog of every marked string in ``paths`` (default: the whole package)."""
    from babel.messages.catalog import Catalog
    from babel.messages.extract import extract_from_file

    catalog = Catalog(project="dynalab", domain=DOMAIN, charset="utf-8",
                      msgid_bugs_address="", copyright_holder="dynalab developers")
    for path in source_files(paths):
        where = path.relative_to(ROOT).as_posix() if path.is_relative_to(ROOT) else str(path)
        for lineno, message, comments, context in extract_from_file(
                "python", str(path), keywords=KEYWORDS, comment_tags=("Translators:",),
                options={"encoding": "utf-8"}):
            catalog.add(message, locations=[(where, lineno)], auto_comments=comments,
                        context=context)
    return catalog


def write_pot(catalog, path=POT) -> None:
    from babel.messages.pofile import write_po

    buffer = io.BytesIO()
    # No line numbers and no date: the committed .pot changes only when the texts change.
    write_po(buffer, catalog, width=100, include_lineno=False, omit_header=False,
             sort_output=True)
    text = buffer.getvalue().decode("utf-8")
    path.write_text(_without_dates(text), encoding="utf-8")


def read(path):
    from babel.messages.pofile import read_po

    with open(path, "rb") as f:
        return read_po(f, abort_invalid=True)


def po_path(lang: str) -> Path:
    return LOCALE / lang / "LC_MESSAGES" / f"{DOMAIN}.po"


def update(pot=POT, langs=TRANSLATED) -> None:
    """Bring each language's .po in line with the .pot (new entries empty, none fuzzy)."""
    from babel.messages.catalog import Catalog
    from babel.messages.pofile import write_po

    template = read(pot)
    for lang in langs:
        path = po_path(lang)
        if path.exists():
            catalog = read(path)
        else:
            path.parent.mkdir(parents=True, exist_ok=True)
            catalog = Catalog(locale=lang, domain=DOMAIN, project="dynalab")
        catalog.update(template, no_fuzzy_matching=True, update_creation_date=False)
        catalog.obsolete.clear()
        catalog.fuzzy = False  # the header: written by hand, not a guess
        buffer = io.BytesIO()
        write_po(buffer, catalog, width=100, include_lineno=False, sort_output=True,
                 ignore_obsolete=True)
        path.write_text(_without_dates(buffer.getvalue().decode("utf-8")), encoding="utf-8")


def merge_parts(parts, lang="es") -> int:
    """Copy the translations of the ``.po`` files ``parts`` into ``lang``'s .po; return how many."""
    from babel.messages.pofile import write_po

    path = po_path(lang)
    catalog = read(path)
    catalog.fuzzy = False
    copied = 0
    for part in parts:
        for message in read(part):
            if not message.id or not message.string:
                continue
            target = catalog.get(message.id, message.context)
            if target is not None and not _translated(target):
                target.string = message.string
                target.flags.discard("fuzzy")
                copied += 1
    buffer = io.BytesIO()
    write_po(buffer, catalog, width=100, include_lineno=False, sort_output=True,
             ignore_obsolete=True)
    path.write_text(_without_dates(buffer.getvalue().decode("utf-8")), encoding="utf-8")
    return copied


def _without_dates(text: str) -> str:
    """The catalog without its dates: the committed files change only when the texts do."""
    return re.sub(r'"(POT-Creation-Date|PO-Revision-Date): [^"]*"\n', "", text)


def compile_catalog(po: Path, mo: Path) -> None:
    """Write ``mo`` from ``po`` (Babel), only the translated, non-fuzzy entries."""
    from babel.messages.mofile import write_mo

    catalog = read(po)
    mo.parent.mkdir(parents=True, exist_ok=True)
    buffer = io.BytesIO()
    write_mo(buffer, catalog, use_fuzzy=False)
    tmp = mo.with_suffix(".mo.tmp")
    tmp.write_bytes(buffer.getvalue())
    tmp.replace(mo)  # never a half-written catalog


def compile_all() -> list[Path]:
    written = []
    for po in sorted(LOCALE.glob(f"*/LC_MESSAGES/{DOMAIN}.po")):
        mo = po.with_suffix(".mo")
        compile_catalog(po, mo)
        written.append(mo)
    return written


# -- checks -----------------------------------------------------------------------------------

def placeholders(text: str) -> list[str]:
    """The ``{name!r:.3g}`` fields and ``%s`` forms of ``text``, sorted, for comparison."""
    fields = []
    try:
        for _literal, name, spec, conversion in string.Formatter().parse(text):
            if name is not None:
                fields.append("{%s%s%s}" % (name, "!" + conversion if conversion else "",
                                             ":" + spec if spec else ""))
    except ValueError as exc:  # a lone brace: the text could not be formatted
        fields.append(f"<bad braces: {exc}>")
    fields += re.findall(r"%(?:\([^)]*\))?[-#0 +]*\d*(?:\.\d+)?[sdifgeEr%]", text)
    return sorted(fields)


def _translated(message) -> bool:
    strings = message.string if isinstance(message.string, (tuple, list)) else (message.string,)
    return bool(strings) and all(strings)


def catalog_problems(template, catalog, lang: str) -> list[str]:
    """Entries of ``template`` missing, fuzzy or with other placeholders in ``catalog``."""
    problems = []
    for message in template:
        if not message.id:
            continue
        key = message.id if isinstance(message.id, str) else message.id[0]
        where = f"{lang}: {key!r}"
        found = catalog.get(message.id, message.context)
        if found is None or not _translated(found):
            problems.append(f"{where}: no translation")
            continue
        if found.fuzzy:
            problems.append(f"{where}: fuzzy")
        sources = message.id if isinstance(message.id, (tuple, list)) else (message.id,)
        targets = found.string if isinstance(found.string, (tuple, list)) else (found.string,)
        expected = placeholders(sources[-1])
        for target in targets:
            if placeholders(target) != expected:
                problems.append(f"{where}: placeholders {placeholders(target)} in the "
                                f"translation, {expected} in the source")
    return problems


def pot_problems(extracted, committed) -> list[str]:
    def keys(catalog):
        return {(m.id if isinstance(m.id, str) else tuple(m.id), m.context)
                for m in catalog if m.id}
    new, old = keys(extracted), keys(committed)
    problems = [f"not in the .pot (run tools/catalog.py extract): {k[0]!r}" for k in sorted(new - old, key=str)]
    problems += [f"in the .pot but not in the source: {k[0]!r}" for k in sorted(old - new, key=str)]
    return problems


def _has_words(node) -> bool:
    """True if ``node`` is literal text with words (not only placeholders, names, numbers)."""
    if isinstance(node, ast.Constant) and isinstance(node.value, str):
        return bool(WORD.search(FIELD.sub("", node.value)))
    if isinstance(node, ast.JoinedStr):
        return any(_has_words(v) for v in node.values if isinstance(v, ast.Constant))
    if isinstance(node, ast.BinOp):
        return _has_words(node.left) or _has_words(node.right)
    if isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute) \
            and node.func.attr == "format":
        return _has_words(node.func.value)
    if isinstance(node, ast.IfExp):
        return _has_words(node.body) or _has_words(node.orelse)
    return False


def _callee(node: ast.Call) -> str:
    func = node.func
    return func.id if isinstance(func, ast.Name) else func.attr if isinstance(func, ast.Attribute) else ""


def _shown_texts(node):
    """The argument nodes of ``node`` that the user reads, by position."""
    if isinstance(node, ast.Call):
        name = _callee(node)
        if name in TEXT_CALLS or name in TEXT_METHODS or name.endswith(("Error", "Exception", "Warning")):
            if name == "Parameter":
                yield from node.args[3:4]
            else:
                yield from node.args
        if name == "write" and isinstance(node.func, ast.Attribute) \
                and isinstance(node.func.value, ast.Attribute) \
                and node.func.value.attr in ("stderr", "stdout"):
            yield from node.args
        for keyword in node.keywords:
            if keyword.arg in TEXT_KEYWORDS:
                yield keyword.value
    elif isinstance(node, (ast.Assign, ast.AnnAssign)):
        targets = node.targets if isinstance(node, ast.Assign) else [node.target]
        for target in targets:
            name = target.id if isinstance(target, ast.Name) else \
                target.attr if isinstance(target, ast.Attribute) else ""
            if name in TEXT_ATTRIBUTES and node.value is not None:
                value = node.value
                yield from (value.elts if isinstance(value, (ast.Tuple, ast.List)) else [value])


def _format_problems(node, where) -> list[str]:
    """``_("... {a} ...").format(b=...)``: the fields and the keywords must be the same names."""
    if not (isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute)
            and node.func.attr == "format" and isinstance(node.func.value, ast.Call)
            and _callee(node.func.value) in KEYWORDS):
        return []
    marked = node.func.value
    texts = [a.value for a in marked.args[:2 if _callee(marked) == "ngettext" else 1]
             if isinstance(a, ast.Constant) and isinstance(a.value, str)]
    if not texts:
        return []  # _(name): a text marked elsewhere, its fields checked there
    if node.args or any(k.arg is None for k in node.keywords):
        return [f"{where}:{node.lineno}: .format() of a marked text takes name=value "
                "arguments only (a translation may reorder the fields)"]
    wanted = set()
    for text in texts:
        try:
            wanted |= {name.split(".")[0].split("[")[0]
                       for _lit, name, _spec, _conv in string.Formatter().parse(text)
                       if name is not None}
        except ValueError as exc:
            return [f"{where}:{node.lineno}: bad braces in {text[:50]!r} ({exc}; "
                    "write a literal brace as {{ or }})"]
    given = {k.arg for k in node.keywords}
    if "" in wanted or any(not name.isidentifier() for name in wanted):
        return [f"{where}:{node.lineno}: fields must be named ({sorted(wanted)}): "
                f"{texts[0][:50]!r}"]
    if wanted != given:
        return [f"{where}:{node.lineno}: fields {sorted(wanted)} but .format() gets "
                f"{sorted(given)}: {texts[0][:50]!r}"]
    return []


def unmarked(paths=None) -> list[str]:
    """``file:line: text`` for each user-facing literal not marked, and each bad ``_()``.

    A line that ends with ``# i18n: not translated`` (and a reason) is left alone.
    """
    problems = []
    for path in source_files(paths):
        text = path.read_text(encoding="utf-8")
        lines = text.splitlines()
        where = path.relative_to(ROOT) if path.is_relative_to(ROOT) else path
        for node in ast.walk(ast.parse(text, filename=str(path))):
            if isinstance(node, ast.Call) and _callee(node) in KEYWORDS \
                    and isinstance(node.func, ast.Name):
                # _(text) of a name is the display of a text marked elsewhere (N_); a text
                # built here (an f-string, a sum, a .format) can never be in the catalog.
                wanted = 2 if node.func.id == "ngettext" else 1
                if len(node.args) < wanted or any(
                        isinstance(a, (ast.JoinedStr, ast.BinOp))
                        or (isinstance(a, ast.Call) and _callee(a) == "format")
                        or (isinstance(a, ast.Constant) and not isinstance(a.value, str))
                        for a in node.args[:wanted]):
                    problems.append(f"{where}:{node.lineno}: {node.func.id}() needs literal "
                                    "text (gettext cannot find an f-string or a variable)")
            problems += _format_problems(node, where)
            for shown in _shown_texts(node):
                if not _has_words(shown):
                    continue
                span = lines[shown.lineno - 1:(shown.end_lineno or shown.lineno)]
                if any(line.rstrip().endswith(EXEMPT) or EXEMPT + " " in line for line in span):
                    continue
                snippet = ast.get_source_segment(text, shown) or ""
                problems.append(f"{where}:{shown.lineno}: not marked for the catalog: "
                                f"{snippet[:70]}")
    return problems


def problems(paths=None, po=None) -> list[str]:
    """Everything ``check`` reports (see the module's notes)."""
    found = unmarked(paths)
    extracted = extract(paths)
    if paths:
        found += catalog_problems(extracted, read(po) if po else read(po_path("es")), "es")
        return found
    found += pot_problems(extracted, read(POT))
    for lang in TRANSLATED:
        found += catalog_problems(read(POT), read(po if po else po_path(lang)), lang)
    return found


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="tools/catalog.py", description=__doc__.split("\n")[0])
    parser.add_argument("action", choices=("extract", "update", "compile", "check", "merge"))
    parser.add_argument("paths", nargs="*", help="source files (check) or .po parts (merge)")
    parser.add_argument("--po", help="the .po file to check against (default: Spanish)")
    args = parser.parse_intermixed_args(argv)
    if args.action == "extract":
        write_pot(extract())
    elif args.action == "update":
        update()
    elif args.action == "compile":
        for mo in compile_all():
            print(mo.relative_to(ROOT))
    elif args.action == "merge":
        print(f"{merge_parts(args.paths)} translations copied")
    else:
        found = problems(args.paths or None, args.po)
        for line in found:
            print(line)
        print(f"{len(found)} problems", file=sys.stderr)
        return 1 if found else 0
    return 0


if __name__ == "__main__":
    sys.exit(main())
