"""The paper's published F1 scores, for reference columns beside ours only.

Transcribed from Hadjiantonis et al. (2024), Tables 1–5 (test set, and holdout set where
the paper gives it). Never used to compute anything: the book's numbers come from the
runs; these are shown next to them, labelled *paper (reference)*.
"""

from __future__ import annotations

import pandas as pd

from topicutils.protocol.tasks import GROUPS

_GROUPS = tuple(GROUPS)  # the order of the paper's columns

# Table 1: three-class, mean ± std on the test set and (holdout set), per group of sessions.
_TABLE1 = {
    "DT": ("0.52±0.04 (0.50±0.06)", "0.50±0.05 (0.37±0.07)", "0.50±0.02 (0.46±0.07)"),
    "RF": ("0.59±0.01 (0.54±0.02)", "0.49±0.01 (0.45±0.07)", "0.52±0.01 (0.46±0.03)"),
    "SVM": ("0.49±0.01 (0.42±0.01)", "0.49±0.03 (0.40±0.05)", "0.44±0.01 (0.43±0.02)"),
    "MLP": ("0.54±0.01 (0.38±0.07)", "0.53±0.06 (0.38±0.08)", "0.51±0.04 (0.47±0.02)"),
    "LSTM": ("0.58±0.02 (0.41±0.06)", "0.51±0.04 (0.42±0.05)", "0.50±0.04 (0.47±0.04)"),
    "GRU": ("0.59±0.01 (0.45±0.02)", "0.47±0.04 (0.44±0.06)", "0.54±0.00 (0.42±0.02)"),
    "heuristic": ("0.48±0.11 (0.40±0.04)", "0.40±0.08 (0.41±0.07)", "0.50±0.06 (0.43±0.04)"),
}
# Table 2: two-step binary classification, macro F1 on the test set, all sessions.
_TABLE2 = {
    "step1": {"DT": 0.70, "RF": 0.74, "SVM": 0.68, "MLP": 0.70, "LSTM": 0.74, "GRU": 0.75, "SPB": 0.54},
    "step2": {"DT": 0.58, "RF": 0.61, "SVM": 0.59, "MLP": 0.57, "LSTM": 0.57, "GRU": 0.58},
}
# Tables 3–5: per-class F1 on the test set, all sessions: (task, model) -> {class: (mean, std)}.
_PER_CLASS = {
    ("step1", "RF"): {"not appropriate": (0.73, 0.01), "appropriate/needed": (0.74, 0.02), "macro": (0.74, 0.02)},
    ("step2", "RF"): {"appropriate": (0.65, 0.03), "needed": (0.58, 0.05), "macro": (0.61, 0.03)},
    ("step1", "SPB"): {"not appropriate": (0.72, None), "appropriate/needed": (0.37, None), "macro": (0.54, None)},
    ("three_class", "RF"): {"not appropriate": (0.64, 0.02), "appropriate": (0.56, 0.03), "needed": (0.36, 0.04)},
}


# Tables 6 and 7: two-step binary classification, all sessions, per feature set.
_SETS = ("acoustic", "kinect", "top20", "all")
_TABLE6 = {  # step 1: not appropriate vs appropriate/needed
    "DT": ("0.72±0.02 (0.78±0.03)", "0.54±0.03 (0.54±0.04)", "0.72±0.01 (0.75±0.02)", "0.70±0.03 (0.77±0.02)"),
    "RF": ("0.74±0.02 (0.76±0.02)", "0.58±0.02 (0.56±0.06)", "0.74±0.01 (0.76±0.02)", "0.74±0.02 (0.79±0.01)"),
    "SVM": ("0.73±0.01 (0.78±0.01)", "0.54±0.01 (0.54±0.02)", "0.72±0.01 (0.75±0.00)", "0.68±0.01 (0.72±0.01)"),
    "MLP": ("0.73±0.01 (0.78±0.01)", "0.56±0.02 (0.56±0.03)", "0.72±0.02 (0.76±0.01)", "0.70±0.03 (0.74±0.03)"),
    "LSTM": ("0.74±0.01 (0.78±0.02)", "0.58±0.02 (0.51±0.05)", "0.75±0.02 (0.75±0.01)", "0.74±0.03 (0.74±0.02)"),
    "GRU": ("0.76±0.01 (0.77±0.02)", "0.61±0.02 (0.49±0.04)", "0.76±0.01 (0.76±0.01)", "0.75±0.01 (0.74±0.03)"),
}
_TABLE7 = {  # step 2: appropriate vs needed
    "DT": ("0.59±0.03 (0.54±0.04)", "0.54±0.03 (0.51±0.03)", "0.57±0.04 (0.47±0.06)", "0.58±0.06 (0.53±0.06)"),
    "RF": ("0.60±0.01 (0.57±0.06)", "0.54±0.03 (0.46±0.05)", "0.57±0.04 (0.53±0.09)", "0.61±0.03 (0.50±0.05)"),
    "SVM": ("0.59±0.02 (0.58±0.03)", "0.56±0.02 (0.47±0.02)", "0.51±0.03 (0.55±0.02)", "0.59±0.02 (0.50±0.03)"),
    "MLP": ("0.58±0.03 (0.57±0.05)", "0.56±0.04 (0.47±0.03)", "0.54±0.05 (0.50±0.09)", "0.57±0.02 (0.45±0.05)"),
    "LSTM": ("0.61±0.02 (0.57±0.06)", "0.53±0.02 (0.49±0.05)", "0.55±0.03 (0.44±0.03)", "0.57±0.03 (0.50±0.04)"),
    "GRU": ("0.59±0.03 (0.54±0.04)", "0.50±0.01 (0.42±0.08)", "0.51±0.06 (0.44±0.04)", "0.58±0.02 (0.45±0.05)"),
}


def _parse(cell: str) -> list[tuple[str, float, float]]:
    test, holdout = cell.replace(")", "").split(" (")
    return [(name, *map(float, value.split("±"))) for name, value in (("test", test), ("holdout", holdout))]


def paper_scores() -> pd.DataFrame:
    """Return every published macro or per-class F1 as a tidy table with columns
    ``table, task, group, model, features, set, class, mean, std`` (``class`` is ``macro``
    for macro F1; where two tables give the same score, the one with a std comes first)."""
    rows = [("Table 1", "three_class", group, m, s, "macro", mean, std)
            for m, cells in _TABLE1.items() for group, cell in zip(_GROUPS, cells) for s, mean, std in _parse(cell)]
    sets = [(table, t, "all", m, s, "macro", mean, std, features)
            for table, t, source in (("Table 6", "step1", _TABLE6), ("Table 7", "step2", _TABLE7))
            for m, cells in source.items() for features, cell in zip(_SETS, cells) for s, mean, std in _parse(cell)]
    rows += [("Table 2", t, "all", m, "test", "macro", v, None) for t, scores in _TABLE2.items() for m, v in scores.items()]
    number = {("step1", "RF"): "Table 3", ("step2", "RF"): "Table 3", ("step1", "SPB"): "Table 4",
              ("three_class", "RF"): "Table 5"}
    rows += [(number[key], key[0], "all", key[1], "test", c, mean, std)
             for key, classes in _PER_CLASS.items() for c, (mean, std) in classes.items()]
    columns = ["table", "task", "group", "model", "set", "class", "mean", "std"]
    table = pd.DataFrame(rows, columns=columns).assign(features="all")
    table = pd.concat([pd.DataFrame(sets, columns=columns + ["features"]), table], ignore_index=True)
    return table[["table", "task", "group", "model", "features", "set", "class", "mean", "std"]]
