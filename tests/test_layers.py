"""No import cycles: between modules, and between the children of every package.

Lazy imports (inside functions) and ``TYPE_CHECKING`` imports count: grimp reads them all.
The layers themselves (which package may import which) are import-linter contracts in
pyproject.toml (``[tool.importlinter]``, run by ``make lint``); this is the acyclicity part,
as a test, so ``make test`` catches a cycle too.
"""

from __future__ import annotations

import graphlib
from collections.abc import Iterator, Mapping, Set

import grimp
import pytest

ROOTS = ("controller", "server")


@pytest.fixture(scope="module")
def graph() -> grimp.ImportGraph:
    return grimp.build_graph(*ROOTS, cache_dir=None)


def cycle_in(edges: Mapping[str, Set[str]]) -> list[str] | None:
    """One cycle of the directed graph ``edges`` (node -> nodes it imports), or None."""
    try:
        graphlib.TopologicalSorter(edges).prepare()
    except graphlib.CycleError as err:
        return list(err.args[1])
    return None


def packages(graph: grimp.ImportGraph) -> Iterator[str]:
    """Every package (a module with children) under the roots, the roots included."""
    for module in sorted(graph.modules):
        if graph.find_children(module):
            yield module


def child_edges(graph: grimp.ImportGraph, package: str) -> dict[str, set[str]]:
    """Imports between the children of ``package``: child A -> child B when a module in A
    (A or one of its descendants) imports a module in B."""

    def child_of(module: str) -> str | None:
        if not module.startswith(package + "."):
            return None
        return package + "." + module[len(package) + 1 :].split(".")[0]

    edges: dict[str, set[str]] = {child: set() for child in graph.find_children(package)}
    for importer in graph.find_descendants(package):
        source = child_of(importer)
        for imported in graph.find_modules_directly_imported_by(importer):
            target = child_of(imported)
            if source is not None and target is not None and target != source:
                edges[source].add(target)
    return edges


def test_the_roots_are_the_sources_here(graph: grimp.ImportGraph) -> None:
    assert {"controller.cli", "controller.clock.pacer", "server.main"} <= graph.modules


def test_no_cycle_between_modules(graph: grimp.ImportGraph) -> None:
    edges = {m: graph.find_modules_directly_imported_by(m) for m in graph.modules}
    cycle = cycle_in(edges)
    assert cycle is None, f"import cycle between modules: {' -> '.join(cycle or [])}"


def test_no_cycle_between_the_children_of_any_package(graph: grimp.ImportGraph) -> None:
    cycles = {}
    for package in packages(graph):
        cycle = cycle_in(child_edges(graph, package))
        if cycle is not None:
            cycles[package] = " -> ".join(cycle)
    assert not cycles, f"import cycles between subpackages or modules of a package: {cycles}"


def test_a_cycle_is_found() -> None:
    assert cycle_in({"a": {"b"}, "b": {"c"}, "c": {"a"}}) is not None
    assert cycle_in({"a": {"b"}, "b": {"c"}, "c": set()}) is None
