# %% [markdown]
# # Does it work for a new group?
#
# **What this run found.** Over {glue:text}`sessions` held-out sessions, the best step-1 model is
# {glue:text}`best_step1`, at a macro F1 of {glue:text}`best_step1_f1:.2f` (95 % interval
# {glue:text}`best_step1_low:.2f`–{glue:text}`best_step1_high:.2f`). The robot's rule
# scores {glue:text}`spb_step1:.2f`, and {glue:text}`best_step1` beats it in
# {glue:text}`best_wins` sessions and loses in {glue:text}`best_losses`. On three classes,
# the best is {glue:text}`best_three` at {glue:text}`best_three_f1:.2f`. The paper's
# protocol scores the random forest's step 1 at {glue:text}`paper_holdout_rf:.2f`, against
# {glue:text}`sessionwise_rf:.2f` on unseen sessions.
#
# A robot deployed in a lab meets groups it has never heard. The paper's protocol does
# not ask that question directly: its test rows come from the sessions it trains on, and
# its holdout is one session undersampled to its smallest class (Hadjiantonis et al.,
# 2024, Sec. V-B), so a mean over five seeds stands for five groups at an artificial
# one-third share of each class. Here **every session is held out once**
# (leave-one-session-out), with everything fitted on the other sessions only:
#
# - the tuning CV is grouped by session too, so no session is in both an inner training
#   and an inner validation fold, and the feature selection that picks the balancing
#   feature uses the same grouped folds;
# - the held-out session is scored on **all** its utterances, its natural mix of
#   classes (about three quarters *not appropriate*);
# - a model's decision is its five fold models together (their mean probability), as a
#   robot would deploy them;
# - the unit is the session: means over sessions weigh every group alike, the 95 %
#   intervals come from a bootstrap over sessions, and each model meets the robot's
#   speech-and-pause rule session by session.
#
# Beside the paper's models this chapter tries what a machine-learning engineer would try
# first: gradient-boosted trees (HGB), a regularised logistic regression (LR), the random
# forest with class weights instead of the paper's resampling (RF-cw), and blends of the
# GRU on the 4 Hz sequences with a model of the aggregated features (the mean of their
# probabilities, e.g. RF+GRU). The recurrent networks (GRU, LSTM) search a lighter grid
# here than in the paper's chapters (hidden sizes 16 and 32 at batch size 32), since each
# is fitted 26 times per task. Past leave-one-session-out, the chapter deals the sessions
# into folds at random (a repeated grouped K-fold), asks whether the probabilities mean
# what they say (calibration), and sets the paper's CV score, computed the paper's way,
# beside both.

# %%
import pandas as pd

from topicutils.report import results
from topicutils.report.describe import session_summary
from topicutils.report.parameters import check_namespace
from topicutils.report.plots import (
                                       plot_precision_recall,
                                       plot_protocol_scores,
                                       plot_reliability,
                                       plot_session_heatmap,
                                       plot_session_intervals,
)
from topicutils.report.tables import value
from topicutils.studies.calibration import calibrate, calibration_scores, reliability_table
from topicutils.studies.generalization import (
                                       RHO,
                                       STUDY_TASKS,
                                       by_group_size,
                                       held_out,
                                       kfold_runners,
                                       protocol_comparison,
                                       repeated_summary,
                                       run_repeated,
                                       run_study,
                                       session_runner,
)
from topicutils.studies.operating import cost_sweep, operating_points, pooled_points, precision_recall_table
from topicutils.studies.sessionwise import paired_comparison, pooled_scores, session_scores, summarise

