"""The import graph reads one way: surfaceflow.infra below everything; the theory (the rest of
surfaceflow) on it; scenes → inputs → analysis above the theory; the command line (surfaceflow.cli) on
top, imported by nobody but ``surfaceflow/__main__.py``. Inside analysis the rooms read one way too, over
the shared ``analysis.criteria``, ``analysis.records``, ``analysis.study_records`` and ``analysis.markdown``. The distribution installs only the four
top-level packages."""
import ast
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
#: the four top-level packages a ``pip install`` puts into site-packages
TOP_LEVEL = {"surfaceflow", "dem_cases", "liggghts_inputs", "analysis"}
INFRA, THEORY, CLI = "surfaceflow.infra", "surfaceflow", "surfaceflow.cli"
#: layer → the layers of ours it may import (besides itself)
ALLOWED = {
    INFRA: set(),
    THEORY: {INFRA},
    "dem_cases": {INFRA, THEORY},
    "liggghts_inputs": {INFRA, THEORY, "dem_cases"},
    "analysis": {INFRA, THEORY, "dem_cases", "liggghts_inputs"},
    CLI: {INFRA, THEORY, "dem_cases", "liggghts_inputs", "analysis"},
}
#: the rooms of analysis, lowest first: a room imports only the rooms before it (and the shared modules)
ROOMS = ["analysis.particles", "analysis.profiles", "analysis.judging", "analysis.campaigns", "analysis.studies",
         "analysis.pipeline", "analysis.cost"]
#: the modules of analysis every room may import; they import no room
SHARED = {"analysis.criteria", "analysis.markdown", "analysis.records", "analysis.study_records"}
#: what surfaceflow.infra may import besides the standard library
INFRA_THIRD_PARTY = {"numpy", "scipy", "h5py", "matplotlib"}


def layer_of(module: str) -> str | None:
    """The layer of a dotted module name, or None for a module not ours."""
    parts = module.split(".")
    if parts[0] not in TOP_LEVEL:
        return None
    if parts[0] == "surfaceflow" and len(parts) > 1 and f"surfaceflow.{parts[1]}" in (INFRA, CLI):
        return f"surfaceflow.{parts[1]}"
    return parts[0]


def room_of(module: str) -> str | None:
    """The room of analysis a dotted module name lies in: one of ``ROOMS``, ``"shared"`` for the shared
    modules, ``"analysis"`` for the package itself, None outside analysis."""
    parts = module.split(".")
    if parts[0] != "analysis":
        return None
    head = ".".join(parts[:2])
    return head if head in ROOMS else "shared" if head in SHARED else "analysis"


def module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def layer_of_file(path: Path) -> str:
    """``surfaceflow/__main__.py`` is the command line's entry point; every other file is its module's layer."""
    name = module_name(path)
    return CLI if name == "surfaceflow.__main__" else layer_of(name)


def imported_modules(path: Path, name: str = "") -> set[str]:
    """Every module ``path`` imports, relative imports resolved against ``name`` (its dotted name);
    ``from package import name`` counts as importing ``package.name``."""
    package = name.split(".") if path.name == "__init__.py" else name.split(".")[:-1]
    modules = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            modules |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom):
            base = ".".join(package[:len(package) - node.level + 1] + ([node.module] if node.module else [])) \
                if node.level else node.module
            modules |= {f"{base}.{a.name}" for a in node.names}
    return modules


def imported_layers(path: Path, name: str = "") -> set[str]:
    return {layer for layer in map(layer_of, imported_modules(path, name)) if layer is not None}


def project_files() -> list[Path]:
    return sorted(p for top in TOP_LEVEL for p in (ROOT / top).rglob("*.py"))


@pytest.mark.parametrize("layer", sorted(ALLOWED))
def test_a_layer_imports_only_what_lies_below_it(layer):
    files = [p for p in project_files() if layer_of_file(p) == layer]
    assert files
    for path in files:
        wrong = imported_layers(path, module_name(path)) - ALLOWED[layer] - {layer}
        assert not wrong, f"{path.relative_to(ROOT)} imports {sorted(wrong)}"


def analysis_files(room: str) -> list[Path]:
    return [p for p in sorted((ROOT / "analysis").rglob("*.py")) if room_of(module_name(p)) == room]


@pytest.mark.parametrize("room", ROOMS)
def test_a_room_of_analysis_imports_only_the_rooms_below_it(room):
    below = set(ROOMS[:ROOMS.index(room)]) | {"shared"}
    files = analysis_files(room)
    assert files
    for path in files:
        rooms = {r for r in map(room_of, imported_modules(path, module_name(path))) if r is not None}
        wrong = rooms - below - {room}
        assert not wrong, f"{path.relative_to(ROOT)} imports {sorted(wrong)}"


