"""Load the aggregated features of every session into one tidy table of utterances.

Each session of the dataset is one CSV (``aggregated-features/<session>_features_aggregated.csv``)
with one row per utterance. :func:`load_utterances` checks every file against the schema
of :mod:`topicutils.data.features` and returns one DataFrame with, per utterance, its session,
the group size, the participant, the label as an ordered categorical and the 97 original
columns. Anything wrong in a file raises :class:`DatasetError` naming the file, the line
or column and what to do; rows are only ever left out by an explicit parameter, and each
such choice is logged with its count.
"""

from __future__ import annotations

import logging
import os
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pandas as pd

from topicutils.data.features import AGGREGATED_COLUMNS, FEATURE_COLUMNS, LABEL_DTYPE, LABELS, UNLABELLED
from topicutils.utils.paths import data_dir as resolve_data_dir

log = logging.getLogger(__name__)

AGGREGATED_DIR, AGGREGATED_SUFFIX = "aggregated-features", "_features_aggregated.csv"
SEQUENTIAL_DIR, SEQUENTIAL_SUFFIX = "sequential-features", "_features_sequential.json"

#: The three-person session the paper most likely left out: without it, and without rows
#: that have missing values, the public data has exactly the paper's 930 three-person
#: utterances (and its 1,529 two-person ones).
PAPER_EXCLUDED_SESSIONS = ("2022-08-22_11-08-31",)
#: Keyword arguments of :func:`load_utterances` that give the paper's 2,459 utterances.
PAPER_VARIANT = dict(exclude_sessions=PAPER_EXCLUDED_SESSIONS, drop_missing=True)

#: Speaker ids found in the data (the README's ``-1``, the robot, has no rows).
SPEAKERS = (0, 1, 2)
#: Columns that may not be missing in a labelled row for it to count as complete.
COMPLETE_COLUMNS = FEATURE_COLUMNS + ("duration_pause", "amount_speech")


class DatasetError(ValueError):
    """A dataset file does not match the expected schema; the message says where and why."""


def session_ids(data_dir: str | os.PathLike | None = None) -> list[str]:
    """Return the sorted session ids, checking that each has both of its files."""
    root = resolve_data_dir(data_dir)
    csvs = {p.name.removesuffix(AGGREGATED_SUFFIX) for p in (root / AGGREGATED_DIR).glob(f"*{AGGREGATED_SUFFIX}")}
    jsons = {p.name.removesuffix(SEQUENTIAL_SUFFIX) for p in (root / SEQUENTIAL_DIR).glob(f"*{SEQUENTIAL_SUFFIX}")}
    for missing, folder, suffix in ((csvs - jsons, SEQUENTIAL_DIR, SEQUENTIAL_SUFFIX),
                                    (jsons - csvs, AGGREGATED_DIR, AGGREGATED_SUFFIX)):
        if missing:
            names = ", ".join(str(root / folder / f"{s}{suffix}") for s in sorted(missing))
            raise DatasetError(f"missing file(s): {names}. Each session needs both its CSV and its "
                               "JSON; restore the dataset with `python -m topicutils.data.fetch --force`.")
    if not csvs:
        raise DatasetError(f"{root / AGGREGATED_DIR} holds no *{AGGREGATED_SUFFIX} file.")
    return sorted(csvs)


def _fail_at(path: Path, rows: pd.Series, column: str, problem: Callable[[int], str]) -> None:
    """Raise a DatasetError for the first flagged row (CSV line = row + 2, after the header)."""
    first = rows.idxmax()
    raise DatasetError(f"{path}, line {first + 2}, column {column!r}: {problem(first)} "
                       f"({int(rows.sum())} such row(s) in this file). Fix or restore the file.")


#: How the C parser reads a session's columns in the common case: numbers straight to floats.
_FLOAT_COLUMNS = {c: "float64" for c in AGGREGATED_COLUMNS if c != "annotation"} | {"annotation": str}


def _read_csv(path: Path, dtype) -> pd.DataFrame:
    try:
        return pd.read_csv(path, dtype=dtype, keep_default_na=False, na_values=[""])
    except pd.errors.EmptyDataError as error:
        raise DatasetError(f"{path}: the file is empty (no header, no rows). Restore it from the dataset.") from error
    except (pd.errors.ParserError, UnicodeDecodeError) as error:
        raise DatasetError(f"{path}: not a readable CSV ({error}).") from error


def _as_written(value) -> str:
    return format(value, "g") if isinstance(value, float) else str(value)


def _numbers_as_read(path: Path) -> pd.DataFrame | None:
    """The file with its numbers parsed in one pass, or None if a cell is not a finite
    number (which :func:`_check_numbers` then names)."""
    try:
        table = _read_csv(path, _FLOAT_COLUMNS)
    except DatasetError:  # an unreadable file (a DatasetError is a ValueError too)
        raise
    except ValueError:  # a cell the parser cannot read as a number
        return None
    numeric = [c for c in _FLOAT_COLUMNS if c != "annotation" and c in table.columns]
    return None if np.isinf(table[numeric].to_numpy(dtype=float)).any() else table


def _check_numbers(path: Path, table: pd.DataFrame) -> None:
    """Parse each numeric column of a file read as text, in place, naming the first cell
    that is not a finite number."""
    for column in AGGREGATED_COLUMNS:
        if column == "annotation":
            continue
        numbers = pd.to_numeric(table[column], errors="coerce")
        bad = numbers.isna() & table[column].notna()
        if bad.any():
            _fail_at(path, bad, column, lambda i: f"{table.at[i, column]!r} is not a number")
        infinite = np.isinf(numbers)  # a missing value is written as an empty cell, never as inf
        if infinite.any():
            _fail_at(path, infinite, column, lambda i: f"{table.at[i, column]!r} is not a finite number")
        table[column] = numbers.astype(float)


