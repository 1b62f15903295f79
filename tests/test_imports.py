"""The import graph of src/dpkit: no cycle between modules, and no stage package that
imports one built on top of it (lazy imports inside functions count too)."""

import ast
from pathlib import Path

SRC = Path(__file__).resolve().parents[1] / "src"

# Each top-level part of dpkit on a floor; a part may import only parts on lower floors.
FLOORS = {
    "config": 0, "provenance": 0, "seeding": 0, "stats": 0, "figures": 0,
    "envs": 1, "outputs": 1,      # outputs imports config (its DpkitError), so not on config's floor
    "data": 2,
    "record": 3, "policy": 3,
    "distill": 4, "adapt": 4, "engines": 4,   # engines: exported graphs of policy/'s models
    "factory": 5,                 # the one loader of any checkpoint
    "serve": 6,                   # the policy server (loads through factory) and RemotePolicy (eval uses it)
    "eval": 7,
    "report": 8, "results": 8,   # results: an experiment's results file, read off its evaluations
    "steps": 9,                   # names the steps' functions as strings, imports none of them
    "experiment": 10, "quickstart": 10,
    "cli": 11,
    "__main__": 12,
}


def module_name(path: Path) -> str:
    parts = list(path.relative_to(SRC).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def is_module(name: str) -> bool:
    base = SRC.joinpath(*name.split("."))
    return base.with_suffix(".py").is_file() or (base / "__init__.py").is_file()


def imports_of(path: Path) -> set[str]:
    """Every dpkit module that ``path`` imports, anywhere in it."""
    found = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            found.update(a.name for a in node.names if a.name.startswith("dpkit"))
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module and node.module.startswith("dpkit"):
            found.add(node.module)
            for a in node.names:        # ``from dpkit import seeding`` imports the module dpkit.seeding
                if is_module(f"{node.module}.{a.name}"):
                    found.add(f"{node.module}.{a.name}")
    return found - {"dpkit"}


def graph() -> dict[str, set[str]]:
    return {module_name(p): imports_of(p) for p in sorted((SRC / "dpkit").rglob("*.py"))}


def part(module: str) -> str:
    return module.split(".")[1]


def cycles(g: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components of more than one module (Tarjan)."""
    index, low, stack, on, out = {}, {}, [], set(), []

    def visit(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in g.get(v, ()):
            if w not in g:
                continue
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for v in g:
        if v not in index:
            visit(v)
    return out


def test_no_import_cycle():
    assert cycles(graph()) == []


def test_every_part_has_a_floor():
    parts = {part(m) for m in graph() if m != "dpkit"}
    assert parts <= set(FLOORS), f"give these a floor in FLOORS: {sorted(parts - set(FLOORS))}"


def test_no_part_imports_one_above_it():
    upward = sorted(f"{m} -> {t}" for m, targets in graph().items() if m != "dpkit" for t in targets
                    if part(t) != part(m) and FLOORS[part(t)] >= FLOORS[part(m)])
    assert upward == []


def test_the_checks_see_a_cycle_and_an_upward_import():
    assert cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]
    g = graph()
    assert "dpkit.factory" in g["dpkit.eval.workers"]            # lazy imports are seen
    assert "dpkit.seeding" in g["dpkit.policy.train"]            # and ``from dpkit import seeding``
