# %% [markdown]
# # Which features: acoustic, Kinect, the top twenty, or all (Tables 6 and 7)
#
# **What this run found.** On step 1's holdout, the random forest scores {glue:text}`rf_step1_holdout_acoustic:.2f`
# with the acoustic features, {glue:text}`rf_step1_holdout_kinect:.2f` with the body
# features, {glue:text}`rf_step1_holdout_top20:.2f` with the {glue:text}`top_k` selected
# ones and {glue:text}`rf_step1_holdout_all:.2f` with all of them. The best pair of model
# and set uses the {glue:text}`best_step1_holdout` features
# ({glue:text}`best_step1_holdout_f1:.2f`).
#
# Which kind of signal tells the robot when to move on? The paper answers with the
# two-step binary classification on all sessions and four feature sets (Hadjiantonis et
# al., 2024, Sec. VI-D, Tables 6 and 7): the acoustic features only, the Kinect features
# only (body, hands, head), the first twenty of the forward greedy selection, and all of
# them. Here every model is run on each set, with the same splits and protocol as before.
#
# The top-twenty set is chosen per split and per step, by the forward selection on that
# split's training rows only. For the sequence models, a selected aggregated feature
# stands for the 4 Hz signal it summarises (`acoustic_energy_max_after` → the signal
# `acoustic_energy_max`, all 17 steps); the utterance's duration has no such signal and is
# left out; several selected features may share one signal.

# %%
from topicutils.experiments.runner import CLASSIC_MODELS, SEQUENCE_MODELS, grid, paper_runner
from topicutils.report import results
from topicutils.report.parameters import check_namespace
from topicutils.report.plots import plot_feature_sets
from topicutils.report.tables import KEYS, as_paper_feature_sets, score_summary, side_by_side, value, with_reference
from topicutils.tuning.selection import selected_set_size

# %% tags=["parameters"]
QUICK: bool = False  # quick grids, one seed and a top-5 instead of a top-20 set, for CI
SEED: int = 0  # first seed of the paper's split
N_SEEDS: int = 0  # number of seeds; 0: 5 (1 when QUICK)
N_JOBS: int = 2  # parallel jobs of the grid searches and the selection
VARIANT: str = "paper"  # "paper": 25 sessions, complete rows; "public": all 26 sessions
UNSEEN: str = "own"  # z-score of participants without training rows: "own" or "global"
TOP_K: int = 20  # size of the selected feature set (the paper's: 20)

# %%
check_namespace(globals())
top_k = selected_set_size(TOP_K, QUICK)
feature_sets = ("acoustic", "kinect", f"top{top_k}", "all")
results.reset("07_feature_sets")
runner = paper_runner(VARIANT, quick=QUICK, seed=SEED, n_seeds=N_SEEDS, n_jobs=N_JOBS, unseen=UNSEEN)

# %% [markdown]
# ## Running every model on every set

# %%
scores = runner.run(grid(["all"], CLASSIC_MODELS + SEQUENCE_MODELS, runner.split_indices(), tasks=("step1", "step2"),
                         features=feature_sets))
scores = scores[scores["task"].isin(["step1", "step2"])]
summary = with_reference(score_summary(as_paper_feature_sets(scores, top_k)))

# %% [markdown]
# ## Table 6: *not appropriate* vs *appropriate/needed*
# (In the quick variant the selected set has five features, not twenty; its reference
# column is still the paper's top-20.)

# %%
side_by_side(score_summary(scores[scores["task"] == "step1"]), index=["features", "model"], columns="set")

# %% [markdown]
# ## Table 7: *appropriate* vs *needed*

# %%
side_by_side(score_summary(scores[scores["task"] == "step2"]), index=["features", "model"], columns="set")

# %% [markdown]
# Both tables as bars (± one std over seeds and fold models), the paper's scores as black
# ticks:

# %%
plot_feature_sets(summary);

# %%
results.record("07_feature_sets", summary=summary, top_k=top_k,
               per_seed=score_summary(scores, by=KEYS + ["seed", "holdout_session"]));
holdout1 = summary[(summary["task"] == "step1") & (summary["set"] == "holdout")].sort_values("mean")
results.glue("07_feature_sets", top_k=top_k, best_step1_holdout=" with ".join(holdout1[["model", "features"]].iloc[-1]),
             best_step1_holdout_f1=holdout1["mean"].iloc[-1],
             **{f"rf_step1_holdout_{f}": value(summary, model="RF", task="step1", set="holdout", features=f)
                for f in ("acoustic", "kinect", "top20", "all")});

# %% [markdown]
# ## Recap
# - Step 1 on the holdout: the random forest scores {glue:text}`rf_step1_holdout_acoustic:.2f`
#   with the acoustic features, {glue:text}`rf_step1_holdout_kinect:.2f` with the body
#   features, {glue:text}`rf_step1_holdout_top20:.2f` with the {glue:text}`top_k` selected
#   ones and {glue:text}`rf_step1_holdout_all:.2f` with all; the best pair is the
#   {glue:text}`best_step1_holdout` features ({glue:text}`best_step1_holdout_f1:.2f`).
# - Four feature sets × six models × both steps, on the same splits; the selected set is
#   chosen on each split's training rows only.
# - Tables 6 and 7 and the figure set each score beside the paper's.