def read_session(path: str | os.PathLike) -> pd.DataFrame:
    """Read and check one aggregated-features CSV; return its 97 columns, numbers as floats."""
    path = Path(path)
    if not path.is_file():
        raise DatasetError(f"{path}: file not found.")
    parsed = _numbers_as_read(path)  # the common case; the same floats as parsing each cell as text
    raw = parsed if parsed is not None else _read_csv(path, str)
    missing = [c for c in AGGREGATED_COLUMNS if c not in raw.columns]
    extra = [c for c in raw.columns if c not in AGGREGATED_COLUMNS]
    if missing or extra:
        raise DatasetError(f"{path}: columns do not match the dataset's schema; missing {missing}, "
                           f"unexpected {extra}. Restore the file from the dataset.")
    table = raw[list(AGGREGATED_COLUMNS)].copy()
    if parsed is None:
        _check_numbers(path, table)
    unknown = ~table["annotation"].isin(LABELS + (UNLABELLED,))
    if unknown.any():
        _fail_at(path, unknown, "annotation",
                 lambda i: f"unknown label {table.at[i, 'annotation']!r}, expected one of {LABELS + (UNLABELLED,)}")
    odd_speaker = ~table["active"].isin(SPEAKERS)
    if odd_speaker.any():
        _fail_at(path, odd_speaker, "active",
                 lambda i: f"speaker id {_as_written(raw.at[i, 'active'])} is not one of {SPEAKERS}")
    table["active"] = table["active"].astype(int)
    _check_times(path, table)
    return table


#: Columns that hold a length of time, which cannot be negative.
DURATIONS = ("acoustic_duration", "duration_pause", "amount_speech")


def _check_times(path: Path, table: pd.DataFrame) -> None:
    """Refuse times that cannot be: an utterance that ends before it starts (on either
    clock: ``start``/``end``, ``start_0``/``end_0``), a negative duration, pause or amount
    of speech. A missing value is left to the callers (``drop_missing``)."""
    for start, end in (("start", "end"), ("start_0", "end_0")):
        backwards = table[end] < table[start]
        if backwards.any():
            _fail_at(path, backwards, end, lambda i: f"the utterance ends ({_as_written(table.at[i, end])}) before "
                                                     f"it starts ({_as_written(table.at[i, start])})")
    for column in DURATIONS:
        negative = table[column] < 0
        if negative.any():
            _fail_at(path, negative, column, lambda i: f"{_as_written(table.at[i, column])} is negative, "
                                                       "and a length of time cannot be")


def _annotate(table: pd.DataFrame, session: str) -> pd.DataFrame:
    """Add the session, utterance number, group size, participant and label columns."""
    ids = pd.DataFrame({
        "session": session,
        "utterance": np.arange(len(table)),
        "group_size": 3 if (table["active"] == 2).any() else 2,
        "participant": [f"{session}/{a}" for a in table["active"]],
        "label": pd.Categorical(table["annotation"].where(table["annotation"] != UNLABELLED),
                                dtype=LABEL_DTYPE),
    }, index=table.index)
    return pd.concat([ids, table], axis=1)


def load_utterances(
    data_dir: str | os.PathLike | None = None,  # dataset folder; None: $TOPICUTILS_DATA or data/
    *,
    exclude_sessions: tuple[str, ...] = (),  # sessions to leave out (PAPER_EXCLUDED_SESSIONS)
    drop_missing: bool = False,  # drop labelled rows with a missing feature or pause value
    include_unlabelled: bool = False,  # keep each session's unlabelled first utterance
) -> pd.DataFrame:
    """Return one row per utterance of every session, checked against the schema.

    Columns: ``session``, ``utterance`` (its position in the session's files),
    ``group_size`` (3 if a speaker with id 2 ever speaks, else 2), ``participant``
    (``<session>/<speaker id>``), ``label`` (ordered categorical, missing for the unlabelled
    rows), then the dataset's own 97 columns. ``PAPER_VARIANT`` gives the paper's data.
    """
    root = resolve_data_dir(data_dir)
    sessions = session_ids(root)
    unknown = sorted(set(exclude_sessions) - set(sessions))
    if unknown:
        raise DatasetError(f"exclude_sessions names {unknown}, which are not sessions of {root}.")
    frames = [_annotate(read_session(root / AGGREGATED_DIR / f"{s}{AGGREGATED_SUFFIX}"), s)
              for s in sessions]
    table = pd.concat(frames, ignore_index=True)
    keep = pd.Series(True, index=table.index)
    if exclude_sessions:
        excluded = table["session"].isin(exclude_sessions)
        log.info("excluded %d session(s) %s: %d rows", len(exclude_sessions), list(exclude_sessions), excluded.sum())
        keep &= ~excluded
    if not include_unlabelled:
        unlabelled = table["label"].isna() & keep
        log.info("left out %d unlabelled row(s) (annotation %r)", unlabelled.sum(), UNLABELLED)
        keep &= ~unlabelled
    if drop_missing:
        incomplete = table[list(COMPLETE_COLUMNS)].isna().any(axis=1) & table["label"].notna() & keep
        log.info("dropped %d labelled row(s) with missing values: %s", incomplete.sum(),
                 table.loc[incomplete, ["session", "utterance"]].to_dict("records"))
        keep &= ~incomplete
    return table[keep].reset_index(drop=True)

