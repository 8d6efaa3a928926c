"""No import cycle among the modules of planner, birm_logs and cli (grimp's graph, which
import-linter builds too; the layers themselves are the contracts in pyproject.toml)."""

from __future__ import annotations

import grimp

PACKAGES = ("planner", "birm_logs", "cli")


def import_cycles(graph: grimp.ImportGraph) -> list[list[str]]:
    """One shortest cycle through each import that closes one: `a` imports `b`, and a chain of
    imports leads from `b` back to `a`. Function-level and TYPE_CHECKING imports count too."""
    cycles: list[list[str]] = []
    for importer in sorted(graph.modules):
        for imported in sorted(graph.find_modules_directly_imported_by(importer)):
            back = graph.find_shortest_chain(importer=imported, imported=importer)
            if back is not None:
                cycles.append([importer, *back])
    return cycles


def test_the_packages_have_no_import_cycle() -> None:
    graph = grimp.build_graph(*PACKAGES, cache_dir=None)
    assert len(graph.modules) > 50  # the packages were found, not an empty graph
    assert import_cycles(graph) == []


def test_a_cycle_is_found() -> None:
    graph = grimp.ImportGraph()
    for a, b in [("p.a", "p.b"), ("p.b", "p.c"), ("p.c", "p.a"), ("p.c", "p.d")]:
        graph.add_import(importer=a, imported=b)
    assert ["p.a", "p.b", "p.c", "p.a"] in import_cycles(graph)
    graph.remove_import(importer="p.c", imported="p.a")
    assert import_cycles(graph) == []
