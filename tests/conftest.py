"""Shared fixtures: the real dataset (as the README's commands provide it) and small
editable copies of it for the bad-input tests."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from topicutils.dataset import AGGREGATED_DIR, AGGREGATED_SUFFIX, SEQUENTIAL_DIR, SEQUENTIAL_SUFFIX
from topicutils.paths import data_dir

#: Two sessions, one of each group size, copied for tests that damage files.
SMALL_SESSIONS = ("2022-06-27_11-03-43", "2022-08-04_16-20-10")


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
