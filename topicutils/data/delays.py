"""Deciding sooner: the features the robot has ``d`` seconds after an utterance's end.

The paper's robot decides 2 s after each utterance's end, and its *after* features
summarise those 2 s (Hadjiantonis et al., 2024, Sec. III-A and III-B). Deciding at a delay
``d`` below 2 s, the robot has heard only ``d`` seconds of that window. The dataset's
aggregated features were computed from signals it does not hold; what it holds is each
signal sampled at 4 Hz (:mod:`topicutils.data.sequences`), so an after feature is rebuilt
from the samples at offsets in (0, ``d``], with the statistic of :func:`statistic` (none at
``d`` = 0: the after features are then absent).

Each 4 Hz sample summarises a window that ends at its time and reaches back about a
second (a maximum lasts about four samples), so a sample at ``t`` is known at ``t``: the
rebuild is causal at every delay. It is not the CSV's value at 2 s either, since the
samples' windows reach back before the end: :func:`rebuild_agreement` measures how close it
comes, feature by feature. The statistic of each kind of feature is the one whose 2 s
rebuild tracks the CSV's values best over every row (no label is read): the mean for a
position or a head direction and for the speech energy's mean, spread and maximum, the
minimum for its minimum, the spread for a movement (``_grad``).
"""

from __future__ import annotations

import dataclasses
import warnings

import numpy as np
import pandas as pd

from topicutils.data.features import FEATURE_COLUMNS, SEQUENCE_OFFSETS, feature_table, sequence_signal
from topicutils.data.sequences import Sequences

#: The delays studied, in seconds after the utterance's end (the paper's is the last).
DELAYS = (0.0, 0.5, 1.0, 1.5, 2.0)
#: The after features, which a shorter delay shortens.
AFTER_COLUMNS = tuple(c for c in FEATURE_COLUMNS if c.endswith("_after"))
_STATISTICS = {"mean": np.nanmean, "min": np.nanmin, "std": np.nanstd}


def statistic(column: str) -> str:
    """The statistic over the 4 Hz samples that rebuilds an after feature (see the module)."""
    if column not in AFTER_COLUMNS:
        raise ValueError(f"{column!r} is not an after feature; those are {AFTER_COLUMNS[:2]} …")
    if feature_table().at[column, "kind"] == "grad":
        return "std"
    return "min" if column == "acoustic_energy_min_after" else "mean"


def rebuilt_after(sequences: Sequences, delay: float) -> pd.DataFrame:
    """The after features as the robot has them ``delay`` seconds after each utterance's
    end, rebuilt from the samples at offsets in (0, ``delay``] (one row per utterance of
    ``sequences``; NaN where no sample is there, and every row at ``delay`` 0)."""
    if not 0 <= delay <= SEQUENCE_OFFSETS[-1]:
        raise ValueError(f"the delay must lie in [0, {SEQUENCE_OFFSETS[-1]}] s (the samples' span), not {delay!r}")
    offsets = np.asarray(SEQUENCE_OFFSETS)
    heard = (offsets > 0) & (offsets <= delay + 1e-9)
    signals = list(sequences.signals)
    columns = {}
    with warnings.catch_warnings():  # a row without a sample is NaN, which numpy warns of
        warnings.simplefilter("ignore", RuntimeWarning)
        for column in AFTER_COLUMNS:
            samples = sequences.values[:, heard, signals.index(sequence_signal(column))]
            columns[column] = (_STATISTICS[statistic(column)](samples, axis=1) if heard.any()
                               else np.full(len(samples), np.nan))
    return pd.DataFrame(columns)


def heard_sequences(sequences: Sequences, delay: float) -> Sequences:
    """The 4 Hz sequences as the robot has them ``delay`` seconds after the end: the
    samples after that time missing (NaN; a sequence model's scaling fills them with its
    training rows' median, which tells nothing of the utterance)."""
    offsets = np.asarray(SEQUENCE_OFFSETS)
    values = sequences.values.copy()
    values[:, offsets > delay + 1e-9] = np.nan
    return dataclasses.replace(sequences, values=values)


def rebuild_agreement(utterances: pd.DataFrame, sequences: Sequences, delay: float = 2.0) -> pd.DataFrame:
    """How close each rebuilt after feature comes to the dataset's own: per feature, its
    statistic, the correlation over rows, the median absolute difference in the feature's
    standard deviations, and the share of rows where the two agree to 1e-6."""
    rebuilt = rebuilt_after(sequences, delay).set_axis(utterances.index)
    rows = []
    for column in AFTER_COLUMNS:
        mine, theirs = rebuilt[column].to_numpy(), utterances[column].to_numpy(float)
        both = np.isfinite(mine) & np.isfinite(theirs)
        spread = np.std(theirs[both]) or 1.0
        rows.append(dict(feature=column, statistic=statistic(column), rows=int(both.sum()),
                         correlation=float(np.corrcoef(mine[both], theirs[both])[0, 1]),
                         median_difference=float(np.median(np.abs(mine[both] - theirs[both])) / spread),
                         equal_share=float(np.isclose(mine[both], theirs[both], rtol=1e-6, atol=1e-12).mean())))
    return pd.DataFrame(rows)


def at_delay(utterances: pd.DataFrame, sequences: Sequences, delay: float) -> pd.DataFrame:
    """``utterances`` as the robot has them at ``delay``: the after features rebuilt
    (:func:`rebuilt_after`; at 2 s too, so that every delay is read alike), the others as
    they are. The discussion's state at that delay comes from
    :func:`topicutils.data.state.with_state`."""
    table = utterances.copy()
    table[list(AFTER_COLUMNS)] = rebuilt_after(sequences, delay).to_numpy()
    return table
