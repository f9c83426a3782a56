"""Summary tables of the data chapter: counts by group size and class, per session, and the
known irregularities of the public data with how this project treats them."""

from __future__ import annotations

import os

import numpy as np
import pandas as pd

from topicutils.data.dataset import load_utterances
from topicutils.data.features import AGGREGATED_COLUMNS, FEATURE_COLUMNS, LABELS
from topicutils.data.sequences import OPTIONAL_SIGNALS, STAMPS, Sequences, load_sequences
from topicutils.data.state import topic_number

#: The paper's Dataset section (Hadjiantonis et al., 2024, Sec. III), for reference columns.
PAPER_GROUPS = pd.DataFrame({"sessions": [16, 9], "utterances": [1529, 930]},
                            index=pd.Index([2, 3], name="group_size"))


def class_counts(utterances: pd.DataFrame, by: str | list[str] = "group_size") -> pd.DataFrame:
    """Return the number of utterances of each class per value of ``by``, with a total."""
    counts = utterances.groupby(by, observed=True)["label"].value_counts().unstack("label")
    counts = counts.reindex(columns=list(LABELS), fill_value=0).fillna(0).astype(int)
    counts["total"] = counts.sum(axis=1)
    return counts


def group_summary(public: pd.DataFrame, paper_variant: pd.DataFrame) -> pd.DataFrame:
    """Compare sessions and utterances per group size: the public data, the paper's variant
    of it (see :data:`topicutils.data.dataset.PAPER_VARIANT`) and the paper's reported figures."""
    def count(table: pd.DataFrame) -> pd.DataFrame:
        return table.groupby("group_size").agg(sessions=("session", "nunique"), utterances=("label", "size"))
    parts = {"public data": count(public), "paper variant": count(paper_variant),
             "paper (reference)": PAPER_GROUPS}
    summary = pd.concat(parts, axis=1)
    summary.loc["all"] = summary.sum()
    return summary


def session_summary(utterances: pd.DataFrame) -> pd.DataFrame:
    """Return per session its group size, class counts, class shares and number of topics."""
    counts = class_counts(utterances, by=["group_size", "session"])
    shares = counts[list(LABELS)].div(counts["total"], axis=0).add_prefix("share ")
    topics = topic_number(utterances).groupby(utterances["session"]).max() + 1
    table = pd.concat([counts, shares], axis=1).reset_index("group_size")
    return table.assign(topics=topics)


def stamp_offsets(sequences: Sequences, utterances: pd.DataFrame) -> pd.DataFrame:
    """Return, per step of the sequences, the median time of the acoustic and the Kinect
    samples relative to the utterance's end (seconds)."""
    offsets = sequences.stamps - utterances["end"].to_numpy()[:, None, None]
    table = pd.DataFrame(np.nanmedian(offsets, axis=0), columns=[s.removesuffix("_stamp") for s in STAMPS])
    return table.rename_axis("step")


def _where(rows: pd.DataFrame) -> str:
    return ", ".join(f"{s}#{u}" for s, u in zip(rows["session"], rows["utterance"]))


def data_issues(data_dir: str | os.PathLike | None = None) -> pd.DataFrame:
    """Return one row per known irregularity of the public data: what it is, how many rows
    or columns it touches, where (``session#utterance``) and how this project treats it."""
    table = load_utterances(data_dir, include_unlabelled=True)
    unlabelled = table["label"].isna()
    labelled = table[~unlabelled]
    feature_gaps = labelled[labelled[list(FEATURE_COLUMNS)].isna().any(axis=1)]
    gap_columns = sorted(set(feature_gaps.columns[feature_gaps.isna().any()]) & set(FEATURE_COLUMNS))
    pause_gaps = labelled[labelled["duration_pause"].isna()]
    spread = labelled[list(FEATURE_COLUMNS)].std()
    tiny = spread[spread < 1e-6]
    sequences = load_sequences(table, data_dir)
    optional = np.isin(sequences.signals, OPTIONAL_SIGNALS)
    null_arrays = np.isnan(sequences.values[:, :, ~optional]).all(axis=(1, 2))
    no_voice = np.isnan(sequences.values[:, :, optional]).all(axis=(1, 2))
    rows = [
        ("unlabelled first utterance", int(unlabelled.sum()), _where(table[unlabelled]),
         f"annotation 'none', {int(table.loc[unlabelled, list(AGGREGATED_COLUMNS)].isna().sum(axis=1).max())} "
         "empty columns: left out of every task"),
        ("labelled row with missing features", len(feature_gaps),
         f"{_where(feature_gaps)} ({', '.join(gap_columns)})",
         "kept; imputed inside the model pipeline from training rows only, or dropped with "
         "drop_missing=True (the paper's variant)"),
        ("labelled row with missing duration_pause", len(pause_gaps), _where(pause_gaps),
         "kept (not a model feature); dropped with drop_missing=True"),
        ("near-constant feature (std < 1e-6)", len(tiny),
         f"{', '.join(tiny.index)} (std {tiny.min():.1e} to {tiny.max():.1e})",
         "kept as given; a per-participant z-score would blow float noise up to unit variance"),
        ("sequence entry with null arrays", int(null_arrays.sum()), _where(table[null_arrays]),
         "kept as NaN; Sequences.complete flags the row"),
        ("sequence entry lacking jitter/shimmer/HNR", int(no_voice.sum()), _where(table[no_voice]),
         "kept as NaN; Sequences.complete flags the row"),
    ]
    return pd.DataFrame(rows, columns=["issue", "count", "where", "treatment"])


def rule_coverage(utterances: pd.DataFrame, speech: float = 60.0, pause: float = 2.0) -> pd.DataFrame:
    """Per class, how many utterances the robot's rule (speech time ≥ ``speech`` and pause
    ≥ ``pause``) would have answered with a topic change, and their share."""
    flagged = (utterances["amount_speech"] >= speech) & (utterances["duration_pause"] >= pause)
    grouped = flagged.groupby(utterances["label"], observed=True)
    return pd.DataFrame({"utterances": grouped.size(), "rule says change": grouped.sum(),
                         "share": grouped.mean().round(3)})
