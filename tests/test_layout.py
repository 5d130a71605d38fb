"""The library core never imports the paper's apparatus or the tools built around it."""

import ast
import subprocess
import sys
from pathlib import Path

SRC = Path(__file__).resolve().parents[1] / "src" / "hocbf"
CORE = ("core", "filters", "qp", "sim")
OUTSIDE = ("hocbf.paper", "hocbf.studies", "hocbf.bench", "hocbf.plotting", "hocbf.gym")


def _imports(path: Path) -> set[str]:
    names = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module:
            names.add(node.module)
    return names


def test_no_core_module_names_an_outside_package():
    offenders = [
        f"{path.relative_to(SRC)} imports {name}"
        for package in CORE
        for path in sorted((SRC / package).rglob("*.py"))
        for name in _imports(path)
        if name.startswith(OUTSIDE)
    ]
    assert offenders == []


def test_importing_the_core_loads_none_of_them():
    code = (
        "import sys, hocbf.core, hocbf.filters.feasibility_filter, hocbf.filters.type2_filter, "
        "hocbf.sim.rollout, hocbf.sim.simulate, hocbf.qp\n"
        f"print(sorted(m for m in sys.modules if m.startswith({OUTSIDE!r})))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"
