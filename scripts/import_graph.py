"""The package's import graph, read from its source with ``ast`` (nothing of it is imported),
its layers and the rules between them.

Shared by ``tests/test_layers.py`` (which asserts the rules) and
``scripts/draw_architecture.py`` (which draws the graph). The layers, bottom to top, each
importing only its own and those below it:

* ``mechanisms`` - ``drake_rbfn.mechanisms``: imports nothing of drake_rbfn outside itself.
  Inside it, ``mechanisms.fivebar`` (the five-bar's closed forms) may import the rest of
  ``mechanisms``; the rest imports ``mechanisms.fivebar`` only from ``mechanisms/mechanism.py``,
  which registers the closed forms (``CLOSED_FORMS``);
* ``systems`` - ``drake_rbfn.systems``, the LeafSystems;
* ``pipeline`` - the top-level modules other than ``cli``: ``scenario``, ``plants``,
  ``diagram``, ``simulate``, ``metrics`` and any new one; and ``drake_rbfn.wire``, the
  station and the controller as two processes over LCM;
* ``viz`` - ``drake_rbfn.viz``;
* ``studies`` - ``drake_rbfn.studies``;
* ``cli`` - ``drake_rbfn.cli``;
* ``facade`` - ``drake_rbfn/__init__.py``, the public names: it may import anything, and no
  module of the package imports it.

Every import statement counts: at module level, in a function, in a class body, under
``if TYPE_CHECKING:``. An import names its module (``from .x import y`` the module ``x``, or
``x.y`` when ``y`` is a submodule); the packages above it, which Python initialises on the
way, are not counted, since a submodule's own package is always initialising when it runs.
"""

from __future__ import annotations

import ast
import os
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

PACKAGE = "drake_rbfn"
SRC = Path(__file__).resolve().parents[1] / "src"
"""The folder that holds the package (``src/``)."""

LAYERS = ("mechanisms", "systems", "pipeline", "viz", "studies", "cli", "facade")
"""The layers, bottom to top."""

_SUBPACKAGES = ("mechanisms", "systems", "viz", "studies")  # a layer each
_PIPELINE_SUBPACKAGES = ("wire",)  # subpackages in the pipeline layer
CLOSED_FORMS = f"{PACKAGE}.mechanisms.fivebar"
"""The closed forms inside ``mechanisms``: imported by the rest only from REGISTRY."""
REGISTRY = f"{PACKAGE}.mechanisms.mechanism"
"""The module that registers the closed forms (``CLOSED_FORMS``)."""

RULES = {
    "mechanisms": "mechanisms imports nothing of drake_rbfn outside itself",
    "systems": "systems may import mechanisms only",
    "pipeline": "the pipeline may import systems and mechanisms only",
    "viz": "viz may import the pipeline, systems and mechanisms only",
    "studies": "studies may import viz, the pipeline, systems and mechanisms only",
    "cli": "cli may import studies, viz, the pipeline, systems and mechanisms only",
}
FACADE_RULE = (
    "no module of drake_rbfn imports the facade (drake_rbfn/__init__.py): import the module "
    "that defines the name"
)
CLOSED_FORM_RULE = (
    "the rest of mechanisms imports mechanisms.fivebar only from mechanisms/mechanism.py, "
    "which registers the closed forms (CLOSED_FORMS)"
)


@dataclass(frozen=True)
class Module:
    """A module of the package: its dotted name, its file (and that file relative to
    ``src/``, e.g. ``drake_rbfn/mechanisms/urdf.py``), whether it is a package's
    ``__init__``."""

    name: str
    path: Path
    file: str
    is_package: bool


@dataclass(frozen=True)
class Import:
    """One module named by one import statement.

    ``target`` is the dotted module imported (for an import that names no module of the
    package, what it asked for, with ``resolved`` False); ``where`` says where the statement
    is: ``module level``, ``function level``, ``class body`` or ``if TYPE_CHECKING``.
    """

    source: str
    target: str
    file: str  # the importing file, relative to src/
    line: int
    statement: str  # the statement as written, on one line
    where: str
    resolved: bool = True

    def describe(self) -> str:
        return f"{self.file}:{self.line}: `{self.statement}` ({self.where})"


@dataclass
class Graph:
    """The package's modules (name -> :class:`Module`) and its imports, in file order."""

    modules: dict[str, Module]
    imports: list[Import]

    def edges(self) -> set[tuple[str, str]]:
        """(importer, imported) pairs of modules."""
        return {(i.source, i.target) for i in self.imports if i.resolved}


