"""Acoustic features of an utterance from its speaker's close-talk channel, named as the
dataset names them.

The paper takes, from the speaker's own microphone, the mean, maximum, minimum and
standard deviation of speech energy and pitch, and the mean of three voice-quality
measures, jitter, shimmer and the harmonics-to-noise ratio; pitch and voice quality over
the 2 s before the utterance's end only, energy over the 2 s after it too (Hadjiantonis
et al., 2024, Sec. III). The voice-quality names are openSMILE's eGeMAPSv02 low-level
descriptors, which :func:`descriptors` computes with the ``opensmile`` package (10 ms
hop). What each published column is, as far as its values tell (measured on the public
data in the extraction chapter):

- ``jitterLocal_sma3nz``, ``shimmerLocaldB_sma3nz``, ``HNRdBACF_sma3nz``: eGeMAPSv02's,
  averaged over *every* frame of the window, unvoiced frames counting as 0 (openSMILE's
  value there); the published means have 0 as their 5th percentile, which only that
  averaging gives;
- ``energy``: not an eGeMAPSv02 descriptor; its values (−12.4 … −1.3 nepers, quiet
  frames near −10.5) fit openSMILE's log energy, the natural log of a frame's mean
  squared sample (a close-talk noise floor near −46 dBFS, loud speech near −6 dBFS),
  which is what :func:`topicutils.extraction.voice.log_energy` computes on 10 ms frames;
- ``pitch``: in Hz, and again not openSMILE's (the published minimum of 69.12 Hz and
  maximum of 2,205 Hz are 22,050 Hz over lags of 319 and 10 samples, an autocorrelation
  tracker's bounds); here it is eGeMAPSv02's F0 (semitones from 27.5 Hz) in Hz, over the
  voiced frames only, so its range is narrower than the published one.
"""

from __future__ import annotations

import functools

import numpy as np
import pandas as pd

from topicutils.extraction.voice import FRAME, log_energy

#: The voice-quality descriptors, by the dataset's names (eGeMAPSv02's own).
VOICE_QUALITY = ("jitterLocal_sma3nz", "shimmerLocaldB_sma3nz", "HNRdBACF_sma3nz")
#: eGeMAPSv02's F0 descriptor and its reference frequency.
F0 = "F0semitoneFrom27.5Hz_sma3nz"
WINDOW = 2.0  # seconds before and after an utterance's end


@functools.lru_cache(maxsize=1)
def extractor():
    """openSMILE's eGeMAPSv02 extractor of low-level descriptors, one for the process:
    building one reads its config and the installed packages' metadata, which takes
    longer than extracting a decision's few seconds (a live stream builds it first)."""
    import opensmile

    return opensmile.Smile(feature_set=opensmile.FeatureSet.eGeMAPSv02,
                           feature_level=opensmile.FeatureLevel.LowLevelDescriptors)


def descriptors(signal: np.ndarray, rate: int, start: float = 0.0) -> pd.DataFrame:
    """Frame-level descriptors of one channel, indexed by each frame's centre (seconds
    from the recording's start; ``start``: the time of the signal's first sample, on the
    10 ms grid): the voice-quality descriptors, ``pitch`` (Hz; NaN where unvoiced) and
    ``energy`` (the log energy of the 10 ms frame around that time)."""
    return with_energy(voice_descriptors(signal, rate, start), signal, rate, start)


def voice_descriptors(signal: np.ndarray, rate: int, start: float = 0.0) -> pd.DataFrame:
    """The openSMILE part of :func:`descriptors`: the voice-quality descriptors and
    ``pitch``, indexed by each frame's centre."""
    lld = extractor().process_signal(np.asarray(signal, dtype=np.float32), rate)
    table = lld[list(VOICE_QUALITY)].reset_index(drop=True).astype(float)
    semitones = lld[F0].to_numpy(dtype=float)
    table["pitch"] = np.where(semitones > 0, 27.5 * 2 ** (semitones / 12), np.nan)
    index = lld.index
    return table.set_axis(pd.Index(_centres(index.get_level_values("start"), index.get_level_values("end"), start),
                                   name="time"))


def _centres(starts: pd.TimedeltaIndex, ends: pd.TimedeltaIndex, start: float) -> np.ndarray:
    """The centres (seconds from the recording's start) of openSMILE's frames from
    ``starts`` to ``ends`` into a signal whose first sample is at ``start``."""
    shift = pd.Timedelta(round(start * 1e9), unit="ns")  # in whole nanoseconds: the times a whole channel's frames have
    return ((starts + shift).total_seconds().to_numpy() + (ends + shift).total_seconds().to_numpy()) / 2


def with_energy(voice: pd.DataFrame, signal: np.ndarray, rate: int, start: float = 0.0,
                frames: int | None = None) -> pd.DataFrame:
    """``voice`` (:func:`voice_descriptors` of ``signal``, or of its beginning) with the
    ``energy`` of ``signal``'s frames, over the first ``frames`` of the frames openSMILE
    gives ``signal`` (default: all of them; more, as long as the audio reaches each one's
    energy frame: 20 ms frames every 10 ms, centred on the 10 ms grid). Frames past ``voice``'s have its descriptors
    NaN: so the energy of audio heard after the voice was described (live: the after
    window, at the decision) joins it."""
    arrays = descriptor_arrays(voice, signal, rate, start, frames)
    times = arrays.pop("time")
    return pd.DataFrame(arrays, index=pd.Index(times, name="time"))


