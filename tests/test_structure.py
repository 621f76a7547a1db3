"""The house rules of issue 15, checked over the whole package.

* no module over ``MAX_MODULE_LINES`` lines (the issue's "~500");
* no function whose code (its docstring left out) is over ``MAX_FUNCTION_LINES`` lines;
* no private name (``_x``) imported from another module (private *modules* such as
  ``_validation`` are the package's own and may be imported inside it);
* no import circle among the modules' top-level imports.

The reference is the source text itself, read with `ast`.
"""

from __future__ import annotations

import ast
import pathlib

import pytest

PACKAGE = pathlib.Path(__file__).resolve().parent.parent / "src" / "dynalab"
MAX_MODULE_LINES = 520
MAX_FUNCTION_LINES = 80


def _modules() -> dict[str, pathlib.Path]:
    found = {}
    for path in sorted(PACKAGE.rglob("*.py")):
        parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
        if parts[-1] == "__init__":
            parts = parts[:-1]
        found[".".join(parts)] = path
    return found


MODULES = _modules()
TREES = {name: ast.parse(path.read_text(encoding="utf-8")) for name, path in MODULES.items()}


def _code_lines(node: ast.AST) -> int:
    lines = node.end_lineno - node.lineno + 1
    first = node.body[0] if node.body else None
    if (isinstance(first, ast.Expr) and isinstance(first.value, ast.Constant)
            and isinstance(first.value.value, str)):
        lines -= first.end_lineno - first.lineno + 1
    return lines


def test_no_module_is_too_long():
    long = {name: MODULES[name].read_text(encoding="utf-8").count("\n") for name in MODULES}
    assert {n: k for n, k in long.items() if k > MAX_MODULE_LINES} == {}


def test_no_function_is_too_long():
    long = [f"{name}.{node.name}: {_code_lines(node)} lines"
            for name, tree in TREES.items() for node in ast.walk(tree)
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef))
            and _code_lines(node) > MAX_FUNCTION_LINES]
    assert long == []


def test_no_private_name_crosses_a_module():
    crossing = []
    for name, tree in TREES.items():
        for node in ast.walk(tree):
            if isinstance(node, ast.ImportFrom) and node.module != "__future__":
                for alias in node.names:
                    target = _target(name, node)
                    # gettext's "_" (dynalab.i18n) is public by convention, not private
                    public = alias.name in ("_", "N_") and target == "dynalab.i18n"
                    if (alias.name.startswith("_") and not alias.name.startswith("__")
                            and not public and f"{target}.{alias.name}" not in MODULES):
                        crossing.append(f"{name}: {alias.name} from {target}")
    assert crossing == []


def _target(name: str, node: ast.ImportFrom) -> str:
    if not node.level:
        return node.module or ""
    package = name.split(".") if MODULES[name].name == "__init__.py" else name.split(".")[:-1]
    base = package[:len(package) - node.level + 1]
    return ".".join(base + ([node.module] if node.module else []))


def _top_level_imports(name: str) -> set[str]:
    out = set()
    for node in TREES[name].body:
        if isinstance(node, ast.ImportFrom):
            target = _target(name, node)
            for alias in node.names:
                full = f"{target}.{alias.name}"
                out.add(full if full in MODULES else target)
        elif isinstance(node, ast.Import):
            out |= {alias.name for alias in node.names}
    return {m for m in out if m in MODULES and m != name}


def test_no_import_circle():
    graph = {name: _top_level_imports(name) for name in MODULES}
    circles, state = [], {}

    def visit(name, path):
        state[name] = "open"
        for other in sorted(graph[name]):
            if state.get(other) == "open":
                circles.append(" -> ".join(path[path.index(other):] + [other]))
            elif other not in state:
                visit(other, path + [other])
        state[name] = "done"

    for name in sorted(graph):
        if name not in state:
            visit(name, [name])
    # a package's __init__ importing its own submodules is how packages are built
    circles = [c for c in circles if not _package_init_only(c)]
    assert circles == []


def _package_init_only(circle: str) -> bool:
    names = circle.split(" -> ")
    return any(b.startswith(a + ".") or a.startswith(b + ".") for a, b in zip(names, names[1:]))


@pytest.mark.parametrize("rule", [MAX_MODULE_LINES, MAX_FUNCTION_LINES])
def test_the_rules_see_the_package(rule):
    assert len(MODULES) > 100 and rule > 0 and "dynalab.solvers.fast" in MODULES