# ------------------------------------------------------------------------------ reading
def find_modules(src: Path = SRC) -> dict[str, Module]:
    """Every ``.py`` file under ``src/drake_rbfn`` as a :class:`Module`, by dotted name (a
    package's ``__init__.py`` is the package's name). Symlinked folders are not followed."""
    root = Path(src) / PACKAGE
    if not (root / "__init__.py").is_file():
        raise ValueError(f"src = {str(src)!r}: expected a folder holding {PACKAGE}/__init__.py")
    modules = {}
    for folder, dirs, files in os.walk(root):
        dirs[:] = sorted(d for d in dirs if d != "__pycache__")
        for file in sorted(files):
            if not file.endswith(".py"):
                continue
            path = Path(folder) / file
            parts = list(path.relative_to(src).with_suffix("").parts)
            is_package = parts[-1] == "__init__"
            if is_package:
                parts.pop()
            name = ".".join(parts)
            modules[name] = Module(name, path, path.relative_to(src).as_posix(), is_package)
    return modules


def _one_line(node: ast.AST) -> str:
    return " ".join(ast.unparse(node).split())


class _ImportVisitor(ast.NodeVisitor):
    """Every Import / ImportFrom of a tree with where it stands."""

    def __init__(self):
        self.found: list[tuple[ast.Import | ast.ImportFrom, str]] = []
        self._where = ["module level"]

    def _inside(self, node: ast.AST, where: str) -> None:
        self._where.append(where)
        self.generic_visit(node)
        self._where.pop()

    def visit_FunctionDef(self, node):
        self._inside(node, "function level")

    visit_AsyncFunctionDef = visit_FunctionDef
    visit_Lambda = visit_FunctionDef

    def visit_ClassDef(self, node):
        self._inside(node, "class body" if self._where[-1] == "module level" else self._where[-1])

    def visit_If(self, node):
        if "TYPE_CHECKING" in ast.unparse(node.test):
            self.visit(node.test)
            self._where.append("if TYPE_CHECKING")
            for child in node.body:
                self.visit(child)
            self._where.pop()
            for child in node.orelse:
                self.visit(child)
        else:
            self.generic_visit(node)

    def visit_Import(self, node):
        self.found.append((node, self._where[-1]))

    visit_ImportFrom = visit_Import


def _base(module: Module, level: int, name: str | None) -> str | None:
    """The absolute module a ``from`` import starts from (None: above the top package)."""
    if level == 0:
        return name
    parts = module.name.split(".") if module.is_package else module.name.split(".")[:-1]
    if level - 1 >= len(parts):
        return None
    parts = parts[: len(parts) - (level - 1)]
    return ".".join(parts + ([name] if name else []))


def _ours(name: str) -> bool:
    return name == PACKAGE or name.startswith(PACKAGE + ".")


def imports_of(module: Module, modules: dict[str, Module]) -> list[Import]:
    """The modules of the package that ``module``'s import statements name."""
    text = module.path.read_text(encoding="utf-8")
    tree = ast.parse(text, filename=str(module.path))
    visitor = _ImportVisitor()
    visitor.visit(tree)
    found = []
    for node, where in visitor.found:
        def add(target: str, resolved: bool = True, node=node, where=where) -> None:
            found.append(Import(module.name, target, module.file, node.lineno,
                                _one_line(node), where, resolved))

        if isinstance(node, ast.Import):
            for alias in node.names:
                if _ours(alias.name):
                    add(alias.name, alias.name in modules)
            continue
        base = _base(module, node.level, node.module)
        if base is None:
            add("." * node.level + (node.module or ""), resolved=False)
            continue
        if not _ours(base):
            continue
        if base not in modules:
            add(base, resolved=False)
            continue
        names = [alias.name for alias in node.names]
        submodules = [f"{base}.{n}" for n in names if f"{base}.{n}" in modules]
        if len(submodules) < len(names):  # a name defined in the module itself (or *)
            add(base)
        for target in submodules:
            add(target)
    return found


def read_graph(src: Path = SRC) -> Graph:
    """The import graph of ``src/drake_rbfn``."""
    modules = find_modules(src)
    imports = [i for m in modules.values() for i in imports_of(m, modules)]
    return Graph(modules, imports)


