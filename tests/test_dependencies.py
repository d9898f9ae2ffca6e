"""Every package the code imports is declared in pyproject.toml.

The base install covers the library, scripts and rules; the test extra the tests.

A fresh install has only what pyproject.toml declares; a package that some other package of the
test extra happens to bring (scipy came with phiflow) hides an undeclared import from every
other test. This reads the imports from the source, so it fails however the environment was made.
"""

import ast
import importlib.metadata
import re
import sys
import tomllib

import pytest

from tests.conftest import REPO

OTHER_INTERPRETER_MODULES = {"bpy", "mathutils"}  # Blender's, for wildsmoke/io/blender_scene.py, run by Blender
SMK_IMPORT = re.compile(r"^\s*(?:from\s+([\w.]+)\s+import|import\s+([\w.]+))", re.M)


def _normalise(name: str) -> str:
    return re.sub(r"[-_.]+", "-", name).lower()


def _declared() -> tuple[set[str], set[str]]:
    project = tomllib.loads((REPO / "pyproject.toml").read_text())["project"]
    names = lambda specs: {_normalise(re.split(r"[<>=!~;\[ ]", spec, maxsplit=1)[0]) for spec in specs}  # noqa: E731
    return names(project["dependencies"]), names(project["optional-dependencies"]["test"])


def _imports(path) -> set[str]:
    """Top-level names of the absolute imports in a .py file (the whole tree, lazy imports too) or a .smk file."""
    text = path.read_text()
    if path.suffix == ".smk" or path.name == "Snakefile":
        return {(a or b).split(".")[0] for a, b in SMK_IMPORT.findall(text)}
    found = set()
    for node in ast.walk(ast.parse(text)):
        if isinstance(node, ast.Import):
            found |= {alias.name.split(".")[0] for alias in node.names}
        elif isinstance(node, ast.ImportFrom) and node.level == 0:
            found.add(node.module.split(".")[0])
    return found


def _local_modules() -> set[str]:
    """Modules of tests/ and bench/ that they import from each other by putting the folder on sys.path."""
    return {p.stem for folder in ("tests", "bench") for p in (REPO / folder).glob("*.py")}


def _undeclared(paths, allowed: set[str]) -> dict[str, str]:
    """{module: file} for third-party modules imported by ``paths`` whose distribution is not in ``allowed``."""
    distributions = importlib.metadata.packages_distributions()
    missing = {}
    for path in paths:
        for module in sorted(
            _imports(path)
            - set(sys.stdlib_module_names)
            - {"wildsmoke", "tests", "__future__"}
            - OTHER_INTERPRETER_MODULES
            - _local_modules()
        ):
            providers = {_normalise(d) for d in distributions.get(module, [])}
            if not providers & allowed:
                missing[module] = f"{path.relative_to(REPO)} (installed from: {sorted(providers) or 'nothing'})"
    return missing


def _workflow_files():
    return [
        *(REPO / "wildsmoke").rglob("*.py"),
        *(REPO / "scripts").glob("*.py"),
        *(REPO / "rules").glob("*.smk"),
        REPO / "Snakefile",
    ]


def test_the_library_scripts_and_rules_import_only_base_dependencies():
    base, _ = _declared()
    assert _undeclared(_workflow_files(), base) == {}


def test_the_tests_import_only_base_and_test_dependencies():
    base, test = _declared()
    assert _undeclared([*(REPO / "tests").glob("*.py"), *(REPO / "bench").glob("*.py")], base | test) == {}


@pytest.mark.parametrize(
    "source, module", [("import scipy.ndimage\n", "scipy"), ("def f():\n    from cv2 import imread\n", "cv2")]
)
def test_an_undeclared_import_is_caught(tmp_path, source, module):
    path = REPO / "tests" / f"_probe_{module}.py"  # under REPO: the report names files relative to it
    try:
        path.write_text(source)
        assert module in _undeclared([path], {"numpy"})
    finally:
        path.unlink()
