import pandas as pd

from topicutils.data.dataset import PAPER_VARIANT, load_utterances
from topicutils.data.state import topic_number
from topicutils.report.describe import class_counts, data_issues, group_summary, session_summary


def test_a_topic_starts_where_speech_time_drops_in_the_order_of_the_ends():
    # as in a session's file: speaker by speaker, so the time order is not the table's
    table = pd.DataFrame({"session": ["a"] * 5 + ["b"] * 2, "amount_speech": [1, 9, 4, 5, 2, 3, 1],
                          "end_0": [1.0, 3, 5, 2, 4, 1, 2]})
    table["start_0"] = table["end_0"] - 0.5
    assert topic_number(table).tolist() == [0, 0, 1, 0, 1, 0, 1]


def test_group_summary_sets_public_beside_paper(real_data):
    summary = group_summary(load_utterances(real_data), load_utterances(real_data, **PAPER_VARIANT))
    assert summary.loc[3, ("public data", "sessions")] == 10
    assert summary.loc[3, ("paper variant", "utterances")] == summary.loc[3, ("paper (reference)", "utterances")] == 930
    assert summary.loc["all", ("public data", "utterances")] == 2613


def test_class_counts_add_up(real_data):
    table = load_utterances(real_data)
    counts = class_counts(table)
    assert counts["total"].sum() == len(table)
    sessions = session_summary(table)
    assert sessions["total"].sum() == len(table) and (sessions["topics"] >= 1).all()
    assert sessions.filter(like="share").sum(axis=1).round(12).eq(1).all()


def test_data_issues_count_what_the_issue_lists(real_data):
    issues = data_issues(real_data).set_index("issue")["count"]
    assert issues.to_dict() == {
        "unlabelled first utterance": 2,
        "labelled row with missing features": 1,
        "labelled row with missing duration_pause": 1,
        "near-constant feature (std < 1e-6)": 8,
        "sequence entry with null arrays": 4,  # two of them the unlabelled first utterances
        "sequence entry lacking jitter/shimmer/HNR": 2,  # the unlabelled first utterances
    }