# %% tags=["parameters"]
QUICK: bool = False  # quick grids, two held-out sessions (one per group size) and fewer models, for CI
SEED: int = 0  # first seed of the paper's protocol, for the side-by-side comparison
N_JOBS: int = 2  # parallel jobs of the grid searches and the selection
VARIANT: str = "public"  # "public": all 26 sessions; "paper": the paper's 25
MODELS: str = "DT RF SVM MLP LSTM GRU HGB LR RF-cw"  # the models of the study (QUICK: RF RF-cw LR; its K-fold: RF LR)
COST_UNTIMELY: float = 2.0  # cost of an untimely change, in missed changes (the operating point)
BLENDS: str = "RF+GRU HGB+GRU"  # blends of models (mean probabilities; QUICK: RF+LR)
RNN_HIDDEN: str = "16 32"  # the GRU's and LSTM's hidden sizes searched here (a lighter grid: 26 splits, 3 tasks)
RNN_BATCH: int = 32  # and their one batch size
KFOLD_SPLITS: int = 5  # folds of the repeated grouped K-fold
KFOLD_REPEATS: int = 2  # and its repeats (QUICK: one repeat, its first two folds, RF and LR on step 1)
CALIBRATION: str = "sigmoid"  # the calibration map: "sigmoid" (Platt's) or "isotonic"
AIM_STEP1: float = 0.79  # the macro F1 this study aims at on unseen sessions, step 1
AIM_THREE: float = 0.50  # and on three classes

# %%
check_namespace(globals())
results.reset("09_generalization")
models = ("RF", "RF-cw", "LR") if QUICK else tuple(MODELS.split())
blends = [tuple(b.split("+")) for b in ("RF+LR" if QUICK else BLENDS).split()]
light = {"hidden_size": [int(h) for h in RNN_HIDDEN.split()], "batch_size": [RNN_BATCH]}
runner = session_runner(VARIANT, quick=QUICK, n_jobs=N_JOBS, grids={"GRU": light, "LSTM": light})
splits = held_out(runner, per_size=1 if QUICK else None)
sessions = session_summary(runner.utterances)
f"{len(splits)} held-out sessions, models {', '.join(models)}"

# %% [markdown]
# ## Every session held out once
# Each model on the three-class task and on both steps (chained into a three-class
# decision as well), and the speech-and-pause rule on step 1.

# %%
study = run_study(runner, models, splits, tasks=STUDY_TASKS, blends=blends)
summary = summarise(study.scores)
learned = summary[~summary["model"].isin(["SPB", "majority", "stratified"])]
best = {t: learned[learned["task"] == t].sort_values("mean").iloc[-1] for t in ("step1", "three_class")}
summary.pivot(index="model", columns="task", values="mean").round(3)

# %% [markdown]
# Each model's mean over sessions with its bootstrap interval; the dashed red lines are
# the chance baselines of the held-out sessions (always *not appropriate*, and random
# draws from each session's own class mix):

# %%
chance = summary[summary["model"].isin(["majority", "stratified"])].rename(columns={"model": "baseline"})
plot_session_intervals(summary[~summary["model"].isin(["majority", "stratified"])], chance);

# %% [markdown]
# ## Over all rows, and what else than F1
# The same decisions pooled over every held-out row (larger sessions weigh more), with
# balanced accuracy and, for step 1, how well the score ranks changes above the rest
# (ROC-AUC) and the precision it buys per recall (PR-AUC; a random score's PR-AUC is the
# share of *appropriate/needed*, about a quarter).

# %%
pooled = pooled_scores(study.predictions)
columns = ["f1_macro", "balanced_accuracy", "roc_auc", "pr_auc"]
pooled[pooled["task"] == "step1"].set_index("model")[columns].sort_values("f1_macro", ascending=False).round(3)

# %% [markdown]
# ## Against the robot's rule, session by session
# In how many held-out sessions does each model beat the speech-and-pause rule on step 1,
# and is the difference more than chance (Wilcoxon signed-rank over sessions)?

# %%
paired = paired_comparison(study.scores[study.scores["task"] == "step1"], "SPB")
paired.sort_values("mean_difference", ascending=False).round(3)

# %% [markdown]
# ## Which groups are hard?
# Step 1's macro F1 per held-out session and model; each row names the session's group
# size and its share of *not appropriate*:

# %%
plot_session_heatmap(study.scores[~study.scores["model"].isin(["majority", "stratified"])], sessions, "step1");

# %% [markdown]
# By group size, and how the F1 follows the session's class mix (a session with few
# changes leaves few rows to find them in):

# %%
sizes = by_group_size(study.scores, sessions)
sizes[sizes["task"].isin(["step1", "three_class"])].round(3)

