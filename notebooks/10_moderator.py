# %% [markdown]
# # A moderator a robot can run
#
# **What this run found.** Replayed over {glue:text}`n_sessions` sessions, each by a {glue:text}`model` moderator
# trained without it, the online moderator scores a step-1 macro F1 of
# {glue:text}`online_f1:.2f`, against {glue:text}`rule_f1:.2f` for the robot's rule. It
# catches {glue:text}`online_caught:.0%` of the topic ends (the rule:
# {glue:text}`rule_caught:.0%`). It changes the topic at {glue:text}`online_untimely:.0%` of
# the *not appropriate* utterances (the rule: {glue:text}`rule_untimely:.0%`).
#
# The paper's question is a robot's: 2 s after an utterance ends, should it move the
# group on? This chapter trains such a decision model with everything it needs
# (`topicutils.robot.moderator`), saves it as one file a robot can load, and lives each session
# again as the robot would have: one decision at the end of each utterance, knowing only
# the utterances so far. The paper z-scores every participant with the statistics of the
# whole session (Hadjiantonis et al., 2024, Sec. V-C), which a robot does not have while
# the group talks; the moderator keeps running statistics per speaker instead, starting
# from the training population's, and the replays below score both ways.
#
# It is judged as a robot would be: how often it would change topic where the annotation
# says *not appropriate* (an untimely change interrupts a live topic), and how many topic
# ends — runs of *appropriate*/*needed* utterances — it catches, and how late, against the
# speech-and-pause rule the robot used when the data was collected.

# %%
import tempfile
from pathlib import Path

from topicutils.data.dataset import PAPER_VARIANT, load_utterances
from topicutils.report import results
from topicutils.report.parameters import check_namespace
from topicutils.report.plots import plot_replay, plot_replay_summary
from topicutils.robot.moderator import Moderator, train_moderator
from topicutils.robot.replay import judge, replay, replay_every_session
from topicutils.studies.sessionwise import paired_comparison, summarise

# %% tags=["parameters"]
QUICK: bool = False  # the quick grid and six sessions replayed, for CI
SEED: int = 0  # seed of the models and their balancing
N_JOBS: int = 2  # parallel jobs of the grid searches
MODEL: str = "RF-cw"  # the decision model: DT, RF, SVM, HGB, LR or RF-cw (class weights: no resampling to tune)
COST_UNTIMELY: float = 0.0  # > 0: choose step 1's threshold, an untimely change costing this many missed ones
TASK: str = "step1"  # "step1": change or not; "three_class" also says how urgent
SHOWN_SESSION: str = "2022-06-29_08-18-34"  # the session replayed in detail

# %%
check_namespace(globals())
results.reset("10_moderator")
utterances = load_utterances(**PAPER_VARIANT)
training = dict(model=MODEL, task=TASK, quick=QUICK, random_state=SEED, n_jobs=N_JOBS, cost_untimely=COST_UNTIMELY or None)

# %% [markdown]
# ## One moderator, one file
# Trained on every session but the one replayed below, with the paper's preprocessing and
# balancing (none for a model that weighs its classes) and the model's grid searched by a
# 5-fold CV grouped by session, as for a new group (chapter 09); then saved, and loaded
# back as a robot would (the file holds only scikit-learn types and arrays, checked
# before loading).

# %%
others = sorted(set(utterances["session"]) - {SHOWN_SESSION})
moderator = train_moderator(utterances, sessions=others, **training)
path = moderator.save(Path(tempfile.mkdtemp()) / "moderator.skops")
robot = Moderator.load(path)
{k: v for k, v in robot.metadata.items() if k != "training_sessions"}

# %% [markdown]
# One decision, for the first utterance of the session: the model's class and
# probabilities, and the rule's decision beside it.

# %%
session = utterances[utterances["session"] == SHOWN_SESSION].sort_values("end")
robot.start(session["participant"].unique())
robot.decide(session.iloc[0])

