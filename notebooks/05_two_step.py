# %% [markdown]
# # Two-step binary classification (Tables 2, 3 and 5)
#
# **What this run found.** On step 1 (change or not), the random forest scores {glue:text}`rf_step1_test:.2f` on
# the test set and {glue:text}`rf_step1_holdout:.2f` on the holdout (the paper, for
# reference: {glue:text}`rf_step1_test_paper:.2f` and {glue:text}`rf_step1_holdout_paper:.2f`).
# The robot's rule scores {glue:text}`spb_step1_test:.2f` on the same test sets. The two
# steps chained score {glue:text}`rf_chained_test:.2f` on three classes, against
# {glue:text}`rf_three_test:.2f` for one three-class forest.
#
# Three classes at once may be harder than two decisions in a row. The paper therefore
# also splits the task (Hadjiantonis et al., 2024, Sec. V-A, Q2): **step 1** tells *not
# appropriate* from *appropriate/needed* — the robot's own question — and **step 2**,
# trained and tested on those two classes only, tells *appropriate* from *needed*, i.e.
# how urgent a change is. Here both steps are fitted on the same split, so they can also
# be chained into one three-class decision and compared with the three-class models of
# the previous chapters.
#
# Step 2 sees only the rows where a change is possible, and here our reading of the paper
# matters: its z-score is "for each participant", from "the training set" (Sec. V-C). We
# take a participant's statistics from all of their training utterances (no label is
# read), not only from their few step-2 rows, whose mix of *needed* varies widely between
# sessions; a robot, too, would normalise a speaker by all of their speech. The other
# reading is a parameter, and both are set side by side below.

# %%
import pandas as pd

from topicutils.experiments.runner import CLASSIC_MODELS, TWO_STEP, grid, paper_runner
from topicutils.protocol.tasks import task
from topicutils.report import results
from topicutils.report.parameters import check_namespace
from topicutils.report.plots import plot_confusions, plot_score_heatmap, plot_scores_vs_paper
from topicutils.report.tables import KEYS, class_summary, confusion, score_summary, side_by_side, value, with_reference

# %% tags=["parameters"]
QUICK: bool = False  # quick grids and one seed, for CI
SEED: int = 0  # first seed of the paper's split
N_SEEDS: int = 0  # number of seeds; 0: 5 (1 when QUICK)
N_JOBS: int = 2  # parallel jobs of the grid searches
VARIANT: str = "paper"  # "paper": 25 sessions, complete rows; "public": all 26 sessions
UNSEEN: str = "own"  # z-score of participants without training rows: "own" or "global"
PARTICIPANT_STATS: str = "split"  # participants' statistics from all the split's training rows, or the "task"'s

# %%
check_namespace(globals())
results.reset("05_two_step")
runner = paper_runner(VARIANT, quick=QUICK, seed=SEED, n_seeds=N_SEEDS, n_jobs=N_JOBS, unseen=UNSEEN,
                      participant_stats=PARTICIPANT_STATS)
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
side_by_side(score_summary(binary), index=["set", "model"], columns="task")

# %%
plot_score_heatmap(with_reference(score_summary(binary)), columns="task",
                   title="two-step binary classification, all sessions: ours (paper, reference)");

# %% [markdown]
# ## Step 2: whose statistics centre a participant
# Step 2 again, with each participant's z-score statistics from the task's training rows
# only (the other reading of the paper), beside this chapter's setting.

# %%
other_stats = "task" if PARTICIPANT_STATS == "split" else "split"
other_runner = paper_runner(VARIANT, quick=QUICK, seed=SEED, n_seeds=N_SEEDS, n_jobs=N_JOBS, unseen=UNSEEN,
                            participant_stats=other_stats)
step2 = pd.concat([binary[binary["task"] == "step2"].assign(participant_stats=PARTICIPANT_STATS),
                   other_runner.run(grid(["all"], CLASSIC_MODELS, splits, tasks=("step2",)))
                   .assign(participant_stats=other_stats)], ignore_index=True)
by_stats = with_reference(score_summary(step2, by=KEYS + ["participant_stats"]))
plot_scores_vs_paper(by_stats, facet="set", hue="participant_stats",
                     title="step 2: participants' statistics from all their training rows (split) or step 2's (task)");

# %% [markdown]
# And both steps on the holdout session, its participants z-scored on their own
# utterances or with the training set's statistics (as in the models chapter):

# %%
both = runner.run(grid(["all"], CLASSIC_MODELS, splits, tasks=("step1", "step2")), unseen="both", progress=False)
by_unseen = with_reference(score_summary(both[(both["set"] == "holdout") & both["task"].isin(["step1", "step2"])],
                                         by=KEYS + ["unseen"]))
plot_scores_vs_paper(by_unseen, facet="task", hue="unseen", title="holdout macro F1 by how its participants are z-scored");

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
table2 = with_reference(score_summary(binary))
results.record("05_two_step", table2=table2, table3=with_reference(rf_steps), table5=with_reference(rf_three),
               chained=chained, per_seed=score_summary(binary, by=KEYS + ["seed", "holdout_session"]),
               step2_by_stats=by_stats[["model", "set", "participant_stats", "mean", "std"]],
               by_unseen=by_unseen[["task", "model", "unseen", "mean", "std"]]);
rf = dict(model="RF", group="all")
results.glue("05_two_step",
             rf_step1_test=value(table2, **rf, task="step1", set="test"),
             rf_step1_test_paper=value(table2, "paper_mean", **rf, task="step1", set="test"),
             rf_step1_holdout=value(table2, **rf, task="step1", set="holdout"),
             rf_step1_holdout_paper=value(table2, "paper_mean", **rf, task="step1", set="holdout"),
             spb_step1_test=value(table2, model="SPB", group="all", task="step1", set="test"),
             rf_step2_test=value(by_stats, **rf, set="test", participant_stats=PARTICIPANT_STATS),
             rf_step2_test_other=value(by_stats, **rf, set="test", participant_stats=other_stats),
             rf_step2_test_paper=value(table2, "paper_mean", **rf, task="step2", set="test"),
             stats=PARTICIPANT_STATS, other_stats=other_stats,
             rf_chained_test=value(chained, **rf, task=TWO_STEP, set="test"),
             rf_three_test=value(chained, **rf, task="three_class", set="test"));

# %% [markdown]
# ## Recap
# - Step 1, the robot's own question: the random forest scores {glue:text}`rf_step1_test:.2f`
#   on the test set (paper: {glue:text}`rf_step1_test_paper:.2f`) and
#   {glue:text}`rf_step1_holdout:.2f` on the holdout (paper: {glue:text}`rf_step1_holdout_paper:.2f`);
#   the robot's speech-and-pause rule scores {glue:text}`spb_step1_test:.2f` on the same test sets.
# - Step 2, how urgent a change is: the forest scores {glue:text}`rf_step2_test:.2f` on the
#   test set with participants' statistics from the {glue:text}`stats` rows, and
#   {glue:text}`rf_step2_test_other:.2f` from the {glue:text}`other_stats` rows (paper:
#   {glue:text}`rf_step2_test_paper:.2f`).
# - The two steps chained give the forest {glue:text}`rf_chained_test:.2f` on the three-class
#   test set, against {glue:text}`rf_three_test:.2f` for one three-class forest; per class and
#   in the confusion matrices above.
