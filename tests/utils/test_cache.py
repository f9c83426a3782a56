"""Atomic writes and the code fingerprint that keys the caches."""

from __future__ import annotations

import json

import pytest

from topicutils.utils import cache


def test_the_cache_key_covers_every_module_the_runner_computes_with():
    import subprocess
    import sys

    # what it imports, and what its models import where they are made (the torch networks)
    loaded = subprocess.run([sys.executable, "-c", "import sys, topicutils.experiments.runner as x; "
                             "[spec.make(0) for spec in x.MODELS.values()]; "
                             "print(' '.join(m.removeprefix('topicutils.') for m, v in sys.modules.items() "
                             "if m.startswith('topicutils.') and not hasattr(v, '__path__')))"],
                            capture_output=True, text=True, check=True).stdout.split()
    # where (files, processes, a cluster) and how long, not what
    plumbing = {"utils.paths", "experiments.backends", "utils.profiling", "utils.cache"}
    assert set(loaded) - plumbing == set(cache.COMPUTING_MODULES)


def test_comments_and_docstrings_do_not_change_the_cache_key():
    source = 'def f(x):\n    """Say what."""\n    return x + 1  # a comment\n'
    assert cache._code(source) == cache._code('def f(x):\n    return x + 1\n')
    assert cache._code(source) != cache._code('def f(x):\n    return x + 2\n')


def test_an_atomic_write_that_fails_leaves_neither_a_file_nor_a_partial_one(tmp_path):
    target = tmp_path / "deep" / "cell.json"

    def broken(partial):
        partial.write_text("half")
        raise RuntimeError("interrupted")

    with pytest.raises(RuntimeError):
        cache.atomic_write(target, broken)
    assert list(tmp_path.rglob("*")) == [tmp_path / "deep"]
    cache.atomic_json(target, {"f1": 0.5})
    assert json.loads(target.read_text()) == {"f1": 0.5} and list(target.parent.iterdir()) == [target]


def test_each_computing_module_has_its_own_fingerprint():
    fingerprints = cache.module_fingerprints()
    assert len(set(fingerprints.values())) == len(fingerprints) == len(cache.RECORDED_MODULES)


def _copy_of(name: str, folder):
    """A copy of a computing module and its compiled sources in ``folder``, where
    :func:`cache.module_file` will find it."""
    import shutil

    source = cache.module_file(name)
    for path in [source] + ([source.with_name(cache.COMPILED_SOURCES[name])] if name in cache.COMPILED_SOURCES else []):
        shutil.copy(path, folder / path.name)
    return folder / source.name


@pytest.mark.parametrize("name", ["tuning.forests", "models.nn.fused_recurrent"])
def test_a_change_to_a_module_s_code_or_compiled_source_changes_the_fingerprint(name, tmp_path, monkeypatch):
    before = cache.code_fingerprint()
    copy, original = _copy_of(name, tmp_path), cache.module_file
    monkeypatch.setattr(cache, "module_file", lambda n: copy if n == name else original(n))
    assert cache.code_fingerprint() == before  # the copy is the same code
    changed = copy.with_name(cache.COMPILED_SOURCES[name]) if name in cache.COMPILED_SOURCES else copy
    changed.write_text(changed.read_text() + "\n// one more line\n" if changed.suffix == ".cpp"
                       else changed.read_text() + "\nLIMIT = 1\n")
    assert cache.code_fingerprint() != before


def test_the_environment_fingerprint_names_the_numeric_packages_and_the_cpu(monkeypatch):
    before = cache.environment_fingerprint()
    assert set(cache.NUMERIC_PACKAGES) | {"python", "cpu"} == set(before) and before["torch"]
    real = cache.metadata.version
    monkeypatch.setattr(cache.metadata, "version", lambda p: "0.0" if p == "scikit-learn" else real(p))
    assert cache.environment_fingerprint() == before | {"scikit-learn": "0.0"}


def test_a_torch_network_s_cache_names_the_recurrence_that_trained_it(monkeypatch):
    from topicutils.experiments.runner import ExperimentRunner
    from topicutils.models.nn import fused_recurrent
    from topicutils.protocol.splits import PaperSplit

    from conftest import synthetic_utterances

    runner = ExperimentRunner(synthetic_utterances(), PaperSplit(n_repeats=1, min_holdout_per_class=3))
    paths = {}
    for path in ("compiled", "python"):
        monkeypatch.setattr(fused_recurrent, "path", lambda path=path: path)
        paths[path] = {m: runner._cache_path("cell", {"model": m}) for m in ("GRU", "MLP", "RF")}
    assert paths["compiled"]["GRU"] != paths["python"]["GRU"] and paths["compiled"]["MLP"] != paths["python"]["MLP"]
    assert paths["compiled"]["RF"] == paths["python"]["RF"]  # no torch in it


def _compute_once(runner, key, log, start):
    """Wait for ``start``, then ask the runner for a cached value that takes a while to compute."""
    import time

    start.wait()

    def compute():
        with open(log, "a") as out:
            out.write("computed\n")
        time.sleep(0.5)  # long enough for the other process to ask meanwhile
        return {"f1": 0.5}
    assert runner._cached("cell", key, compute) == {"f1": 0.5}


def test_two_processes_that_need_one_cached_value_compute_it_once(tmp_path):
    import multiprocessing

    from topicutils.experiments.runner import ExperimentRunner
    from topicutils.protocol.splits import PaperSplit

    from conftest import synthetic_utterances

    runner = ExperimentRunner(synthetic_utterances(), PaperSplit(n_repeats=1, min_holdout_per_class=3))
    log, context = tmp_path / "log", multiprocessing.get_context("fork")  # the runner as it is, no re-import
    start = context.Event()
    workers = [context.Process(target=_compute_once, args=(runner, {"cell": "one"}, log, start)) for _ in range(2)]
    for worker in workers:
        worker.start()
    start.set()
    for worker in workers:
        worker.join(30)
    assert [w.exitcode for w in workers] == [0, 0]
    assert log.read_text() == "computed\n"  # the second waited for the first, then read its value


def _nested(path):
    with cache.computing(path), cache.computing(path):
        pass


def test_a_process_may_take_a_lock_it_holds(tmp_path):
    import multiprocessing

    worker = multiprocessing.get_context("fork").Process(target=_nested, args=(tmp_path / "cell.json",))
    worker.start()
    worker.join(10)  # a lock that waited for itself would never end
    assert worker.exitcode == 0