# ------------------------------------------------------------------------------- layers
def layer_of(name: str, modules: dict[str, Module]) -> str | None:
    """The layer of module ``name`` (None: a new subpackage that is in no layer)."""
    parts = name.split(".")
    if name == PACKAGE:
        return "facade"
    if parts[1] in _SUBPACKAGES:
        return parts[1]
    if parts[1] == "cli":
        return "cli"
    if parts[1] in _PIPELINE_SUBPACKAGES:
        return "pipeline"
    top = f"{PACKAGE}.{parts[1]}"
    if top in modules and not modules[top].is_package:
        return "pipeline"
    return None


def inside(name: str, package: str) -> bool:
    """Whether module ``name`` is ``package`` or in it."""
    return name == package or name.startswith(package + ".")


def layer_violations(graph: Graph) -> list[str]:
    """One line per import that breaks a rule: the module, file and line, the import, the
    rule. Also every module in no layer and every relative import that names no module."""
    modules = graph.modules
    problems = [
        f"{m.file} ({name}): in no layer; a new subpackage needs one (scripts/import_graph.py "
        "LAYERS, its __init__ docstring, docs/architecture.md)"
        for name, m in modules.items() if layer_of(name, modules) is None
    ]
    rank = {layer: k for k, layer in enumerate(LAYERS)}
    for i in graph.imports:
        head = f"{i.describe()}: {i.source}"
        if not i.resolved:
            problems.append(f"{head} imports {i.target}, which is no module of {PACKAGE}")
            continue
        source, target = layer_of(i.source, modules), layer_of(i.target, modules)
        if source is None or target is None:
            continue  # reported above
        if target == "facade":
            problems.append(f"{head} imports the facade {i.target}; rule: {FACADE_RULE}")
        elif rank[target] > rank[source]:
            problems.append(
                f"{head} ({source}) imports {i.target} ({target}); rule: {RULES[source]}"
            )
        elif (source == "mechanisms" and inside(i.target, CLOSED_FORMS)
              and not inside(i.source, CLOSED_FORMS) and i.source != REGISTRY):
            problems.append(f"{head} imports {i.target}; rule: {CLOSED_FORM_RULE}")
    return problems


# ------------------------------------------------------------------------------ circles
def strongly_connected(nodes: Iterable[str], edges: set[tuple[str, str]]) -> list[list[str]]:
    """Tarjan's strongly connected components of a directed graph, each sorted, in order of
    their first node; only those that hold a circle (two nodes or more, or a self-import)."""
    nodes = sorted(set(nodes))
    after = {n: sorted(t for s, t in edges if s == n and t in nodes) for n in nodes}
    index, low, stack, on_stack, components = {}, {}, [], set(), []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in after[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1 or (v, v) in edges:
                components.append(sorted(component))

    for v in nodes:
        if v not in index:
            visit(v)
    return sorted(components)


def _circle_through(start: str, members: set[str], edges: set[tuple[str, str]]) -> list[str]:
    """A shortest path start -> ... -> start inside ``members``, as its nodes."""
    paths = {start: [start]}
    frontier = [start]
    while frontier:
        nxt = []
        for v in frontier:
            for s, w in sorted(edges):
                if s != v or w not in members:
                    continue
                if w == start:
                    return paths[v] + [start]
                if w not in paths:
                    paths[w] = paths[v] + [w]
                    nxt.append(w)
        frontier = nxt
    raise AssertionError(f"{start} is on no circle")  # a component always has one


def import_circles(graph: Graph) -> list[str]:
    """One message per strongly connected component of the module graph (every module a
    node, package ``__init__`` modules included, except the facade): its modules, a shortest
    circle through them and every import statement between them, one a line."""
    nodes = [n for n in graph.modules if n != PACKAGE]
    edges = {(s, t) for s, t in graph.edges() if s != PACKAGE and t != PACKAGE}
    messages = []
    for component in strongly_connected(nodes, edges):
        members = set(component)
        circle = _circle_through(component[0], members, edges)
        lines = [
            f"    {i.describe()}: {i.source} -> {i.target}" for i in graph.imports
            if i.resolved and i.source in members and i.target in members
        ]
        messages.append(
            f"import circle among {', '.join(component)} (e.g. {' -> '.join(circle)}); "
            "the imports between them:\n" + "\n".join(lines)
            + "\n    rule: no import circle between modules (what both sides need goes to "
            "the lower one)"
        )
    return messages
