# %% [markdown]
# # Two-step binary classification (Tables 2, 3 and 5)
#
# Three classes at once may be harder than two decisions in a row. The paper therefore
# also splits the task (Hadjiantonis et al., 2024, Sec. V-A, Q2): **step 1** tells *not
# appropriate* from *appropriate/needed* — the robot's own question — and **step 2**,
# trained and tested on those two classes only, tells *appropriate* from *needed*, i.e.
# how urgent a change is. Here both steps are fitted on the same split, so they can also
# be chained into one three-class decision and compared with the three-class models of
# the previous chapters.

# %%
import pandas as pd

from topicutils import results
from topicutils.experiments import CLASSIC_MODELS, TWO_STEP, grid, paper_runner
from topicutils.plots import plot_confusions, plot_score_heatmap, plot_scores_vs_paper
from topicutils.tables import class_summary, confusion, score_summary, side_by_side, with_reference
from topicutils.tasks import task

# %% tags=["parameters"]
QUICK: bool = False  # quick grids and one seed, for CI
SEED: int = 0  # first seed of the paper's split
N_SEEDS: int = 0  # number of seeds; 0: 5 (1 when QUICK)
N_JOBS: int = 2  # parallel jobs of the grid searches
VARIANT: str = "paper"  # "paper": 25 sessions, complete rows; "public": all 26 sessions
UNSEEN: str = "global"  # z-score of participants without training rows: "global" or "own"

# %%
results.reset("05_two_step")
runner = paper_runner(VARIANT, quick=QUICK, seed=SEED, n_seeds=N_SEEDS or None, n_jobs=N_JOBS, unseen=UNSEEN)
splits = runner.split_indices()

# %% [markdown]
# ## Running both steps
# All sessions, each classic model, both steps on every seed's split; the robot's rule on
# step 1 as the baseline. The three-class runs of the models chapter are read back from
# the cache.

# %%
steps = runner.run(grid(["all"], CLASSIC_MODELS, splits, tasks=("step1", "step2"))
                   + grid(["all"], ["SPB"], splits, tasks=("step1",)))
three_class = runner.run(grid(["all"], CLASSIC_MODELS, splits))
binary = steps[steps["task"].isin(["step1", "step2"])]

# %% [markdown]
# ## Table 2: each step on its own
# The paper's Table 2 gives the test set; the holdout scores of the same models are in
# its Tables 6 and 7 (all features), and both appear in the reference columns.

# %%
side_by_side(score_summary(binary), index="model", columns=["task", "set"])

# %%
plot_score_heatmap(with_reference(score_summary(binary)), columns="task",
                   title="two-step binary classification, all sessions: ours (paper, reference)");

# %% [markdown]
# ## Table 3: per class, random forest
# Per-class F1 of the random forest in each step, on the test set (the paper's) and the
# holdout session.

# %%
rf_steps = class_summary(binary[binary["model"] == "RF"])
side_by_side(rf_steps, index=["task", "class"], columns=["set"])

# %% [markdown]
# ## Table 5: per class, random forest, three classes at once
# Against Table 3, this shows what the urgent classes lose when all three are learnt
# together.

# %%
rf_three = class_summary(three_class[three_class["model"] == "RF"])
side_by_side(rf_three, index="class", columns=["set"])

# %% [markdown]
# ## The two steps chained, against one three-class model
# Step 1 decides whether a change is not appropriate; where it says a change is possible,
# step 2 decides between *appropriate* and *needed*. Scored on the three-class test and
# holdout sets of the same splits (the paper compares the two approaches per class only).

# %%
chained = score_summary(pd.concat([steps[steps["task"] == TWO_STEP], three_class]))
plot_scores_vs_paper(with_reference(chained), facet="task");

# %%
classes = task("three_class").classes
rf = {"RF, three classes (test)": three_class, "RF, two steps chained (test)": steps[steps["task"] == TWO_STEP]}
plot_confusions({name: confusion(t[(t["model"] == "RF") & (t["set"] == "test")], classes) for name, t in rf.items()});

# %%
results.record("05_two_step", table2=with_reference(score_summary(binary)), table3=with_reference(rf_steps),
               table5=with_reference(rf_three), chained=chained);

# %% [markdown]
# ## Recap
# - Step 1 is the robot's own question; Table 2 sets the models beside its rule on the
#   same test and holdout sets.
# - Step 2 asks how urgent a change is, from the rows where one is possible.
# - Chaining the two steps gives a three-class decision that can be set directly beside
#   the three-class models, per class and in its confusion matrix.
