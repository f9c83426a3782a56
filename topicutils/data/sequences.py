"""Load the 4 Hz sequential features as an array aligned row for row with the utterances.

Each session's JSON (``sequential-features/<session>_features_sequential.json``) holds one
entry per utterance, in the same order as its CSV, with 17 samples of 47 signals from 2 s
before to 2 s after the utterance's end. :func:`load_sequences` returns them as a
``(utterances, 17, 47)`` array for the rows of a table from
:func:`topicutils.data.dataset.load_utterances`, checks the alignment by the timestamps and the
labels, and caches the parsed arrays so that a second load skips the JSON parsing.

Known gaps are kept visible as NaN, never filled here: a few entries hold ``null`` instead
of arrays (no samples for that utterance), and the unlabelled first utterances lack the
voice-quality signals (jitter, shimmer, HNR). :attr:`Sequences.complete` flags the rows
with every sample present.

Models and pipelines read the sequences as a *wide* table, one ``signal@step`` column per
signal and time step (:func:`sequence_column`, :func:`wide_sequences`), so that they sit in
one DataFrame with the aggregated features.
"""

from __future__ import annotations

import hashlib
import json
import logging
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd
from tqdm.auto import tqdm

from topicutils.data.dataset import (
    AGGREGATED_DIR,
    AGGREGATED_SUFFIX,
    SEQUENTIAL_DIR,
    SEQUENTIAL_SUFFIX,
    DatasetError,
    session_ids,
)
from topicutils.data.features import SEQUENCE_OFFSETS, SEQUENCE_SIGNALS
from topicutils.utils.cache import atomic_write
from topicutils.utils.paths import cache_dir
from topicutils.utils.paths import data_dir as resolve_data_dir

log = logging.getLogger(__name__)

N_STEPS = len(SEQUENCE_OFFSETS)
#: Signals the unlabelled first utterances lack; absent keys become NaN, others are errors.
OPTIONAL_SIGNALS = ("acoustic_jitterLocal_sma3nz", "acoustic_shimmerLocaldB_sma3nz", "acoustic_HNRdBACF_sma3nz")
STAMPS = ("acoustic_stamp", "kinect_stamp")
#: Largest difference, in seconds, between a JSON and a CSV timestamp of the same utterance
#: (the CSV rounds them to about 1e-5 s).
TIME_TOLERANCE = 1e-3
_CACHE_VERSION = "1"


@dataclass(frozen=True)
class Sequences:
    """Sequential features of a set of utterances, aligned with their table's rows."""

    values: np.ndarray  # (n, 17, 47) float64; NaN where the file has no sample
    stamps: np.ndarray  # (n, 17, 2) acoustic and Kinect sample times (Unix seconds)
    keys: pd.DataFrame  # session and utterance of each row
    signals: tuple[str, ...] = SEQUENCE_SIGNALS
    offsets: tuple[float, ...] = SEQUENCE_OFFSETS  # seconds from the utterance's end

    def __len__(self) -> int:
        return len(self.values)

    @property
    def complete(self) -> np.ndarray:
        """Boolean mask of the rows whose 17 × 47 samples are all present."""
        return np.isfinite(self.values).all(axis=(1, 2))


def _series(path: Path, index: int, entry: dict, key: str) -> np.ndarray:
    """Return one signal of one entry as 17 floats (NaN for a null array)."""
    value = entry.get(key)
    if value is None:
        return np.full(N_STEPS, np.nan)
    try:
        array = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as error:
        raise DatasetError(f"{path}, entry {index}, key {key!r}: not a list of numbers ({error}).") from error
    if array.shape != (N_STEPS,):
        raise DatasetError(f"{path}, entry {index}, key {key!r}: {array.size} samples, expected {N_STEPS}.")
    return array


def read_sequence_file(path: str | os.PathLike) -> dict[str, np.ndarray]:
    """Parse one session's JSON into arrays: ``values``, ``stamps``, ``start``, ``end``,
    ``annotation``; raises :class:`DatasetError` naming the entry and key of any problem."""
    path = Path(path)
    try:
        entries = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError) as error:
        raise DatasetError(f"{path}: not a readable JSON file ({error}).") from error
    if not isinstance(entries, list) or not all(isinstance(e, dict) for e in entries):
        raise DatasetError(f"{path}: expected a list with one object per utterance.")
    required = [k for k in SEQUENCE_SIGNALS + STAMPS if k not in OPTIONAL_SIGNALS] + ["start", "end", "annotation"]
    for index, entry in enumerate(entries):
        absent = [k for k in required if k not in entry]
        if absent:
            raise DatasetError(f"{path}, entry {index}: missing key(s) {absent}. Restore the file.")
    return dict(
        values=np.stack([np.stack([_series(path, i, e, k) for k in SEQUENCE_SIGNALS], axis=-1)
                         for i, e in enumerate(entries)]) if entries else np.empty((0, N_STEPS, len(SEQUENCE_SIGNALS))),
        stamps=np.stack([np.stack([_series(path, i, e, k) for k in STAMPS], axis=-1)
                         for i, e in enumerate(entries)]) if entries else np.empty((0, N_STEPS, 2)),
        start=np.array([e["start"] for e in entries], dtype=float),
        end=np.array([e["end"] for e in entries], dtype=float),
        annotation=np.array([e["annotation"] for e in entries], dtype=str),
    )


