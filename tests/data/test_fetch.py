"""The download, for real, against an HTTP server on 127.0.0.1 serving archives made from
the dataset: intact, with one file altered, and truncated."""

from __future__ import annotations

import functools
import http.server
import threading
import zipfile
from pathlib import Path

import pytest

from topicutils.data import fetch
from topicutils.data.fetch import COMMIT, DatasetIntegrityError, check_dataset, fetch_dataset, registry

TOP = f"topic-change-robot-discussions-data-2024-{COMMIT}"
ALTERED = "aggregated-features/2022-06-27_11-03-43_features_aggregated.csv"


def _zip(source: Path, target: Path, alter: str | None = None) -> Path:
    """Zip the registry's files of ``source`` the way GitHub lays out a commit archive."""
    with zipfile.ZipFile(target, "w", zipfile.ZIP_STORED) as archive:
        for relative in registry():
            data = (source / relative).read_bytes()
            if relative == alter:
                data = data.replace(b"not appropriate", b"not appropriatE", 1)
            archive.writestr(f"{TOP}/{relative}", data)
    return target


@pytest.fixture(scope="module")
def server(real_data, tmp_path_factory):
    """Serve an intact, an altered and a truncated archive on 127.0.0.1; yield the base URL."""
    folder = tmp_path_factory.mktemp("served")
    intact = _zip(real_data, folder / "intact.zip")
    _zip(real_data, folder / "altered.zip", alter=ALTERED)
    (folder / "truncated.zip").write_bytes(intact.read_bytes()[: intact.stat().st_size // 2])
    handler = functools.partial(http.server.SimpleHTTPRequestHandler, directory=str(folder))
    handler.log_message = lambda *args: None
    httpd = http.server.ThreadingHTTPServer(("127.0.0.1", 0), handler)
    thread = threading.Thread(target=httpd.serve_forever, daemon=True)
    thread.start()
    yield f"http://127.0.0.1:{httpd.server_address[1]}"
    httpd.shutdown()
    httpd.server_close()


def _leftovers(parent: Path) -> list[Path]:
    return [p for p in parent.iterdir() if ".partial-" in p.name]


def test_registry_lists_every_file_of_the_commit():
    files = registry()
    assert len(files) == 54
    assert sum(f.startswith("aggregated-features/") for f in files) == 26
    assert sum(f.startswith("sequential-features/") for f in files) == 26


def test_the_local_copy_matches_the_pinned_hashes(real_data):
    assert check_dataset(real_data) == real_data


def test_fetch_downloads_checks_and_records_the_commit(server, tmp_path):
    dest = fetch_dataset(tmp_path / "data", url=f"{server}/intact.zip")
    check_dataset(dest)
    assert (dest / "SOURCE_COMMIT").read_text().strip() == COMMIT
    assert not _leftovers(tmp_path)


def test_fetch_keeps_an_intact_copy_without_downloading(server, tmp_path):
    dest = fetch_dataset(tmp_path / "data", url=f"{server}/intact.zip")
    marker = dest / "kept"
    marker.write_text("")
    fetch_dataset(dest, url=f"{server}/does-not-exist.zip")
    assert marker.exists()


@pytest.mark.parametrize("name, message", [("altered.zip", r"(?s)altered\.zip has 1 file\(s\) that differ.*features_aggregated\.csv: sha256.*Nothing was written"),
                                           ("truncated.zip", "not a readable zip archive")])
def test_a_bad_archive_fails_clearly_and_leaves_nothing(server, tmp_path, name, message):
    with pytest.raises(DatasetIntegrityError, match=message):
        fetch_dataset(tmp_path / "data", url=f"{server}/{name}")
    assert not (tmp_path / "data").exists()
    assert not _leftovers(tmp_path)


def test_a_damaged_copy_is_not_overwritten_without_force(server, tmp_path):
    dest = fetch_dataset(tmp_path / "data", url=f"{server}/intact.zip")
    damaged = dest / ALTERED
    damaged.write_text("start,end\n")
    with pytest.raises(DatasetIntegrityError, match="rerun with --force"):
        fetch_dataset(dest, url=f"{server}/intact.zip")
    assert damaged.read_text() == "start,end\n"
    fetch_dataset(dest, url=f"{server}/intact.zip", force=True)
    check_dataset(dest)


def test_command_line_check_reports_a_damaged_copy(server, tmp_path, capsys):
    dest = fetch_dataset(tmp_path / "data", url=f"{server}/intact.zip")
    assert fetch.main(["--check", str(dest)]) == 0
    (dest / ALTERED).unlink()
    assert fetch.main(["--check", str(dest)]) == 1
    assert f"{ALTERED}: missing" in capsys.readouterr().err
