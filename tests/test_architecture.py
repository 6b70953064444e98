"""The import graph reads one way: infra below everything; scenes → inputs → analysis, the theory
beside them; the command line (app) on top, imported by nobody."""
import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
#: package → the project packages it may import (besides itself)
ALLOWED = {
    "infra": set(),
    "surfaceflow": {"infra"},
    "dem_cases": {"infra", "surfaceflow"},
    "liggghts_inputs": {"infra", "surfaceflow", "dem_cases"},
    "analysis": {"infra", "surfaceflow", "dem_cases", "liggghts_inputs"},
    "app": {"infra", "surfaceflow", "dem_cases", "liggghts_inputs", "analysis"},
}


def imported_packages(path: Path) -> set[str]:
    tree = ast.parse(path.read_text())
    names = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names |= {a.name.split(".")[0] for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            names.add(node.module.split(".")[0])
    return names & set(ALLOWED)


@pytest.mark.parametrize("package", sorted(ALLOWED))
def test_a_package_imports_only_what_lies_below_it(package):
    files = sorted((ROOT / package).rglob("*.py"))
    assert files
    for path in files:
        wrong = imported_packages(path) - ALLOWED[package] - {package}
        assert not wrong, f"{path.relative_to(ROOT)} imports {sorted(wrong)}"


def test_the_detector_sees_a_forbidden_import(tmp_path):
    bad = tmp_path / "m.py"
    bad.write_text("import numpy\nfrom app.cli import main\nfrom . import x\n")
    assert imported_packages(bad) == {"app"}
