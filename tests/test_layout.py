"""The library core never imports the paper's apparatus or the tools built around it."""

import ast
import re
import subprocess
import sys
from pathlib import Path

SRC = Path(__file__).resolve().parents[1] / "src" / "hocbf"
CORE = ("core", "filters", "qp", "sim")
OUTSIDE = ("hocbf.paper", "hocbf.studies", "hocbf.bench", "hocbf.plotting", "hocbf.gym")


def _imports(path: Path) -> set[str]:
    """Dotted modules ``path`` imports, ``from a import b`` counted as ``a`` and ``a.b``."""
    names = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module:
            names.add(node.module)
            names.update(f"{node.module}.{alias.name}" for alias in node.names)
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


# The library's drivers (study engine, C export, loops) know nothing of the paper: its
# families come in through the entry point users use, its export filters from the CLI.
APART = ("studies", "export", "sim")


def test_no_driver_module_imports_the_paper():
    offenders = [
        f"{path.relative_to(SRC)} imports {name}"
        for package in APART
        for path in sorted((SRC / package).rglob("*.py"))
        for name in _imports(path)
        if name == "hocbf.paper" or name.startswith("hocbf.paper.")
    ]
    assert offenders == []


def test_the_paper_families_are_registered_by_entry_point_only():
    import tomllib

    project = tomllib.loads((SRC.parents[1] / "pyproject.toml").read_text())["project"]
    families = project["entry-points"]["hocbf.families"]
    assert families == {
        "arm": "hocbf.paper.families:ARM",
        "point_mass": "hocbf.paper.families:POINT_MASS",
        "stress_speed_bound": "hocbf.paper.stress:SPEED_BOUND",
        "stress_obstacle": "hocbf.paper.stress:OBSTACLE",
        "stress_authority_arm": "hocbf.paper.authority:ARM",
        "stress_authority_point_mass": "hocbf.paper.authority:POINT_MASS",
    }
    registry = (SRC / "studies" / "registry.py").read_text()
    assert '"arm"' not in registry and "FAMILIES" not in registry


def test_no_test_harness_ships_in_the_package():
    harnesses = ("bad_inputs", "fuzz_", "poly_systems", "reference_", "oracle")
    shipped = [
        str(path.relative_to(SRC))
        for path in sorted(SRC.rglob("*.py"))
        if path.stem.startswith(harnesses)
    ]
    assert shipped == []


def test_every_bench_module_is_run_by_hocbf_bench():
    """bench/ holds what `hocbf bench` runs: each module is imported by another module of
    the package; a stand-alone benchmark script belongs to the checkout's benchmarks/."""
    imported = {
        name for path in SRC.rglob("*.py") for name in _imports(path)
    }  # fmt: skip
    alone = [
        f"bench/{path.name}"
        for path in sorted((SRC / "bench").glob("*.py"))
        if path.stem != "__init__" and f"hocbf.bench.{path.stem}" not in imported
    ]
    assert alone == []


def test_process_pools_and_progress_bars_live_in_studies():
    """One process pool (studies/backends.py) and one progress bar (studies/progress.py):
    a sweep elsewhere runs as a study, not on a pool or a rate/ETA display of its own."""
    offenders = []
    for path in sorted(SRC.rglob("*.py")):
        where = path.relative_to(SRC)
        if where.parts[0] == "studies":
            continue
        tree = ast.parse(path.read_text())
        offenders += [
            f"{where} imports {name}"
            for name in _imports(path)
            if name.split(".")[0] in ("concurrent", "multiprocessing")
        ]
        for node in ast.walk(tree):
            if isinstance(node, ast.ClassDef) and "progress" in node.name.lower():
                offenders.append(f"{where} defines {node.name}")
            text = node.value if isinstance(node, ast.Constant) else None
            if isinstance(text, str) and re.search(r"\bETA\b", text):
                offenders.append(f"{where} writes an ETA")
    assert offenders == []


def _definitions(name: str) -> list[str]:
    return [
        str(path.relative_to(SRC))
        for path in sorted(SRC.rglob("*.py"))
        for node in ast.walk(ast.parse(path.read_text()))
        if isinstance(node, (ast.FunctionDef, ast.ClassDef)) and node.name == name
    ]


def test_loop_pieces_are_stated_once():
    # one per-step info table, one input check, one CasADi name helper
    assert _definitions("InfoTable") == ["sim/info_table.py"]
    assert _definitions("checked_input") == ["sim/loop_step.py"]
    assert _definitions("_checked_input") == []
    assert _definitions("function_name") == ["core/system.py"]
