"""A synthetic recording, streamed by the live tests as a robot would hear it."""

import pytest

from topicutils.extraction.synthetic import synthetic_session
from topicutils.extraction.voice import read_channels, utterances_from_audio


@pytest.fixture(scope="session")
def recording(tmp_path_factory):
    """A synthetic session's folder, its channels, rate and the offline extraction's utterances."""
    folder = tmp_path_factory.mktemp("recording")
    synthetic_session(folder, n_utterances=12, seed=3)
    channels, rate = read_channels(sorted(folder.glob("*.wav")))
    offline = utterances_from_audio(channels, rate)[["active", "start_0", "end_0"]]
    return channels, rate, offline, folder


