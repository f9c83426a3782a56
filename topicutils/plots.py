"""Figures of the book. Each function draws one figure from a table and returns it."""

from __future__ import annotations

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd
import seaborn as sns
from matplotlib.patches import Patch

from topicutils.describe import session_summary, topic_index
from topicutils.features import LABELS

#: One colour per class, used by every figure: calm to urgent.
LABEL_COLORS = dict(zip(LABELS, ("#4C72B0", "#DD8452", "#C44E52")))


def _label_legend(ax: plt.Axes, **kwargs) -> None:
    handles = [Patch(color=LABEL_COLORS[label], label=label) for label in LABELS]
    ax.legend(handles=handles, frameon=False, **kwargs)


def plot_class_balance(utterances: pd.DataFrame) -> plt.Figure:
    """Stacked bars of each session's class shares, grouped by group size, with counts."""
    table = session_summary(utterances).sort_values(["group_size", "share not appropriate"])
    fig, ax = plt.subplots(figsize=(9, 0.28 * len(table) + 1.2))
    left = np.zeros(len(table))
    names = [f"{s}  ({g}p, n={n})" for s, g, n in zip(table.index, table["group_size"], table["total"])]
    for label in LABELS:
        share = table[f"share {label}"].to_numpy()
        ax.barh(names, share, left=left, color=LABEL_COLORS[label], label=label)
        left += share
    ax.set(xlim=(0, 1), xlabel="share of the session's utterances", ylabel="")
    ax.invert_yaxis()
    _label_legend(ax, loc="upper center", bbox_to_anchor=(0.5, -0.08 - 2 / len(table)), ncol=3)
    sns.despine(ax=ax)
    fig.tight_layout()
    return fig


def plot_timing(utterances: pd.DataFrame) -> plt.Figure:
    """Distributions of utterance duration and following pause per class (log scale)."""
    columns = {"acoustic_duration": "utterance duration (s)", "duration_pause": "pause after the utterance (s)"}
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.6))
    for ax, (column, title) in zip(axes, columns.items()):
        data = utterances[[column, "label"]].dropna()
        # A log axis cannot show the many pauses of 0 s: they are drawn at 10 ms and said so.
        floor = 0.01
        shown = data.assign(**{column: data[column].clip(lower=floor)})
        sns.ecdfplot(shown, x=column, hue="label", hue_order=list(LABELS), palette=LABEL_COLORS,
                     log_scale=True, ax=ax, legend=False)
        zero = (data[column] < floor).mean()
        ax.set(xlabel=title, ylabel="share of utterances" if ax is axes[0] else "",
               title=f"{title.split(' (')[0]}" + (f" ({zero:.0%} below {floor * 1000:.0f} ms)" if zero else ""))
    _label_legend(axes[1], loc="lower right")
    sns.despine(fig)
    fig.tight_layout()
    return fig


def plot_session_timeline(utterances: pd.DataFrame, session: str, span: tuple[float, float] | None = None) -> plt.Figure:
    """Draw one session's utterances as bars per speaker, coloured by their label, with
    the topics shaded; ``span`` limits the time axis (seconds from the session's start)."""
    rows = utterances[utterances["session"] == session]
    if rows.empty:
        raise ValueError(f"session {session!r} is not in the table")
    topics = topic_index(rows)
    speakers = sorted(rows["active"].unique())
    fig, ax = plt.subplots(figsize=(11, 0.6 * len(speakers) + 1.6))
    for topic, block in rows.groupby(topics):
        if topic % 2:
            ax.axvspan(block["start_0"].min(), block["end_0"].max(), color="0.93", zorder=0)
    for y, speaker in enumerate(speakers):
        mine = rows[rows["active"] == speaker]
        ax.broken_barh(list(zip(mine["start_0"], mine["end_0"] - mine["start_0"])), (y - 0.35, 0.7),
                       facecolors=[LABEL_COLORS[label] for label in mine["label"]])
    ax.set(yticks=range(len(speakers)), yticklabels=[f"P{s + 1}" for s in speakers],
           xlabel="time from the session's start (s)",
           title=f"Session {session}: utterances by speaker, coloured by label (grey bands: topics)")
    if span is not None:
        ax.set_xlim(*span)
    _label_legend(ax, loc="upper center", bbox_to_anchor=(0.5, -0.35), ncol=3)
    sns.despine(ax=ax, left=True)
    fig.tight_layout()
    return fig


def plot_sample_times(offsets: pd.DataFrame) -> plt.Figure:
    """Dots at the median time of each sequential sample, per sensor, around the end of
    the utterance (from :func:`topicutils.describe.stamp_offsets`)."""
    fig, ax = plt.subplots(figsize=(9, 1.8))
    for y, sensor in enumerate(offsets.columns):
        ax.plot(offsets[sensor], np.full(len(offsets), y), "o", ms=5, label=sensor)
    ax.axvline(0, color="0.3", lw=1, ls="--")
    ax.text(0.03, len(offsets.columns) - 0.6, "end of utterance", fontsize=8, color="0.3")
    ax.set(yticks=range(len(offsets.columns)), yticklabels=offsets.columns, ylim=(-0.6, len(offsets.columns) - 0.3),
           xlabel="median sample time relative to the utterance's end (s)")
    sns.despine(ax=ax, left=True)
    fig.tight_layout()
    return fig
