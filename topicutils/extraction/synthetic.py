"""Recordings made here, with what the extraction must find planted in them.

The public data holds no raw audio or body tracking, so the extraction
(:mod:`topicutils.extraction.extract`) is checked on signals built with known answers: speech
synthesised by ``espeak-ng`` placed on close-talk channels at known times (with each
neighbour's voice leaking in, fainter), a voiced tone of known pitch and jitter, and
Azure Kinect exports of seated bodies with a known lean, hand movement and head direction.
"""

from __future__ import annotations

import shutil
import subprocess
import tempfile
from pathlib import Path

import numpy as np

from topicutils.extraction.body import JOINTS
from topicutils.extraction.voice import RecordingError, log_energy

RATE = 16_000


def speech(text: str, rate: int = RATE, voice: str = "en", speed: int = 160) -> np.ndarray:
    """``text`` spoken by espeak-ng at ``rate``, cut to its speech (no leading or trailing
    silence), as floats in [−1, 1]."""
    import soundfile
    from scipy.signal import resample_poly

    if shutil.which("espeak-ng") is None:
        raise RecordingError("espeak-ng is not installed (Debian: apt-get install espeak-ng)")
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "speech.wav"
        subprocess.run(["espeak-ng", "-v", voice, "-s", str(speed), "-w", str(path), text], check=True,
                       capture_output=True)
        signal, native = soundfile.read(path, dtype="float64")
    signal = resample_poly(signal, rate, native) if native != rate else signal
    voiced = np.flatnonzero(log_energy(signal, rate) > np.log(1e-4))  # louder than −40 dBFS
    frame = int(0.01 * rate)
    return signal[voiced[0] * frame:(voiced[-1] + 1) * frame] * 0.5


def tone(f0: float, seconds: float, rate: int = RATE, jitter: float = 0.0, seed: int = 0) -> np.ndarray:
    """A voiced sound of pitch ``f0`` Hz: glottal pulses whose periods alternate by
    ±``jitter`` (relative), so that the local jitter (mean |T_i − T_(i−1)| / mean T) is
    2 × ``jitter``, through a decaying resonance at 500 Hz."""
    rng = np.random.default_rng(seed)
    period, t, pulses = 1 / f0, 0.0, []
    sign = 1
    while t < seconds:
        pulses.append(t)
        t += period * (1 + sign * jitter)
        sign = -sign
    signal = np.zeros(int(seconds * rate))
    index = (np.asarray(pulses) * rate).astype(int)
    signal[index[index < len(signal)]] = 1.0
    time = np.arange(int(0.02 * rate)) / rate
    resonance = np.exp(-time * 300) * np.sin(2 * np.pi * 500 * time)
    voiced = np.convolve(signal, resonance)[: len(signal)]
    voiced += rng.normal(0, 1e-4, len(voiced))
    return 0.3 * voiced / np.abs(voiced).max()


def session_audio(plan, seconds: float, n_channels: int, rate: int = RATE, crosstalk: float = 0.1,
                  noise: float = 1e-4, seed: int = 0) -> np.ndarray:
    """Channels (participants, samples) with each ``(speaker, start, signal)`` of ``plan``
    placed on its speaker's channel at ``start`` seconds, leaking into every other channel
    at ``crosstalk`` times its amplitude, over a noise floor of ``noise``."""
    rng = np.random.default_rng(seed)
    voices = np.zeros((n_channels, int(seconds * rate)))
    for speaker, start, signal in plan:
        at = int(start * rate)
        voices[speaker, at:at + len(signal)] += signal[: voices.shape[1] - at]
    mixed = voices + crosstalk * (voices.sum(axis=0, keepdims=True) - voices)
    return mixed + rng.normal(0, noise, mixed.shape)


def seat(k: int, n: int, distance: float = 1.5) -> np.ndarray:
    """Where participant ``k`` of ``n`` sits (pelvis, metres, camera coordinates): on an
    arc facing the camera, left to right."""
    angle = np.radians(np.linspace(-30, 30, n)[k]) if n > 1 else 0.0
    return np.array([distance * np.sin(angle), 0.2, distance * np.cos(angle)])


