"""Utterances from close-talk audio: who speaks when, as the dataset's rows time them.

The paper detects utterances by voice activity with a silence threshold of 750 ms
(Hadjiantonis et al., 2024, Sec. III): a pause shorter than that does not end an
utterance. Its detector is not named and no raw audio is public, so this one is a plain,
stated energy detector on 10 ms frames, the same log energy the acoustic features use
(:func:`log_energy`, openSMILE's log energy):

- a frame of a channel is *voiced* where its log energy exceeds the channel's noise floor
  (its 10th percentile) by ``margin`` (nepers of power; 2.3 = 10 dB);
- *crosstalk* between close-talk microphones (a neighbour's voice leaks into every
  microphone, fainter): where several channels are voiced at once, a frame belongs to
  the loudest only, unless another is within ``overlap`` of it (both then speak);
- runs of voiced frames closer than ``min_silence`` (750 ms) are one utterance, and an
  utterance shorter than ``min_speech`` is dropped as a click or a breath.

webrtcvad and openSMILE's VAD were the library choices the issue names; the first needs a
compiler here and neither handles crosstalk, so the detector is these few lines. Speaker
``k`` is channel ``k``; timestamps are seconds from the recording's start (``start_0``,
``end_0``) and, given the recording's start as a Unix time, absolute (``start``, ``end``).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

#: Frame length and hop of the energy and of the acoustic descriptors, in seconds.
FRAME = 0.01
#: The paper's silence threshold: a shorter pause does not end an utterance (seconds).
MIN_SILENCE = 0.75
#: openSMILE's floor of the log energy's argument (its ``cEnergy`` component).
ENERGY_FLOOR = float(np.log(8.674676e-19))


class RecordingError(ValueError):
    """A recording that cannot be read as the extraction needs it."""


def read_channels(paths) -> tuple[np.ndarray, int]:
    """Read one WAV per participant (in speaker order) or one multichannel WAV: return the
    samples as floats in [−1, 1], shaped (channels, samples), and the sample rate."""
    import soundfile

    paths = [Path(p) for p in ([paths] if isinstance(paths, (str, Path)) else paths)]
    signals, rates = [], set()
    for path in paths:
        if not path.is_file():
            raise RecordingError(f"{path}: no such recording")
        try:
            data, rate = soundfile.read(path, dtype="float64", always_2d=True)
        except Exception as error:
            raise RecordingError(f"{path}: not a readable audio file ({error})") from None
        signals += list(data.T)
        rates.add(rate)
    if len(rates) != 1:
        raise RecordingError(f"the recordings {[str(p) for p in paths]} have different sample rates {sorted(rates)}; "
                             "resample them to one rate first")
    lengths = {len(s) for s in signals}
    if len(lengths) != 1:
        raise RecordingError(f"the recordings {[str(p) for p in paths]} have different lengths {sorted(lengths)} "
                             "(samples): they must start together and be cut to the same length")
    return np.vstack(signals), rates.pop()


def log_energy(signal: np.ndarray, rate: int, frame: float = FRAME) -> np.ndarray:
    """Each frame's log energy as openSMILE's ``cEnergy`` defines it, the natural log of
    the mean squared sample (non-overlapping frames of ``frame`` seconds), its argument
    floored at openSMILE's 8.67·10⁻¹⁹."""
    size = max(int(round(frame * rate)), 1)
    n = len(signal) // size
    frames = np.asarray(signal[: n * size], dtype=float).reshape(n, size)
    return np.log(np.maximum(np.mean(frames ** 2, axis=1), np.exp(ENERGY_FLOOR)))


def check_channels(channels: np.ndarray, rate: int, clipped_share: float = 0.001) -> None:
    """Refuse channels that are silent (all zero) or clipped (more than ``clipped_share``
    of the samples at full scale), naming the channel."""
    for k, signal in enumerate(channels):
        if not np.any(signal):
            raise RecordingError(f"channel {k} is silent (every sample is 0): is its microphone connected?")
        clipped = float(np.mean(np.abs(signal) >= 0.999))
        if clipped > clipped_share:
            raise RecordingError(f"channel {k} is clipped: {clipped:.1%} of its samples are at full scale "
                                 f"(more than {clipped_share:.1%}); record it again at a lower gain")
    if channels.shape[1] < 2 * rate:
        raise RecordingError(f"the recording lasts {channels.shape[1] / rate:.2f} s: too short for 2 s windows")


