"""The discussion's state: what the robot knows, beside the 88 features, when it decides.

The paper's features describe one utterance. At its decision, a delay ``d`` after the
utterance's end, the robot also knows the group's silence since then (it hears every
microphone), and the state of the topic it opened itself: when it began, how much has
been said on it, how often it has asked a follow-up question. Each feature is one function
below, whose docstring says what the robot knows at that moment and why it has it then.

**How a topic's start is found.** ``amount_speech`` is the speech on the current topic up to
the utterance's end, as the robot counted it for its own rule. Taken in the order of the
utterances' ends, it only grows within a topic and falls back when a new topic begins: a
topic starts at a session's first utterance and wherever ``amount_speech`` is lower than at
the utterance before. In the public data every such fall follows a turn of the robot
(``next_speaker == -1`` on the utterance before); the robot's other turns are its follow-up
questions, after which the count goes on. :func:`topic_check` counts both, and the labels at
each topic's end.

Everything is computed per session, in the order of the utterances' ends, from rows that
ended no later than the utterance decided on, and from that utterance's pause capped at the
delay: a change after the decision time moves no feature of an earlier decision (the tests
change it and check).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pandas as pd

from topicutils.data.dataset import DatasetError, load_utterances

#: The paper's decision time: 2 s after the utterance's end (Sec. III-A, its annotation).
DECISION_DELAY = 2.0
#: Tolerance, in seconds, below which a smaller ``amount_speech`` is rounding, not a new topic.
RESET_TOLERANCE = 1e-6
#: The columns a state table needs.
STATE_INPUTS = ("session", "start_0", "end_0", "duration_pause", "amount_speech", "next_speaker", "group_size")


def decision_order(utterances: pd.DataFrame) -> pd.DataFrame:
    """The rows sorted as the robot meets its decisions: per session, by the utterance's
    end (then its start; ties keep the table's order)."""
    _require(utterances, ("session", "end_0", "start_0"))
    return utterances.sort_values(["session", "end_0", "start_0"], kind="mergesort")


def _require(utterances: pd.DataFrame, columns) -> None:
    missing = [c for c in columns if c not in utterances.columns]
    if missing:
        raise DatasetError(f"the utterances lack the column(s) {missing} the discussion's state is computed from; "
                           "pass a table from topicutils.data.dataset.load_utterances")


def topic_number(utterances: pd.DataFrame) -> pd.Series:
    """Each utterance's topic within its session, from 0 (indexed like ``utterances``)."""
    starts = topic_starts(utterances)
    ordered = starts.loc[decision_order(utterances).index]
    return (ordered.groupby(utterances["session"], sort=False).cumsum() - 1).reindex(utterances.index).rename("topic")


def topic_starts(utterances: pd.DataFrame) -> pd.Series:
    """Whether each utterance is the first of a topic (indexed like ``utterances``): a
    session's first utterance, one after an utterance without a count of speech, or one whose
    ``amount_speech`` fell below the utterance's before it (see the module's docstring)."""
    _require(utterances, ("amount_speech",))
    ordered = decision_order(utterances)
    speech = ordered["amount_speech"]
    before = speech.groupby(ordered["session"], sort=False).shift(1)
    first = ordered["session"].ne(ordered["session"].shift(1))
    starts = first | before.isna() | (speech < before - RESET_TOLERANCE)
    return starts.reindex(utterances.index)


# -- the features: one function each, per session in decision order ---------------------

def silence(session: pd.DataFrame, delay: float) -> np.ndarray:
    """The group's silence since the utterance ended, in seconds, capped at the delay. The
    robot hears every microphone, so at the decision time it knows whether anyone spoke; a
    pause longer than the delay is not known yet, so it counts as the delay. NaN where the
    dataset has no pause (a session's last utterance)."""
    return np.minimum(session["duration_pause"].to_numpy(float), delay)


def topic_speech(session: pd.DataFrame, delay: float) -> np.ndarray:
    """Seconds of speech on the current topic up to the utterance's end (the dataset's
    ``amount_speech``): the count the robot keeps for its own rule, known at the end."""
    return session["amount_speech"].to_numpy(float)


def _topic_number(session: pd.DataFrame) -> np.ndarray:
    return np.cumsum(topic_starts(session).to_numpy()) - 1


def topic_index(session: pd.DataFrame, delay: float) -> np.ndarray:
    """How many topics came before the current one in the session (0 for the first). The
    robot opened every topic itself, so it counts them."""
    return _topic_number(session).astype(float)


def topic_seconds(session: pd.DataFrame, delay: float) -> np.ndarray:
    """Seconds from the start of the topic's first utterance to this utterance's end. The
    robot opened the topic and heard its first answer begin; it knows this at the end."""
    number = _topic_number(session)
    began = session["start_0"].groupby(number).transform("first").to_numpy(float)
    return session["end_0"].to_numpy(float) - began


def topic_utterances(session: pd.DataFrame, delay: float) -> np.ndarray:
    """How many utterances have ended on the topic, this one included. Each is an utterance
    the robot heard end, at or before this one's end."""
    number = _topic_number(session)
    return (pd.Series(number).groupby(number).cumcount() + 1).to_numpy(float)


def topic_prompts(session: pd.DataFrame, delay: float) -> np.ndarray:
    """How many follow-up questions the robot has asked on the topic: its turns after
    utterances of the topic decided before this one (``next_speaker == -1``) that began
    before this utterance ended. The robot spoke them itself; the turn after this utterance, which comes
    after the decision, is not counted."""
    number = _topic_number(session)
    ends = session["end_0"].to_numpy(float)
    spoke = (session["next_speaker"].to_numpy(float) == -1)
    began = ends + session["duration_pause"].to_numpy(float)  # the robot's turn begins when the pause ends
    counts = np.zeros(len(session))
    for i in range(len(session)):
        earlier = (number == number[i]) & spoke & (np.arange(len(session)) < i) & (began <= ends[i])
        counts[i] = earlier.sum()
    return counts


def session_seconds(session: pd.DataFrame, delay: float) -> np.ndarray:
    """Seconds from the session's beginning to the utterance's end (``end_0``): the robot's
    own clock."""
    return session["end_0"].to_numpy(float)


def group_size(session: pd.DataFrame, delay: float) -> np.ndarray:
    """The number of participants: the robot sees them from the start."""
    return session["group_size"].to_numpy(float)


#: The state's features by column name: each a function of one session's rows in decision
#: order and the delay.
STATE_FEATURES: dict[str, Callable[[pd.DataFrame, float], np.ndarray]] = {
    "state_silence": silence,
    "state_topic_speech": topic_speech,
    "state_topic_seconds": topic_seconds,
    "state_topic_utterances": topic_utterances,
    "state_topic_index": topic_index,
    "state_topic_prompts": topic_prompts,
    "state_session_seconds": session_seconds,
    "state_group_size": group_size,
}
#: The state's columns, in a fixed order.
STATE_COLUMNS = tuple(STATE_FEATURES)


def discussion_state(utterances: pd.DataFrame, delay: float = DECISION_DELAY) -> pd.DataFrame:
    """The discussion's state at each utterance's decision, ``delay`` seconds after its end:
    one column per feature of :data:`STATE_FEATURES`, indexed like ``utterances``. The rows
    given are the speech the robot heard: pass whole sessions (``load_utterances(
    include_unlabelled=True)``), and filter afterwards."""
    if not np.isfinite(delay) or delay < 0:
        raise ValueError(f"the decision delay must be a finite number of seconds >= 0, not {delay!r}")
    _require(utterances, STATE_INPUTS)
    ordered = decision_order(utterances)
    labelled = ordered["label"].notna() if "label" in ordered else pd.Series(True, index=ordered.index)
    unknown = ordered["amount_speech"].isna() & labelled
    if unknown.any():
        row = unknown.idxmax()
        raise DatasetError(f"utterance {ordered.at[row, 'session']}/{row} (table row {row}) has no amount_speech, "
                           "which the topic's state is counted from; restore the session's CSV "
                           "(python -m topicutils.data.fetch --force)")
    frames = []
    for _, session in ordered.groupby("session", sort=False):
        frames.append(pd.DataFrame({name: feature(session, delay) for name, feature in STATE_FEATURES.items()},
                                   index=session.index))
    return pd.concat(frames).reindex(utterances.index)


def with_state(utterances: pd.DataFrame, full: pd.DataFrame | None = None,
               delay: float = DECISION_DELAY) -> pd.DataFrame:
    """``utterances`` with the state's columns added, computed on ``full``: the whole
    sessions the rows come from (default: ``utterances`` themselves), matched by session
    and utterance number."""
    full = utterances if full is None else full
    state = discussion_state(full, delay)
    keys = pd.MultiIndex.from_frame(full[["session", "utterance"]])
    wanted = pd.MultiIndex.from_frame(utterances[["session", "utterance"]])
    absent = ~wanted.isin(keys)
    if absent.any():
        session, number = wanted[absent.argmax()]
        raise DatasetError(f"utterance {number} of session {session} is not among the full sessions' rows; "
                           "pass the sessions the table was filtered from")
    state = state.set_axis(keys).reindex(wanted).set_axis(utterances.index)
    return pd.concat([utterances, state], axis=1)


class StateTracker:
    """The discussion's state kept online, as the robot keeps it during a discussion: the
    same features as :func:`discussion_state`, from events in the order they happen. The
    robot says when it opens a topic (:meth:`new_topic`; the first opens with the tracker)
    and when it asks a follow-up question (:meth:`follow_up`); :meth:`observe` takes each
    utterance as it ends, with the silence so far, and returns its state."""

    #: What an utterance must carry for its state: its times on the discussion's clock
    #: (seconds from its beginning), the speech on the topic so far, the silence since it ended.
    FIELDS = ("start_0", "end_0", "amount_speech", "duration_pause")

    def __init__(self, group_size: int, delay: float = DECISION_DELAY):
        if not np.isfinite(delay) or delay < 0:
            raise ValueError(f"the decision delay must be a finite number of seconds >= 0, not {delay!r}")
        self.group_size, self.delay = int(group_size), float(delay)
        self.topic = -1
        self.new_topic()

    def new_topic(self) -> None:
        """The robot has just opened a new topic."""
        self.topic += 1
        self.began: float | None = None
        self.utterances = 0
        self.prompts = 0

    def follow_up(self) -> None:
        """The robot has just asked a follow-up question on the current topic."""
        self.prompts += 1

    def observe(self, utterance) -> dict[str, float]:
        """The state at the decision on an utterance that has just ended (a mapping with
        :attr:`FIELDS`; ``duration_pause`` is the silence since its end, which is capped at
        the delay); counts the utterance on the topic."""
        values = {}
        for name in self.FIELDS:
            value = utterance.get(name) if hasattr(utterance, "get") else None
            try:
                values[name] = float(value)
            except (TypeError, ValueError):
                raise ValueError(f"the utterance's {name!r} is {value!r}: the discussion's state needs it as a number "
                                 f"of seconds ({', '.join(self.FIELDS)})") from None
            if not np.isfinite(values[name]):
                raise ValueError(f"the utterance's {name!r} is {value!r}, not a finite number of seconds: the "
                                 "discussion's state needs every one of " + ", ".join(self.FIELDS))
        if self.began is None:
            self.began = values["start_0"]
        self.utterances += 1
        return {"state_silence": min(values["duration_pause"], self.delay),
                "state_topic_speech": values["amount_speech"], "state_topic_seconds": values["end_0"] - self.began, "state_topic_utterances": float(self.utterances),
                "state_topic_index": float(self.topic), "state_topic_prompts": float(self.prompts),
                "state_session_seconds": values["end_0"], "state_group_size": float(self.group_size)}


def robot_events(session: pd.DataFrame) -> list[tuple[str, object]]:
    """One session of the dataset as the stream a robot meets: ``("topic", None)`` where
    the robot opened a topic, ``("follow_up", None)`` where it asked a follow-up question
    on the current topic, ``("utterance", index)`` as each utterance ends, in order, so that
    :class:`StateTracker` fed with them gives :func:`discussion_state`'s values."""
    ordered = decision_order(session)
    starts = topic_starts(ordered).to_numpy()
    number = np.cumsum(starts) - 1
    spoke = ordered["next_speaker"].to_numpy(float) == -1
    ends = ordered["end_0"].to_numpy(float)
    turns = ends + ordered["duration_pause"].to_numpy(float)
    counted = np.zeros(len(ordered), dtype=bool)
    events: list[tuple[str, object]] = []
    for i, index in enumerate(ordered.index):
        if starts[i] and i > 0:
            events.append(("topic", None))
        due = spoke & ~counted & (number == number[i]) & (turns <= ends[i]) & (np.arange(len(ordered)) < i)
        for _ in range(int(due.sum())):
            events.append(("follow_up", None))
        counted |= due
        events.append(("utterance", index))
    return events


def topic_check(utterances: pd.DataFrame) -> pd.DataFrame:
    """How the topics found agree with the robot's turns and the annotations, one row per
    session: its topics; the robot's turns; the topic changes (a topic's start right after a
    robot's turn); the robot's other turns (its follow-up questions, and a closing turn after
    the session's last utterance); topic starts with no robot turn before them (none
    expected); and the labels of the utterances after which the robot changed the topic."""
    ordered = decision_order(utterances)
    starts = topic_starts(ordered)
    robot = ordered["next_speaker"].eq(-1)
    first = ordered["session"].ne(ordered["session"].shift(1))
    after_robot = robot.groupby(ordered["session"], sort=False).shift(1, fill_value=False).astype(bool)
    before_start = starts.groupby(ordered["session"], sort=False).shift(-1, fill_value=False).astype(bool)
    table = pd.DataFrame({"topics": starts, "robot_turns": robot, "changes": starts & after_robot & ~first,
                          "starts_without_robot": starts & ~after_robot & ~first})
    table = table.groupby(ordered["session"], sort=False).sum().astype(int)
    table["follow_ups"] = table["robot_turns"] - table["changes"]
    if "label" in ordered:
        labels = ordered.loc[before_start & robot, "label"].astype(str)
        ends = pd.crosstab(ordered.loc[labels.index, "session"], labels).add_prefix("changed after ")
        table = table.join(ends).fillna(0).astype(int)
    return table.reset_index()


def load_with_state(data_dir=None, delay: float = DECISION_DELAY, **load) -> pd.DataFrame:
    """:func:`~topicutils.data.dataset.load_utterances` (with its keyword arguments ``load``)
    and the discussion's state at ``delay``, computed on the whole sessions."""
    whole = load_utterances(data_dir, include_unlabelled=True)
    return with_state(load_utterances(data_dir, **load), whole, delay)
