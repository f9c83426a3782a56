"""Names and groups of the dataset's columns.

The aggregated table has 97 columns (the dataset's README describes each): nine of
utterance information and 88 features. A feature is one signal, of the speaker or (the
mean over) the listeners, summarised over the 2 s before the utterance's end or the 2 s
after it. :func:`feature_table` lays these parts out so that feature sets (acoustic only,
Kinect only, speaker only, before only, ...) are a filter rather than a list typed by hand.
"""

from __future__ import annotations

from itertools import product

import pandas as pd

#: The paper's three classes, in the order of urgency.
LABELS = ("not appropriate", "appropriate", "needed")
#: The label of a session's first utterance, which has no annotation and no features.
UNLABELLED = "none"
#: Ordered categorical type of the ``label`` column.
LABEL_DTYPE = pd.CategoricalDtype(list(LABELS), ordered=True)

#: Columns describing the utterance. Never model features: ``next_speaker`` is the robot's
#: later action and ``duration_pause``/``amount_speech`` drive the robot's own heuristic.
UTTERANCE_INFO = ("start", "end", "active", "annotation", "start_0", "end_0",
                  "duration_pause", "next_speaker", "amount_speech")

_VOICE = ("jitterLocal_sma3nz", "shimmerLocaldB_sma3nz", "HNRdBACF_sma3nz")
_STATS = ("mean", "std", "min", "max")
_KINECT = ("spine_x", "spine_y", "left_hand_x", "left_hand_y", "left_hand_z",
           "right_hand_x", "right_hand_y", "right_hand_z", "head_to_robot")
_ROLES = ("speaker", "listeners")
_WINDOWS = ("before", "after")


def _acoustic_columns() -> list[str]:
    before = [f"acoustic_{v}_before" for v in _VOICE] + ["acoustic_duration"]
    before += [f"acoustic_{s}_{t}_before" for s, t in product(("energy", "pitch"), _STATS)]
    after = [f"acoustic_energy_{t}_after" for t in _STATS]
    return before + after


def _kinect_columns() -> list[str]:
    return [f"kinect_{signal}{grad}_{role}_{window}"
            for window, role, grad, signal in product(_WINDOWS, _ROLES, ("", "_grad"), _KINECT)]


#: The 88 feature columns: 16 acoustic (speaker only) and 72 from the Kinect.
FEATURE_COLUMNS = tuple(_acoustic_columns() + _kinect_columns())
#: Every column an aggregated-features CSV must have.
AGGREGATED_COLUMNS = tuple(UTTERANCE_INFO) + FEATURE_COLUMNS

#: The 47 signals of the sequential JSON (4 Hz, 17 samples per utterance).
SEQUENCE_SIGNALS = tuple(
    [f"acoustic_{v}" for v in _VOICE]
    + [f"acoustic_{s}_{t}" for s, t in product(("energy", "pitch"), _STATS)]
    + [f"kinect_{signal}{grad}_{role}" for role, grad, signal in product(_ROLES, ("", "_grad"), _KINECT)]
)
#: Sample times of the sequential features, in seconds from the utterance's end.
SEQUENCE_OFFSETS = tuple((i - 8) / 4 for i in range(17))


def _describe(column: str) -> dict[str, str]:
    """Split one feature name into modality, signal, statistic, role, window and kind."""
    parts = column.split("_")
    window = parts[-1] if parts[-1] in _WINDOWS else "utterance"
    if column.startswith("acoustic_"):
        body = column.removeprefix("acoustic_").removesuffix(f"_{window}")
        signal, _, stat = body.rpartition("_") if body.split("_")[-1] in _STATS else (body, "", "mean")
        return dict(modality="acoustic", signal=signal, stat=stat, role="speaker",
                    window=window, kind="value")
    body = column.removeprefix("kinect_").removesuffix(f"_{window}")
    signal, _, role = body.rpartition("_")
    kind = "grad" if signal.endswith("_grad") else "value"
    signal = signal.removesuffix("_grad")
    modality = "head" if signal.startswith("head") else "hands" if "hand" in signal else "body"
    return dict(modality=modality, signal=signal, stat="mean", role=role, window=window, kind=kind)


def feature_table(columns: tuple[str, ...] = FEATURE_COLUMNS) -> pd.DataFrame:
    """Return one row per feature column with its modality, signal, statistic, role,
    window (``before``/``after`` the utterance's end) and kind (``value`` or ``grad``)."""
    table = pd.DataFrame([_describe(c) for c in columns], index=pd.Index(columns, name="column"))
    table["source"] = table["modality"].map(lambda m: "acoustic" if m == "acoustic" else "kinect")
    return table


def feature_set(name: str) -> list[str]:
    """Return the columns of a named feature set: ``all`` (the 88), ``acoustic``, ``kinect``,
    ``state`` (the discussion's state, :mod:`topicutils.data.state`), several joined by ``+``
    (``all+state``), less sets or columns after ``-`` (``all+state-state_silence``)."""
    kept, *dropped = name.split("-")
    if dropped:
        gone = {c for part in dropped for c in (feature_set(part) if part in _SETS else [part])}
        unknown = gone - set(feature_set(kept))
        if unknown:
            raise ValueError(f"feature set {name!r} removes {sorted(unknown)}, which {kept!r} does not have")
        return [c for c in feature_set(kept) if c not in gone]
    if "+" in name:
        return list(dict.fromkeys(c for part in name.split("+") for c in feature_set(part)))
    table = feature_table()
    if name == "all":
        return list(table.index)
    if name in ("acoustic", "kinect"):
        return list(table.index[table["source"] == name])
    if name == "state":
        from topicutils.data.state import STATE_COLUMNS  # the state's module reads the dataset, which reads this one

        return list(STATE_COLUMNS)
    raise ValueError(f"unknown feature set {name!r}; choose {', '.join(map(repr, _SETS))}, several joined by '+', "
                     "less sets or columns after '-'")


#: The named feature sets that :func:`feature_set` combines.
_SETS = ("all", "acoustic", "kinect", "state")


def sequence_signal(column: str) -> str | None:
    """Return the sequential signal an aggregated column summarises (``None`` for the
    utterance's duration, which has no 4 Hz counterpart)."""
    signal = column.removesuffix("_before").removesuffix("_after")
    return signal if signal in SEQUENCE_SIGNALS else None
