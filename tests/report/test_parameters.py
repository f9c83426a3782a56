"""Parameters are checked where they are given (the book's runner) and where they arrive
(every notebook, so that papermill run by hand refuses a wrong type too)."""

from __future__ import annotations

import jupytext
import pytest

from topicutils.report.execute import notebook_sources
from topicutils.report.parameters import check_given, check_namespace

SOURCES = notebook_sources()


@pytest.mark.parametrize("name, value, message", [
    ("SEED", "abc", "parameter SEED must be of type int, not str 'abc'"),
    ("QUICK", "maybe", "parameter QUICK must be of type bool, not str 'maybe'"),
    ("QUICK", 1, "parameter QUICK must be of type bool, not int 1"),
    ("SEEDS", 2, "no notebook has a parameter 'SEEDS'"),
])
def test_parameters_are_checked_against_the_notebooks_declarations(name, value, message):
    with pytest.raises(ValueError, match=message):
        check_given(SOURCES, {name: value})
    check_given(SOURCES, {"QUICK": True, "SEED": 3, "N_JOBS": 1, "TOP_K": 10})


def test_a_namespace_with_a_wrong_type_is_refused_and_an_int_passes_for_a_float():
    namespace = {"__annotations__": {"SEED": int, "SHARE": float, "QUICK": bool}, "SEED": 1, "SHARE": 1, "QUICK": True}
    check_namespace(namespace)
    for name, bad in (("SEED", "abc"), ("SEED", True), ("SHARE", "0.5"), ("QUICK", 0)):
        with pytest.raises(TypeError, match=f"parameter {name} must be of type"):
            check_namespace(namespace | {name: bad})


@pytest.mark.parametrize("source", SOURCES, ids=[s.stem for s in SOURCES])
def test_every_notebook_checks_its_parameters_in_the_cell_after_them(source):
    cells = jupytext.read(source).cells
    at = next(i for i, c in enumerate(cells) if "parameters" in c.metadata.get("tags", []))
    assert cells[at + 1].source.splitlines()[0] == "check_namespace(globals())", source.name


def test_papermill_itself_refuses_a_parameter_of_the_wrong_type(tmp_path):
    import papermill

    notebook = jupytext.reads("\n".join([
        "# %%", "from topicutils.report.parameters import check_namespace", "",
        '# %% tags=["parameters"]', "SEED: int = 0  # a seed", "",
        "# %%", "check_namespace(globals())", "print('ran with', SEED)"]), fmt="py:percent")
    notebook.metadata["kernelspec"] = {"name": "python3", "display_name": "Python 3", "language": "python"}
    jupytext.write(notebook, tmp_path / "nb.ipynb")
    with pytest.raises(papermill.PapermillExecutionError, match="parameter SEED must be of type int, not str 'abc'"):
        papermill.execute_notebook(tmp_path / "nb.ipynb", tmp_path / "out.ipynb", parameters={"SEED": "abc"},
                                   kernel_name="python3", progress_bar=False)
    papermill.execute_notebook(tmp_path / "nb.ipynb", tmp_path / "out.ipynb", parameters={"SEED": 4},
                               kernel_name="python3", progress_bar=False)
