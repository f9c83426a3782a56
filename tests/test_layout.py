"""The package's tree shows its stages: every import points down them (import-linter's
contracts in ``pyproject.toml``), the code passes the linter, and the library reads no
benchmark files."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

from topicutils.utils.paths import PROJECT_ROOT

PACKAGE = PROJECT_ROOT / "topicutils"


def test_every_import_points_down_the_stages():
    linter = Path(sys.executable).with_name("lint-imports")
    done = subprocess.run([str(linter), "--config", str(PROJECT_ROOT / "pyproject.toml")], cwd=PROJECT_ROOT,
                          capture_output=True, text=True)
    assert done.returncode == 0, done.stdout + done.stderr
    assert "0 broken" in done.stdout


def test_the_code_passes_the_linter():
    """ruff, with the settings of ``pyproject.toml``, over the package, notebooks, tests and benchmarks."""
    linter = Path(sys.executable).with_name("ruff")
    done = subprocess.run([str(linter), "check", "--no-cache", "."], cwd=PROJECT_ROOT, capture_output=True, text=True)
    assert done.returncode == 0, done.stdout + done.stderr


def test_a_stage_is_a_folder_whose_docstring_says_what_it_may_import():
    stages = [p for p in PACKAGE.iterdir() if p.is_dir() and (p / "__init__.py").is_file()]
    loose = sorted(p.name for p in PACKAGE.glob("*.py") if p.name not in {"__init__.py", "__main__.py", "cli.py"})
    assert not loose, f"modules outside every stage: {loose}"
    for stage in stages:
        docstring = ast.get_docstring(ast.parse((stage / "__init__.py").read_text())) or ""
        assert "May import" in docstring or "may import" in docstring, f"{stage.name}/__init__.py does not say what it may import"


def test_the_library_reads_no_benchmark_files():
    """Records the book shows are found through :func:`topicutils.utils.paths.records_dir`."""
    for path in PACKAGE.rglob("*.py"):
        tree = ast.parse(path.read_text())
        docstrings = {id(n.body[0].value) for n in ast.walk(tree)
                      if isinstance(getattr(n, "body", None), list) and n.body and isinstance(n.body[0], ast.Expr)}
        for node in ast.walk(tree):
            if isinstance(node, ast.Constant) and isinstance(node.value, str) and id(node) not in docstrings:
                path_literal = node.value == "benchmarks" or node.value.startswith("benchmarks/")
                assert not path_literal or path.name == "paths.py", f"{path}: reads {node.value!r}"


def test_the_project_declares_every_package_it_imports():
    import tomllib

    #: import name -> distribution name, where they differ
    distributions = {"sklearn": "scikit-learn", "imblearn": "imbalanced-learn", "myst_nb": "myst-nb"}
    imported = set()
    for path in PACKAGE.rglob("*.py"):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Import):
                imported |= {alias.name.split(".")[0] for alias in node.names}
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                imported.add(node.module.split(".")[0])
    third_party = {distributions.get(m, m) for m in imported - set(sys.stdlib_module_names) - {"topicutils"}}
    project = tomllib.loads((PROJECT_ROOT / "pyproject.toml").read_text())["project"]
    declared = set(project["dependencies"])
    optional = {d for extra in project.get("optional-dependencies", {}).values() for d in extra}
    assert third_party == declared | optional and not declared & optional
    pinned = {line.split("==")[0].lower() for line in (PROJECT_ROOT / "requirements.txt").read_text().splitlines()
              if "==" in line and not line.startswith("#")}
    assert {d.lower() for d in declared} <= pinned
