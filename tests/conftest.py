"""Shared fixtures: the real dataset (as the README's commands provide it) and small
editable copies of it for the bad-input tests."""

from __future__ import annotations

import importlib.util
import os
import shutil
from pathlib import Path

import pytest

from topicutils.data.dataset import AGGREGATED_DIR, AGGREGATED_SUFFIX, SEQUENTIAL_DIR, SEQUENTIAL_SUFFIX
from topicutils.utils.paths import PROJECT_ROOT, data_dir

#: Two sessions, one of each group size, copied for tests that damage files.
SMALL_SESSIONS = ("2022-06-27_11-03-43", "2022-08-04_16-20-10")


def pytest_collection_modifyitems(items):
    """Keep the tests of a file that share a module fixture on one worker (``pytest -n 2
    --dist loadgroup``, as ``make test`` runs), so it is computed once, and spread the
    others one by one, so that neither worker waits on a long file."""
    for item in items:
        if any(defs[-1].scope == "module" for defs in item._fixtureinfo.name2fixturedefs.values()):
            item.add_marker(pytest.mark.xdist_group(item.module.__name__))


@pytest.fixture(scope="session")
def real_data() -> Path:
    """The dataset folder (``$TOPICUTILS_DATA`` or the download location)."""
    return data_dir()


@pytest.fixture(autouse=True)
def _private_dirs(tmp_path_factory, monkeypatch):
    """Give every test its own cache and results folders."""
    monkeypatch.setenv("TOPICUTILS_CACHE", str(tmp_path_factory.mktemp("cache")))
    monkeypatch.setenv("TOPICUTILS_RESULTS", str(tmp_path_factory.mktemp("results")))


@pytest.fixture
def small_data(real_data, tmp_path) -> Path:
    """A writable copy of the dataset with two sessions only."""
    root = tmp_path / "dataset"
    for folder, suffix in ((AGGREGATED_DIR, AGGREGATED_SUFFIX), (SEQUENTIAL_DIR, SEQUENTIAL_SUFFIX)):
        (root / folder).mkdir(parents=True)
        for session in SMALL_SESSIONS:
            shutil.copy(real_data / folder / f"{session}{suffix}", root / folder)
    return root


def csv_of(root: Path, session: str = SMALL_SESSIONS[0]) -> Path:
    """The aggregated CSV of a session in a dataset folder."""
    return root / AGGREGATED_DIR / f"{session}{AGGREGATED_SUFFIX}"


def json_of(root: Path, session: str = SMALL_SESSIONS[0]) -> Path:
    """The sequential JSON of a session in a dataset folder."""
    return root / SEQUENTIAL_DIR / f"{session}{SEQUENTIAL_SUFFIX}"


def synthetic_utterances(n_sessions: int = 6, per_session: int = 60, signal: float = 2.0, seed: int = 0):
    """A small table shaped like load_utterances()'s, with the class planted in
    ``acoustic_energy_max_before`` (shifted by ``signal`` std per class step) and, half as
    strongly, in four more acoustic features."""
    import numpy as np
    import pandas as pd

    from topicutils.data.features import FEATURE_COLUMNS, LABEL_DTYPE, LABELS

    rng = np.random.default_rng(seed)
    n = n_sessions * per_session
    session = np.repeat([f"s{i:02d}" for i in range(n_sessions)], per_session)
    speaker = rng.integers(0, 2, n)
    codes = rng.choice(3, n, p=[0.6, 0.2, 0.2])
    features = pd.DataFrame(rng.normal(size=(n, len(FEATURE_COLUMNS))), columns=list(FEATURE_COLUMNS))
    features["acoustic_energy_max_before"] += signal * codes
    for column in ("acoustic_energy_mean_before", "acoustic_pitch_max_before", "acoustic_energy_max_after",
                   "acoustic_duration"):
        features[column] += signal / 2 * codes
    table = pd.DataFrame({
        "session": session, "utterance": np.tile(np.arange(per_session), n_sessions), "group_size": 2,
        "participant": [f"{s}/{a}" for s, a in zip(session, speaker)], "active": speaker,
        "label": pd.Categorical(np.array(LABELS)[codes], dtype=LABEL_DTYPE),
        "amount_speech": rng.uniform(0, 120, n), "duration_pause": rng.exponential(1.5, n),
        "end": np.arange(n, dtype=float),
    })
    return pd.concat([table, features], axis=1)


def synthetic_sequences(table, signal: float = 3.0):
    """Wide 4 Hz sequences for ``synthetic_utterances``' rows, with the class planted after
    the utterance's end (steps 9-16) in two acoustic signals and the head direction."""
    import numpy as np

    from topicutils.data.features import SEQUENCE_SIGNALS
    from topicutils.data.sequences import wide_sequences

    values = np.random.default_rng(0).normal(size=(len(table), 17, len(SEQUENCE_SIGNALS)))
    codes = table["label"].cat.codes.to_numpy()
    for name in ("acoustic_energy_max", "acoustic_energy_mean", "kinect_head_to_robot_speaker"):
        values[:, 9:, SEQUENCE_SIGNALS.index(name)] += signal * codes[:, None]
    return wide_sequences(values, SEQUENCE_SIGNALS)


def require_compiled() -> None:
    """Fail where the compiled library (topicutils.models.nn.fused_recurrent) did not build; skip
    where it is turned off."""
    from topicutils.models.nn import fused_recurrent

    if os.environ.get(fused_recurrent.FUSED_ENV) == "0":
        pytest.skip(f"{fused_recurrent.FUSED_ENV}=0 turns the compiled library off")
    assert fused_recurrent.available(), "the compiled library did not build (see the warning)"


@pytest.fixture(scope="session")
def recording(tmp_path_factory):
    """A synthetic session's folder, its channels, rate and the offline extraction's
    utterances: what the live tests stream as a robot would hear it."""
    from topicutils.extraction.synthetic import synthetic_session
    from topicutils.extraction.voice import read_channels, utterances_from_audio

    folder = tmp_path_factory.mktemp("recording")
    synthetic_session(folder, n_utterances=12, seed=3)
    channels, rate = read_channels(sorted(folder.glob("*.wav")))
    offline = utterances_from_audio(channels, rate)[["active", "start_0", "end_0"]]
    return channels, rate, offline, folder


@pytest.fixture(scope="session")
def quick_moderator(real_data):
    """A moderator quick to train (LR, its quick grid, on the paper's sessions): the one the
    live and extraction tests drive. Each use starts its own discussion."""
    from topicutils.data.dataset import PAPER_VARIANT, load_utterances
    from topicutils.robot.moderator import train_moderator

    return train_moderator(load_utterances(real_data, **PAPER_VARIANT), model="LR", quick=True, n_jobs=1)


def benchmark_script(name: str):
    """The module of ``benchmarks/<name>.py`` (the scripts are not a package)."""
    spec = importlib.util.spec_from_file_location(name, PROJECT_ROOT / "benchmarks" / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module