def kinect_export(n_participants: int, seconds: float, *, lean=0.05, hand_amplitude=0.1, hand_hz=0.5,
                  looks=None, robot=(0.0, 0.0, 0.3), fps: int = 30, body_ids=None, missing=()) -> dict:
    """An Azure Kinect Body Tracking export of seated participants: each leans sideways by
    ``lean`` m (chest x relative to the pelvis; participant k by ``lean × (k + 1)``), moves
    the left hand up and down by ``hand_amplitude`` m at ``hand_hz``, and turns the head
    toward ``looks(k, t)``: ``"robot"``, a participant's index, or ``None`` (away).
    Frames in ``missing`` (indices) have no body."""
    body_ids = body_ids or [10 + k for k in range(n_participants)]
    looks = looks or (lambda k, t: "robot")
    frames = []
    for f in range(int(seconds * fps)):
        t = f / fps
        bodies = []
        for k in range(n_participants if f not in set(missing) else 0):
            pelvis = seat(k, n_participants)
            joints = np.tile(pelvis, (len(JOINTS), 1))
            chest = pelvis + np.array([lean * (k + 1), -0.45, 0.0])
            joints[JOINTS.index("SPINE_CHEST")] = chest
            joints[JOINTS.index("HAND_LEFT")] = chest + np.array([-0.2, 0.3 + hand_amplitude * np.sin(2 * np.pi * hand_hz * t), -0.2])
            joints[JOINTS.index("HAND_RIGHT")] = chest + np.array([0.2, 0.3, -0.2])
            head = chest + np.array([0.0, -0.3, 0.0])
            target = looks(k, t)
            if target == "robot":
                point = np.asarray(robot, dtype=float)
            elif target is None:
                point = head + np.array([0.0, 0.0, 1.0])  # the wall behind them: away from the robot and the others
            else:
                point = seat(int(target), n_participants) + np.array([0.0, -0.75, 0.0])
            facing = np.array([point[0] - head[0], 0.0, point[2] - head[2]])
            joints[JOINTS.index("HEAD")] = head
            joints[JOINTS.index("NOSE")] = head + 0.1 * facing / np.linalg.norm(facing)
            bodies.append({"body_id": body_ids[k], "joint_positions": (joints * 1000).round(3).tolist(),
                           "joint_orientations": [[1.0, 0.0, 0.0, 0.0]] * len(JOINTS)})
        frames.append({"frame_id": f, "timestamp_usec": int(round(t * 1e6)), "num_bodies": len(bodies), "bodies": bodies})
    return {"joint_names": list(JOINTS), "frames": frames}


#: Sentences of the synthetic sessions (a brainstorm on robots at home, as in the study).
PHRASES = (
    "Robots at home could help with the cooking and the cleaning.",
    "I am not sure I would trust one with my children.",
    "What about the elderly?",
    "A robot could remind them to take their medicine.",
    "But it should never replace a visit from the family.",
    "Maybe it could just keep them company in the evening.",
    "I think privacy is the biggest problem.",
    "It would hear everything we say in the kitchen.",
)


def synthetic_session(folder, n_utterances: int = 12, n_participants: int = 3, seed: int = 0,
                      recording_start: float = 1_700_000_000.0) -> list[dict]:
    """Write a recording folder as :func:`topicutils.extraction.extract.extract_folder` reads it: a
    WAV per participant with ``n_utterances`` synthesised sentences by turns, pauses of
    0.3–4 s between them, a body-tracking export (everyone looks at the speaker while
    one speaks, at the robot in the pauses) and a ``session.json`` whose ``annotations``
    are a toy rule (a pause over 2 s after an utterance makes a change *appropriate*),
    only so that a replay has something to draw against. Returns the plan: each
    utterance's speaker, planted start and end (seconds) and pause after it."""
    import json

    import soundfile

    rng = np.random.default_rng(seed)
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    voices = ("en", "en-us", "en-gb-x-rp")
    t, plan, audio = 1.0, [], []
    speaker = 0
    for i in range(n_utterances):
        signal = speech(PHRASES[rng.integers(len(PHRASES))], voice=voices[speaker % len(voices)])
        pause = float(rng.choice([rng.uniform(0.3, 1.5), rng.uniform(2.2, 4.0)], p=[0.7, 0.3]))
        plan.append(dict(speaker=speaker, start=t, end=t + len(signal) / RATE, pause=pause))
        audio.append((speaker, t, signal))
        t = plan[-1]["end"] + pause
        speaker = int((speaker + rng.integers(1, n_participants)) % n_participants)
    seconds = t + 3.0
    channels = session_audio(audio, seconds, n_participants, seed=seed)
    for k, signal in enumerate(channels):
        soundfile.write(folder / f"participant{k}.wav", signal, RATE)

    def looks(k, time):
        current = [p["speaker"] for p in plan if p["start"] <= time <= p["end"]]
        if not current:
            return "robot"
        return "robot" if current[0] == k else current[0]

    (folder / "body.json").write_text(json.dumps(kinect_export(n_participants, seconds, looks=looks)))
    labels = ["appropriate" if p["pause"] > 2.0 else "not appropriate" for p in plan]
    (folder / "session.json").write_text(json.dumps({"recording_start": recording_start, "annotations": labels}))
    return plan
