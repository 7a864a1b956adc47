"""The layering and the code's shape: the pure packages load without pxr (import-linter
checks the imports statically in CI; this checks what a real import loads), no import
cycles, and no module or function too long to read at once."""

import subprocess
import sys
from pathlib import Path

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


MAX_FUNCTION_LINES = 60
MAX_MODULE_LINES = 500
PACKAGE = Path(__file__).resolve().parent.parent / "src" / "motiongraph"


def test_no_function_in_src_is_over_60_lines():
    import ast

    long = []
    for file in sorted(PACKAGE.rglob("*.py")):
        for node in ast.walk(ast.parse(file.read_text())):
            if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
                lines = node.end_lineno - node.lineno + 1
                name = f"{file.relative_to(PACKAGE).as_posix()}:{node.name}"
                if lines > MAX_FUNCTION_LINES:
                    long.append(f"{name} ({lines} lines)")
    assert long == []


def test_no_module_in_src_is_over_500_lines():
    long = [
        f"{file.relative_to(PACKAGE).as_posix()} ({lines} lines)"
        for file in sorted(PACKAGE.rglob("*.py"))
        if (lines := len(file.read_text().splitlines())) > MAX_MODULE_LINES
    ]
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
