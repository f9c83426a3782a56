"""Body, hand and head features from Azure Kinect body tracking, named as the dataset names them.

The paper computes, from the Kinect's body joints (Hadjiantonis et al., 2024, Sec. III):
the chest relative to the pelvis in x and y (leaning forward or sideways), each hand in
3-D relative to the chest, the temporal differences of these, and the head's direction
relative to the robot mapped to three values: for the speaker 0 looking at the robot, 1
at a listener, −1 elsewhere; for a listener 0 the robot, 1 the speaker, −1 elsewhere.

Input is the Body Tracking SDK's JSON export (``frames`` → ``bodies`` → 32
``joint_positions`` in millimetres, camera coordinates: x right, y down, z away from the
camera). Choices the paper leaves open, stated here:

- positions are in metres in the camera's axes;
- the head faces along the horizontal (x–z) vector from ``HEAD`` to ``NOSE``; it looks at
  a target when the angle to it is within ``tolerance`` degrees (20 by default); the
  robot's position is a parameter (the camera stood behind the robot);
- a temporal difference is the absolute change between successive frames, and a
  window's value its mean (the published differences are never negative);
- a window's value of a position is its mean over the frames in it; the listeners' value
  is the mean over the listeners; a participant absent from every frame of a window
  gives NaN there (reported by :func:`coverage`);
- body ids are matched to participants by the caller, or by :func:`match_bodies`: the
  most tracked bodies, ordered left to right in the camera's view.
"""

from __future__ import annotations

import json
import warnings
from pathlib import Path

import numpy as np
import pandas as pd

from topicutils.extraction.voice import RecordingError

#: The Azure Kinect Body Tracking SDK's 32 joints, in the order of its exports.
JOINTS = ("PELVIS", "SPINE_NAVEL", "SPINE_CHEST", "NECK", "CLAVICLE_LEFT", "SHOULDER_LEFT", "ELBOW_LEFT", "WRIST_LEFT",
          "HAND_LEFT", "HANDTIP_LEFT", "THUMB_LEFT", "CLAVICLE_RIGHT", "SHOULDER_RIGHT", "ELBOW_RIGHT", "WRIST_RIGHT",
          "HAND_RIGHT", "HANDTIP_RIGHT", "THUMB_RIGHT", "HIP_LEFT", "KNEE_LEFT", "ANKLE_LEFT", "FOOT_LEFT", "HIP_RIGHT",
          "KNEE_RIGHT", "ANKLE_RIGHT", "FOOT_RIGHT", "HEAD", "NOSE", "EYE_LEFT", "EAR_LEFT", "EYE_RIGHT", "EAR_RIGHT")
USED = ("PELVIS", "SPINE_CHEST", "HAND_LEFT", "HAND_RIGHT", "HEAD", "NOSE")
#: The position signals, by the dataset's names (without role and window).
POSITIONS = ("spine_x", "spine_y", "left_hand_x", "left_hand_y", "left_hand_z", "right_hand_x", "right_hand_y",
             "right_hand_z")
SIGNALS = POSITIONS + ("head_to_robot",)


def read_body_tracking(path) -> pd.DataFrame:
    """The joints the features use, read from an export file (see :func:`joints_from_export`)."""
    path = Path(path)
    try:
        export = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError) as error:
        raise RecordingError(f"{path}: not a readable body-tracking JSON file ({error})") from None
    return joints_from_export(export, str(path))


def joints_from_export(export: dict, path: str = "the export") -> pd.DataFrame:
    """The joints the features use, one row per frame and body: ``time`` (seconds from the
    recording's start), ``body_id`` and ``<JOINT>_x/_y/_z`` in metres."""
    if not isinstance(export, dict) or not isinstance(export.get("frames"), list):
        raise RecordingError(f"{path}: expected the Body Tracking SDK's export, an object with a 'frames' list")
    names = export.get("joint_names", JOINTS)
    index = {name: names.index(name) for name in USED if name in names}
    if len(index) < len(USED):
        raise RecordingError(f"{path}: its joint_names lack {sorted(set(USED) - set(index))}")
    rows = []
    for f, frame in enumerate(export["frames"]):
        if "timestamp_usec" not in frame:
            raise RecordingError(f"{path}, frame {f}: no timestamp_usec")
        for body in frame.get("bodies") or []:
            positions = np.asarray([[np.nan] * 3 if p is None else p for p in body.get("joint_positions", [])],
                                   dtype=float)  # a joint the tracker lost may be written as null
            if positions.shape != (len(names), 3):
                raise RecordingError(f"{path}, frame {f}, body {body.get('body_id')}: joint_positions has shape "
                                     f"{positions.shape}, expected ({len(names)}, 3)")
            row = {"time": frame["timestamp_usec"] / 1e6, "body_id": int(body["body_id"])}
            for name, i in index.items():
                row |= {f"{name}_{axis}": positions[i, a] / 1000 for a, axis in enumerate("xyz")}
            rows.append(row)
    if not rows:
        raise RecordingError(f"{path}: no frame has a body; was anyone in the camera's view?")
    return pd.DataFrame(rows)


