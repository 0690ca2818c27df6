"""Every "docs/design.md §n" reference in the repository names a section that docs/design.md has."""

from __future__ import annotations

import ast
import re
from pathlib import Path

from conftest import REPO


def test_design_references_point_to_existing_sections():
    text = (REPO / "docs" / "design.md").read_text(encoding="utf-8")
    sections = {int(m) for m in re.findall(r"^## (\d+)\. ", text, flags=re.MULTILINE)}
    assert sections == set(range(1, len(sections) + 1)) and len(sections) >= 10
    cited: dict[int, list[str]] = {}
    files = [p for p in REPO.rglob("*") if p.suffix in (".py", ".md") and ".venv" not in p.parts]
    for path in files:
        body = path.read_text(encoding="utf-8", errors="replace")
        assert "DESIGN " + "§" not in body, f"{path.relative_to(REPO)} cites the old DESIGN document"
        for ref in re.finditer(r"docs/design\.md (§\d+(?:, §\d+)*)", body):
            for n in re.findall(r"§(\d+)", ref.group(1)):
                cited.setdefault(int(n), []).append(str(path.relative_to(REPO)))
    assert len(cited) >= 7  # most sections are cited from the code
    missing = {n: where for n, where in cited.items() if n not in sections}
    assert missing == {}


def _package_map() -> list[str]:
    """The paths the "Package map" of docs/design.md §1 lists, in its order."""
    text = (REPO / "docs" / "design.md").read_text(encoding="utf-8")
    section = text.split("### Package map", 1)[1].split("\n#", 1)[0]
    return re.findall(r"^- `([^`]+)`", section, flags=re.MULTILINE)


def _layers() -> list[list[str]]:
    """The layers contract of pyproject.toml, top first, each as its sibling names."""
    try:
        import tomllib
    except ImportError:  # Python 3.10
        import tomli as tomllib
    config = tomllib.loads((REPO / "pyproject.toml").read_text(encoding="utf-8"))
    (layers,) = [c["layers"] for c in config["tool"]["importlinter"]["contracts"] if c["id"] == "layers"]
    return [[name.strip() for name in layer.split("|")] for layer in layers]


def test_the_package_map_lists_every_package_and_loose_module_once_in_layer_order():
    top = REPO / "syfis"
    tree = {"cli/"} | {f"syfis/{d.name}/" for d in top.iterdir() if (d / "__init__.py").is_file()}
    tree |= {f"syfis/{f.name}" for f in top.glob("*.py") if f.name != "__init__.py"}
    listed = _package_map()
    assert len(listed) == len(set(listed)), "a package is listed twice"
    assert {"syfis/world/", "syfis/io/", "syfis/errors.py", "cli/"} <= tree  # the tree was read
    assert set(listed) - tree == set(), "listed in docs/design.md but not in the tree"
    assert tree - set(listed) == set(), "in the tree but missing from the package map of docs/design.md"
    layer_of = {name: i for i, layer in enumerate(_layers()) for name in layer}
    names = [path.removeprefix("syfis/").removesuffix("/").removesuffix(".py").rstrip("/") for path in listed]
    ranks = [layer_of[name] for name in names]
    assert ranks == sorted(ranks), f"the map is not in the order of the layers: {names}"


def test_the_layers_line_of_the_design_doc_is_the_contract():
    text = (REPO / "docs" / "design.md").read_text(encoding="utf-8")
    (line,) = re.findall(r"^Layers: (.+)$", text, flags=re.MULTILINE)
    documented = [[name.strip() for name in layer.strip(" `").split("|")] for layer in line.split("→")]
    assert documented == _layers()


# Mentions that look like module names and are not: a Parquet metadata key, and design.md §12's folder
# that syfis deliberately does not have.
NOT_MODULES = {"syfis.detector_id", "syfis/build"}


def _top_level_names(path: Path) -> set[str]:
    names = set()
    for node in ast.parse(path.read_text(encoding="utf-8")).body:
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
            names.add(node.name)
        elif isinstance(node, (ast.Assign, ast.AnnAssign)):
            targets = node.targets if isinstance(node, ast.Assign) else [node.target]
            names |= {t.id for t in targets if isinstance(t, ast.Name)}
        elif isinstance(node, (ast.Import, ast.ImportFrom)):
            names |= {(a.asname or a.name).split(".")[0] for a in node.names}
    return names


def _resolves(dotted: str) -> bool:
    """``syfis.a.b[.name]``: a module or package of the tree (``syfis.cli`` is cli/), then at most one
    name defined at the top of it."""
    parts = dotted.split(".")[1:]
    path = REPO / "syfis"
    if parts[:1] == ["cli"]:
        path, parts = REPO / "cli", parts[1:]
    while parts and ((path / parts[0] / "__init__.py").is_file() or (path / f"{parts[0]}.py").is_file()):
        path, parts = path / parts[0], parts[1:]
    if path == REPO / "syfis":
        return False
    if not parts:
        return True
    module = path / "__init__.py" if path.is_dir() else path.with_suffix(".py")
    return len(parts) <= 2 and parts[0] in _top_level_names(module)


def test_the_docs_name_only_modules_that_exist():
    """README.md and docs/*.md name no moved or removed module (`syfis/metrics.py`, `syfis.graph`)."""
    stale = []
    for doc in [REPO / "README.md", *sorted((REPO / "docs").glob("*.md"))]:
        text = doc.read_text(encoding="utf-8")
        for path in re.findall(r"\b(?:syfis|cli)/[\w/]*\w(?:\.py)?", text):
            if path not in NOT_MODULES and not (REPO / path).exists():
                stale.append(f"{doc.name}: {path}")
        for dotted in re.findall(r"\bsyfis(?:\.\w+)+\b(?![/\w])", text):
            if dotted not in NOT_MODULES and not _resolves(dotted):
                stale.append(f"{doc.name}: {dotted}")
    assert stale == []