def descriptor_arrays(voice: pd.DataFrame, signal: np.ndarray, rate: int, start: float = 0.0,
                      frames: int | None = None) -> dict[str, np.ndarray]:
    """:func:`with_energy` as arrays by name: ``time`` (the frames' centres) and the
    descriptors, ``energy`` last; what a live decision computes, without a table."""
    hop = round(rate * FRAME)
    whole = len(signal) // hop - 4  # openSMILE's count: 20 ms frames every 10 ms, the last one to the signal's end
    if frames is None:
        frames = whole
    elif frames >= len(signal) // hop:
        raise ValueError(f"{frames} frames need {(frames + 1) * hop} samples of audio, not {len(signal)}: "
                         "the energy of a frame is that of the 10 ms from its centre on")
    columns = dict(zip(voice.columns, voice.to_numpy(dtype=float).T))  # one copy: cheaper than column by column
    if frames > len(voice):
        starts = pd.to_timedelta(np.arange(frames) * round(FRAME * 1e9), unit="ns")
        ends = (starts + pd.Timedelta(20, unit="ms")).to_numpy().copy()
        if frames == whole:
            ends[-1] = pd.Timedelta(round(len(signal) / rate * 1e9), unit="ns").to_timedelta64()
        times = _centres(starts, pd.TimedeltaIndex(ends), start)
        kept = max(len(voice) - 1, 0)  # its last frame ended with its signal
        columns = {name: np.concatenate([values[:kept], np.full(frames - kept, np.nan)])
                   for name, values in columns.items()}
    else:
        times = voice.index.to_numpy(dtype=float)[:frames]
        columns = {name: values[:frames] for name, values in columns.items()}
    energy = log_energy(signal, rate)
    frame = (times / FRAME).astype(int) - round(start / FRAME)  # as a whole channel's frames are counted
    return {"time": times, **columns, "energy": energy[np.clip(frame, 0, len(energy) - 1)]}


def _arrays(frames) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """The times and descriptors of a table of :func:`descriptors` (indexed by time) or
    of the arrays of :func:`descriptor_arrays`."""
    if isinstance(frames, pd.DataFrame):
        return frames.index.to_numpy(dtype=float), {name: frames[name].to_numpy(dtype=float) for name in frames.columns}
    return np.asarray(frames["time"], dtype=float), {name: np.asarray(v, dtype=float) for name, v in frames.items()}


def _mean(values: np.ndarray) -> float:
    values = values[~np.isnan(values)]
    return float(values.mean()) if len(values) else np.nan


def _stats(values: np.ndarray) -> dict[str, float]:
    values = values[~np.isnan(values)]
    if not len(values):
        return dict.fromkeys(("mean", "std", "min", "max"), np.nan)
    return dict(mean=float(values.mean()), std=float(values.std()), min=float(values.min()), max=float(values.max()))


def utterance_features(frames, end: float, window: float = WINDOW) -> dict[str, float]:
    """The dataset's acoustic columns (but ``acoustic_duration``) of an utterance ending at
    ``end`` (seconds), from its speaker's :func:`descriptors` (or :func:`descriptor_arrays`)."""
    times, columns = _arrays(frames)
    before, after = (times > end - window) & (times <= end), (times > end) & (times <= end + window)
    out = {f"acoustic_{name}_before": _mean(columns[name][before]) for name in VOICE_QUALITY}
    for signal, part, side in (("energy", before, "before"), ("pitch", before, "before"), ("energy", after, "after")):
        out |= {f"acoustic_{signal}_{stat}_{side}": value for stat, value in _stats(columns[signal][part]).items()}
    return out


def sample_features(frames, end: float, offsets, width: float = 0.5) -> dict[str, np.ndarray]:
    """The acoustic signals of the 4 Hz sequences: at each of ``offsets`` (seconds from the
    utterance's end), the statistics of the ``width`` seconds up to that time. Voice
    quality and pitch stop at the end: later samples repeat the last one before it, as
    the published sequences do (``frames`` as :func:`utterance_features` takes them)."""
    times, columns = _arrays(frames)
    names = [f"acoustic_{v}" for v in VOICE_QUALITY] + [f"acoustic_{s}_{t}" for s in ("energy", "pitch")
                                                        for t in ("mean", "std", "min", "max")]
    out = {name: np.full(len(offsets), np.nan) for name in names}
    for k, offset in enumerate(offsets):
        held = min(offset, 0.0)  # voice and pitch: not past the end
        voice = (times > end + held - width) & (times <= end + held)
        for name in VOICE_QUALITY:
            out[f"acoustic_{name}"][k] = _mean(columns[name][voice])
        for stat, value in _stats(columns["pitch"][voice]).items():
            out[f"acoustic_pitch_{stat}"][k] = value
        heard = (times > end + offset - width) & (times <= end + offset)
        for stat, value in _stats(columns["energy"][heard]).items():
            out[f"acoustic_energy_{stat}"][k] = value
    return out