def test_the_shared_modules_and_the_package_import_no_room():
    for path in analysis_files("shared") + analysis_files("analysis"):
        rooms = {r for r in map(room_of, imported_modules(path, module_name(path))) if r is not None}
        assert rooms <= {"shared"}, f"{path.relative_to(ROOT)} imports {sorted(rooms)}"
    # every module of analysis lies in a room or is shared
    assert [p.name for p in analysis_files("analysis")] == ["__init__.py"]
    # importing the package imports none of its modules
    out = subprocess.run([sys.executable, "-c", "import sys, analysis; print(sorted(m for m in sys.modules "
                          "if m.startswith('analysis.')))"], capture_output=True, text=True, cwd=ROOT)
    assert out.returncode == 0 and out.stdout.strip() == "[]", out.stdout + out.stderr


def test_no_private_name_crosses_a_room():
    for path in sorted((ROOT / "analysis").rglob("*.py")):
        name = module_name(path)
        package = name.split(".") if path.name == "__init__.py" else name.split(".")[:-1]
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom):
                base = ".".join(package[:len(package) - node.level + 1] + ([node.module] if node.module else [])) \
                    if node.level else node.module
                private = [a.name for a in node.names if a.name.startswith("_")]
                assert not private or room_of(base) == room_of(name), \
                    f"{path.relative_to(ROOT)} imports {private} from {base}"


def test_the_detector_sees_a_room_importing_upwards(tmp_path):
    bad = tmp_path / "m.py"
    bad.write_text("from ..pipeline.verify import verify\nfrom .observables import measure\nfrom ..records import Parameter\n")
    modules = imported_modules(bad, "analysis.profiles.m")
    assert {room_of(m) for m in modules} == {"analysis.pipeline", "analysis.profiles", "shared"}
    assert room_of("analysis") == "analysis" and room_of("numpy") is None


def test_the_command_line_is_imported_only_by_the_entry_point():
    importers = [p.relative_to(ROOT).as_posix() for p in project_files() if layer_of_file(p) != CLI
                 and CLI in imported_layers(p, module_name(p))]
    assert importers == []
    assert CLI in imported_layers(ROOT / "surfaceflow" / "__main__.py", "surfaceflow.__main__")


def test_infra_imports_only_the_standard_library_and_the_numerical_stack():
    files = [p for p in project_files() if layer_of_file(p) == INFRA]
    for path in files:
        outside = {m.split(".")[0] for m in imported_modules(path, module_name(path)) if layer_of(m) is None}
        wrong = outside - INFRA_THIRD_PARTY - set(sys.stdlib_module_names) - {"__future__"}
        assert not wrong, f"{path.relative_to(ROOT)} imports {sorted(wrong)}"


def test_the_detector_sees_a_forbidden_import(tmp_path):
    bad = tmp_path / "m.py"
    bad.write_text("import numpy\nfrom surfaceflow.cli import main\nfrom . import x\nimport analysis.particles.store\n"
                   "from surfaceflow import infra, figures\n")
    assert imported_layers(bad, "surfaceflow.m") == {CLI, THEORY, INFRA, "analysis"}
    package = tmp_path / "__init__.py"
    package.write_text("from .infra.errors import InputError\nfrom .cli import main\n")
    assert imported_layers(package, "surfaceflow") == {INFRA, CLI}
    up = tmp_path / "m.py"
    up.write_text("from . import files\nfrom ..cli import main\n")
    assert imported_layers(up, "surfaceflow.infra.m") == {INFRA, CLI}


def test_the_distribution_declares_only_the_four_top_level_packages():
    config = tomllib.loads((ROOT / "pyproject.toml").read_text())
    packages = config["tool"]["setuptools"]["packages"]
    assert {p.split(".")[0] for p in packages} <= TOP_LEVEL, packages
    assert set(config["tool"]["ruff"]["lint"]["isort"]["known-first-party"]) <= TOP_LEVEL
    # every package directory with an __init__.py is declared, so none is left out of the wheel
    found = {module_name(p) for p in project_files() if p.name == "__init__.py"}
    assert found == set(packages)
    assert config["project"]["scripts"]["surfaceflow"] == "surfaceflow.cli:main"


@pytest.mark.parametrize("first", sorted(TOP_LEVEL | {INFRA, CLI}))
def test_the_packages_import_in_any_order(first):
    others = ", ".join(sorted(TOP_LEVEL - {first}))
    out = subprocess.run([sys.executable, "-c", f"import {first}; import {others}"], capture_output=True, text=True,
                         cwd=ROOT)
    assert out.returncode == 0, out.stderr
