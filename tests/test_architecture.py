"""Calls point downward only: the import contracts in pyproject.toml ([tool.importlinter]) hold,
and no module of `joshua` imports itself back through another (docs/architecture.md).

Both read the source statically (grimp parses it; nothing is imported), so this runs in about a
second and needs neither ROS 2 nor JAX.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import grimp

REPO_ROOT = Path(__file__).resolve().parents[1]


def test_import_contracts_hold():
    """Every contract in [tool.importlinter]; a failure prints import-linter's report, naming each
    import that breaks a contract and its line."""
    lint_imports = Path(sys.executable).with_name("lint-imports")
    env = {**os.environ, "PYTHONPATH": str(REPO_ROOT), "NO_COLOR": "1"}
    result = subprocess.run(
        [str(lint_imports), "--no-cache"], cwd=REPO_ROOT, env=env, capture_output=True, text=True, timeout=120
    )
    assert result.returncode == 0, (
        "import contracts broken (docs/architecture.md says which layer may import which):\n"
        + result.stdout + result.stderr
    )


def _cycles(graph: grimp.ImportGraph) -> list[list[str]]:
    """Strongly connected components of more than one module (Tarjan, iterative)."""
    edges = {m: sorted(graph.find_modules_directly_imported_by(m)) for m in graph.modules}
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found = []
    for root in sorted(edges):
        if root in index:
            continue
        work = [(root, 0)]
        while work:
            node, i = work.pop()
            if i == 0:
                index[node] = low[node] = len(index)
                stack.append(node)
                on_stack.add(node)
            if i < len(edges[node]):
                work.append((node, i + 1))
                nxt = edges[node][i]
                if nxt not in index:
                    work.append((nxt, 0))
                elif nxt in on_stack:
                    low[node] = min(low[node], index[nxt])
                continue
            if work:
                parent = work[-1][0]
                low[parent] = min(low[parent], low[node])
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
    return found


def test_no_import_cycles_between_modules():
    """Module-level cycles, a package's `__init__` and its own submodules included (the
    acyclic_siblings contract compares siblings only). Lazy imports inside functions count."""
    graph = grimp.build_graph("joshua", cache_dir=None)
    cycles = _cycles(graph)
    report = []
    for component in cycles:
        members = set(component)
        for importer in component:
            for imported in sorted(graph.find_modules_directly_imported_by(importer) & members):
                lines = [d["line_number"] for d in graph.get_import_details(importer=importer, imported=imported)]
                report.append(f"  {importer} -> {imported} (line {', '.join(map(str, lines))})")
    assert not cycles, "import cycles inside joshua:\n" + "\n".join(report)
