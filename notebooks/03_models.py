# %% [markdown]
# # Three-class classification with classic models (Table 1)
#
# **What this run found.** Over {glue:text}`n_seeds` seed(s), the random forest scores a macro F1 of
# {glue:text}`rf_test:.2f` on the test set and {glue:text}`rf_holdout:.2f` on the holdout
# session (the paper, for reference: {glue:text}`rf_test_paper:.2f` and
# {glue:text}`rf_holdout_paper:.2f`). The best model on the holdout of all sessions is the
# {glue:text}`best_holdout`.
#
# Can a model tell, from the features of the last 4 s, whether the robot should change
# the topic? The paper answers first with four non-sequential models — a decision tree
# (DT), a random forest (RF), an RBF-kernel SVM and a multilayer perceptron (MLP) — on the
# three classes, for two-person groups, three-person groups and all sessions
# (Hadjiantonis et al., 2024, Table 1). Each model is tuned by grid search with 5-fold CV
# on macro F1, and the five fold models of the best setting are scored on the test set
# (unseen utterances of the training sessions) and on the holdout session (an unseen
# group). The feature-based heuristic (next chapter) is the baseline row.
#
# Two choices of ours where the paper is silent change the holdout column, and both are
# shown below: the seeds of a run hold out *distinct* sessions (drawn independently, five
# seeds would stand for fewer groups), and the holdout session's participants are z-scored
# with their own statistics — the paper standardises "for each participant" (Sec. V-C),
# and a new group has no training rows to take statistics from. Their own statistics use
# no label, and a robot could gather them while the group talks (the moderator chapter
# compares doing so online with the paper's offline z-score).
#
# The MLP is scikit-learn's network (ReLU layers, softmax, Adam, a small L2 penalty)
# trained in torch (`topicutils.models.nn.mlp`), because the paper stops it early on the validation
# fold, which scikit-learn cannot: its own early stopping holds out a share of the already
# oversampled training rows, so copies of one utterance would sit on both sides.

# %%
from topicutils.experiments.runner import CLASSIC_MODELS, GROUPS, grid, paper_runner
from topicutils.report import results
from topicutils.report.parameters import check_namespace
from topicutils.report.plots import plot_score_heatmap, plot_scores_vs_paper
from topicutils.report.tables import (
    KEYS,
    best_params,
    score_summary,
    side_by_side,
    value,
    variant_summary,
    with_reference,
)

# %% tags=["parameters"]
QUICK: bool = False  # quick grids and one seed, for CI
SEED: int = 0  # first seed of the paper's split
N_SEEDS: int = 0  # number of seeds; 0: 5 (1 when QUICK)
N_JOBS: int = 2  # parallel jobs of the grid searches
VARIANT: str = "paper"  # "paper": 25 sessions, complete rows; "public": all 26 sessions
UNSEEN: str = "own"  # z-score of participants without training rows: "own" or "global"
COMPARE_PUBLIC: bool = True  # also run all sessions on the other data variant

# %%
check_namespace(globals())
results.reset("03_models")
runner = paper_runner(VARIANT, quick=QUICK, seed=SEED, n_seeds=N_SEEDS, n_jobs=N_JOBS, unseen=UNSEEN)
models = CLASSIC_MODELS + ("heuristic",)

# %% [markdown]
# ## Running the grid
# One cell per group of sessions, model and seed. Cells are cached on disk, keyed by the
# data, the settings and the package's code: an interrupted run resumes where it stopped.

# %%
scores = runner.run(grid(GROUPS, models, runner.split_indices()))
summary = with_reference(score_summary(scores))

# %% [markdown]
# Which session each seed held out (``eligible``: the sessions with at least five rows of
# every class, from which the holdout is drawn):

# %%
holdouts = runner.holdout_table(GROUPS)
holdouts.pivot(index="seed", columns="group", values="holdout_session")

# %% [markdown]
# ## Table 1: ours beside the paper's
# Mean ± std of the macro F1 over seeds × fold models (the heuristic: × its three
# features). The paper's values are in the columns marked *paper (reference)*.

# %%
side_by_side(score_summary(scores), index=["set", "model"], columns="group")