def match_bodies(joints: pd.DataFrame, n_participants: int) -> dict[int, int]:
    """Body id → participant: the ``n_participants`` most tracked bodies, numbered left to
    right in the camera's view (by their mean pelvis x)."""
    counts = joints["body_id"].value_counts()
    if len(counts) < n_participants:
        raise RecordingError(f"the body tracking has {len(counts)} bodies, fewer than the {n_participants} "
                             "participants: give body_ids by hand")
    chosen = counts.index[:n_participants]
    order = joints[joints["body_id"].isin(chosen)].groupby("body_id")["PELVIS_x"].mean().sort_values().index
    return {int(body): k for k, body in enumerate(order)}


def _facing(frame) -> np.ndarray:
    """Horizontal unit vectors the heads face (rows: frames; ``frame``: the joints' columns by name)."""
    vector = np.column_stack([frame["NOSE_x"] - frame["HEAD_x"], frame["NOSE_z"] - frame["HEAD_z"]])
    return vector / np.linalg.norm(vector, axis=1, keepdims=True)


def _looks_at(head: np.ndarray, facing: np.ndarray, target: np.ndarray, tolerance: float) -> np.ndarray:
    direction = target - head
    with np.errstate(invalid="ignore", divide="ignore"):  # a target at the head itself: looked at by no one
        direction = direction / np.linalg.norm(direction, axis=-1, keepdims=True)
        return np.einsum("...i,...i->...", facing, direction) >= np.cos(np.radians(tolerance))


#: The position signals: a joint's coordinate relative to a base joint's.
_PARTS = {"spine_x": ("SPINE_CHEST", "PELVIS", "x"), "spine_y": ("SPINE_CHEST", "PELVIS", "y"),
          **{f"{side}_hand_{a}": (f"HAND_{side.upper()}", "SPINE_CHEST", a) for side in ("left", "right") for a in "xyz"}}


#: The joints' coordinates the signals are computed from (columns of :func:`joints_from_export`).
COORDINATES = tuple(sorted({f"{joint}_{axis}" for joint, base, axis in _PARTS.values()}
                           | {f"{base}_{axis}" for joint, base, axis in _PARTS.values()}
                           | {"HEAD_x", "HEAD_z", "NOSE_x", "NOSE_z"}))


def participant_signals(joints: pd.DataFrame, body_ids: dict[int, int], speaker_of, robot=(0.0, 0.0, 0.3),
                        tolerance: float = 20.0) -> pd.DataFrame:
    """Per frame and participant: the position signals and ``head_to_robot`` (0 robot,
    1 the other role, −1 elsewhere), given ``speaker_of(times) -> speaker per frame``
    (−1 where nobody speaks: then everyone's "other" is every other participant)."""
    columns = {name: joints[name].to_numpy(dtype=float) for name in ("time", "body_id", *COORDINATES)}
    return pd.DataFrame(signal_arrays(columns, body_ids, speaker_of, robot, tolerance))


