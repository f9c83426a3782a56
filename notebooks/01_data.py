# %% [markdown]
# # The data
#
# **What this run found.** The public data has {glue:text}`n_utterances` annotated utterances in
# {glue:text}`n_sessions` sessions. {glue:text}`share_not_appropriate:.0%` of them are *not
# appropriate*, and {glue:text}`sessions_without_needed` sessions have no *needed* at all.
# The paper's variant ({glue:text}`paper_sessions` sessions, complete rows) has the
# paper's {glue:text}`paper_three_person` three-person utterances.
#
# The paper's dataset (Hadjiantonis et al., 2024, Sec. III) comes from discussions in
# which the Shutter robot moderated groups of two or three people brainstorming about
# robots at home. Each participant had a close-talk microphone, and an Azure Kinect behind
# the robot tracked their bodies. Utterances were cut by voice activity detection (750 ms
# of silence ends one), and the first author labelled each of them by what the robot
# should do 2 s after it ends: changing topic is *not appropriate*, *appropriate*, or
# *needed*.
#
# The public release (`ghadj/topic-change-robot-discussions-data-2024`, CC BY-NC-ND 4.0)
# has no audio, video or words: one CSV per session of features aggregated over the 2 s
# before and the 2 s after each utterance's end, and one JSON per session with the same
# signals sampled at 4 Hz. This chapter loads both, checks them, and compares them with
# what the paper reports.

# %%

from topicutils.data.dataset import PAPER_VARIANT, load_utterances
from topicutils.data.features import feature_table
from topicutils.data.sequences import load_sequences
from topicutils.report import results
from topicutils.report.describe import class_counts, data_issues, group_summary, session_summary, stamp_offsets
from topicutils.report.parameters import check_namespace
from topicutils.report.plots import plot_class_balance, plot_sample_times, plot_session_timeline, plot_timing

# %% tags=["parameters"]
QUICK: bool = False  # nothing here is costly: the quick run draws the same chapter
SEED: int = 0  # unused here; every chapter takes the same three parameters
N_JOBS: int = 2  # unused here
TIMELINE_SESSION: str = "2022-06-28_16-24-42"  # the session drawn as a timeline
TIMELINE_SPAN: tuple = (0, 600)  # seconds of it to draw

# %%
check_namespace(globals())
results.reset("01_data")

# %% [markdown]
# ## Loading and checking
# `load_utterances` reads every session's CSV, checks it against the schema (97 columns,
# numbers where numbers belong, known labels and speaker ids) and returns one table with
# the session, the group size, the participant and the label as an ordered categorical.
# Each session's first utterance carries the label `none` and no features: it is left
# out, and logged. The sequential features load as an array aligned row for row with that
# table, checked against the CSVs' timestamps and labels.

# %%
utterances = load_utterances()
sequences = load_sequences(utterances)
print(f"{len(utterances)} labelled utterances in {utterances['session'].nunique()} sessions; "
      f"sequences {sequences.values.shape} (utterances, steps, signals)")
utterances.iloc[:3, :7]  # the first of its 106 columns: who spoke when, and the label

# %% [markdown]
# ## The public data and the paper's figures
# The paper reports 16 groups of two and nine of three, with 1,529 and 930 utterances.
# The public data has ten three-person sessions. Leaving out session
# `2022-08-22_11-08-31` (an outlier in which most utterances are labelled *needed*) and
# the labelled rows with a missing value gives the paper's three-person count exactly
# (and one two-person utterance more than the paper's), so the paper most likely worked
# without that session. The loader's `PAPER_VARIANT`
# does both; later chapters run with and without it.

# %%
paper_variant = load_utterances(**PAPER_VARIANT)
groups = group_summary(utterances, paper_variant)
groups

# %% [markdown]
# Per class the data is strongly imbalanced towards *not appropriate*, which is why the
# paper balances its training sets (next chapter).

# %%
counts = class_counts(utterances)
counts

# %% [markdown]
# ## What is irregular, and what we do about it
# Every irregularity the loader meets is counted here rather than fixed silently. Missing
# values stay missing in the table: whatever fills them is fitted on training rows only.

# %%
issues = data_issues()
issues.style.hide(axis="index")

# %% [markdown]
# ## Class balance per session
# The sessions differ a lot: some have no *needed* utterance at all, one is mostly
# *needed*. A session drawn as the holdout set can thus be easy or impossible to balance,
# which matters for the paper's protocol (next chapters).

# %%
plot_class_balance(utterances);

# %% [markdown]
# ## Utterance duration and the pause that follows
# The robot's own rule (change topic after 60 s of speech on a topic and a 2 s pause)
# uses the pause, which the models never see. Its distribution per class shows why it is
# a strong but coarse cue: the urgent classes are followed by longer pauses.

# %%
plot_timing(utterances);

# %% [markdown]
# ## One session as a timeline
# Like the paper's labelled excerpt of a discussion (its Fig. 2), the bars are
# utterances by speaker, coloured by their label; grey bands mark topics (a new topic
# starts where the speech time on the current topic drops to zero).

# %%
plot_session_timeline(utterances, TIMELINE_SESSION, span=TIMELINE_SPAN);

# %% [markdown]
# ## When the sequential samples were taken
# The dataset's README describes the 4 Hz samples as running from 2 s before to 2 s after
# each utterance's end. Their own timestamps say so for the audio; the Kinect samples
# are stamped about half a second earlier. Sequence models see both on one time axis,
# so this offset is worth keeping in mind when reading their time profiles.

# %%
offsets = stamp_offsets(sequences, utterances)
plot_sample_times(offsets);

# %% [markdown]
# ## The features, by group
# 88 features: 16 acoustic ones of the speaker and 72 from the Kinect (body, hands,
# head), for the speaker and the mean of the listeners, before and after the utterance's
# end. The next chapter looks at them closely.

# %%
feature_table().groupby(["source", "modality", "role", "window"]).size().unstack("window", fill_value=0)

# %%
sessions = session_summary(utterances)
results.record(
    "01_data",
    n_sessions=int(utterances["session"].nunique()),
    n_utterances=len(utterances),
    sequence_shape=list(sequences.values.shape),
    incomplete_sequences=int((~sequences.complete).sum()),
    sample_offsets=offsets,
    groups=groups,
    class_counts=counts,
    sessions_without_needed=int((sessions["needed"] == 0).sum()),
    issues=issues[["issue", "count"]].set_index("issue"),
);
three = paper_variant[paper_variant["group_size"] == 3]
results.glue("01_data", n_utterances=len(utterances), n_sessions=int(utterances["session"].nunique()),
             share_not_appropriate=float((utterances["label"] == "not appropriate").mean()),
             paper_sessions=int(paper_variant["session"].nunique()), paper_three_person=len(three),
             sessions_without_needed=int((sessions["needed"] == 0).sum()),
             incomplete_sequences=int((~sequences.complete).sum()));

# %% [markdown]
# ## Recap
# - The public data has {glue:text}`n_utterances` annotated utterances in
#   {glue:text}`n_sessions` sessions; {glue:text}`share_not_appropriate:.0%` of them are
#   *not appropriate*, and {glue:text}`sessions_without_needed` sessions have no *needed*
#   at all.
# - Without session `2022-08-22_11-08-31` and the rows with missing values
#   (`PAPER_VARIANT`: {glue:text}`paper_sessions` sessions) the three-person groups have
#   {glue:text}`paper_three_person` utterances, the paper's count.
# - {glue:text}`incomplete_sequences` utterances lack some 4 Hz samples; they stay NaN.
# - The few irregular rows and columns are listed with their treatment; none is dropped
#   without a parameter that says so.
