"""Time the forward selection with the paper's RBF SVM three ways, on the book's data: from
precomputed kernels with libsvm called directly (``topicutils.tuning.selection.rbf_cv_scores``,
what the book runs), from the same kernels through scikit-learn's public ``SVC``
(``topicutils.tuning.kernels.fit_predict_public``), and with libsvm computing every kernel
itself (``cv_score`` per candidate), and check that all choose the same features with the
same scores. One process (``--n-jobs 1``, the default), so that the public way's switch
reaches every fit.

    python benchmarks/selection.py               # writes benchmarks/results/selection.json
    python benchmarks/selection.py --steps 5     # shorter

Each task's training rows of the paper's first split (all participants), preprocessed as the
book does, searched for ``--steps`` features with 5 folds; seconds per search, the commit.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

RESULTS = Path(__file__).resolve().parent / "results"


def main() -> None:
    from unittest import mock

    from topicutils.experiments.runner import Cell, paper_runner
    from topicutils.protocol.preprocessing import make_preprocessor
    from topicutils.tuning import selection
    from topicutils.tuning.kernels import fit_predict_public
    from topicutils.utils.paths import PROJECT_ROOT
    from topicutils.utils.profiling import provenance

    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--steps", type=int, default=20, help="features to select (the paper's 20)")
    parser.add_argument("--n-jobs", type=int, default=1)
    parser.add_argument("--name", default="selection", help="results file name, without .json")
    args = parser.parse_args()
    runner, precomputable = paper_runner(n_jobs=args.n_jobs), selection._precomputable
    searches = []
    for task_name in ("three_class", "step1", "step2"):
        columns = runner.cell_columns(Cell("all", 0, "SVM", (task_name,), "all"), task_name)
        view, X, y = runner.task_data("all", 0, task_name, columns)
        preprocessor = make_preprocessor(columns, **runner.scaling("all", 0, task_name, X))
        prepared = preprocessor.fit_transform(X.iloc[view.train])
        labels, seconds, tables = y.iloc[view.train].astype(str), {}, {}
        for way, precompute, fit in (("precomputed kernels", True, selection.fit_predict_precomputed),
                                     ("precomputed kernels, public SVC", True, fit_predict_public),
                                     ("libsvm's kernels", False, None)):
            with mock.patch.object(selection, "_precomputable", lambda e, s, on=precompute: on and precomputable(e, s)), \
                    mock.patch.object(selection, "fit_predict_precomputed", fit or selection.fit_predict_precomputed):
                start = time.perf_counter()
                tables[way] = selection.forward_selection(prepared, labels, args.steps, random_state=view.seed,
                                                          n_jobs=args.n_jobs)
                seconds[way] = round(time.perf_counter() - start, 2)
        fast, *others = tables.values()
        searches.append(dict(task=task_name, rows=len(prepared), candidates=len(columns), seconds=seconds,
                             same_features=all(fast["feature"].tolist() == o["feature"].tolist() for o in others),
                             same_scores=all(fast["score"].tolist() == o["score"].tolist() for o in others),
                             features=fast["feature"].tolist()))
        print(searches[-1]["task"], seconds, "same" if searches[-1]["same_scores"] else "DIFFERENT")
    report = dict(**provenance(PROJECT_ROOT), n_jobs=args.n_jobs, steps=args.steps, searches=searches)
    RESULTS.mkdir(exist_ok=True)
    (RESULTS / f"{args.name}.json").write_text(json.dumps(report, indent=2) + "\n")
    print(f"written {RESULTS / args.name}.json")


if __name__ == "__main__":
    main()
