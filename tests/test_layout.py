"""The package's import structure: the benchmark modules import one another in one direction
(no cycle, counting imports inside functions), nothing imports the repository-only folders, and
`sar_pz` uses only the public API of `informants` (the names `informants/__init__.py` exports)."""

from __future__ import annotations

import ast
from pathlib import Path

import informants

ROOT = Path(__file__).resolve().parent.parent
PACKAGE = ROOT / "sar_pz"


def imports_of(path: Path) -> list[tuple[str, list[str]]]:
    """Every import in `path`, at any depth: (module, names imported from it)."""
    out = []
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            out += [(a.name, []) for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            out.append((node.module, [a.name for a in node.names]))
    return out


def module_name(path: Path) -> str:
    parts = path.relative_to(ROOT).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def test_benchmark_modules_import_in_one_direction():
    bench = {module_name(p): p for p in (PACKAGE / "bench").glob("*.py")}
    graph = {}
    for name, path in bench.items():
        deps = set()
        for module, names in imports_of(path):
            if module in bench:
                deps.add(module)
            deps |= {f"{module}.{n}" for n in names if f"{module}.{n}" in bench}
        graph[name] = deps - {name, "sar_pz.bench"}
    done: set[str] = set()

    def visit(node: str, stack: tuple[str, ...]) -> None:
        assert node not in stack, f"import cycle: {' -> '.join(stack + (node,))}"
        if node not in done:
            for dep in graph[node]:
                visit(dep, stack + (node,))
            done.add(node)

    for node in graph:
        visit(node, ())
    assert "sar_pz.bench.paper" in graph["sar_pz.bench.scale"]  # the graph is real, not empty


def test_package_imports_no_repository_folder_and_only_public_informants():
    public = set(informants.__all__)
    for path in PACKAGE.rglob("*.py"):
        for module, names in imports_of(path):
            top = module.split(".")[0]
            assert top not in ("benchmarks", "baselines", "tests", "examples"), f"{path}: imports {module}"
            if top == "informants":
                assert module == "informants" and set(names) <= public, f"{path}: imports {module} {names}"