# %%
plot_score_heatmap(summary);

# %% [markdown]
# The same numbers as dots: filled for ours (bars: ± one std), hollow diamonds for the
# paper's. Chance level for three balanced classes is a macro F1 of about 0.33.

# %%
plot_scores_vs_paper(summary);

# %% [markdown]
# ## How the holdout's participants are z-scored
# The same fitted models, with the holdout session's participants z-scored on their own
# utterances (`own`, the default) or with the training set's overall statistics
# (`global`, which treats a new group as one more average participant). Only the holdout
# column changes: every test participant has training rows.

# %%
both = runner.run(grid(GROUPS, models, runner.split_indices()), unseen="both", progress=False)
by_unseen = with_reference(score_summary(both[both["set"] == "holdout"], by=KEYS + ["unseen"]))
plot_scores_vs_paper(by_unseen, hue="unseen", title="holdout macro F1 by how its participants are z-scored");

# %% [markdown]
# ## What the grid searches chose
# The paper names the tuned hyper-parameters but not their ranges; ours are in
# `topicutils.models.registry`. The chosen settings, their CV score and the time of one cell:

# %%
best_params(scores[scores["model"] != "heuristic"]).head(12)

# %% [markdown]
# ## With or without the session the paper seems to have left out
# The public data has one more three-person session than the paper (see the data
# chapter). All sessions, run on the other variant of the data:

# %%
variant_scores = {VARIANT: scores[(scores["group"] == "all") & scores["model"].isin(CLASSIC_MODELS)]}
if COMPARE_PUBLIC:
    other = "public" if VARIANT == "paper" else "paper"
    other_runner = paper_runner(other, quick=QUICK, seed=SEED, n_seeds=N_SEEDS, n_jobs=N_JOBS, unseen=UNSEEN)
    variant_scores[other] = other_runner.run(grid(["all"], CLASSIC_MODELS, other_runner.split_indices()))
comparison = variant_summary(variant_scores)
plot_scores_vs_paper(comparison, facet="variant");

# %%
results.record("03_models", table1=summary, n_seeds=len(runner.split_indices()), quick=QUICK,
               per_seed=score_summary(scores, by=KEYS + ["seed", "holdout_session"]),
               holdouts=holdouts, by_unseen=by_unseen[["group", "model", "unseen", "mean", "std"]],
               variant_comparison=comparison[["variant", "model", "set", "mean", "std"]]);
rf = dict(group="all", model="RF")
results.glue("03_models", n_seeds=len(runner.split_indices()), n_holdouts=int(holdouts.loc[holdouts["group"] == "all", "holdout_session"].nunique()),
             rf_test=value(summary, **rf, set="test"), rf_test_paper=value(summary, "paper_mean", **rf, set="test"),
             rf_holdout=value(summary, **rf, set="holdout"), rf_holdout_paper=value(summary, "paper_mean", **rf, set="holdout"),
             rf_holdout_own=value(by_unseen, **rf, unseen="own"), rf_holdout_global=value(by_unseen, **rf, unseen="global"),
             best_holdout=summary[(summary["group"] == "all") & (summary["set"] == "holdout")].sort_values("mean")["model"].iloc[-1]);

# %% [markdown]
# ## Recap
# - Over {glue:text}`n_seeds` seed(s), holding out {glue:text}`n_holdouts` distinct
#   session(s) of all sessions, the random forest scores a macro F1 of
#   {glue:text}`rf_test:.2f` on the test set (paper: {glue:text}`rf_test_paper:.2f`) and
#   {glue:text}`rf_holdout:.2f` on the holdout session (paper: {glue:text}`rf_holdout_paper:.2f`);
#   the best model on the holdout of all sessions is the {glue:text}`best_holdout`.
# - Z-scoring the holdout's participants on their own utterances gives the forest
#   {glue:text}`rf_holdout_own:.2f` on the holdout, against {glue:text}`rf_holdout_global:.2f`
#   with the training set's overall statistics.
# - The gap between test and holdout measures how well a model carries over to a group it
#   has never seen, the harder and more honest question for a robot (the generalisation
#   chapter asks it over every session). Whether the extra public session is included is
#   a parameter (`VARIANT`).
