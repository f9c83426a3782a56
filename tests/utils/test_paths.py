import pytest

from topicutils.utils import paths
from topicutils.utils.paths import DATA_ENV, DataNotFoundError, data_dir


def test_explicit_path_wins_over_environment(small_data, monkeypatch, tmp_path):
    monkeypatch.setenv(DATA_ENV, str(tmp_path / "elsewhere"))
    assert data_dir(small_data) == small_data.resolve()


def test_environment_variable_is_used(small_data, monkeypatch):
    monkeypatch.setenv(DATA_ENV, str(small_data))
    assert data_dir() == small_data.resolve()


def test_default_location_when_nothing_is_set(monkeypatch, small_data):
    monkeypatch.delenv(DATA_ENV, raising=False)
    monkeypatch.setattr(paths, "DEFAULT_DATA_DIR", small_data)
    assert data_dir() == small_data.resolve()


def test_missing_directory_names_the_fetch_command(monkeypatch, tmp_path):
    monkeypatch.setenv(DATA_ENV, str(tmp_path / "nowhere"))
    with pytest.raises(DataNotFoundError, match=r"nowhere.*\$TOPICUTILS_DATA.*does not exist.*topicutils\.data\.fetch"):
        data_dir()


def test_directory_without_dataset_folders_is_refused(tmp_path):
    (tmp_path / "aggregated-features").mkdir()
    with pytest.raises(DataNotFoundError, match="has no sequential-features folder"):
        data_dir(tmp_path)


def test_cache_and_results_follow_their_variables(monkeypatch, tmp_path):
    monkeypatch.setenv(paths.CACHE_ENV, str(tmp_path / "c"))
    monkeypatch.setenv(paths.RESULTS_ENV, str(tmp_path / "r"))
    assert paths.cache_dir() == tmp_path / "c" and (tmp_path / "c").is_dir()
    assert paths.results_dir() == tmp_path / "r" and (tmp_path / "r").is_dir()
