"""The package's tree shows its stages: every import points down them (import-linter's
contracts in ``pyproject.toml``), and the library reads no benchmark files."""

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
