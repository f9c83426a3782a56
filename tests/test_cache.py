"""Atomic writes and the code fingerprint that keys the caches."""

from __future__ import annotations

import json

import pytest

from topicutils import cache


def test_the_cache_key_covers_every_module_the_runner_computes_with():
    import subprocess
    import sys

    # what it imports, and what its models import where they are made (the torch networks)
    loaded = subprocess.run([sys.executable, "-c", "import sys, topicutils.experiments as x; "
                             "[spec.make(0) for spec in x.MODELS.values()]; "
                             "print(' '.join(m.split('.')[1] for m in sys.modules if m.startswith('topicutils.')))"],
                            capture_output=True, text=True, check=True).stdout.split()
    # where (files, processes, a cluster) and how long, not what
    assert set(loaded) - {"paths", "backends", "profiling", "cache"} == set(cache.COMPUTING_MODULES)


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
    assert set(fingerprints) == set(cache.RECORDED_MODULES) > set(cache.COMPUTING_MODULES)
    assert len(set(fingerprints.values())) == len(fingerprints)


def test_a_compiled_source_is_part_of_its_module_s_fingerprint():
    from pathlib import Path

    for name, compiled in cache.COMPILED_SOURCES.items():
        assert name in cache.COMPUTING_MODULES
        assert (Path(cache.__file__).parent / compiled).read_text() in cache._module_code(name)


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

    from conftest import synthetic_utterances
    from topicutils.experiments import ExperimentRunner
    from topicutils.splits import PaperSplit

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
