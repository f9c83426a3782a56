"""A dataset session lived again as the robot would: one decision at the end of each
utterance, in order, with only the utterances so far, and how those decisions fare.

A topic *end* is a run of consecutive *appropriate*/*needed* utterances; the robot
*catches* it if it says "change" at one of them, *late* by the number of utterances (and
seconds) from the run's first. An *untimely* change is one said where the annotation is
*not appropriate*: the robot would interrupt a live topic.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from topicutils.data.state import robot_events
from topicutils.protocol.tasks import NOT_APPROPRIATE
from topicutils.robot.moderator import Moderator, ModeratorError
from topicutils.studies.sessionwise import topic_ends

TIMELINE_COLUMNS = ["utterance", "start", "end", "participant", "label", "decision", "p_change", "rule"]


def replay(moderator: Moderator, session: pd.DataFrame, offline: bool = False) -> pd.DataFrame:
    """Decide after every utterance of one session (rows of :func:`load_utterances`, in
    time order), refusing a moderator trained on that session. ``offline`` z-scores each
    participant with all their utterances in the session (the paper's way), not online."""
    if session.empty or session["session"].nunique() != 1:
        raise ModeratorError("replay one session at a time (got "
                             f"{session['session'].nunique() if len(session) else 'no'} sessions)")
    name = str(session["session"].iloc[0])
    if name in moderator.metadata.get("training_sessions", []):
        raise ModeratorError(f"the moderator was trained on session {name}: replay it on a session it has not seen")
    rows = session.sort_values("end")
    moderator.start(rows["participant"].unique(), rows if offline else None)
    records = []
    for kind, index in _stream(moderator, rows):
        if kind == "topic":
            moderator.new_topic()
            continue
        if kind == "follow_up":
            moderator.follow_up()
            continue
        row = rows.loc[index]
        decision = moderator.decide(row)
        change = [p for c, p in decision.probabilities.items() if c != NOT_APPROPRIATE]
        records.append(dict(utterance=len(records), start=row["start"], end=row["end"], participant=row["participant"],
                            label=str(row["label"]), decision=decision.decision,
                            p_change=float(sum(change)), rule=decision.rule))
    return pd.DataFrame(records, columns=TIMELINE_COLUMNS)


def _stream(moderator: Moderator, rows: pd.DataFrame) -> list[tuple[str, object]]:
    """The utterances in order, with the robot's topic changes and follow-up questions
    between them for a moderator that keeps the discussion's state
    (:func:`topicutils.data.state.robot_events`)."""
    if not moderator.reads_state:
        return [("utterance", index) for index in rows.index]
    missing = rows.index[rows["duration_pause"].isna()]
    if len(missing):
        raise ModeratorError(f"utterance(s) {list(rows.loc[missing, 'utterance'])} of session "
                             f"{rows['session'].iloc[0]} have no pause in the dataset (the recording ended): a "
                             "moderator that reads the silence cannot decide there; replay the paper's sessions")
    return robot_events(rows)


def judge(timeline: pd.DataFrame, column: str = "decision") -> dict:
    """How the decisions of ``column`` (``decision``: the model; ``rule``: the robot's
    rule) fare over a replayed session: untimely changes, topic ends caught, and how late."""
    change = timeline[column].to_numpy(dtype=str) != NOT_APPROPRIATE
    live = timeline["label"].to_numpy(dtype=str) == NOT_APPROPRIATE
    ends = topic_ends(timeline["label"])
    lags, seconds = [], []
    for first, last in ends:
        said = np.flatnonzero(change[first:last + 1])
        if len(said):
            lags.append(int(said[0]))
            seconds.append(float(timeline["end"].iloc[first + said[0]] - timeline["end"].iloc[first]))
    return {"utterances": len(timeline), "changes": int(change.sum()), "untimely": int((change & live).sum()),
            "untimely_share": float((change & live).sum() / max(live.sum(), 1)),
            "topic_ends": len(ends), "caught": len(lags), "caught_share": len(lags) / max(len(ends), 1),
            "mean_lag_utterances": float(np.mean(lags)) if lags else float("nan"),
            "mean_lag_seconds": float(np.mean(seconds)) if seconds else float("nan")}


def _scores(timeline: pd.DataFrame, column: str) -> dict:
    """Step 1's macro F1 of a column of decisions, and how they fare (:func:`judge`)."""
    from sklearn.metrics import f1_score

    truth = np.where(timeline["label"].to_numpy(dtype=str) == NOT_APPROPRIATE, 0, 1)
    said = np.where(timeline[column].to_numpy(dtype=str) == NOT_APPROPRIATE, 0, 1)
    return {"f1_macro": float(f1_score(truth, said, average="macro", labels=[0, 1], zero_division=0)), **judge(timeline, column)}


def replay_every_session(utterances: pd.DataFrame, sessions=None, progress: bool = True, offline: bool = True,
                         **training) -> tuple[dict, pd.DataFrame]:
    """Leave each session out in turn: train a moderator on the others (``training``: as
    :func:`topicutils.robot.moderator.train_moderator` takes it), replay the session online and
    (``offline``) offline; return the online timelines by session and one row per session and
    way of deciding (column ``model``: ``online``, ``offline``, ``rule``) with its scores, in the
    runner's columns (``task``, ``holdout_session``, ``f1_macro``: :mod:`topicutils.studies.sessionwise` reads them)."""
    from tqdm.auto import tqdm

    from topicutils.robot.moderator import train_moderator

    sessions = sorted(utterances["session"].unique()) if sessions is None else list(sessions)
    timelines, rows = {}, []
    for name in tqdm(sessions, desc="sessions replayed", disable=not progress):
        others = sorted(set(utterances["session"]) - {name})
        moderator = train_moderator(utterances, sessions=others, **training)
        session = utterances[utterances["session"] == name]
        online = replay(moderator, session)
        timelines[name] = online
        size = int(session["group_size"].iloc[0])
        ways = [("online", online, "decision"), ("rule", online, "rule")]
        if offline:
            ways.insert(1, ("offline", replay(moderator, session, offline=True), "decision"))
        for way, timeline, column in ways:
            rows.append(dict(task="step1", holdout_session=name, group_size=size, model=way, **_scores(timeline, column)))
    return timelines, pd.DataFrame(rows)


def replay_feature_sets(utterances: pd.DataFrame, feature_sets: dict[str, str], sessions=None, progress: bool = True,
                        **training) -> pd.DataFrame:
    """:func:`replay_every_session` online for each feature set (``feature_sets``: a name for
    the table → the set), the rule once: one row per session and way of deciding, the
    feature set's name as the ``model``."""
    parts = []
    for i, (name, features) in enumerate(feature_sets.items()):
        _, rows = replay_every_session(utterances, sessions, progress, offline=False, features=features, **training)
        keep = rows["model"] == "online" if i else rows["model"].isin(["online", "rule"])
        parts.append(rows[keep].assign(model=rows.loc[keep, "model"].replace({"online": name})))
    return pd.concat(parts, ignore_index=True)