# %% [markdown]
# ## The session lived again
# The annotation of each utterance (bands), the model's probability of a change after it,
# and where the model and the rule said "change":

# %%
timeline = replay(robot, session)
plot_replay(timeline, f"session {SHOWN_SESSION}, replayed with a moderator trained without it");

# %%
shown = {"model": judge(timeline, "decision"), "rule": judge(timeline, "rule")}
shown

# %% [markdown]
# ## Every session, each left out in turn
# For each session, a moderator trained on all the others replays it, online; the same
# moderator replays it again with the paper's offline z-score (each participant's whole
# session), and the rule's decisions are scored on the same utterances. Macro F1 is that
# of step 1 (change or not) on the session's natural mix of classes.

# %%
sessions = sorted(utterances["session"].unique())
if QUICK:
    sessions = sessions[::4][:6]
timelines, per_session = replay_every_session(utterances, sessions, **training)
summary = per_session.groupby("model")[["f1_macro", "untimely_share", "caught_share", "mean_lag_seconds"]].mean()
summary.round(3)

# %% [markdown]
# The mean macro F1 over sessions with a 95 % interval from a bootstrap over sessions, and
# each way of deciding against the rule, session by session (wins, losses, Wilcoxon's
# signed-rank test):

# %%
intervals = summarise(per_session)
comparison = paired_comparison(per_session, baseline="rule")
comparison.round(3)

# %%
plot_replay_summary(per_session);

# %%
online = comparison.set_index("model").loc["online"]
results.record("10_moderator", shown=shown, per_session=per_session, summary=summary, intervals=intervals,
               comparison=comparison, metadata=robot.metadata)
results.glue("10_moderator", n_sessions=len(sessions), model=MODEL,
             online_f1=float(summary.loc["online", "f1_macro"]), offline_f1=float(summary.loc["offline", "f1_macro"]),
             rule_f1=float(summary.loc["rule", "f1_macro"]),
             online_low=float(intervals.set_index("model").loc["online", "ci_low"]),
             online_high=float(intervals.set_index("model").loc["online", "ci_high"]), online_p=float(online["wilcoxon_p"]),
             online_caught=float(summary.loc["online", "caught_share"]), rule_caught=float(summary.loc["rule", "caught_share"]),
             online_untimely=float(summary.loc["online", "untimely_share"]),
             rule_untimely=float(summary.loc["rule", "untimely_share"]),
             wins=int(online["wins"]), losses=int(online["losses"]),
             online_gain=float(summary.loc["online", "f1_macro"] - summary.loc["offline", "f1_macro"]));

# %% [markdown]
# ## Recap
# - Over {glue:text}`n_sessions` sessions, each replayed by a {glue:text}`model` trained
#   without it, the online moderator's step-1 macro F1 is {glue:text}`online_f1:.2f`
#   (95 % CI {glue:text}`online_low:.2f`–{glue:text}`online_high:.2f`) on the natural mix
#   of classes, against {glue:text}`rule_f1:.2f` for the robot's rule; it beats the rule in
#   {glue:text}`wins` sessions and loses in {glue:text}`losses` (Wilcoxon p =
#   {glue:text}`online_p:.3f`).
# - It catches {glue:text}`online_caught:.0%` of the topic ends (the rule:
#   {glue:text}`rule_caught:.0%`), at the price of changing the topic at
#   {glue:text}`online_untimely:.0%` of the *not appropriate* utterances (the rule:
#   {glue:text}`rule_untimely:.0%`): an untimely change is the costlier mistake; the
#   `COST_UNTIMELY` parameter moves the moderator's threshold to trade the two (chapter 09
#   shows the trade on unseen sessions).
# - Online against offline: with the paper's offline z-score (each participant's whole
#   session, which a robot cannot have) the same models score {glue:text}`offline_f1:.2f`,
#   online {glue:text}`online_f1:.2f` (online minus offline: {glue:text}`online_gain:+.3f`).
