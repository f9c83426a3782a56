# %% [markdown]
# # From recordings to decisions
#
# **What this run found.** Of {glue:text}`planted` planted utterances, the extraction found {glue:text}`found`,
# {glue:text}`speakers_right:.0%` of them with the right speaker. Their starts lie within
# {glue:text}`max_start_ms:.0f` ms and their ends within {glue:text}`max_end_ms:.0f` ms of
# where they were planted. A moderator decided on the extracted session
# ({glue:text}`changes` changes).
#
# A lab with its own robot has a close-talk microphone per participant and a body
# tracker, not the dataset's CSVs, and the paper's extraction code is not public. This
# chapter runs the project's extraction (`topicutils.extraction.extract`) from raw signals to the
# dataset's schema and on to a moderator's decisions. There are no raw recordings in the
# public data, so the session here is made on this machine with known answers: sentences
# synthesised by `espeak-ng` on three close-talk channels at planted times (each voice
# leaking into the other microphones, fainter), and an Azure Kinect body-tracking export
# of three seated people with a planted lean, hand movement and head direction.
#
# The features follow the paper's definitions (Hadjiantonis et al., 2024, Sec. III): the
# 750 ms silence rule for utterances, energy and pitch statistics and the mean voice
# quality over the 2 s before an utterance's end (energy also after it), the chest
# relative to the pelvis, the hands relative to the chest, their temporal differences, and
# the head's direction mapped to −1, 0, 1. Where the paper leaves a choice open, the
# modules `voice`, `acoustics` and `body` state the one made.

# %%
import tempfile
from pathlib import Path

import pandas as pd

from topicutils.data.dataset import PAPER_VARIANT, load_utterances
from topicutils.extraction.extract import extract_folder
from topicutils.extraction.synthetic import synthetic_session
from topicutils.report import results
from topicutils.report.parameters import check_namespace
from topicutils.report.plots import plot_extracted_utterances, plot_feature_ranges, plot_replay
from topicutils.robot.moderator import train_moderator
from topicutils.robot.replay import replay

# %% tags=["parameters"]
QUICK: bool = False  # a shorter session and the moderator's quick grid, for CI
SEED: int = 0  # seed of the synthetic session and of the moderator
N_JOBS: int = 2  # parallel jobs of the moderator's grid search
N_UTTERANCES: int = 40  # utterances of the synthetic session (QUICK: 10)
MODEL: str = "RF-cw"  # the moderator that replays the extracted session (class weights: no resampling to tune)

# %%
check_namespace(globals())
results.reset("11_extraction")
folder = Path(tempfile.mkdtemp())
plan = pd.DataFrame(synthetic_session(folder / "recording", n_utterances=10 if QUICK else N_UTTERANCES, seed=SEED))
sorted(p.name for p in (folder / "recording").iterdir())

# %% [markdown]
# ## Utterances
# `python -m topicutils extract` (here its function) finds the utterances by voice
# activity, computes every feature and writes the session in the dataset's two files:

# %%
csv, sequences = extract_folder(folder / "recording", folder / "dataset", "synthetic")
extracted = load_utterances(folder / "dataset", include_unlabelled=True)
extracted[["active", "start_0", "end_0", "duration_pause", "amount_speech", "acoustic_duration"]].head(8).round(2)

# %%
plot_extracted_utterances(extracted, plan);

# %% [markdown]
# How far each found boundary lies from the planted one (the detector works on 10 ms
# frames):

# %%
matched = plan.assign(found_start=extracted["start_0"].to_numpy(), found_end=extracted["end_0"].to_numpy(),
                      found_speaker=extracted["active"].to_numpy())
errors = pd.DataFrame({"start error (ms)": 1000 * (matched["found_start"] - matched["start"]).abs(),
                       "end error (ms)": 1000 * (matched["found_end"] - matched["end"]).abs()})
errors.describe().loc[["mean", "max"]].round(1)

# %% [markdown]
# ## What the published columns are
# The paper names its features, not the tools or units. Their values tell: the energy
# columns reach down to {glue:text}`energy_floor:.2f` and up to about −1.3, the range of
# openSMILE's log energy (the natural log of a frame's mean squared sample) on a
# close-talk microphone; the pitch columns lie between {glue:text}`pitch_low:.2f`
# and {glue:text}`pitch_high:.0f` Hz (22,050 Hz over lags of 319 and 10 samples: an
# autocorrelation tracker's bounds, not openSMILE's), and the voice-quality means have 0
# as their 5th percentile (unvoiced frames averaged in as 0, as openSMILE writes them):

# %%
published = load_utterances()
acoustic = [c for c in published.columns if c.startswith("acoustic_")]
published[acoustic].describe(percentiles=[0.05, 0.5, 0.95]).T[["min", "5%", "50%", "95%", "max"]].round(4)

# %% [markdown]
# ## The features beside the published ones
# The published values of a few features (grey) and the synthetic session's (red ticks).
# They need not agree: synthetic speech and still bodies are not a discussion. The point
# is the scale: the energy is openSMILE's log energy as the published one appears to be, the voice
# quality is openSMILE's, while the pitch is eGeMAPS's F0 in Hz over voiced frames, whose
# range is narrower than the published tracker's (see `topicutils.extraction.acoustics`).

# %%
columns = ["acoustic_energy_mean_before", "acoustic_pitch_mean_before", "acoustic_jitterLocal_sma3nz_before",
           "kinect_left_hand_y_speaker_before", "kinect_head_to_robot_listeners_before"]
plot_feature_ranges(published, extracted, columns);

# %% [markdown]
# ## A moderator lives the session
# A moderator trained on the paper's sessions decides after each extracted utterance,
# online, as on a robot. The session's annotation here is a toy rule (a pause of more
# than 2 s makes a change *appropriate*), only to draw the decisions against something:
# this is a test of the path, not of the model.

# %%
robot = train_moderator(load_utterances(**PAPER_VARIANT), model=MODEL, quick=QUICK, random_state=SEED, n_jobs=N_JOBS)
timeline = replay(robot, extracted)
plot_replay(timeline, "the synthetic session, extracted and decided online");

# %%
results.record("11_extraction", plan=plan, errors=errors, extracted=extracted[["active", "start_0", "end_0"]],
               timeline=timeline)
results.glue("11_extraction", planted=len(plan), found=len(extracted),
             energy_floor=float(published[[c for c in acoustic if "energy" in c]].min().min()),
             pitch_low=float(published["acoustic_pitch_min_before"].min()),
             pitch_high=float(published["acoustic_pitch_max_before"].max()),
             speakers_right=float((matched["found_speaker"] == matched["speaker"]).mean()),
             max_start_ms=float(errors["start error (ms)"].max()), max_end_ms=float(errors["end error (ms)"].max()),
             changes=int((timeline["decision"] != "not appropriate").sum()));

# %% [markdown]
# ## Recap
# - Of {glue:text}`planted` planted utterances the extraction found {glue:text}`found`,
#   {glue:text}`speakers_right:.0%` of them with the right speaker, the starts within
#   {glue:text}`max_start_ms:.0f` ms and the ends within {glue:text}`max_end_ms:.0f` ms of
#   where they were planted.
# - The session's files read back with the dataset's own loaders, and a moderator trained
#   on the paper's sessions decided after each utterance ({glue:text}`changes` changes).
# - Not yet here: the comparison of each extracted feature with a real recording of the
#   study's setup, which needs raw data the public release does not have.
