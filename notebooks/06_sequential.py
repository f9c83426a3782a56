# %% [markdown]
# # Sequence models: LSTM and GRU on the 4 Hz features (Tables 1 and 2)
#
# **What this run found.** On three classes, the GRU scores {glue:text}`gru_test:.2f` on the test set and
# {glue:text}`gru_holdout:.2f` on the holdout, and the LSTM {glue:text}`lstm_test:.2f` and
# {glue:text}`lstm_holdout:.2f` (the paper, for reference: {glue:text}`gru_test_paper:.2f`,
# {glue:text}`gru_holdout_paper:.2f`, {glue:text}`lstm_test_paper:.2f`,
# {glue:text}`lstm_holdout_paper:.2f`). The random forest scores {glue:text}`rf_test:.2f`
# and {glue:text}`rf_holdout:.2f`. The best on the holdout is the {glue:text}`best_holdout`
# ({glue:text}`best_holdout_f1:.2f`).
#
# Aggregating each feature over 2 s windows throws away how it moves. The paper's second
# approach (Hadjiantonis et al., 2024, Sec. IV-C) feeds recurrent networks the same signals
# sampled at 4 Hz, 17 steps from 2 s before to 2 s after the end of the utterance: an LSTM
# and a GRU with one recurrent layer, whose last state feeds a softmax layer, with a
# dropout of 0.1 on the inputs and on the recurrent connections. Everything else is as for
# the classic models: the same splits, the same per-participant normalisation (pooled
# over the time steps of each signal), the same balancing inside each fit, the same grid
# search and scoring. This chapter adds their rows to Tables 1 and 2.

# %%
import pandas as pd

from topicutils.experiments.runner import CLASSIC_MODELS, GROUPS, SEQUENCE_MODELS, Cell, grid, paper_runner
from topicutils.report import results
from topicutils.report.parameters import check_namespace
from topicutils.report.plots import plot_learning_curves, plot_score_heatmap, plot_scores_vs_paper
from topicutils.report.tables import KEYS, best_params, score_summary, side_by_side, value, with_reference

# %% tags=["parameters"]
QUICK: bool = False  # one grid point, few epochs and one seed, for CI
SEED: int = 0  # first seed of the paper's split
N_SEEDS: int = 0  # number of seeds; 0: 5 (1 when QUICK)
N_JOBS: int = 2  # parallel processes of the fits (each uses one torch thread)
VARIANT: str = "paper"  # "paper": 25 sessions, complete rows; "public": all 26 sessions
UNSEEN: str = "own"  # z-score of participants without training rows: "own" or "global"

# %%
check_namespace(globals())
results.reset("06_sequential")
runner = paper_runner(VARIANT, quick=QUICK, seed=SEED, n_seeds=N_SEEDS, n_jobs=N_JOBS, unseen=UNSEEN)
splits = runner.split_indices()

# %% [markdown]
# ## Table 1: three classes, all six models
# The classic models' cells come from the cache of the models chapter (or are computed
# here if it has not run). The fits of each sequence model's grid search (in the full grid
# 9 settings × 5 folds), for every seed at once, are trained together as stacked networks
# (`topicutils.tuning.search`), which gives the same models as fitting them one by one, in a
# fraction of the time.

# %%
three_class = runner.run(grid(GROUPS, CLASSIC_MODELS + SEQUENCE_MODELS, splits))
table1 = with_reference(score_summary(three_class))
side_by_side(score_summary(three_class), index=["set", "model"], columns="group")

# %%
plot_scores_vs_paper(table1);

# %% [markdown]
# ## One fit, epoch by epoch
# As in the paper, each fold model of the grid search stops early on its validation fold:
# when the loss there has not fallen for ten epochs, training ends and the best epoch's
# weights are kept. The curves of the first fold model of the best setting, on the first
# split (the fits of Table 1 above, all sessions):

# %%
fits = {name: runner.fitted(Cell("all", 0, name), "three_class").members[0][-1] for name in SEQUENCE_MODELS}
plot_learning_curves({name: fit.history_ for name, fit in fits.items()});

# %% [markdown]
# ## Table 2: both binary steps, all six models

# %%
steps = runner.run(grid(["all"], CLASSIC_MODELS + SEQUENCE_MODELS, splits, tasks=("step1", "step2")))
binary = steps[steps["task"].isin(["step1", "step2"])]
table2 = with_reference(score_summary(binary))
side_by_side(score_summary(binary), index=["set", "model"], columns="task")

# %%
plot_score_heatmap(table2, columns="task", title="two-step binary classification, all sessions: ours (paper, reference)");

# %% [markdown]
# The settings the grid searches chose for the sequence models:

# %%
best_params(pd.concat([three_class, binary])[lambda t: t["model"].isin(SEQUENCE_MODELS)])

# %%
results.record("06_sequential", table1=table1, table2=table2,
               per_seed=score_summary(pd.concat([three_class, binary]), by=KEYS + ["seed", "holdout_session"]),
               epochs={name: fit.n_epochs_ for name, fit in fits.items()});
cell = dict(group="all", task="three_class")
best = table1[(table1["group"] == "all") & (table1["set"] == "holdout")].sort_values("mean")
results.glue("06_sequential", **{f"{m.lower()}_{where}": value(table1, **cell, model=m, set=where)
                                 for m in ("LSTM", "GRU", "RF") for where in ("test", "holdout")},
             **{f"{m.lower()}_{where}_paper": value(table1, "paper_mean", **cell, model=m, set=where)
                for m in ("LSTM", "GRU") for where in ("test", "holdout")},
             gru_step1_test=value(table2, model="GRU", group="all", task="step1", set="test"),
             rf_step1_test=value(table2, model="RF", group="all", task="step1", set="test"),
             best_holdout=best["model"].iloc[-1], best_holdout_f1=best["mean"].iloc[-1],
             gru_epochs=fits["GRU"].n_epochs_);

# %% [markdown]
# ## Recap
# - Three classes, all sessions: the GRU scores {glue:text}`gru_test:.2f` on the test set
#   (paper: {glue:text}`gru_test_paper:.2f`) and {glue:text}`gru_holdout:.2f` on the holdout
#   (paper: {glue:text}`gru_holdout_paper:.2f`); the LSTM {glue:text}`lstm_test:.2f` and
#   {glue:text}`lstm_holdout:.2f` (paper: {glue:text}`lstm_test_paper:.2f`,
#   {glue:text}`lstm_holdout_paper:.2f`), beside the random forest's {glue:text}`rf_test:.2f`
#   and {glue:text}`rf_holdout:.2f`. The best on the holdout is the
#   {glue:text}`best_holdout` ({glue:text}`best_holdout_f1:.2f`).
# - Step 1: GRU {glue:text}`gru_step1_test:.2f` on the test set, RF {glue:text}`rf_step1_test:.2f`.
#   The GRU fit shown above stopped after {glue:text}`gru_epochs` epochs.
# - The LSTM and GRU see the 17 samples of 47 signals; their recurrent dropout is our own
#   variational cell (`topicutils.models.nn.recurrent`), as PyTorch's fused layers have none.
# - Each fold model stops early on its validation fold, as in the paper; the grid search
#   trains all its fits (every setting, fold and seed of a table cell) at once, as one
#   stacked network per batch and hidden size.
# - They run through the same runner, splits and scoring as the classic models, so their
#   rows in Tables 1 and 2 compare like with like.
