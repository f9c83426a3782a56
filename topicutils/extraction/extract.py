"""From raw recordings to the dataset's schema: utterances, acoustic and body features.

A lab with close-talk microphones and an Azure Kinect has WAV files and a body-tracking
export, not the dataset's CSVs. :func:`extract_session` turns them into the dataset's two
files for one session, which :func:`topicutils.data.dataset.load_utterances` and
:func:`topicutils.data.sequences.load_sequences` read unchanged (with ``include_unlabelled=True``
where no annotation is given), so a trained moderator can replay the lab's own session:

1. utterances from voice activity (:mod:`topicutils.extraction.voice`: the paper's 750 ms rule,
   crosstalk to the louder channel, speaker = channel);
2. acoustic features of the speaker's channel (:mod:`topicutils.extraction.acoustics`: openSMILE's
   eGeMAPSv02 descriptors, its log energy);
3. body, hand and head features of every participant (:mod:`topicutils.extraction.body`);
4. the 4 Hz sequences, 17 samples from 2 s before to 2 s after each utterance's end, each
   summarising the ``width`` (0.5 s) up to it.

A folder for :func:`extract_folder` holds ``<participant>.wav`` files (sorted by name:
the first is speaker 0) or one multichannel ``audio.wav``, a ``body.json`` export, and an
optional ``session.json`` with ``recording_start`` (Unix seconds), ``topic_starts``
(seconds), ``body_ids`` (``{"<body id>": participant}``), ``robot`` ([x, y, z] metres in
the camera's coordinates) and ``annotations`` (one label per utterance).
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from topicutils.data.dataset import AGGREGATED_DIR, AGGREGATED_SUFFIX, SEQUENTIAL_DIR, SEQUENTIAL_SUFFIX
from topicutils.data.features import AGGREGATED_COLUMNS, SEQUENCE_OFFSETS, SEQUENCE_SIGNALS, UNLABELLED
from topicutils.extraction import acoustics, body
from topicutils.extraction.voice import RecordingError, read_channels, utterances_from_audio
from topicutils.utils.cache import atomic_json, atomic_write


def _speaker_at(utterances: pd.DataFrame):
    """A function: times → the speaker at each (the utterance in progress; −1 if none)."""
    starts, ends, speakers = (utterances[c].to_numpy() for c in ("start_0", "end_0", "active"))

    def speaker_of(times):
        times = np.asarray(times)[:, None]
        inside = (times >= starts[None]) & (times <= ends[None])
        return np.where(inside.any(axis=1), speakers[np.argmax(inside, axis=1)], -1)

    return speaker_of


def extract_session(channels: np.ndarray, rate: int, joints: pd.DataFrame, *, body_ids: dict | None = None,
                    recording_start: float = 0.0, topic_starts=(), robot=(0.0, 0.0, 0.3), annotations=None,
                    width: float = 0.5, **detector) -> tuple[pd.DataFrame, list[dict]]:
    """The dataset's aggregated rows (its 97 columns) and sequential entries of a
    recording: ``channels`` (participants, samples) at ``rate``, ``joints`` from
    :func:`topicutils.extraction.body.read_body_tracking` (times in seconds from the same start)."""
    utterances = utterances_from_audio(channels, rate, recording_start, topic_starts, **detector)
    n = len(channels)
    body_ids = body.match_bodies(joints, n) if body_ids is None else {int(k): int(v) for k, v in body_ids.items()}
    if sorted(body_ids.values()) != list(range(n)):
        raise RecordingError(f"body_ids {body_ids} must map one body to each of the {n} participants (0…{n - 1})")
    signals = body.participant_signals(joints, body_ids, _speaker_at(utterances), robot)
    frames = [acoustics.descriptors(signal, rate) for signal in channels]
    if annotations is None:
        annotations = [UNLABELLED] * len(utterances)
    if len(annotations) != len(utterances):
        raise RecordingError(f"{len(annotations)} annotations for {len(utterances)} utterances found in the audio")
    rows, entries = [], []
    for (_, u), label, next_speaker in zip(utterances.iterrows(), annotations,
                                           list(utterances["active"].iloc[1:]) + [np.nan]):
        speaker, end = int(u["active"]), float(u["end_0"])
        info = dict(start=u["start"], end=u["end"], active=speaker, annotation=label, start_0=u["start_0"],
                    end_0=end, duration_pause=u["duration_pause"], next_speaker=next_speaker,
                    amount_speech=u["amount_speech"])
        rows.append(info | {"acoustic_duration": u["acoustic_duration"]}
                    | acoustics.utterance_features(frames[speaker], end) | body.utterance_features(signals, speaker, end))
        samples = acoustics.sample_features(frames[speaker], end, SEQUENCE_OFFSETS, width) \
            | body.sample_features(signals, speaker, end, SEQUENCE_OFFSETS, width)
        stamps = (u["end"] + np.asarray(SEQUENCE_OFFSETS)).tolist()
        entries.append({k: info[k] for k in ("start", "end", "active", "annotation", "start_0", "end_0")}
                       | {"acoustic_stamp": stamps, "kinect_stamp": stamps}
                       | {name: [None if np.isnan(v) else float(v) for v in samples[name]] for name in SEQUENCE_SIGNALS})
    return pd.DataFrame(rows)[list(AGGREGATED_COLUMNS)], entries


def new_session_files(out_dir, session: str) -> tuple[Path, Path]:
    """The two files session ``session`` would have in the dataset folder ``out_dir``; an
    error if either exists (a session is never overwritten)."""
    out_dir = Path(out_dir)
    csv = out_dir / AGGREGATED_DIR / f"{session}{AGGREGATED_SUFFIX}"
    sequences = out_dir / SEQUENTIAL_DIR / f"{session}{SEQUENTIAL_SUFFIX}"
    for path in (csv, sequences):
        if path.exists():
            raise RecordingError(f"{path} exists: choose another session name or output folder")
    return csv, sequences


def write_session(table: pd.DataFrame, entries: list[dict], out_dir, session: str) -> tuple[Path, Path]:
    """Write a session's two files into a dataset folder ``out_dir`` (refusing to overwrite
    an existing session); return their paths."""
    csv, sequences = new_session_files(out_dir, session)
    atomic_write(csv, lambda partial: table.to_csv(partial, index=False))
    atomic_json(sequences, entries)
    return csv, sequences


#: The keys a recording folder's ``session.json`` may hold (see the module's docstring).
SESSION_KEYS = ("recording_start", "topic_starts", "body_ids", "robot", "annotations")


@dataclass(frozen=True)
class Recording:
    """A recording folder, read (:func:`read_recording`): its channels (one per
    participant, as floats in [−1, 1]) and sample rate, its body-tracking frames
    (:func:`topicutils.extraction.body.read_body_tracking`) and its ``session.json``
    (empty where it has none)."""

    folder: Path
    channels: np.ndarray
    rate: int
    joints: pd.DataFrame
    meta: dict

    def body_ids(self) -> dict[int, int]:
        """Body id → participant: ``session.json``'s, or :func:`topicutils.extraction.body.match_bodies`'."""
        given = self.meta.get("body_ids")
        if given:
            return {int(body_id): int(participant) for body_id, participant in given.items()}
        return body.match_bodies(self.joints, len(self.channels))

    @property
    def robot(self) -> tuple[float, float, float]:
        """Where the robot stands, in the camera's coordinates (metres)."""
        return tuple(self.meta.get("robot", (0.0, 0.0, 0.3)))