# %% [markdown]
# ## A repeated grouped K-fold
# Leave-one-session-out scores one group at a time, and a session of few changes gives a
# noisy F1. Here the sessions are dealt at random into {glue:text}`kfold_splits` folds
# (scikit-learn's `GroupKFold`, shuffled), {glue:text}`kfold_repeats` times over; each
# fold's sessions are held out together and scored on their rows pooled, with the same
# tuning grouped by session inside the training folds. The dots are the means over every
# fold of every repeat, the bars the spread of the repeats' means.

# %%
kfold = kfold_runners(VARIANT, n_splits=KFOLD_SPLITS, repeats=1 if QUICK else KFOLD_REPEATS, quick=QUICK,
                      n_jobs=N_JOBS, grids={"GRU": light, "LSTM": light})
kfold_scores = run_repeated(kfold, ("RF", "LR") if QUICK else models, tasks=("step1",) if QUICK else STUDY_TASKS,
                            blends=blends, splits=[0, 1] if QUICK else None)
repeated = repeated_summary(kfold_scores).rename(columns={"std over repeats": "std"})
side_by_side = pd.concat([summary[summary["model"].isin(set(repeated["model"]))].assign(protocol="one session out"),
                          repeated.assign(protocol=f"grouped {KFOLD_SPLITS}-fold")], ignore_index=True)
kfold_best = repeated[repeated["task"] == "step1"].sort_values("mean").iloc[-1]
plot_protocol_scores(side_by_side);

# %% [markdown]
# ## The paper's protocol beside this one
# The same models under the paper's split (its test and balanced holdout, five seeds)
# and here, with the CV score each protocol tuned on: how much does the paper's protocol
# flatter a model that has to work on a new group? The paper's CV score is shown twice:
# as the book computes it (each fold's training part resampled, the validation part left
# as it is) and as the paper did (the training rows resampled first, then cut into
# folds, so copies of an oversampled utterance sit on both sides).

# %%
protocols = protocol_comparison(study, models=[m for m in ("DT", "RF", "SVM") if m in models] or ["RF"],
                                quick=QUICK, seed=SEED, n_jobs=N_JOBS)
plot_protocol_scores(protocols);

# %%
protocols.round(3)

# %% [markdown]
# ## An operating point for step 1
# Deciding *change* at a probability of one half weighs both errors alike. Here an
# untimely change (where the annotation says *not appropriate*) costs
# {glue:text}`cost_untimely:.1f` missed changes, and each held-out session's threshold is
# the one of least cost on its training sessions' out-of-fold scores (each training row
# scored by the fold model that did not see it). The curves are step 1's precision and
# recall of change over all held-out rows; ★ marks each model's chosen point, ● the one
# at one half, and × the best model's points at other costs, labelled with the cost.
# The cost counts every utterance: a missed *appropriate* utterance in the middle of a
# run that the robot catches a moment later costs as much as a topic end never caught.

# %%
points = operating_points(study.predictions, study.oof, cost_untimely=COST_UNTIMELY)
operating = pooled_points(points)
sweep = cost_sweep(study.predictions, study.oof)
plot_precision_recall(precision_recall_table(study.predictions), operating,
                      sweep[sweep["model"] == best["step1"]["model"]]);

# %% [markdown]
# Pooled over the held-out rows, at the chosen threshold and at one half:

# %%
operating.set_index(["model", "point"]).round(3)

# %% [markdown]
# ## Are the probabilities what they say?
# The paper's models learn on resampled classes, not on a group's natural mix, so their
# probability of change need not match how often a change is due. Each held-out session's scores are mapped by
# a calibration ({glue:text}`calibration` here) fitted on its training sessions'
# out-of-fold scores, never on the session itself. The curves show the observed share of
# change per bin of the predicted probability (the diagonal is a calibrated model), before
# and after, for the best step-1 model and the random forest:

# %%
calibrated = calibrate(study.predictions, study.oof, CALIBRATION)
both = pd.concat([study.predictions, calibrated], ignore_index=True)
shown = {best["step1"]["model"], "RF"}
shown |= {f"{m} ({CALIBRATION})" for m in shown}
plot_reliability(reliability_table(both[both["model"].isin(shown)]));

# %% [markdown]
# Brier score, log loss and expected calibration error (lower is better) over every
# held-out row, and the mean predicted probability of change against the observed share:

# %%
calibration = calibration_scores(both)
calibration.set_index("model").sort_values("brier").round(3)

