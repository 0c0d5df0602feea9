"""The package's layout: no import cycles, and each layer of the README's "Package layout"
table imports only its own layer and the layers above it in that table.

The import graph is read from the source with :mod:`ast`: every ``import`` statement,
including those inside functions and under ``TYPE_CHECKING``, since a deferred import is
still a dependency; and every string that names an ersa module (``import_module("ersa.x")``,
a lazy table ``{"name": "ersa.x"}``, a ``"ersa.x:attr"`` reference), since a string import
is an edge too. Importing ``ersa.a.b`` is counted as a dependency on ``ersa.a.b`` only,
not on the package ``ersa.a`` that Python runs first.
"""

from __future__ import annotations

import ast
import re
from collections import defaultdict
from pathlib import Path

import pytest

import ersa

ROOT = Path(ersa.__file__).parent
README = ROOT.parent / "README.md"


def _module_name(path: Path) -> str:
    parts = ("ersa", *path.relative_to(ROOT).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


MODULES = {_module_name(p): p for p in sorted(ROOT.rglob("*.py"))}


def _named_module(text: str) -> str | None:
    """The ersa module a string names (``"ersa.x"`` or ``"ersa.x:attr"``), if any."""
    name = text.partition(":")[0]  # the bare "ersa" is the program's name, not an import
    return name if name in MODULES and "." in name else None


def _imports(name: str, path: Path) -> set[str]:
    """The ersa modules that module ``name`` imports anywhere in its source, by statement
    or by string."""
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    found: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            found.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[: len(package.split(".")) - node.level + 1]
                origin = ".".join(base + ([node.module] if node.module else []))
            else:
                origin = node.module or ""
            for alias in node.names:  # `from ersa.x import y` where y is a module
                sub = f"{origin}.{alias.name}"
                found.add(sub if sub in MODULES else origin)
        elif isinstance(node, ast.Constant) and isinstance(node.value, str):
            if (named := _named_module(node.value)) is not None:
                found.add(named)
    return {m for m in found if m == "ersa" or m.startswith("ersa.")} - {name}


GRAPH = {name: _imports(name, path) for name, path in MODULES.items()}


def _component(module: str) -> str:
    """A module's subpackage (``ersa.rfa`` for ``ersa.rfa.fitting``) or the module itself."""
    return ".".join(module.split(".")[:2])


def readme_layers(text: str) -> list[tuple[str, set[str]]]:
    """The README's "Package layout" table: (layer, its top-level ersa modules), top first.

    A module is a backticked ``ersa.x`` in the table's second column; the backticked
    names in parentheses after it are its submodules and are not layers' members.
    """
    section = text.split("## Package layout", 1)[1].split("\n## ", 1)[0]
    layers = []
    for line in section.splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if len(cells) < 3 or cells[0] in ("layer", "") or set(cells[0]) <= {"-"}:
            continue
        outside = re.sub(r"\([^)]*\)", "", cells[1])
        layers.append((cells[0], set(re.findall(r"`(ersa(?:\.\w+)?)`", outside))))
    return layers


LAYERS = readme_layers(README.read_text(encoding="utf-8"))
LAYER_OF = {module: i for i, (_, members) in enumerate(LAYERS) for module in members}
# The flat API (ersa/__init__.py) and `python -m ersa` sit above every layer: they only
# re-export and start the command line.
TOP = {"ersa", "ersa.__main__"}


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components with more than one node (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[list[str]] = []

    def visit(node: str) -> None:
        index[node] = low[node] = len(index)
        stack.append(node)
        on_stack.add(node)
        for nxt in graph.get(node, ()):
            if nxt not in index:
                visit(nxt)
                low[node] = min(low[node], low[nxt])
            elif nxt in on_stack:
                low[node] = min(low[node], index[nxt])
        if low[node] == index[node]:
            component = []
            while True:
                member = stack.pop()
                on_stack.discard(member)
                component.append(member)
                if member == node:
                    break
            if len(component) > 1:
                found.append(sorted(component))

    for node in sorted(graph):
        if node not in index:
            visit(node)
    return found


def test_the_graph_sees_deferred_type_checking_and_string_imports():
    # Independent expectations of the reader itself, on modules whose imports are known.
    assert "ersa.rfa.theodorsen" in GRAPH["ersa.config"]             # inside a function
    assert "ersa.rfa.fitting" in GRAPH["ersa.models.aerodata"]       # inside a function
    assert "ersa.controllers" in GRAPH["ersa"]                       # `from ersa import x`
    assert "ersa.rfa.fitting" in GRAPH["ersa.rfa"]                   # a lazy table's string
    source = "from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    from ersa.a import B\n"
    tree_imports = {n.module for n in ast.walk(ast.parse(source)) if isinstance(n, ast.ImportFrom)}
    assert "ersa.a" in tree_imports
    assert _named_module("ersa.rfa.fitting:fit_rfa") == "ersa.rfa.fitting"
    assert _named_module("see ersa.rfa.fitting") is None             # prose is no import
    assert _cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]
    assert _cycles({"a": {"b"}, "b": set()}) == []


def test_the_readme_table_is_read():
    table = ("## Package layout\n\n| layer | modules | job |\n|---|---|---|\n"
             "| low | `ersa.a` (`x`, `y`), `ersa.b` | j |\n| high | `ersa.c` | j |\n\n## Next\n")
    assert readme_layers(table) == [("low", {"ersa.a", "ersa.b"}), ("high", {"ersa.c"})]
    names = [name for name, _ in LAYERS]
    assert names[:2] == ["basics", "description"] and len(names) >= 5


def test_every_module_has_one_layer_in_the_readme():
    listed = [m for _, members in LAYERS for m in members]
    assert len(listed) == len(set(listed)), "a module in two layers of README.md"
    unplaced = {_component(m) for m in MODULES} - set(LAYER_OF) - TOP
    assert not unplaced, f"modules missing from README.md's Package layout: {sorted(unplaced)}"
    stale = set(LAYER_OF) - {_component(m) for m in MODULES}
    assert not stale, f"README.md's Package layout names modules that do not exist: {stale}"


def test_no_layer_imports_a_higher_one():
    wrong = sorted(
        f"{m} ({LAYERS[LAYER_OF[_component(m)]][0]}) -> {t} ({LAYERS[LAYER_OF[_component(t)]][0]})"
        for m, targets in GRAPH.items() if m not in TOP
        for t in targets if t not in TOP and LAYER_OF[_component(t)] > LAYER_OF[_component(m)])
    assert not wrong


def test_no_import_cycle_between_modules():
    assert _cycles(GRAPH) == []


def test_no_import_cycle_between_subpackages():
    components: dict[str, set[str]] = defaultdict(set)
    for module, targets in GRAPH.items():
        components[_component(module)].update(
            _component(t) for t in targets if _component(t) != _component(module))
    assert _cycles(dict(components)) == []


# Finer rules inside the README's layers.
DESCRIPTION = {"ersa.errors", "ersa.io", "ersa.numerics", "ersa.rfa", "ersa.actuator",
               "ersa.structure"}
MODELS = DESCRIPTION | {"ersa.config", "ersa.controllers", "ersa.models"}


@pytest.mark.parametrize(("layer", "allowed"), [
    ("ersa.rfa", DESCRIPTION),                               # rfa ↛ config
    ("ersa.config", DESCRIPTION),                            # config ↛ models, analyses
    ("ersa.structure", DESCRIPTION - {"ersa.rfa"}),          # the span's description
    ("ersa.controllers", DESCRIPTION | {"ersa.config", "ersa.paper"}),
    ("ersa.models", MODELS),                                 # models ↛ dampers
    ("ersa.dampers", MODELS | {"ersa.dampers"}),
    ("ersa.actuator", {"ersa.errors"}),
    ("ersa.errors", set()),
    ("ersa.numerics", set()),
])
def test_layers_import_only_below(layer, allowed):
    wrong = {f"{m} -> {t}" for m, targets in GRAPH.items() if _component(m) == layer
             for t in targets if _component(t) not in allowed | {layer}}
    assert not wrong


def test_nothing_below_the_cli_imports_it():
    users = {m for m, targets in GRAPH.items() if "ersa.cli" in targets}
    assert users <= TOP
def test_the_flat_api_is_complete_and_import_ersa_stays_light():
    import subprocess
    import sys

    for name in ersa.__all__:  # every advertised name resolves (the lazy ones on use)
        assert getattr(ersa, name) is not None
    assert ersa.critical_speed is __import__("ersa.flutter").flutter.critical_speed
    assert issubclass(ersa.InputError, ersa.ErsaError)
    heavy = ("control", "cvxpy", "matplotlib", "dask", "scipy.optimize")
    code = ("import sys, ersa; print(' '.join(m for m in " + repr(heavy)
            + " if m in sys.modules))")
    loaded = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                            check=True).stdout.split()
    assert loaded == []