def read_recording(folder) -> Recording:
    """Read a recording folder (see the module's docstring), with an error that names
    what it lacks."""
    folder = Path(folder)
    if not folder.is_dir():
        raise RecordingError(f"{folder}: no such folder")
    waves = [folder / "audio.wav"] if (folder / "audio.wav").is_file() else sorted(folder.glob("*.wav"))
    if not waves:
        raise RecordingError(f"{folder}: no .wav file (one per participant, or one multichannel audio.wav)")
    if not (folder / "body.json").is_file():
        raise RecordingError(f"{folder}: no body.json (the Azure Kinect Body Tracking SDK's export)")
    meta = json.loads((folder / "session.json").read_text()) if (folder / "session.json").is_file() else {}
    unknown = set(meta) - set(SESSION_KEYS)
    if unknown:
        raise RecordingError(f"{folder / 'session.json'}: unknown keys {sorted(unknown)}")
    channels, rate = read_channels(waves)
    return Recording(folder, channels, rate, body.read_body_tracking(folder / "body.json"), meta)


def extract_folder(folder, out_dir, session: str | None = None, **options) -> tuple[Path, Path]:
    """Extract a recording folder (see the module's docstring) into the dataset folder
    ``out_dir`` as session ``session`` (default: the folder's name)."""
    session = session or Path(folder).name
    new_session_files(out_dir, session)  # before the recordings are read, not after the work
    recording = read_recording(folder)
    table, entries = extract_session(recording.channels, recording.rate, recording.joints, **recording.meta, **options)
    return write_session(table, entries, out_dir, session)