# %% [markdown]
# Calibration moves the probabilities, so deciding at one half of a calibrated score is
# a different decision; its macro F1 over sessions (step 1), beside the same model's
# uncalibrated one:

# %%
calibrated_summary = summarise(session_scores(calibrated))
calibrated_summary.assign(uncalibrated=[value(summary, model=m.rsplit(" (", 1)[0], task="step1")
                                        for m in calibrated_summary["model"]]).round(3)

# %%
chosen = operating[operating["point"] == "chosen"].set_index("model")
cal = calibration.set_index("model")
cal_best = f"{best['step1']['model']} ({CALIBRATION})"
rf_cv = protocols.set_index(["model", "task", "protocol"])
by_size = sizes[sizes["task"] == "step1"].set_index("model").filter(like="-person")
size_wins = int((by_size.loc[best["step1"]["model"]] > by_size.loc["SPB"]).sum())
three = pooled[(pooled["task"] == "three_class") & (pooled["model"] == best["three_class"]["model"])].iloc[0]
wins = paired.set_index("model")
results.record("09_generalization", summary=summary, pooled=pooled, paired=paired, sizes=sizes,
               protocols=protocols, operating=operating, sweep=sweep, sessions=len(splits), kfold=repeated,
               calibration=calibration, calibrated=calibrated_summary)
results.glue("09_generalization", sessions=len(splits), cost_untimely=COST_UNTIMELY,
             kfold_splits=KFOLD_SPLITS, kfold_repeats=len(kfold), kfold_folds=int(kfold_best["folds"]),
             kfold_best=kfold_best["model"], kfold_best_f1=kfold_best["mean"],
             kfold_rf=value(repeated, model="RF", task="step1"),
             calibration=CALIBRATION, brier_before=cal.loc[best["step1"]["model"], "brier"],
             brier_after=cal.loc[cal_best, "brier"], ece_before=cal.loc[best["step1"]["model"], "ece"],
             ece_after=cal.loc[cal_best, "ece"], predicted_before=cal.loc[best["step1"]["model"], "mean_predicted"],
             observed_change=cal.loc[best["step1"]["model"], "observed"],
             calibrated_f1=value(calibrated_summary, model=cal_best, task="step1"),
             paper_cv_rf=rf_cv.loc[("RF", "step1", "paper CV"), "mean"],
             leaky_cv_rf=rf_cv.loc[("RF", "step1", "paper CV, resampled before folds"), "mean"],
             best_step1=best["step1"]["model"], best_step1_f1=best["step1"]["mean"],
             best_step1_low=best["step1"]["ci_low"], best_step1_high=best["step1"]["ci_high"],
             best_three=best["three_class"]["model"], best_three_f1=best["three_class"]["mean"],
             spb_step1=value(summary, model="SPB", task="step1"),
             rf_step1=value(summary, model="RF", task="step1"), rfcw_step1=value(summary, model="RF-cw", task="step1"),
             rf_three=value(summary, model="RF", task="three_class"),
             rfcw_three=value(summary, model="RF-cw", task="three_class"),
             rf_two_step=value(summary, model="RF", task="two_step"),
             majority_step1=value(summary, model="majority", task="step1"),
             best_wins=int(wins.loc[best["step1"]["model"], "wins"]),
             best_losses=int(wins.loc[best["step1"]["model"], "losses"]),
             best_p=wins.loc[best["step1"]["model"], "wilcoxon_p"],
             best_precision=chosen.loc[best["step1"]["model"], "precision"],
             best_recall=chosen.loc[best["step1"]["model"], "recall"],
             best_untimely=chosen.loc[best["step1"]["model"], "untimely"],
             size_wins=size_wins, n_sizes=by_size.shape[1], aim_step1=AIM_STEP1, aim_three=AIM_THREE,
             step1_aim=("reached" if best["step1"]["mean"] >= AIM_STEP1 else
                        f"not reached, {AIM_STEP1 - best['step1']['mean']:.2f} short"),
             three_aim=("reached" if best["three_class"]["mean"] >= AIM_THREE else
                        f"not reached, {AIM_THREE - best['three_class']['mean']:.2f} short"),
             three_not=three["f1[not appropriate]"], three_appropriate=three["f1[appropriate]"],
             three_needed=three["f1[needed]"],
             best_rho=sizes.set_index(["task", "model"]).loc[("step1", best["step1"]["model"]), RHO],
             paper_holdout_rf=value(protocols, model="RF", task="step1", protocol="paper holdout"),
             sessionwise_rf=value(protocols, model="RF", task="step1", protocol="unseen sessions"));

