"""The numbers each notebook reports, recorded as one JSON file per notebook.

Notebooks call :func:`record`; the tests and the book's summary call :func:`read`, so that
both see exactly the figures that the last run computed. :func:`glue` also hands numbers
to the book's prose (MyST's ``{glue:text}`` role), so that a recap states what its run found.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from topicutils.utils.cache import atomic_json
from topicutils.utils.paths import results_dir


def _plain(value: Any) -> Any:
    """Turn numpy values and pandas tables into JSON-serialisable Python values; a table
    becomes a list of records, its index a column and nested column names joined by '/'."""
    if isinstance(value, pd.DataFrame):
        table = value.copy()
        if isinstance(table.columns, pd.MultiIndex):
            table.columns = ["/".join(map(str, c)) for c in table.columns]
        table.columns = table.columns.map(str)
        return table.reset_index().to_dict("records")
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    raise TypeError(f"cannot record a value of type {type(value).__name__}")


def path_for(notebook: str) -> Path:
    """Return the JSON file that holds a notebook's recorded numbers."""
    return results_dir() / f"{notebook}.json"


def record(notebook: str, **values: Any) -> dict[str, Any]:
    """Add ``values`` to the notebook's record (replacing same-named ones); return it all.

    The file is replaced atomically, so an interrupted run never leaves it half-written.
    """
    path = path_for(notebook)
    recorded = read(notebook) if path.is_file() else {}
    recorded.update(values)
    atomic_json(path, recorded, indent=2, sort_keys=True, default=_plain)
    return recorded


def read(notebook: str) -> dict[str, Any]:
    """Return the numbers a notebook recorded in its last run."""
    path = path_for(notebook)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: notebook {notebook!r} has recorded nothing yet; run it first.")
    return json.loads(path.read_text())


def reset(notebook: str) -> None:
    """Forget what a notebook recorded before, so that a run starts from nothing."""
    path_for(notebook).unlink(missing_ok=True)


def glue(notebook: str, **numbers: Any) -> dict[str, Any]:
    """Record ``numbers`` (plain numbers or strings) under the notebook's ``recap`` and glue
    each by name for the prose of the book (``{glue:text}`name:.2f```); return them."""
    from myst_nb import glue as myst_glue

    plain = {name: _plain(value) if isinstance(value, (np.generic, np.ndarray)) else value
             for name, value in numbers.items()}
    bad = [name for name, value in plain.items() if not isinstance(value, (int, float, str))]
    if bad:
        raise TypeError(f"glue numbers or strings only; {bad} are neither")
    recap = read(notebook).get("recap", {}) if path_for(notebook).is_file() else {}
    record(notebook, recap={**recap, **plain})
    for name, value in plain.items():
        myst_glue(name, value, display=False)
    return plain
