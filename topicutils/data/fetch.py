"""Download the public dataset at a pinned commit and check every file's SHA-256 hash.

The archive GitHub builds for a commit is made on the fly and its bytes are not promised
to be stable, so the check is done on the files inside it against the hashes shipped in
``topicutils/data/SHA256SUMS``. Extraction happens in a temporary folder beside the
destination, which is moved into place only once every hash matches: a failed or
interrupted download never leaves a half-written dataset behind.

Run ``python -m topicutils.data.fetch --help`` for the command line.
"""

from __future__ import annotations

import argparse
import hashlib
import logging
import os
import shutil
import sys
import tempfile
import zipfile
from importlib import resources
from pathlib import Path

import pooch

from topicutils.utils.paths import DATA_ENV, DEFAULT_DATA_DIR

log = logging.getLogger(__name__)

#: The dataset's public repository and the commit this project is pinned to.
REPOSITORY = "ghadj/topic-change-robot-discussions-data-2024"
COMMIT = "5bd2630b7a1321c5df00bf63b99ecb4e56405d3c"
ARCHIVE_URL = f"https://github.com/{REPOSITORY}/archive/{COMMIT}.zip"


class DatasetIntegrityError(RuntimeError):
    """Files of the dataset are missing or differ from the pinned commit's."""


def registry() -> dict[str, str]:
    """Return ``{relative path: sha256}`` for every file of the pinned dataset commit."""
    text = resources.files(__package__).joinpath("SHA256SUMS").read_text()
    entries = (line.split(maxsplit=1) for line in text.splitlines() if line.strip())
    return {path.strip(): digest for digest, path in entries}


def sha256(path: Path) -> str:
    """Return the hex SHA-256 digest of a file."""
    digest = hashlib.sha256()
    with open(path, "rb") as handle:
        for block in iter(lambda: handle.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def dataset_problems(root: str | os.PathLike) -> list[str]:
    """Return one line per file of ``root`` that is missing or has the wrong hash, each
    naming the file by its path in the dataset."""
    root = Path(root)
    problems = []
    for relative, expected in registry().items():
        path = root / relative
        if not path.is_file():
            problems.append(f"{relative}: missing")
        elif (found := sha256(path)) != expected:
            problems.append(f"{relative}: sha256 {found}, expected {expected}")
    return problems


def _problem_report(problems: list[str]) -> str:
    return "\n  ".join(problems[:10]) + ("\n  ..." if len(problems) > 10 else "")


def check_dataset(root: str | os.PathLike) -> Path:
    """Raise :class:`DatasetIntegrityError` unless ``root`` holds the pinned files intact."""
    problems = dataset_problems(root)
    if problems:
        raise DatasetIntegrityError(
            f"{len(problems)} file(s) of the dataset in {root} differ from commit {COMMIT}:\n  "
            f"{_problem_report(problems)}\nFetch a fresh copy with `python -m topicutils.data.fetch --force`."
        )
    return Path(root)


def _extract(archive: Path, target: Path) -> Path:
    """Unpack a GitHub archive into ``target`` and return its single top-level folder."""
    try:
        with zipfile.ZipFile(archive) as zipped:
            for member in zipped.namelist():
                if Path(member).is_absolute() or ".." in Path(member).parts:
                    raise DatasetIntegrityError(f"{archive}: unsafe path {member!r} in the archive")
            zipped.extractall(target)
    except zipfile.BadZipFile as error:
        raise DatasetIntegrityError(f"{archive} is not a readable zip archive ({error}).") from error
    tops = [p for p in target.iterdir() if p.is_dir()]
    if len(tops) != 1:
        raise DatasetIntegrityError(f"{archive}: expected one top-level folder, found {len(tops)}")
    return tops[0]


def fetch_dataset(
    dest: str | os.PathLike = DEFAULT_DATA_DIR,  # folder that will hold the dataset
    *,
    url: str = ARCHIVE_URL,  # zip archive of the pinned commit
    force: bool = False,  # replace an existing folder that fails the check
) -> Path:
    """Download the pinned dataset into ``dest``, check its hashes and return ``dest``.

    An existing ``dest`` that passes the check is kept as it is. One that fails it is
    replaced only with ``force=True``; otherwise a :class:`DatasetIntegrityError` says so.
    """
    dest = Path(dest).expanduser().resolve()
    if dest.exists():
        problems = dataset_problems(dest)
        if not problems:
            log.info("dataset already present and intact in %s", dest)
            return dest
        if not force:
            raise DatasetIntegrityError(
                f"{dest} exists but {len(problems)} file(s) differ from the pinned commit "
                f"(first: {problems[0]}). Nothing was changed; rerun with --force to replace it."
            )
    dest.parent.mkdir(parents=True, exist_ok=True)
    staging = Path(tempfile.mkdtemp(prefix=f".{dest.name}.partial-", dir=dest.parent))
    try:
        archive = pooch.retrieve(url, known_hash=None, fname="archive.zip", path=staging,
                                 progressbar=sys.stderr.isatty())
        root = _extract(Path(archive), staging / "extracted")
        problems = dataset_problems(root)
        if problems:
            raise DatasetIntegrityError(
                f"the archive {url} has {len(problems)} file(s) that differ from commit {COMMIT}:\n  "
                f"{_problem_report(problems)}\nNothing was written to {dest}; retry later or report it.")
        (root / "SOURCE_COMMIT").write_text(COMMIT + "\n")
        if dest.exists():
            shutil.rmtree(dest)
        os.replace(root, dest)
    finally:
        shutil.rmtree(staging, ignore_errors=True)
    log.info("dataset of commit %s fetched into %s", COMMIT, dest)
    return dest


def main(argv: list[str] | None = None) -> int:
    """Command line: fetch the dataset, or check a local copy with ``--check``."""
    parser = argparse.ArgumentParser(prog="python -m topicutils.data.fetch", description=__doc__.split("\n")[0])
    parser.add_argument("--dest", type=Path, default=DEFAULT_DATA_DIR, help="target folder (default: %(default)s)")
    parser.add_argument("--url", default=ARCHIVE_URL, help="archive URL (default: the pinned commit on GitHub)")
    parser.add_argument("--force", action="store_true", help="replace a folder that fails the hash check")
    parser.add_argument("--check", metavar="DIR", nargs="?", const="",
                        help=f"only check the hashes of DIR (default: ${DATA_ENV})")
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    try:
        if args.check is not None:
            target = Path(args.check or os.environ.get(DATA_ENV) or args.dest)
            check_dataset(target)
            print(f"{target}: all {len(registry())} files match commit {COMMIT}")
        else:
            print(fetch_dataset(args.dest, url=args.url, force=args.force))
    except (DatasetIntegrityError, OSError, ValueError) as error:
        print(f"error: {error}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