# %% [markdown]
# ## Recap
# - The aims set for this study, a macro F1 of {glue:text}`aim_step1:.2f` on step 1 and
#   {glue:text}`aim_three:.2f` on three classes over unseen sessions, are
#   {glue:text}`step1_aim` and {glue:text}`three_aim` respectively.
# - Over {glue:text}`sessions` held-out sessions, the best step-1 model is
#   {glue:text}`best_step1` at a macro F1 of {glue:text}`best_step1_f1:.2f` (95 % interval
#   over sessions {glue:text}`best_step1_low:.2f`–{glue:text}`best_step1_high:.2f`); the
#   speech-and-pause rule scores {glue:text}`spb_step1:.2f` and always saying
#   *not appropriate* {glue:text}`majority_step1:.2f`. The paper's random forest scores
#   {glue:text}`rf_step1:.2f`, with class weights instead of resampling
#   {glue:text}`rfcw_step1:.2f`.
# - Session by session, {glue:text}`best_step1` beats the rule in {glue:text}`best_wins`
#   sessions and loses in {glue:text}`best_losses` (Wilcoxon p = {glue:text}`best_p:.3f`);
#   its mean beats the rule's in {glue:text}`size_wins` of {glue:text}`n_sizes` group sizes.
# - On three classes the best is {glue:text}`best_three` at {glue:text}`best_three_f1:.2f`;
#   the random forest scores {glue:text}`rf_three:.2f` (RF-cw {glue:text}`rfcw_three:.2f`),
#   and its two steps chained {glue:text}`rf_two_step:.2f`. Pooled over the held-out
#   rows, {glue:text}`best_three`'s F1 is {glue:text}`three_not:.2f` on *not
#   appropriate*, {glue:text}`three_appropriate:.2f` on *appropriate* and
#   {glue:text}`three_needed:.2f` on *needed*.
# - At the operating point chosen on the training sessions (an untimely change costing
#   {glue:text}`cost_untimely:.1f` missed ones), {glue:text}`best_step1` is right in
#   {glue:text}`best_precision:.0%` of the changes it decides, catches
#   {glue:text}`best_recall:.0%` of the *appropriate/needed* utterances, and changes at
#   {glue:text}`best_untimely:.0%` of the *not appropriate* ones.
# - Across sessions, {glue:text}`best_step1`'s step-1 F1 and the session's share of *not
#   appropriate* have a Spearman correlation of {glue:text}`best_rho:.2f`.
# - The paper's protocol scores the random forest's step 1 at
#   {glue:text}`paper_holdout_rf:.2f` on its balanced holdout, against
#   {glue:text}`sessionwise_rf:.2f` here on unseen sessions' natural mix. Its CV score is
#   {glue:text}`paper_cv_rf:.2f` resampled inside the folds and
#   {glue:text}`leaky_cv_rf:.2f` resampled before them, as the paper did.
# - On the grouped {glue:text}`kfold_splits`-fold ({glue:text}`kfold_folds` folds in
#   all), the best step-1 model is {glue:text}`kfold_best` at
#   {glue:text}`kfold_best_f1:.2f` (the random forest {glue:text}`kfold_rf:.2f`); a fold
#   pools several sessions, so its F1 is not the mean of one-session F1s above.
# - {glue:text}`best_step1`'s probability of change averages
#   {glue:text}`predicted_before:.2f` on the held-out rows, where
#   {glue:text}`observed_change:.2f` of them are changes. The {glue:text}`calibration`
#   calibration takes its Brier score from {glue:text}`brier_before:.3f` to
#   {glue:text}`brier_after:.3f` (expected calibration error {glue:text}`ece_before:.3f`
#   to {glue:text}`ece_after:.3f`); deciding at one half of the calibrated score gives a
#   macro F1 of {glue:text}`calibrated_f1:.2f`, against {glue:text}`best_step1_f1:.2f`
#   uncalibrated.
