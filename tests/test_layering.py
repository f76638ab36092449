"""The layers of the project and the absence of import circles, read from the source (``ast``).

Layers, bottom to top: the ``dpp`` core (maps, problems, trajectories, metrics, errors, built-in problems, the
packaged benchmark) < ``planners`` < ``observers`` < ``learners`` < ``dpp.game`` (the repeated game) <
``dpp.cli``.  A module may import its own layer and the layers below, never a layer above; and the
graph of imports between the project's modules (function-level imports included) has no cycle.
"""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import networkx as nx

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("dpp", "planners", "observers", "learners")


def _layer(module: str) -> int:
    if module.startswith(("dpp.cli", "dpp.__main__")):
        return 5
    if module.startswith("dpp.game"):
        return 4
    return {"dpp": 0, "planners": 1, "observers": 2, "learners": 3}[module.split(".")[0]]


def _modules() -> dict[str, Path]:
    out = {}
    for pkg in PACKAGES:
        for path in (ROOT / pkg).rglob("*.py"):
            rel = path.relative_to(ROOT).with_suffix("")
            parts = list(rel.parts)
            if parts[-1] == "__init__":
                parts = parts[:-1]
            out[".".join(parts)] = path
    return out


def _imports(module: str, path: Path, known: set[str]) -> set[str]:
    """Project modules imported anywhere in ``path`` (resolved to the longest known module name)."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    is_pkg = path.name == "__init__.py"
    found = set()
    for node in ast.walk(tree):
        names = []
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                pkg = module.split(".") if is_pkg else module.split(".")[:-1]
                pkg = pkg[: len(pkg) - (node.level - 1)]
                base = ".".join(pkg + ([base] if base else []))
            names = [f"{base}.{a.name}" for a in node.names] + [base]
        for name in names:
            parts = name.split(".")
            for k in range(len(parts), 0, -1):
                cand = ".".join(parts[:k])
                if cand in known:
                    if cand != module:
                        found.add(cand)
                    break
    return found


def _graph() -> nx.DiGraph:
    mods = _modules()
    g = nx.DiGraph()
    g.add_nodes_from(mods)
    for m, p in mods.items():
        for dep in _imports(m, p, set(mods)):
            g.add_edge(m, dep)
    return g


def test_no_layer_imports_a_higher_one():
    g = _graph()
    assert g.number_of_nodes() > 30 and g.number_of_edges() > 50  # the parser sees the project
    upward = [(a, b) for a, b in g.edges if _layer(b) > _layer(a) and not (a == "dpp" and b.startswith("dpp."))]
    # a package's __init__ re-exporting its own submodules is not an upward import
    upward = [(a, b) for a, b in upward if not b.startswith(a + ".")]
    assert upward == [], f"imports from a lower layer into a higher one: {upward}"


def test_there_is_no_import_circle():
    g = _graph()
    # a package __init__ -> its own submodule edge is how Python packages work; drop those before looking
    h = nx.DiGraph([(a, b) for a, b in g.edges if not b.startswith(a + ".")])
    cycles = list(nx.simple_cycles(h))
    assert cycles == [], f"import circles: {cycles[:5]}"


def test_the_checker_catches_an_upward_import(tmp_path):
    """The oracle itself: a core module importing dpp.game is reported."""
    fake = tmp_path / "x.py"
    fake.write_text("from dpp.game.protocol import run_rdpp\nimport planners.fields\n")
    known = set(_modules())
    deps = _imports("dpp.metrics", fake, known)
    assert deps == {"dpp.game.protocol", "planners.fields"}
    assert any(_layer(d) > _layer("dpp.metrics") for d in deps)


def test_importing_the_core_loads_no_higher_layer():
    code = ("import sys, dpp, dpp.drl, dpp.builtin_problems; "
            "print(sorted(m for m in sys.modules if m.split('.')[0] in ('planners', 'observers', 'learners', 'torch')"
            " or m.startswith(('dpp.game', 'dpp.cli'))))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, cwd=ROOT)
    assert out.stdout.strip() == "[]"
