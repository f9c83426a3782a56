# %% [markdown]
# # Feature importance: the forward selection and SHAP
#
# **What this run found.** In {glue:text}`first_share:.0%` of the seeds, the forward selection put
# {glue:text}`first_feature` among its first three features. The forest's SHAP values rank
# {glue:text}`forest_top` first. {glue:text}`share_before:.0%` of the GRU's attribution lies
# in the seconds before the utterance's end; its top signal is {glue:text}`gru_top`.
#
# Which features carry the decision, and when? Two views. The forward greedy selection
# with an RBF SVM (Hadjiantonis et al., 2024, Sec. IV-D) ranks features by how much each
# adds to a cross-validated macro F1; the paper found, for all sessions, maximum speech
# energy, the speaker's head direction and the std of speech energy first, and stopped at
# twenty features as the score stopped rising. SHAP values attribute a fitted model's
# predictions on evaluation rows to its inputs: `TreeExplainer` for the random forest, and
# `GradientExplainer` for the GRU (`DeepExplainer` does not support recurrent modules),
# which also spreads the attribution over the 17 time steps.

# %%
from topicutils.experiments.runner import Cell, paper_runner
from topicutils.report import results
from topicutils.report.parameters import check_namespace
from topicutils.report.plots import plot_importance_bars, plot_selection_curves, plot_time_profile
from topicutils.studies.importance import (
                                   additivity_error,
                                   before_after_share,
                                   mean_abs,
                                   ranking_agreement,
                                   recurrent_shap,
                                   selection_curves,
                                   selection_stability,
                                   time_profile,
                                   tree_shap,
)
from topicutils.tuning.selection import selected_set_size

# %% tags=["parameters"]
QUICK: bool = False  # one seed, quick grids and a top-5 selection, for CI
SEED: int = 0  # first seed of the paper's split
N_SEEDS: int = 0  # number of seeds; 0: 5 (1 when QUICK)
N_JOBS: int = 2  # parallel jobs of the selection and the grid searches
VARIANT: str = "paper"  # "paper": 25 sessions, complete rows; "public": all 26 sessions
TOP_K: int = 20  # length of the selection (the paper's: 20)
TASK: str = "step1"  # task whose models are explained
N_EXPLAINED: int = 200  # evaluation rows explained by SHAP (test and holdout sets)

# %%
check_namespace(globals())
top_k = selected_set_size(TOP_K, QUICK)
results.reset("08_feature_importance")
runner = paper_runner(VARIANT, quick=QUICK, seed=SEED, n_seeds=N_SEEDS, n_jobs=N_JOBS)

# %% [markdown]
# ## The selection curve
# The score after each step of the forward selection, per seed (each seed its own split's
# training rows), for both binary steps:

# %%
curves = selection_curves(runner, "all", ("step1", "step2"), top_k)
plot_selection_curves(curves);

# %% [markdown]
# How stable is the ranking? The share of seeds in which a feature is among the first
# three selected, and its mean step:

# %%
stability = selection_stability(curves, k=3)
stability

# %% [markdown]
# ## SHAP for the random forest
# The forest of the first split, with the grid search's best setting (its first fold
# model), explained on that split's test and holdout rows. Values are for the inputs as
# the forest sees them (after the preprocessing).

# %%
cell = Cell("all", 0, "RF", (TASK,))
forest = runner.fitted(cell, TASK).members[0]
view, X, y = runner.task_data("all", 0, TASK, runner.columns("all"))
explained = X.iloc[list(view.evaluate["test"]) + list(view.evaluate["holdout"])].iloc[:N_EXPLAINED]
values, prepared, expected = tree_shap(forest, explained)
forest_importance = mean_abs(values, prepared.columns, forest[-1].classes_)
plot_importance_bars(forest_importance, title=f"random forest, {TASK}: mean |SHAP| per feature");

# %% [markdown]
# Where the selection's first features stand in the forest's SHAP ranking:

# %%
agreement = ranking_agreement(forest_importance, runner.selection_table("all", 0, TASK, "all", n=top_k)["feature"].tolist())
agreement

# %% [markdown]
# ## SHAP for the GRU, over time
# The GRU of the first split, explained on the same rows with expected gradients against
# a background of its training rows. Summed over signals, the attribution per time step
# shows whether the decisive information lies before or after the end of the utterance.

# %%
gru = runner.fitted(Cell("all", 0, "GRU", (TASK,)), TASK).members[0]
gview, gX, _ = runner.task_data("all", 0, TASK, runner.columns("all", "sequence"))
background = gX.iloc[gview.train].sample(min(100, len(gview.train)), random_state=SEED)
g_explained = gX.loc[explained.index]
g_values, signals = recurrent_shap(gru, background, g_explained, random_state=SEED)
profile = time_profile(g_values, gru[-1].classes_)
plot_time_profile(profile, title=f"GRU, {TASK}: where in time the attribution lies");

# %%
share_before = before_after_share(profile)
share_before.rename("share of |SHAP| before the end").to_frame()

# %% [markdown]
# And per signal, summed over the time steps:

# %%
gru_importance = mean_abs(g_values.sum(axis=1), signals, gru[-1].classes_)
plot_importance_bars(gru_importance, title=f"GRU, {TASK}: mean |SHAP| per signal (summed over steps)");

# %%
results.record("08_feature_importance", curves=curves, stability=stability, top_k=top_k,
               forest_top=forest_importance.head(20), agreement=agreement, gru_profile=profile,
               share_before=share_before.to_dict(), gru_top=gru_importance.head(20),
               shap_additivity=additivity_error(forest, values, prepared, expected));
first = stability[stability["task"] == TASK].iloc[0]
results.glue("08_feature_importance", first_feature=first["feature"], first_share=float(first["share"]),
             forest_top=forest_importance.index[0], gru_top=gru_importance.index[0],
             share_before=float(share_before.mean()), first_shap_rank=int(agreement["SHAP rank"].iloc[0]));

# %% [markdown]
# ## Recap
# - In {glue:text}`first_share:.0%` of the seeds, the forward selection of this task put
#   {glue:text}`first_feature` among its first three features.
# - The forest's SHAP ranking puts {glue:text}`forest_top` first; the selection's first
#   feature is number {glue:text}`first_shap_rank` there.
# - The GRU's attribution: {glue:text}`share_before:.0%` of it (mean over classes) lies
#   in the seconds before the end of the utterance, the rest after it; its most important
#   signal is {glue:text}`gru_top`.
