"""Files that must never be seen half-written, and the code fingerprint that keys what is cached.

:func:`atomic_write` writes to a private temporary file beside the target and renames it
into place, so an interrupted run or a concurrent reader never sees a partial file; the
runner's cells, the notebooks' records and the parsed sequences are all written through
it. :func:`computing` lets processes that need one cached value wait for the one that
computes it, instead of computing it again (two builds, or a cluster's workers, on one cache).
:func:`code_fingerprint` hashes the code of the modules that compute results
(comments and docstrings aside), so that a cached result never outlives the code that
computed it.
"""

from __future__ import annotations

import ast
import hashlib
import json
import os
import platform
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from importlib import metadata
from pathlib import Path

from filelock import FileLock

#: Modules whose code decides what a cell computes, by their path below ``topicutils``
#: (presentation modules are left out, so that a change to a plot or a table does not throw
#: the computed cells away).
COMPUTING_MODULES = ("data.dataset", "data.features", "data.sequences", "data.state", "experiments.runner",
                     "models.baselines", "models.nn.fused_recurrent", "models.nn.mlp", "models.nn.recurrent", "models.nn.stacked",
                     "models.registry", "protocol.evaluate", "protocol.preprocessing", "protocol.sampling",
                     "protocol.splits", "protocol.tasks", "tuning.forests", "tuning.kernels", "tuning.search",
                     "tuning.selection")
#: Compiled sources beside a module, part of its fingerprint (as text: no syntax tree here).
COMPILED_SOURCES = {"models.nn.fused_recurrent": "fused_recurrent.cpp"}
#: Modules whose code decides a chapter's numbers: the computing modules and those that
#: score the runner's kept predictions (a run's record names each one's fingerprint).
RECORDED_MODULES = COMPUTING_MODULES + ("studies.calibration", "studies.generalization",
                                        "studies.knowledge", "studies.operating", "studies.sessionwise")
#: Packages whose version can change a computed number (their arithmetic or their random streams).
NUMERIC_PACKAGES = ("numpy", "scipy", "pandas", "scikit-learn", "imbalanced-learn", "torch")
#: The package's folder.
PACKAGE_DIR = Path(__file__).resolve().parents[1]


def atomic_write(path: Path, write: Callable[[Path], None], suffix: str = "") -> None:
    """Create ``path`` (and its folder) by ``write(temporary)``, then rename it into place.
    ``suffix`` is the temporary file's ending, for writers that insist on one (``.npz``)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    partial = path.with_name(f".{path.name}.{os.getpid()}.partial{suffix}")
    try:
        write(partial)
        os.replace(partial, path)
    finally:
        partial.unlink(missing_ok=True)


def atomic_json(path: Path, payload, **dumps) -> None:
    """Write ``payload`` as JSON to ``path`` atomically (``dumps``: options of :func:`json.dumps`)."""
    text = json.dumps(payload, **({"default": str} | dumps))
    atomic_write(path, lambda partial: partial.write_text(text))


@contextmanager
def computing(path: Path) -> Iterator[None]:
    """Hold the lock of the cached file ``path`` while computing it: another process that
    computes the same file waits until it is written, then reads it. A process may take a
    lock it already holds. Locks follow the order their callers nest them in, so two
    processes never wait on each other (:mod:`topicutils.experiments.runner`)."""
    path = Path(path)
    lock = path.parent / "locks" / f"{path.name}.lock"  # beside, in their own folder; they may stay
    lock.parent.mkdir(parents=True, exist_ok=True)
    with FileLock(lock, is_singleton=True):
        yield


def _code(source: str) -> str:
    """The code of a module without its comments and docstrings (its syntax tree)."""
    tree = ast.parse(source)
    for node in ast.walk(tree):
        body = getattr(node, "body", None)
        if isinstance(body, list) and body and isinstance(body[0], ast.Expr) \
                and isinstance(body[0].value, ast.Constant) and isinstance(body[0].value.value, str):
            node.body = body[1:] or [ast.Pass()]
    return ast.dump(tree)


def module_file(name: str) -> Path:
    """The file of a module named by its path below ``topicutils`` (``"tuning.forests"``)."""
    return PACKAGE_DIR.joinpath(*name.split(".")).with_suffix(".py")


def _module_code(name: str) -> str:
    """A module's code (:func:`_code`), followed by the text of its compiled sources."""
    path, compiled = module_file(name), COMPILED_SOURCES.get(name)
    return _code(path.read_text()) + ("" if compiled is None else path.with_name(compiled).read_text())


def module_fingerprints() -> dict[str, str]:
    """The fingerprint of the code of each module of :data:`RECORDED_MODULES`, by name."""
    return {name: hashlib.sha256(_module_code(name).encode()).hexdigest()[:16] for name in RECORDED_MODULES}


def code_fingerprint() -> str:
    """Hash of the code of the modules that compute results (comments and docstrings aside)."""
    digest = hashlib.sha256()
    for name in COMPUTING_MODULES:
        digest.update(_module_code(name).encode())
    return digest.hexdigest()[:16]


def cpu_signature() -> str:
    """A short signature of this CPU's kind and instruction sets. Compiled code built for
    it (``-march=native``) and the vector paths of the numeric libraries depend on it."""
    flags = ""
    cpuinfo = Path("/proc/cpuinfo")
    if cpuinfo.is_file():
        flags = next((line for line in cpuinfo.read_text().splitlines() if line.startswith("flags")), "")
    return hashlib.sha256(f"{platform.machine()} {platform.processor()} {flags}".encode()).hexdigest()[:10]


def environment_fingerprint() -> dict[str, str | None]:
    """What besides the code can change a computed number: the versions of
    :data:`NUMERIC_PACKAGES` (None for one not installed), Python's, and the CPU (:func:`cpu_signature`)."""
    versions = {}
    for package in NUMERIC_PACKAGES:
        try:
            versions[package] = metadata.version(package)
        except metadata.PackageNotFoundError:
            versions[package] = None
    return versions | {"python": platform.python_version(), "cpu": cpu_signature()}
