"""The package's structure, read from its source with ``ast``: no import cycle between its modules,
and no module reaching into another's private names (``from X import _name`` or ``X._name``).

Imports inside functions count as well as those at the top: a lazy import is a dependency all the
same, only hidden. :data:`SCANNED` names the packages checked: the whole of ``assimilate``.
"""
from __future__ import annotations

import ast
from dataclasses import dataclass
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
SCANNED = ("assimilate",)  # folders of the repository whose modules are checked


@dataclass(frozen=True)
class Finding:
    """A reach into a private name: ``module`` (at ``line``) uses ``name`` of ``target``."""

    module: str
    line: int
    target: str
    name: str

    def __str__(self) -> str:
        return f"{self.module}:{self.line} uses {self.target}.{self.name}"


def modules_under(root: Path, folders) -> dict:
    """``{dotted name: path}`` of every module in ``folders`` (relative to ``root``); a package is
    named by its ``__init__.py``."""
    found = {}
    for folder in folders:
        for path in sorted((root / folder).rglob("*.py")):
            parts = path.relative_to(root).with_suffix("").parts
            found[".".join(parts[:-1] if parts[-1] == "__init__" else parts)] = path
    return found


def _private(name: str) -> bool:
    return name.startswith("_") and not (name.startswith("__") and name.endswith("__"))


def _package_of(module: str, path: Path) -> str:
    """The package a module's relative imports start from."""
    return module if path.name == "__init__.py" else module.rpartition(".")[0]


def _resolved(module: str, path: Path, node: ast.ImportFrom) -> str:
    """The dotted module a ``from ... import`` names."""
    if not node.level:
        return node.module or ""
    base = _package_of(module, path)
    for _ in range(node.level - 1):
        base = base.rpartition(".")[0]
    return f"{base}.{node.module}" if node.module else base


def _dotted(node: ast.AST) -> str | None:
    """``a.b.c`` of an attribute chain on a name, or None."""
    parts = []
    while isinstance(node, ast.Attribute):
        parts.append(node.attr)
        node = node.value
    if not isinstance(node, ast.Name):
        return None
    return ".".join([node.id, *reversed(parts)])


def scan(module: str, path: Path, known) -> tuple:
    """``(imported modules (set of names in known), findings)`` of one module's source."""
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    imported, findings, aliases = set(), [], {}  # aliases: a local name -> the known module it is
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for alias in node.names:
                if alias.name in known:
                    imported.add(alias.name)
                    if alias.asname:
                        aliases[alias.asname] = alias.name
                    else:  # ``import a.b.c`` binds ``a``
                        aliases.setdefault(alias.name.split(".")[0], alias.name.split(".")[0])
        elif isinstance(node, ast.ImportFrom):
            source = _resolved(module, path, node)
            for alias in node.names:
                submodule = f"{source}.{alias.name}"
                if submodule in known:
                    imported.add(submodule)
                    aliases[alias.asname or alias.name] = submodule
                elif source in known:
                    imported.add(source)
                    if _private(alias.name) and source != module:
                        findings.append(Finding(module, node.lineno, source, alias.name))
    for node in ast.walk(tree):
        if isinstance(node, ast.Attribute) and _private(node.attr):
            owner = _dotted(node.value)
            if owner is None:
                continue
            head, _, rest = owner.partition(".")
            if head in aliases:
                target = ".".join(filter(None, (aliases[head], rest)))
                if target in known and target != module:
                    findings.append(Finding(module, node.lineno, target, node.attr))
    imported.discard(module)
    return imported, findings


def structure(root: Path, folders) -> tuple:
    """``(import graph {module: set of modules}, findings)`` of the modules in ``folders``."""
    known = modules_under(root, folders)
    graph, findings = {}, []
    for module, path in known.items():
        graph[module], found = scan(module, path, known)
        findings += found
    return graph, findings


def cycles(graph: dict) -> list:
    """The import cycles of a graph: each strongly connected group of more than one module, as a
    sorted list (Tarjan's algorithm)."""
    index, low, stack, on_stack, groups = {}, {}, [], set(), []

    def visit(node):
        index[node] = low[node] = len(index)
        stack.append(node)
        on_stack.add(node)
        for other in sorted(graph.get(node, ())):
            if other not in index:
                visit(other)
                low[node] = min(low[node], low[other])
            elif other in on_stack:
                low[node] = min(low[node], index[other])
        if low[node] == index[node]:
            group = []
            while True:
                other = stack.pop()
                on_stack.discard(other)
                group.append(other)
                if other == node:
                    break
            if len(group) > 1:
                groups.append(sorted(group))

    for node in sorted(graph):
        if node not in index:
            visit(node)
    return sorted(groups)


def test_the_scanned_modules_import_one_another_without_a_cycle():
    graph, _ = structure(REPO, SCANNED)
    assert len(graph) > 50  # the whole package was read
    assert cycles(graph) == []


def test_no_scanned_module_uses_a_private_name_of_another():
    _, findings = structure(REPO, SCANNED)
    assert [str(f) for f in findings] == []


def _write(root: Path, files: dict) -> None:
    for name, text in files.items():
        path = root / name
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text, encoding="utf-8")


def test_a_cycle_through_a_lazy_import_is_found(tmp_path):
    _write(tmp_path, {"pkg/__init__.py": "", "pkg/a.py": "from .b import f\n",
                      "pkg/b.py": "def f():\n    from .sub.c import g\n",
                      "pkg/sub/__init__.py": "", "pkg/sub/c.py": "from ..a import x\nimport pkg.d\n",
                      "pkg/d.py": "import numpy\n"})
    graph, findings = structure(tmp_path, ["pkg"])
    assert cycles(graph) == [["pkg.a", "pkg.b", "pkg.sub.c"]]
    assert graph["pkg.sub.c"] == {"pkg.a", "pkg.d"} and graph["pkg.d"] == set() and not findings


def test_private_names_reached_across_modules_are_found_and_a_modules_own_are_not(tmp_path):
    _write(tmp_path, {"pkg/__init__.py": "", "pkg/a.py": "_x = 1\n__all__ = []\nprint(_x)\n",
                      "pkg/b.py": "from .a import _x, __all__\nfrom . import a\nimport pkg.a as alias\n"
                                  "import pkg.a\n"
                                  "print(a._x, alias._y, pkg.a._z, a.__name__, a.public)\n"})
    _, findings = structure(tmp_path, ["pkg"])
    assert sorted((f.target, f.name) for f in findings) == [("pkg.a", "_x"), ("pkg.a", "_x"), ("pkg.a", "_y"),
                                                            ("pkg.a", "_z")]
