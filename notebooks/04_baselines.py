# %% [markdown]
# # Baselines: the robot's rule and feature-based heuristics (Table 4)
#
# **What this run found.** The robot's own rule scores a step-1 macro F1 of {glue:text}`spb_test:.2f` on the test
# sets and {glue:text}`spb_holdout:.2f` on the holdout sessions. The one-feature heuristic
# scores {glue:text}`heuristic_test:.2f` on three classes (the paper, for reference:
# {glue:text}`heuristic_test_paper:.2f`). It reads {glue:text}`first_feature`, ranked first
# in {glue:text}`first_feature_seeds` of {glue:text}`n_seeds` seed(s).
#
# Two baselines frame the models (Hadjiantonis et al., 2024, Sec. IV-D). The first is the
# rule the robot actually used when the data was collected: change the topic after 60 s
# of speech on it, at a pause of at least 2 s (*speech-and-pause-based*, SPB). It only
# decides whether to change, so it is scored on step 1 of the two-step task. The second
# is a family of one-feature heuristics: for each of the three features ranked first by a
# forward greedy selection with an RBF SVM, two thresholds split the feature's range into
# three intervals, each mapped to a class, all chosen to maximise macro F1 on the
# training rows.

# %%
from topicutils.experiments.runner import GROUPS, Cell, grid, paper_runner
from topicutils.report import results
from topicutils.report.describe import rule_coverage
from topicutils.report.parameters import check_namespace
from topicutils.report.plots import plot_heuristics, plot_score_heatmap, plot_speech_pause
from topicutils.report.tables import class_summary, score_summary, side_by_side, value, with_reference

# %% tags=["parameters"]
QUICK: bool = False  # one seed, for CI
SEED: int = 0  # first seed of the paper's split
N_SEEDS: int = 0  # number of seeds; 0: 5 (1 when QUICK)
N_JOBS: int = 2  # parallel jobs of the forward selection
VARIANT: str = "paper"  # "paper": 25 sessions, complete rows; "public": all 26 sessions
UNSEEN: str = "own"  # z-score of participants without training rows: "own" or "global"

# %%
check_namespace(globals())
results.reset("04_baselines")
runner = paper_runner(VARIANT, quick=QUICK, seed=SEED, n_seeds=N_SEEDS, n_jobs=N_JOBS, unseen=UNSEEN)
splits = runner.split_indices()

# %% [markdown]
# ## The robot's rule
# The rule looks at two quantities the models never see: the speech time on the current
# topic and the pause after the utterance. The figure shows where each class lies against
# its two thresholds, and the table how many utterances of each class the rule would
# have answered with a change of topic.

# %%
plot_speech_pause(runner.rows("all"));

# %%
coverage = rule_coverage(runner.rows("all"))
coverage

# %% [markdown]
# Scored like every model, on the test and holdout sets of each seed's split (the rule
# has nothing to fit). Paper Table 4 gives its per-class F1 on the test set:

# %%
spb = runner.run(grid(["all"], ["SPB"], splits, tasks=("step1",)))
spb_classes = class_summary(spb)
side_by_side(spb_classes, index="class", columns=["set"])

# %% [markdown]
# ## Feature-based heuristics
# The forward selection is run on each split's training rows only, per group of
# sessions; its top three features (for all sessions, the paper found maximum speech
# energy, the speaker's head direction and the std of speech energy):

# %%
rankings = runner.rankings(GROUPS, "three_class")
rankings.set_index(["group", "seed", "step"])[["feature"]]

# %% [markdown]
# The heuristics of the first seed, on all sessions: each feature's distribution per class
# in the training rows, the two thresholds and the class of each interval.

# %%
members = runner.fitted(Cell("all", 0, "heuristic"), "three_class").members
view, X, y = runner.task_data("all", 0, "three_class", runner.columns("all"))
plot_heuristics(members, X.iloc[view.train], y.iloc[view.train]);

# %% [markdown]
# Their three-class scores, the baseline row of Table 1 (mean ± std over the three
# heuristics and the seeds):

# %%
heuristic = runner.run(grid(GROUPS, ["heuristic"], splits))
heuristic_summary = with_reference(score_summary(heuristic))
side_by_side(score_summary(heuristic), index=["set", "model"], columns="group")

# %%
plot_score_heatmap(heuristic_summary, title="feature-based heuristic, three classes: ours (paper, reference)");

# %%
results.record("04_baselines", rule_coverage=coverage, spb_per_class=with_reference(spb_classes), spb=with_reference(score_summary(spb)),
               heuristic=heuristic_summary, rankings=rankings);
spb_summary = score_summary(spb)
firsts = rankings[(rankings["group"] == "all") & (rankings["step"] == 1)]["feature"]
results.glue("04_baselines", spb_test=value(spb_summary, set="test"), spb_holdout=value(spb_summary, set="holdout"),
             spb_change_f1=value(spb_classes, set="test", **{"class": "appropriate/needed"}),
             heuristic_test=value(heuristic_summary, group="all", set="test"),
             heuristic_holdout=value(heuristic_summary, group="all", set="holdout"),
             heuristic_test_paper=value(heuristic_summary, "paper_mean", group="all", set="test"),
             first_feature=firsts.mode().iloc[0], first_feature_seeds=int((firsts == firsts.mode().iloc[0]).sum()),
             n_seeds=len(splits));

# %% [markdown]
# ## Recap
# - The robot's rule, on step 1: macro F1 {glue:text}`spb_test:.2f` on the test sets and
#   {glue:text}`spb_holdout:.2f` on the holdout sessions (F1 of *appropriate/needed*,
#   the changes it makes: {glue:text}`spb_change_f1:.2f`). It reads speech time and pause
#   only, which the models never see.
# - The one-feature heuristics, three classes, all sessions: {glue:text}`heuristic_test:.2f`
#   on the test set (paper: {glue:text}`heuristic_test_paper:.2f`) and
#   {glue:text}`heuristic_holdout:.2f` on the holdout. The forward selection ranked
#   {glue:text}`first_feature` first in {glue:text}`first_feature_seeds` of
#   {glue:text}`n_seeds` seed(s); the thresholds are fitted on training rows only.
