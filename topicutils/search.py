"""Grid search with cross-validation for the recurrent models, every fit at once.

The paper tunes its LSTM and GRU by grid search with 5-fold CV, each fold model stopping
early on its validation fold, and scores the best setting's five fold models on the test
and hold-out sets (Hadjiantonis et al., 2024, Sec. V-D). Fitted one by one, these small
networks spend most of their time in per-batch overhead on a CPU, so
:class:`StackedGridSearchCV` prepares every (setting, fold) fit first and trains them
together with :func:`topicutils.recurrent.fit_together`; :func:`fit_searches` does the
same across several searches (e.g. the five seeds of a table cell). scikit-learn's
``GridSearchCV`` cannot do this: it fits one estimator per call, and it cannot hand the
validation fold to ``fit`` for early stopping.
"""

from __future__ import annotations

from collections import defaultdict

import numpy as np
from joblib import Parallel, delayed
from sklearn.base import BaseEstimator, clone
from sklearn.metrics import f1_score
from sklearn.model_selection import ParameterGrid, check_cv

from topicutils.recurrent import fit_together, to_tensor

#: Settings of the fits trained in one stack: members that share them waste no padding.
STACK_BY = ("batch_size", "hidden_size")


class StackedGridSearchCV(BaseEstimator):
    """Grid search with CV over a pipeline whose last step is a
    :class:`~topicutils.recurrent.RecurrentClassifier`, scored by macro F1 on the
    validation folds, on which each fold model also stops early.

    The pipeline's earlier steps (scaling, balancing) are fitted once per fold on the
    fold's training rows; the grid may only name the last step's parameters
    (``<step>__<param>``). After ``fit``: ``best_params_``, ``best_score_``,
    ``best_index_``, ``cv_results_`` and ``best_estimators_``, the best setting's fold
    models as fitted pipelines (what the paper scores).
    """

    def __init__(self, estimator, param_grid, cv=5, n_jobs=None, progress=False):
        self.estimator = estimator
        self.param_grid = param_grid
        self.cv = cv
        self.n_jobs = n_jobs
        self.progress = progress

    def prepare(self, X, y) -> list[tuple]:
        """Fit the preprocessing of every fold and return the fits to train, as
        ``(estimator, (X, y, X_val, y_val))`` pairs."""
        name, final = self.estimator.steps[-1]
        self.settings_ = list(ParameterGrid(self.param_grid))
        for key in {k for s in self.settings_ for k in s}:
            if not key.startswith(f"{name}__"):
                raise ValueError(f"grid key {key!r}: only the last step's parameters ({name}__...) can be searched")
        y = np.asarray(y)
        self.folds_, self.fold_steps_, self.val_targets_, self._val_inputs, jobs = [], [], [], [], []
        for train, val in check_cv(self.cv, y, classifier=True).split(X, y):
            steps = [(n, clone(s)) for n, s in self.estimator.steps[:-1]]
            X_fit, y_fit = X.iloc[train], y[train]
            for _, step in steps:
                if hasattr(step, "fit_resample"):  # a sampler: training rows only
                    X_fit, y_fit = step.fit_resample(X_fit, y_fit)
                else:
                    X_fit = step.fit(X_fit, y_fit).transform(X_fit)
            X_val = X.iloc[val]
            for _, step in steps:
                if not hasattr(step, "fit_resample"):
                    X_val = step.transform(X_val)
            data = (to_tensor(X_fit, final.n_steps), np.asarray(y_fit), to_tensor(X_val, final.n_steps), y[val])
            jobs += [(clone(final).set_params(**{k.split("__", 1)[1]: v for k, v in s.items()}), data)
                     for s in self.settings_]
            self.folds_.append((train, val))
            self.fold_steps_.append(steps)
            self.val_targets_.append(y[val])
            self._val_inputs.append(data[2])
        return jobs

    def finish(self, fitted) -> StackedGridSearchCV:
        """Score the fitted fold models (in the order :meth:`prepare` gave them) and keep
        the best setting's."""
        from imblearn.pipeline import Pipeline

        n_settings = len(self.settings_)
        scores = np.empty((len(self.folds_), n_settings))
        for f, val_y in enumerate(self.val_targets_):
            X_val = self._val_inputs[f]
            for s in range(n_settings):
                scores[f, s] = f1_score(val_y, fitted[f * n_settings + s].predict(X_val), average="macro")
        mean = scores.mean(axis=0)
        self.best_index_ = int(np.argmax(mean))  # the first of equals, as GridSearchCV
        self.best_params_, self.best_score_ = self.settings_[self.best_index_], float(mean[self.best_index_])
        self.cv_results_ = {"params": self.settings_, "mean_test_score": mean, "std_test_score": scores.std(axis=0),
                            **{f"split{f}_test_score": scores[f] for f in range(len(self.folds_))},
                            "mean_epochs": np.array([np.mean([fitted[f * n_settings + s].n_epochs_
                                                              for f in range(len(self.folds_))])
                                                     for s in range(n_settings)])}
        name = self.estimator.steps[-1][0]
        self.best_estimators_ = [Pipeline(steps + [(name, fitted[f * n_settings + self.best_index_])])
                                 for f, steps in enumerate(self.fold_steps_)]
        del self._val_inputs  # tensors of the validation folds: no longer needed
        return self

    def fit(self, X, y) -> StackedGridSearchCV:
        """Run the search on rows ``X`` (a wide ``signal@step`` table) and classes ``y``."""
        return fit_searches([self], [(X, y)], n_jobs=self.n_jobs, progress=self.progress)[0]


def fit_searches(searches, data, n_jobs=None, progress: bool = False, stack_by=STACK_BY):
    """Run several :class:`StackedGridSearchCV` (``data[k]`` = ``(X, y)`` of ``searches[k]``),
    training all their fits together: one stack per distinct ``stack_by`` setting, the
    stacks spread over ``n_jobs`` processes. Returns the searches, fitted."""
    jobs, owners = [], []
    for k, (search, (X, y)) in enumerate(zip(searches, data)):
        prepared = search.prepare(X, y)
        jobs += prepared
        owners += [k] * len(prepared)
    stacks = defaultdict(list)
    for j, (estimator, (X_fit, y_fit, _, _)) in enumerate(jobs):
        shape = (X_fit.shape[2], len(np.unique(y_fit)))  # members of a stack share inputs and classes
        stacks[tuple(estimator.get_params()[p] for p in stack_by) + shape].append(j)
    # longest first (most batches per epoch, then widest), so the processes end together
    cost = {key: sum(len(jobs[j][1][0]) for j in members) / jobs[members[0]][0].batch_size * (jobs[members[0]][0].hidden_size + 8)
            for key, members in stacks.items()}
    order = [stacks[key] for key in sorted(stacks, key=cost.get, reverse=True)]
    trained = Parallel(n_jobs=n_jobs)(
        delayed(fit_together)([jobs[j][0] for j in members], [jobs[j][1] for j in members], progress)
        for members in order)
    fitted = [None] * len(jobs)
    for members, estimators in zip(order, trained):
        for j, estimator in zip(members, estimators):
            fitted[j] = estimator
    for k, search in enumerate(searches):
        search.finish([f for f, owner in zip(fitted, owners) if owner == k])
    return searches
