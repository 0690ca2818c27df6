"""No function in syfis/ or cli/ is over 120 lines (the project's bar): a longer one is split into named
steps. Lines count from the ``def`` line to the body's last line (decorators left out), as issue 29
counted ``agent/train.py:train`` at 206."""

from __future__ import annotations

import ast

from conftest import REPO

MAX_LINES = 120


def long_functions(source: str, filename: str, limit: int = MAX_LINES) -> list[str]:
    """``file:line qualified.name: N lines`` for every function (methods and nested ones included)
    of ``source`` longer than ``limit`` lines."""
    found: list[str] = []

    def visit(node: ast.AST, prefix: str) -> None:
        for child in ast.iter_child_nodes(node):
            if isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
                name = prefix + child.name
                if not isinstance(child, ast.ClassDef):
                    lines = child.end_lineno - child.lineno + 1
                    if lines > limit:
                        found.append(f"{filename}:{child.lineno} {name}: {lines} lines")
                visit(child, name + ".")
            else:
                visit(child, prefix)

    visit(ast.parse(source, filename=filename), "")
    return found


def test_no_function_in_syfis_or_cli_is_over_120_lines():
    files = sorted(p for top in ("syfis", "cli") for p in (REPO / top).rglob("*.py"))
    assert len(files) > 100  # the whole package was read, not an empty glob
    offenders = [line for path in files
                 for line in long_functions(path.read_text(encoding="utf-8"), str(path.relative_to(REPO)))]
    assert offenders == [], f"over {MAX_LINES} lines; split into named steps:\n" + "\n".join(offenders)


def test_the_count_names_long_methods_and_nested_functions_not_decorators():
    body = "".join(f"        x{i} = {i}\n" for i in range(120))  # 120 statements
    source = (
        "class A:\n"
        + "    def short(self):\n" + "        pass\n" * 119  # lines 2-121: 120 lines, allowed
        + "    def long(self):\n" + body  # lines 122-242: 121
        + "@d\n" * 121 + "def decorated():\n    pass\n"  # 243-363 decorators, 364-365 the function
        + "def outer():\n    def inner():\n" + body + "    return inner\n"  # 366-488, inner 367-487
    )
    assert long_functions(source, "probe.py") == [
        "probe.py:122 A.long: 121 lines",
        "probe.py:366 outer: 123 lines",
        "probe.py:367 outer.inner: 121 lines",
    ]
