"""The layers of the project and the absence of import circles, read from the source (``ast``).

:data:`MODULE_MAP` is the map of the house: every module of the project falls under one of its entries
(the longest matching prefix), each with its layer.  A module may import its own layer and the layers
below, never a layer above; and the graph of imports between the project's modules (function-level
imports included) has no cycle.  A new module outside the map fails :func:`test_every_module_is_on_the_map`:
place it on purpose.
"""

from __future__ import annotations

import ast
import shutil
import subprocess
import sys
from pathlib import Path

import networkx as nx

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("dpp", "planners", "observers", "learners")

#: Module (or package prefix) -> (layer, what it holds).  Layers, bottom to top: 0 the core, 1 planners,
#: 2 observers, 3 learners, 4 the repeated game, 5 the interfaces to the outside (CLI, Gymnasium) and the
#: research studies run through the CLI.
MODULE_MAP: dict[str, tuple[int, str]] = {
    "dpp": (0, "the core package: re-exports of the core modules"),
    "dpp.errors": (0, "the domain exceptions"),
    "dpp.moves": (0, "the 8 moves and their costs"),
    "dpp.grid": (0, "MovingAI maps and .scen scenario files"),
    "dpp.problem": (0, "a problem: map, start, candidate goals, true goal"),
    "dpp.trajectory": (0, "a path of cells"),
    "dpp.domain": (0, "the domain interface (what the layers above need from a problem) and its registry"),
    "dpp.metrics": (0, "path cost, prefixes, last deceptive point, path spread"),
    "dpp.interfaces": (0, "Agent, Observer, Feedback: the protocol's types, shared by every layer"),
    "dpp.fileio": (0, "plain values, strict JSON, atomic writes, random states, content hashes of arrays"),
    "dpp.environment": (0, "the software and machine of a run (versions, torch's CPU capability, threads), for run headers"),
    "dpp.stats": (0, "confidence intervals (bootstrap, paired t, Wilson) and α-averaged beliefs"),
    "dpp.text": (0, "text tables folded to the terminal's width"),
    "dpp.drl": (0, "the shipped drl.GR benchmark"),
    "dpp.builtin_problems": (0, "built-in problems by name: generated, drl-N and its continuous drl-N-c"),
    "dpp.continuous": (0, "the continuous domain: closed obstacle squares, exact segment collision (Numba), the "
                          "visibility graph and geodesic cost-to-go (scipy Dijkstra), drl-N-c, point trajectories"),
    "dpp.graphs": (0, "the graph domain's core: weighted directed graphs (CSR), problems on them (graph_problem), node walks"),
    "dpp.suites": (0, "named suites of problems"),
    "dpp.roads": (0, "the shipped OpenStreetMap road networks, their problems road-NAME-K, the OSM XML reader"),
    "dpp.plotting": (0, "matplotlib drawing of maps and paths"),
    "dpp.data": (0, "the packaged data"),
    "planners": (1, "the one Dijkstra (Numba kernels, cost fields); honest, AM, DEAM, Masters-Sardina"),
    "planners.domains": (1, "the grid, continuous and graph implementations of dpp.domain.Domain, registered on import"),
    "observers": (2, "cost-based and learned observers, the pretrained-observer cache"),
    "observers.families": (2, "the learned observers' families (lstm, gru, transformer, memory, bayes): pretrain, load by family"),
    "observers.transformer": (2, "the transformer observer: a causal transformer encoder over the prefix"),
    "observers.memory": (2, "the memory observer: remembered routes matched to the prefix, pooled with a cost-based prior"),
    "observers.bayes": (2, "the online Bayesian cost-based observer: AM's recogniser with β and the goal prior refitted (MAP, Newton, a Numba pass) to every route seen"),
    "learners": (3, "discrete SAC, the naive adapter, DeMP, the anticipating agent"),
    "dpp.game": (4, "the repeated game: protocol, pirates, registry of agents, experiment runner, figures"),
    "dpp.game.palette": (4, "one colour per method, shared by every figure (Figure 5, diagnostics, pirates, M ablation)"),
    "dpp.game.names": (4, "the syntax of a name with settings, NAME:KEY=VALUE (methods and observers)"),
    "dpp.game.observers": (4, "the observers by name and the one function that builds an observer"),
    "dpp.game.experiment.spec": (4, "ExperimentSpec: what an experiment is, saved as its folder's experiment.json"),
    "dpp.game.frontier": (4, "the static deception-cost frontier: the domain's route library, planners' points, exact search (grid)"),
    "dpp.game.route_search": (4, "the exact search over every route within a budget on a grid (enumeration, dynamic programme)"),
    "dpp.game.plans": (4, "the reproduction plans (quick, paper): the experiments behind the paper's figures"),
    "dpp.game.observer_bundle": (4, "bundles of pretrained observers with their weight hashes; --observers-from checks them"),
    "dpp.envs": (5, "the Gymnasium environments dpp/DPP-v0 and dpp/RDPP-v0 (the optional extra gym)"),
    "dpp.cli": (5, "python -m dpp"),
    "dpp.studies": (5, "the research studies behind results/: python -m dpp study NAME"),
    "dpp.__main__": (5, "python -m dpp"),
}


