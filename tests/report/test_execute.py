"""Notebooks executed in lanes: the chapters of stacked networks in order beside the
others, each in its own kernel, truly at once, and a failure named."""

from __future__ import annotations

import re

import pytest

from topicutils.models.registry import MODELS
from topicutils.report.execute import STACKED_CHAPTERS, execute_notebooks, lanes, notebook_sources, parameter_value

# Each of the two notebooks leaves a mark, then waits for the other's: they end only if
# both kernels run at the same time.
WAITS_FOR = '''# %% tags=["parameters"]
FOLDER: str = ""

# %%
import pathlib, time
folder = pathlib.Path(FOLDER)
(folder / "{mine}").touch()
deadline = time.monotonic() + 60
while not (folder / "{other}").exists():
    assert time.monotonic() < deadline, "the other notebook never ran beside this one"
    time.sleep(0.05)
'''


def _notebook(folder, name, source):
    path = folder / f"{name}.py"
    path.write_text(source)
    return path


def test_the_chapters_of_stacked_networks_keep_their_order_in_a_lane_of_their_own():
    sources = notebook_sources()
    assert lanes(sources, 1) == [sources]
    ordered, others = lanes(sources, 2)
    assert [s.stem for s in ordered] == list(STACKED_CHAPTERS)  # in chapter order, as one at a time
    assert others == [s for s in sources if s not in ordered]  # every other chapter, in chapter order
    assert lanes(ordered[:3], 2) == [ordered[:3]]  # nothing to run beside them


def test_no_other_chapter_trains_the_papers_stacked_networks():
    stacked = [name for name, spec in MODELS.items() if spec.stacked]
    names = re.compile(r"CLASSIC_MODELS|SEQUENCE_MODELS|" + "|".join(f'"{m}"' for m in stacked))
    for source in notebook_sources():
        text = source.read_text()
        if source.stem not in STACKED_CHAPTERS and "paper_runner" in text:  # the paper's cache
            assert not names.search(text), f"{source.name} trains stacked networks: add it to STACKED_CHAPTERS"


def test_two_lanes_run_at_once_and_a_failure_is_named(tmp_path):
    sources = [_notebook(tmp_path, "03_models", WAITS_FOR.format(mine="a", other="b")),
               _notebook(tmp_path, "09_other", WAITS_FOR.format(mine="b", other="a")),
               _notebook(tmp_path, "10_broken", '# %% tags=["parameters"]\nX: int = 0\n\n# %%\n1 / X\n')]
    finished = []
    with pytest.raises(RuntimeError, match="10_broken.py failed") as error:
        execute_notebooks(sources, tmp_path / "out", {"FOLDER": str(tmp_path)}, jobs=2, progress=False,
                          done=lambda source, seconds: finished.append(source.stem))
    assert "ZeroDivisionError" in str(error.value.__cause__)
    assert "10_broken" not in finished
    # the notebook running beside the failure finishes first
    assert {"03_models.ipynb", "09_other.ipynb"} <= {p.name for p in (tmp_path / "out").iterdir()}


def test_the_lane_of_stacked_networks_takes_the_others_next_chapter_once_its_own_are_done(tmp_path):
    # 09 waits for a mark that 10, after it in the other lane, leaves: the run ends only if
    # the first lane, done with 03, runs 10 beside 09
    sources = [_notebook(tmp_path, "03_models", '# %% tags=["parameters"]\nFOLDER: str = ""\n'),
               _notebook(tmp_path, "09_waits", WAITS_FOR.format(mine="b", other="c")),
               _notebook(tmp_path, "10_marks", WAITS_FOR.format(mine="c", other="b"))]
    finished = []
    execute_notebooks(sources, tmp_path / "out", {"FOLDER": str(tmp_path)}, jobs=2, progress=False,
                      done=lambda source, seconds: finished.append(source.stem))
    assert finished[0] == "03_models" and set(finished) == {"03_models", "09_waits", "10_marks"}


def test_a_command_line_parameter_is_the_literal_it_spells_else_its_text():
    assert parameter_value("2") == 2 and parameter_value("True") is True and parameter_value("[1, 2]") == [1, 2]
    assert parameter_value("'RF GRU'") == "RF GRU"
    assert parameter_value("RF GRU") == "RF GRU" and parameter_value("public") == "public"


def test_an_executed_page_folds_its_imports_and_parameters_away(tmp_path):
    import nbformat

    from topicutils.report.execute import HIDE, execute_notebook

    source = _notebook(tmp_path, "01_page", '# %% [markdown]\n# # A page\n\n# %%\nimport math\n\n'
                       '# %% tags=["parameters"]\nSEED: int = 0\n\n# %%\nprint(math.pi + SEED)\n')
    page = nbformat.read(execute_notebook(source, tmp_path / "out" / "01_page.ipynb", {"SEED": 2}), as_version=4)
    tags = [(cell.cell_type, cell.metadata.get("tags", [])) for cell in page.cells]
    assert tags == [("markdown", []), ("code", [HIDE]), ("code", ["parameters", HIDE]),
                    ("code", ["injected-parameters", HIDE]), ("code", [])]
