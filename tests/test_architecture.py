"""The module map's rules: no import cycles in bench/ (any import, in functions too, packages
included), none between its packages (dependencies point one way, docs/ARCHITECTURE.md), and no
library module imports the CLI layer."""

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PKG = ROOT / "bench"
LAYERS = ("bench", "dashboards", "protocols")   # the Python trees whose packages may not cycle
CLI_MODULES = {"bench.cli", "bench.cli_docs", "bench.__main__"}


def module_name(path: Path) -> str:
    rel = path.relative_to(ROOT).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def modules() -> dict[str, Path]:
    return {module_name(p): p for p in PKG.rglob("*.py")}


def _top_level_imports(tree: ast.Module):
    """Every import the module can execute, inside functions too (a lazy import still ties the
    two modules together); annotation-only imports under `if TYPE_CHECKING:` never run."""
    stack = [tree]
    while stack:
        node = stack.pop()
        if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test):
            continue
        if isinstance(node, (ast.Import, ast.ImportFrom)):
            yield node
        stack.extend(ast.iter_child_nodes(node))


def edges(mods: dict[str, Path]) -> dict[str, set[str]]:
    out = {m: set() for m in mods}
    for m, path in mods.items():
        tree = ast.parse(path.read_text())
        is_pkg = path.name == "__init__.py"
        for node in _top_level_imports(tree):
            if isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            else:
                base = node.module or ""
                if node.level:
                    anchor = m.split(".") if is_pkg else m.split(".")[:-1]
                    anchor = anchor[:len(anchor) - node.level + 1]
                    base = ".".join(anchor + ([base] if base else []))
                targets = [f"{base}.{a.name}" if f"{base}.{a.name}" in mods else base for a in node.names]
            for t in targets:
                # importing a.b.c runs a and a.b first
                parts = t.split(".")
                for i in range(1, len(parts) + 1):
                    dep = ".".join(parts[:i])
                    if dep in mods and dep != m and not m.startswith(dep + "."):
                        out[m].add(dep)
    return out


def find_cycle(graph):
    color, stack = {}, []

    def visit(n):
        color[n] = 1
        stack.append(n)
        for d in sorted(graph[n]):
            if color.get(d) == 1:
                return stack[stack.index(d):] + [d]
            if d not in color:
                found = visit(d)
                if found:
                    return found
        stack.pop()
        color[n] = 2
        return None

    for n in sorted(graph):
        if n not in color:
            found = visit(n)
            if found:
                return found
    return None


def test_no_import_cycles_in_bench():
    cycle = find_cycle(edges(modules()))
    assert cycle is None, " -> ".join(cycle)


def package_of(module: str) -> str:
    """The unit of the package map: a sub-package of bench (bench.loop), a module at bench's top
    (bench.run), or a tree of its own (dashboards, protocols)."""
    parts = module.split(".")
    return ".".join(parts[:2]) if parts[0] == "bench" else parts[0]


def package_edges(graph: dict[str, set[str]]) -> dict[str, set[str]]:
    out: dict[str, set[str]] = {}
    for m, deps in graph.items():
        a = package_of(m)
        out.setdefault(a, set())
        for d in deps:
            if d in graph and package_of(d) != a:
                out[a].add(package_of(d))
    return out


def test_no_import_cycles_between_packages():
    """bench.loop does not reach bench.record nor dashboards (bench.run composes them), the
    archive's drawing is bench.drawing (not the dashboards'), and the faults and the sensors
    share bench.signals: a package depends on the ones below it only."""
    mods = {module_name(p): p for d in LAYERS for p in (ROOT / d).rglob("*.py")}
    cycle = find_cycle(package_edges(edges(mods)))
    assert cycle is None, " -> ".join(cycle)


def test_the_package_map_joins_a_packages_modules():
    graph = {"bench.loop.engine": {"bench.record.recorder"}, "bench.record.recorder": set(),
             "bench.record.schemas": {"bench.loop.schema"}, "bench.loop.schema": set()}
    assert find_cycle(package_edges(graph)) == ["bench.loop", "bench.record", "bench.loop"]
    graph["bench.loop.engine"] = set()
    assert find_cycle(package_edges(graph)) is None


def test_no_library_module_imports_the_cli():
    mods = modules()
    offenders = []
    for m, path in mods.items():
        if m in CLI_MODULES or m.endswith("_cli") or m.endswith(".cli"):
            continue
        for node in ast.walk(ast.parse(path.read_text())):
            names = [a.name for a in node.names] if isinstance(node, ast.Import) else \
                [node.module or ""] if isinstance(node, ast.ImportFrom) else []
            if any(n == "bench.cli" or n.startswith("bench.cli.") for n in names):
                offenders.append(m)
    assert not offenders, offenders


def test_the_checker_finds_a_cycle():
    assert find_cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a", "b", "c", "a"]
    assert find_cycle({"a": {"b"}, "b": set()}) is None
