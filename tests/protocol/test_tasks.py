import pandas as pd
import pytest

from topicutils.protocol.tasks import GROUPS, select_group, task

from conftest import synthetic_utterances


def test_three_class_keeps_every_row_and_label():
    table = synthetic_utterances()
    rows, y = task("three_class").select(table)
    assert len(rows) == len(table) and (y.astype(str) == table["label"].astype(str)).all()


def test_step1_merges_the_two_change_classes():
    table = synthetic_utterances()
    _, y = task("step1").select(table)
    expected = table["label"].astype(str).replace({"appropriate": "appropriate/needed", "needed": "appropriate/needed"})
    assert (y.astype(str) == expected).all()
    assert list(y.cat.categories) == ["not appropriate", "appropriate/needed"]


def test_step2_uses_only_the_two_change_classes():
    table = synthetic_utterances()
    rows, y = task("step2").select(table)
    assert set(rows["label"].astype(str)) == {"appropriate", "needed"}
    assert (y.astype(str) == rows["label"].astype(str)).all()


def test_groups_select_by_group_size():
    table = synthetic_utterances().assign(group_size=lambda t: (t.index % 2) + 2)
    assert (select_group(table, "3-person")["group_size"] == 3).all()
    assert len(select_group(table, "all")) == len(table)
    assert set(GROUPS) == {"2-person", "3-person", "all"}


def test_unknown_names_are_refused():
    with pytest.raises(ValueError, match="unknown task"):
        task("four_class")
    with pytest.raises(ValueError, match="unknown group"):
        select_group(pd.DataFrame({"group_size": [2]}), "4-person")