def voice_activity(energy: np.ndarray, margin: float = 2.3, overlap: float = 0.7) -> np.ndarray:
    """Voiced frames (channels, frames) from the channels' log energies (channels, frames),
    crosstalk given to the loudest channel (see the module's docstring)."""
    energy = np.atleast_2d(energy)
    floor = np.percentile(energy, 10, axis=1, keepdims=True)
    voiced = energy > floor + margin
    loudest = np.where(voiced, energy, -np.inf).max(axis=0, keepdims=True)
    return voiced & (energy >= loudest - overlap)


def _runs(active: np.ndarray) -> np.ndarray:
    """(start, stop) frame indices of the runs of True."""
    edges = np.diff(np.concatenate([[0], active.astype(int), [0]]))
    return np.column_stack([np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)])


def segment(activity: np.ndarray, frame: float = FRAME, min_silence: float = MIN_SILENCE,
            min_speech: float = 0.25) -> pd.DataFrame:
    """Utterances from voiced frames (channels, frames): one row per utterance with its
    speaker (``active``, the channel), ``start_0`` and ``end_0`` in seconds, in order of
    their ends."""
    rows = []
    for speaker, active in enumerate(np.atleast_2d(activity)):
        runs = _runs(active)
        merged = []
        for start, stop in runs:
            if merged and (start - merged[-1][1]) * frame < min_silence:
                merged[-1][1] = stop
            else:
                merged.append([start, stop])
        rows += [dict(active=speaker, start_0=start * frame, end_0=stop * frame) for start, stop in merged
                 if (stop - start) * frame >= min_speech]
    table = pd.DataFrame(rows, columns=["active", "start_0", "end_0"])
    return table.sort_values(["end_0", "active"], ignore_index=True)


def utterance_table(segments: pd.DataFrame, recording_start: float = 0.0, topic_starts=()) -> pd.DataFrame:
    """The dataset's utterance columns from :func:`segment`'s rows: ``start``/``end``
    (``recording_start`` + seconds), ``start_0``/``end_0``, ``active``, ``acoustic_duration``,
    ``duration_pause`` (to the next utterance's start, of any speaker; NaN for the last;
    negative where the next one began before this one ended) and ``amount_speech`` (the
    speech on the current topic so far, this utterance included; a topic begins at each
    of ``topic_starts``, seconds from the recording's start)."""
    table = segments.reset_index(drop=True).copy()
    table["start"], table["end"] = recording_start + table["start_0"], recording_start + table["end_0"]
    table["acoustic_duration"] = table["end_0"] - table["start_0"]
    table["duration_pause"] = table["start_0"].shift(-1) - table["end_0"]
    topic = np.searchsorted(np.sort(np.asarray(topic_starts, dtype=float)), table["start_0"], side="right")
    table["amount_speech"] = table.groupby(topic)["acoustic_duration"].cumsum()
    return table


def utterances_from_audio(channels: np.ndarray, rate: int, recording_start: float = 0.0, topic_starts=(),
                          **detector) -> pd.DataFrame:
    """The utterances of a recording (channels, samples): checked channels, voice activity,
    segments, and the dataset's utterance columns (``detector``: options of
    :func:`voice_activity` and :func:`segment`)."""
    check_channels(channels, rate)
    energy = np.vstack([log_energy(signal, rate) for signal in channels])
    options = {k: detector.pop(k) for k in ("margin", "overlap") if k in detector}
    segments = segment(voice_activity(energy, **options), **detector)
    if segments.empty:
        raise RecordingError("no utterance found: every channel stays within its noise floor")
    return utterance_table(segments, recording_start, topic_starts)
