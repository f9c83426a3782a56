"""Where cells are computed changes nothing: local processes and a Dask cluster give the
results of a run in this process."""

from __future__ import annotations

import pandas as pd
import pytest

from topicutils.experiments import backends
from topicutils.experiments.runner import ExperimentRunner, grid
from topicutils.protocol.splits import PaperSplit

from conftest import synthetic_sequences, synthetic_utterances

CELLS = grid(["all"], ["DT", "heuristic"], range(2)) + grid(["all"], ["GRU"], range(2), tasks=("step1",))
#: The GRU is here to show that a stacked batch travels whole: the smallest that trains.
TINY_GRU = {"GRU": {"hidden_size": [4], "batch_size": [64], "max_epochs": [3]}}


def _runner(**settings):
    table = synthetic_utterances(signal=3.0)
    return ExperimentRunner(table, PaperSplit(n_repeats=2, min_holdout_per_class=3), quick=True, n_select=1, cv=3,
                            sequences=synthetic_sequences(table), grids=TINY_GRU, **settings)


def _results(runner):
    return runner.run(CELLS, progress=False).drop(columns="fit_seconds")


@pytest.fixture(scope="module")
def here():
    return _results(_runner(n_jobs=1, use_cache=False))


def test_local_processes_give_the_results_of_one_process(here):
    pd.testing.assert_frame_equal(_results(_runner(n_jobs=2)), here)


def test_a_dask_cluster_gives_the_results_of_one_process(here, monkeypatch):
    from distributed import Client, LocalCluster

    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster, \
            Client(cluster) as client:
        runner = _runner(n_jobs=2, client=client)
        sent = []
        original = backends.map_batches
        monkeypatch.setattr("topicutils.experiments.runner.map_batches",
                            lambda function, shipped, batches, **kw: sent.extend(batches) or original(function, shipped, batches, **kw))
        pd.testing.assert_frame_equal(_results(runner), here)
        workers = client.run(lambda: __import__("os").getpid())
    assert sorted(map(len, sent)) == [1, 1, 1, 1, 2]  # four classic cells, and both GRU splits in one batch
    assert len(workers) == 2


def test_the_scheduler_comes_from_the_environment(monkeypatch):
    monkeypatch.delenv(backends.SCHEDULER_ENV, raising=False)
    assert backends.client_from_env() is None
