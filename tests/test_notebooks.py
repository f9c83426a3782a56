"""The book's notebooks: their shape (checked statically) and a real quick run of each
through papermill, checking the numbers it recorded."""

from __future__ import annotations

import ast

import jupytext
import pytest

from topicutils import results
from topicutils.dataset import PAPER_VARIANT, load_utterances
from topicutils.execute import execute_notebook, notebook_sources
from topicutils.paths import PROJECT_ROOT

SOURCES = notebook_sources()
REQUIRED_PARAMETERS = {"QUICK", "SEED", "N_JOBS"}


def test_there_are_notebooks():
    assert [s.stem for s in SOURCES][:1] == ["01_data"]


@pytest.mark.parametrize("source", SOURCES, ids=lambda s: s.stem)
def test_notebook_shape(source):
    notebook = jupytext.read(source)
    code = [c for c in notebook.cells if c.cell_type == "code"]
    tagged = [c for c in code if "parameters" in c.metadata.get("tags", [])]
    assert len(tagged) == 1, "exactly one cell tagged 'parameters'"
    names = {t.id for node in ast.parse(tagged[0].source).body if isinstance(node, ast.AnnAssign)
             for t in [node.target]}
    assert REQUIRED_PARAMETERS <= names, f"parameters cell lacks {REQUIRED_PARAMETERS - names}"
    markdown = [c for c in notebook.cells if c.cell_type == "markdown"]
    assert sum(c.source.startswith("# ") for c in markdown) == 1, "one '#' title"
    assert markdown[-1].source.startswith("## Recap")
    for cell in code:
        for node in ast.walk(ast.parse(cell.source)):
            assert not isinstance(node, ast.ClassDef), "classes belong in topicutils"
            if isinstance(node, ast.FunctionDef):
                assert node.end_lineno - node.lineno < 10, f"{node.name}: long functions belong in topicutils"
            if isinstance(node, ast.ImportFrom):
                assert all(alias.name != "*" for alias in node.names), "no star imports"


def check_01_data(recorded, data_dir):
    public, paper = load_utterances(data_dir), load_utterances(data_dir, **PAPER_VARIANT)
    assert recorded["n_utterances"] == len(public) == 2613
    assert recorded["n_sessions"] == public["session"].nunique() == 26
    assert recorded["sequence_shape"] == [len(public), 17, 47]
    groups = {g["group_size"]: g for g in recorded["groups"]}
    assert groups[3]["paper variant/utterances"] == (paper["group_size"] == 3).sum() == 930
    assert groups[3]["paper (reference)/utterances"] == 930
    assert groups["all"]["public data/sessions"] == 26
    assert sum(c["total"] for c in recorded["class_counts"]) == len(public)
    assert recorded["sessions_without_needed"] == 3


CHECKS = {"01_data": check_01_data}


@pytest.mark.notebooks
@pytest.mark.parametrize("source", SOURCES, ids=lambda s: s.stem)
def test_notebook_runs_quick_and_records_its_numbers(source, tmp_path, real_data):
    execute_notebook(source, tmp_path / f"{source.stem}.ipynb", {"QUICK": True, "N_JOBS": 2})
    assert source.stem in CHECKS, f"no check of what {source.stem} records"
    CHECKS[source.stem](results.read(source.stem), real_data)


def test_every_notebook_is_a_chapter_of_the_book():
    toc = (PROJECT_ROOT / "_toc.yml").read_text()
    for source in SOURCES:
        assert f"book/notebooks/{source.stem}" in toc, f"{source.stem} is missing from _toc.yml"
