import json

import numpy as np
import pandas as pd
import pytest

from topicutils.report import results


def test_record_merges_and_reads_back():
    results.record("nb", a=1, b=np.float64(0.5))
    results.record("nb", b=np.int64(2), c=np.arange(3))
    assert results.read("nb") == {"a": 1, "b": 2, "c": [0, 1, 2]}


def test_tables_become_records_with_flat_column_names():
    table = pd.DataFrame([[1, 2]], columns=pd.MultiIndex.from_tuples([("x", "n"), ("y", "n")]),
                         index=pd.Index(["row"], name="key"))
    results.record("nb", table=table)
    assert results.read("nb")["table"] == [{"key": "row", "x/n": 1, "y/n": 2}]


def test_reset_forgets_and_read_says_what_to_do():
    results.record("nb", a=1)
    results.reset("nb")
    with pytest.raises(FileNotFoundError, match="run it first"):
        results.read("nb")


def test_unserialisable_value_is_refused_and_file_left_intact():
    results.record("nb", a=1)
    with pytest.raises(TypeError, match="cannot record"):
        results.record("nb", bad=object())
    assert json.loads(results.path_for("nb").read_text()) == {"a": 1}
