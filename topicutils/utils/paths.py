"""Where the project keeps its data, caches and recorded results.

Every path the notebooks use comes from here, so that papermill, JupyterLab and the book
builder find the same files whatever their working directory.
"""

from __future__ import annotations

import os
from pathlib import Path

#: The project's root: the folder holding ``topicutils/`` (an editable install keeps it).
PROJECT_ROOT = Path(__file__).resolve().parents[2]

#: Environment variable naming a local copy of the dataset (CI points it at ``../shared``).
DATA_ENV = "TOPICUTILS_DATA"
#: Environment variables that move the cache and the results folders.
CACHE_ENV = "TOPICUTILS_CACHE"
RESULTS_ENV = "TOPICUTILS_RESULTS"
#: Environment variable that moves the folder of committed benchmark records the book shows.
RECORDS_ENV = "TOPICUTILS_RECORDS"

#: Name of the dataset folder, as the public repository is called.
DATASET_NAME = "topic-change-robot-discussions-data-2024"
#: Where ``python -m topicutils.data.fetch`` puts the dataset when no directory is given.
DEFAULT_DATA_DIR = PROJECT_ROOT / "data" / DATASET_NAME

FETCH_HINT = (
    "Download it with `make data` (or `python -m topicutils.data.fetch`), or point the "
    f"environment variable {DATA_ENV} at a local copy of the dataset repository."
)


class DataNotFoundError(FileNotFoundError):
    """The dataset directory is missing or is not a copy of the dataset."""


def data_dir(path: str | os.PathLike | None = None) -> Path:
    """Return the dataset directory: ``path``, else ``$TOPICUTILS_DATA``, else ``data/``.

    Raises
    ------
    DataNotFoundError
        If the chosen directory does not exist or lacks the dataset's two folders; the
        message says where it looked and which command fetches the data.
    """
    if path is not None:
        chosen, origin = Path(path), "the path given"
    elif os.environ.get(DATA_ENV):
        chosen, origin = Path(os.environ[DATA_ENV]), f"${DATA_ENV}"
    else:
        chosen, origin = DEFAULT_DATA_DIR, "the default download location"
    chosen = chosen.expanduser().resolve()
    missing = [d for d in ("aggregated-features", "sequential-features") if not (chosen / d).is_dir()]
    if missing:
        what = "does not exist" if not chosen.exists() else f"has no {' or '.join(missing)} folder"
        raise DataNotFoundError(f"Dataset directory {chosen} ({origin}) {what}. {FETCH_HINT}")
    return chosen


def _dir_from_env(env: str, default: Path) -> Path:
    chosen = Path(os.environ.get(env) or default).expanduser().resolve()
    chosen.mkdir(parents=True, exist_ok=True)
    return chosen


def cache_dir() -> Path:
    """Return (and create) the folder for derived, recomputable files."""
    return _dir_from_env(CACHE_ENV, PROJECT_ROOT / ".cache")


def results_dir() -> Path:
    """Return (and create) the folder where notebooks record the numbers they report."""
    return _dir_from_env(RESULTS_ENV, PROJECT_ROOT / "results")


def records_dir() -> Path:
    """Return the folder of the committed records of full runs that the book shows
    (``$TOPICUTILS_RECORDS``, else the project's ``benchmarks/results/``); not created."""
    return Path(os.environ.get(RECORDS_ENV) or PROJECT_ROOT / "benchmarks" / "results").expanduser().resolve()
