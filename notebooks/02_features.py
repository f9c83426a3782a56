# %% [markdown]
# # Features, normalisation and the paper's split
#
# **What this run found.** {glue:text}`n_features` features describe each utterance. The first seed's split
# trains on {glue:text}`n_train` utterances, {glue:text}`share_not_appropriate:.0%` of them
# *not appropriate*. It evaluates on a balanced test set of {glue:text}`n_test` and a
# balanced holdout of {glue:text}`n_holdout`. The balancing reads
# {glue:text}`balancing_feature`, chosen on the training rows.
#
# The models of the paper (Hadjiantonis et al., 2024, Sec. III-B and V-B, V-C) see 88
# content-free features per utterance. Before any model is fitted, each feature is
# z-scored per participant and then min–max scaled to [−1, 1], and the data is split into
# a training set, a test set of utterances from the same sessions, and a holdout session
# never seen in training. This chapter shows each of these steps on the data, so that the
# tables of the following chapters can be read knowing exactly what went into them.

# %%
from topicutils.data.features import FEATURE_COLUMNS, feature_table
from topicutils.experiments.runner import paper_runner
from topicutils.protocol.preprocessing import preprocessing_stages
from topicutils.report import results
from topicutils.report.parameters import check_namespace
from topicutils.report.plots import plot_feature_groups, plot_normalisation, plot_set_counts

# %% tags=["parameters"]
QUICK: bool = False  # one seed instead of five, for CI
SEED: int = 0  # first seed of the paper's split
N_JOBS: int = 2  # parallel jobs of the forward selection
VARIANT: str = "paper"  # "paper": 25 sessions, complete rows; "public": all 26 sessions
UNSEEN: str = "own"  # z-score of participants without training rows: "own" or "global"
N_PARTICIPANTS: int = 10  # participants drawn in the normalisation figure

# %%
check_namespace(globals())
results.reset("02_features")
runner = paper_runner(VARIANT, quick=QUICK, seed=SEED, n_jobs=N_JOBS, unseen=UNSEEN)

# %% [markdown]
# ## The feature groups
# Acoustic features describe the speaker only; the Kinect features (body lean, hand
# positions and velocities, head direction towards the robot) come twice, once for the
# speaker and once as the mean over the listeners. Almost every feature is computed over
# the 2 s before the utterance's end and again over the 2 s after it; pitch and voice
# quality only before, since nobody speaks after.

# %%
plot_feature_groups(feature_table());

# %% [markdown]
# ## Two-stage normalisation
# People differ: one speaks louder, another sits further back. The paper therefore
# z-scores each feature per participant (session × speaker id) before the min–max scaling.
# Below are a few features for some participants of one training set: the per-participant
# offsets vanish after the z-score. A training participant's statistics come from their
# training rows. A participant with no training row (every participant of the holdout
# session) is z-scored with the statistics of their own utterances (`UNSEEN="own"`, the
# paper's "for each participant": no label is read, only feature values, as a robot
# normalising a new group would); `UNSEEN="global"` gives them the training set's overall
# mean and std instead. The models chapter scores the holdout both ways.
#
# The dataset's `kinect_spine_x*` features are float noise (their spread is below
# 10⁻⁶ m): a per-participant z-score would blow that noise up to unit variance, so the
# scaler sets them to a constant (`min_std`, on by default; `None` keeps the paper's
# behaviour).

# %%
split = runner.splits("all")[0]
rows = runner.rows("all")
train = rows.iloc[split.train]
sample = train[train["participant"].isin(train["participant"].drop_duplicates().sample(N_PARTICIPANTS, random_state=SEED))]
stages = preprocessing_stages(train[list(FEATURE_COLUMNS) + ["participant"]], list(FEATURE_COLUMNS), unseen=UNSEEN)
shown = {name: values.loc[sample.index] for name, values in stages.items()}
plot_normalisation(shown, sample["participant"],
                   ["acoustic_energy_max_before", "kinect_head_to_robot_speaker_before", "kinect_spine_x_speaker_before"]);

# %% [markdown]
# ## The split and the balancing
# Per seed, one session with at least a few utterances of every class is drawn as the
# holdout set and balanced by undersampling; the test set takes, from the other sessions,
# the same number of utterances of each class (20 % of the smallest class); the rest is
# for training. Training rows are balanced inside every fit, never before the split:
# smaller classes get duplicates of rows whose most important feature (the first of a
# forward selection on the training rows) lies between its 25th and 75th percentile, the
# largest class is undersampled. Both binary steps use the rows of the same split, so
# that they can be chained into one three-class decision.

# %%
counts = runner.set_counts("all", 0)
plot_set_counts(counts);

# %% [markdown]
# The holdout session drawn for each seed and group of sessions:

# %%
holdouts = runner.holdout_table()
holdouts

# %%
results.record("02_features", set_counts=counts, holdouts=holdouts,
               eligible_holdouts=len(runner.splitter.eligible_sessions(rows)),
               balancing_feature=runner.ranking("all", 0, "three_class")[0]);
train_counts = counts[(counts["task"] == "three_class") & (counts["set"] == "train")].set_index("class")["count"]
results.glue("02_features", n_features=len(FEATURE_COLUMNS), eligible=len(runner.splitter.eligible_sessions(rows)),
             n_train=int(train_counts.sum()), share_not_appropriate=float(train_counts["not appropriate"] / train_counts.sum()),
             n_test=int(counts.query("task == 'three_class' and set == 'test'")["count"].sum()),
             n_holdout=int(counts.query("task == 'three_class' and set == 'holdout'")["count"].sum()),
             balancing_feature=runner.ranking("all", 0, "three_class")[0]);

# %% [markdown]
# ## Recap
# - {glue:text}`n_features` features: acoustic ones of the speaker, Kinect ones of the
#   speaker and of the listeners, over the 2 s before and after the utterance's end.
# - The first seed's split of all sessions trains on {glue:text}`n_train` utterances
#   ({glue:text}`share_not_appropriate:.0%` *not appropriate*) and evaluates on a balanced
#   test set of {glue:text}`n_test` and a balanced holdout of {glue:text}`n_holdout`; the
#   holdout is drawn from {glue:text}`eligible` sessions with every class.
# - The balancing reads {glue:text}`balancing_feature`, the forward selection's first
#   feature on that split's training rows; it happens inside each fit, so no duplicate
#   ever reaches a validation, test or holdout set.