def signal_arrays(columns, body_ids: dict[int, int], speaker_of, robot=(0.0, 0.0, 0.3),
                  tolerance: float = 20.0) -> dict[str, np.ndarray]:
    """:func:`participant_signals` of joints given as arrays (``columns``: ``time``,
    ``body_id`` and the :data:`COORDINATES`, one value per row), as arrays by name: what a
    live decision computes, without a table."""
    times, bodies = np.asarray(columns["time"], dtype=float), np.asarray(columns["body_id"])
    keep = np.flatnonzero(np.isin(bodies, list(body_ids)))
    order = keep[np.argsort(times[keep], kind="stable")]
    column = {name: np.asarray(columns[name], dtype=float)[order] for name in COORDINATES}
    times, ids = times[order], np.array(sorted(body_ids))
    me = np.array([body_ids[i] for i in ids], dtype=int)[np.searchsorted(ids, bodies[order])]
    out = {"time": times, "participant": me}
    for name, (joint, base, axis) in _PARTS.items():
        out[name] = column[f"{joint}_{axis}"] - column[f"{base}_{axis}"]
    head = np.column_stack([column["HEAD_x"], column["HEAD_z"]])
    facing = _facing(column)
    at_robot = _looks_at(head, facing, np.array([robot[0], robot[2]]), tolerance)
    # where each other participant's head is, at the same time (nearest frame of theirs)
    others_at = np.zeros(len(times), dtype=bool)
    speakers = np.asarray(speaker_of(times))
    for other in sorted(set(body_ids.values())):
        theirs = me == other
        if not theirs.any():
            continue
        nearest = np.clip(np.searchsorted(times[theirs], times), 0, int(theirs.sum()) - 1)
        target = head[theirs][nearest]
        relevant = (me != other) & ((speakers == -1) | (me == speakers) | (other == speakers))
        others_at |= relevant & _looks_at(head, facing, target, tolerance)
    out["head_to_robot"] = np.where(at_robot, 0.0, np.where(others_at, 1.0, -1.0))
    return out


def _arrays(signals) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Times, participants and the :data:`SIGNALS` (frames × signals) of a table of
    :func:`participant_signals` or the arrays of :func:`signal_arrays`."""
    values = np.column_stack([np.asarray(signals[name], dtype=float) for name in SIGNALS])
    return np.asarray(signals["time"], dtype=float), np.asarray(signals["participant"]), values


def _window_values(values: np.ndarray) -> np.ndarray:
    """One person's window (``values``: one row per signal, one column per frame): per
    signal, the mean and then the mean absolute step over the frames where the joint was
    tracked; a joint that drops out (NaN) leaves its frames, and the steps next to them, out."""
    n_signals, n_frames = values.shape
    with np.errstate(invalid="ignore"), warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # a window with no tracked frame: NaN, as stated
        means = np.nanmean(values, axis=1) if n_frames else np.full(n_signals, np.nan)
        steps = (np.nanmean(np.abs(np.diff(values, axis=1)), axis=1) if n_frames > 1
                 else np.full(n_signals, np.nan))
    return np.concatenate([means, steps])


def _role_values(signals, speaker: int, start: float, stop: float) -> dict[str, float]:
    """The window's values per role (``signals``: :func:`_arrays`), by the dataset's names but the side."""
    times, people, values = signals
    inside = (times > start) & (times <= stop)
    people, values = people[inside], values[inside]
    names = [f"kinect_{signal}{'_grad' if grad else ''}" for grad in (False, True) for signal in SIGNALS]
    out = {}
    for role, who in (("speaker", people == speaker), ("listeners", people != speaker)):
        per_person = [_window_values(np.ascontiguousarray(values[who & (people == p)].T))
                      for p in np.unique(people[who])]
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)  # a signal nobody's frames give: NaN
            role_values = np.nanmean(per_person, axis=0) if per_person else np.full(len(names), np.nan)
        out |= {f"{name}_{role}": float(value) for name, value in zip(names, role_values)}
    return out


def utterance_features(signals, speaker: int, end: float, window: float = 2.0) -> dict[str, float]:
    """The dataset's 72 Kinect columns of an utterance of ``speaker`` ending at ``end``
    (``signals``: :func:`participant_signals`' table, or :func:`signal_arrays`' arrays)."""
    arrays, out = _arrays(signals), {}
    for side, (start, stop) in (("before", (end - window, end)), ("after", (end, end + window))):
        out |= {f"{name}_{side}": value for name, value in _role_values(arrays, speaker, start, stop).items()}
    return out


def sample_features(signals, speaker: int, end: float, offsets, width: float = 0.5) -> dict[str, np.ndarray]:
    """The Kinect signals of the 4 Hz sequences: at each of ``offsets``, the values of the
    ``width`` seconds up to that time (``signals`` as :func:`utterance_features` takes them)."""
    arrays = _arrays(signals)
    samples = [_role_values(arrays, speaker, end + o - width, end + o) for o in offsets]
    return {name: np.array([s[name] for s in samples]) for name in samples[0]}


def coverage(signals: pd.DataFrame, n_participants: int, duration: float, rate: float = 30.0) -> pd.DataFrame:
    """Per participant, the share of the recording's frames (at ``rate``) in which their
    body was tracked."""
    seen = signals.groupby("participant")["time"].nunique().reindex(range(n_participants), fill_value=0)
    return pd.DataFrame({"participant": seen.index, "tracked_share": (seen / (duration * rate)).clip(upper=1).to_numpy()})