def _check_against_csv(json_path: Path, csv_path: Path, parsed: dict[str, np.ndarray]) -> None:
    """Fail unless the JSON has one entry per CSV row with the same times and label."""
    csv = pd.read_csv(csv_path, usecols=["start", "end", "annotation"], keep_default_na=False)
    if len(csv) != len(parsed["end"]):
        raise DatasetError(f"{json_path} has {len(parsed['end'])} entries but {csv_path} has {len(csv)} "
                           "rows: the sequences are not aligned with the utterances. Restore both files.")
    off = (np.abs(parsed["start"] - csv["start"].to_numpy()) > TIME_TOLERANCE) \
        | (np.abs(parsed["end"] - csv["end"].to_numpy()) > TIME_TOLERANCE) \
        | (parsed["annotation"] != csv["annotation"].to_numpy())
    if off.any():
        i = int(np.argmax(off))
        raise DatasetError(
            f"{json_path}, entry {i} does not match line {i + 2} of {csv_path}: start/end/annotation "
            f"{parsed['start'][i]:.3f}/{parsed['end'][i]:.3f}/{parsed['annotation'][i]!r} vs "
            f"{csv['start'][i]:.3f}/{csv['end'][i]:.3f}/{csv['annotation'][i]!r} "
            f"({int(off.sum())} entries differ). Restore both files.")


def _cache_key(files: list[Path]) -> str:
    """Hash of the files' names, sizes and modification times, and of the parser version."""
    digest = hashlib.sha256(_CACHE_VERSION.encode())
    for path in files:
        stat = path.stat()
        digest.update(f"{path.resolve()}|{stat.st_size}|{stat.st_mtime_ns}".encode())
    return digest.hexdigest()[:20]


def _load_all(root: Path, use_cache: bool) -> dict[str, np.ndarray]:
    """Parse (or read from the cache) every session's sequences, checked against its CSV."""
    sessions = session_ids(root)
    pairs = [(root / SEQUENTIAL_DIR / f"{s}{SEQUENTIAL_SUFFIX}", root / AGGREGATED_DIR / f"{s}{AGGREGATED_SUFFIX}")
             for s in sessions]
    cached = cache_dir() / f"sequences-{_cache_key([p for pair in pairs for p in pair])}.npz"
    if use_cache and cached.is_file():
        with np.load(cached, allow_pickle=False) as stored:
            return {k: stored[k] for k in stored.files}
    parts = []
    for session, (json_path, csv_path) in zip(sessions, tqdm(pairs, desc="sequences", leave=False)):
        parsed = read_sequence_file(json_path)
        _check_against_csv(json_path, csv_path, parsed)
        parsed["session"] = np.full(len(parsed["end"]), session)
        parsed["utterance"] = np.arange(len(parsed["end"]))
        parts.append(parsed)
    merged = {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}
    if use_cache:
        atomic_write(cached, lambda partial: np.savez(partial, **merged), suffix=".npz")
    return merged


def load_sequences(
    utterances: pd.DataFrame,  # rows from load_utterances (any subset, any order)
    data_dir: str | os.PathLike | None = None,  # dataset folder; None: $TOPICUTILS_DATA or data/
    *,
    use_cache: bool = True,  # reuse the parsed arrays of an earlier call
) -> Sequences:
    """Return the sequential features of ``utterances``, row for row.

    Raises :class:`DatasetError` if a JSON file is malformed or its entries do not match
    the CSV's timestamps and labels, or if a row of ``utterances`` has no entry.
    """
    loaded = _load_all(resolve_data_dir(data_dir), use_cache)
    position = pd.Series(np.arange(len(loaded["end"])),
                         index=pd.MultiIndex.from_arrays([loaded["session"], loaded["utterance"]]))
    wanted = pd.MultiIndex.from_frame(utterances[["session", "utterance"]])
    found = wanted.isin(position.index)
    if not found.all():
        raise DatasetError(f"no sequential entry for utterance(s) {list(wanted[~found][:5])}.")
    rows = position.loc[wanted].to_numpy()
    off = np.abs(loaded["end"][rows] - utterances["end"].to_numpy()) > TIME_TOLERANCE
    if off.any():
        key = wanted[int(np.argmax(off))]
        raise DatasetError(f"utterance {key}: its end time differs from the sequential file's; "
                           "the table does not come from this dataset folder.")
    values = loaded["values"][rows]
    missing = ~np.isfinite(values).all(axis=(1, 2))
    if missing.any():
        log.info("%d of %d sequences have missing samples (kept as NaN)", missing.sum(), len(rows))
    return Sequences(values=values, stamps=loaded["stamps"][rows],
                     keys=utterances[["session", "utterance"]].reset_index(drop=True))


# -- the wide table: one column per signal and time step -------------------------
def sequence_column(signal: str, step: int) -> str:
    """Name of the wide-table column holding ``signal`` at time step ``step``."""
    return f"{signal}@{step:02d}"


def wide_sequences(values: np.ndarray, signals, index=None) -> pd.DataFrame:
    """Turn a (utterances, steps, signals) array into the wide table of ``signal@step`` columns."""
    n, steps, _ = values.shape
    columns = [sequence_column(s, t) for t in range(steps) for s in signals]
    return pd.DataFrame(values.reshape(n, -1), columns=columns, index=index)