def _entry(module: str) -> str | None:
    """The :data:`MODULE_MAP` entry ``module`` falls under (longest prefix; ``dpp`` itself only by its
    exact name, so that a new core module must be placed), or None."""
    parts = module.split(".")
    for k in range(len(parts), 0, -1):
        prefix = ".".join(parts[:k])
        if prefix in MODULE_MAP and (prefix != "dpp" or module == "dpp"):
            return prefix
    return None


def _layer(module: str) -> int:
    return MODULE_MAP[_entry(module)][0]


def _modules(root: Path = ROOT) -> dict[str, Path]:
    out = {}
    for pkg in PACKAGES:
        for path in (root / pkg).rglob("*.py"):
            rel = path.relative_to(root).with_suffix("")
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


def _graph(root: Path = ROOT) -> nx.DiGraph:
    mods = _modules(root)
    g = nx.DiGraph()
    g.add_nodes_from(mods)
    for m, p in mods.items():
        for dep in _imports(m, p, set(mods)):
            g.add_edge(m, dep)
    return g


def _upward(g: nx.DiGraph) -> list[tuple[str, str]]:
    """The edges of ``g`` from a lower layer into a higher one."""
    upward = [(a, b) for a, b in g.edges if _layer(b) > _layer(a) and not (a == "dpp" and b.startswith("dpp."))]
    # a package's __init__ re-exporting its own submodules is not an upward import
    return sorted((a, b) for a, b in upward if not b.startswith(a + "."))


def test_every_module_is_on_the_map():
    mods = _modules()
    assert len(mods) > 30  # the parser sees the project
    assert [m for m in mods if _entry(m) is None] == [], "place the new module in MODULE_MAP"
    assert [e for e in MODULE_MAP if not any(m == e or m.startswith(e + ".") for m in mods)] == []


def test_no_layer_imports_a_higher_one():
    g = _graph()
    assert g.number_of_nodes() > 30 and g.number_of_edges() > 50  # the parser sees the project
    assert _upward(g) == [], f"imports from a lower layer into a higher one: {_upward(g)}"


def test_there_is_no_import_circle():
    g = _graph()
    # a package __init__ -> its own submodule edge is how Python packages work; drop those before looking
    h = nx.DiGraph([(a, b) for a, b in g.edges if not b.startswith(a + ".")])
    cycles = list(nx.simple_cycles(h))
    assert cycles == [], f"import circles: {cycles[:5]}"


def test_the_checker_catches_an_upward_import(tmp_path):
    """The oracle itself: a copy of the project with planted upward imports (a module-level one in a new
    core module, a function-level one in a planner) is reported, edge by edge."""
    fake = tmp_path / "x.py"
    fake.write_text("from dpp.game.protocol import run_rdpp\nimport planners.fields\n")
    deps = _imports("dpp.metrics", fake, set(_modules()))
    assert deps == {"dpp.game.protocol", "planners.fields"}

    for pkg in PACKAGES:
        shutil.copytree(ROOT / pkg, tmp_path / pkg, ignore=shutil.ignore_patterns("__pycache__", "data"))
    MODULE_MAP["dpp.planted"] = (0, "a core module planted by this test")
    try:
        (tmp_path / "dpp" / "planted.py").write_text("from .game.protocol import run_rdpp\n")
        with open(tmp_path / "planners" / "am.py", "a") as fh:
            fh.write("\n\ndef _planted():\n    from learners.agents import NaiveAgent\n")
        assert _upward(_graph(tmp_path)) == [("dpp.planted", "dpp.game.protocol"), ("planners.am", "learners.agents")]
    finally:
        del MODULE_MAP["dpp.planted"]


def test_importing_the_core_loads_no_higher_layer():
    code = ("import sys, dpp, dpp.drl, dpp.builtin_problems, dpp.fileio, dpp.interfaces, dpp.suites; "
            "print(sorted(m for m in sys.modules if m.split('.')[0] in ('planners', 'observers', 'learners', 'torch')"
            " or m.startswith(('dpp.game', 'dpp.cli'))))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, cwd=ROOT)
    assert out.stdout.strip() == "[]"
