"""The layering: the pure packages load without pxr (import-linter checks the imports
statically in CI; this checks what a real import loads)."""

import subprocess
import sys

PURE = [
    "motiongraph",
    "motiongraph.core.atomic",
    "motiongraph.core.errors",
    "motiongraph.core.hashing",
    "motiongraph.core.kernels",
    "motiongraph.core.mesh_edges",
    "motiongraph.core.metrics",
    "motiongraph.core.motion",
    "motiongraph.core.stage_data",
    "motiongraph.analysis",
    "motiongraph.analysis.graph",
    "motiongraph.analysis.segment",
    "motiongraph.analysis.transitions",
    "motiongraph.analysis.velocity",
    "motiongraph.scene",
    "motiongraph.synthesis.costs",
    "motiongraph.synthesis.masks",
    "motiongraph.synthesis.neighbours",
    "motiongraph.synthesis.passes",
    "motiongraph.synthesis.plans",
    "motiongraph.synthesis.playback",
    "motiongraph.synthesis.rate",
    "motiongraph.synthesis.search",
    "motiongraph.synthesis.synthesize",
]


def _loaded_pxr(modules: list[str]) -> list[str]:
    code = (
        "import importlib, sys\n"
        f"for name in {modules!r}:\n"
        "    importlib.import_module(name)\n"
        "print(' '.join(sorted(m for m in sys.modules if m == 'pxr' or m.startswith('pxr.'))))"
    )
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert result.returncode == 0, result.stderr
    return result.stdout.split()


def test_the_pure_packages_load_no_pxr():
    assert _loaded_pxr(PURE) == []


def test_the_usd_package_does_load_pxr():
    """The check above sees pxr when it is loaded."""
    assert "pxr.Plug" in _loaded_pxr(["motiongraph.usd"])


MAX_FUNCTION_LINES = 80


def test_no_function_in_src_is_over_80_lines():
    import ast
    from pathlib import Path

    package = Path(__file__).resolve().parent.parent / "src" / "motiongraph"
    long = []
    for file in sorted(package.rglob("*.py")):
        for node in ast.walk(ast.parse(file.read_text())):
            if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
                lines = node.end_lineno - node.lineno + 1
                name = f"{file.relative_to(package).as_posix()}:{node.name}"
                if lines > MAX_FUNCTION_LINES:
                    long.append(f"{name} ({lines} lines)")
    assert long == []


def test_no_module_imports_itself_through_others():
    """No import cycle between modules, counting imports made only for type checking: a
    cycle means two modules that cannot be read, or moved, one without the other."""
    import grimp

    graph = grimp.build_graph("motiongraph")
    cycles = []
    for module in sorted(graph.modules):
        for imported in sorted(graph.find_modules_directly_imported_by(module)):
            chain = graph.find_shortest_chain(importer=imported, imported=module)
            if chain is not None and imported not in graph.find_children(module):
                cycles.append(" -> ".join((module, *chain)))
    assert not cycles, "import cycles:\n" + "\n".join(cycles)
